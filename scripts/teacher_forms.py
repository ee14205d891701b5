"""A teacher's own residual flown through the env in the forms a learned residual has: gated by
1 - E_uav or not, each decision held for ``repeat`` steps or not. What the residual's form costs
the teacher before anything is fitted (issue 23: the cbf teacher's fitted actor flew 78 % where
the cbf baseline flew 98 %, docs/training.md).

    python scripts/teacher_forms.py --teacher cbf --tier open --split train --seed 95100 --episodes 40
"""

from __future__ import annotations

import argparse
import itertools
import json
from concurrent.futures import ProcessPoolExecutor

from baselines.metrics import episode_metrics
from ewf_env.analysis.rollout import run_episode
from ewf_env.core.formation_env import EWFFormationEnv
from ewf_env.suite import suite_scenario, suite_seeds
from ewf_env.training.imitation import TEACHERS, teacher_act

FORMS = [("none", 1), ("none", 5), ("threat", 1), ("threat", 5)]


def fly(job: tuple[str, str, int, str, int]) -> tuple[str, int, int, bool]:
    teacher, tier, seed, gate, repeat = job
    env = EWFFormationEnv(dict(suite_scenario(tier, seed), residual_gate=gate), action_mode="residual")
    try:
        metrics = episode_metrics(run_episode(env, teacher_act(env, teacher, repeat), seed=seed), env.scenario)
    finally:
        env.close()
    return gate, repeat, seed, bool(metrics["success"])


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--teacher", choices=TEACHERS, default="cbf")
    p.add_argument("--tier", default="open")
    p.add_argument("--split", default="train")
    p.add_argument("--seed", type=int, default=95_100, help="offset into the split")
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--forms", default=",".join(f"{g}/{r}" for g, r in FORMS), help="gate/repeat, comma-separated")
    args = p.parse_args()
    forms = [(f.split("/")[0], int(f.split("/")[1])) for f in args.forms.split(",")]
    seeds = suite_seeds(args.tier, args.split, args.episodes, offset=args.seed)
    jobs = [(args.teacher, args.tier, s, g, r) for (g, r), s in itertools.product(
        forms, seeds)]  # fmt: skip
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(fly, jobs, chunksize=4))
    out = {}
    for g, r in forms:
        ok = [s for gg, rr, _, s in rows if (gg, rr) == (g, r)]
        out[f"gate={g} repeat={r}"] = f"{sum(ok)}/{len(ok)}"
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
