"""The solvability rule every generated field satisfies (pure numpy; scenarios are loaded late)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..guidance.formation import structure_frame, structure_offsets


def min_gap(d_safe_obstacle: float, uav_radius: float) -> float:
    """The narrowest surface gap between two obstacles the rule allows: 2 (d_safe + uav_radius)."""
    return 2.0 * (d_safe_obstacle + uav_radius)


def _slots(start_positions: np.ndarray, goal: np.ndarray, local_offsets: np.ndarray) -> np.ndarray:
    """The UAVs' destination slots at the goal, as the env's ``reset`` places them."""
    return goal + structure_frame(start_positions.mean(axis=0), goal, local_offsets)[1]


def _local_offsets(sc) -> np.ndarray:
    return structure_offsets(sc.formation_offsets, sc.formation_shape, sc.n_uavs, sc.formation_spacing, sc.v_half_angle)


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
    from ..core.scenario import load_scenario  # late: keeps generation free of the env's imports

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
        out += [
            f"obstacle {b} surface {surf[a, b]:.2f} m from {label} {a} (< d_sense_obstacle {sc.d_sense_obstacle:g} m)"
            for a, b in zip(p, k)
        ]
    centre = starts.mean(axis=0)
    axis = sc.goal - centre
    length = float(np.hypot(*axis))
    if obst.shape[0] and length > 0:
        along = (xy - centre) @ (axis / length)
        for b in np.nonzero((along < 0.0) | (along > length))[0]:
            out.append(f"obstacle {b} is not between start and goal (along-track {along[b]:.1f} m of {length:.1f} m)")
    elif obst.shape[0]:
        out.append("start centre and goal coincide: no start-to-goal segment")
    for label, pts in (("start positions", starts), ("destination slots", slots)):
        if pts.shape[0] > 1:
            d = np.hypot(*(pts[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
            i, j = np.nonzero(np.triu(d < sc.d_safe_uav - 1e-9, 1))
            out += [
                f"{label} {a} and {b} are {d[a, b]:.2f} m apart (< d_safe_uav {sc.d_safe_uav:g} m)"
                for a, b in zip(i, j)
            ]
    return out


def formation_width(scenario: Any) -> tuple[float, float]:
    """(W_lat, W_f) of a scenario: the lateral extent of its formation slots, and the narrowest gap
    the rigid formation passes without any UAV entering a safety range, W_lat + 2 (d_safe + uav_radius)."""
    from ..core.scenario import load_scenario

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
