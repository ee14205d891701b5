#!/usr/bin/env bash
# RLlib vs SB3 training throughput, both on the batched core, side by side in one run (README table):
# SB3 in one process and RLlib with one env runner on the same fields and options (decisions/s per
# process vs per env runner), then RLlib with two env runners (the 1 -> 2 scaling), then SB3 in two
# processes (how far two processes scale on this machine at all).
# Usage: bash benchmarks/bench_rllib.sh [minutes per arm, default 3] [out folder, default /tmp/bench_rllib]
set -euo pipefail
cd "$(dirname "$0")/.."
minutes="${1:-3}"; out="${2:-/tmp/bench_rllib}"
py="${PYTHON:-.venv/bin/python}"
common=(--tier open --n-uavs 5,6 --envs 4 --action-repeat 5 --observation-frame body --k-neighbours 9
        --reward-profile safety --residual-gate threat --n-steps 256 --batch-size 704 --n-epochs 5
        --gamma 0.98 --log-std-init -1 --timesteps 100000000 --time-budget "$minutes" --eval-freq 0
        --checkpoint-freq 0 --verbose 0 --no-progress-bar)
export RAY_worker_niceness=0 RAY_USAGE_STATS_ENABLED=0
rm -rf "$out"
$py train.py "${common[@]}" --out "$out/1_sb3_1process" | tail -1
$py train.py "${common[@]}" --backend rllib --env-runners 1 --out "$out/2_rllib_1runner" | tail -1
$py train.py "${common[@]}" --backend rllib --env-runners 2 --out "$out/3_rllib_2runners" | tail -1
$py train.py "${common[@]}" --subproc 2 --out "$out/4_sb3_2processes" | tail -1  # the machine's headroom
$py - "$out" <<'EOF'
import json, sys
from pathlib import Path
runs = {d.name: json.loads((d / "summary.json").read_text()) for d in sorted(Path(sys.argv[1]).iterdir())}
rate = {k: v["agent_steps_per_s"] for k, v in runs.items()}
for k, v in runs.items():
    print(f"{k:<18} {v['agent_steps']:>9} decisions {v['wall_s']:7.1f} s {rate[k]:8.0f} decisions/s")
sb3, one, two, sb3_two = (rate[k] for k in ("1_sb3_1process", "2_rllib_1runner", "3_rllib_2runners", "4_sb3_2processes"))
print(f"RLlib per env runner / SB3 per process: {one / sb3:.2f}x (target >= 1)")
print(f"RLlib 2 env runners / 1 env runner:     {two / one:.2f}x (target >= 1.7)")
print(f"SB3 2 processes / 1 process:            {sb3_two / sb3:.2f}x (the same machine's headroom)")
EOF
