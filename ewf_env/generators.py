"""Seeded scenario generators (a scenario is a plain dict, loadable by ``load_scenario``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .guidance.formation import formation_offsets


def obstacle_field(
    n_uavs: int,
    n_obstacles: int,
    seed: int,
    shape: str = "box",
    spacing: float = 12.0,
    radius: tuple[float, float] = (8.0, 20.0),
    length: float | None = None,
    width: float | None = None,
    min_gap: float | None = None,
    **overrides: Any,
) -> dict[str, Any]:
    """UAVs in formation at the origin flying +x toward a goal past a random field of cylinders.

    Obstacles are drawn uniformly in [150, 150 + length] x [-width/2, width/2] with radii in
    ``radius``, rejecting any whose surface comes closer than ``min_gap`` (default: twice the
    obstacle safety range, so that a UAV fits between any two obstacles without entering either
    safety range) to another obstacle. The field is reproducible from ``seed`` alone.
    """
    rng = np.random.default_rng(seed)
    d_safe = overrides.get("d_safe_obstacle", 15.0)
    d_sense = overrides.get("d_sense_obstacle", 40.0)
    gap = 2.0 * d_safe + 2.0 if min_gap is None else min_gap
    length = length if length is not None else max(600.0, 25.0 * n_obstacles)
    width = width if width is not None else max(300.0, 12.0 * n_obstacles)
    obstacles: list[list[float]] = []
    tries = 0
    while len(obstacles) < n_obstacles:
        tries += 1
        if tries > 200 * max(n_obstacles, 1):
            raise ValueError(f"could not place {n_obstacles} obstacles with gap {gap} m in {length} x {width} m")
        r = rng.uniform(*radius)
        x, y = rng.uniform(150.0, 150.0 + length), rng.uniform(-width / 2, width / 2)
        if all(math.hypot(x - ox, y - oy) - r - orad >= gap for ox, oy, orad in obstacles):
            obstacles.append([x, y, r])
    offsets = formation_offsets(shape, n_uavs, spacing)
    scenario = {
        "name": f"field_n{n_uavs}_m{n_obstacles}_s{seed}",
        "start_positions": offsets.tolist(),
        "start_headings": 0.0,
        "start_speeds": 16.0,
        "formation_shape": shape,
        "formation_spacing": spacing,
        "goal": [length + 300.0, 0.0],
        "obstacles": obstacles,
        "d_safe_obstacle": d_safe,
        "d_sense_obstacle": d_sense,
        "max_cycles": int((length + 300.0) / 16.0 / 0.02 * 1.5),
    }
    scenario.update(overrides)
    return scenario
