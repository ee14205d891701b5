"""Per-UAV episode sums of every reward term, for the expert (zero residual) on suite fields.

    python scripts/reward_terms.py --tier hard --start 80000 --fields 4 --reward w_obstacle_safety=1,w_action=0.5
    python scripts/reward_terms.py --tier open --start 95000 --fields 20 --reward-profile safety

Shows which terms a return is made of before choosing weights (``train.py --reward``): each row is
one field, each column the sum over the episode of one term of ``infos[agent]["reward_terms"]``,
averaged over the field's UAVs, and the term's share of the summed magnitudes.
"""

from __future__ import annotations

import argparse

import numpy as np

from ewf_env import REWARD_TERMS, parallel_env
from ewf_env.core.rewards import REWARD_PROFILES
from ewf_env.core.scenario import parse_reward_weights
from ewf_env.suite import TIERS, suite_field_seeds, suite_scenario


def episode_terms(scenario: dict, overrides: dict[str, float]) -> tuple[int, dict[str, float]]:
    env = parallel_env(scenario, **overrides)
    env.reset(seed=0)
    zero = np.zeros(2, np.float32)
    sums = dict.fromkeys(REWARD_TERMS, 0.0)
    while env.agents:
        _, _, _, _, infos = env.step({a: zero for a in env.agents})
        for info in infos.values():
            for k, v in info["reward_terms"].items():
                sums[k] += v / env.n
    env.close()
    return env.n, sums


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tier", choices=TIERS, default="hard")
    parser.add_argument("--split", choices=["train", "test"], default="train")
    parser.add_argument("--start", type=int, default=80_000, help="first seed")
    parser.add_argument("--fields", type=int, default=4)
    parser.add_argument("--reward", default="", help="weights as in train.py, e.g. w_obstacle_safety=1")
    parser.add_argument("--reward-profile", choices=sorted(REWARD_PROFILES), default="default")
    args = parser.parse_args(argv)
    try:
        overrides = parse_reward_weights(args.reward)
    except ValueError as exc:
        parser.error(f"--reward: {exc}")
    overrides["reward_profile"] = args.reward_profile
    mean = dict.fromkeys(REWARD_TERMS, 0.0)
    count = 0
    print(f"{'seed':>7} {'N':>3} " + " ".join(f"{t:>16}" for t in REWARD_TERMS))
    for seed in suite_field_seeds(args.tier, args.split, n=args.fields, start=args.start):
        n, sums = episode_terms(suite_scenario(args.tier, seed), overrides)
        total = sum(abs(v) for v in sums.values()) or 1.0
        print(
            f"{seed:>7} {n:>3} "
            + " ".join(f"{sums[t]:>9.1f} ({100 * abs(sums[t]) / total:>3.0f}%)" for t in REWARD_TERMS),
            flush=True,
        )
        for t in REWARD_TERMS:
            mean[t] += sums[t]
        count += 1
    mean = {t: v / max(count, 1) for t, v in mean.items()}
    total = sum(abs(v) for v in mean.values()) or 1.0
    print(
        f"{'mean':>7} {'':>3} "
        + " ".join(f"{mean[t]:>9.1f} ({100 * abs(mean[t]) / total:>3.0f}%)" for t in REWARD_TERMS)
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
