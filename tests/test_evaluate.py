"""The evaluation harness: same numbers for any number of workers, files written."""

from __future__ import annotations

import json

from baselines.evaluate import evaluate, main


def test_results_do_not_depend_on_the_number_of_workers():
    one = evaluate(["formation", "ewf"], "paper", "test", 1, 0, workers=1, keep_trajectories=False, progress=False)
    two = evaluate(["formation", "ewf"], "paper", "test", 1, 0, workers=2, keep_trajectories=False, progress=False)
    assert json.dumps(one["episodes"], sort_keys=True) == json.dumps(two["episodes"], sort_keys=True)
    assert one["summary"]["ewf"]["success"]["rate"] == 1.0
    assert one["summary"]["formation"]["collision"]["rate"] == 1.0  # no avoidance: it hits obstacle 1


def test_cli_writes_table_json_csv_and_figures(tmp_path):
    assert (
        main(["--policies", "formation", "--suite", "paper", "--workers", "1", "--out", str(tmp_path), "--no-progress"])
        == 0
    )
    for name in (
        "results.md",
        "results.json",
        "episodes.csv",
        "metrics.png",
        "worst_trajectories.png",
        "paper_trajectories.png",
    ):
        assert (tmp_path / name).stat().st_size > 0
    data = json.loads((tmp_path / "results.json").read_text())
    assert data["summary"]["formation"]["episodes"] == 1
    assert "| formation |" in (tmp_path / "results.md").read_text()


def test_cli_checks_its_arguments_before_flying_anything(tmp_path, capsys):
    import pytest

    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    bad = [
        (["--episodes", "0"], "--episodes"),
        (["--workers", "0"], "--workers"),
        (["--policies", "nosuch"], "unknown policy"),
        (["--policies", ","], "at least one policy"),
        (["--policies", "residual:"], "model path"),
        (["--policies", f"residual:{tmp_path / 'missing.zip'}"], "no SB3 model"),
        (["--suite", "extreme"], "--suite"),
        (["--suite", "open", "--split", "test", "--episodes", "10", "--seed", "995"], "seeds"),
        (["--out", str(a_file)], "is a file"),
    ]
    for extra, message in bad:
        out = tmp_path / "never"
        argv = ["--suite", "paper", "--policies", "ewf", "--workers", "1", "--no-progress", "--out", str(out)] + extra
        with pytest.raises(SystemExit):
            main(argv)
        assert message in capsys.readouterr().err, extra
        assert not out.exists()
