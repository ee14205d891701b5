"""The scenario suite: seeded obstacle fields in four tiers (easy, medium, hard; open: the paper's
regime), with train/test seed ranges.

    from ewf_env.suite import suite_scenario, suite_seeds
    sc = suite_scenario("hard", 100_000)            # a plain dict, loadable by load_scenario
    for seed in suite_seeds("hard", "test", 100):   # the first 100 test fields of the tier
        env = parallel_env(suite_scenario("hard", seed))

    python -m ewf_env.suite --tier hard --seed 3 --out hard3.json   # write one, print a summary
    python -m ewf_env.suite --write-assets       # regenerate assets/scenarios/*_example.json, swarm50
    python -m ewf_env.suite --fly --tier hard --split test --episodes 20   # expert success rate

**Layout.** In the path frame (x from the start toward the goal) the formation starts in its slots
around the origin, flying +x at V_ref, and its geometric centre must reach the goal at
(path_length, 0). Obstacles (vertical cylinders, rows x, y, radius) lie in the field
[0, path_length] x [-field_width / 2, field_width / 2]. The whole layout is then rotated by a
per-seed angle drawn uniformly in [-pi, pi), so that the goal direction varies and a policy cannot
learn "fly +x".

**Obstacles**, placed in this order, each by rejection sampling against :func:`is_solvable`'s rule:

1. ``gates``: pairs of obstacles straddling the path, leaving a surface gap
   g = g_min + u (W_f - g_min), u drawn from ``gate_gap`` (u < 1: a gap narrower than the
   formation's width W_f; u >= 1: wider), centred within +-W_f / 4 of the path;
2. ``near_path`` (a fraction of the remaining count): obstacles whose centre lies within
   r + W_lat / 2 of the path line, i.e. that the rigid formation would hit if it flew straight;
3. the rest uniformly in the field.

The count is ``round(density * path_length * field_width)`` (density per km^2), capped by
``max_obstacles``. A candidate that breaks the rule is redrawn up to ``TRIES`` times; after that the
obstacle is dropped, so a crowded field gets fewer obstacles instead of an endless loop (the
description string records the count placed).

**Widths.** W_lat is the formation's lateral extent (the spread of its slots across the direction of
travel). W_f = W_lat + 2 (d_safe_obstacle + uav_radius) is the narrowest gap the rigid formation
fits through without any UAV entering an obstacle's safety range; g_min = 2 (d_safe_obstacle +
uav_radius) is the narrowest gap the solvability rule allows.

**Seeds.** ``suite_scenario(tier, seed)`` uses only
``numpy.random.default_rng(numpy.random.SeedSequence([TIER_INDEX[tier], seed]))``, so a field is
reproducible from (tier, seed) alone and the same seed in two tiers gives unrelated fields. Every
tier has the same disjoint ``SPLITS``: train seeds 0..99,999 and test seeds 100,000..100,999.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from .guidance.formation import formation_offsets, rotate

TIERS = ("easy", "medium", "hard", "open")
TIER_INDEX = {t: i for i, t in enumerate(TIERS)}
SWARM_STREAM = 3  # swarm_scenario's seed-sequence key (it was len(TIERS) before "open" existed; it
# coincides with open's TIER_INDEX, so swarm50 and open seed 0 share a stream: kept, as both are shipped)

# Each tier: ranges are (low, high), drawn uniformly per seed (integers inclusive); shapes are
# drawn uniformly from the tuple. Distances in m, density in obstacles per km^2. Formation
# spacing always exceeds d_sense_uav (12 m): a structure at rest is rigid (E = 1 between slot
# neighbours), as in the paper's Table 1 (12 m spacing, 12 m sensing range). Tighter spacings
# keep the EWF below 1 between neighbours for the whole flight, and the expert's UAV-UAV contacts
# on the hard tier went from 10 to 4 in 12 test fields when the spacing went from 10-12 m to
# 12.5-14 m.
SUITE_TIERS: dict[str, dict[str, Any]] = {
    "easy": {
        "n_uavs": (3, 6),
        "shapes": ("v", "wedge", "line_abreast", "column", "echelon"),
        "spacing": (12.5, 16.0),
        "path_length": (700.0, 900.0),
        "field_width": 500.0,
        "density": (15.0, 25.0),
        "max_obstacles": 12,
        "radius": (10.0, 20.0),
        "near_path": 0.2,
        "gates": (0, 0),
        "gate_gap": (1.0, 1.0),
        "d_sense_obstacle": 60.0,
    },
    "medium": {
        "n_uavs": (5, 12),
        "shapes": ("v", "wedge", "column", "echelon", "box", "diamond", "circle"),
        "spacing": (12.5, 14.0),
        "path_length": (800.0, 1000.0),
        "field_width": 400.0,
        "density": (35.0, 50.0),
        "max_obstacles": 20,
        "radius": (8.0, 22.0),
        "near_path": 0.4,
        "gates": (0, 1),
        "gate_gap": (1.0, 1.5),
        "d_sense_obstacle": 50.0,
    },
    "hard": {
        "n_uavs": (8, 20),
        "shapes": ("v", "wedge", "line_abreast", "echelon", "box", "diamond", "circle"),
        "spacing": (12.5, 13.5),
        "path_length": (900.0, 1100.0),
        "field_width": 300.0,
        "density": (60.0, 80.0),
        "max_obstacles": 30,
        "radius": (6.0, 25.0),
        "near_path": 0.6,
        "gates": (2, 3),
        "gate_gap": (0.0, 0.7),
        "d_sense_obstacle": 40.0,
    },
}

# The paper's own regime (Table 1 scaled up): the formation shape, spacing and ranges are fixed,
# only the UAV count and the obstacle layout vary. Generated by ``open_field`` (not ``generate``):
# placement rules are distances between obstacle centres, not the solvability gaps, and every
# field satisfies the solvability rule by construction (centre gaps 150 m > 2 (R + 31) = 102 m;
# surfaces >= 100 m from starts and >= 130 m from the goal, beyond d_sense_obstacle = 80 m).
OPEN_TIER: dict[str, Any] = {
    "n_uavs": (5, 10),
    "shape": "v",
    "spacing": 12.0,
    "v_half_angle": math.pi / 6,
    "n_obstacles": (3, 8),
    "radius": 20.0,
    "path_length": 1200.0,  # goal of the geometric centre, metres ahead of its start
    "band_width": 200.0,  # obstacle centres within +-100 m of the path line
    "along": (150.0, 850.0),  # ... and this far along it
    "min_separation": 150.0,  # between obstacle centres
    "start_clearance": 120.0,  # obstacle centre to every start position
    "goal_clearance": 150.0,  # obstacle centre to the goal
    "d_safe_obstacle": 30.0,  # surface ranges: 50 m / 100 m from the centre, as in the paper
    "d_sense_obstacle": 80.0,
    "k_neighbours": 9,  # every other UAV of the largest field: one observation size for 5-10 UAVs
}

# Fields shared by every suite scenario (UAV ranges and speeds are the paper's).
COMMON: dict[str, Any] = {
    "dt": 0.02,
    "v_min": 12.0,
    "v_max": 20.0,
    "v_ref": 16.0,
    "tau_speed": 0.2,
    "tau_heading": 0.2,
    "uav_radius": 1.0,
    "goal_radius": 10.0,
    "d_safe_uav": 5.0,
    "d_sense_uav": 12.0,
    "d_safe_obstacle": 15.0,
    "n_rays": 32,
    "k_obstacles": 6,
}

SPLITS: dict[str, range] = {"train": range(0, 100_000), "test": range(100_000, 101_000)}
TRIES = 200  # redraws per obstacle before it is dropped
TIME_MARGIN = 1.5  # max_cycles = TIME_MARGIN * path_length / V_ref / dt
ROUND = 3  # decimals kept in the JSON
MARGIN = 0.01  # m of slack in the generator's checks, more than rounding to ROUND decimals can eat


# -- the solvability rule --------------------------------------------------------------------------
def min_gap(d_safe_obstacle: float, uav_radius: float) -> float:
    """The narrowest surface gap between two obstacles the rule allows: 2 (d_safe + uav_radius)."""
    return 2.0 * (d_safe_obstacle + uav_radius)


def _slots(start_positions: np.ndarray, goal: np.ndarray, local_offsets: np.ndarray) -> np.ndarray:
    """The UAVs' destination slots at the goal, computed exactly as the env's ``reset`` does."""
    to_goal = goal - start_positions.mean(axis=0)
    heading = math.atan2(to_goal[1], to_goal[0])
    return goal + rotate(local_offsets, heading)


def _local_offsets(sc) -> np.ndarray:
    if sc.formation_offsets is not None:
        return sc.formation_offsets - sc.formation_offsets.mean(axis=0)
    return formation_offsets(sc.formation_shape, sc.n_uavs, sc.formation_spacing, sc.v_half_angle)


def solvability_violations(scenario: Any) -> list[str]:
    """Every way ``scenario`` (a dict, name, path or Scenario) breaks the rule; empty if it holds.

    The rule (distances: centre to centre for UAVs, UAV centre to obstacle surface for obstacles):

    1. every pair of obstacles has a surface gap >= 2 (d_safe_obstacle + uav_radius);
    2. every obstacle's surface is at least d_sense_obstacle from every start position, from every
       UAV's destination slot at the goal and from the goal itself (centre distance
       >= d_sense_obstacle + radius): each UAV starts and ends with no obstacle sensed;
    3. every obstacle lies between start and goal: its centre projects onto the segment from the
       start centre to the goal (0 <= along-track <= path length);
    4. no two UAVs start (or have destination slots) within d_safe_uav of each other.

    Why it suffices: grow every obstacle by d_safe_obstacle. By (1) the grown discs are pairwise
    disjoint (at least 2 uav_radius apart), and the complement of finitely many disjoint closed
    discs in the plane is path-connected; by (2) every start and every slot lies in it. So each
    UAV has a path from its start to its slot that never enters any obstacle's safety range and
    passes every gap with at least uav_radius to spare. (The formation may have to deform or
    queue; the rule promises a way through, not that the rigid formation fits.)
    """
    from .scenario import load_scenario  # late: keeps generation free of the env's imports

    sc = load_scenario(scenario)
    out: list[str] = []
    obst = sc.obstacles
    xy, r = obst[:, :2], obst[:, 2]
    gap_min = min_gap(sc.d_safe_obstacle, sc.uav_radius)
    if obst.shape[0] > 1:
        gap = surface_gaps(obst)
        i, j = np.nonzero(np.triu(gap < gap_min - 1e-9, 1))
        out += [f"obstacles {a} and {b}: surface gap {gap[a, b]:.2f} m < {gap_min:g} m" for a, b in zip(i, j)]
    starts = sc.start_positions
    slots = _slots(starts, sc.goal, _local_offsets(sc))
    points = {"start": starts, "slot": slots, "goal": sc.goal[None, :]}
    for label, pts in points.items():
        if obst.shape[0] == 0:
            break
        surf = np.hypot(*(pts[:, None, :] - xy[None, :, :]).transpose(2, 0, 1)) - r[None, :]
        p, k = np.nonzero(surf < sc.d_sense_obstacle - 1e-9)
        out += [f"obstacle {b} surface {surf[a, b]:.2f} m from {label} {a} (< d_sense_obstacle "
                f"{sc.d_sense_obstacle:g} m)" for a, b in zip(p, k)]
    centre = starts.mean(axis=0)
    axis = sc.goal - centre
    length = float(np.hypot(*axis))
    if obst.shape[0] and length > 0:
        along = (xy - centre) @ (axis / length)
        for b in np.nonzero((along < 0.0) | (along > length))[0]:
            out.append(f"obstacle {b} is not between start and goal (along-track {along[b]:.1f} m of "
                       f"{length:.1f} m)")
    elif obst.shape[0]:
        out.append("start centre and goal coincide: no start-to-goal segment")
    for label, pts in (("start positions", starts), ("destination slots", slots)):
        if pts.shape[0] > 1:
            d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
            i, j = np.nonzero(np.triu(d < sc.d_safe_uav - 1e-9, 1))
            out += [f"{label} {a} and {b} are {d[a, b]:.2f} m apart (< d_safe_uav {sc.d_safe_uav:g} m)"
                    for a, b in zip(i, j)]
    return out


def formation_width(scenario: Any) -> tuple[float, float]:
    """(W_lat, W_f) of a scenario: the lateral extent of its formation slots, and the narrowest gap
    the rigid formation passes without any UAV entering a safety range, W_lat + 2 (d_safe + uav_radius)."""
    from .scenario import load_scenario

    sc = load_scenario(scenario)
    local = _local_offsets(sc)
    w_lat = float(np.ptp(local[:, 1]))
    return w_lat, w_lat + min_gap(sc.d_safe_obstacle, sc.uav_radius)


def surface_gaps(obstacles: Any) -> np.ndarray:
    """(M, M) surface gaps between obstacles (rows x, y, radius); inf on the diagonal."""
    obst = np.asarray(obstacles, dtype=float).reshape(-1, 3)
    d = np.hypot(*(obst[:, None, :2] - obst[None, :, :2]).transpose(2, 0, 1))
    gap = d - obst[:, 2][:, None] - obst[:, 2][None, :]
    gap[np.arange(len(obst)), np.arange(len(obst))] = np.inf
    return gap


def is_solvable(scenario: Any) -> bool:
    """True when ``scenario`` satisfies the solvability rule (see :func:`solvability_violations`)."""
    return not solvability_violations(scenario)


# -- generation ------------------------------------------------------------------------------------
def _tier(tier: str) -> dict[str, Any]:
    if tier == "open":
        return OPEN_TIER
    if tier not in SUITE_TIERS:
        raise ValueError(f"tier must be one of {list(TIERS)}, got {tier!r}")
    return SUITE_TIERS[tier]


def tier_n_uavs(tier: str) -> tuple[int, int]:
    """(fewest, most) UAVs a field of ``tier`` has."""
    lo, hi = _tier(tier)["n_uavs"]
    return int(lo), int(hi)


def _fits(x: float, y: float, r: float, placed: list[list[float]], keep_out: np.ndarray,
          gap: float, sense: float, length: float) -> bool:
    """The rule for one candidate (path frame): gaps to the placed obstacles, clear of the keep-out
    points (starts, slots, goal), between start and goal."""
    if not MARGIN <= x <= length - MARGIN:
        return False
    if np.any(np.hypot(keep_out[:, 0] - x, keep_out[:, 1] - y) - r < sense + MARGIN):
        return False
    return all(math.hypot(x - ox, y - oy) - r - orad >= gap + MARGIN for ox, oy, orad in placed)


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
            if all(_fits(x, y, r, placed + cand[:k], keep_out, gap, sense, path_length)
                   for k, (x, y, r) in enumerate(cand)):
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
    xy = rotate(obst[:, :2], angle)
    obstacles = np.column_stack([xy, obst[:, 2]]).round(ROUND)
    starts = rotate(local, angle).round(ROUND)
    goal = rotate(goal_local, angle).round(ROUND)
    to_goal = goal - starts.mean(axis=0)  # as the env's reset sees it
    heading = round(float(math.atan2(to_goal[1], to_goal[0])), 6)
    dropped = 2 * gates + rest - obst.shape[0]
    desc = (f"{name}: {n_uavs} UAVs in a {shape} (spacing {spacing:.1f} m, lateral extent "
            f"{w_lat:.1f} m, width W_f {w_f:.1f} m), path {path_length:.0f} m at "
            f"{math.degrees(angle):.0f} deg, {obst.shape[0]} obstacles ({2 * placed_gates} in "
            f"{placed_gates} gates, {placed_near} near the path, {placed_free} elsewhere; "
            f"{dropped} dropped), field width {field_width:.0f} m, "
            f"d_safe/d_sense obstacle {d_safe:g}/{sense:g} m, min gap {gap:g} m.")
    scenario = {
        "description": desc,
        "name": name,
        "max_cycles": int(math.ceil(TIME_MARGIN * path_length / f["v_ref"] / f["dt"])),
        "start_positions": starts.tolist(),
        "start_headings": heading,
        "start_speeds": f["v_ref"],
        "formation_shape": shape,
        "formation_spacing": spacing,
        "goal": goal.tolist(),
        "obstacles": obstacles.tolist(),
        **f,
    }
    if not is_solvable(scenario):  # never seen (MARGIN covers rounding); kept as a guarantee
        kept: list[list[float]] = []
        for row in scenario["obstacles"]:
            if is_solvable({**scenario, "obstacles": kept + [row]}):
                kept.append(row)
        scenario["obstacles"] = kept
    return scenario


def open_field(rng: np.random.Generator, n_uavs: int, n_obstacles: int, angle: float,
               name: str = "open") -> dict[str, Any]:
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
            if (np.hypot(local[:, 0] - x, local[:, 1] - y).min() >= spec["start_clearance"] + MARGIN
                    and math.hypot(goal_local[0] - x, goal_local[1] - y) >= spec["goal_clearance"] + MARGIN
                    and all(math.hypot(x - ox, y - oy) >= spec["min_separation"] + MARGIN for ox, oy in placed)):
                placed.append((x, y))
                break
    obst = np.array([[x, y, radius] for x, y in placed], dtype=float).reshape(-1, 3)
    xy = rotate(obst[:, :2], angle)
    obstacles = np.column_stack([xy, obst[:, 2]]).round(ROUND)
    starts = rotate(local, angle).round(ROUND)
    goal = rotate(goal_local, angle).round(ROUND)
    to_goal = goal - starts.mean(axis=0)
    heading = round(float(math.atan2(to_goal[1], to_goal[0])), 6)
    f = {**COMMON, "d_safe_obstacle": spec["d_safe_obstacle"], "d_sense_obstacle": spec["d_sense_obstacle"],
         "k_neighbours": spec["k_neighbours"], "v_half_angle": spec["v_half_angle"]}
    desc = (f"{name}: {n_uavs} UAVs in the paper's V (12 m, 30 deg), path {spec['path_length']:.0f} m at "
            f"{math.degrees(angle):.0f} deg, {obst.shape[0]} obstacles of radius {radius:g} m "
            f"({n_obstacles - obst.shape[0]} dropped), d_safe/d_sense obstacle "
            f"{spec['d_safe_obstacle']:g}/{spec['d_sense_obstacle']:g} m from the surface.")
    return {
        "description": desc,
        "name": name,
        "max_cycles": int(math.ceil(TIME_MARGIN * spec["path_length"] / f["v_ref"] / f["dt"])),
        "start_positions": starts.tolist(),
        "start_headings": heading,
        "start_speeds": f["v_ref"],
        "formation_shape": spec["shape"],
        "formation_spacing": spec["spacing"],
        "goal": goal.tolist(),
        "obstacles": obstacles.tolist(),
        **f,
    }


def suite_scenario(tier: str, seed: int) -> dict[str, Any]:
    """The scenario of ``tier`` for ``seed``: a plain dict, reproducible from (tier, seed) alone."""
    spec = _tier(tier)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    rng = np.random.default_rng(np.random.SeedSequence([TIER_INDEX[tier], int(seed)]))
    n = int(rng.integers(spec["n_uavs"][0], spec["n_uavs"][1] + 1))
    if tier == "open":
        count = int(rng.integers(spec["n_obstacles"][0], spec["n_obstacles"][1] + 1))
        return open_field(rng, n, count, float(rng.uniform(-math.pi, math.pi)), name=f"{tier}_{seed}")
    shape = spec["shapes"][int(rng.integers(len(spec["shapes"])))]
    spacing = float(rng.uniform(*spec["spacing"]))
    length = float(rng.uniform(*spec["path_length"]))
    density = float(rng.uniform(*spec["density"]))
    count = min(int(round(density * length * spec["field_width"] / 1e6)), spec["max_obstacles"])
    gates = int(rng.integers(spec["gates"][0], spec["gates"][1] + 1))
    angle = float(rng.uniform(-math.pi, math.pi))
    return generate(
        rng, n, shape, spacing, length, spec["field_width"], count, spec["radius"],
        near_path=spec["near_path"], gates=gates, gate_gap=spec["gate_gap"], angle=angle,
        name=f"{tier}_{seed}", d_sense_obstacle=spec["d_sense_obstacle"],
    )


def suite_seeds(tier: str, split: str, episodes: int, offset: int = 0) -> list[int]:
    """``episodes`` seeds of ``split`` for ``tier``, starting ``offset`` seeds into the split."""
    _tier(tier)
    if split not in SPLITS:
        raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}")
    seeds = SPLITS[split]
    if episodes < 0 or offset < 0 or offset + episodes > len(seeds):
        raise ValueError(f"split {split!r} has {len(seeds)} seeds ({seeds.start}..{seeds.stop - 1}); "
                         f"asked for {episodes} from offset {offset}")
    return list(seeds[offset:offset + episodes])


def swarm_scenario(seed: int = 0) -> dict[str, Any]:
    """``assets/scenarios/swarm50.json``: 50 UAVs in a box past a modest obstacle field, +x."""
    rng = np.random.default_rng(np.random.SeedSequence([SWARM_STREAM, seed]))
    sc = generate(rng, 50, "box", 12.0, 1200.0, 600.0, 12, (10.0, 20.0), near_path=0.25,
                  name="swarm50", d_sense_obstacle=50.0, k_neighbours=6)
    sc["description"] = "Scale: " + sc["description"]
    return sc


def summary(sc: dict[str, Any]) -> str:
    """One line about a scenario dict."""
    return sc.get("description", sc.get("name", "scenario"))


# -- the expert check (imports the env lazily: generation needs no pybullet) -----------------------
def fly_expert(scenario: Any, seed: int = 0) -> dict[str, Any]:
    """Fly the built-in expert (zero residual) to the episode end; what happened."""
    from . import parallel_env

    env = parallel_env(scenario)
    env.reset(seed=seed)
    zero = np.zeros(2, dtype=np.float32)
    contacts = 0
    min_obst = min_uav = math.inf
    while env.agents:
        _, _, _, _, infos = env.step({a: zero for a in env.agents})
        contacts += sum(bool(i["collided_with"]) for i in infos.values())
        min_obst = min(min_obst, float(env.true_obstacle_distances.min(initial=math.inf)))
        min_uav = min(min_uav, float(env.true_uav_distances.min(initial=math.inf)))
    out = {"goal": bool(env.goal_reached), "contacts": contacts, "steps": env.t,
           "max_cycles": env.max_cycles, "n_uavs": env.n, "n_obstacles": env.scenario.n_obstacles,
           "min_obstacle_surface": min_obst, "min_uav_distance": min_uav,
           "success": bool(env.goal_reached) and contacts == 0}
    env.close()
    return out


def _fly_one(args: tuple[str, int]) -> dict[str, Any]:
    tier, seed = args
    return {"tier": tier, "seed": seed, **fly_expert(suite_scenario(tier, seed))}


def _write_assets(directory: Path) -> list[Path]:
    out = []
    for tier in TIERS:
        sc = suite_scenario(tier, SPLITS["test"][0])
        sc["name"] = f"{tier}_example"
        sc["description"] = f"suite_scenario({tier!r}, {SPLITS['test'][0]}), the first test seed: " \
            + sc["description"]
        out.append(_dump(sc, directory / f"{tier}_example.json"))
    out.append(_dump(swarm_scenario(), directory / "swarm50.json"))
    return out


def _dump(sc: dict[str, Any], path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(to_json(sc))
    return path


def to_json(sc: dict[str, Any]) -> str:
    """JSON text of a scenario dict: one field a line, one row a line for (rows, columns) arrays."""
    lines = []
    for key, value in sc.items():
        if isinstance(value, list) and value and all(isinstance(v, list) for v in value):
            rows = ",\n".join("    " + json.dumps(v) for v in value)
            text = "[\n" + rows + "\n  ]"
        else:
            text = json.dumps(value)
        lines.append(f"  {json.dumps(key)}: {text}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ewf_env.suite", description=__doc__.split("\n\n")[0])
    parser.add_argument("--tier", choices=TIERS, default="hard")
    parser.add_argument("--seed", type=int, default=None, help="one seed (default: the first test seed)")
    parser.add_argument("--out", type=Path, help="write the scenario JSON here")
    parser.add_argument("--write-assets", action="store_true",
                        help="regenerate assets/scenarios/{easy,medium,hard}_example.json and swarm50.json")
    parser.add_argument("--fly", action="store_true", help="fly the expert on --episodes seeds of --split")
    parser.add_argument("--split", choices=list(SPLITS), default="test")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--offset", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    args = parser.parse_args(argv)

    if args.write_assets:
        from .scenario import SCENARIO_DIR

        for p in _write_assets(SCENARIO_DIR):
            print(p)
        return 0
    if args.fly:
        return _fly_main(args)
    seed = SPLITS["test"][0] if args.seed is None else args.seed
    sc = suite_scenario(args.tier, seed)
    if args.out is not None:
        _dump(sc, args.out)
    print(summary(sc) + (f" -> {args.out}" if args.out else ""))
    return 0


def _fly_main(args) -> int:
    import time

    seeds = suite_seeds(args.tier, args.split, args.episodes, args.offset)
    jobs = [(args.tier, s) for s in seeds]
    t0 = time.perf_counter()
    if args.workers > 1:
        from multiprocessing import get_context

        with get_context("fork" if sys.platform.startswith("linux") else "spawn").Pool(args.workers) as pool:
            rows = pool.map(_fly_one, jobs, chunksize=1)
    else:
        rows = [_fly_one(j) for j in jobs]
    wall = time.perf_counter() - t0
    for r in rows:
        print(json.dumps(r), flush=True)
    ok = sum(r["success"] for r in rows)
    goal = sum(r["goal"] for r in rows)
    clean = sum(r["contacts"] == 0 for r in rows)
    print(f"{args.tier} {args.split} seeds {seeds[0]}..{seeds[-1]} ({len(rows)}): expert success "
          f"{ok}/{len(rows)} = {ok / max(len(rows), 1):.0%} (goal {goal}, no contact {clean}), "
          f"wall {wall:.1f} s with {args.workers} worker(s)", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
