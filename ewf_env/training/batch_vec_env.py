"""Stable-Baselines3 directly on the batched core: K fields stepped at once, one slot per UAV.

    from ewf_env.core.wrappers import FormationEnvFactory
    from ewf_env.suite import SuiteFieldSampler
    make = FormationEnvFactory(action_repeat=5, observation_frame="body")
    fields = [SuiteFieldSampler("open", "train", n_uavs=n, stop=95_000) for n in (5, 6, 7, 8)]
    venv = BatchAgentVecEnv(make, fields)         # 4 fields, 26 slots, one FieldBatch

``BatchAgentVecEnv`` keeps ``AgentVecEnv``'s contract to the letter (``ewf_env.training.vec_env``:
slots, a new field every episode from ``scenario_fns``, the episode cut when a UAV leaves,
seeding, infos with ``TimeLimit.truncated``, ``terminal_observation``, ``episode_cut``,
``is_success``, ``uav_success``) and the factory's wrappers (``ZeroScaleResidual``,
``HeadingOffsetReward``, ``ActionRepeat``), but steps every field in one ``core.batch.FieldBatch``
instead of one ``EWFFormationEnv`` after another: fed the same actions, both give the same
observations, rewards, dones and infos bit for bit (tests/test_batch_vec_env.py). The action
repeat runs on the batch: a field where a UAV left stops (``FieldBatch.step(hold=...)``) while
the others finish their held steps, as each env's ``ActionRepeat`` would.

Differences: ``env_method`` and ``set_attr`` are not supported (there is no env object per
field; they raise and say so); ``get_attr`` reads the batch's field of each slot
(``scenario``, ``n``, ``episode_seed``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..core.batch import FieldBatch, norm
from ..core.formation_env import agent_infos
from ..core.outcome import episode_success, uav_success
from ..core.rewards import REWARD_TERMS
from ..core.scenario import load_scenario
from ..guidance.dynamics import wrap_angle
from .optional import train_extra

with train_extra("ewf_env.training.batch_vec_env (BatchAgentVecEnv)"):
    from stable_baselines3.common.vec_env import VecEnv
    from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn


class BatchAgentVecEnv(VecEnv):
    """K fields of one ``FieldBatch`` as an SB3 VecEnv with one slot per UAV (module docstring).

    Args:
        factory: a ``core.wrappers.FormationEnvFactory`` (its scenario overrides, action repeat
            and probe target are applied here).
        scenario_fns: one callable ``episode_seed -> scenario`` per field (a new field every
            episode, e.g. ``SuiteFieldSampler``), or one scenario per field (always that field).
    """

    def __init__(self, factory, scenario_fns: Sequence[Callable[[int], Any] | Any]) -> None:
        if not scenario_fns:
            raise ValueError("BatchAgentVecEnv needs at least one field")
        self.factory = factory
        self.repeat = int(factory.action_repeat)
        self.probe_target = factory.probe_target
        self.scenario_fns = [f if callable(f) else None for f in scenario_fns]
        self._fixed = [None if callable(f) else f for f in scenario_fns]
        first = [self._load(k, 0) for k in range(len(scenario_fns))]
        self.core = FieldBatch(first)
        self.slots = [s.n_uavs for s in first]  # fixed for the life of the VecEnv, as SB3 needs
        sc = first[0]
        self._keep = np.array([sc.residual_heading_scale != 0.0, sc.residual_speed_scale != 0.0])
        self._zero_scale = sc.action_mode == "residual" and not self._keep.all()
        if self.probe_target is not None and (sc.action_mode != "residual" or sc.residual_heading_scale == 0.0):
            raise ValueError("the heading-offset probe needs action_mode='residual' and residual_heading_scale > 0")
        self.offsets = np.cumsum([0] + self.slots).tolist()
        K, N = self.core.E, self.core.N
        self._rows = np.concatenate([k * N + np.arange(n) for k, n in enumerate(self.slots)])  # slot -> row
        self._slot_env = np.repeat(np.arange(K), self.slots)
        self._rngs = [np.random.default_rng() for _ in range(K)]
        self.episode_seeds: list[int | None] = [None] * K
        self._actions: np.ndarray | None = None
        obs_space = self.core.layout.space()
        from gymnasium import spaces

        super().__init__(self.offsets[-1], obs_space, spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32))
        self._obs = np.zeros((self.num_envs,) + obs_space.shape, dtype=obs_space.dtype)

    def to_slots(self, per_uav: np.ndarray) -> np.ndarray:
        """The rows of a per-UAV array of the batch, (E * N, ...) in ``core``'s field-major order,
        as the (num_envs, ...) array of this VecEnv's sub-envs (padding UAVs dropped)."""
        return per_uav[self._rows]

    def _load(self, k: int, episode_seed: int):
        scenario = self._fixed[k] if self.scenario_fns[k] is None else self.scenario_fns[k](episode_seed)
        return load_scenario(scenario, **self.factory.overrides)

    # -- episodes ----------------------------------------------------------------------------------
    def _start(self, fields: list[int], seeds: list[int | None]) -> None:
        """New episodes of ``fields`` (a new field each where there is a scenario_fn), as
        ``AgentVecEnv._start_episode``: the episode seed is drawn from the field's generator."""
        core, episode = self.core, []
        for k, seed in zip(fields, seeds):
            if self.scenario_fns[k] is not None:
                seed = int(self._rngs[k].integers(2**31 - 1))
                sc = self._load(k, seed)
                if sc.n_uavs != self.slots[k]:
                    raise ValueError(
                        f"field {k}: the scenario of episode seed {seed} has {sc.n_uavs} UAVs, but this field's "
                        f"slots were built for {self.slots[k]} (num_envs is fixed): draw fields with a fixed "
                        f"number of UAVs, e.g. SuiteFieldSampler(tier, split, n_uavs={self.slots[k]})"
                    )
                core.set_scenario(k, sc)
            self.episode_seeds[k] = seed
            episode.append(seed)
        core.reset_fields(fields, episode)
        obs = core.observe()
        e = core.expert
        err = norm(core.perception.to_formation)
        zeros = np.zeros(len(obs))
        no_contact = np.zeros(len(obs), dtype=bool)
        for k in fields:
            lo, rows = self.offsets[k], self._rows[self.offsets[k] : self.offsets[k + 1]]
            self._obs[lo : lo + len(rows)] = obs[rows]
            self.reset_infos[lo : lo + len(rows)] = agent_infos(
                rows.tolist(),
                dict.fromkeys(REWARD_TERMS, zeros),
                e.heading,
                e.speed,
                e.e_uav,
                e.case,
                e.heading,
                e.speed,
                err,
                no_contact,
                None,
                None,
            )

    def reset(self):
        K = self.core.E
        seeds = [self._seeds[self.offsets[k]] for k in range(K)]
        for k, seed in enumerate(seeds):
            if seed is not None:
                self._rngs[k] = np.random.default_rng(seed)
        self._start(list(range(K)), seeds)
        self._reset_seeds()
        self._reset_options()
        return self._obs.copy()

    # -- stepping ----------------------------------------------------------------------------------
    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        actions, self._actions = self._actions, None
        if actions is None:
            raise RuntimeError("step_wait() without step_async()")
        core, K, N = self.core, self.core.E, self.core.N
        act = np.zeros((K * N, 2))
        act[self._rows] = np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0)
        if self._zero_scale:  # ZeroScaleResidual: the env's exact path for a zero-scale component
            act = np.where(self._keep, act, 0.0).astype(np.float32).astype(float)
        act = act.reshape(K, N, 2)
        hold = np.zeros(K, dtype=bool)
        total = np.zeros((K, N))
        terms_sum = {t: np.zeros((K, N)) for t in REWARD_TERMS}
        last: dict[str, Any] = {}
        alive_before = core.alive.copy()
        for _ in range(self.repeat):
            live = core.alive.copy()
            out = core.step(act, hold)
            reward = out["reward"] if self.probe_target is None else self._probe_reward(out)
            go = ~hold[:, None]
            total = np.where(go, total + reward, total)
            for t in REWARD_TERMS:
                terms_sum[t] = np.where(go, terms_sum[t] + out["terms"][t], terms_sum[t])
            for key in ("obs", "terminated", "truncated", "collided", "heading_cmd", "speed_cmd", "formation_error"):
                last[key] = out[key] if key not in last else np.where(_expand(go, out[key]), out[key], last[key])
            for key in ("touch_uu", "touch_uo"):
                last[key] = out[key] if key not in last else np.where(go[..., None], out[key], last[key])
            exp = out["expert"]
            for key, value in (
                ("heading", exp.heading),
                ("speed", exp.speed),
                ("e_uav", exp.e_uav),
                ("case", exp.case),
            ):
                value = value.reshape(K, N)
                last[key] = value if key not in last else np.where(go, value, last[key])
            left = (live & (out["terminated"] | out["truncated"])).any(axis=1) & ~hold
            hold = hold | left
            if hold.all():
                break
        return self._finish(last, total, terms_sum, hold, alive_before)

    def _probe_reward(self, out: dict) -> np.ndarray:
        """``HeadingOffsetReward``: -|heading residual flown - target|."""
        exp = out["expert"].heading.reshape(out["heading_cmd"].shape)
        delta = wrap_angle(out["heading_cmd"] - exp) / self.core.sc.residual_heading_scale
        return -np.abs(delta - self.probe_target)

    def _finish(self, last, total, terms_sum, ended, alive_before) -> VecEnvStepReturn:
        core = self.core
        n = self.num_envs
        rewards = np.zeros(n, dtype=np.float32)
        dones = np.zeros(n, dtype=bool)
        infos: list[dict] = [{} for _ in range(n)]
        flat = {k: v.reshape(-1, *v.shape[2:]) for k, v in last.items()}
        terms = {t: v.reshape(-1) for t, v in terms_sum.items()}
        total = total.reshape(-1)
        obs_rows = flat["obs"]
        done_fields = []
        for k in range(core.E):
            lo, rows = self.offsets[k], self._rows[self.offsets[k] : self.offsets[k + 1]]
            cut = bool(ended[k])
            if cut:
                m = self.slots[k]
                err = core.goal_error[k, :m] if core.goal_error_set[k] else None
                flags = uav_success(bool(core.goal_reached[k]), core.contact[k, :m], core.intrusion[k, :m], err)
                success = episode_success(flags)
                done_fields.append(k)
            row_infos = agent_infos(
                rows.tolist(),
                terms,
                flat["heading"],
                flat["speed"],
                flat["e_uav"],
                flat["case"],
                flat["heading_cmd"],
                flat["speed_cmd"],
                flat["formation_error"],
                flat["collided"],
                flat["touch_uu"],
                flat["touch_uo"],
            )
            for j, (r, info) in enumerate(zip(rows, row_infos)):
                s = lo + j
                rewards[s] = total[r]
                if cut:
                    terminated = bool(flat["terminated"][r])
                    truncated = bool(flat["truncated"][r]) or not terminated
                    info["TimeLimit.truncated"] = truncated and not terminated
                    info["terminal_observation"] = np.array(obs_rows[r])
                    info["episode_cut"] = not (flat["terminated"][r] or flat["truncated"][r])
                    info["is_success"] = success
                    info["uav_success"] = bool(flags[j])
                    dones[s] = True
                else:
                    info["TimeLimit.truncated"] = False
                    self._obs[s] = obs_rows[r]
                infos[s] = info
        if done_fields:
            self._start(done_fields, [None] * len(done_fields))
        return self._obs.copy(), rewards, dones, infos

    # -- VecEnv API, the rest ------------------------------------------------------------------------
    def close(self) -> None:
        self.core.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        def value(k: int) -> Any:
            if attr_name == "scenario":
                return self.core.scenarios[k]
            if attr_name == "n":
                return self.slots[k]
            if attr_name == "episode_seed":
                return self.episode_seeds[k]
            if attr_name == "render_mode":
                return None
            raise AttributeError(f"BatchAgentVecEnv.get_attr knows 'scenario', 'n', 'episode_seed', not {attr_name!r}")

        return [value(int(self._slot_env[s])) for s in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise NotImplementedError("BatchAgentVecEnv has no env per field to set attributes on: use AgentVecEnv")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        raise NotImplementedError("BatchAgentVecEnv has no env per field to call methods of: use AgentVecEnv")

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


def _expand(go: np.ndarray, value: np.ndarray) -> np.ndarray:
    return go.reshape(go.shape + (1,) * (value.ndim - 2))
