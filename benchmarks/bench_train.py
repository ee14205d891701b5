"""PPO training end to end with the batched core against one env after another, same options.

    python benchmarks/bench_train.py                       # 2 x 100k decisions per arm
    python benchmarks/bench_train.py --timesteps 300000 --repeats 1 --subproc 2

Runs ``train.py`` with the options of the issue-8 ablations (``docs/results/ablation_common.txt``:
open tier, 6 envs of 5-10 UAVs, action repeat 5, n_steps 256, batch 2304, 5 epochs), validation
and checkpoints off, once with ``--stepping loop`` (``AgentVecEnv``) and once with ``--stepping
batch`` (``BatchAgentVecEnv``), alternating, and prints agent-steps/s (decisions) and where the
wall time went (rollouts: env steps + policy forward passes; updates: PPO's gradient passes),
from each run's summary.json. The two arms train on the same rollouts bit for bit.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
COMMON = (
    "--tier open --n-uavs 5,6,7,8,9,10 --envs 6 --action-repeat 5 --gamma 0.98 --n-steps 256 --batch-size 2304 "
    "--n-epochs 5 --log-std-init -1.0 --critic-warmup 3 --eval-freq 0 --checkpoint-freq 0 --no-progress-bar"
).split()


def run(stepping: str, timesteps: int, subproc: int, out: Path) -> dict:
    cmd = [sys.executable, str(ROOT / "train.py"), *COMMON, "--stepping", stepping, "--subproc", str(subproc)]
    cmd += ["--timesteps", str(timesteps), "--out", str(out)]
    subprocess.run(cmd, check=True, cwd=ROOT, stdout=subprocess.DEVNULL)
    return json.loads((out / "summary.json").read_text())


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--timesteps", type=int, default=100_000, help="decisions (agent-steps) per run")
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--subproc", type=int, default=1)
    args = parser.parse_args(argv)
    rows: dict[str, list[dict]] = {"loop": [], "batch": []}
    with tempfile.TemporaryDirectory() as tmp:
        for r in range(args.repeats):
            for stepping in ("loop", "batch") if r % 2 == 0 else ("batch", "loop"):
                rows[stepping].append(run(stepping, args.timesteps, args.subproc, Path(tmp) / f"{stepping}{r}"))
    print(f"{'stepping':>9} {'agent-steps/s':>14} {'wall s':>8} {'rollouts s':>11} {'updates s':>10}")
    rate = {}
    for stepping, runs in rows.items():
        for s in runs:
            print(
                f"{stepping:>9} {s['agent_steps_per_s']:>14,.0f} {s['wall_s']:>8.1f} {s['rollout_s']:>11.1f} "
                f"{s['update_s']:>10.1f}"
            )
        rate[stepping] = sorted(s["agent_steps_per_s"] for s in runs)[len(runs) // 2]
    print(f"batch / loop agent-steps/s (median of {args.repeats}): {rate['batch'] / rate['loop']:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
