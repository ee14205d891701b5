"""``train.py --backend rllib``: PPO on Ray RLlib, one policy shared by every UAV, on one machine or a cluster.

The same ``TrainConfig`` as the SB3 path, so the same fields, seeds, reward profiles and
observation options: every env is ``ParallelPettingZooEnv(FieldStream(factory, sampler))``, i.e.
RLlib's PettingZoo wrapper around the env that flies a new suite field every episode
(``ewf_env.core.wrappers.FieldStream``, AgentVecEnv's seed rule), built by the SB3 path's own
factory (``ewf_env.training.envs``). Env ``k`` (runner ``r`` = 1.., vector index ``v``,
``k = (r - 1) * envs + v``) draws fields with ``n_uavs[k % len(n_uavs)]`` UAVs, as SB3's env
``k``; its stream is seeded with ``seed + k``. Every agent id maps to the module ``"shared"``.

Options and what they become (RLlib's new API stack):

==========================  ==================================================================
``--env-runners R``         remote EnvRunner actors (1 CPU each; they spread over the nodes)
``--envs E``                envs per runner (``num_envs_per_env_runner``)
``--address``               ``ray.init(address=...)``: None starts a local Ray, ``auto`` or
                            ``HOST:PORT`` joins a running cluster
``--n-steps``               ``rollout_fragment_length`` (env steps per env per sample)
train batch                 ``n_steps`` x the UAV slots of all envs, counted in agent steps
``--batch-size``            ``minibatch_size``; ``--n-epochs`` -> ``num_epochs``
``--learning-rate``, ...    ``lr``, ``gamma``, ``lambda_`` (gae_lambda), ``clip_param``,
                            ``entropy_coeff``, ``vf_loss_coeff``, ``grad_clip`` (global norm)
``--net-arch``              separate actor and critic MLPs (``vf_share_layers=False``), tanh
``--log-std-init``          a state-independent log std (``free_log_std``) set to this value;
                            the last actor layer is scaled by 0.01 so the first residuals are ~0
==========================  ==================================================================

Differences from the SB3 path, said plainly: RLlib has no ``VecNormalize``, so observations
and rewards are not normalised (use ``--observation-frame body``, whose features are O(1));
``vf_clip_param`` is off and ``use_kl_loss`` is off, as in SB3's PPO; ``--critic-warmup``,
``--eval-freq`` and ``--norm-reward`` do not apply (validate with the harness:
``python -m baselines.evaluate --policies rllib:RUN``); an agent that collides leaves the
episode while the others fly on (RLlib's multi-agent episodes; the SB3 adapter ends the env's
episode).

Outputs in ``--out``: ``checkpoint/`` (the final RLlib checkpoint; ``--resume`` takes it or any
of ``checkpoints/``), config.json (options, ``"observation"``, ``"resolved"`` with
``"backend": "rllib"``), log/progress.csv, tb/ (TensorBoard), summary.json.
"""

from __future__ import annotations

import csv
import json
import math
import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

RLLIB_HINT = "install the rllib extra: pip install 'ewf-env[rllib]' (or: bash scripts/setup.sh test,train,rllib)"
MODULE_ID = "shared"
ENV_NAME = "ewf_formation_stream"
CHECKPOINT = "checkpoint"  # the final checkpoint's folder in a run folder


def require_rllib(what: str):
    """``ray`` with RLlib, or a ``ModuleNotFoundError`` naming ``what`` and the extra."""
    try:
        import ray
        import ray.rllib
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(f"{what} needs ray[rllib], which is not installed: {RLLIB_HINT}") from exc
    return ray


# -- the env ---------------------------------------------------------------------------------------
def env_index(worker_index: int, vector_index: int, envs: int) -> int:
    """The SB3-path index of an RLlib env (runner 0 is the driver: it holds no env here)."""
    return max(worker_index - 1, 0) * envs + vector_index


def make_env(cfg, k: int):
    """RLlib's multi-agent env for env index ``k``: the SB3 path's field stream and factory."""
    from ray.rllib.env.wrappers.pettingzoo_env import ParallelPettingZooEnv

    from ewf_env.core.wrappers import FieldStream
    from ewf_env.suite import SuiteFieldSampler

    from .envs import _factory

    n = cfg.n_uavs[k % len(cfg.n_uavs)]
    sampler = SuiteFieldSampler(cfg.tier, "train", n_uavs=n, stop=cfg.val_start)
    return ParallelPettingZooEnv(FieldStream(_factory(cfg), sampler, seed=cfg.seed + k))


def _env_creator(options: dict[str, Any]):
    from .config import TrainConfig

    def create(ctx):
        cfg = TrainConfig.from_dict(options)
        return make_env(cfg, env_index(ctx.worker_index, ctx.vector_index, cfg.envs))

    return create


def uav_slots(cfg) -> int:
    """UAV slots over every env of every runner (the train batch is ``n_steps`` of each)."""
    return sum(cfg.n_uavs[k % len(cfg.n_uavs)] for k in range(cfg.env_runners * cfg.envs))


# -- the cluster -----------------------------------------------------------------------------------
def connect(ray, address: str | None, env_runners: int) -> dict[str, float]:
    """``ray.init`` (a local Ray for None) and a check that the cluster has a CPU for every env
    runner (the learner runs in this process, outside the cluster's CPUs); errors say what was
    asked and what is there, and leave nothing connected."""
    if address not in (None, "auto"):
        _probe(address)
    try:
        if address is None:
            ray.init(num_cpus=max(env_runners, 1), include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address=address, log_to_driver=False)
    except ConnectionError as exc:
        raise ConnectionError(
            f"--address {address!r}: no Ray cluster there ({exc}); start one with `ray start --head` "
            "or leave --address out for a local Ray"
        ) from None
    except ValueError as exc:
        raise ValueError(f"--address {address!r}: {exc}") from None
    resources = ray.cluster_resources()
    need = max(env_runners, 1)
    if resources.get("CPU", 0) < need:
        ray.shutdown()
        raise RuntimeError(
            f"--env-runners {env_runners} needs {need} CPUs of the cluster (one per env runner); "
            f"the cluster at {address or 'local'} has {resources.get('CPU', 0):g}"
        )
    return resources


def _probe(address: str, timeout: float = 5.0) -> None:
    """Fail fast where nothing listens at ``HOST:PORT`` (``ray.init`` retries for minutes)."""
    import socket

    host, _, port = address.rpartition(":")
    if not host or not port.isdigit() or not 0 < int(port) < 65536:
        raise ValueError(f"--address {address!r}: give auto or HOST:PORT, e.g. 127.0.0.1:6379")
    try:
        socket.create_connection((host, int(port)), timeout=timeout).close()
    except OSError as exc:
        raise ConnectionError(
            f"--address {address!r}: no Ray cluster there ({exc}); start one with `ray start --head` "
            "or leave --address out for a local Ray"
        ) from None


@contextmanager
def ray_session(ray, address: str | None, env_runners: int):
    connect(ray, address, env_runners)
    try:
        yield
    finally:
        ray.shutdown()


# -- the algorithm ---------------------------------------------------------------------------------
def ppo_config(cfg):
    """RLlib's ``PPOConfig`` for a ``TrainConfig`` (the table in the module docstring)."""
    from ray.rllib.algorithms.ppo import PPOConfig
    from ray.rllib.core.rl_module.default_model_config import DefaultModelConfig

    return (
        PPOConfig()
        .environment(ENV_NAME, env_config=cfg.to_dict(), normalize_actions=False, clip_actions=True)
        .env_runners(
            num_env_runners=cfg.env_runners,
            num_envs_per_env_runner=cfg.envs,
            num_cpus_per_env_runner=1,
            rollout_fragment_length=cfg.n_steps,
            create_env_on_local_worker=False,
        )
        .multi_agent(
            policies={MODULE_ID},
            policy_mapping_fn=lambda agent_id, *args, **kwargs: MODULE_ID,
            count_steps_by="agent_steps",
        )
        .rl_module(
            model_config=DefaultModelConfig(
                fcnet_hiddens=list(cfg.net_arch), fcnet_activation="tanh", free_log_std=True, vf_share_layers=False
            )
        )
        .training(
            train_batch_size_per_learner=cfg.n_steps * uav_slots(cfg),
            minibatch_size=cfg.batch_size,
            num_epochs=cfg.n_epochs,
            lr=cfg.learning_rate,
            gamma=cfg.gamma,
            lambda_=cfg.gae_lambda,
            clip_param=cfg.clip_range,
            entropy_coeff=cfg.ent_coef,
            vf_loss_coeff=cfg.vf_coef,
            grad_clip=cfg.max_grad_norm,
            grad_clip_by="global_norm",
            use_kl_loss=False,
            vf_clip_param=float("inf"),
        )
        .learners(num_learners=0)
        .debugging(seed=cfg.seed)
    )


def initialise_policy(algo, log_std: float) -> None:
    """The residual-friendly start of the SB3 path: log std ``log_std``, last actor layer x 0.01."""
    import torch

    def init(learner) -> None:
        module = learner.module[MODULE_ID]
        with torch.no_grad():
            for name, p in module.named_parameters():
                if "log_std" in name:
                    p.fill_(log_std)
            last = [m for m in module.pi.modules() if isinstance(m, torch.nn.Linear)][-1]
            last.weight.mul_(0.01)
            last.bias.zero_()

    algo.learner_group.foreach_learner(init)
    algo.env_runner_group.sync_weights(from_worker_or_learner_group=algo.learner_group, inference_only=True)


def runner_nodes(algo) -> list[str]:
    """The Ray node id of every remote env runner (where the sampling happens)."""
    import ray

    return algo.env_runner_group.foreach_env_runner(
        lambda runner: ray.get_runtime_context().get_node_id(), local_env_runner=False
    )


ROW = ("iteration", "agent_steps", "env_steps", "wall_s", "episode_return_mean", "episodes", "agent_steps_per_s")


def _count(value: Any) -> int:
    """A step count of RLlib's results: a number, or a dict of them (per agent or module)."""
    if isinstance(value, dict):
        return int(sum(_count(v) for v in value.values()))
    return int(value or 0)


def _row(result: dict[str, Any], start: float, steps0: int) -> dict[str, Any]:
    runners = result.get("env_runners", {})
    agent_steps = _count(runners.get("num_agent_steps_sampled_lifetime", 0))
    wall = time.perf_counter() - start
    return {
        "iteration": result["training_iteration"],
        "agent_steps": agent_steps,
        "env_steps": _count(runners.get("num_env_steps_sampled_lifetime", 0)),
        "wall_s": round(wall, 3),
        "episode_return_mean": runners.get("episode_return_mean", math.nan),
        "episodes": runners.get("num_episodes", 0),
        "agent_steps_per_s": (agent_steps - steps0) / max(wall, 1e-9),
    }


def train(cfg) -> dict[str, Any]:
    """Train with RLlib as ``cfg`` says; returns the summary (also written to summary.json)."""
    ray = require_rllib("train.py --backend rllib")
    from ray.tune.registry import register_env

    from .envs import env_overrides, observation_config

    out = Path(cfg.out)
    if cfg.observation_frame == "inertial":
        import warnings

        warnings.warn(
            "--backend rllib does not normalise observations and the inertial frame holds positions of "
            "~1,000 m: use --observation-frame body (O(1) features); measured: the probe learns only in body",
            stacklevel=2,
        )
    if cfg.resume is not None:
        check_resume(cfg)
    out.mkdir(parents=True, exist_ok=True)
    with ray_session(ray, cfg.address, cfg.env_runners):
        register_env(ENV_NAME, _env_creator(cfg.to_dict()))
        algo = ppo_config(cfg).build_algo()
        try:
            if cfg.resume is not None:
                algo.restore_from_path(str(Path(cfg.resume).resolve()))
            else:
                initialise_policy(algo, cfg.log_std_init)
            nodes = runner_nodes(algo)
            resolved = {
                **env_overrides(cfg),
                "backend": "rllib",
                "train_batch_agent_steps": cfg.n_steps * uav_slots(cfg),
                "runner_nodes": nodes,
                "command": sys.argv,
                "versions": {"ray": ray.__version__},
            }
            cfg.to_json(out / "config.json", observation=observation_config(cfg), resolved=resolved)
            summary = _loop(algo, cfg, out)
            summary["runner_nodes"] = sorted(set(nodes))
            algo.save_to_path(str((out / CHECKPOINT).resolve()))
        finally:
            algo.stop()
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    plot_progress(out)
    return summary


def plot_progress(out: Path) -> Path | None:
    """``learning_curve.png``: the mean episode return (per field, summed over its UAVs) against agent-steps."""
    from .diagnostics import read_progress

    log = read_progress(out / "log" / "progress.csv")
    steps, ret = log["agent_steps"], log["episode_return_mean"]
    ok = np.isfinite(ret)
    if not ok.any():
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    ax.plot(steps[ok], ret[ok])
    ax.set_xlabel("agent-steps (decisions)")
    ax.set_ylabel("episode return (sum over UAVs)")
    ax.set_title(f"RLlib PPO: {out.name}")
    fig.tight_layout()
    path = out / "learning_curve.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def check_resume(cfg) -> None:
    """``--resume`` must name an RLlib checkpoint of a run with this run's observation layout
    (config.json's ``"observation"``), else ``ValueError`` naming the field."""
    from baselines.rllib_policy import run_files

    from .config import read_json
    from .envs import observation_config

    try:
        folder, _ = run_files(cfg.resume)
    except FileNotFoundError as exc:
        raise ValueError(f"--resume: {exc}") from None
    trained = read_json(folder / "config.json").get("observation", {})
    for key, want in observation_config(cfg).items():
        if key in trained and trained[key] != want:
            raise ValueError(
                f"--resume {cfg.resume}: the checkpoint was trained with {key}={trained[key]!r}, this run has "
                f"{key}={want!r}; an RLlib module only continues on the layout it was built for"
            )


def _loop(algo, cfg, out: Path) -> dict[str, Any]:
    from torch.utils.tensorboard import SummaryWriter

    (out / "log").mkdir(exist_ok=True)
    writer = SummaryWriter(str(out / "tb" / "RLLIB_PPO"))
    start, next_ckpt, steps0, row = time.perf_counter(), cfg.checkpoint_freq, None, None
    budget = math.inf if cfg.time_budget is None else cfg.time_budget * 60.0
    with open(out / "log" / "progress.csv", "a", newline="") as fh:
        log = csv.DictWriter(fh, fieldnames=ROW)
        if fh.tell() == 0:
            log.writeheader()
        while True:
            result = algo.train()
            row = _row(result, start, steps0 or 0)
            if steps0 is None:  # steps done before this process (a resumed run)
                steps0 = row["agent_steps"] - _count(result.get("env_runners", {}).get("num_agent_steps_sampled", 0))
            log.writerow(row)
            fh.flush()
            for key in ("episode_return_mean", "agent_steps_per_s"):
                if isinstance(row[key], (int, float)) and math.isfinite(row[key]):
                    writer.add_scalar(f"rllib/{key}", row[key], row["agent_steps"])
            if cfg.verbose:
                print(json.dumps(row), flush=True)
            if cfg.verbose > 1:
                print(json.dumps({k: v for k, v in result.get("env_runners", {}).items()}, default=str)[:4000])
            if cfg.checkpoint_freq and row["agent_steps"] >= next_ckpt:
                algo.save_to_path(str((out / "checkpoints" / f"agent_steps_{row['agent_steps']}").resolve()))
                next_ckpt = (row["agent_steps"] // cfg.checkpoint_freq + 1) * cfg.checkpoint_freq
            if row["agent_steps"] - steps0 >= cfg.timesteps or time.perf_counter() - start >= budget:
                break
    writer.close()
    wall = time.perf_counter() - start
    steps = row["agent_steps"] - steps0
    return {
        "backend": "rllib",
        "iterations": row["iteration"],
        "agent_steps": steps,
        "wall_s": wall,
        "agent_steps_per_s": steps / wall,
        "env_runners": cfg.env_runners,
        "envs_per_runner": cfg.envs,
        "action_repeat": cfg.action_repeat,
        "simulated_agent_steps_per_s": steps * cfg.action_repeat / wall,
        "cpus": os.cpu_count(),
    }
