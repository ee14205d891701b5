"""train.py's environments: training fields (a new one every episode) and fixed validation fields.

Training draws a new suite field of ``cfg.tier`` at every episode from the train split's seeds
below ``cfg.val_start`` (with ``cfg.failed_fields``, a share of them from the fields a policy
failed there); validation flies ``cfg.eval_episodes`` fixed fields from the train
split's seeds at and above it. Every field has one of ``cfg.n_uavs`` counts (SB3 needs a fixed
number of sub-environments). ``cfg`` is a ``TrainConfig`` (or anything with its attributes).
"""

from __future__ import annotations

from functools import partial
from typing import Any

OBSERVATION_KEYS = ("observation_frame", "k_neighbours", "k_obstacles", "n_rays", "reward_profile", "residual_gate")


def env_overrides(cfg) -> dict[str, Any]:
    """Scenario fields every env gets (the residual scales, reward weights and, if given, max_cycles)."""
    from ewf_env.core.scenario import residual_scales

    out: dict[str, Any] = {
        "action_mode": "residual",
        **residual_scales(cfg.residual_scale, getattr(cfg, "heading_residual_scale", None)),
        "observation_frame": cfg.observation_frame,
        "reward_profile": cfg.reward_profile,
        "residual_gate": cfg.residual_gate,
    }
    if cfg.k_neighbours is not None:
        out["k_neighbours"] = cfg.k_neighbours
    if cfg.max_cycles is not None:
        out["max_cycles"] = cfg.max_cycles
    out.update(cfg.reward)
    return out


def probe_target(cfg) -> float | None:
    """The heading-offset probe's target with ``--objective heading-offset``, else None (the env's reward)."""
    from .probe import PROBE_TARGET

    return PROBE_TARGET if cfg.objective == "heading-offset" else None


def validation_seeds(cfg) -> list[int]:
    from ewf_env.suite import suite_field_seeds

    return suite_field_seeds(cfg.tier, "train", n_uavs=cfg.n_uavs, n=cfg.eval_episodes, start=cfg.val_start)


def observation_config(cfg) -> dict[str, Any]:
    """The scenario fields a model trained here needs in any env it flies (config.json "observation")."""
    from ewf_env.core.scenario import load_scenario
    from ewf_env.suite import suite_scenario

    sc = load_scenario(suite_scenario(cfg.tier, validation_seeds(cfg)[0]), **env_overrides(cfg))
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


def make_train_venv(cfg):
    """``cfg.subproc`` processes x ``cfg.envs`` formation envs, one slot per UAV."""
    from ewf_env.suite import SuiteFieldSampler

    from .subproc import SubprocAgentVecEnv

    factory = _factory(cfg)
    failed = failed_seeds(cfg.failed_fields, cfg.tier, cfg.val_start) if cfg.failed_fields is not None else []
    share = cfg.failed_share if failed else 0.0

    def samplers(process: int) -> list[SuiteFieldSampler]:
        counts = [cfg.n_uavs[(process * cfg.envs + k) % len(cfg.n_uavs)] for k in range(cfg.envs)]
        return [
            SuiteFieldSampler(cfg.tier, "train", n_uavs=n, stop=cfg.val_start, pool=failed, pool_share=share)
            for n in counts
        ]

    make = partial(_process_venv, cfg, factory)
    if cfg.subproc == 1:
        return make(samplers(0))
    # N-1 worker processes + this one (its envs step while the workers step theirs)
    return SubprocAgentVecEnv([partial(make, samplers(p)) for p in range(cfg.subproc)], in_main=True)


def _process_venv(cfg, factory, fields: list):
    """One process's VecEnv over ``fields`` (scenario functions or fixed scenarios), by ``cfg.stepping``."""
    if getattr(cfg, "stepping", "batch") == "batch":
        from .batch_vec_env import BatchAgentVecEnv

        return BatchAgentVecEnv(factory, fields)
    from .vec_env import AgentVecEnv

    if all(callable(f) for f in fields):
        return AgentVecEnv([factory] * len(fields), scenario_fns=fields)
    return AgentVecEnv([partial(factory, f) for f in fields])


def make_eval_venv(cfg):
    """One env per validation field, each always that field: every evaluation flies the same episodes."""
    from ewf_env.suite import suite_scenario

    return _process_venv(cfg, _factory(cfg), [suite_scenario(cfg.tier, s) for s in validation_seeds(cfg)])
