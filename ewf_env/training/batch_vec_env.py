"""Stable-Baselines3 directly on the batched core: SB3's view of ``core.vector.UAVSlotVectorEnv``.

    from ewf_env.core.wrappers import FormationEnvFactory
    from ewf_env.suite import SuiteFieldSampler
    make = FormationEnvFactory(action_repeat=5, observation_frame="body")
    fields = [SuiteFieldSampler("open", "train", n_uavs=n, stop=95_000) for n in (5, 6, 7, 8)]
    venv = BatchAgentVecEnv(make, fields)         # 4 fields, 26 slots, one FieldBatch

The slot env (same-step auto-reset, SB3's rule) does the work; this class only renames: dones,
``infos`` as a list of dicts (the env's per-agent infos plus ``TimeLimit.truncated`` every step;
at an episode end ``terminal_observation``, ``episode_cut``, ``is_success`` and ``uav_success``),
``reset_infos``, SB3's seeding (``seed(s)`` stores ``s + i`` per slot; a field is seeded with the
seed of its first slot). The transitions are ``AgentVecEnv``'s (``ewf_env.training.vec_env``, one
``EWFFormationEnv`` after another, the test oracle), bit for bit (tests/test_batch_vec_env.py).

Differences from ``AgentVecEnv``: ``env_method`` and ``set_attr`` are not supported (there is no
env object per field; they raise and say so); ``get_attr`` reads the batch's field of each slot
(``scenario``, ``n``, ``episode_seed``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium
import numpy as np
from gymnasium.vector import AutoresetMode

from ..core.episodes import AgentInfo
from ..core.vector import UAVSlotVectorEnv
from .optional import train_extra

with train_extra("ewf_env.training.batch_vec_env (BatchAgentVecEnv)"):
    from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

    from .vec_env import SlotVecEnv


class _NoEnvPerField(SlotVecEnv):
    """The VecEnv calls that need an env object per field, which a batch has not."""

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        raise NotImplementedError(f"{type(self).__name__} has no env per field to set attributes on: use AgentVecEnv")

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        raise NotImplementedError(f"{type(self).__name__} has no env per field to call methods of: use AgentVecEnv")

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [False] * len(self._get_indices(indices))


class BatchAgentVecEnv(_NoEnvPerField):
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
        self.slot_env = UAVSlotVectorEnv(
            list(scenario_fns),
            action_repeat=factory.action_repeat,
            probe_target=factory.probe_target,
            autoreset_mode=AutoresetMode.SAME_STEP,
            **factory.overrides,
        )
        self.slots = self.slot_env.slots
        self.offsets = self.slot_env.offsets
        self._cells = list(zip(self.slot_env.slot_field.tolist(), self.slot_env.slot_uav.tolist()))
        super().__init__(
            self.slot_env.num_envs, self.slot_env.single_observation_space, self.slot_env.single_action_space
        )

    @property
    def core(self):
        return self.slot_env.core

    @property
    def episode_seeds(self) -> list[int | None]:
        return self.slot_env.episode_seeds

    def per_slot(self, fn: Callable[[Any], np.ndarray]) -> np.ndarray:
        """``fn(core)`` (a per-UAV array of the batch, e.g. a teacher's residual) by sub-env."""
        return self.to_slots(fn(self.core))

    def to_slots(self, per_uav: np.ndarray) -> np.ndarray:
        """The rows of a per-UAV array of the batch, (E * N, ...) in ``core``'s field-major order,
        as the (num_envs, ...) array of this VecEnv's sub-envs (padding UAVs dropped)."""
        core = self.core
        return self.slot_env.to_slots(per_uav.reshape(core.E, core.N, *per_uav.shape[1:]))

    def reset(self):
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        obs, _ = self.slot_env.reset(seed=seeds)
        self.reset_infos = AgentInfo.at_reset(self.core).dicts(self._cells)
        return self._reset_done(obs)

    def _step(self, actions: np.ndarray) -> VecEnvStepReturn:
        obs, reward, _, _, _ = self.slot_env.step(np.clip(np.asarray(actions, dtype=np.float32), -1.0, 1.0))
        s = self.slot_env.last_step
        assert s is not None
        t = self.slot_env.to_slots
        dones = t(s.ended[:, None] & s.acted)
        infos = s.info.dicts(self._cells)
        time_limit, cut, uav_ok = t(s.truncated & ~s.terminated).tolist(), t(s.cut).tolist(), t(s.uav_success).tolist()
        final = t(s.final_obs)
        for j in range(self.num_envs):
            info = infos[j]
            if dones[j]:
                info["TimeLimit.truncated"] = time_limit[j]
                info["terminal_observation"] = np.array(final[j])
                info["episode_cut"] = cut[j]
                info["is_success"] = bool(s.episode_success[self._cells[j][0]])
                info["uav_success"] = uav_ok[j]
            else:
                info["TimeLimit.truncated"] = False
        if s.start_info is not None:
            fresh = s.start_info.dicts([self._cells[j] for j in np.nonzero(dones)[0]])
            for j, info in zip(np.nonzero(dones)[0], fresh):
                self.reset_infos[j] = info
        return obs, reward.astype(np.float32), dones, infos

    # -- VecEnv API, the rest ------------------------------------------------------------------------
    def close(self) -> None:
        self.slot_env.close()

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

        return [value(int(self.slot_env.slot_field[s])) for s in self._get_indices(indices)]


class ConcatVecEnv(_NoEnvPerField):
    """Several ``BatchAgentVecEnv``s as one VecEnv, their slots in order: for fields that cannot
    share a ``FieldBatch`` (``core.batch.check_batch``), as the tiers of ``train.py --tier
    open,medium,hard`` (their obstacle ranges differ), each part one batch. Seeds, resets, steps,
    ``per_slot`` and ``get_attr`` are the parts' in turn; the parts' observations must have one
    shape (their bounds are joined) and their actions one space."""

    def __init__(self, parts: Sequence[BatchAgentVecEnv]) -> None:
        if not parts:
            raise ValueError("ConcatVecEnv needs at least one part")
        first = parts[0]
        for k, part in enumerate(parts[1:], start=1):
            if (part.observation_space.shape, part.action_space) != (first.observation_space.shape, first.action_space):
                raise ValueError(f"part {k}'s spaces differ from part 0's (give every part one observation layout)")
        low = np.min([p.observation_space.low for p in parts], axis=0)  # the bounds of every part's
        high = np.max([p.observation_space.high for p in parts], axis=0)
        self.parts = list(parts)
        self.bounds = np.cumsum([0] + [p.num_envs for p in self.parts]).tolist()
        space = gymnasium.spaces.Box(low, high, dtype=first.observation_space.dtype)
        super().__init__(self.bounds[-1], space, first.action_space)

    def _spans(self):
        return [(p, slice(a, b)) for p, a, b in zip(self.parts, self.bounds, self.bounds[1:])]

    @property
    def episode_seeds(self) -> list[int | None]:
        return [s for p in self.parts for s in p.episode_seeds]

    def per_slot(self, fn: Callable[[Any], np.ndarray]) -> np.ndarray:
        return np.concatenate([p.per_slot(fn) for p in self.parts])

    def reset(self):
        for p, span in self._spans():
            p._seeds, p._options = self._seeds[span], self._options[span]
        obs = np.concatenate([p.reset() for p in self.parts])
        self.reset_infos = [i for p in self.parts for i in p.reset_infos]
        return self._reset_done(obs)

    def _step(self, actions: np.ndarray) -> VecEnvStepReturn:
        out = [p._step(actions[span]) for p, span in self._spans()]
        self.reset_infos = [i for p in self.parts for i in p.reset_infos]
        obs, reward, dones = (np.concatenate([o[k] for o in out]) for k in range(3))
        return obs, reward, dones, [i for o in out for i in o[3]]

    def close(self) -> None:
        for p in self.parts:
            p.close()

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        out = []
        for j in self._get_indices(indices):
            k = int(np.searchsorted(self.bounds, j, side="right")) - 1
            out.extend(self.parts[k].get_attr(attr_name, [j - self.bounds[k]]))
        return out
