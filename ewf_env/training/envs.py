"""train.py's environments: training fields (a new one every episode) and fixed validation fields.

Training draws a new suite field of ``cfg.tier`` at every episode from the train split's seeds
below ``cfg.val_start`` (with ``cfg.failed_fields``, a share of them from the fields a policy
failed there); validation flies ``cfg.eval_episodes`` fixed fields from the train
split's seeds at and above it. A mix of tiers (``--tier open,medium,hard``) gives each field a
tier (``slot_plan``), validates on the tiers in turn, and flies one observation layout, the first
tier's.
Every field has one of ``cfg.n_uavs`` counts (SB3 needs a fixed number of sub-environments).
``cfg`` is a ``TrainConfig`` (or anything with its attributes).
"""

from __future__ import annotations

from functools import partial
from typing import Any

OBSERVATION_KEYS = ("observation_frame", "k_neighbours", "k_obstacles", "n_rays", "reward_profile", "residual_gate")


def env_overrides(cfg) -> dict[str, Any]:
    """Scenario fields every env gets (the residual scales, reward weights and, if given, max_cycles)."""
    from ewf_env.core.scenario import residual_scales
    from ewf_env.suite import suite_scenario

    out: dict[str, Any] = {
        "action_mode": "residual",
        **residual_scales(cfg.residual_scale, getattr(cfg, "heading_residual_scale", None)),
        "observation_frame": cfg.observation_frame,
        "reward_profile": cfg.reward_profile,
        "residual_gate": cfg.residual_gate,
    }
    if cfg.k_neighbours is not None:
        out["k_neighbours"] = cfg.k_neighbours
    elif len(tiers(cfg)) > 1:  # one observation size for every tier of a mix
        out["k_neighbours"] = suite_scenario(tiers(cfg)[0], cfg.val_start)["k_neighbours"]
    if cfg.max_cycles is not None:
        out["max_cycles"] = cfg.max_cycles
    out.update(cfg.reward)
    return out


def probe_target(cfg) -> float | None:
    """The heading-offset probe's target with ``--objective heading-offset``, else None (the env's reward)."""
    from .probe import PROBE_TARGET

    return PROBE_TARGET if cfg.objective == "heading-offset" else None


def tiers(cfg) -> list[str]:
    return cfg.tier.split(",")


def tiers_drawing(cfg, n: int) -> list[str]:
    """The tiers of ``cfg.tier`` whose fields can have ``n`` UAVs."""
    from ewf_env.suite import tier_n_uavs

    return [t for t in tiers(cfg) if tier_n_uavs(t)[0] <= n <= tier_n_uavs(t)[1]]


def validation_fields(cfg) -> list[tuple[str, int]]:
    """``cfg.eval_episodes`` (tier, seed) validation fields: the tiers of a mix in turn, each
    field with one of ``cfg.n_uavs`` that its tier draws."""
    from ewf_env.suite import suite_field_seeds

    held = {t: [n for n in cfg.n_uavs if t in tiers_drawing(cfg, n)] for t in tiers(cfg)}
    groups = [(t, c) for t, c in held.items() if c] or [(tiers(cfg)[0], cfg.n_uavs)]  # none: the suite says so
    each = -(-cfg.eval_episodes // len(groups))
    per_tier = [[(t, s) for s in suite_field_seeds(t, "train", c, each, cfg.val_start)] for t, c in groups]
    return [f for group in zip(*per_tier) for f in group][: cfg.eval_episodes]


def observation_config(cfg) -> dict[str, Any]:
    """The scenario fields a model trained here needs in any env it flies (config.json "observation")."""
    from ewf_env.core.scenario import load_scenario
    from ewf_env.suite import suite_scenario

    sc = load_scenario(suite_scenario(*validation_fields(cfg)[0]), **env_overrides(cfg))
    return {k: (sc.neighbours if k == "k_neighbours" else getattr(sc, k)) for k in OBSERVATION_KEYS}


def failed_seeds(folder, tier: str, stop: int) -> list[int]:
    """The seeds of the fields the one policy of a harness results ``folder`` failed, checked to
    be training fields of ``tier`` (its train split, below ``stop``, the validation start)."""
    import csv
    from pathlib import Path

    from .files import read_json

    folder = Path(folder)
    for name in ("run.json", "episodes.csv"):
        if not (folder / name).is_file():
            raise ValueError(f"--failed-fields {folder}: no {name} (a python -m baselines.evaluate --out folder)")
    run = read_json(folder / "run.json")
    if (run.get("suite"), run.get("split")) != (tier, "train"):
        raise ValueError(
            f"--failed-fields {folder}: flown on {run.get('suite')}/{run.get('split')}, this run trains on {tier}/train"
        )
    with open(folder / "episodes.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    policies = sorted({r["policy"] for r in rows})
    if len(policies) != 1:
        raise ValueError(f"--failed-fields {folder}: holds {len(policies)} policies ({policies}); give one's")
    seeds = sorted(int(r["seed"]) for r in rows if r["success"] != "True")
    late = [s for s in seeds if s >= stop]
    if late:
        raise ValueError(f"--failed-fields {folder}: fields {late[:3]} are at or above --val-start {stop} (validation)")
    if not seeds:
        raise ValueError(f"--failed-fields {folder}: the policy failed no field")
    return seeds


def _factory(cfg):
    from ewf_env.core.wrappers import FormationEnvFactory

    return FormationEnvFactory(action_repeat=cfg.action_repeat, probe_target=probe_target(cfg), **env_overrides(cfg))


def slot_plan(cfg, process: int = 0) -> list[tuple[str, int]]:
    """(tier, UAV count) of each of a process's ``cfg.envs`` training fields: the counts are
    ``cfg.n_uavs`` in turn; in a mix, the k-th field of a count flies the k-th tier (in turn) of
    those that draw that count (``hard`` alone draws 13-20 UAVs; ``open`` and ``medium`` 5)."""
    plan, seen = [], {}
    for k in range(cfg.envs):
        n = cfg.n_uavs[(process * cfg.envs + k) % len(cfg.n_uavs)]
        held = tiers_drawing(cfg, n) or tiers(cfg)[:1]  # a count no tier draws: the sampler says so
        plan.append((held[seen.get(n, 0) % len(held)], n))
        seen[n] = seen.get(n, 0) + 1
    return plan


def make_train_venv(cfg):
    """``cfg.subproc`` processes x ``cfg.envs`` formation envs, one slot per UAV."""
    from ewf_env.suite import SuiteFieldSampler

    from .subproc import SubprocAgentVecEnv

    factory = _factory(cfg)
    failed = failed_seeds(cfg.failed_fields, cfg.tier, cfg.val_start) if cfg.failed_fields is not None else []
    share = cfg.failed_share if failed else 0.0

    def fields(process: int) -> tuple[list[SuiteFieldSampler], list[str]]:
        plan = slot_plan(cfg, process)
        samplers = [
            SuiteFieldSampler(tier, "train", n_uavs=n, stop=cfg.val_start, pool=failed, pool_share=share)
            for tier, n in plan
        ]
        return samplers, [tier for tier, _ in plan]

    make = partial(_process_venv, cfg, factory)
    if cfg.subproc == 1:
        return make(*fields(0))
    # N-1 worker processes + this one (its envs step while the workers step theirs)
    return SubprocAgentVecEnv([partial(make, *fields(p)) for p in range(cfg.subproc)], in_main=True)


def _process_venv(cfg, factory, fields: list, field_tiers: list[str]):
    """One process's VecEnv over ``fields`` (scenario functions or fixed scenarios) of the tiers
    ``field_tiers``, by ``cfg.stepping``; the fields of a mix's tiers, which cannot share a
    ``FieldBatch`` (their obstacle ranges differ), in one batch per tier (``ConcatVecEnv``)."""
    if getattr(cfg, "stepping", "batch") == "batch":
        from .batch_vec_env import BatchAgentVecEnv, ConcatVecEnv

        groups = list(dict.fromkeys(field_tiers))
        if len(groups) == 1:
            return BatchAgentVecEnv(factory, fields)
        return ConcatVecEnv(
            [BatchAgentVecEnv(factory, [f for f, t in zip(fields, field_tiers) if t == g]) for g in groups]
        )
    from .vec_env import AgentVecEnv

    if all(callable(f) for f in fields):
        return AgentVecEnv([factory] * len(fields), scenario_fns=fields)
    return AgentVecEnv([partial(factory, f) for f in fields])


def make_eval_venv(cfg):
    """One env per validation field, each always that field: every evaluation flies the same episodes."""
    from ewf_env.suite import suite_scenario

    fields = validation_fields(cfg)
    return _process_venv(cfg, _factory(cfg), [suite_scenario(t, s) for t, s in fields], [t for t, _ in fields])
