"""Where a scripted policy's first safety-range intrusion happens on the fields it fails (docs/training.md,
fourth attempt, for the expert; issue 23 for ``filter``, ``cbf`` and ``orca``): time, kind (UAV pair or
obstacle), distance, both UAVs' threat gate (1 - E_uav), nearest obstacle surface, and how hard the
policy was correcting the expert in the second before (its heading and speed change over the residual's
authority, 1 = at its bound: a filter that was at its bound had no room left; one near 0 did not see it).

    python scripts/first_intrusions.py results/val150_scripted/episodes.csv --policy cbf --tier open
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics
from collections import deque

import numpy as np

from baselines import make_policy
from ewf_env import parallel_env
from ewf_env.guidance.dynamics import wrap_angle
from ewf_env.suite import suite_scenario


def first_intrusion(tier: str, seed: int, policy: str = "ewf") -> dict | None:
    """The first step at which two UAVs fly inside d_safe_uav of each other, or a UAV inside
    d_safe_obstacle of an obstacle's surface, flown by ``policy``."""
    env = parallel_env(suite_scenario(tier, seed), action_mode="absolute")
    pol = make_policy(policy, env)
    obs, _ = env.reset(seed=seed)
    sc = env.scenario
    window: deque[np.ndarray] = deque(maxlen=max(1, round(1.0 / sc.dt)))  # the last second's authority used
    try:
        while env.agents:
            gate = 1.0 - env.field.expert.e_uav  # the gate of the step about to be flown
            agents = list(env.agents)
            rows = np.stack([obs[a] for a in agents])
            heading, speed = pol.commands(rows)
            idx = [env.possible_agents.index(a) for a in agents]
            used = np.zeros((env.n, 2))
            dh = np.abs(wrap_angle(heading - env.field.expert.heading[idx])) / max(sc.residual_heading_scale, 1e-9)
            dv = np.abs(speed - env.field.expert.speed[idx]) / max(sc.residual_speed_scale, 1e-9)
            used[idx] = np.stack([dh, dv], axis=1)
            window.append(used)
            obs, *_ = env.step(dict(zip(agents, pol.to_actions(heading, speed, rows))))
            d = env.field.true_uav_distances
            surface = env.field.true_obstacle_distances
            uav = np.isfinite(d).any() and d.min() < sc.d_safe_uav
            obstacle = surface.size and np.isfinite(surface).any() and surface.min() < sc.d_safe_obstacle
            if not (uav or obstacle):
                continue
            mean_used = np.mean(window, axis=0)
            if uav:
                i, j = (int(k) for k in np.unravel_index(np.argmin(d), d.shape))
                kind, dist = "uav", float(d[i, j])
            else:
                i, j = int(np.unravel_index(np.argmin(surface), surface.shape)[0]), None
                kind, dist = "obstacle", float(surface.min())
            pair = [i] if j is None else [i, j]
            return {
                "seed": seed,
                "kind": kind,
                "t": env.field.t * sc.dt,
                "pair": pair,
                "d": dist,
                "gate": [float(gate[k]) for k in pair],
                "heading_used": [float(mean_used[k, 0]) for k in pair],
                "speed_used": [float(mean_used[k, 1]) for k in pair],
                "n": env.n,
                "obstacle_surface_i": float(surface[i].min()) if surface.shape[1] else None,
            }
        return None
    finally:
        env.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("episodes", help="a harness episodes.csv holding the policy's rows")
    parser.add_argument("--policy", default="ewf", help="a scripted baseline's name (ewf, filter, cbf, orca, ...)")
    parser.add_argument("--tier", default="open")
    parser.add_argument("--out", help="write the per-field rows as JSON here")
    args = parser.parse_args(argv)
    with open(args.episodes, newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if r["policy"] == args.policy and r["success"] != "True"]
    found = [x for x in (first_intrusion(args.tier, int(r["seed"]), args.policy) for r in rows) if x is not None]
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(found, fh, indent=1)
    print(f"{args.policy}: {len(rows)} failing fields, {len(found)} with an intrusion")
    for kind in ("uav", "obstacle"):
        xs = [x for x in found if x["kind"] == kind]
        if not xs:
            continue
        gates = [min(x["gate"]) for x in xs]
        used = [max(max(x["heading_used"]), max(x["speed_used"])) for x in xs]
        sensed = [x["obstacle_surface_i"] for x in xs if x["obstacle_surface_i"] is not None]
        print(
            f"  {kind}: {len(xs)}; first at a median {statistics.median(x['d'] for x in xs):.2f} m, "
            f"t = {statistics.median(x['t'] for x in xs):.1f} s; gate min median {statistics.median(gates):.3f}; "
            f"authority used in the second before (the larger of heading and speed, the more correcting UAV): "
            f"median {statistics.median(used):.2f}, at >= 0.95 in {sum(u >= 0.95 for u in used)}, "
            f"< 0.05 in {sum(u < 0.05 for u in used)}"
            + (f"; nearest obstacle surface median {statistics.median(sensed):.1f} m" if sensed else "")
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
