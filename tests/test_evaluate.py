"""The evaluation harness: same numbers for any number of workers, files written."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from baselines.evaluate import evaluate, main

ROOT = Path(__file__).resolve().parent.parent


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
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    bad = [
        (["--episodes", "0"], "--episodes"),
        (["--workers", "0"], "--workers"),
        (["--policies", "nosuch"], "unknown policy"),
        (["--policies", ","], "at least one policy"),
        (["--policies", "residual:"], "model path"),
        (["--policies", f"residual:{tmp_path / 'missing.zip'}"], "no model at"),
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


def test_cli_tests_out_for_writing_and_caps_workers_before_flying(tmp_path, capsys):
    import os

    locked = tmp_path / "locked"
    locked.mkdir()
    locked.chmod(0o500)
    try:
        if os.access(locked, os.W_OK):  # root writes anywhere: a path under /proc cannot be made by anyone
            locked = Path("/proc/ewf-env-cannot-be-made")
        with pytest.raises(SystemExit) as exc:
            main(
                [
                    "--suite",
                    "paper",
                    "--policies",
                    "ewf",
                    "--workers",
                    "1",
                    "--no-progress",
                    "--out",
                    str(locked / "run"),
                ]
            )
        assert exc.value.code == 2 and "cannot be written" in capsys.readouterr().err
    finally:
        (tmp_path / "locked").chmod(0o700)
    cores = os.cpu_count() or 1
    assert main(
        ["--suite", "paper", "--policies", "ewf", "--workers", "1000", "--no-progress", "--out", str(tmp_path / "ok")]
    ) in (0, None)
    captured = capsys.readouterr()
    assert f"using {cores}" in captured.err and f"with {cores} worker(s)" in captured.out


@pytest.mark.parametrize(
    ("extra", "flag", "message"),
    [
        (["--policies", "ewf,apf,ewf"], "--policies", "ewf given more than once"),
        (["--episodes", "3"], "--episodes", "must be 1 with --suite paper"),
        (["--episodes", "1", "--policies", "ewf,ewf"], "--policies", "more than once"),
    ],
)
def test_cli_rejects_duplicate_policies_and_paper_episodes(tmp_path, capsys, extra, flag, message):
    out = tmp_path / "never"
    argv = ["--suite", "paper", "--policies", "ewf", "--workers", "1", "--no-progress", "--out", str(out), *extra]
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert flag in err and message in err and "Traceback" not in err
    assert not out.exists()


def test_cli_rejects_an_out_folder_under_a_file(tmp_path, capsys):
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    for out in (a_file / "sub", a_file / "sub" / "deeper"):
        with pytest.raises(SystemExit) as exc:
            main(["--suite", "paper", "--policies", "ewf", "--workers", "1", "--no-progress", "--out", str(out)])
        assert exc.value.code == 2
        err = capsys.readouterr().err
        assert "--out" in err and f"{a_file} is a file" in err
    assert a_file.read_text() == "x"


def test_cli_help_lists_every_tier_and_errors_name_the_command(capsys, monkeypatch):
    from ewf_env.suite import SUITE_NAMES, TIERS, VARIANTS

    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    help_text = " ".join(capsys.readouterr().out.split())
    assert f"{', '.join(SUITE_NAMES)} or paper" in help_text and "open" in TIERS and "open_large" in VARIANTS
    for argv0, prog in (
        ("/somewhere/baselines/evaluate.py", "python -m baselines.evaluate"),
        ("/venv/bin/ewf-evaluate", "ewf-evaluate"),
    ):
        monkeypatch.setattr("sys.argv", [argv0])
        with pytest.raises(SystemExit) as exc:
            main(["--workers", "0"])
        assert exc.value.code == 2
        assert f"{prog}: error: --workers" in capsys.readouterr().err


def test_shipped_models_are_found_by_name():
    from pathlib import Path

    from baselines.learned import _model_file, shipped_models

    assert "recommended" in shipped_models()
    assert _model_file(Path("recommended")).name == "model"
    with pytest.raises(FileNotFoundError, match="shipped models, by name: .*recommended"):
        _model_file(Path("no_such_model"))


def _same_episodes(a: dict, b: dict) -> bool:
    import json

    return json.dumps(a["episodes"], sort_keys=True, default=str) == json.dumps(
        b["episodes"], sort_keys=True, default=str
    )


def test_batched_harness_gives_the_metrics_of_one_env_per_episode():
    # 3 easy fields (3-6 UAVs: several batch groups) two at a time, so fields that end take the
    # next one; scripted policies act on every row at once
    kw = dict(keep_trajectories=False, progress=False)
    one = evaluate(["ewf", "apf"], "easy", "test", 3, 0, workers=1, batch=1, **kw)
    two = evaluate(["ewf", "apf"], "easy", "test", 3, 0, workers=1, batch=2, **kw)
    assert _same_episodes(one, two)


def test_batched_harness_keeps_the_worst_trajectory_it_flew_instead_of_flying_it_again(monkeypatch):
    import baselines.evaluate as ev

    one = evaluate(["formation", "ewf"], "easy", "test", 3, 0, workers=1, batch=1, progress=False)
    refly = []
    monkeypatch.setattr(ev, "fly", lambda *a: refly.append(a) or pytest.fail("the worst episode was flown again"))
    two = evaluate(["formation", "ewf"], "easy", "test", 3, 0, workers=1, batch=2, progress=False)
    assert not refly
    for spec in ("formation", "ewf"):
        (t1, s1), (t2, s2) = one["worst"][spec], two["worst"][spec]
        assert s1 == s2
        for name in ("position", "heading", "speed", "ewf", "speed_case", "formation_position", "alive"):
            assert np.array_equal(getattr(t1, name), getattr(t2, name)), (spec, name)
        assert t1.rewards.keys() == t2.rewards.keys()
        assert all(np.array_equal(t1.rewards[k], t2.rewards[k]) for k in t1.rewards)
        assert (t1.collisions, t1.goal_step, t1.steps) == (t2.collisions, t2.goal_step, t2.steps)


def test_batched_harness_with_a_learned_policy_held_actions():
    # the shipped model holds its decisions (action_repeat) and acts field by field. A fresh
    # interpreter, batched run first: torch is imported only when the first policy is built, and
    # the batched path once set its one thread before that, so its first group flew on the
    # default thread count (another rounding, another flight) while later calls did not.
    import subprocess
    import sys

    code = (
        "import json\n"
        "from baselines.evaluate import evaluate\n"
        "kw = dict(keep_trajectories=False, progress=False)\n"
        "spec = 'residual:assets/models/recommended'\n"
        "two = evaluate([spec], 'open', 'test', 2, 0, workers=1, batch=2, **kw)\n"
        "one = evaluate([spec], 'open', 'test', 2, 0, workers=1, batch=1, **kw)\n"
        "same = json.dumps(one['episodes'], sort_keys=True, default=str) == "
        "json.dumps(two['episodes'], sort_keys=True, default=str)\n"
        "import torch\n"
        "print(json.dumps({'same': same, 'threads': torch.get_num_threads()}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert result == {"same": True, "threads": 1}


def test_run_episodes_refills_a_field_that_ends_and_matches_run_episode():
    from baselines import make_policy
    from ewf_env.analysis.rollout import run_episode, run_episodes
    from ewf_env.core.formation_env import EWFFormationEnv
    from ewf_env.suite import suite_scenario

    seeds = [95_100, 95_104, 95_101]  # 7, 8, 6 UAVs; three fields two at a time
    envs = [EWFFormationEnv(suite_scenario("open", s), action_mode="absolute") for s in seeds]
    policy = make_policy("apf", envs[0])
    batched = run_episodes([e.scenario for e in envs], policy, seeds, batch=2)
    for env, seed, traj in zip(envs, seeds, batched):
        alone = run_episode(env, make_policy("apf", env).act, seed=seed)
        env.close()
        assert traj.steps == alone.steps and traj.goal_step == alone.goal_step
        assert traj.collisions == alone.collisions
        for name in ("position", "heading", "speed", "ewf", "speed_case", "formation_position", "alive"):
            assert np.array_equal(getattr(traj, name), getattr(alone, name)), name
        assert all(np.array_equal(traj.rewards[k], alone.rewards[k]) for k in alone.rewards)


def test_uav_count_buckets_keep_every_seed_once_in_runs_of_neighbouring_counts():
    from baselines.evaluate import uav_count_buckets

    seeds = list(range(10))
    counts = [8, 20, 8, 9, 12, 20, 10, 8, 19, 9]
    runs = uav_count_buckets(seeds, counts, 3)
    assert sorted(s for r in runs for s in r) == seeds
    assert all(len(r) >= 3 for r in runs)
    spans = [sorted(counts[s] for s in r) for r in runs]
    assert all(a[-1] <= b[0] for a, b in zip(spans, spans[1:]))  # no two runs interleave counts
    assert spans[0] == [8, 8, 8] and all(r == sorted(r) for r in runs)  # seed order kept inside a run
    assert uav_count_buckets([4, 2], [5, 6], 16) == [[4, 2]]  # fewer seeds than a batch: one run
