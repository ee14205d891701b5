"""Throughput of a full ``env.step`` with the EWF expert computed inside (residual mode, zero residual).

    python benchmarks/bench_step.py            # N=5/M=5, N=20/M=20, N=100/M=50, 32 rays
    python benchmarks/bench_step.py --steps 1000 --repeats 5 --no-cull
    python benchmarks/bench_step.py --mpe        # also PettingZoo MPE simple_spread (pip install mpe2)
    python benchmarks/bench_step.py --episodes   # also one full expert episode of paper and swarm50

Each case flies the expert through a seeded obstacle field (``bench_field``: the suite's generator)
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
from ewf_env.suite import generate

CASES = [(5, 5), (20, 20), (100, 50)]
TARGETS = {5: 4000.0, 100: 200.0}


def bench_field(n: int, m: int, seed: int = 0) -> dict:
    """N UAVs in a box flying +x past up to M cylinders of radius 8-20 m (the suite's generator,
    its solvability rule; safety 15 m, sensing 40 m), in a field that grows with M."""
    rng = np.random.default_rng(seed)
    length, width = max(600.0, 25.0 * m), max(300.0, 12.0 * m)
    return generate(
        rng,
        n,
        "box",
        12.0,
        length + 300.0,
        width,
        m,
        (8.0, 20.0),
        name=f"bench_n{n}_m{m}_s{seed}",
        d_safe_obstacle=15.0,
        d_sense_obstacle=40.0,
    )


def mpe_simple_spread():
    """mpe2's simple_spread module: ``simple_spread_v4`` since mpe2 1.2.0, ``_v3`` before."""
    try:
        import mpe2
    except ImportError as exc:
        if (exc.name or "mpe2").split(".")[0] != "mpe2":  # mpe2 is there, one of its dependencies is not
            raise SystemExit(f"--mpe: mpe2 is installed but needs {exc.name}: {exc}") from None
        raise SystemExit("--mpe needs mpe2: pip install 'ewf-env[peers]' (or pip install mpe2)") from None
    for name in ("simple_spread_v4", "simple_spread_v3"):
        try:
            return name, __import__(f"mpe2.{name}", fromlist=["parallel_env"])
        except ImportError as exc:
            if exc.name is not None and not exc.name.startswith("mpe2"):
                raise SystemExit(f"--mpe: mpe2.{name} needs {exc.name}: {exc}") from None
            continue
    raise SystemExit(f"mpe2 {getattr(mpe2, '__version__', '?')} has neither simple_spread_v4 nor _v3")


def bench(n: int, m: int, rays: int, steps: int, cull: bool, repeats: int) -> dict:
    env = parallel_env(bench_field(n, m, seed=0), n_rays=rays)
    env.core.world.cull_rays = cull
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
    return {"n": n, "m": m, "rays": rays, "steps_per_s": rate, "agent_steps_per_s": rate * n, "us_per_step": 1e6 / rate}


def bench_mpe(module, steps: int, repeats: int) -> dict:
    """MPE simple_spread (package mpe2), 5 agents, continuous random actions sampled from a
    seeded generator beforehand, parallel API, reset every 25 steps (its default max_cycles)."""
    env = module.parallel_env(N=5, continuous_actions=True)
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
    out = {
        "scenario": scenario,
        "n": env.n,
        "steps": env.field.t,
        "wall_s": wall,
        "sim_s": env.field.t * env.scenario.dt,
        "goal": env.field.goal_reached,
    }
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
    mpe = mpe_simple_spread() if args.mpe else None  # checked before anything is timed
    print(f"{'N':>4} {'M':>4} {'rays':>5} {'env-steps/s':>12} {'agent-steps/s':>14} {'us/step':>9} {'vs target':>10}")
    for n, m in CASES:
        r = bench(n, m, args.rays, args.steps, not args.no_cull, args.repeats)
        target = TARGETS.get(n)
        ratio = f"{r['steps_per_s'] / target:.2f}x" if target else "-"
        print(
            f"{n:>4} {m:>4} {r['rays']:>5} {r['steps_per_s']:>12,.0f} {r['agent_steps_per_s']:>14,.0f} "
            f"{r['us_per_step']:>9,.0f} {ratio:>10}",
            flush=True,
        )
        if n == 5:
            ours = r["agent_steps_per_s"]
    if mpe is not None:
        m = bench_mpe(mpe[1], args.steps, args.repeats)
        print(
            f"MPE {mpe[0]}, 5 agents, random continuous actions: {m['steps_per_s']:,.0f} env-steps/s, "
            f"{m['agent_steps_per_s']:,.0f} agent-steps/s; ewf-env N=5 / MPE agent-steps/s = "
            f"{ours / m['agent_steps_per_s']:.2f}"
        )
    if args.episodes:
        for name in ("paper", "swarm50"):
            e = bench_episode(name)
            print(
                f"episode {name}: {e['n']} UAVs, {e['steps']} steps ({e['sim_s']:.1f} s simulated, goal "
                f"{e['goal']}) in {e['wall_s']:.2f} s wall: {e['steps'] / e['wall_s']:,.0f} env-steps/s, "
                f"{e['sim_s'] / e['wall_s']:.0f}x real time",
                flush=True,
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
