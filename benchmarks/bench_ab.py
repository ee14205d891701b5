"""The single env of another checkout against this one and MPE2 simple_spread, side by side.

    git worktree add /tmp/old 3de82ac && python benchmarks/bench_ab.py /tmp/old

Paper scenario from reset, N = 5, expert (zero residual), 2,900 steps per repeat; MPE2
``simple_spread_v4`` (N = 5, continuous random actions, reset every 25 steps). Each arm runs in a
fresh process, the arms alternate; prints env-steps/s per repeat, the medians and their ratios.
"""

from __future__ import annotations

import argparse
import importlib.util
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
EWF = """
import sys, time, numpy as np
sys.path.insert(0, {root!r})
from ewf_env import parallel_env
env = parallel_env("paper")
zero = np.zeros(2, np.float32)
t0 = time.perf_counter(); env.reset(seed=0); k = 0
while env.agents and k < 2900:
    env.step({{a: zero for a in env.agents}}); k += 1
print(k / (time.perf_counter() - t0))
"""
MPE = """
import time, numpy as np
from mpe2 import simple_spread_v4 as m
env = m.parallel_env(N=5, continuous_actions=True); env.reset(seed=0)
agents = list(env.possible_agents); sp = env.action_space(agents[0])
acts = np.random.default_rng(0).uniform(sp.low, sp.high, size=(2900, 5, sp.shape[0])).astype(np.float32)
t0 = time.perf_counter(); env.reset(seed=0)
for k in range(2900):
    if not env.agents: env.reset()
    env.step({a: acts[k, i] for i, a in enumerate(agents) if a in env.agents})
print(2900 / (time.perf_counter() - t0))
"""


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("old", type=Path, help="the other checkout (its ewf_env/ is imported)")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    if not (args.old / "ewf_env" / "__init__.py").is_file():
        parser.error(f"{args.old} is not a checkout of ewf-env (no ewf_env/__init__.py there): give the old worktree")
    if importlib.util.find_spec("mpe2") is None:
        parser.error("the MPE2 arm needs mpe2: pip install 'ewf-env[peers]' (or pip install 'mpe2>=1.2,<2')")
    arms = {"old": EWF.format(root=str(args.old.resolve())), "this": EWF.format(root=str(ROOT)), "mpe": MPE}
    rates: dict[str, list[float]] = {k: [] for k in arms}
    for _ in range(args.repeats):
        for name, code in arms.items():
            out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd="/", check=True)
            rates[name].append(float(out.stdout.split()[-1]))
    med = {k: statistics.median(v) for k, v in rates.items()}
    for k, v in rates.items():
        print(f"{k:>5}: {', '.join(f'{x:,.0f}' for x in v)} env-steps/s (median {med[k]:,.0f})")
    this, old, mpe = med["this"], med["old"], med["mpe"]
    print(f"this / old {this / old:.2f}x; this / MPE {this / mpe:.2f}x; old / MPE {old / mpe:.2f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
