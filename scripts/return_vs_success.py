"""Does the training reward rank policies as success does? (issue 23: why PPO from the distilled
actor loses validation fields.)

Every policy flies the same fields in the env a run trained in (its reward profile, weights,
gate and action repeat, from the run's config.json): the expert (the zero residual), the
scripted teachers' residuals (``training.imitation.teacher_act``, held as the model holds
its decisions) and the run's fitted models. For each episode: the return (the sum of every
UAV's reward over the episode, undiscounted, and its discounted sum at the run's gamma, per UAV,
from the first step) and the harness's success. The question is asked on pairs: on a field
where one policy succeeds and another fails, how often does the succeeding one have the higher
return? 100 % means the reward's optimum agrees with success on these fields.

    python scripts/return_vs_success.py --run runs/s10_cbf_d3_256_threat --models teacher \
        --episodes 40
"""

from __future__ import annotations

import argparse
import itertools
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from baselines.learned import ResidualModelPolicy, model_env
from baselines.metrics import episode_metrics
from ewf_env.analysis.rollout import run_episode
from ewf_env.suite import suite_scenario, suite_seeds
from ewf_env.training.config import TrainConfig
from ewf_env.training.envs import env_overrides
from ewf_env.training.imitation import teacher_act


def fly(job: tuple[str, str, int, str]) -> dict:
    run, tier, seed, policy = job
    cfg = TrainConfig.from_json(Path(run) / "config.json")
    name, _, std = policy.partition("@")  # model:X@0.08: its decisions with Gaussian noise, as PPO samples them
    model = Path(run) / "model.zip" if not name.startswith("model:") else Path(run) / name[6:] / "model.zip"
    env = model_env(dict(suite_scenario(tier, seed)), model, **env_overrides(cfg))
    repeat, gamma = cfg.action_repeat, cfg.gamma
    if name.startswith("model:"):
        mean_act = ResidualModelPolicy(env, model).act
        rng, noise = np.random.default_rng(seed), {}

        def act(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
            a = mean_act(obs)
            if not std:
                return a
            if env.field.t % repeat == 0 or not set(obs) <= set(noise):
                noise.update({k: rng.normal(0.0, float(std), 2).astype(np.float32) for k in env.possible_agents})
            return {k: np.clip(v + noise[k], -1.0, 1.0) for k, v in a.items()}
    elif policy == "expert":
        zero = np.zeros(2, dtype=np.float32)

        def act(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
            return {a: zero for a in obs}
    else:
        act = teacher_act(env, policy, repeat)

    try:
        traj = run_episode(env, act, seed=seed)
        metrics = episode_metrics(traj, env.scenario)
    finally:
        env.close()
    per_step = np.sum([np.asarray(v) for v in traj.rewards.values()], axis=0)  # (T, N), every term
    decisions = np.add.reduceat(per_step, np.arange(0, per_step.shape[0], repeat), axis=0)  # one row per decision
    discount = gamma ** np.arange(decisions.shape[0])
    terms = {k: float(np.sum(v)) for k, v in traj.rewards.items()}
    return {
        "policy": policy,
        "seed": seed,
        "success": bool(metrics["success"]),
        "return": float(per_step.sum()),
        "discounted_per_uav": float((discount[:, None] * decisions).sum(axis=0).mean()),
        "terms": terms,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run", required=True, help="a train.py run folder (its config.json sets the env)")
    p.add_argument(
        "--models",
        default="teacher",
        help="comma-separated subfolders of RUN holding models ('.': RUN); X@S flies X with Gaussian noise of std S",
    )
    p.add_argument("--teachers", default="filter,cbf")
    p.add_argument("--tier", default="open")
    p.add_argument("--split", default="train")
    p.add_argument("--seed", type=int, default=95_100, help="offset into the split")
    p.add_argument("--episodes", type=int, default=40)
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=None, help="write every episode's row here (JSON)")
    args = p.parse_args()
    seeds = suite_seeds(args.tier, args.split, args.episodes, offset=args.seed)
    teachers = [t for t in args.teachers.split(",") if t]
    policies = ["expert", *teachers, *[f"model:{m}" for m in args.models.split(",") if m]]
    jobs = [(args.run, args.tier, s, pol) for pol, s in itertools.product(policies, seeds)]
    with ProcessPoolExecutor(args.workers) as pool:
        rows = list(pool.map(fly, jobs, chunksize=2))
    if args.out is not None:
        args.out.write_text(json.dumps(rows, indent=1))
    by = {(r["policy"], r["seed"]): r for r in rows}
    print(f"{'policy':24s} success  mean return  mean discounted/UAV")
    for pol in policies:
        rs = [by[pol, s] for s in seeds]
        print(
            f"{pol:24s} {sum(r['success'] for r in rs):3d}/{len(rs):<3d} {np.mean([r['return'] for r in rs]):12.1f}"
            f" {np.mean([r['discounted_per_uav'] for r in rs]):14.2f}"
        )
    for key in ("return", "discounted_per_uav"):
        agree = total = 0
        for a, b in itertools.permutations(policies, 2):
            for s in seeds:
                if by[a, s]["success"] and not by[b, s]["success"]:
                    total += 1
                    agree += by[a, s][key] > by[b, s][key]
        share = f"{agree}/{total} = {agree / total:.0%}" if total else "no such pairs"
        print(f"{key}: on a field where one succeeds and the other fails, the succeeding one scores higher in {share}")


if __name__ == "__main__":
    main()
