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
