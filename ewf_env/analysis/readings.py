"""Compare the readings of the paper's open points on the paper scenario (docs/paper_readings.md).

    python -m ewf_env.analysis.readings --out results/readings

runs every combination of the readings below through ``ewf_env.analysis.paper.run_paper`` and writes a
Markdown table (per reading: min distances, mean |difference| to Tables 2 and 3, time to goal)
and the raw JSON (stage 1). The score is the mean |difference| over all 45 entries of Tables 2
and 3; a run is eligible when it passes every check with a margin (the formation recovered to
0.1 m at least ``RECOVERY_MARGIN_S`` before the goal).

The flight is chaotic in the small: changing the last bits of a float moves Table 2 by a few
tenths of a metre. So stage 2 takes the best (anchor, side_rule) pair of stage 1 and flies each
(K, e) from ``--seeds`` starts jittered by +-5 cm; the default is the (K, e) with the lowest mean
score among those eligible on every seed.
"""

from __future__ import annotations

import argparse
import itertools
import json
import time
from pathlib import Path

import numpy as np

from .outputs import prepare_folder
from .paper import PAPER_TABLE2, PAPER_TABLE3, run_paper

GRID = {
    "anchor": ["reference", "centroid"],
    "side_rule": ["relative", "literal"],
    "look_ahead": [10.0, 20.0, 30.0, 40.0, 60.0, 80.0],
    "case22_angle": [0.05, 0.1, 0.2],
}
EXTRA = [  # single-factor ablations around the default
    {"threat_estimate": "nearest_hit"},
    {"sensing": "exact"},
    {"comm_range": 30.0},
    {"e_g": 0.3},
    {"e_g": 0.7},
]


RECOVERY_MARGIN_S = 5.0


def eligible(row: dict) -> bool:
    return (
        bool(row["all_checks"])
        and row["recovered_at"] is not None
        and row["time_to_goal"] is not None
        and row["time_to_goal"] - row["recovered_at"] >= RECOVERY_MARGIN_S
    )


def score(summary: dict) -> float:
    """Mean |ours - paper| over the 20 off-diagonal Table 2 entries and the 25 Table 3 entries."""
    t2 = np.array(summary["table2"], dtype=float)
    t3 = np.array(summary["table3"], dtype=float)
    d = np.concatenate([np.abs(t2 - PAPER_TABLE2)[~np.isnan(PAPER_TABLE2)], np.abs(t3 - PAPER_TABLE3).ravel()])
    return float(np.mean(d))


def _row(overrides: dict, s: dict, wall: float) -> dict:
    return {
        "overrides": overrides,
        "score": round(score(s), 3),
        "table2_mad": s["table2_mean_abs_diff"],
        "table3_mad": s["table3_mean_abs_diff"],
        "min_uav_uav": s["min_uav_uav"],
        "min_uav_obstacle": s["min_uav_obstacle"],
        "time_to_goal": s["time_to_goal"],
        "recovered_at": s["recovered_at"],
        "all_checks": all(s["checks"].values()),
        "wall_s": round(wall, 2),
    }


def robustness(anchor: str, side_rule: str, seeds: int, out: Path) -> list[dict]:
    """Stage 2: every (K, e) from ``seeds`` jittered starts; mean and spread of the score."""
    rows = []
    for k, e in itertools.product(GRID["look_ahead"], GRID["case22_angle"]):
        scores, ok = [], True
        for seed in range(seeds):
            t0 = time.perf_counter()
            over = dict(anchor=anchor, side_rule=side_rule, look_ahead=k, case22_angle=e, start_jitter=0.05)
            _, s = run_paper(seed=seed, **over)
            r = _row(over, s, time.perf_counter() - t0)
            scores.append(r["score"])
            ok &= eligible(r)
        rows.append(
            {
                "look_ahead": k,
                "case22_angle": e,
                "mean_score": round(float(np.mean(scores)), 3),
                "sd_score": round(float(np.std(scores)), 3),
                "eligible_on_every_seed": ok,
            }
        )
        print(rows[-1], flush=True)
    rows.sort(key=lambda r: (not r["eligible_on_every_seed"], r["mean_score"]))
    (out / "robustness.json").write_text(json.dumps(rows, indent=2))
    lines = [
        f"Stage 2: anchor={anchor}, side_rule={side_rule}, {seeds} starts jittered by +-5 cm",
        "",
        "| K (m) | e (rad) | mean score (m) | sd (m) | eligible on every seed |",
        "|---|---|---|---|---|",
    ]
    lines += [
        f"| {r['look_ahead']} | {r['case22_angle']} | {r['mean_score']} | {r['sd_score']} | "
        f"{r['eligible_on_every_seed']} |"
        for r in rows
    ]
    (out / "robustness.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("results/readings"))
    parser.add_argument("--seeds", type=int, default=5, help="jittered starts per (K, e) in stage 2; 0 skips it")
    parser.add_argument("--skip-grid", action="store_true", help="only stage 2 (anchor=reference, side_rule=relative)")
    args = parser.parse_args(argv)
    if args.seeds < 0:
        parser.error(f"--seeds must be >= 0 (0 skips stage 2), got {args.seeds}")
    try:
        prepare_folder(args.out, "--out")
    except ValueError as exc:
        parser.error(str(exc))
    if args.skip_grid:
        args.out.mkdir(parents=True, exist_ok=True)
        robustness("reference", "relative", args.seeds, args.out)
        return 0
    args.out.mkdir(parents=True, exist_ok=True)
    keys = list(GRID)
    runs = [dict(zip(keys, values)) for values in itertools.product(*GRID.values())] + EXTRA
    rows = []
    for overrides in runs:
        t0 = time.perf_counter()
        _, s = run_paper(**overrides)
        rows.append(_row(overrides, s, time.perf_counter() - t0))
        print(rows[-1], flush=True)
    (args.out / "readings.json").write_text(json.dumps(rows, indent=2))
    lines = [
        "| reading | mean abs diff T2+T3 (m) | T2 (m) | T3 (m) | min UAV-UAV (m) | min UAV-obstacle centre (m) "
        "| time to goal (s) | recovered at (s) | all checks | eligible |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in sorted(rows, key=lambda r: (not eligible(r), r["score"])):
        name = ", ".join(f"{k}={v}" for k, v in r["overrides"].items())
        lines.append(
            f"| {name} | {r['score']} | {r['table2_mad']} | {r['table3_mad']} | {r['min_uav_uav']} | "
            f"{r['min_uav_obstacle']} | {r['time_to_goal']} | {r['recovered_at']} | {r['all_checks']} | {eligible(r)} |"
        )
    (args.out / "readings.md").write_text("\n".join(lines) + "\n")
    print("\n".join(lines))
    if args.seeds > 0:
        best = min((r for r in rows if eligible(r) and "anchor" in r["overrides"]), key=lambda r: r["score"])
        robustness(best["overrides"]["anchor"], best["overrides"]["side_rule"], args.seeds, args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
