"""Gymnasium's ``make_vec`` on ``ewf/UAVSlots-v0``: the batched core (``vector_entry_point``) against
``sync`` (one single env per sub-env), side by side in one run, alternating.

    python benchmarks/bench_vector.py [--num-envs 64] [--steps 300] [--rounds 3]

Both fly open-tier training fields of 5 UAVs with random residuals. An agent-step is one
sub-env's step: in the batched core every UAV of a field is a sub-env, in ``sync`` each sub-env
is a ``SingleUAVEnv`` (UAV 0 learns, the other four fly the expert in the same field), so sync
simulates 5 UAVs per agent-step; the UAV-steps/s column counts every simulated UAV.
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium
import numpy as np

import ewf_env  # noqa: F401  (registers the ids)


def run(mode: str, num_envs: int, steps: int, seed: int) -> tuple[float, float]:
    env = gymnasium.make_vec("ewf/UAVSlots-v0", num_envs=num_envs, vectorization_mode=mode)
    rng = np.random.default_rng(seed)
    env.reset(seed=seed)
    actions = rng.uniform(-1, 1, size=(steps, *env.action_space.shape)).astype(np.float32)
    env.step(actions[0])  # first step outside the clock
    start = time.perf_counter()
    for t in range(1, steps):
        env.step(actions[t])
    wall = time.perf_counter() - start
    uavs = num_envs if mode == "vector_entry_point" else 5 * num_envs
    env.close()
    return (steps - 1) * num_envs / wall, (steps - 1) * uavs / wall


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--num-envs", type=int, default=64)
    ap.add_argument("--steps", type=int, default=300)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    rates: dict[str, list[tuple[float, float]]] = {"vector_entry_point": [], "sync": []}
    for r in range(args.rounds):
        for mode in rates:
            rates[mode].append(run(mode, args.num_envs, args.steps, seed=r))
            agent, uav = rates[mode][-1]
            print(f"round {r}  {mode:<19} {agent:10,.0f} agent-steps/s {uav:10,.0f} UAV-steps/s", flush=True)
    med = {m: (statistics.median(a for a, _ in v), statistics.median(u for _, u in v)) for m, v in rates.items()}
    batch, sync = med["vector_entry_point"], med["sync"]
    print(f"K = {args.num_envs}: vector_entry_point / sync = {batch[0] / sync[0]:.1f}x agent-steps/s (target >= 8x), "
          f"{batch[1] / sync[1]:.1f}x UAV-steps/s (medians of {args.rounds} rounds)")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
