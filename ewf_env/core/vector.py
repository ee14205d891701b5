"""The batched core as Gymnasium vector envs (``gymnasium.vector.VectorEnv``), two shapes of one engine.

    from ewf_env import vector_env, uav_slot_env
    venv = vector_env("paper", num_envs=8)            # E fields: obs (E, N, obs_dim), actions (E, N, 2)
    slots = uav_slot_env("open", num_envs=64)         # 64 UAV sub-envs: obs (64, obs_dim), actions (64, 2)
    slots = gymnasium.make_vec("ewf/UAVSlots-v0", num_envs=64, vectorization_mode="vector_entry_point")

Both are presenters of ``core.episodes.EpisodeBatch``: the episode rules (action repeat, the
zero-scale mask, the probe, the episode end, success, auto-reset, field streams) live there.

**Auto-reset**: ``metadata["autoreset_mode"]`` is ``AutoresetMode.NEXT_STEP`` by default,
Gymnasium's default and the mode its vector wrappers (``RecordEpisodeStatistics`` counts the step
after an episode's end as the reset) and RLlib's env runners assume: the step after a sub-env's
episode ended returns its first observation, reward 0 and no flags, and ignores its action. A
field that waits for its reset is held for that step (it costs one held row of the batch).
``autoreset_mode=AutoresetMode.SAME_STEP`` resets at once (SB3's rule) and returns the last
observation in ``infos["final_obs"]`` (an object array, ``infos["_final_obs"]`` the mask) and the
last step's infos in ``infos["final_info"]``; the top-level infos of those sub-envs are then the
new episode's reset infos, as Gymnasium's ``SyncVectorEnv`` does. ``DISABLED`` (TorchRL's
``GymWrapper`` prefers it) holds a field that ended until ``reset(options={"reset_mask": m})``
starts it again. Every mode gives every field the same transitions (tests/test_episodes.py).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .actions import _REAL_KINDS
from .episodes import NUMBER_INFOS, AgentInfo, EpisodeBatch, EpisodeStep
from .scenario import Scenario, ScenarioError, load_scenario

RENDER_FPS = 50  # one frame per 0.02 s step: videos play in real time


def _info_arrays(info: AgentInfo, pick=None, numeric: bool = False) -> dict[str, Any]:
    """An ``AgentInfo`` as Gymnasium infos (a dict of arrays), rows taken by ``pick`` (default all);
    ``numeric``: the reward terms as flat ``reward_<term>`` arrays instead of a nested dict."""

    def take(a):
        return a if pick is None else pick(a)

    terms = {k: take(v) for k, v in info.reward_terms.items()}
    out: dict[str, Any] = {f"reward_{k}": v for k, v in terms.items()} if numeric else {"reward_terms": terms}
    for key in NUMBER_INFOS:
        out[key] = take(getattr(info, key))
    out["collided"] = take(info.collided)
    return out


def _same_step_infos(infos: dict, done: np.ndarray, last_obs: np.ndarray, fresh: dict) -> dict:
    """``SAME_STEP`` infos, as ``SyncVectorEnv`` gives them: for the sub-envs ``done`` (bool over
    the sub-envs) the last observation under ``final_obs`` (an object array) and the step's infos
    under ``final_info``, with the new episodes' reset infos (``fresh``) at the top level."""
    final = np.full(len(done), None, dtype=object)
    for j in np.nonzero(done)[0]:
        final[j] = last_obs[j]

    def pick(new: np.ndarray, old: np.ndarray) -> np.ndarray:
        return np.where(done.reshape(done.shape + (1,) * (new.ndim - 1)), new, old)

    merged = {
        key: {k: pick(v, infos[key][k]) for k, v in value.items()}
        if isinstance(value, dict)
        else pick(value, infos[key])
        for key, value in fresh.items()
    }
    return {
        **infos,
        **merged,
        "final_obs": final,
        "_final_obs": done.copy(),
        "final_info": infos,
        "_final_info": done.copy(),
    }


def _check_actions(actions: Any, shape: tuple[int, ...], active: np.ndarray, where, clip: bool = False) -> np.ndarray:
    """``actions`` as float64 of ``shape`` with rows not ``active`` zeroed, or the ValueError naming
    the first bad row (``where(index) -> str``); nothing is changed before this returns. ``clip``:
    finite actions outside [-1, 1] are clipped instead of refused."""
    try:
        arr = np.asarray(actions)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.dtype.kind not in _REAL_KINDS:
        kind = type(actions).__name__ if arr is None else str(arr.dtype)
        raise ValueError(f"actions must be real numbers in an array of shape {shape}, got {kind}")
    if arr.shape != shape:
        raise ValueError(f"actions must have shape {shape} (heading, speed per UAV), got {arr.shape}")
    arr = np.where(active[..., None], arr.astype(float), 0.0)
    # NaN fails every comparison, inf the bound
    bad = ~np.isfinite(arr).all(axis=-1) if clip else ~(np.abs(arr) <= 1.0 + 1e-6).all(axis=-1)
    if bad.any():
        index = tuple(int(v) for v in np.argwhere(bad)[0])
        what = "finite" if not np.isfinite(arr[index]).all() else "in [-1, 1] (the action space)"
        raise ValueError(f"action of {where(index)} must be {what}, got {arr[index].tolist()}")
    return np.clip(arr, -1.0, 1.0)


def _seeds(seed: int | Sequence[int | None] | None, count: int, firsts: Sequence[int]) -> list[int | None]:
    """Per-field seeds from Gymnasium's ``reset(seed=...)``: an int s seeds sub-env i with s + i (a
    field with the seed of its first sub-env, ``firsts``), a sequence gives one per sub-env."""
    if seed is None:
        return [None] * len(firsts)
    if isinstance(seed, (int, np.integer)) and not isinstance(seed, bool):
        return [int(seed) + f for f in firsts]
    if isinstance(seed, (str, bytes)) or not isinstance(seed, Sequence):
        raise ValueError(f"seed must be an int, None or a sequence of {count} seeds, got {seed!r}")
    seeds = list(seed)
    if len(seeds) != count:
        raise ValueError(f"seed must be an int, None or a sequence of {count} seeds, got {len(seeds)}")
    return [seeds[f] for f in firsts]


class _BatchVectorEnv(VectorEnv):
    """What both vector views share: the episode batch, reset, render, close."""

    episodes: EpisodeBatch
    _closed = True  # until _setup: a constructor that failed has nothing to close

    def _setup(self, render_mode: str | None, numeric_infos: bool) -> None:
        self.numeric_infos = bool(numeric_infos)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self._closed = False
        self.last_step: EpisodeStep | None = None  # the engine's typed result of the last step

    @property
    def autoreset_mode(self) -> AutoresetMode:
        """As ``SyncVectorEnv.autoreset_mode`` (TorchRL's ``GymWrapper`` reads it)."""
        return self.episodes.autoreset_mode

    @property
    def core(self):
        """The ``core.batch.FieldBatch`` underneath."""
        return self.episodes.core

    @property
    def scenarios(self) -> list[Scenario]:
        return self.episodes.core.scenarios

    def _check_open(self, call: str) -> None:
        if self._closed:
            raise RuntimeError(f"{call}() after close(): create a new vector env")
        if call == "step" and not self.episodes.started:
            raise RuntimeError("step() before reset(): call reset() first")

    def _reset(self, seed, options: dict | None, field_of: np.ndarray, firsts: list[int]) -> np.ndarray:
        """Start every field, or with ``options["reset_mask"]`` (num_envs,) bool the fields of the
        sub-envs it marks (Gymnasium's partial reset, for ``autoreset_mode=DISABLED``)."""
        seeds = _seeds(seed, self.num_envs, firsts)
        mask = None if not options else options.get("reset_mask")
        if mask is None:
            return self.episodes.reset(seeds)
        mask = np.asarray(mask)
        if mask.dtype != bool or mask.shape != (self.num_envs,):
            raise ValueError(f"options['reset_mask'] must be a bool array of shape ({self.num_envs},), got {mask!r}")
        fields = np.unique(field_of[mask]).tolist()
        if (mask != np.isin(field_of, fields)).any():
            raise ValueError("options['reset_mask'] must mark every sub-env of a field or none (a field resets whole)")
        return self.episodes.reset([seeds[e] for e in fields], fields)

    def render(self) -> tuple[np.ndarray, ...] | None:
        """One (H, W, 3) frame per field (``render_mode="rgb_array"``), as ``EWFFormationEnv.render``."""
        self._check_open("render")
        if self.render_mode is None:
            return None
        if not self.episodes.started:
            raise RuntimeError("render() before reset(): call reset() first")
        from .render import render_frame

        core = self.episodes.core
        core.ensure_world()
        return tuple(render_frame(core, e) for e in range(core.E))

    def close(self, **kwargs: Any) -> None:
        if not self._closed:
            self.episodes.close()
        self._closed = True


class VectorFormationEnv(_BatchVectorEnv):
    """E fields of ``EWFFormationEnv``, each a sub-env of a Gymnasium ``VectorEnv`` (``ewf_env.vector_env``).

    Each field is what ``EWFFormationEnv(scenario_e)`` is (the same dynamics, rewards, episode end:
    UAVs leave one by one, the episode ends when none is left) and flies bit for bit as that env
    does alone, auto-resets included (tests/test_vector_env.py). The fields may differ in geometry,
    UAV count and obstacle count (``core.batch``: which fields can share a batch, the padding rule).

    **Spaces**: ``single_observation_space`` ``Box`` (N, obs_dim), ``single_action_space``
    ``Box(-1, 1, (N, 2))``, N the largest UAV count; row i is ``uav_i``; the rows of a field with
    fewer UAVs are padding (never active; their observation is zeros moved into the bounds). ``observation_space`` and
    ``action_space`` are their batches over E.

    **step(actions)**: ``actions`` (E, N, 2) real numbers in [-1, 1] for every active row
    (``infos["active"]``); other rows are ignored, NaN included. Returns ``obs`` (E, N, obs_dim)
    float32, ``rewards`` (E,) the field's team reward (the sum over the UAVs that acted),
    ``terminations`` / ``truncations`` (E,) (the field's episode ended: truncated when a UAV
    reached ``max_cycles`` in its last step, else terminated), ``infos``.

    **Infos** (dicts of arrays): ``uav_reward``, ``uav_terminated``, ``uav_truncated`` (E, N), each
    UAV's own; ``active`` (E, N) the rows that act next; ``n_uavs`` (E,); the per-agent infos of
    ``EWFFormationEnv`` as (E, N) arrays (``reward_terms`` {term: (E, N)}, ``expert_heading``,
    ``expert_speed``, ``ewf``, ``speed_case``, ``heading_cmd``, ``speed_cmd``,
    ``formation_error``, ``collided``); at an episode end ``uav_success`` (E, N) and
    ``episode_success`` (E,) (``core.outcome``), masked by ``_uav_success`` / ``_episode_success``.
    **reset(seed)**: an int s seeds field e with s + e; a sequence of E seeds, one each.

    **Bad input**: actions of another shape, dtype or range raise ``ValueError`` naming the field
    and UAV and change nothing; a scenario that is invalid or cannot share the batch raises
    ``ScenarioError`` naming its index.
    """

    metadata = {
        "name": "ewf_formation_vector_v2",
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": ["rgb_array"],
        "render_fps": RENDER_FPS,
    }

    def __init__(
        self,
        scenarios: Sequence[Scenario | str | dict],
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        numeric_infos: bool = False,
    ) -> None:
        self.episodes = EpisodeBatch(list(scenarios), cut="last", autoreset_mode=autoreset_mode)
        self.metadata = dict(self.metadata, autoreset_mode=self.episodes.autoreset_mode)
        core = self.episodes.core
        self.num_envs, self.n_uavs = core.E, core.N
        one = core.layout.space()
        self.single_observation_space = spaces.Box(
            np.broadcast_to(one.low, (core.N, *one.shape)).copy(),
            np.broadcast_to(one.high, (core.N, *one.shape)).copy(),
            dtype=one.dtype,
        )
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(core.N, 2), dtype=np.float32)
        self._setup(render_mode, numeric_infos)

    @property
    def active(self) -> np.ndarray:
        return self.episodes.active

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict | None = None):
        self._check_open("reset")
        obs = self._reset(seed, options, np.arange(self.num_envs), list(range(self.num_envs)))
        infos = _info_arrays(AgentInfo.at_reset(self.core), numeric=self.numeric_infos)
        infos.update(active=self.active.copy(), n_uavs=self.core.geometry.n.copy())
        return obs, infos

    def step(self, actions: Any):
        self._check_open("step")
        E, N = self.num_envs, self.n_uavs
        action = _check_actions(actions, (E, N, 2), self.active, lambda ix: f"field {ix[0]}, uav_{ix[1]}")
        s = self.last_step = self.episodes.step(action)
        truncations = s.ended & (s.truncated & s.acted).any(axis=1)
        terminations = s.ended & ~truncations
        infos = _info_arrays(s.info, numeric=self.numeric_infos)
        infos.update(
            uav_reward=s.reward,
            uav_terminated=s.terminated,
            uav_truncated=s.truncated,
            active=s.active,
            n_uavs=self.core.geometry.n.copy(),
            uav_success=s.uav_success,
            _uav_success=s.ended.copy(),
            episode_success=s.episode_success,
            _episode_success=s.ended.copy(),
        )
        if self.episodes.autoreset_mode == AutoresetMode.SAME_STEP and s.ended.any():
            assert s.start_info is not None
            infos = _same_step_infos(
                infos, s.ended, s.final_obs, _info_arrays(s.start_info, numeric=self.numeric_infos)
            )
        return s.obs, s.reward.sum(axis=1), terminations, truncations, infos


class UAVSlotVectorEnv(_BatchVectorEnv):
    """Every UAV of K fields one sub-env of a Gymnasium ``VectorEnv`` (``ewf_env.uav_slot_env``).

    One policy shared by all UAVs, as train.py trains: sub-env j is one UAV (``slot_field[j]``,
    ``slot_uav[j]``) of one field, fields stepped together in one ``core.batch.FieldBatch``.

    Args:
        fields: one per field: a scenario, or ``episode_seed -> scenario`` (a new field every
            episode, e.g. ``ewf_env.suite.SuiteFieldSampler``; it must keep the field's UAV count,
            since a vector env has a fixed number of sub-envs).
        action_repeat: env steps (0.02 s) each action is held for; a step of this env is a decision.
        probe_target: the learnability probe's reward instead of the env's (``core.episodes``).
        autoreset_mode: see the module docstring.
        numeric_infos: the reward terms as flat ``reward_<term>`` infos (no nested dict), as
            the PettingZoo env's ``numeric_infos``: TorchRL's ``GymWrapper`` needs it.
        clip_actions: finite actions outside [-1, 1] are clipped instead of refused (a
            Gaussian policy's samples; RLlib's runners use it in place of their own clipping).
        infos: False: empty infos, for a client that reads none (RLlib's runner turns every key
            into K dicts per step and stores them in its episodes); the typed result stays in
            ``last_step``. Not with ``SAME_STEP``, whose last observations are infos.
        overrides: scenario fields every field gets.

    **What a slot does when its UAV leaves before its field ends**: it does not. A UAV that
    touches something, or the goal, or ``max_cycles``, ends its field's episode for every slot of
    that field in the same step (``EpisodeBatch(cut="first")``): the UAV that left gets its own
    flags (``terminated`` for a contact or the goal, ``truncated`` at ``max_cycles``); the other
    slots of the field are *cut*: ``truncated=True`` and ``infos["episode_cut"]``, so a learner
    bootstraps their value as at a time limit; all reset together. A vector env has no notion of
    an inactive sub-env, so the alternative (a slot that goes on with dummy transitions) would
    train the policy and the critic on actions with no effect. What it gives up is the rest of an
    episode that has already failed (any contact fails it). The transitions are those of
    ``training.batch_vec_env.BatchAgentVecEnv``, SB3's view of this env.

    **Spaces**: ``single_observation_space`` the env's per-UAV ``Box`` (obs_dim,),
    ``single_action_space`` ``Box(-1, 1, (2,))``. **Rewards** (K,) per UAV, summed over the held
    steps. **reset(seed)**: an int s seeds slot j with s + j, so a field with the seed of its
    first slot (SB3's rule); a stream field draws each episode's seed from that generator.

    **Infos** (dicts of arrays over the K slots): the per-agent infos (``reward_terms``
    {term: (K,)}, ``expert_heading``, ``expert_speed``, ``ewf``, ``speed_case``, ``heading_cmd``,
    ``speed_cmd``, ``formation_error``, ``collided``), ``episode_cut`` (K,), and at an episode end
    ``uav_success`` and ``episode_success`` (K,) masked by ``_uav_success`` / ``_episode_success``.
    """

    metadata = {
        "name": "ewf_uav_slots_v0",
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "render_modes": ["rgb_array"],
        "render_fps": RENDER_FPS,
    }

    def __init__(
        self,
        fields: Sequence[Any],
        action_repeat: int = 1,
        probe_target: float | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        numeric_infos: bool = False,
        clip_actions: bool = False,
        infos: bool = True,
        **overrides: Any,
    ) -> None:
        self.clip_actions, self.infos = bool(clip_actions), bool(infos)
        if not self.infos and AutoresetMode(autoreset_mode) == AutoresetMode.SAME_STEP:
            raise ValueError("infos=False drops the last observations SAME_STEP gives in infos: use NEXT_STEP")
        self.episodes = EpisodeBatch(
            list(fields),
            overrides=overrides,
            action_repeat=action_repeat,
            probe_target=probe_target,
            cut="first",
            autoreset_mode=autoreset_mode,
            fixed_counts=True,
        )
        self.metadata = dict(self.metadata, autoreset_mode=self.episodes.autoreset_mode)
        core = self.episodes.core
        self.slots = core.geometry.n.tolist()  # UAVs per field, fixed for the life of the env
        self.num_envs = int(sum(self.slots))
        self.offsets = np.cumsum([0] + self.slots).tolist()
        self.slot_field = np.repeat(np.arange(core.E), self.slots)
        self.slot_uav = np.concatenate([np.arange(n) for n in self.slots])
        self.single_observation_space = core.layout.space()
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self._setup(render_mode, numeric_infos)

    def to_slots(self, per_uav: np.ndarray) -> np.ndarray:
        """An (E, N, ...) array of the batch as the (K, ...) array of the slots (padding dropped)."""
        return per_uav[self.slot_field, self.slot_uav]

    def from_slots(self, per_slot: np.ndarray) -> np.ndarray:
        """A (K, ...) array of the slots as the batch's (E, N, ...) array (padding zero)."""
        core = self.core
        out = np.zeros((core.E, core.N, *per_slot.shape[1:]), dtype=per_slot.dtype)
        out[self.slot_field, self.slot_uav] = per_slot
        return out

    @property
    def episode_seeds(self) -> list[int | None]:
        """The episode seed of each field's current episode."""
        return self.episodes.episode_seeds

    def reset(self, *, seed: int | Sequence[int | None] | None = None, options: dict | None = None):
        self._check_open("reset")
        obs = self._reset(seed, options, self.slot_field, self.offsets[:-1])
        if not self.infos:
            return self.to_slots(obs), {}
        return self.to_slots(obs), _info_arrays(AgentInfo.at_reset(self.core), self.to_slots, self.numeric_infos)

    def step(self, actions: Any):
        self._check_open("step")
        K = self.num_envs
        action = _check_actions(actions, (K, 2), np.ones(K, dtype=bool), lambda ix: f"slot {ix[0]}", self.clip_actions)
        s = self.last_step = self.episodes.step(self.from_slots(action))
        t = self.to_slots
        if not self.infos:
            return t(s.obs), t(s.reward), t(s.terminated), t(s.truncated), {}
        infos = _info_arrays(s.info, t, self.numeric_infos)
        done = t(s.ended[:, None] & s.acted)
        infos.update(
            episode_cut=t(s.cut),
            uav_success=t(s.uav_success),
            _uav_success=done,
            episode_success=s.episode_success[self.slot_field],
            _episode_success=done,
        )
        if self.episodes.autoreset_mode == AutoresetMode.SAME_STEP and done.any():
            assert s.start_info is not None
            infos = _same_step_infos(infos, done, t(s.final_obs), _info_arrays(s.start_info, t, self.numeric_infos))
        return t(s.obs), t(s.reward), t(s.terminated), t(s.truncated), infos


# -- constructors ------------------------------------------------------------------------------------
def _load_all(items: list, overrides: dict[str, Any]) -> list[Scenario]:
    loaded = []
    for e, item in enumerate(items):
        try:
            loaded.append(load_scenario(item, **overrides))
        except ScenarioError as err:
            raise ScenarioError(f"field {e}: {err}") from None
    return loaded


def check_num_envs(num_envs: Any) -> int | None:
    if num_envs is None:
        return None
    if isinstance(num_envs, bool) or not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
        raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    return int(num_envs)


def vector_env(
    scenario: str | dict | Scenario | Sequence[str | dict | Scenario] = "paper",
    num_envs: int | None = None,
    autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    render_mode: str | None = None,
    **overrides: Any,
) -> VectorFormationEnv:
    """E fields at once: ``scenario`` one scenario (flown in ``num_envs`` fields, each with its
    own generator) or a list of E; ``overrides`` apply to every field (``load_scenario``)."""
    many = isinstance(scenario, (list, tuple))
    count = check_num_envs(num_envs)
    items = list(scenario) if many else [scenario] * (1 if count is None else count)
    if many and count is not None and count != len(items):
        raise ValueError(f"num_envs={num_envs} but {len(items)} scenarios were given; pass one or the other")
    if not items:
        raise ValueError("vector_env needs at least one field (num_envs >= 1)")
    return VectorFormationEnv(_load_all(items, overrides), autoreset_mode=autoreset_mode, render_mode=render_mode)
