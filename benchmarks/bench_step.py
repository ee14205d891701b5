"""Throughput of a full ``env.step`` with the EWF expert computed inside (residual mode, zero residual).

    python benchmarks/bench_step.py            # N=5/M=5, N=20/M=20, N=100/M=50, 32 rays
    python benchmarks/bench_step.py --steps 1000 --repeats 5 --no-cull
    python benchmarks/bench_step.py --mpe        # also PettingZoo MPE simple_spread (pip install mpe2)
    python benchmarks/bench_step.py --episodes   # also one full expert episode of paper and swarm50

Each case flies the expert through a seeded obstacle field (``ewf_env.generators.obstacle_field``)
from ``reset(seed=0)`` for ``--steps`` steps (resetting if an episode ends; resets are timed too),
so every repeat does the same work, from open air into the obstacles and out. Prints the median
over repeats of env-steps/s, agent-steps/s and the ratio to the project's targets
(4,000 env-steps/s at N=5, 200 at N=100).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from ewf_env import parallel_env
from ewf_env.generators import obstacle_field

CASES = [(5, 5), (20, 20), (100, 50)]
TARGETS = {5: 4000.0, 100: 200.0}


def bench(n: int, m: int, rays: int, steps: int, cull: bool, repeats: int) -> dict:
    env = parallel_env(obstacle_field(n, m, seed=0), n_rays=rays)
    env.world.cull_rays = cull
    zero = {a: np.zeros(2, np.float32) for a in env.possible_agents}
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        env.reset(seed=0)
        for _ in range(steps):
            if not env.agents:
                env.reset()
            env.step({a: zero[a] for a in env.agents})
        rates.append(steps / (time.perf_counter() - t0))
    env.close()
    rate = float(np.median(rates))
    return {"n": n, "m": m, "rays": rays, "steps_per_s": rate, "agent_steps_per_s": rate * n,
            "us_per_step": 1e6 / rate}


def bench_mpe(steps: int, repeats: int) -> dict:
    """MPE ``simple_spread_v3`` (package mpe2), 5 agents, continuous random actions sampled from a
    seeded generator beforehand, parallel API, reset every 25 steps (its default max_cycles)."""
    from mpe2 import simple_spread_v3

    env = simple_spread_v3.parallel_env(N=5, continuous_actions=True)
    env.reset(seed=0)
    agents = list(env.possible_agents)
    space = env.action_space(agents[0])
    rng = np.random.default_rng(0)
    actions = rng.uniform(space.low, space.high, size=(steps, len(agents), space.shape[0])).astype(np.float32)
    rates = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        env.reset(seed=0)
        for k in range(steps):
            if not env.agents:
                env.reset()
            env.step({a: actions[k, i] for i, a in enumerate(agents) if a in env.agents})
        rates.append(steps / (time.perf_counter() - t0))
    env.close()
    rate = float(np.median(rates))
    return {"steps_per_s": rate, "agent_steps_per_s": 5 * rate, "us_per_step": 1e6 / rate}


def bench_episode(scenario: str) -> dict:
    """One whole episode of ``scenario`` flown by the built-in expert (zero residual), reset included."""
    env = parallel_env(scenario)
    zero = {a: np.zeros(2, np.float32) for a in env.possible_agents}
    t0 = time.perf_counter()
    env.reset(seed=0)
    while env.agents:
        env.step({a: zero[a] for a in env.agents})
    wall = time.perf_counter() - t0
    out = {"scenario": scenario, "n": env.n, "steps": env.t, "wall_s": wall, "sim_s": env.t * env.scenario.dt,
           "goal": env.goal_reached}
    env.close()
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=3000, help="steps per repeat (an episode is ~3,000)")
    parser.add_argument("--repeats", type=int, default=3, help="repeats per case (median reported)")
    parser.add_argument("--rays", type=int, default=32)
    parser.add_argument("--no-cull", action="store_true", help="send every ray to pybullet")
    parser.add_argument("--mpe", action="store_true", help="also time MPE simple_spread (needs mpe2)")
    parser.add_argument("--episodes", action="store_true", help="also time full expert episodes (paper, swarm50)")
    args = parser.parse_args(argv)
    print(f"{'N':>4} {'M':>4} {'rays':>5} {'env-steps/s':>12} {'agent-steps/s':>14} {'us/step':>9} {'vs target':>10}")
    for n, m in CASES:
        r = bench(n, m, args.rays, args.steps, not args.no_cull, args.repeats)
        target = TARGETS.get(n)
        ratio = f"{r['steps_per_s'] / target:.2f}x" if target else "-"
        print(f"{n:>4} {m:>4} {r['rays']:>5} {r['steps_per_s']:>12,.0f} {r['agent_steps_per_s']:>14,.0f} "
              f"{r['us_per_step']:>9,.0f} {ratio:>10}", flush=True)
        if n == 5:
            ours = r["agent_steps_per_s"]
    if args.mpe:
        m = bench_mpe(args.steps, args.repeats)
        print(f"MPE simple_spread_v3, 5 agents, random continuous actions: {m['steps_per_s']:,.0f} env-steps/s, "
              f"{m['agent_steps_per_s']:,.0f} agent-steps/s; ewf-env N=5 / MPE agent-steps/s = "
              f"{ours / m['agent_steps_per_s']:.2f}")
    if args.episodes:
        for name in ("paper", "swarm50"):
            e = bench_episode(name)
            print(f"episode {name}: {e['n']} UAVs, {e['steps']} steps ({e['sim_s']:.1f} s simulated, goal "
                  f"{e['goal']}) in {e['wall_s']:.2f} s wall: {e['steps'] / e['wall_s']:,.0f} env-steps/s, "
                  f"{e['sim_s'] / e['wall_s']:.0f}x real time", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
