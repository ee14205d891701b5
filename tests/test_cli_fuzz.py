"""Bad command lines for every command but train.py (tests/test_training_files.py has its 440):
each is a usage error, rc 2 with a message and no traceback, before anything is flown or written.

The commands run in this process with their work replaced by a tripwire, so a bad value that
slipped through fails the test at once instead of flying a tier."""

from __future__ import annotations

import contextlib
import io
import itertools
from pathlib import Path

import baselines.evaluate as evaluate_cli
import ewf_env.analysis.paper as paper_cli
import ewf_env.analysis.readings as readings_cli
import ewf_env.suite.cli as suite_cli
from ewf_env.suite import TIERS

NOT_INTS = ["", "abc", "1.5", "nan", "inf", "-inf", "1e999", "0x10", "1_0_", "--", "\x00", "٣.٥"]
NOT_NUMBERS = ["", "abc", "nan", "inf", "-inf", "1e999", "0x1p", "\x00", "--", "-0", "0", "-3"]
UNWRITABLE = ["/proc/no_such_folder", "/dev/null/x", "/sys/kernel/x"]


class Flew(AssertionError):
    pass


def _tripwire(*args, **kwargs):
    raise Flew("a bad command line got past the checks")


def _cases(file_in_the_way: Path) -> list[tuple[str, list[str]]]:
    ev, pa, su, rd = "evaluate", "paper", "suite", "readings"
    out = ["--out", "/tmp/ewf_fuzz_out"]
    cases: list[tuple[str, list[str]]] = []
    # baselines.evaluate
    for flag in ("--episodes", "--seed", "--workers", "--batch"):
        cases += [(ev, [flag, v, *out]) for v in NOT_INTS]
    cases += [
        (ev, [flag, v, *out])
        for flag, v in itertools.product(("--episodes", "--workers", "--batch"), ["0", "-1", "-99"])
    ]
    cases += [(ev, ["--seed", v, "--suite", "open", *out]) for v in ("-1", "-100000", str(10**12))]
    cases += [(ev, ["--suite", "paper", "--episodes", v, *out]) for v in ("2", "100")]
    cases += [(ev, ["--suite", v, *out]) for v in ("", "HARD", "papers", "../hard", "hard ", "\x00")]
    cases += [(ev, ["--split", v, *out]) for v in ("", "val", "TEST", "train,test")]
    cases += [
        (ev, ["--policies", v, *out])
        for v in (
            "",
            ",",
            "nope",
            "ewf,ewf",
            "residual:",
            "residual:/no/such",
            "rllib:",
            "ewf,,nope",
            "EWF",
            "residual:recommended,residual:recommended",
        )
    ]
    cases += [(ev, ["--out", v]) for v in [*UNWRITABLE, str(file_in_the_way), str(file_in_the_way / "x")]]
    cases += [(ev, ["--resume", v]) for v in ("/no/such/run", str(file_in_the_way), "/proc")]
    cases += [(ev, ["--resume", "/tmp", flag, "x"]) for flag in ("--suite", "--policies", "--split")]
    # ewf_env.paper
    cases += [
        (pa, [v, "--no-figures", *out])
        for v in ("nope", "../paper", "/no/such.json", str(file_in_the_way), "/proc", "/dev/zero")
    ]
    cases += [
        (pa, ["--set", v, "--no-figures", *out])
        for v in (
            "x",
            "=1",
            "nofield=1",
            "v_max=abc",
            "v_max=-1",
            "dt=0",
            "dt=nan",
            "max_cycles=1.5",
            "anchor=nowhere",
            "k_neighbours=-1",
            "n_rays=0",
            "goal=[1]",
        )
    ]
    more = (
        "v_min=-1",
        "tau_speed=0",
        "tau_heading=-1",
        "d_safe_uav=-1",
        "formation_shape=star",
        "side_rule=x",
        "sensing=x",
        "threat_estimate=x",
        "observation_frame=x",
        "reward_profile=x",
        "residual_gate=x",
        "w_goal=-1",
        "w_goal=NaN",
        "ray_length=-1",
        "look_ahead=-1",
        "comm_range=-1",
        "altitude=NaN",
        "obstacles=5",
        "start_positions=[]",
        "formation_spacing=0",
    )
    cases += [(pa, ["--set", v, "--no-figures", *out]) for v in more]
    cases += [(pa, ["--video-every", v, *out]) for v in [*NOT_INTS, "0", "-2"]]
    cases += [(pa, ["--video-fps", v, *out]) for v in NOT_NUMBERS]
    cases += [(pa, ["--video", v, *out]) for v in ("x.avi", "x", "/tmp", "/proc/x.mp4", str(file_in_the_way / "v.gif"))]
    cases += [(pa, ["--out", v, "--no-figures"]) for v in [*UNWRITABLE, str(file_in_the_way)]]
    cases += [(pa, ["paper", "--scenario", "swarm50", *out])]
    # ewf_env.suite
    cases += [(su, [flag, v]) for flag in ("--seed", "--episodes", "--offset", "--workers") for v in NOT_INTS]
    cases += [(su, ["--seed", v]) for v in ("-1", "-99")]
    cases += [(su, ["--fly", "--episodes", v]) for v in ("0", "-1", str(10**9))]
    cases += [(su, ["--fly", "--offset", v]) for v in ("-1", str(10**9))]
    cases += [(su, ["--fly", "--workers", v]) for v in ("0", "-4")]
    cases += [(su, ["--tier", v]) for v in ("", "paper", "Hard", "extreme")]
    for tier in TIERS:
        cases += [
            (su, ["--tier", tier, *argv])
            for argv in (
                ["--seed", "-1"],
                ["--fly", "--episodes", "0"],
                ["--fly", "--episodes", str(10**9)],
                ["--fly", "--offset", "-1"],
            )
        ]
        cases += [
            (ev, ["--suite", tier, *argv, *out])
            for argv in (
                ["--episodes", "0"],
                ["--episodes", str(10**7)],
                ["--seed", "-1"],
                ["--seed", str(10**9)],
                ["--episodes", "-3"],
            )
        ]
    cases += [(su, ["--split", v]) for v in ("", "val")]
    cases += [(su, ["--out", v]) for v in ("/tmp", "/proc/x.json", "/proc/sub/x.json", str(file_in_the_way / "x.json"))]
    # ewf_env.readings
    cases += [(rd, ["--seeds", v]) for v in [*NOT_INTS, "-1", "-50"]]
    cases += [(rd, ["--out", v]) for v in [*UNWRITABLE, str(file_in_the_way)]]
    # every command: unknown options, missing values, stray positionals
    for cli in (ev, pa, su, rd):
        cases += [(cli, argv) for argv in (["--nope"], ["-z"], ["--out"], ["--help-me"], ["--seed="])]
    cases += [(cli, ["stray"]) for cli in (ev, su, rd)]
    return cases


MAINS = {"evaluate": evaluate_cli.main, "paper": paper_cli.main, "suite": suite_cli.main, "readings": readings_cli.main}


def test_every_bad_command_line_is_a_usage_error(tmp_path, monkeypatch):
    for module, name in (
        (evaluate_cli, "evaluate"),
        (paper_cli, "run_scenario"),
        (readings_cli, "run_paper"),
        (readings_cli, "robustness"),
        (suite_cli, "_fly_main"),
        (suite_cli, "_write_assets"),
    ):
        monkeypatch.setattr(module, name, _tripwire)
    in_the_way = tmp_path / "a_file"
    in_the_way.write_text("x")
    cases = _cases(in_the_way)
    assert len(cases) >= 300, len(cases)
    wrong = []
    for cli, argv in cases:
        err = io.StringIO()
        try:
            with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
                MAINS[cli](argv)
        except SystemExit as exc:
            if exc.code != 2 or "error:" not in err.getvalue() or "Traceback" in err.getvalue():
                wrong.append((cli, argv, f"rc {exc.code}: {err.getvalue()[-300:]}"))
            continue
        except BaseException as exc:  # a raw exception (the tripwire included) is what this test forbids
            wrong.append((cli, argv, f"{type(exc).__name__}: {exc}"))
            continue
        wrong.append((cli, argv, "accepted"))
    assert not wrong, f"{len(wrong)} of {len(cases)} bad command lines were not usage errors: {wrong[:20]}"
