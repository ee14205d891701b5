"""Resident memory of the batched env as the batch grows (issue: batched env).

    python benchmarks/bench_memory.py                     # E = 1..256 at N = 5, E = 1..16 at N = 100

Each point runs in a fresh process: import ewf_env, build ``vector_env`` of E seeded obstacle
fields (``bench_step.bench_field``), reset, step 50 times; prints the peak RSS and its growth over
a process that only imported ewf_env, in MiB, and the growth per field.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
CHILD = """
import resource, sys
import numpy as np
sys.path.insert(0, {here!r})
from bench_step import bench_field
from ewf_env import vector_env
e, n, m = {e}, {n}, {m}
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
if e:
    venv = vector_env([bench_field(n, m, seed=s) for s in range(e)])
    venv.reset(seed=0)
    act = np.zeros((e, venv.n_uavs, 2), np.float32)
    for _ in range(50):
        venv.step(act)
print(base, resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
"""


def rss(e: int, n: int, m: int) -> tuple[float, float]:
    out = subprocess.run(
        [sys.executable, "-c", CHILD.format(here=str(HERE), e=e, n=n, m=m)], capture_output=True, text=True, check=True
    )
    base, peak = (int(v) / 1024 for v in out.stdout.split()[-2:])
    return base, peak


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--obstacles", type=int, default=5)
    args = parser.parse_args(argv)
    _, imported = rss(0, 5, args.obstacles)
    print(f"a process that imported ewf_env: {imported:,.0f} MiB")
    print(f"{'N':>4} {'E':>4} {'peak RSS MiB':>13} {'growth MiB':>11} {'per field MiB':>14}")
    for n, counts in ((5, (1, 4, 16, 64, 256)), (100, (1, 4, 16))):
        for e in counts:
            _, peak = rss(e, n, args.obstacles)
            print(f"{n:>4} {e:>4} {peak:>13,.0f} {peak - imported:>11,.0f} {(peak - imported) / e:>14,.2f}", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
