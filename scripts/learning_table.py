"""The README's learning table: every policy on every suite, one cell per suite, from harness folders.

    python scripts/learning_table.py \
        --suite open results/test_open600_scripted results/test_open600_learned \
        --suite medium results/medium_test_cbf_orca results/test_medium_learned \
        --label residual:runs/s15_mix600k_s1/teacher="mix fit, seed 1" \
        --mean "mix fit, 3 seeds"="mix fit, seed 0","mix fit, seed 1","mix fit, seed 2"

A cell is success (% of fields) / mean per-UAV success / contact (% of fields). Every policy of a
suite must have flown the same fields (as in ``compare_runs.py``, whose reader this uses); a
policy absent from a suite gets "-". A ``--mean`` row gives the mean over the named rows, with the
lowest and highest success in brackets; ``--skip POLICY`` leaves a policy's rows out.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import sys
from pathlib import Path

_spec = importlib.util.spec_from_file_location("compare_runs", Path(__file__).with_name("compare_runs.py"))
compare_runs = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(compare_runs)

Cell = tuple[float, float, float]  # success %, mean per-UAV success, contact %


def cells(folders: list[Path], skip: frozenset[str] = frozenset()) -> dict[str, Cell]:
    """policy -> its cell on the fields these folders flew (the same fields for every policy), but
    for the policies in ``skip``."""
    runs = {name: rows for name, rows in compare_runs.load(folders).items() if name not in skip}
    fields = {name: set(rows) for name, rows in runs.items()}
    first = next(iter(fields.values()))
    for name, seeds in fields.items():
        if seeds != first:
            raise SystemExit(f"{name} flew other fields than {next(iter(fields))} in {', '.join(map(str, folders))}")
    out = {}
    for name, rows in runs.items():
        n = len(rows)
        out[name] = (
            100 * sum(r["success"] == "True" for r in rows.values()) / n,
            statistics.mean(float(r["uav_success"]) for r in rows.values()),
            100 * sum(r["collision"] == "True" for r in rows.values()) / n,
        )
    return out


def table(suites: dict[str, dict[str, Cell]], means: dict[str, list[str]]) -> str:
    order: list[str] = []
    for by_policy in suites.values():
        order += [p for p in by_policy if p not in order]
    lines = ["| policy | " + " | ".join(suites) + " |", "|---|" + "---|" * len(suites)]
    for policy in order:
        row = [f"{c[0]:.1f}% / {c[1]:.3f} / {c[2]:.0f}%" if (c := s.get(policy)) else "-" for s in suites.values()]
        lines.append(f"| {policy} | " + " | ".join(row) + " |")
    for name, members in means.items():
        missing = [m for m in members if m not in order]
        if missing:
            raise SystemExit(f"--mean {name}: {', '.join(missing)} not among the policies: {', '.join(order)}")
        row = []
        for s in suites.values():
            got = [s[m] for m in members if m in s]
            if len(got) != len(members):
                row.append("-")
                continue
            succ = [c[0] for c in got]
            row.append(
                f"**{statistics.mean(succ):.1f}%** [{min(succ):.1f}, {max(succ):.1f}] / "
                f"{statistics.mean(c[1] for c in got):.3f} / {statistics.mean(c[2] for c in got):.0f}%"
            )
        lines.append(f"| **{name}** | " + " | ".join(row) + " |")
    return "\n".join(lines)


def _pair(text: str, flag: str) -> tuple[str, str]:
    old, sep, new = text.partition("=")
    if not sep or not old or not new:
        raise SystemExit(f"{flag} {text!r}: give NAME=VALUE")
    return old, new


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--suite", nargs="+", action="append", required=True, metavar=("NAME", "FOLDER"))
    parser.add_argument("--label", action="append", default=[], metavar="POLICY=LABEL")
    parser.add_argument("--mean", action="append", default=[], metavar="NAME=LABEL,LABEL,...")
    parser.add_argument("--skip", action="append", default=[], metavar="POLICY", help="leave this policy out")
    args = parser.parse_args(argv)
    labels = dict(_pair(t, "--label") for t in args.label)
    suites: dict[str, dict[str, Cell]] = {}
    for name, *folders in args.suite:
        if not folders:
            raise SystemExit(f"--suite {name}: give at least one harness folder")
        suites[name] = {labels.get(p, p): c for p, c in cells([Path(f) for f in folders], frozenset(args.skip)).items()}
    means = {}
    for text in args.mean:
        name, members = _pair(text, "--mean")
        means[name] = members.split(",")
    print(table(suites, means))
    return 0


if __name__ == "__main__":
    sys.exit(main())
