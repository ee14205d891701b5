"""Where the expert's first UAV-UAV intrusion happens on the fields it fails (docs/training.md,
fourth attempt): time, distance, both UAVs' threat gate (1 - E_uav) and nearest obstacle surface.

    python scripts/first_intrusions.py results/val300_expert/episodes.csv --tier open --out first_intrusions.json
"""

from __future__ import annotations

import argparse
import csv
import json
import statistics

import numpy as np

from ewf_env import parallel_env
from ewf_env.suite import suite_scenario


def first_intrusion(tier: str, seed: int) -> dict | None:
    """The first step at which two UAVs fly inside d_safe_uav of each other, flown by the expert."""
    env = parallel_env(suite_scenario(tier, seed))
    env.reset(seed=seed)
    zero = np.zeros(2, np.float32)
    try:
        while env.agents:
            gate = 1.0 - env.field.expert.e_uav  # the gate of the step about to be flown
            env.step({a: zero for a in env.agents})
            d = env.field.true_uav_distances
            if np.isfinite(d).any() and d.min() < env.scenario.d_safe_uav:
                i, j = np.unravel_index(np.argmin(d), d.shape)
                surface = env.field.true_obstacle_distances
                return {
                    "seed": seed,
                    "t": env.field.t * env.scenario.dt,
                    "pair": [int(i), int(j)],
                    "d": float(d[i, j]),
                    "gate_i": float(gate[i]),
                    "gate_j": float(gate[j]),
                    "n": env.n,
                    "obstacle_surface_i": float(surface[i].min()) if surface.shape[1] else None,
                }
        return None
    finally:
        env.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("episodes", help="a harness episodes.csv holding the expert's (policy ewf) rows")
    parser.add_argument("--tier", default="open")
    parser.add_argument("--out", help="write the per-field rows as JSON here")
    args = parser.parse_args(argv)
    rows = [r for r in csv.DictReader(open(args.episodes)) if r["policy"] == "ewf" and r["success"] != "True"]
    found = [x for x in (first_intrusion(args.tier, int(r["seed"])) for r in rows) if x is not None]
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(found, fh, indent=1)
    if not found:
        print(f"{len(rows)} failing fields, no intrusion")
        return 0
    gates = [min(x["gate_i"], x["gate_j"]) for x in found]
    sensed = [x for x in found if x["obstacle_surface_i"] is not None]
    print(
        f"{len(rows)} failing fields, {len(found)} with an intrusion: first at a median "
        f"{statistics.median(x['d'] for x in found):.2f} m, t = {statistics.median(x['t'] for x in found):.1f} s; "
        f"gate min(i, j) median {statistics.median(gates):.3f}, smallest {min(gates):.3f}; nearest obstacle "
        f"surface median {statistics.median(x['obstacle_surface_i'] for x in sensed):.1f} m; adjacent index "
        f"pairs {sum(abs(x['pair'][0] - x['pair'][1]) == 1 for x in found)}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
