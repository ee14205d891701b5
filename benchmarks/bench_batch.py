"""Batched stepping against single envs in a loop, side by side in one run (issue: batched env).

    python benchmarks/bench_batch.py                 # E=64 x N=5 and E=16 x N=20
    python benchmarks/bench_batch.py --cases 64x5 256x5 --steps 600 --repeats 3

Each case builds E different seeded obstacle fields (``bench_step.bench_field``, seeds 0..E-1:
obstacles from the start of the path, so they are in sensing range within seconds) and flies the
expert (zero residual) from reset for ``--steps`` steps two ways, alternating repeats so that
both see the same machine load: ``loop``, E ``EWFFormationEnv`` stepped one after another with
dict actions (what a user without the batched env writes), and ``batched``, one
``ewf_env.vector_env`` of the E fields with an (E, N, 2) action array. Prints the median
agent-steps/s of each and their ratio (batched / loop), and the batched run's peak RSS growth.
"""

from __future__ import annotations

import argparse
import resource
import time

import numpy as np

from ewf_env import parallel_env, vector_env

try:
    from bench_step import bench_field
except ImportError:  # run as a module from the repository root
    from benchmarks.bench_step import bench_field


def run_loop(fields: list[dict], steps: int) -> float:
    envs = [parallel_env(f) for f in fields]
    zero = np.zeros(2, np.float32)
    t0 = time.perf_counter()
    agent_steps = 0
    for k, env in enumerate(envs):
        env.reset(seed=k)
    for _ in range(steps):
        for env in envs:
            if not env.agents:
                env.reset()
            agent_steps += len(env.agents)
            env.step({a: zero for a in env.agents})
    wall = time.perf_counter() - t0
    for env in envs:
        env.close()
    return agent_steps / wall


def run_batched(fields: list[dict], steps: int) -> float:
    venv = vector_env(fields)
    act = np.zeros((venv.num_envs, venv.n_uavs, 2), np.float32)
    t0 = time.perf_counter()
    _, infos = venv.reset(seed=0)
    active = infos["active"]
    agent_steps = 0
    for _ in range(steps):
        agent_steps += int(active.sum())
        _, _, _, _, infos = venv.step(act)
        active = infos["active"]
    wall = time.perf_counter() - t0
    venv.close()
    return agent_steps / wall


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", nargs="+", default=["64x5", "16x20"], help="ExN: E fields of N UAVs")
    parser.add_argument("--obstacles", type=int, default=5, help="obstacles per field (M)")
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    print(f"{'E':>4} {'N':>4} {'M':>3} {'loop agent-steps/s':>19} {'batched agent-steps/s':>22} {'ratio':>7}")
    for case in args.cases:
        e, n = (int(v) for v in case.lower().split("x"))
        fields = [bench_field(n, args.obstacles, seed=s) for s in range(e)]
        loop, batched = [], []
        for _ in range(args.repeats):
            loop.append(run_loop(fields, args.steps))
            batched.append(run_batched(fields, args.steps))
        lo, ba = float(np.median(loop)), float(np.median(batched))
        print(f"{e:>4} {n:>4} {args.obstacles:>3} {lo:>19,.0f} {ba:>22,.0f} {ba / lo:>6.2f}x", flush=True)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"peak RSS of this process: {rss:,.0f} MiB")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
