"""The package outside its checkout: build the wheel, install it into a fresh venv, run the paper
reproduction from another directory. Slow (a venv and the core dependencies, about 2 minutes), so it
runs in CI (``.ci/run`` is run with ``CI=true`` there) or with ``EWF_TEST_WHEEL=1``."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import venv
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(
    os.environ.get("CI", "").lower() != "true" and os.environ.get("EWF_TEST_WHEEL") != "1",
    reason="builds and installs the wheel (slow): runs in CI or with EWF_TEST_WHEEL=1",
)


def _run(args: list[str], cwd: Path, timeout: float = 900) -> str:
    out = subprocess.run(args, cwd=cwd, capture_output=True, text=True, timeout=timeout)
    assert out.returncode == 0, f"{' '.join(map(str, args))}\n{out.stdout[-3000:]}\n{out.stderr[-3000:]}"
    return out.stdout


def test_wheel_installs_and_reproduces_the_paper_outside_the_checkout(tmp_path):
    # build from a copy of the tracked tree (and the working changes), so nothing is written in the checkout
    files = subprocess.run(
        ["git", "ls-files", "-co", "--exclude-standard"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    src = tmp_path / "src"
    for rel in files:
        if (ROOT / rel).is_file():
            (src / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, src / rel)
    dist = tmp_path / "dist"
    _run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q", "-w", str(dist)], cwd=tmp_path)
    wheel = next(dist.glob("ewf_env-*.whl"))
    env_dir = tmp_path / "venv"
    venv.create(env_dir, with_pip=True)
    py = env_dir / "bin" / "python"
    _run([str(py), "-m", "pip", "install", "-q", str(wheel)], cwd=tmp_path)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    check = (
        "import ewf_env, importlib.resources as r; from ewf_env import parallel_env, scenario_names;"
        "assert 'paper' in scenario_names(), scenario_names();"
        "e = parallel_env('paper'); e.reset(seed=0); e.close();"
        "m = r.files('ewf_env.assets') / 'models' / 'recommended';"
        "assert (m / 'model.json').is_file() and (m / 'model.safetensors').is_file() and (m / 'config.json').is_file();"
        "print(ewf_env.__file__)"
    )
    where = _run([str(py), "-c", check], cwd=elsewhere)
    assert str(ROOT) not in where and "site-packages" in where
    _run([str(py), "-m", "ewf_env.paper", "--out", "paper_out"], cwd=elsewhere)
    result = json.loads((elsewhere / "paper_out" / "paper.json").read_text())
    assert result, "empty paper.json"
    assert any(p.suffix == ".png" for p in (elsewhere / "paper_out").iterdir())
    _run([str(env_dir / "bin" / "ewf-suite"), "--tier", "open", "--seed", "1"], cwd=elsewhere)
    _run(
        [
            str(env_dir / "bin" / "ewf-evaluate"),
            "--policies",
            "ewf,apf",
            "--suite",
            "paper",
            "--episodes",
            "1",
            "--workers",
            "1",
            "--out",
            "eval_out",
        ],
        cwd=elsewhere,
    )
    assert (elsewhere / "eval_out" / "results.json").is_file()
    # wheel users train too: the console command, and the module form (--help needs neither torch nor SB3)
    assert "--resume" in _run([str(env_dir / "bin" / "ewf-train"), "--help"], cwd=elsewhere)
    assert "usage: python -m ewf_env.training" in _run([str(py), "-m", "ewf_env.training", "--help"], cwd=elsewhere)
    # a plain `pip install .`, then README commands from the checkout's root: the checkout's ewf_env/
    # is imported (it has no assets package) and finds the checkout's assets/, the same files
    where = _run([str(py), "-c", "import ewf_env; print(ewf_env.__file__)"], cwd=src)
    assert where.strip().startswith(str(src))
    _run([str(py), "-m", "ewf_env.suite", "--tier", "open", "--seed", "1"], cwd=src)
    _run([str(py), "-m", "baselines.evaluate", "--policies", "ewf", "--suite", "paper", "--workers", "1",
          "--out", str(tmp_path / "from_checkout")], cwd=src)  # fmt: skip
    assert (tmp_path / "from_checkout" / "results.json").is_file()
