"""Episodes over the batched core, each concern written once: every batched view is a presenter of
``EpisodeBatch`` (``vector.VectorFormationEnv``, ``vector.UAVSlotVectorEnv``, SB3's
``training.batch_vec_env.BatchAgentVecEnv``, RLlib's env runners through the slot env).

``core.batch.FieldBatch`` steps E fields and knows nothing of episodes. ``EpisodeBatch`` adds, in
this order within one ``step``:

1. the **zero-scale mask** (``zero_scale_keep``): an action component whose residual scale is 0 is
   zeroed, so the expert flies bit for bit;
2. the **action repeat** (``FieldBatch.step(hold=...)``): each action held for ``repeat`` steps,
   rewards and reward terms summed; a field stops as soon as one of its live UAVs leaves, so no
   UAV is stepped after it has left (``core.wrappers.HoldSchedule`` is the same rule for a policy
   flying the bare env);
3. the **probe objective** (``heading_offset_reward``), instead of the env's reward when asked for;
4. the **episode end** (``cut``): ``"last"`` ends a field's episode when no UAV is left (the
   PettingZoo env's rule: UAVs leave one by one); ``"first"`` ends it for every UAV as soon as one
   leaves (the survivors are *cut*: truncated, so a learner bootstraps their value) - the rule of
   a view where every UAV is a sub-env of a vector env, which has no notion of an inactive slot;
5. the **outcome** (``core.outcome``): per-UAV and episode success of every field that ended;
6. the **auto-reset**, by Gymnasium's ``AutoresetMode``: ``NEXT_STEP`` (Gymnasium's default,
   and what its vector wrappers and RLlib's env runners assume) resets a field that ended at the
   *next* call, which holds it and returns its first observation with zero reward and no flags;
   ``SAME_STEP`` (SB3's rule) resets it at once and returns its last observation apart;
   ``DISABLED`` (TorchRL's preference) holds it until the caller resets it;
7. the **field streams** (``FieldSource``): a new field every episode, by one seed rule.

A field's flight does not depend on when the other fields of the batch reset, so the two reset
modes give each field the same transitions (tests/test_episodes.py).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from ..guidance.dynamics import wrap_angle
from .batch import FieldBatch, norm
from .outcome import episode_success, uav_success
from .rewards import REWARD_TERMS
from .scenario import Scenario, ScenarioError, load_scenario
from .state import StepResult

CUTS = ("first", "last")
EPISODE_SEED_BOUND = 2**31 - 1  # episode seeds are drawn from [0, bound)


def contact_names(touch_uu: np.ndarray, touch_uo: np.ndarray) -> list[str]:
    """What one UAV touched, from its rows of the contact matrices: ``uav_j`` names, then ``obstacle_m``."""
    return [f"uav_{j}" for j in np.nonzero(touch_uu)[0]] + [f"obstacle_{m}" for m in np.nonzero(touch_uo)[0]]


# -- per-agent infos, as arrays ----------------------------------------------------------------------
# the per-agent infos that are one number per UAV (besides ``reward_terms`` and the contacts)
NUMBER_INFOS = ("expert_heading", "expert_speed", "ewf", "speed_case", "heading_cmd", "speed_cmd", "formation_error")


@dataclasses.dataclass
class AgentInfo:
    """The per-agent infos of a step (the PettingZoo env's **Infos**) for every UAV, (E, N) arrays.

    ``touch_uu`` / ``touch_uo`` are None at a reset (nothing touched)."""

    reward_terms: dict[str, np.ndarray]
    expert_heading: np.ndarray
    expert_speed: np.ndarray
    ewf: np.ndarray
    speed_case: np.ndarray
    heading_cmd: np.ndarray
    speed_cmd: np.ndarray
    formation_error: np.ndarray
    collided: np.ndarray
    touch_uu: np.ndarray | None = None
    touch_uo: np.ndarray | None = None

    @classmethod
    def at_reset(cls, core: FieldBatch) -> AgentInfo:
        """The infos of a reset: zero reward terms, the expert's commands as flown, no contact."""
        E, N = core.E, core.N
        e = core.expert
        heading, speed = e.heading.reshape(E, N), e.speed.reshape(E, N)
        zeros = np.zeros((E, N))
        return cls(
            reward_terms=dict.fromkeys(REWARD_TERMS, zeros),
            expert_heading=heading,
            expert_speed=speed,
            ewf=e.e_uav.reshape(E, N),
            speed_case=e.case.reshape(E, N),
            heading_cmd=heading,
            speed_cmd=speed,
            formation_error=norm(core.perception.to_formation).reshape(E, N),
            collided=np.zeros((E, N), dtype=bool),
        )

    @classmethod
    def of_step(cls, out: StepResult, terms: dict[str, np.ndarray] | None = None) -> AgentInfo:
        return cls(
            reward_terms=out.terms if terms is None else terms,
            expert_heading=out.expert_heading,
            expert_speed=out.expert_speed,
            ewf=out.ewf,
            speed_case=out.speed_case,
            heading_cmd=out.heading_cmd,
            speed_cmd=out.speed_cmd,
            formation_error=out.formation_error,
            collided=out.collided,
            touch_uu=out.touch_uu,
            touch_uo=out.touch_uo,
        )

    def where(self, fields: np.ndarray, other: AgentInfo) -> AgentInfo:
        """These infos with ``other``'s in the rows of ``fields`` (E,) bool."""
        m = fields[:, None]

        def pick(a, b):
            if a is None or b is None:
                return None if a is None and b is None else (a if b is None else b)
            return np.where(m.reshape(m.shape + (1,) * (a.ndim - 2)), b, a)

        return AgentInfo(
            reward_terms={k: pick(v, other.reward_terms[k]) for k, v in self.reward_terms.items()},
            **{
                f.name: pick(getattr(self, f.name), getattr(other, f.name))
                for f in dataclasses.fields(self)
                if f.name != "reward_terms"
            },
        )

    def dicts(self, cells: Sequence[tuple[int, int]], numeric: bool = False) -> list[dict[str, Any]]:
        """The info dict of each (field, UAV) cell. ``numeric``: numbers only (``reward_<term>``,
        ``collided`` 0/1 for ``collided_with``), for clients that turn infos into tensors."""
        if not cells:
            return []
        n_slots = self.collided.shape[1]
        rows = [e * n_slots + i for e, i in cells]
        every = rows == list(range(self.collided.size))  # every row, in order (the single env's usual case)

        single = every and self.collided.shape[0] == 1

        def column(a: np.ndarray) -> list:
            # one tolist per array, then Python indexing: per-key fancy indexing was a tenth of a
            # single env's step
            if single:
                return a.tolist()[0]
            flat = a.reshape(-1).tolist()
            return flat if every else [flat[r] for r in rows]

        names = tuple(self.reward_terms)
        terms = list(zip(*(column(v) for v in self.reward_terms.values())))
        numbers = list(zip(*(column(getattr(self, k)) for k in NUMBER_INFOS)))
        collided = column(self.collided)
        out = []
        for j, (e, i) in enumerate(cells):
            info: dict[str, Any] = {"reward_terms": dict(zip(names, terms[j]))}
            info.update(zip(NUMBER_INFOS, numbers[j]))
            hit = collided[j] and self.touch_uu is not None
            info["collided_with"] = contact_names(self.touch_uu[e, i], self.touch_uo[e, i]) if hit else []
            if numeric:
                info.update({f"reward_{k}": v for k, v in info.pop("reward_terms").items()})
                info["collided"] = float(bool(info.pop("collided_with")))
            out.append(info)
        return out


# -- the concerns, one function each -----------------------------------------------------------------
def zero_scale_keep(sc: Scenario) -> np.ndarray | None:
    """(2,) which action components act, or None when both do: with ``residual_heading_scale=0``
    the env computes ``wrap_angle(theta_expert + 0 * a)``, which differs from ``theta_expert`` in
    the last bit for a non-zero action (``wrap_angle`` is not idempotent in floating point), so a
    zero-scale component is zeroed and the env takes its exact zero-residual path."""
    keep = np.array([sc.residual_heading_scale != 0.0, sc.residual_speed_scale != 0.0])
    return None if sc.action_mode != "residual" or keep.all() else keep


def mask_zero_scale(action: np.ndarray, keep: np.ndarray | None) -> np.ndarray:
    """``action`` with the components ``zero_scale_keep`` drops zeroed (as float32, the action space)."""
    return action if keep is None else np.where(keep, action, 0.0).astype(np.float32).astype(float)


def check_probe(sc: Scenario, target: float) -> None:
    if not -1.0 <= target <= 1.0:
        raise ValueError(f"probe target must lie in [-1, 1] (the action range), got {target}")
    if sc.action_mode != "residual" or sc.residual_heading_scale == 0.0:
        raise ValueError("the heading-offset probe needs action_mode='residual' and residual_heading_scale > 0")


def heading_offset_reward(heading_cmd, expert_heading, target: float, heading_scale: float) -> np.ndarray:
    """The learnability probe's reward: -|heading residual flown - target|, its optimum known and
    independent of the state (``ewf_env.training.probe``)."""
    delta = wrap_angle(heading_cmd - expert_heading) / heading_scale
    return -np.abs(delta - target)


def field_success(core: FieldBatch, fields: Sequence[int]) -> np.ndarray:
    """(E, N) per-UAV success (``core.outcome``) of ``fields``' episodes so far, False elsewhere."""
    success = np.zeros((core.E, core.N), dtype=bool)
    for e in fields:
        n = int(core.geometry.n[e])
        err = core.outcome.goal_error[e, :n] if core.outcome.goal_error_set[e] else None
        success[e, :n] = uav_success(
            bool(core.outcome.goal_reached[e]), core.outcome.contact[e, :n], core.outcome.intrusion[e, :n], err
        )
    return success


class FieldSource:
    """Where one field's episodes come from: a fixed scenario, or ``scenario_fn(episode_seed)``.

    The seed rule, one for every view: a stream draws each episode's seed from its own generator
    (``seed(s)`` re-seeds it) and resets the field with it; a fixed field resets with the seed
    given (None continues the field's own generator)."""

    def __init__(self, scenario: Any, overrides: dict[str, Any]) -> None:
        self.scenario_fn: Callable[[int], Any] | None = scenario if callable(scenario) else None
        self.fixed = None if callable(scenario) else scenario
        self.overrides = overrides
        self.rng = np.random.default_rng()
        self.episode_seed: int | None = None

    def load(self, episode_seed: int | None) -> Scenario:
        """The scenario of ``episode_seed`` (a fixed field's whatever the seed; episode seed 0 sizes
        the batch)."""
        if self.scenario_fn is None:
            return load_scenario(self.fixed, **self.overrides)
        return load_scenario(self.scenario_fn(episode_seed), **self.overrides)

    def seed(self, seed: int | None) -> None:
        if seed is not None:
            self.rng = np.random.default_rng(seed)

    def next(self, seed: int | None) -> tuple[Scenario | None, int | None]:
        """(the new episode's scenario, or None for a fixed field, and the seed to reset with)."""
        if self.scenario_fn is None:
            self.episode_seed = seed
            return None, seed
        self.episode_seed = int(self.rng.integers(EPISODE_SEED_BOUND))
        return self.load(self.episode_seed), self.episode_seed


# -- the composition -----------------------------------------------------------------------------------
@dataclasses.dataclass
class EpisodeStep:
    """One ``EpisodeBatch.step``: (E, N) per UAV, (E,) per field."""

    obs: np.ndarray  # (E, N, obs_dim): the next observation; a new episode's first where ``started``
    reward: np.ndarray  # summed over the held steps; 0 where a UAV did not act
    terminated: np.ndarray  # the UAV's own episode ended in a terminal state (contact, goal)
    truncated: np.ndarray  # max_cycles reached, or cut: its field's episode ended first
    cut: np.ndarray  # truncated because another UAV of the field left (``cut="first"``)
    acted: np.ndarray  # the UAVs that acted in this call
    active: np.ndarray  # the UAVs that act at the next call
    ended: np.ndarray  # (E,) the field's episode ended in this call
    final_obs: np.ndarray  # (E, N, obs_dim): the last observation of the fields that ended (0 elsewhere)
    uav_success: np.ndarray  # (E, N): per-UAV success of the fields that ended
    episode_success: np.ndarray  # (E,)
    started: np.ndarray  # (E,) a new episode started in this call
    info: AgentInfo  # of this step; at the reset where ``started`` and the mode is NEXT_STEP
    start_info: AgentInfo | None  # the reset infos of the fields ``started`` (None if none)


class EpisodeBatch:
    """E fields of ``core.batch.FieldBatch`` with episodes (the module docstring).

    Args:
        sources: one per field: a scenario (name, dict, ``Scenario``) or ``episode_seed -> scenario``.
        overrides: scenario fields every field gets (they win over the field's own).
        action_repeat: env steps each action is held for.
        probe_target: not None: the learnability probe's reward instead of the env's.
        cut: ``"last"`` or ``"first"`` (the module docstring, 4).
        autoreset_mode: ``AutoresetMode.NEXT_STEP``, ``SAME_STEP`` or ``DISABLED`` (6; disabled: a
            field that ended is held until ``reset(fields=...)`` starts it again).
        n_slots: UAV slots per field (at least the largest UAV count of the first fields).
        fixed_counts: a stream's field must keep its first field's UAV count (a vector of UAV
            sub-envs has a fixed size); a field of another count raises ``ValueError``.
    """

    def __init__(
        self,
        sources: Sequence[Any],
        overrides: dict[str, Any] | None = None,
        action_repeat: int = 1,
        probe_target: float | None = None,
        cut: str = "last",
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        n_slots: int = 0,
        fixed_counts: bool = False,
    ) -> None:
        if not sources:
            raise ValueError("an EpisodeBatch needs at least one field")
        if isinstance(action_repeat, bool) or int(action_repeat) != action_repeat or action_repeat < 1:
            raise ValueError(f"action_repeat must be an integer >= 1, got {action_repeat!r}")
        if cut not in CUTS:
            raise ValueError(f"cut must be one of {CUTS}, got {cut!r}")
        mode = AutoresetMode(autoreset_mode)
        self.overrides = dict(overrides or {})
        self.sources = [FieldSource(s, self.overrides) for s in sources]
        first = []
        for k, src in enumerate(self.sources):
            try:
                first.append(src.load(0))
            except ScenarioError as err:
                raise ScenarioError(f"field {k}: {err}") from None
        self.core = FieldBatch(first, n_slots=n_slots)
        self.E, self.N = self.core.E, self.core.N
        sc = self.core.sc
        self.repeat = int(action_repeat)
        self.probe_target = None if probe_target is None else float(probe_target)
        if self.probe_target is not None:
            check_probe(sc, self.probe_target)
        self.keep = zero_scale_keep(sc)
        self.cut = cut
        self.autoreset_mode = mode
        self.counts = self.core.geometry.n.copy() if fixed_counts else None
        space = self.core.layout.space()
        # padding rows: zeros, moved into the space's bounds (some features have a positive floor)
        self.padding_obs = np.clip(np.zeros(space.shape, dtype=space.dtype), space.low, space.high)
        self.active = np.zeros((self.E, self.N), dtype=bool)
        self.pending = np.zeros(self.E, dtype=bool)  # fields that ended and wait for their reset
        self.started = False

    @property
    def episode_seeds(self) -> list[int | None]:
        return [src.episode_seed for src in self.sources]

    # -- episodes ----------------------------------------------------------------------------------
    def assign(self, e: int, scenario: Any) -> None:
        """Field ``e`` flies ``scenario`` (a fixed field) from its next start (a queue of jobs
        spread over the fields, as the harness flies them)."""
        self.sources[e] = FieldSource(scenario, self.overrides)
        self.core.set_scenario(e, self.sources[e].load(None))

    def start(self, fields: Sequence[int], seeds: Sequence[int | None] | None = None) -> None:
        """New episodes in ``fields`` (a new field each where the source is a stream)."""
        core, reset_seeds = self.core, []
        for j, e in enumerate(fields):
            sc, seed = self.sources[e].next(None if seeds is None else seeds[j])
            if sc is not None:
                if self.counts is not None and sc.n_uavs != self.counts[e]:
                    raise ValueError(
                        f"field {e}: the scenario of episode seed {seed} has {sc.n_uavs} UAVs, but this field's "
                        f"slots were built for {self.counts[e]} (num_envs is fixed): draw fields with a fixed "
                        f"number of UAVs, e.g. SuiteFieldSampler(tier, split, n_uavs={self.counts[e]})"
                    )
                core.set_scenario(e, sc)
            reset_seeds.append(seed)
        core.reset_fields(list(fields), reset_seeds)
        self.active[fields] = core.kin.alive[fields]
        self.pending[fields] = False

    def reset(self, seeds: Sequence[int | None] | None = None, fields: Sequence[int] | None = None) -> np.ndarray:
        """Start ``fields`` (default every field); ``seeds`` (one per field started) seed each
        field's source (streams) or its reset (fixed fields). Returns every field's (E, N, obs_dim)
        observations."""
        fields = list(range(self.E)) if fields is None else [int(e) for e in fields]
        seeds = [None] * len(fields) if seeds is None else list(seeds)
        for e, s in zip(fields, seeds):
            if self.sources[e].scenario_fn is not None:
                self.sources[e].seed(s)
        self.start(fields, seeds)
        self.started = True
        return self.observe()

    def observe(self) -> np.ndarray:
        obs = self.core.observe().reshape(self.E, self.N, -1)
        obs[~self.core.geometry.valid] = self.padding_obs
        return obs

    # -- the step ----------------------------------------------------------------------------------
    def step(self, action: np.ndarray) -> EpisodeStep:
        """Step with validated (E, N, 2) float actions (rows not ``active`` are ignored)."""
        core, E = self.core, self.E
        acted = self.active.copy()
        waiting = self.pending.copy()  # held now (NEXT_STEP: reset after the step)
        action = mask_zero_scale(np.where(acted[..., None], action, 0.0), self.keep)
        out, reward, terms = self._repeat(action, waiting)

        term = out.terminated & acted
        trunc = out.truncated & acted
        if self.cut == "first":
            ended = (term | trunc).any(axis=1)
            cut = acted & ended[:, None] & ~(term | trunc)
            trunc = trunc | cut
            still = acted & ~ended[:, None]
        else:
            cut = np.zeros_like(acted)
            still = acted & ~(term | trunc)
            ended = ~still.any(axis=1) & ~waiting
        done = np.nonzero(ended)[0].tolist()
        obs = out.obs
        obs[~core.geometry.valid] = self.padding_obs
        final_obs = np.zeros_like(obs)
        final_obs[done] = obs[done]
        success = field_success(core, done)
        ep_success = np.array([bool(ended[e]) and episode_success(success[e, : core.geometry.n[e]]) for e in range(E)])
        info = AgentInfo.of_step(out, terms)
        self.active = still

        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            started = ended.copy()
        elif self.autoreset_mode == AutoresetMode.NEXT_STEP:
            started = waiting
            self.pending = ended.copy()
        else:  # DISABLED: held until reset(fields=...)
            started = np.zeros(E, dtype=bool)
            self.pending = waiting | ended
        start_info = None
        if started.any():
            fields = np.nonzero(started)[0].tolist()
            self.start(fields)
            obs = obs.copy()
            obs[fields] = self.observe()[fields]
            start_info = AgentInfo.at_reset(core)
            if self.autoreset_mode == AutoresetMode.NEXT_STEP:
                info = info.where(started, start_info)
        return EpisodeStep(
            obs=obs,
            reward=np.where(acted, reward, 0.0),
            terminated=term,
            truncated=trunc,
            cut=cut,
            acted=acted,
            active=self.active.copy(),
            ended=ended,
            final_obs=final_obs,
            uav_success=success,
            episode_success=ep_success,
            started=started,
            info=info,
            start_info=start_info,
        )

    def _repeat(self, action: np.ndarray, held: np.ndarray) -> tuple[StepResult, np.ndarray, dict[str, np.ndarray]]:
        """The action held for ``repeat`` steps: the last step each field flew (a field stops once one
        of its live UAVs has left), its rewards and reward terms summed; ``held`` fields never fly."""
        core = self.core
        hold = held.copy()
        last: StepResult | None = None
        total = np.zeros((self.E, self.N))
        terms = {k: total for k in REWARD_TERMS}
        for _ in range(self.repeat):
            live = core.kin.alive.copy()
            out = core.step(action, hold)
            reward = out.reward
            if self.probe_target is not None:
                reward = heading_offset_reward(
                    out.heading_cmd, out.expert_heading, self.probe_target, core.sc.residual_heading_scale
                )
            go = ~hold[:, None]
            total = np.where(go, total + reward, total)
            terms = {k: np.where(go, v + out.terms[k], v) for k, v in terms.items()}
            last = out if last is None else _merge(last, out, ~hold)
            hold = hold | ((live & (out.terminated | out.truncated)).any(axis=1) & ~hold)
            if hold.all():
                break
        assert last is not None
        return last, total, terms

    def close(self) -> None:
        self.core.close()


def _merge(last: StepResult, out: StepResult, go: np.ndarray) -> StepResult:
    """``out`` in the fields ``go`` (E,), ``last`` elsewhere."""
    values = {}
    for f in dataclasses.fields(StepResult):
        a, b = getattr(last, f.name), getattr(out, f.name)
        if f.name == "terms":
            values[f.name] = b
            continue
        values[f.name] = np.where(go.reshape(go.shape + (1,) * (b.ndim - 1)), b, a)
    return StepResult(**values)
