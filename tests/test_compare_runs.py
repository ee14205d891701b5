"""scripts/compare_runs.py: the field-by-field comparison of harness result folders."""

from __future__ import annotations

import csv
import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
spec = importlib.util.spec_from_file_location("compare_runs", ROOT / "scripts" / "compare_runs.py")
compare_runs = importlib.util.module_from_spec(spec)
spec.loader.exec_module(compare_runs)

COLUMNS = ["policy", "seed", "success", "uav_success", "collision", "violation", "recovered", "min_uav_obstacle"]


def _write(folder: Path, policy: str, outcomes: dict[int, bool]) -> Path:
    folder.mkdir()
    with open(folder / "episodes.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(COLUMNS)
        for seed, ok in outcomes.items():
            w.writerow([policy, seed, ok, 1.0 if ok else 0.8, False, not ok, True, 40.0 - seed])
    return folder


def test_fixes_and_breaks_are_counted_field_by_field(tmp_path):
    a = _write(tmp_path / "a", "ewf", {1: True, 2: False, 3: False, 4: True})
    b = _write(tmp_path / "b", "mine", {1: False, 2: True, 3: True, 4: True})
    text = compare_runs.table(compare_runs.load([a, b]), "ewf")
    mine = next(line for line in text.splitlines() if line.startswith("| mine"))
    assert "75.0%" in mine and "(3)" in mine and "| 2 / 1 |" in mine and "| 36.00 |" in mine


def test_other_fields_or_a_missing_reference_stop_with_a_message(tmp_path):
    a = _write(tmp_path / "a", "ewf", {1: True, 2: False})
    b = _write(tmp_path / "b", "mine", {1: True, 3: False})
    with pytest.raises(SystemExit, match="other fields"):
        compare_runs.table(compare_runs.load([a, b]), "ewf")
    with pytest.raises(SystemExit, match="--reference"):
        compare_runs.table(compare_runs.load([a]), "expert")
    with pytest.raises(SystemExit, match="no such file"):
        compare_runs.load([tmp_path / "nowhere"])


_lt = importlib.util.spec_from_file_location("learning_table", ROOT / "scripts" / "learning_table.py")
learning_table = importlib.util.module_from_spec(_lt)
_lt.loader.exec_module(learning_table)


def test_the_learning_table_has_a_cell_per_suite_and_mean_rows(tmp_path, capsys):
    _write(tmp_path / "o1", "ewf", {1: True, 2: False, 3: False, 4: True})
    _write(tmp_path / "o2", "r0", {1: True, 2: True, 3: False, 4: True})
    _write(tmp_path / "o3", "r1", {1: True, 2: True, 3: True, 4: True})
    _write(tmp_path / "m1", "r0", {7: False, 8: True})
    argv = ["--suite", "open", *(str(tmp_path / f) for f in ("o1", "o2", "o3")), "--suite", "medium"]
    argv += [str(tmp_path / "m1"), "--label", "r0=seed 0", "--label", "r1=seed 1", "--mean", "both=seed 0,seed 1"]
    assert learning_table.main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == "| policy | open | medium |"
    assert "| ewf | 50.0% / 0.900 / 0% | - |" in lines
    assert "| seed 0 | 75.0% / 0.950 / 0% | 50.0% / 0.900 / 0% |" in lines
    # the mean of the seeds where every seed flew; a suite with one seed missing is "-"
    assert "| **both** | **87.5%** [75.0, 100.0] / 0.975 / 0% | - |" in lines
    with pytest.raises(SystemExit, match="not among the policies"):
        learning_table.main([*argv, "--mean", "x=seed 9"])
    assert learning_table.main([*argv, "--skip", "ewf"]) == 0
    assert "| ewf |" not in capsys.readouterr().out
    _write(tmp_path / "o4", "r2", {1: True})
    with pytest.raises(SystemExit, match="r2 flew other fields than ewf"):
        learning_table.main(["--suite", "open", str(tmp_path / "o1"), str(tmp_path / "o4")])
