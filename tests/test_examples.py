"""examples/: the CleanRL-style PPO script trains on the UAV-slot vector env with Gymnasium and torch alone."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("torch")
ROOT = Path(__file__).resolve().parent.parent


def test_cleanrl_style_ppo_runs_on_the_batched_core():
    args = ["--num-envs", "10", "--num-steps", "40", "--total-timesteps", "1200", "--action-repeat", "5",
            "--max-cycles", "100"]  # fmt: skip
    r = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "ppo_uav_slots.py"), *args],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=ROOT,
    )
    assert r.returncode == 0, r.stderr[-3000:]
    lines = [line for line in r.stdout.splitlines() if line.startswith("update ")]
    assert len(lines) == 3
    decisions = int(lines[-1].split("decisions ")[1].split()[0])
    assert 1100 <= decisions < 1200  # 1,200 steps less the reset steps (their actions are not counted)
    assert "nan" not in lines[-1]  # episodes of 100 steps ended and were counted
