"""One table of several harness result folders flown on the same fields, each policy against a
reference policy field by field (the tables of docs/training.md):

    python scripts/compare_runs.py results/s7_test200_scripted results/s8_test200_teacher_s0 \
        results/s8_test200_teacher_s1 results/s8_test200_teacher_s2 --reference ewf

Reads each folder's ``episodes.csv`` (``python -m baselines.evaluate --out FOLDER``). Columns:
success (count, 95 % Wilson interval), mean per-UAV success, contact, intrusion, recovered, the
worst obstacle clearance (m from the surface) and, against the reference, fixes (fields the
policy succeeds in and the reference fails) and breaks (the other way round). Every policy must
have flown exactly the reference's fields, or the script stops and says which differ.
"""

from __future__ import annotations

import argparse
import csv
import statistics
import sys
from pathlib import Path

from baselines.metrics import wilson_interval


def load(folders: list[Path]) -> dict[str, dict[int, dict[str, str]]]:
    """policy -> seed -> the episode's row, over every folder (a policy named twice is an error)."""
    out: dict[str, dict[int, dict[str, str]]] = {}
    for folder in folders:
        path = folder / "episodes.csv"
        if not path.exists():
            raise SystemExit(f"{path}: no such file (give folders written by baselines.evaluate --out)")
        found: dict[str, dict[int, dict[str, str]]] = {}
        with open(path, newline="", encoding="utf-8") as fh:
            for row in csv.DictReader(fh):
                found.setdefault(row["policy"], {})[int(row["seed"])] = row
        for policy, rows in found.items():
            if policy in out:
                raise SystemExit(f"{path}: policy {policy!r} is also in an earlier folder")
            out[policy] = rows
    return out


def table(runs: dict[str, dict[int, dict[str, str]]], reference: str) -> str:
    if reference not in runs:
        raise SystemExit(f"--reference {reference!r} is not among the policies: {', '.join(runs)}")
    ref = runs[reference]
    lines = [
        "| policy | success | UAV success | contact | intrusion | recovered | worst obstacle clearance m "
        f"| fixes / breaks vs {reference} |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for name, rows in runs.items():
        if set(rows) != set(ref):
            raise SystemExit(f"{name} flew other fields than {reference} ({len(rows)} vs {len(ref)} seeds)")
        n = len(rows)

        def count(column: str, rows=rows) -> int:
            return sum(r[column] == "True" for r in rows.values())

        k = count("success")
        lo, hi = wilson_interval(k, n)
        uav = statistics.mean(float(r["uav_success"]) for r in rows.values())
        worst = min(float(r["min_uav_obstacle"]) for r in rows.values())
        fixes = sum(r["success"] == "True" and ref[s]["success"] != "True" for s, r in rows.items())
        breaks = sum(r["success"] != "True" and ref[s]["success"] == "True" for s, r in rows.items())
        versus = "-" if name == reference else f"{fixes} / {breaks}"
        lines.append(
            f"| {name} | {100 * k / n:.1f}% [{100 * lo:.0f}, {100 * hi:.0f}] ({k}) | {uav:.3f} "
            f"| {100 * count('collision') / n:.1f}% | {100 * count('violation') / n:.1f}% "
            f"| {100 * count('recovered') / n:.0f}% | {worst:.2f} | {versus} |"
        )
    seeds = sorted(ref)
    lines.append("")
    lines.append(f"{len(seeds)} fields, seeds {seeds[0]}-{seeds[-1]}; success counts in brackets after the interval.")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folders", nargs="+", type=Path, help="folders written by baselines.evaluate --out")
    parser.add_argument("--reference", default="ewf", help="the policy fixes and breaks are counted against")
    args = parser.parse_args(argv)
    print(table(load(args.folders), args.reference))
    return 0


if __name__ == "__main__":
    sys.exit(main())
