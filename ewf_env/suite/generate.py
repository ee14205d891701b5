"""Field generators: concrete choices (UAV count, shape, obstacles, angle) -> a scenario dict."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..guidance.formation import formation_offsets, rotate
from .solvability import is_solvable, min_gap
from .tiers import COMMON, MARGIN, OPEN_TIER, ROUND, TIME_MARGIN, TRIES


def _fits(
    x: float,
    y: float,
    r: float,
    placed: list[list[float]],
    keep_out: np.ndarray,
    gap: float,
    sense: float,
    length: float,
) -> bool:
    """The rule for one candidate (path frame): gaps to the placed obstacles, clear of the keep-out
    points (starts, slots, goal), between start and goal."""
    if not MARGIN <= x <= length - MARGIN:
        return False
    if np.any(np.hypot(keep_out[:, 0] - x, keep_out[:, 1] - y) - r < sense + MARGIN):
        return False
    return all(math.hypot(x - ox, y - oy) - r - orad >= gap + MARGIN for ox, oy, orad in placed)


def _layout(
    obst: np.ndarray,
    local: np.ndarray,
    path_length: float,
    angle: float,
    shape: str,
    spacing: float,
    fields: dict[str, Any],
    name: str,
    description: str,
) -> dict[str, Any]:
    """The scenario dict of a layout built in the path frame (obstacles ``obst`` rows x, y, r;
    slots ``local`` around the origin; goal at (path_length, 0)), rotated by ``angle`` and
    rounded to ``ROUND`` decimals; the start heading points at the goal as the env's reset sees it."""
    xy = rotate(obst[:, :2], angle)
    starts = rotate(local, angle).round(ROUND)
    goal = rotate(np.array([path_length, 0.0]), angle).round(ROUND)
    to_goal = goal - starts.mean(axis=0)
    return {
        "description": description,
        "name": name,
        "max_cycles": int(math.ceil(TIME_MARGIN * path_length / fields["v_ref"] / fields["dt"])),
        "start_positions": starts.tolist(),
        "start_headings": round(float(math.atan2(to_goal[1], to_goal[0])), 6),
        "start_speeds": fields["v_ref"],
        "formation_shape": shape,
        "formation_spacing": spacing,
        "goal": goal.tolist(),
        "obstacles": np.column_stack([xy, obst[:, 2]]).round(ROUND).tolist(),
        **fields,
    }


def generate(
    rng: np.random.Generator,
    n_uavs: int,
    shape: str,
    spacing: float,
    path_length: float,
    field_width: float,
    n_obstacles: int,
    radius: tuple[float, float],
    near_path: float = 0.0,
    gates: int = 0,
    gate_gap: tuple[float, float] = (1.0, 1.0),
    angle: float = 0.0,
    name: str = "generated",
    **fields: Any,
) -> dict[str, Any]:
    """A scenario dict from concrete choices (the tiers draw these from their ranges).

    Obstacles are placed in the path frame (start centre at the origin, goal at (path_length, 0))
    and the layout is rotated by ``angle``; ``fields`` are further scenario fields (they override
    ``COMMON``).
    """
    f = {**COMMON, **fields}
    spacing = round(float(spacing), ROUND)  # the value the JSON keeps, used for every slot
    d_safe, sense, u_rad = f["d_safe_obstacle"], f["d_sense_obstacle"], f["uav_radius"]
    gap = min_gap(d_safe, u_rad)
    local = formation_offsets(shape, n_uavs, spacing, f.get("v_half_angle", math.pi / 6))
    w_lat = float(np.ptp(local[:, 1])) if n_uavs > 1 else 0.0
    w_f = w_lat + gap
    goal_local = np.array([path_length, 0.0])
    keep_out = np.vstack([local, goal_local + local, goal_local[None, :]])

    placed: list[list[float]] = []

    def try_place(draw) -> bool:
        for _ in range(TRIES):
            cand = draw()
            if all(
                _fits(x, y, r, placed + cand[:k], keep_out, gap, sense, path_length) for k, (x, y, r) in enumerate(cand)
            ):
                placed.extend(cand)
                return True
        return False

    x_lo, x_hi = sense + radius[1], path_length - sense - radius[1]  # where a gate can stand

    def gate():
        x = rng.uniform(x_lo, x_hi)
        g = gap + rng.uniform(*gate_gap) * (w_f - gap)
        c = rng.uniform(-w_f / 4, w_f / 4)
        r1, r2 = rng.uniform(*radius, size=2)
        return [[x, c + g / 2 + r1, r1], [x, c - g / 2 - r2, r2]]

    def near():
        r = rng.uniform(*radius)
        reach = r + w_lat / 2
        return [[rng.uniform(0.0, path_length), rng.uniform(-reach, reach), r]]

    def anywhere():
        r = rng.uniform(*radius)
        return [[rng.uniform(0.0, path_length), rng.uniform(-field_width / 2, field_width / 2), r]]

    placed_gates = sum(try_place(gate) for _ in range(gates))
    rest = max(n_obstacles - 2 * placed_gates, 0)
    n_near = int(round(near_path * rest))
    placed_near = sum(try_place(near) for _ in range(n_near))
    placed_free = sum(try_place(anywhere) for _ in range(rest - n_near))

    obst = np.asarray(placed, dtype=float).reshape(-1, 3)
    dropped = 2 * gates + rest - obst.shape[0]
    desc = (
        f"{name}: {n_uavs} UAVs in a {shape} (spacing {spacing:.1f} m, lateral extent "
        f"{w_lat:.1f} m, width W_f {w_f:.1f} m), path {path_length:.0f} m at "
        f"{math.degrees(angle):.0f} deg, {obst.shape[0]} obstacles ({2 * placed_gates} in "
        f"{placed_gates} gates, {placed_near} near the path, {placed_free} elsewhere; "
        f"{dropped} dropped), field width {field_width:.0f} m, "
        f"d_safe/d_sense obstacle {d_safe:g}/{sense:g} m, min gap {gap:g} m."
    )
    scenario = _layout(obst, local, path_length, angle, shape, spacing, f, name, desc)
    if not is_solvable(scenario):  # never seen (MARGIN covers rounding); kept as a guarantee
        kept: list[list[float]] = []
        for row in scenario["obstacles"]:
            if is_solvable({**scenario, "obstacles": kept + [row]}):
                kept.append(row)
        scenario["obstacles"] = kept
    return scenario


def open_field(
    rng: np.random.Generator, n_uavs: int, n_obstacles: int, angle: float, name: str = "open"
) -> dict[str, Any]:
    """A field of the ``open`` tier (``OPEN_TIER``): ``n_uavs`` UAVs in the paper's V, up to
    ``n_obstacles`` cylinders placed by rejection sampling (an obstacle that finds no place in
    ``TRIES`` draws is dropped; the description records it), the layout rotated by ``angle``."""
    spec = OPEN_TIER
    local = formation_offsets(spec["shape"], n_uavs, spec["spacing"], spec["v_half_angle"])
    goal_local = np.array([spec["path_length"], 0.0])
    radius, half_band = spec["radius"], spec["band_width"] / 2
    placed: list[tuple[float, float]] = []
    for _ in range(n_obstacles):
        for _ in range(TRIES):
            x, y = rng.uniform(*spec["along"]), rng.uniform(-half_band, half_band)
            if (
                np.hypot(local[:, 0] - x, local[:, 1] - y).min() >= spec["start_clearance"] + MARGIN
                and math.hypot(goal_local[0] - x, goal_local[1] - y) >= spec["goal_clearance"] + MARGIN
                and all(math.hypot(x - ox, y - oy) >= spec["min_separation"] + MARGIN for ox, oy in placed)
            ):
                placed.append((x, y))
                break
    obst = np.array([[x, y, radius] for x, y in placed], dtype=float).reshape(-1, 3)
    f = {
        **COMMON,
        "d_safe_obstacle": spec["d_safe_obstacle"],
        "d_sense_obstacle": spec["d_sense_obstacle"],
        "k_neighbours": spec["k_neighbours"],
        "v_half_angle": spec["v_half_angle"],
    }
    desc = (
        f"{name}: {n_uavs} UAVs in the paper's V (12 m, 30 deg), path {spec['path_length']:.0f} m at "
        f"{math.degrees(angle):.0f} deg, {obst.shape[0]} obstacles of radius {radius:g} m "
        f"({n_obstacles - obst.shape[0]} dropped), d_safe/d_sense obstacle "
        f"{spec['d_safe_obstacle']:g}/{spec['d_sense_obstacle']:g} m from the surface."
    )
    return _layout(obst, local, spec["path_length"], angle, spec["shape"], spec["spacing"], f, name, desc)
