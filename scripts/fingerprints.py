"""Fingerprints of eight flights (paper in four configurations, open, hard, medium): a hash of every
observation, reward, flag, info and position, step by step. A refactor that must not change any
flight prints the same lines before and after.

    python scripts/fingerprints.py > before.txt    # on the old commit
    python scripts/fingerprints.py | diff before.txt -

ewf-env 0.3.0 and 0.4.0 on this project's machine (Python 3.11, numpy 2.4): see docs/results/fingerprints.txt.
The hashes depend on the installed builds, not only on the commit: on a fresh install of 2026-12-24
(numpy 2.4.6, pybullet 3.2.7) the commit that wrote that file prints other hashes (the same step
counts). Compare two commits on one install.
"""

from __future__ import annotations

import hashlib
import json

import numpy as np

from ewf_env import parallel_env
from ewf_env.suite import suite_scenario


def fly(scenario, seed: int, policy, steps: int, overrides: dict) -> tuple[str, int, int]:
    env = parallel_env(scenario, **overrides)
    obs, _ = env.reset(seed=seed)
    h = hashlib.sha256()
    rng = np.random.default_rng(seed)
    for a in sorted(obs):
        h.update(obs[a].tobytes())
    t = 0
    while env.agents and t < steps:
        obs, rew, term, trunc, infos = env.step({a: policy(rng) for a in env.agents})
        for a in sorted(obs):
            h.update(obs[a].tobytes())
            h.update(np.float64(rew[a]).tobytes())
            h.update(bytes([term[a], trunc[a]]))
            h.update(json.dumps(infos[a], sort_keys=True, default=float).encode())
        h.update(env.field.position.tobytes())
        h.update(env.field.heading.tobytes())
        t += 1
    out = (h.hexdigest()[:16], t, len(env.agents))
    env.close()
    return out


def main(argv: list[str] | None = None) -> int:
    import argparse

    argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter).parse_args(argv)

    def zero(rng):
        return np.zeros(2, np.float32)

    def rand(rng):
        return rng.uniform(-1, 1, 2).astype(np.float32)

    body = dict(observation_frame="body", reward_profile="safety")
    cases = {
        "paper_zero": ("paper", 0, zero, 5000, {}),
        "paper_rand": ("paper", 1, rand, 600, {}),
        "paper_body_gate": ("paper", 2, rand, 600, dict(body, residual_gate="threat")),
        "paper_centroid_exact": ("paper", 3, rand, 600, dict(anchor="centroid", sensing="exact", comm_range=30.0)),
        "open_95100": (suite_scenario("open", 95100), 95100, zero, 4000, dict(body, k_neighbours=6)),
        "open_95101_rand": (suite_scenario("open", 95101), 95101, rand, 1500, dict(body, k_neighbours=9)),
        "hard_100000": (suite_scenario("hard", 100000), 100000, zero, 3000, {}),
        "medium_rand_abs": (suite_scenario("medium", 100001), 7, rand, 800, dict(action_mode="absolute")),
    }
    for name, case in cases.items():
        print(name, *fly(*case), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
