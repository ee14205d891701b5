"""Reproduce the paper's simulation (Sec. 5) through the PettingZoo env and the EWF expert.

    python -m ewf_env.paper --out results/paper

prints Table 2 and Table 3 beside the paper's values, the minimum distances, the time to goal,
the final formation error per UAV and the side on which each UAV passed each obstacle, and writes
``DIR/paper.json`` (schema in docs/paper.md) and the figures ``DIR/fig7_trajectories.png`` ...
``DIR/fig11_formation_error.png``.

Another scenario (a shipped name or a JSON path) is flown and drawn the same way; the comparison
with the paper's Tables 2-3 is made only for the paper's geometry (Table 1's starts, obstacles and
goal) and skipped otherwise. ``--video PATH`` also saves the episode as an MP4 (or a GIF).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..core.expert import EWFExpert
from ..core.formation_env import EWFFormationEnv
from ..core.scenario import Scenario, load_scenario
from .outputs import prepare_folder
from .rollout import Trajectory, run_episode

# Table 2: minimum distances among all UAVs (m). The printed header reads UAV1 UAV3 UAV4 UAV5 UAV2
# but the rows are symmetric only with the columns in the order UAV1..UAV5 (diagonal omitted).
PAPER_TABLE2 = np.array(
    [
        [np.nan, 10.3306, 20.5457, 13.4608, 7.7961],
        [10.3306, np.nan, 9.1619, 8.7658, 7.5794],
        [20.5457, 9.1619, np.nan, 9.0212, 10.6476],
        [13.4608, 8.7658, 9.0212, np.nan, 8.0797],
        [7.7961, 7.5794, 10.6476, 8.0797, np.nan],
    ]
)
# Table 3: minimum distances from each UAV to the obstacles (m), obstacles x UAVs, centre distances.
# Obstacle 5's UAV4 and UAV5 entries are both 67.1168 in the paper, probably a copy error.
PAPER_TABLE3 = np.array(
    [
        [68.0039, 69.0378, 72.0843, 74.8391, 65.5779],
        [79.3504, 71.2546, 70.6542, 79.6127, 70.7104],
        [67.2488, 62.9329, 67.7533, 70.5871, 72.8652],
        [69.8312, 65.0306, 68.3574, 75.5162, 67.5151],
        [65.3589, 81.0273, 78.2590, 67.1168, 67.1168],
    ]
)
PAPER_SAFE_UAV = 5.0
PAPER_SAFE_OBSTACLE_CENTRE = 50.0
# The paper's "converge" (Fig. 11), read as every UAV back within 0.1 m of its formation position.
# Not the harness's success tolerance (ewf_env.core.outcome.RECOVERY_TOLERANCE, 0.5 m at the goal
# step): this one reads a figure, that one is a pass/fail rule for any policy.
CONVERGENCE_TOLERANCE = 0.1  # m
VIDEO_EVERY = 20  # --video keeps one frame in this many steps: 0.4 s of flight, ~150 frames for the paper
VIDEO_FPS = 10.0  # so the 59 s paper episode plays in 15 s


def _broadcast(value: Any, n: int) -> np.ndarray:
    return np.broadcast_to(np.asarray(value, dtype=float), (n,))


def is_paper_geometry(sc: Scenario) -> bool:
    """Whether ``sc`` flies Table 1's geometry (start positions and headings, obstacles, goal), the
    one the paper's Tables 2-3 were measured on. Other fields (readings such as ``anchor``) may differ."""
    paper = load_scenario("paper")
    return (
        sc.n_uavs == paper.n_uavs
        and sc.n_obstacles == paper.n_obstacles
        and np.array_equal(sc.start_positions, paper.start_positions)
        and np.array_equal(_broadcast(sc.start_headings, sc.n_uavs), _broadcast(paper.start_headings, paper.n_uavs))
        and np.array_equal(sc.obstacles, paper.obstacles)
        and np.array_equal(sc.goal, paper.goal)
    )


def safety_checks(sc: Scenario) -> tuple[str, str, float]:
    """Names of the two safety checks of ``sc`` and the obstacle threshold: the centre distance
    (radius + ``d_safe_obstacle``) when all obstacles have one radius, as in Table 1 (50 m), else the
    surface distance ``d_safe_obstacle``."""
    uav_key = f"uav_pairs_beyond_{sc.d_safe_uav:g}m"
    radii = sc.obstacles[:, 2]
    if radii.size and np.all(radii == radii[0]):
        threshold = float(radii[0]) + sc.d_safe_obstacle
        return uav_key, f"obstacles_beyond_{threshold:g}m_centre", threshold
    return uav_key, f"obstacles_beyond_{sc.d_safe_obstacle:g}m_surface", sc.d_safe_obstacle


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


def recovery(traj: Trajectory, tolerance: float = CONVERGENCE_TOLERANCE) -> dict[str, Any]:
    """When every UAV was last farther than ``tolerance`` from its formation position."""
    err = traj.formation_error
    last_bad = np.nonzero(np.any(err > tolerance, axis=1))[0]
    t_rec = (
        round(float(traj.time[last_bad[-1] + 1]), 4)
        if last_bad.size and last_bad[-1] + 1 < err.shape[0]
        else (None if last_bad.size else 0.0)
    )
    goal_t = None if traj.goal_step is None else traj.goal_step * traj.dt
    return {
        "recovered_at": t_rec,
        "recovered_before_goal": t_rec is not None and goal_t is not None and t_rec <= goal_t,
    }


def _min(a: np.ndarray) -> float | None:
    """Smallest finite entry, or None (one UAV, no obstacles, or nothing flown)."""
    finite = a[np.isfinite(a)]
    return None if finite.size == 0 else float(finite.min())


def summarise(traj: Trajectory, scenario: Scenario | None = None) -> dict[str, Any]:
    """The paper's tables and the scalar outcomes of one run (see docs/paper.md for the schema).

    ``scenario`` is the one flown (default: the paper's); its safety ranges name and set the checks,
    and the paper's values are compared only when it flies the paper's geometry
    (:func:`is_paper_geometry`); otherwise ``paper_table2``, ``paper_table3`` and the differences
    are null and ``paper_comparison`` says why.
    """
    sc = load_scenario("paper") if scenario is None else scenario
    compare = is_paper_geometry(sc)
    uu = traj.uav_distances().min(axis=0)
    np.fill_diagonal(uu, np.nan)
    uo = traj.obstacle_centre_distances().min(axis=0)
    surface = uo - traj.obstacles[:, 2:3]
    diff2 = np.abs(uu - PAPER_TABLE2) if compare and uu.shape == PAPER_TABLE2.shape else None
    diff3 = np.abs(uo - PAPER_TABLE3) if compare and uo.shape == PAPER_TABLE3.shape else None
    final_err = traj.formation_error[-1]
    rec = recovery(traj)
    uav_key, obstacle_key, obstacle_threshold = safety_checks(sc)
    min_uu, min_uo, min_surface = _min(uu), _min(uo), _min(surface)
    obstacle_margin = min_uo if obstacle_key.endswith("_centre") else min_surface

    def nan_to_none(a: np.ndarray) -> list:
        return [[None if not np.isfinite(v) else round(float(v), 4) for v in row] for row in a]

    def rounded(v: float | None) -> float | None:
        return None if v is None else round(v, 4)

    comparison = {
        "paper_table2": nan_to_none(PAPER_TABLE2) if compare else None,
        "paper_table3": nan_to_none(PAPER_TABLE3) if compare else None,
        "table2_mean_abs_diff": None if diff2 is None else round(float(np.nanmean(diff2)), 4),
        "table3_mean_abs_diff": None if diff3 is None else round(float(np.nanmean(diff3)), 4),
    }
    if not compare:
        comparison["paper_comparison"] = (
            f"skipped: scenario {sc.name!r} does not fly the paper's Table 1 "
            "geometry (start positions and headings, obstacles, goal)"
        )
    return {
        "agents": traj.agents,
        "table2": nan_to_none(uu),
        "table3": nan_to_none(uo),
        "table3_surface": nan_to_none(surface),
        **comparison,
        "min_uav_uav": rounded(min_uu),
        "min_uav_obstacle": rounded(min_uo),
        "min_uav_obstacle_surface": rounded(min_surface),
        "time_to_goal": None if traj.goal_step is None else round(traj.goal_step * traj.dt, 4),
        "final_formation_error": [round(float(v), 6) for v in final_err],
        "recovered_at": rec["recovered_at"],
        "recovered_before_goal": rec["recovered_before_goal"],
        "sides": passing_sides(traj),
        "collisions": [list(c) for c in traj.collisions],
        "steps": traj.steps,
        "checks": {
            uav_key: min_uu is None or min_uu > sc.d_safe_uav,
            obstacle_key: obstacle_margin is None or obstacle_margin > obstacle_threshold,
            "recovered_within_0.1m_before_goal": bool(rec["recovered_before_goal"]),
            "goal_reached": traj.goal_step is not None,
        },
    }


def run_scenario(
    scenario: str | Path | dict | Scenario = "paper", seed: int = 0, video_every: int | None = None, **overrides: Any
) -> tuple[Trajectory, dict[str, Any], Scenario, list[np.ndarray]]:
    """Fly ``scenario`` (plus ``overrides``) with the observation-only EWF expert and summarise it.

    Returns the trajectory, the summary, the scenario flown (``env.scenario``) and, with
    ``video_every``, the ``render_mode="rgb_array"`` frames at reset, every ``video_every`` steps and
    at the end (``ewf_env.core.video.FrameRecorder``; rendering leaves the flight unchanged), else [].
    ``seed`` matters only with overrides that add randomness (``start_jitter``, ``heading_jitter``).
    """
    from ..core.video import FrameRecorder

    env = EWFFormationEnv(scenario, render_mode=None if video_every is None else "rgb_array", **overrides)
    expert = EWFExpert(env)
    try:
        if video_every is None:
            frames: list[np.ndarray] = []
            traj = run_episode(env, expert.act, seed=seed)
        else:
            rec = FrameRecorder(env, video_every)
            traj = run_episode(env, rec.policy(expert.act), seed=seed, on_step=rec.on_step)
            frames = rec.frames
    finally:
        env.close()
    return traj, summarise(traj, env.scenario), env.scenario, frames


def run_paper(seed: int = 0, **overrides: Any) -> tuple[Trajectory, dict[str, Any]]:
    """Fly the paper scenario with the observation-only EWF expert and summarise it.

    ``seed`` matters only with overrides that add randomness (``start_jitter``, ``heading_jitter``).
    """
    traj, summary, _, _ = run_scenario("paper", seed, **overrides)
    return traj, summary


def _table(title: str, ours: list, paper: list | None, rows: list[str], cols: list[str]) -> str:
    """Rows of ``ours (paper)`` cells, or of ``ours`` alone when ``paper`` is None."""
    lines = [title, " " * 10 + "".join(f"{c:>20}" for c in cols)]
    for k, (r, a) in enumerate(zip(rows, ours)):
        b = [None] * len(a) if paper is None else paper[k]
        cells = "".join(
            "".rjust(20) if x is None else (f"{x:9.2f}" if y is None else f"{x:9.2f} ({y:7.2f})").rjust(20)
            for x, y in zip(a, b)
        )
        lines.append(f"{r:<10}" + cells)
    return "\n".join(lines)


def _metres(v: float | None) -> str:
    return "none" if v is None else f"{v:.3f} m"


def report(s: dict[str, Any], scenario: Scenario | None = None) -> str:
    """The printed tables and outcomes of summary ``s`` of a flight of ``scenario`` (default: the paper's)."""
    sc = load_scenario("paper") if scenario is None else scenario
    uavs = [f"UAV{i + 1}" for i in range(len(s["agents"]))]
    obst = [f"Obstacle{m + 1}" for m in range(len(s["table3"]))]
    _, obstacle_key, obstacle_threshold = safety_checks(sc)
    if s["paper_table2"] is not None:
        note = []
        if s.get("overrides"):
            note = [
                "  (flown with the overrides "
                + ", ".join(f"{k}={v!r}" for k, v in s["overrides"].items())
                + "; the paper's values are for Table 1 as printed)"
            ]
        tables = [
            _table("Table 2: minimum UAV-UAV distance, m: ours (paper)", s["table2"], s["paper_table2"], uavs, uavs),
            f"  mean |ours - paper| = {s['table2_mean_abs_diff']} m",
            *note,
            "",
            _table(
                "Table 3: minimum UAV-obstacle centre distance, m: ours (paper)",
                s["table3"],
                s["paper_table3"],
                obst,
                uavs,
            ),
            f"  mean |ours - paper| = {s['table3_mean_abs_diff']} m",
            *note,
            "",
        ]
    else:
        tables = [
            _table(f"Table 2: minimum UAV-UAV distance, m (scenario {sc.name!r})", s["table2"], None, uavs, uavs),
            "",
            _table(
                f"Table 3: minimum UAV-obstacle centre distance, m (scenario {sc.name!r})",
                s["table3"],
                None,
                obst,
                uavs,
            ),
            "",
            f"paper comparison {s['paper_comparison']}",
            "",
        ]
    if obstacle_key.endswith("_centre"):
        obstacle_lines = [
            (
                f"min UAV-obstacle centre distance: {_metres(s['min_uav_obstacle'])} "
                f"(safety range {obstacle_threshold:g} m)"
            )
        ]
    else:
        obstacle_lines = [
            f"min UAV-obstacle centre distance: {_metres(s['min_uav_obstacle'])}",
            (
                f"min UAV-obstacle surface distance: {_metres(s['min_uav_obstacle_surface'])} "
                f"(safety range {obstacle_threshold:g} m)"
            ),
        ]
    out = [
        *tables,
        f"min UAV-UAV distance:            {_metres(s['min_uav_uav'])} (safety range {sc.d_safe_uav:g} m)",
        *obstacle_lines,
        f"time to goal:                     {s['time_to_goal']} s",
        f"formation recovered (<= 0.1 m):   at {s['recovered_at']} s, before goal: {s['recovered_before_goal']}",
        "final formation error per UAV:    " + ", ".join(f"{v:.4f}" for v in s["final_formation_error"]) + " m",
        "sides passed (per obstacle):",
    ]
    for name, row in zip(obst, s["sides"]):
        out.append(f"  {name}: " + ", ".join(f"{u}={side}" for u, side in zip(uavs, row)))
    out.append("checks: " + ", ".join(f"{k}={v}" for k, v in s["checks"].items()))
    return "\n".join(out)


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an int >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an int >= 1, got {text!r}")
    return value


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"expected a number > 0, got {text!r}")
    return value


def main(argv: list[str] | None = None) -> int:
    from ..core.scenario import ScenarioError, scenario_names

    parser = argparse.ArgumentParser(
        prog="python -m ewf_env.paper",
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "scenario",
        nargs="?",
        default=None,
        help=f"a shipped scenario ({', '.join(scenario_names())}) or a JSON path; default paper",
    )
    parser.add_argument(
        "--scenario",
        dest="scenario_option",
        metavar="SCENARIO",
        default=None,
        help="the same as the positional argument",
    )
    parser.add_argument("--out", type=Path, default=Path("results/paper"), help="output folder")
    parser.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    parser.add_argument(
        "--set",
        nargs="*",
        default=[],
        metavar="FIELD=VALUE",
        help="scenario overrides, e.g. anchor=centroid look_ahead=10 (JSON values)",
    )
    parser.add_argument(
        "--video",
        type=Path,
        default=None,
        metavar="PATH",
        help="also save the episode as a video: .mp4 (imageio-ffmpeg or an ffmpeg binary; "
        "else a .gif is written with a warning) or .gif; paper.json is unchanged",
    )
    parser.add_argument(
        "--video-every",
        type=_positive_int,
        default=VIDEO_EVERY,
        metavar="K",
        help=f"keep one frame in K steps (default {VIDEO_EVERY})",
    )
    parser.add_argument(
        "--video-fps",
        type=_positive_float,
        default=VIDEO_FPS,
        metavar="FPS",
        help=f"frames a second of the video (default {VIDEO_FPS:g})",
    )
    args = parser.parse_args(argv)
    if args.scenario is not None and args.scenario_option is not None and args.scenario != args.scenario_option:
        parser.error(f"two scenarios given: {args.scenario!r} and --scenario {args.scenario_option!r}")
    source = args.scenario if args.scenario is not None else (args.scenario_option or "paper")
    if args.video is not None and args.video.suffix.lower() not in (".mp4", ".gif"):
        parser.error(f"--video must end in .mp4 or .gif, got {str(args.video)!r}")
    overrides = {}
    for item in args.set:
        key, eq, value = item.partition("=")
        if not eq:
            parser.error(f"--set takes FIELD=VALUE items, got {item!r} (a scenario goes before --set)")
        try:
            overrides[key] = json.loads(value)
        except json.JSONDecodeError:
            overrides[key] = value
    try:  # the scenario checked before the output folder is touched or anything flies
        load_scenario(source, **overrides)
    except ScenarioError as err:
        parser.error(str(err))
    try:  # before the flight: a folder that cannot be written fails now (the video's first)
        if args.video is not None:
            if args.video.is_dir():
                raise ValueError(f"--video {args.video} is a folder; give a .mp4 or .gif file path")
            prepare_folder(args.video.parent, f"--video {args.video}: its folder")
        prepare_folder(args.out, "--out")
    except ValueError as exc:
        parser.error(str(exc))
    t0 = time.perf_counter()
    try:
        traj, summary, scenario, frames = run_scenario(
            source, video_every=None if args.video is None else args.video_every, **overrides
        )
    except ScenarioError as err:
        parser.error(str(err))
    summary["wall_clock_s"] = round(time.perf_counter() - t0, 3)
    if source != "paper":
        summary["scenario"] = source
    summary["overrides"] = overrides
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / "paper.json").write_text(json.dumps(summary, indent=2))
    print(report(summary, scenario))
    if not args.no_figures:
        from .figures import paper_figures

        for path in paper_figures(traj, args.out, scenario):
            print("wrote", path)
    if args.video is not None:
        from ..core.video import save_video

        written = save_video(frames, args.video, fps=args.video_fps)
        print(
            "wrote",
            written,
            f"({len(frames)} frames, one in {args.video_every} steps, {written.stat().st_size / 1e6:.2f} MB)",
        )
    print("wrote", args.out / "paper.json", f"({summary['wall_clock_s']} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
