"""Reproduce the paper's simulation (Sec. 5) through the PettingZoo env and the EWF expert.

    python -m ewf_env.paper --out results/paper

prints Table 2 and Table 3 beside the paper's values, the minimum distances, the time to goal,
the final formation error per UAV and the side on which each UAV passed each obstacle, and writes
``DIR/paper.json`` (schema in docs/paper.md) and the figures ``DIR/fig7_trajectories.png`` ...
``DIR/fig11_formation_error.png``.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..core.formation_env import EWFFormationEnv
from ..core.expert import EWFExpert
from .rollout import Trajectory, run_episode

# Table 2: minimum distances among all UAVs (m). The printed header reads UAV1 UAV3 UAV4 UAV5 UAV2
# but the rows are symmetric only with the columns in the order UAV1..UAV5 (diagonal omitted).
PAPER_TABLE2 = np.array([
    [np.nan, 10.3306, 20.5457, 13.4608, 7.7961],
    [10.3306, np.nan, 9.1619, 8.7658, 7.5794],
    [20.5457, 9.1619, np.nan, 9.0212, 10.6476],
    [13.4608, 8.7658, 9.0212, np.nan, 8.0797],
    [7.7961, 7.5794, 10.6476, 8.0797, np.nan],
])
# Table 3: minimum distances from each UAV to the obstacles (m), obstacles x UAVs, centre distances.
# Obstacle 5's UAV4 and UAV5 entries are both 67.1168 in the paper, probably a copy error.
PAPER_TABLE3 = np.array([
    [68.0039, 69.0378, 72.0843, 74.8391, 65.5779],
    [79.3504, 71.2546, 70.6542, 79.6127, 70.7104],
    [67.2488, 62.9329, 67.7533, 70.5871, 72.8652],
    [69.8312, 65.0306, 68.3574, 75.5162, 67.5151],
    [65.3589, 81.0273, 78.2590, 67.1168, 67.1168],
])
PAPER_SAFE_UAV = 5.0
PAPER_SAFE_OBSTACLE_CENTRE = 50.0
RECOVERY_TOLERANCE = 0.1  # m: "all UAVs back within 0.1 m of their formation positions"


def passing_sides(traj: Trajectory) -> list[list[str | None]]:
    """Per obstacle, per UAV: "left" or "right" of the obstacle (seen along the direction of travel
    from start centre to goal) when the UAV passed abeam of it, or None if it never did."""
    start = traj.position[0].mean(axis=0)
    axis = traj.goal - start
    axis = axis / np.hypot(*axis)
    normal = np.array([-axis[1], axis[0]])
    out = []
    for ox, oy, _ in traj.obstacles:
        rel = traj.position - np.array([ox, oy])
        along = rel @ axis
        across = rel @ normal
        row = []
        for i in range(traj.position.shape[1]):
            live = traj.alive[:, i]
            cross = np.nonzero(live[1:] & (along[:-1, i] < 0) & (along[1:, i] >= 0))[0]
            row.append(None if cross.size == 0 else ("left" if across[cross[0] + 1, i] > 0 else "right"))
        out.append(row)
    return out


def recovery(traj: Trajectory, tolerance: float = RECOVERY_TOLERANCE) -> dict[str, Any]:
    """When every UAV was last farther than ``tolerance`` from its formation position."""
    err = traj.formation_error
    last_bad = np.nonzero(np.any(err > tolerance, axis=1))[0]
    t_rec = round(float(traj.time[last_bad[-1] + 1]), 4) if last_bad.size and last_bad[-1] + 1 < err.shape[0] else (
        None if last_bad.size else 0.0)
    goal_t = None if traj.goal_step is None else traj.goal_step * traj.dt
    return {
        "recovered_at": t_rec,
        "recovered_before_goal": t_rec is not None and goal_t is not None and t_rec <= goal_t,
    }


def summarise(traj: Trajectory) -> dict[str, Any]:
    """The paper's tables and the scalar outcomes of one run (see docs/paper.md for the schema)."""
    uu = traj.uav_distances().min(axis=0)
    np.fill_diagonal(uu, np.nan)
    uo = traj.obstacle_centre_distances().min(axis=0)
    surface = uo - traj.obstacles[:, 2:3]
    diff2 = np.abs(uu - PAPER_TABLE2) if uu.shape == PAPER_TABLE2.shape else None
    diff3 = np.abs(uo - PAPER_TABLE3) if uo.shape == PAPER_TABLE3.shape else None
    final_err = traj.formation_error[-1]
    rec = recovery(traj)

    def nan_to_none(a: np.ndarray) -> list:
        return [[None if not np.isfinite(v) else round(float(v), 4) for v in row] for row in a]

    return {
        "agents": traj.agents,
        "table2": nan_to_none(uu),
        "table3": nan_to_none(uo),
        "table3_surface": nan_to_none(surface),
        "paper_table2": nan_to_none(PAPER_TABLE2),
        "paper_table3": nan_to_none(PAPER_TABLE3),
        "table2_mean_abs_diff": None if diff2 is None else round(float(np.nanmean(diff2)), 4),
        "table3_mean_abs_diff": None if diff3 is None else round(float(np.nanmean(diff3)), 4),
        "min_uav_uav": round(float(np.nanmin(uu)), 4),
        "min_uav_obstacle": round(float(uo.min()), 4),
        "min_uav_obstacle_surface": round(float(surface.min()), 4),
        "time_to_goal": None if traj.goal_step is None else round(traj.goal_step * traj.dt, 4),
        "final_formation_error": [round(float(v), 6) for v in final_err],
        "recovered_at": rec["recovered_at"],
        "recovered_before_goal": rec["recovered_before_goal"],
        "sides": passing_sides(traj),
        "collisions": [list(c) for c in traj.collisions],
        "steps": traj.steps,
        "checks": {
            "uav_pairs_beyond_5m": bool(np.nanmin(uu) > PAPER_SAFE_UAV),
            "obstacles_beyond_50m_centre": bool(uo.min() > PAPER_SAFE_OBSTACLE_CENTRE),
            "recovered_within_0.1m_before_goal": bool(rec["recovered_before_goal"]),
            "goal_reached": traj.goal_step is not None,
        },
    }


def run_paper(seed: int = 0, **overrides: Any) -> tuple[Trajectory, dict[str, Any]]:
    """Fly the paper scenario with the observation-only EWF expert and summarise it.

    ``seed`` matters only with overrides that add randomness (``start_jitter``, ``heading_jitter``).
    """
    env = EWFFormationEnv("paper", **overrides)
    expert = EWFExpert(env)
    try:
        traj = run_episode(env, expert.act, seed=seed)
    finally:
        env.close()
    return traj, summarise(traj)


def _table(title: str, ours: list, paper: list, rows: list[str], cols: list[str]) -> str:
    lines = [title, " " * 10 + "".join(f"{c:>20}" for c in cols)]
    for r, a, b in zip(rows, ours, paper):
        cells = "".join("".rjust(20) if x is None else f"{x:9.2f} ({y:7.2f})".rjust(20) for x, y in zip(a, b))
        lines.append(f"{r:<10}" + cells)
    return "\n".join(lines)


def report(s: dict[str, Any]) -> str:
    uavs = [f"UAV{i + 1}" for i in range(len(s["agents"]))]
    obst = [f"Obstacle{m + 1}" for m in range(len(s["table3"]))]
    out = [
        _table("Table 2: minimum UAV-UAV distance, m: ours (paper)", s["table2"], s["paper_table2"], uavs, uavs),
        f"  mean |ours - paper| = {s['table2_mean_abs_diff']} m",
        "",
        _table("Table 3: minimum UAV-obstacle centre distance, m: ours (paper)", s["table3"], s["paper_table3"], obst, uavs),
        f"  mean |ours - paper| = {s['table3_mean_abs_diff']} m",
        "",
        f"min UAV-UAV distance:            {s['min_uav_uav']:.3f} m (safety range 5 m)",
        f"min UAV-obstacle centre distance: {s['min_uav_obstacle']:.3f} m (safety range 50 m)",
        f"time to goal:                     {s['time_to_goal']} s",
        f"formation recovered (<= 0.1 m):   at {s['recovered_at']} s, before goal: {s['recovered_before_goal']}",
        "final formation error per UAV:    " + ", ".join(f"{v:.4f}" for v in s["final_formation_error"]) + " m",
        "sides passed (per obstacle):",
    ]
    for name, row in zip(obst, s["sides"]):
        out.append(f"  {name}: " + ", ".join(f"{u}={side}" for u, side in zip(uavs, row)))
    out.append("checks: " + ", ".join(f"{k}={v}" for k, v in s["checks"].items()))
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("results/paper"), help="output folder")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument("--set", nargs="*", default=[], metavar="FIELD=VALUE",
                        help="scenario overrides, e.g. anchor=centroid look_ahead=10 (JSON values)")
    args = parser.parse_args(argv)
    overrides = {}
    for item in args.set:
        key, _, value = item.partition("=")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key] = value
    t0 = time.perf_counter()
    traj, summary = run_paper(**overrides)
    summary["wall_clock_s"] = round(time.perf_counter() - t0, 3)
    summary["overrides"] = overrides
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "paper.json").write_text(json.dumps(summary, indent=2))
    print(report(summary))
    if not args.no_figures:
        from .figures import paper_figures

        for path in paper_figures(traj, args.out):
            print("wrote", path)
    print("wrote", args.out / "paper.json", f"({summary['wall_clock_s']} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
