"""Per-episode metrics and their aggregation with 95 % confidence intervals.

Definitions (one episode, N UAVs; "live" = still flying):

- ``collision``: any pybullet contact (UAV-UAV or UAV-obstacle) during the episode.
- ``violation``: at some step a live UAV pair is closer than ``d_safe_uav`` (centre to centre) or a
  live UAV is closer than ``d_safe_obstacle`` to an obstacle surface.
- ``violation_rate``: fraction of live UAV-steps in violation of either range;
  ``violation_depth``: the deepest intrusion into any safety range (m, 0 if none).
- ``goal``: the live UAVs' geometric centre came within ``goal_radius`` of the goal.
- ``recovered``: at the goal step every live UAV is within ``recovery_tolerance`` (0.5 m) of its
  formation position.
- ``success`` and ``uav_success`` (the fraction of the episode's UAVs that succeed): the one
  definition of ``ewf_env.core.outcome``; a UAV succeeds when the goal was reached and it had no contact,
  never entered a safety range and recovered; the episode succeeds when every UAV does (the same
  as: no collision, no violation, goal and recovered).
- ``min_uav_uav`` / ``min_uav_obstacle``: smallest centre-to-centre UAV distance and smallest
  UAV-to-surface obstacle distance over the episode (m; inf when there is no pair).
- ``formation_error_mean``: mean over steps and live UAVs of |P_form - P| (m), the fixed-slot
  definition of the paper's Fig. 11 (no reassignment, no rotation invariance);
  ``formation_error_final``: the same at the last step.
- ``time_to_goal``: seconds until ``goal`` (NaN if never).
- ``path_length``: mean over UAVs of the distance flown (m).
- ``control_effort``: mean over UAVs of the total heading change sum |d theta| (rad) plus the total
  speed change sum |dV| / V_ref, i.e. how much the UAV manoeuvred.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ewf_env.analysis.rollout import Trajectory
from ewf_env.core.outcome import RECOVERY_TOLERANCE, episode_success, uav_success
from ewf_env.core.scenario import Scenario

RATE_METRICS = ("success", "collision", "violation", "goal", "recovered")
MEAN_METRICS = (
    "uav_success",
    "violation_rate",
    "violation_depth",
    "formation_error_mean",
    "formation_error_final",
    "time_to_goal",
    "path_length",
    "control_effort",
)
SEPARATION_METRICS = ("min_uav_uav", "min_uav_obstacle")


def episode_metrics(traj: Trajectory, sc: Scenario, recovery_tolerance: float = RECOVERY_TOLERANCE) -> dict[str, Any]:
    """The metrics above for one episode."""
    alive = traj.alive
    uu = traj.uav_distances()  # (T+1, N, N), inf where not both live
    surface = traj.obstacle_centre_distances() - traj.obstacles[None, :, 2:3]  # (T+1, M, N)
    uu_depth = np.maximum(0.0, sc.d_safe_uav - uu)
    uo_depth = np.maximum(0.0, sc.d_safe_obstacle - surface)
    in_violation = (uu_depth.max(axis=2, initial=0.0) > 0) | (uo_depth.max(axis=1, initial=0.0) > 0)
    live_steps = max(int(alive.sum()), 1)
    err = np.where(alive, traj.formation_error, np.nan)
    goal = traj.goal_step is not None
    recovered = False
    if goal:
        at_goal = err[traj.goal_step]
        recovered = bool(np.nanmax(at_goal) <= recovery_tolerance)
    step = np.diff(traj.position, axis=0)
    flown = np.where(alive[1:], np.hypot(step[..., 0], step[..., 1]), 0.0).sum(axis=0)
    turn = np.abs((np.diff(traj.heading, axis=0) + math.pi) % (2 * math.pi) - math.pi)
    dv = np.abs(np.diff(traj.speed, axis=0)) / sc.v_ref
    effort = np.where(alive[1:], turn + dv, 0.0).sum(axis=0)
    collision = bool(traj.collisions)
    violation = bool(in_violation.any())
    contact = np.zeros(alive.shape[1], dtype=bool)
    index = {a: i for i, a in enumerate(traj.agents)}
    for _, agent, _ in traj.collisions:
        contact[index[agent]] = True
    intrusion = (uu_depth.max(axis=(0, 2), initial=0.0) > 0) | (uo_depth.max(axis=(0, 1), initial=0.0) > 0)
    per_uav = uav_success(goal, contact, intrusion, err[traj.goal_step] if goal else None, recovery_tolerance)
    return {
        "success": episode_success(per_uav),
        "uav_success": float(per_uav.mean()),
        "collision": collision,
        "collision_step": traj.collisions[0][0] if collision else None,
        "violation": violation,
        "violation_rate": float(in_violation.sum() / live_steps),
        "violation_depth": float(max(uu_depth.max(initial=0.0), uo_depth.max(initial=0.0))),
        "goal": goal,
        "recovered": recovered,
        "min_uav_uav": float(uu.min(initial=np.inf)),
        "min_uav_obstacle": float(surface.min(initial=np.inf)),
        "formation_error_mean": _nanmean(err),
        "formation_error_final": _nanmean(err[-1]),
        "time_to_goal": traj.goal_step * traj.dt if goal else float("nan"),
        "path_length": float(flown.mean()),
        "control_effort": float(effort.mean()),
        "steps": traj.steps,
    }


def _nanmean(values: np.ndarray) -> float:
    finite = values[np.isfinite(values)]
    return float(finite.mean()) if finite.size else float("nan")


def wilson_interval(successes: int, n: int, z: float = 1.959964) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion."""
    if n == 0:
        return float("nan"), float("nan")
    p = successes / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return max(0.0, centre - half), min(1.0, centre + half)


def mean_interval(values: np.ndarray, seed: int = 0, resamples: int = 2000) -> tuple[float, float, float]:
    """Mean and its 95 % percentile-bootstrap interval (seeded, so tables are reproducible)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return float("nan"), float("nan"), float("nan")
    if v.size == 1:
        return float(v[0]), float(v[0]), float(v[0])
    rng = np.random.default_rng(seed)
    means = rng.choice(v, size=(resamples, v.size), replace=True).mean(axis=1)
    lo, hi = np.percentile(means, [2.5, 97.5])
    return float(v.mean()), float(lo), float(hi)


def aggregate(episodes: list[dict[str, Any]]) -> dict[str, Any]:
    """Summary of one policy's episodes: rates with Wilson intervals, means with bootstrap
    intervals, separations as median and worst."""
    n = len(episodes)
    out: dict[str, Any] = {"episodes": n}
    for key in RATE_METRICS:
        k = sum(bool(e[key]) for e in episodes)
        lo, hi = wilson_interval(k, n)
        out[key] = {"rate": k / n if n else float("nan"), "ci95": [lo, hi]}
    for key in MEAN_METRICS:
        mean, lo, hi = mean_interval(np.array([e[key] for e in episodes]))
        out[key] = {"mean": mean, "ci95": [lo, hi]}
    for key in SEPARATION_METRICS:
        v = np.array([e[key] for e in episodes], dtype=float)
        out[key] = {
            "median": float(np.median(v)) if n else float("nan"),
            "worst": float(v.min()) if n else float("nan"),
        }
    return out
