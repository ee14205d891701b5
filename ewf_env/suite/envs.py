"""The suite as Gymnasium envs: ``ewf/UAVSlots-v0``'s two entry points.

gymnasium.make_vec("ewf/UAVSlots-v0", num_envs=64, vectorization_mode="vector_entry_point")  # uav_slot_env
gymnasium.make_vec("ewf/UAVSlots-v0", num_envs=64, vectorization_mode="sync")  # 64 x single_slot_env
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode

from ..core.single_agent import SingleUAVEnv
from ..core.vector import UAVSlotVectorEnv, check_num_envs
from .sampling import SuiteFieldSampler
from .tiers import tier_n_uavs


def slot_fields(total: int, counts: Sequence[int], lo: int, hi: int) -> list[int]:
    """UAV counts of the fields that fill ``total`` slots: ``counts`` in turn while they fit; what is
    left is one more field if it has ``lo``..``hi`` UAVs, else spread one UAV at a time over the
    fields (each at most ``hi``). 64 slots of 5-UAV fields: 4 fields of 6 and 8 of 5."""
    fields: list[int] = []
    while total - sum(fields) >= counts[len(fields) % len(counts)]:
        fields.append(counts[len(fields) % len(counts)])
    rest = total - sum(fields)
    if rest >= lo:
        return fields + [rest]
    room = [j for j, n in enumerate(fields) for _ in range(hi - n)]
    if not fields or rest > len(room):
        raise ValueError(f"{total} slots cannot be split into fields of {lo}..{hi} UAVs from n_uavs={list(counts)}")
    j = 0
    while rest:
        if fields[j % len(fields)] < hi:
            fields[j % len(fields)] += 1
            rest -= 1
        j += 1
    return fields


def uav_slot_env(
    tier: str = "open",
    num_envs: int = 64,
    n_uavs: int | Sequence[int] = 5,
    split: str = "train",
    start: int | None = None,
    stop: int | None = None,
    seed: int | None = None,
    action_repeat: int = 1,
    autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
    render_mode: str | None = None,
    numeric_infos: bool = False,
    **overrides: Any,
) -> UAVSlotVectorEnv:
    """``num_envs`` UAV slots over streams of suite fields of ``tier`` (a new field every episode).

    Fields take their UAV counts from ``n_uavs`` in turn (``slot_fields``). ``seed`` seeds the field
    streams (as ``reset(seed=...)``). ``overrides`` are scenario fields (``observation_frame``,
    ``reward_profile``, ``max_cycles``, ...). The id ``ewf/UAVSlots-v0`` makes this env with
    ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``."""
    total = check_num_envs(num_envs)
    counts = [int(n_uavs)] if isinstance(n_uavs, (int, np.integer)) else [int(n) for n in n_uavs]
    if not counts:
        raise ValueError("n_uavs must name at least one UAV count")
    lo, hi = tier_n_uavs(tier)
    if any(not lo <= n <= hi for n in counts):
        raise ValueError(f"n_uavs={counts}: tier {tier!r} draws {lo}..{hi} UAVs per field")
    fields = slot_fields(total, counts, lo, hi)
    samplers = [SuiteFieldSampler(tier, split, n_uavs=n, start=start, stop=stop) for n in fields]
    env = UAVSlotVectorEnv(
        samplers,
        action_repeat=action_repeat,
        autoreset_mode=autoreset_mode,
        render_mode=render_mode,
        numeric_infos=numeric_infos,
        **overrides,
    )
    if seed is not None:
        env.reset(seed=seed)
    return env


def single_slot_env(
    tier: str = "open",
    n_uavs: int = 5,
    split: str = "train",
    start: int | None = None,
    stop: int | None = None,
    render_mode: str | None = None,
    **overrides: Any,
) -> SingleUAVEnv:
    """The one-env entry point of ``ewf/UAVSlots-v0`` (``gymnasium.make_vec(..., vectorization_mode="sync")``):
    UAV 0 of a stream of suite fields learns and the others fly the expert, the single env nearest
    to one slot of ``ewf_env.core.vector.UAVSlotVectorEnv`` (whose every UAV is a sub-env)."""
    sampler = SuiteFieldSampler(tier, split, n_uavs=n_uavs, start=start, stop=stop)
    return SingleUAVEnv(scenario_fn=sampler, learner=0, render_mode=render_mode, **overrides)
