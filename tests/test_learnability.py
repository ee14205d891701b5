"""The learnability test: train.py's whole pipeline (AgentVecEnv, the suite field stream, held
actions, VecNormalize, PPO with train.py's defaults) must learn an objective whose optimum is
known (``ewf_env.training.probe``: pay for a heading residual of 0.5). If this fails, learning on
the real reward cannot work either: look for a pipeline bug, not for better hyperparameters."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("stable_baselines3")

from ewf_env.training.diagnostics import plot_diagnostics, read_progress
from ewf_env.training.probe import PROBE_TARGET

ROOT = Path(__file__).resolve().parent.parent


def _train():
    spec = importlib.util.spec_from_file_location("train_script", ROOT / "train.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


@pytest.mark.parametrize("frame,repeat", [("inertial", 1), ("body", 5)])
def test_pipeline_learns_the_heading_offset_probe(tmp_path, frame, repeat):
    out = tmp_path / f"probe_{frame}"
    steps = 100_000 if repeat == 1 else 40_000  # decisions; a held action is 5 env steps
    _train().main(
        [
            "--tier",
            "open",
            "--n-uavs",
            "5",
            "--envs",
            "4",
            "--objective",
            "heading-offset",
            "--observation-frame",
            frame,
            "--action-repeat",
            str(repeat),
            "--max-cycles",
            "300",
            "--timesteps",
            str(steps),
            "--eval-freq",
            "0",
            "--checkpoint-freq",
            "0",
            "--seed",
            "0",
            "--out",
            str(out),
            "--no-progress-bar",
            "--verbose",
            "0",
        ]
    )
    log = read_progress(out / "log" / "progress.csv")
    ret = log["rollout/ep_rew_mean"][np.isfinite(log["rollout/ep_rew_mean"])]
    heading = log["residual/heading_mean"]
    start_ret, end_ret = ret[0], ret[-1]
    # the return (0 at the optimum, about -|target| per step at the start) closes a good part of its gap
    assert start_ret < -0.7 * PROBE_TARGET * 300  # 300 steps of about -|target| each
    assert end_ret > start_ret + 0.2 * abs(start_ret), (start_ret, end_ret)
    # and the residual moves from ~0 toward the known optimum
    assert abs(heading[0]) < 0.05
    # a fifth of the way to the optimum within 40-100 k decisions and still rising (the exact value
    # moves with the library stack: 0.1198 at the body arm's end with gymnasium 1.2.2)
    assert heading[-1] > 0.2 * PROBE_TARGET and heading[-1] > heading[len(heading) // 2] > heading[0], heading
    assert np.all(np.isfinite(log["train/std"][1:]))
    assert (out / "diagnostics.png").exists() and plot_diagnostics(out) is not None
    for key in (
        "train/explained_variance",
        "train/value_loss",
        "train/approx_kl",
        "train/clip_fraction",
        "terms/formation",
        "success/uav",
        "success/episode",
    ):
        assert key in log, key
