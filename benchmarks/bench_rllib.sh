#!/usr/bin/env bash
# RLlib vs SB3 training throughput at the same settings, side by side in one run (README table).
# Usage: bash benchmarks/bench_rllib.sh [minutes per arm, default 3] [out folder, default /tmp/bench_rllib]
set -euo pipefail
cd "$(dirname "$0")/.."
minutes="${1:-3}"; out="${2:-/tmp/bench_rllib}"
py="${PYTHON:-.venv/bin/python}"
common=(--tier open --n-uavs 5,6 --action-repeat 5 --observation-frame body --k-neighbours 9
        --reward-profile safety --residual-gate threat --n-steps 256 --batch-size 704 --n-epochs 5
        --gamma 0.98 --log-std-init -1 --timesteps 100000000 --time-budget "$minutes" --eval-freq 0
        --checkpoint-freq 0 --verbose 0 --no-progress-bar)
export RAY_worker_niceness=0
$py train.py "${common[@]}" --envs 2 --out "$out/sb3_1proc_2envs" | tail -1
$py train.py "${common[@]}" --envs 1 --subproc 2 --out "$out/sb3_2proc_1env" | tail -1
$py train.py "${common[@]}" --backend rllib --env-runners 1 --envs 2 --out "$out/rllib_1runner_2envs" | tail -1
$py train.py "${common[@]}" --backend rllib --env-runners 2 --envs 1 --out "$out/rllib_2runners_1env" | tail -1
for d in "$out"/*/; do
  $py -c "import json,sys; s=json.load(open(sys.argv[1])); print(f\"{sys.argv[2]:<24} {s['agent_steps']:>9} decisions {s['wall_s']:7.1f} s {s['agent_steps_per_s']:8.0f} decisions/s\")" "$d/summary.json" "$(basename "$d")"
done
