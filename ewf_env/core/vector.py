"""The batched env: E fields stepped at once, arrays in and out (``ewf_env.vector_env``).

from ewf_env import vector_env
from ewf_env.suite import suite_scenario
venv = vector_env([suite_scenario("open", s) for s in range(95_000, 95_064)], k_neighbours=9)
obs, infos = venv.reset(seed=0)                    # (E, N, obs_dim) float32
obs, rew, term, trunc, infos = venv.step(actions)  # actions (E, N, 2); rew, term, trunc (E, N)
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from .actions import _REAL_KINDS
from .batch import FieldBatch
from .outcome import episode_success, uav_success
from .scenario import Scenario, ScenarioError, load_scenario


class VectorFormationEnv:
    """E fields of ``EWFFormationEnv`` stepped together by one ``core.batch.FieldBatch``.

    Each field is what ``EWFFormationEnv(scenario_e)`` is (the same spaces, dynamics, rewards,
    episode end), and flies bit for bit as that env does alone, auto-resets included
    (tests/test_vector_env.py). The fields may differ in geometry, UAV count and obstacle count
    (``core.batch``: which fields can share a batch, and the padding rule).

    **Rows**: N = the largest UAV count; row (e, i) is ``uav_i`` of field e. Rows of a field with
    fewer UAVs are padding, never active.

    **reset(seed=None)** -> ``obs`` (E, N, obs_dim) float32, ``infos``. ``seed`` an int s seeds
    field e with s + e (as Gymnasium's and SB3's vector envs), a sequence of E ints (or None)
    seeds each field; None continues each field's own generator.

    **step(actions)**: ``actions`` (E, N, 2) real numbers in [-1, 1] for every active row
    (``infos["active"]`` of the previous call); other rows are ignored, NaN included. Returns
    ``obs`` (E, N, obs_dim) float32, ``rewards`` (E, N) float64, ``terminations`` and
    ``truncations`` (E, N) bool, ``infos``. Rows not active in this step get reward 0 and False
    flags. A field whose episode ends in this step (no agent left) is **reset at once**: its
    ``obs`` row is the first observation of the next episode (its generator continues), the last
    one is ``infos["final_observation"]``; its rewards and flags are those of the step that ended
    it.

    **Infos**, a dict of arrays: ``active`` (E, N) the rows that act next; ``n_uavs`` (E,);
    after a step also ``reward_terms`` {term: (E, N)}, ``expert_heading``, ``expert_speed``,
    ``ewf``, ``speed_case``, ``heading_cmd``, ``speed_cmd``, ``formation_error``, ``collided``
    (E, N), the per-agent infos of ``EWFFormationEnv`` as arrays; ``episode_end`` (E,) the fields
    reset in this step, with their ``final_observation`` (E, N, obs_dim), ``uav_success`` (E, N)
    and ``episode_success`` (E,) (the harness's definitions, ``core.outcome``; zero elsewhere).

    **Bad input** (the single env's errors, naming the field and UAV): actions of another shape,
    dtype or range raise ``ValueError`` and change no field; a scenario that is invalid or cannot
    share the batch raises ``ScenarioError`` naming its index.
    """

    metadata = {"name": "ewf_formation_vector_v1"}

    def __init__(self, scenarios: Sequence[Scenario]) -> None:
        self.core = FieldBatch(list(scenarios))
        self.num_envs, self.n_uavs = self.core.E, self.core.N
        self.single_observation_space = self.core.layout.space()
        self.single_action_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.active = np.zeros((self.num_envs, self.n_uavs), dtype=bool)
        self._closed = False
        self._started = False

    @property
    def scenarios(self) -> list[Scenario]:
        return self.core.scenarios

    # -- API ---------------------------------------------------------------------------------------
    def reset(self, seed: int | Sequence[int | None] | None = None, options: dict | None = None):
        if self._closed:
            raise RuntimeError("reset() after close(): create a new vector env")
        E = self.num_envs
        if seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None] * E if seed is None else [int(seed) + e for e in range(E)]
        else:
            seeds = list(seed)
            if len(seeds) != E:
                raise ValueError(f"seed must be an int, None or a sequence of {E} seeds, got {len(seeds)}")
        self.core.reset_fields(list(range(E)), seeds)
        self.active = self.core.alive.copy()
        self._started = True
        obs = self._observe()
        return obs, {"active": self.active.copy(), "n_uavs": self.core.n.copy()}

    def step(self, actions: Any):
        if self._closed:
            raise RuntimeError("step() after close(): create a new vector env")
        if not self._started:
            raise RuntimeError("step() before reset(): call reset() first")
        action = self._validate(actions)
        core, E, N = self.core, self.num_envs, self.n_uavs
        out = core.step(action)
        was = self.active
        terminations = out["terminated"] & was
        truncations = out["truncated"] & was
        rewards = np.where(was, out["reward"], 0.0)
        still = was & ~(terminations | truncations)
        ended = ~still.any(axis=1)
        expert = out["expert"]
        infos: dict[str, Any] = {
            "reward_terms": {k: np.where(was, v, 0.0) for k, v in out["terms"].items()},
            "expert_heading": expert.heading.reshape(E, N),
            "expert_speed": expert.speed.reshape(E, N),
            "ewf": expert.e_uav.reshape(E, N),
            "speed_case": expert.case.reshape(E, N),
            "heading_cmd": out["heading_cmd"],
            "speed_cmd": out["speed_cmd"],
            "formation_error": out["formation_error"],
            "collided": out["collided"] & was,
            "episode_end": ended,
            "n_uavs": core.n.copy(),
        }
        obs = out["obs"]
        obs[~core.valid] = 0.0
        final_obs = np.zeros_like(obs)
        success = np.zeros((E, N), dtype=bool)
        done = np.nonzero(ended)[0].tolist()
        if done:
            final_obs[done] = obs[done]
            for e in done:
                n = int(core.n[e])
                err = core.goal_error[e, :n] if core.goal_error_set[e] else None
                success[e, :n] = uav_success(
                    bool(core.goal_reached[e]), core.contact[e, :n], core.intrusion[e, :n], err
                )
            core.reset_fields(done)
            obs = obs.copy()
            obs[done] = self._observe()[done]
            still[done] = core.alive[done]
        infos["final_observation"] = final_obs
        infos["uav_success"] = success
        infos["episode_success"] = np.array(
            [bool(ended[e]) and episode_success(success[e, : core.n[e]]) for e in range(E)], dtype=bool
        )
        self.active = still
        infos["active"] = still.copy()
        return obs, rewards, terminations, truncations, infos

    def _observe(self) -> np.ndarray:
        obs = self.core.observe().reshape(self.num_envs, self.n_uavs, -1)
        obs[~self.core.valid] = 0.0  # padding rows
        return obs

    def close(self) -> None:
        self.core.close()
        self._closed = True

    # -- input checks --------------------------------------------------------------------------------
    def _validate(self, actions: Any) -> np.ndarray:
        """(E, N, 2) float64 actions with inactive rows zeroed, or the error naming what is wrong
        (nothing is changed before this returns)."""
        E, N = self.num_envs, self.n_uavs
        try:
            arr = np.asarray(actions)
        except (TypeError, ValueError):
            arr = None
        if arr is None or arr.dtype.kind not in _REAL_KINDS:
            kind = type(actions).__name__ if arr is None else str(arr.dtype)
            raise ValueError(f"actions must be real numbers in an (E, N, 2) = ({E}, {N}, 2) array, got {kind}")
        if arr.shape != (E, N, 2):
            raise ValueError(
                f"actions must have shape (num_envs, n_uavs, 2) = ({E}, {N}, 2) (heading, speed per UAV), "
                f"got {arr.shape}"
            )
        arr = np.where(self.active[..., None], arr.astype(float), 0.0)
        bad = ~(np.abs(arr) <= 1.0 + 1e-6).all(axis=2)  # NaN fails every comparison, inf the bound
        if bad.any():
            e, i = (int(v) for v in np.argwhere(bad)[0])
            what = "finite" if not np.isfinite(arr[e, i]).all() else "in [-1, 1] (the action space)"
            raise ValueError(f"action of field {e}, uav_{i} must be {what}, got {arr[e, i].tolist()}")
        return np.clip(arr, -1.0, 1.0)


def vector_env(
    scenario: str | dict | Scenario | Sequence[str | dict | Scenario] = "paper",
    num_envs: int | None = None,
    **overrides: Any,
) -> VectorFormationEnv:
    """E fields at once: ``scenario`` one scenario (flown in ``num_envs`` fields, each with its
    own generator) or a list of E; ``overrides`` apply to every field (``load_scenario``)."""
    many = isinstance(scenario, (list, tuple))
    items = list(scenario) if many else [scenario] * (1 if num_envs is None else num_envs)
    if many and num_envs is not None and num_envs != len(items):
        raise ValueError(f"num_envs={num_envs} but {len(items)} scenarios were given; pass one or the other")
    if not items:
        raise ValueError("vector_env needs at least one field (num_envs >= 1)")
    if isinstance(num_envs, bool) or (num_envs is not None and (not isinstance(num_envs, int) or num_envs < 1)):
        raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
    loaded = []
    for e, item in enumerate(items):
        try:
            loaded.append(load_scenario(item, **overrides))
        except ScenarioError as err:
            raise ScenarioError(f"field {e}: {err}") from None
    return VectorFormationEnv(loaded)
