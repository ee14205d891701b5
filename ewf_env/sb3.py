"""Stable-Baselines3 on the ParallelEnv: one shared policy, every UAV a sub-environment.

    from ewf_env.sb3 import AgentVecEnv, FormationEnvFactory, SuiteFieldSampler
    make = FormationEnvFactory(residual_scale=1.0)                  # scenario -> EWFFormationEnv
    fields = SuiteFieldSampler("hard", "train", n_uavs=10, stop=90_000)  # episode seed -> field
    venv = AgentVecEnv([make] * 4, scenario_fns=fields)              # 4 envs x 10 UAVs = 40 slots
    model = PPO("MlpPolicy", VecNormalize(VecMonitor(venv)), seed=0)

``AgentVecEnv`` follows ``DummyVecEnv``'s contract (stable_baselines3 2.9) exactly; the adapter
exists because SuperSuit 3.11 with SB3 2.9 breaks ``PPO(seed=...)``, ``get_attr`` and
``env_method``, never sets ``TimeLimit.truncated`` and copies envs by pickling
(``/work/shared/notes/ecosystem.md`` section 2). ``SubprocAgentVecEnv`` runs several
``AgentVecEnv`` in worker processes (both cores) behind the same contract (optionally one of them
in this process, ``in_main=True``).

**Slots.** Env ``k`` owns the consecutive slots ``offset_k .. offset_k + N_k - 1``, one per agent
of its ``possible_agents`` in that order; ``num_envs = sum_k N_k``. Every slot has the same
observation and action space (checked), and ``N_k`` is fixed for the life of the VecEnv (SB3's
``num_envs`` cannot change). Envs may have different ``N_k``.

**A new field every episode.** Without ``scenario_fns`` each ``env_fns[k]()`` is called once and
the env is reset at every episode (``seed=None`` continues its own generator). With
``scenario_fns``, at every episode start of env ``k`` the adapter draws an episode seed from the
env's generator (seeded by ``seed()``/``reset()``), calls ``scenario = scenario_fns[k](episode_seed)``, closes the old env, builds
``env_fns[k](scenario)`` and resets it with ``seed=episode_seed``. The new env must have the same
number of agents and the same spaces, or ``ValueError`` is raised: the hard tier draws 8-20 UAVs
per field, so train it with a fixed-N field stream, ``SuiteFieldSampler(..., n_uavs=10)``, which
keeps only the suite fields (unchanged, as ``suite_scenario`` makes them) that have that many
UAVs. Every hard-tier count has the same observation space (``k_neighbours = min(N - 1, 6) = 6``
for N >= 7), so a policy trained on N = 10 flies any hard field, and different envs may train on
different counts (``train.py --n-uavs 8,12,16,20``). In the easy tier (3-6 UAVs) the observation
size depends on N, so one model serves one N. Envs are always built by calling factories, never
by pickling an env.

**An agent that terminates while others fly on** (a collision) **ends its env's episode for every
agent of that env**: the colliding agent's slot gets ``done=True`` with
``TimeLimit.truncated=False`` (a true terminal, no bootstrap); every other slot of that env gets
``done=True`` with ``TimeLimit.truncated=True`` and ``info["episode_cut"] = True`` (SB3
bootstraps their value from ``terminal_observation``, as at a time limit); all are reset
together. Why, instead of keeping finished slots alive with masked dummy steps (last obs, reward
0, ``info["inactive"]``): SB3 has no notion of an inactive slot, so PPO and SAC would train the
policy and the value function on every dummy transition (actions with no effect, zero rewards,
values of a frozen state), and those dummy "episodes" would show up in VecMonitor's statistics
and in ``evaluate_policy``. Cutting is exact RL for every transition kept: the colliding agent
sees its true terminal, the others a truncation. What it gives up is the rest of an episode that
is already a failure (the suite counts an episode with any contact as failed), so little is lost;
the cost is that survivors' post-collision behaviour (flying with a gap in the formation) is
never trained. It also keeps the slots of one env in lockstep, so ``evaluate_policy`` counts one
episode per slot per field. Reaching the goal (every agent terminates) and ``max_cycles`` (every
agent truncated) end every slot with the env's own flags.

**Infos** are the env's per-agent infos plus ``TimeLimit.truncated`` (every step, as
DummyVecEnv); at an episode end also ``terminal_observation``, ``episode_cut`` and
``is_success`` (from ``success_fn``; for the formation env the harness's episode success,
``ewf_env.outcome``; ``EvalCallback`` logs it as ``eval/success_rate``) and ``uav_success`` (this
slot's UAV, see ``uav_flags``). Rewards are per
agent, so VecMonitor's (and ``EvalCallback``'s) episode return is the return of one UAV.

**Seeding** follows DummyVecEnv: ``seed(s)`` stores ``s + i`` per slot; the next ``reset()`` seeds
env ``k`` with the seed of its first slot, ``s + offset_k`` (so the seeds do not depend on how
the envs are split across processes), then calls ``_reset_seeds``. Auto-resets pass no seed.

**get_attr / set_attr / env_method / env_is_wrapped** address slots, but act on the env that owns
them: ``get_attr`` returns the env's attribute for each slot; ``env_method`` calls the method
once per env and gives its result to each of the env's slots; ``set_attr`` sets it on the env
(and again on every env rebuilt for a new field).
"""

from __future__ import annotations

import multiprocessing as mp
import traceback
import warnings
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo.utils.wrappers import BaseParallelWrapper

from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper, VecEnvIndices, VecEnvStepReturn

from .outcome import episode_success
from .scenario import Scenario
from .suite import SPLITS, TIER_INDEX, TIERS, suite_scenario, tier_n_uavs

__all__ = [
    "ActionRepeat",
    "AgentVecEnv",
    "FormationEnvFactory",
    "SubprocAgentVecEnv",
    "SuiteFieldSampler",
    "ZeroScaleResidual",
    "formation_success",
    "suite_field_seeds",
    "suite_fields",
    "suite_n_uavs",
]

DEFAULT_HEADING_SCALE = float(Scenario.residual_heading_scale)  # pi/4 rad
DEFAULT_SPEED_SCALE = float(Scenario.residual_speed_scale)  # 2 m/s


# -- suite fields with a fixed number of UAVs -------------------------------------------------------
def suite_n_uavs(tier: str, seed: int) -> int:
    """The number of UAVs of ``suite_scenario(tier, seed)``, without generating the field.

    ``suite_scenario`` draws N first from ``default_rng(SeedSequence([TIER_INDEX[tier], seed]))``;
    this repeats that one draw (a test checks it against ``suite_scenario``)."""
    lo, hi = tier_n_uavs(tier)
    rng = np.random.default_rng(np.random.SeedSequence([TIER_INDEX[tier], int(seed)]))
    return int(rng.integers(lo, hi + 1))


def _window(split: str, start: int, stop: int | None) -> range:
    seeds = SPLITS[split]
    stop = seeds.stop if stop is None else stop
    if not (seeds.start <= start < stop <= seeds.stop):
        raise ValueError(f"seed window {start}..{stop - 1} is not inside split {split!r} "
                         f"({seeds.start}..{seeds.stop - 1})")
    return range(start, stop)


def _as_counts(n_uavs: int | Iterable[int] | None) -> frozenset[int] | None:
    if n_uavs is None:
        return None
    return frozenset([int(n_uavs)] if isinstance(n_uavs, (int, np.integer)) else (int(n) for n in n_uavs))


def suite_field_seeds(tier: str, split: str, n_uavs: int | Iterable[int] | None = None, n: int | None = None,
                      start: int | None = None, stop: int | None = None) -> list[int]:
    """Seeds of ``split`` in ``[start, stop)`` (default: the whole split), in order, whose suite
    field has ``n_uavs`` UAVs (an int or a set; None: any), at most ``n`` of them."""
    counts = _as_counts(n_uavs)
    window = _window(split, SPLITS[split].start if start is None else start, stop)
    out: list[int] = []
    for seed in window:
        if counts is None or suite_n_uavs(tier, seed) in counts:
            out.append(seed)
            if n is not None and len(out) >= n:
                break
    if n is not None and len(out) < n:
        raise ValueError(f"only {len(out)} fields of {tier}/{split} in {window.start}..{window.stop - 1} "
                         f"have {sorted(counts or [])} UAVs; asked for {n}")
    return out


def suite_fields(tier: str, split: str, n_uavs: int | Iterable[int] | None = None, n: int = 1,
                 start: int | None = None, stop: int | None = None) -> list[dict[str, Any]]:
    """The first ``n`` suite scenarios (dicts) of ``split`` in ``[start, stop)`` with ``n_uavs`` UAVs.

    The UAV count is "forced" by skipping seeds, not by changing the generator: ``suite_scenario``
    draws N first and the rest of the field from the same stream, so overriding N would give a
    field that is not in the suite. Each returned field is exactly ``suite_scenario(tier, seed)``
    (its ``name`` is ``"{tier}_{seed}"``); with N uniform over the tier's range, about one seed in
    ``hi - lo + 1`` qualifies (1 in 13 for the hard tier: ~7,700 of the 100,000 train seeds)."""
    return [suite_scenario(tier, s) for s in suite_field_seeds(tier, split, n_uavs, n, start, stop)]


class SuiteFieldSampler:
    """``scenario_fn(episode_seed) -> scenario dict``: a random suite field of a fixed-N stream.

    Draws seeds uniformly from ``split[start:stop]`` with ``default_rng(episode_seed)`` and keeps
    the first whose field has ``n_uavs`` UAVs (an int, a set of ints, or None for any), so the
    field stream is reproducible from the episode seeds and never leaves the window. ``overrides``
    (e.g. ``max_cycles``) are applied to every field. Picklable (for ``SubprocAgentVecEnv``)."""

    def __init__(self, tier: str, split: str = "train", n_uavs: int | Iterable[int] | None = None,
                 start: int | None = None, stop: int | None = None, **overrides: Any) -> None:
        if tier not in TIERS:
            raise ValueError(f"tier must be one of {list(TIERS)}, got {tier!r}")
        self.tier, self.split = tier, split
        self.counts = _as_counts(n_uavs)
        self.window = _window(split, SPLITS[split].start if start is None else start, stop)
        self.overrides = overrides
        lo, hi = tier_n_uavs(tier)
        if self.counts is not None and not self.counts & set(range(lo, hi + 1)):
            raise ValueError(f"tier {tier!r} draws {lo}..{hi} UAVs; n_uavs={sorted(self.counts)} never occurs")
        self.last_seed: int | None = None

    def field_seed(self, episode_seed: int) -> int:
        rng = np.random.default_rng(int(episode_seed))
        for _ in range(100_000):
            seed = int(rng.integers(self.window.start, self.window.stop))
            if self.counts is None or suite_n_uavs(self.tier, seed) in self.counts:
                return seed
        raise RuntimeError(f"no field with {sorted(self.counts)} UAVs found in {self.window}")

    def __call__(self, episode_seed: int) -> dict[str, Any]:
        self.last_seed = self.field_seed(episode_seed)
        sc = suite_scenario(self.tier, self.last_seed)
        sc.update(self.overrides)
        return sc

    def __repr__(self) -> str:
        n = "any" if self.counts is None else sorted(self.counts)
        return (f"SuiteFieldSampler({self.tier!r}, {self.split!r}, n_uavs={n}, seeds "
                f"{self.window.start}..{self.window.stop - 1})")


# -- building formation envs ------------------------------------------------------------------------
class ZeroScaleResidual(BaseParallelWrapper):
    """Zeroes the action components whose residual scale is 0, so the env flies the expert bit for bit.

    With ``residual_heading_scale=0`` the env computes ``wrap_angle(theta_expert + 0 * a)`` for a
    non-zero action, which differs from ``theta_expert`` in the last bit (``wrap_angle`` is not
    idempotent in floating point) and the trajectories drift apart; a zero action takes the env's
    exact path. The reward's ``action`` term then sees the zeroed action too."""

    def __init__(self, env) -> None:
        super().__init__(env)
        sc = env.unwrapped.scenario
        self._keep = np.array([sc.residual_heading_scale != 0.0, sc.residual_speed_scale != 0.0])

    def step(self, actions):
        return self.env.step({a: np.where(self._keep, act, 0.0).astype(np.float32) for a, act in actions.items()})


class ActionRepeat(BaseParallelWrapper):
    """Holds every action for ``repeat`` env steps: one ``step`` of the wrapper is up to ``repeat``
    steps of the env with the same actions (the expert's command, which a residual is added to,
    is recomputed at every inner step).

    Returns the last inner step's observations, flags and infos, each agent's reward summed over
    the inner steps, and ``infos[agent]["reward_terms"]`` summed the same way. It stops early as
    soon as an agent leaves (collision, goal, time limit), so an agent is never stepped after it
    has left and every returned agent was live in every inner step. Why: at 50 Hz behind a 0.2 s
    heading lag one action barely changes the return, and PPO's gradient drowns in the noise;
    held for 0.1 s (``repeat=5``) it acts like the guidance command it is. ``repeat=1`` is the env."""

    def __init__(self, env, repeat: int) -> None:
        if int(repeat) != repeat or repeat < 1:
            raise ValueError(f"action repeat must be an integer >= 1, got {repeat!r}")
        super().__init__(env)
        self.repeat = int(repeat)

    def step(self, actions):
        total: dict[str, float] = {}
        terms_sum: dict[str, dict[str, float]] = {}
        for _ in range(self.repeat):
            live = len(self.env.agents)
            obs, rew, terms, truncs, infos = self.env.step({a: actions[a] for a in self.env.agents})
            for a, r in rew.items():
                total[a] = total.get(a, 0.0) + r
                step_terms = infos[a].get("reward_terms")
                if step_terms is not None:
                    acc = terms_sum.setdefault(a, dict.fromkeys(step_terms, 0.0))
                    for k, v in step_terms.items():
                        acc[k] += v
            if len(self.env.agents) < live:
                break
        for a, acc in terms_sum.items():
            infos[a]["reward_terms"] = acc
        return obs, total, terms, truncs, infos


class FormationEnvFactory:
    """``factory(scenario) -> EWFFormationEnv``: one env configuration for every field.

    ``residual_scale`` multiplies the default residual scales (pi/4 rad, 2 m/s): 0 flies the
    expert exactly (through ``ZeroScaleResidual``), 1 the defaults. ``action_repeat`` > 1 wraps
    the env in ``ActionRepeat`` (each action held for that many 0.02 s steps). ``overrides`` are further
    scenario fields or ``max_cycles``; they win over the field's own values. Picklable."""

    def __init__(self, residual_scale: float | None = None, action_repeat: int = 1,
                 probe_target: float | None = None, **overrides: Any) -> None:
        if int(action_repeat) != action_repeat or action_repeat < 1:
            raise ValueError(f"action_repeat must be an integer >= 1, got {action_repeat!r}")
        self.action_repeat = int(action_repeat)
        self.probe_target = probe_target  # not None: the learnability probe's reward (training.probe)
        if residual_scale is not None:
            if residual_scale < 0:
                raise ValueError(f"residual_scale must be >= 0, got {residual_scale}")
            overrides.setdefault("residual_heading_scale", DEFAULT_HEADING_SCALE * residual_scale)
            overrides.setdefault("residual_speed_scale", DEFAULT_SPEED_SCALE * residual_scale)
        self.overrides = overrides

    def __call__(self, scenario: Any = "paper"):
        from .formation_env import EWFFormationEnv

        env = EWFFormationEnv(scenario, **self.overrides)
        sc = env.scenario
        if sc.action_mode == "residual" and (sc.residual_heading_scale == 0.0 or sc.residual_speed_scale == 0.0):
            env = ZeroScaleResidual(env)
        if self.probe_target is not None:
            from .training.probe import HeadingOffsetReward

            env = HeadingOffsetReward(env, self.probe_target)
        return ActionRepeat(env, self.action_repeat) if self.action_repeat > 1 else env

    def __repr__(self) -> str:
        repeat = f", action_repeat={self.action_repeat}" if self.action_repeat > 1 else ""
        probe = f", probe_target={self.probe_target}" if self.probe_target is not None else ""
        return f"FormationEnvFactory({self.overrides}{repeat}{probe})"


def formation_success(env, terminations: dict[str, bool], infos: dict[str, dict]) -> bool | None:
    """The harness's success (``ewf_env.outcome``) of an episode that just ended: every UAV
    succeeded (goal, no contact, no safety-range intrusion, formation recovered). None for envs
    that are not formation envs."""
    flags = uav_flags(env)
    return None if flags is None else episode_success(flags)


def uav_flags(env) -> np.ndarray | None:
    """(N,) per-UAV success of the formation env's current episode, or None for other envs.

    Under ``AgentVecEnv``'s episode cut a contact ends the episode before the goal, so every UAV
    of such an episode counts as failed: training's per-UAV success is a lower bound of the
    harness's (which flies survivors on) whenever a contact happens; episode success is the same."""
    base = getattr(env, "unwrapped", env)
    return base.uav_success() if hasattr(base, "uav_success") else None


# -- the adapter ------------------------------------------------------------------------------------
def _unwrap_chain(env) -> Iterable[Any]:
    seen = set()
    while env is not None and id(env) not in seen:
        seen.add(id(env))
        yield env
        env = env.__dict__.get("env") if hasattr(env, "__dict__") else None


def _owner(env, name: str):
    """The env in a wrapper chain whose own attribute ``name`` is (the innermost if none has it),
    so that ``set_attr`` through a PettingZoo wrapper changes the env that reads it."""
    chain = list(_unwrap_chain(env))
    for e in chain:
        if name in getattr(e, "__dict__", {}):
            return e
    return chain[-1]


class AgentVecEnv(VecEnv):
    """K ParallelEnvs as one SB3 VecEnv with one slot per agent (see the module docstring).

    Args:
        env_fns: one factory per env. Called with no argument when ``scenario_fns`` is None (once),
            else with the episode's scenario (at every episode start).
        scenario_fns: None, one callable ``episode_seed -> scenario`` for every env, or one per env.
        success_fn: ``(env, terminations, infos) -> bool | None`` for ``info["is_success"]`` at
            episode ends; default ``formation_success``; None to leave it out.
    """

    def __init__(
        self,
        env_fns: Sequence[Callable[..., Any]],
        scenario_fns: Callable[[int], Any] | Sequence[Callable[[int], Any]] | None = None,
        success_fn: Callable[..., bool | None] | None = formation_success,
    ) -> None:
        if not env_fns:
            raise ValueError("AgentVecEnv needs at least one env factory")
        self.env_fns = list(env_fns)
        k = len(self.env_fns)
        if scenario_fns is None or callable(scenario_fns):
            self.scenario_fns = [scenario_fns] * k
        else:
            self.scenario_fns = list(scenario_fns)
            if len(self.scenario_fns) != k:
                raise ValueError(f"{len(self.scenario_fns)} scenario_fns for {k} env_fns")
        self.success_fn = success_fn
        self._rngs = [np.random.default_rng() for _ in range(k)]
        self._attr_overrides: list[dict[str, Any]] = [{} for _ in range(k)]
        self.episode_seeds: list[int | None] = [None] * k  # the seed of each env's current episode
        self.envs: list[Any] = []
        for i in range(k):
            if self.scenario_fns[i] is None:
                env = self.env_fns[i]()
            else:  # an env for the spaces only; replaced at the first reset
                env = self.env_fns[i](self.scenario_fns[i](0))
            if any(env is e for e in self.envs):
                raise ValueError("env_fns returned the same env instance twice: each call must build a new env")
            self.envs.append(env)
        self.agents_of = [list(env.possible_agents) for env in self.envs]
        first = self.agents_of[0][0]
        obs_space = self.envs[0].observation_space(first)
        act_space = self.envs[0].action_space(first)
        for i, env in enumerate(self.envs):
            self._check_spaces(i, env, obs_space, act_space, None)
        self.offsets = np.cumsum([0] + [len(a) for a in self.agents_of]).tolist()
        self._slot_env = np.repeat(np.arange(k), [len(a) for a in self.agents_of])
        self._actions: np.ndarray | None = None
        self._obs = np.zeros((self.offsets[-1],) + obs_space.shape, dtype=obs_space.dtype)
        super().__init__(self.offsets[-1], obs_space, act_space)

    # -- helpers -----------------------------------------------------------------------------------
    def _check_spaces(self, i: int, env, obs_space: spaces.Space, act_space: spaces.Space, n: int | None) -> None:
        agents = list(env.possible_agents)
        if n is not None and len(agents) != n:
            raise ValueError(
                f"env {i}: the scenario of episode seed {self.episode_seeds[i]} has {len(agents)} agents, but this "
                f"env's slots were built for {n} (num_envs is fixed): draw fields with a fixed number of UAVs, "
                f"e.g. SuiteFieldSampler(tier, split, n_uavs={n})")
        for a in agents:
            if env.observation_space(a) != obs_space or env.action_space(a) != act_space:
                raise ValueError(f"env {i}, agent {a}: spaces {env.observation_space(a)} / {env.action_space(a)} "
                                 f"differ from the first agent's {obs_space} / {act_space}; one shared policy "
                                 "needs identical per-agent spaces")

    def _start_episode(self, i: int, seed: int | None, options: dict | None) -> list[dict]:
        """Reset env ``i`` (on a new field if it has a scenario_fn); store its slots' obs."""
        if self.scenario_fns[i] is not None:
            episode_seed = int(self._rngs[i].integers(2**31 - 1))
            self.episode_seeds[i] = episode_seed
            scenario = self.scenario_fns[i](episode_seed)
            self.envs[i].close()
            env = self.env_fns[i](scenario)
            self._check_spaces(i, env, self.observation_space, self.action_space, len(self.agents_of[i]))
            for name, value in self._attr_overrides[i].items():
                setattr(_owner(env, name), name, value)
            self.envs[i] = env
            self.agents_of[i] = list(env.possible_agents)
            seed = episode_seed
        else:
            self.episode_seeds[i] = seed
        kwargs = {"options": options} if options else {}
        obs, infos = self.envs[i].reset(seed=seed, **kwargs)
        lo = self.offsets[i]
        for j, a in enumerate(self.agents_of[i]):
            self._obs[lo + j] = obs[a]
        return [dict(infos.get(a, {})) for a in self.agents_of[i]]

    # -- VecEnv API --------------------------------------------------------------------------------
    def reset(self):
        for i in range(len(self.envs)):
            lo = self.offsets[i]
            seed = self._seeds[lo]
            if seed is not None:
                self._rngs[i] = np.random.default_rng(seed)
            infos = self._start_episode(i, seed, self._options[lo])
            self.reset_infos[lo:lo + len(infos)] = infos
        self._reset_seeds()
        self._reset_options()
        return self._obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        actions, self._actions = self._actions, None
        if actions is None:
            raise RuntimeError("step_wait() without step_async()")
        n = self.num_envs
        rewards = np.zeros(n, dtype=np.float32)
        dones = np.zeros(n, dtype=bool)
        out_infos: list[dict] = [{} for _ in range(n)]
        for i, env in enumerate(self.envs):
            lo, agents = self.offsets[i], self.agents_of[i]
            obs, rew, terms, truncs, infos = env.step({a: actions[lo + j] for j, a in enumerate(agents)})
            ended = len(env.agents) < len(agents)  # an agent left: the episode of the whole env ends
            for j, a in enumerate(agents):
                rewards[lo + j] = rew[a]
                info = infos[a]
                if ended:
                    terminated = bool(terms[a])
                    truncated = bool(truncs[a]) or not terminated  # survivors of a collision are cut
                    info["TimeLimit.truncated"] = truncated and not terminated
                    info["terminal_observation"] = np.array(obs[a])
                    info["episode_cut"] = not (terms[a] or truncs[a])
                    dones[lo + j] = True
                else:
                    info["TimeLimit.truncated"] = False
                    self._obs[lo + j] = obs[a]
                out_infos[lo + j] = info
            if ended:
                if self.success_fn is not None:
                    success = self.success_fn(env, terms, infos)
                    if success is not None:
                        for j in range(len(agents)):
                            out_infos[lo + j]["is_success"] = success
                flags = uav_flags(env)
                if flags is not None:
                    for j in range(len(agents)):
                        out_infos[lo + j]["uav_success"] = bool(flags[j])
                reset_infos = self._start_episode(i, None, None)
                self.reset_infos[lo:lo + len(reset_infos)] = reset_infos
        return self._obs.copy(), rewards, dones, out_infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _env_slots(self, indices: VecEnvIndices) -> list[tuple[int, list[int]]]:
        """(env index, [positions in the index list]) for the targeted slots, envs in first-seen order."""
        groups: dict[int, list[int]] = {}
        for pos, slot in enumerate(self._get_indices(indices)):
            groups.setdefault(int(self._slot_env[slot]), []).append(pos)
        return list(groups.items())

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.envs[int(self._slot_env[s])], attr_name) for s in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for i, _ in self._env_slots(indices):
            setattr(_owner(self.envs[i], attr_name), attr_name, value)
            self._attr_overrides[i][attr_name] = value

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        groups = self._env_slots(indices)
        out: list[Any] = [None] * sum(len(p) for _, p in groups)
        for i, positions in groups:
            result = getattr(self.envs[i], method_name)(*method_args, **method_kwargs)
            for pos in positions:
                out[pos] = result
        return out

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [any(isinstance(e, wrapper_class) for e in _unwrap_chain(self.envs[int(self._slot_env[s])]))
                for s in self._get_indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            warnings.warn(f"The render mode is {self.render_mode}, but get_images assumes rgb_array")
            return [None] * self.num_envs
        frames = [env.render() for env in self.envs]
        return [frames[int(i)] for i in self._slot_env]

    def slot(self, index: int) -> tuple[int, str]:
        """(env index, agent name) of slot ``index``."""
        i = int(self._slot_env[index])
        return i, self.agents_of[i][index - self.offsets[i]]


# -- the same in worker processes -------------------------------------------------------------------
def _handle(venv: VecEnv, cmd: str, data: Any) -> Any:
    """One command of the SubprocAgentVecEnv protocol, run on the VecEnv that serves it."""
    if cmd == "step":
        venv.step_async(data)
        obs, rews, dones, infos = venv.step_wait()
        return obs, rews, dones, infos, {int(i): venv.reset_infos[i] for i in np.flatnonzero(dones)}
    if cmd == "reset":
        venv._seeds, venv._options = data
        return venv.reset(), venv.reset_infos
    if cmd == "get_attr":
        return venv.get_attr(*data)
    if cmd == "set_attr":
        return venv.set_attr(*data)
    if cmd == "env_method":
        name, args, kwargs, idx = data
        return venv.env_method(name, *args, indices=idx, **kwargs)
    if cmd == "env_is_wrapped":
        return venv.env_is_wrapped(*data)
    if cmd == "get_images":
        return venv.get_images()
    if cmd == "close":
        return venv.close()
    raise ValueError(f"unknown command {cmd!r}")


def _worker(remote, parent_remote, venv_fn_wrapper) -> None:
    parent_remote.close()
    try:
        venv = venv_fn_wrapper.var()
        remote.send((True, (venv.num_envs, venv.observation_space, venv.action_space)))
    except BaseException:
        remote.send((False, traceback.format_exc()))
        return
    while True:
        try:
            cmd, data = remote.recv()
        except EOFError:
            break
        try:
            remote.send((True, _handle(venv, cmd, data)))
        except BaseException:
            remote.send((False, traceback.format_exc()))
        if cmd == "close":
            break
    remote.close()


class _InProcess:
    """The ``send``/``recv`` end of a VecEnv that lives in this process: ``send`` runs the command
    (so, sent last, it overlaps with the workers' steps) and ``recv`` returns its reply."""

    def __init__(self, venv_fn: Callable[[], VecEnv]) -> None:
        self.venv = venv_fn()
        self._reply: Any = (True, (self.venv.num_envs, self.venv.observation_space, self.venv.action_space))

    def send(self, message: tuple[str, Any]) -> None:
        cmd, data = message
        try:
            self._reply = (True, _handle(self.venv, cmd, data))
        except BaseException:
            self._reply = (False, traceback.format_exc())

    def recv(self) -> Any:
        reply, self._reply = self._reply, None
        return reply

    def close(self) -> None:
        pass


class SubprocAgentVecEnv(VecEnv):
    """Several VecEnvs (typically ``AgentVecEnv``s), each in its own process, as one VecEnv.

    ``venv_fns`` are zero-argument callables that build a VecEnv; they are cloudpickled to the
    workers and called there (the envs themselves are never pickled). Slots are the workers'
    slots in order; ``seed``/``reset`` hand each worker its slots' seeds, so with
    ``AgentVecEnv`` workers the env seeds are the same as in one process. Errors in a worker are
    raised here as ``RuntimeError`` with the worker's traceback. ``start_method`` defaults to
    ``forkserver`` where available (as SB3's SubprocVecEnv), else ``spawn``.

    ``in_main=True`` runs the *last* VecEnv in this process instead of a worker: its step runs
    while the workers step theirs, so N VecEnvs use N processes, not N + 1, and the main process
    does useful work instead of waiting for a pipe. Measured on the 2-core VM (hard tier, N = 10,
    zero actions, env stepping only): one process 15.4k agent-steps/s with 8 envs; two processes
    with 4 envs each 20.0k (two workers) and 20.7k (``in_main``); with 2 envs each no gain at all
    (11.8k vs 12.9k for 4 envs in one process): a pipe round trip costs ~0.3-0.6 ms here (vCPU
    wake-ups), so each process needs several envs per step to pay for it. PPO's own update runs in
    the main process and is about half of the training time, so ``train.py`` gains less.
    """

    def __init__(self, venv_fns: Sequence[Callable[[], VecEnv]], start_method: str | None = None,
                 in_main: bool = False) -> None:
        if not venv_fns:
            raise ValueError("SubprocAgentVecEnv needs at least one VecEnv factory")
        if start_method is None:
            start_method = "forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn"
        ctx = mp.get_context(start_method)
        self.remotes: list[Any] = []
        self.processes = []
        self.closed = False
        remote_fns = list(venv_fns[:-1]) if in_main else list(venv_fns)
        for fn in remote_fns:
            remote, work_remote = ctx.Pipe()
            p = ctx.Process(target=_worker, args=(work_remote, remote, CloudpickleWrapper(fn)), daemon=True)
            p.start()
            work_remote.close()
            self.remotes.append(remote)
            self.processes.append(p)
        if in_main:
            self.remotes.append(_InProcess(venv_fns[-1]))
        infos = [self._recv(r) for r in self.remotes]
        counts = [n for n, _, _ in infos]
        obs_space, act_space = infos[0][1], infos[0][2]
        for n, o, a in infos:
            if o != obs_space or a != act_space:
                self.close()
                raise ValueError(f"workers have different spaces: {o} / {a} vs {obs_space} / {act_space}")
        self.offsets = np.cumsum([0] + counts).tolist()
        self._waiting = False
        super().__init__(self.offsets[-1], obs_space, act_space)

    def _recv(self, remote) -> Any:
        ok, payload = remote.recv()
        if not ok:
            raise RuntimeError(f"a SubprocAgentVecEnv worker failed:\n{payload}")
        return payload

    def _split(self, indices: VecEnvIndices) -> list[tuple[int, list[int], list[int]]]:
        """(worker, local slot indices, positions in the index list) per targeted worker."""
        groups: dict[int, tuple[list[int], list[int]]] = {}
        for pos, slot in enumerate(self._get_indices(indices)):
            w = int(np.searchsorted(self.offsets, slot, side="right") - 1)
            loc, poss = groups.setdefault(w, ([], []))
            loc.append(slot - self.offsets[w])
            poss.append(pos)
        return [(w, loc, poss) for w, (loc, poss) in groups.items()]

    def _call(self, cmd: str, indices: VecEnvIndices, make_data: Callable[[list[int]], Any]) -> list[Any]:
        groups = self._split(indices)
        for w, loc, _ in groups:
            self.remotes[w].send((cmd, make_data(loc)))
        out: list[Any] = [None] * sum(len(p) for _, _, p in groups)
        for w, _, poss in groups:
            result = self._recv(self.remotes[w])
            if result is not None:
                for pos, value in zip(poss, result):
                    out[pos] = value
        return out

    def reset(self):
        for w, remote in enumerate(self.remotes):
            lo, hi = self.offsets[w], self.offsets[w + 1]
            remote.send(("reset", (self._seeds[lo:hi], self._options[lo:hi])))
        obs = []
        for w, remote in enumerate(self.remotes):
            o, infos = self._recv(remote)
            obs.append(o)
            self.reset_infos[self.offsets[w]:self.offsets[w + 1]] = infos
        self._reset_seeds()
        self._reset_options()
        return np.concatenate(obs)

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions)
        for w, remote in enumerate(self.remotes):
            remote.send(("step", actions[self.offsets[w]:self.offsets[w + 1]]))
        self._waiting = True

    def step_wait(self) -> VecEnvStepReturn:
        results = [self._recv(r) for r in self.remotes]
        self._waiting = False
        obs, rews, dones, infos, reset_infos = zip(*results)
        for w, part in enumerate(reset_infos):  # the reset infos of the workers' auto-resets
            for i, info in part.items():
                self.reset_infos[self.offsets[w] + i] = info
        return (np.concatenate(obs), np.concatenate(rews).astype(np.float32), np.concatenate(dones).astype(bool),
                [i for part in infos for i in part])

    def close(self) -> None:
        if self.closed:
            return
        if self._waiting:
            for r in self.remotes:
                try:
                    r.recv()
                except EOFError:
                    pass
        for r in self.remotes:
            try:
                r.send(("close", None))
                r.recv()
            except (BrokenPipeError, EOFError, OSError):
                pass
        for p in self.processes:
            p.join(timeout=10)
            if p.is_alive():
                p.terminate()
        self.closed = True

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._call("get_attr", indices, lambda loc: (attr_name, loc))

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        self._call("set_attr", indices, lambda loc: (attr_name, value, loc))

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        return self._call("env_method", indices, lambda loc: (method_name, method_args, method_kwargs, loc))

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return self._call("env_is_wrapped", indices, lambda loc: (wrapper_class, loc))

    def get_images(self) -> Sequence[np.ndarray | None]:
        for r in self.remotes:
            r.send(("get_images", None))
        return [img for r in self.remotes for img in self._recv(r)]
