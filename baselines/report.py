"""The harness's outputs: the markdown table, results.json, episodes.csv and the figures."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from baselines.metrics import RATE_METRICS
from ewf_env.training.files import atomic_path, write_text


def _fmt_rate(d: dict) -> str:
    lo, hi = d["ci95"]
    return f"{100 * d['rate']:.0f}% [{100 * lo:.0f}, {100 * hi:.0f}]"


def _fmt_mean(d: dict, digits: int = 2) -> str:
    if not math.isfinite(d["mean"]):
        return "-"
    lo, hi = d["ci95"]
    return f"{d['mean']:.{digits}f} [{lo:.{digits}f}, {hi:.{digits}f}]"


def markdown_table(result: dict[str, Any]) -> str:
    head = [
        "policy",
        "success",
        "UAV success",
        "collision",
        "violation",
        "goal",
        "recovered",
        "min UAV-UAV m (median / worst)",
        "min UAV-obstacle m (median / worst)",
        "violation rate",
        "violation depth m",
        "formation error m (mean)",
        "formation error m (final)",
        "time to goal s",
        "path length m",
        "control effort",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for spec, s in result["summary"].items():
        rates = [_fmt_rate(s[k]) for k in RATE_METRICS]
        row = [spec, rates[0], _fmt_mean(s["uav_success"], 3)] + rates[1:]
        row += [
            f"{s['min_uav_uav']['median']:.2f} / {s['min_uav_uav']['worst']:.2f}",
            f"{s['min_uav_obstacle']['median']:.2f} / {s['min_uav_obstacle']['worst']:.2f}",
        ]
        row += [
            _fmt_mean(s["violation_rate"], 3),
            _fmt_mean(s["violation_depth"]),
            _fmt_mean(s["formation_error_mean"]),
            _fmt_mean(s["formation_error_final"]),
            _fmt_mean(s["time_to_goal"], 1),
            _fmt_mean(s["path_length"], 0),
            _fmt_mean(s["control_effort"], 1),
        ]
        lines.append("| " + " | ".join(row) + " |")
    n = len(result["seeds"])
    lines.append("")
    lines.append(
        f"{n} episode(s) per policy, suite `{result['suite']}`, split `{result['split']}`; "
        "rates with 95 % Wilson intervals, means with 95 % bootstrap intervals."
    )
    return "\n".join(lines)


def write_outputs(result: dict[str, Any], out: Path) -> list[Path]:
    out.mkdir(parents=True, exist_ok=True)
    table = markdown_table(result)
    write_text(out / "results.md", table + "\n")  # each file whole or not at all (a full disk)
    data = {k: v for k, v in result.items() if k != "worst"}
    data["worst_seeds"] = {spec: s for spec, (_, s) in result["worst"].items()}
    write_text(out / "results.json", json.dumps(data, indent=2, default=_json_default))
    keys = list(result["episodes"][0]) if result["episodes"] else []
    with atomic_path(out / "episodes.csv") as tmp, open(tmp, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(result["episodes"])
    from baselines.plots import bar_chart, trajectories_grid

    paths = [out / "results.md", out / "results.json", out / "episodes.csv"]
    paths.append(bar_chart(result["summary"], out / "metrics.png"))
    if result["worst"]:
        paths.append(
            trajectories_grid(
                {f"{spec} (seed {s})": t for spec, (t, s) in result["worst"].items()},
                out / "worst_trajectories.png",
                title="Worst episode of each policy",
            )
        )
    return paths


def _json_default(o: Any) -> Any:
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, np.bool_):
        return bool(o)
    raise TypeError(type(o))
