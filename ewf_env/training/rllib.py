"""``train.py --backend rllib``: PPO on Ray RLlib, one policy shared by every UAV, on one machine or a cluster.

The same ``TrainConfig`` as the SB3 path, so the same fields, seeds, reward profiles and
observation options. Every env runner steps the batched core: its env is a
``core.vector.UAVSlotVectorEnv`` (every UAV of its ``--envs`` fields one sub-env, a new suite
field every episode, the episode cut of SB3's path), which RLlib's single-agent
``SingleAgentEnvRunner`` takes as it is (``gym_env_vectorize_mode="VECTOR_ENTRY_POINT"``: the
env creator returns a ``gymnasium.vector.VectorEnv``, next-step auto-reset). Why single-agent and
not RLlib's multi-agent runner: one module is shared by every UAV, so a UAV is an env of the
shared policy, exactly SB3's view; the multi-agent runner builds a ``VectorMultiAgentEnv`` of
one multi-agent env per copy (``SyncVectorMultiAgentEnv``) and keeps per-agent episode objects
for every UAV in Python, which is the per-step cost that made it 0.75x of SB3's loop path.
Field ``v`` of every runner draws fields with ``n_uavs[v % len(n_uavs)]`` UAVs (every runner has
the same slots, as RLlib needs one ``num_envs_per_env_runner``); RLlib resets runner ``w`` with
``seed + w``, and its fields' streams are seeded from ``SeedSequence([seed, w, v])``. The
runner's env returns empty infos (nothing here reads them; RLlib copies every key per slot and
step) and its connectors are one array operation each side of the forward pass
(``rllib_connectors.py``), which sample what RLlib's default pipelines sample, bit for bit.

Options and what they become (RLlib's new API stack):

==========================  ==================================================================
``--env-runners R``         remote EnvRunner actors (1 CPU each; they spread over the nodes)
``--envs E``                fields per runner; ``num_envs_per_env_runner`` is their UAV count
``--address``               ``ray.init(address=...)``: None starts a local Ray, ``auto`` or
                            ``HOST:PORT`` joins a running cluster
``--n-steps``               ``rollout_fragment_length`` (decisions per UAV slot per sample)
train batch                 ``n_steps`` x the UAV slots of all runners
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
``python -m baselines.evaluate --policies rllib:RUN``). RLlib's episode return is one UAV's
(a slot's), as VecMonitor's on the SB3 path.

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

from ewf_env.core.vector import UAVSlotVectorEnv

from .files import refuse_untrusted, write_text
from .optional import install_hint

RLLIB_HINT = install_hint("rllib")
MODULE_ID = "default_policy"  # RLlib's single-agent module (runs before 0.4 named theirs "shared")
ENV_NAME = "ewf_uav_slots"
CHECKPOINT = "checkpoint"  # the final checkpoint's folder in a run folder
CONFIG_FILE = "config.json"


def require_rllib(what: str):
    """``ray`` with RLlib, or a ``ModuleNotFoundError`` naming ``what`` and the extra."""
    try:
        import ray
        import ray.rllib
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(f"{what} needs ray[rllib], which is not installed: {RLLIB_HINT}") from exc
    return ray


def run_files(path: str | Path) -> tuple[Path, Path]:
    """(run folder holding config.json, checkpoint folder) for ``PATH`` (a run folder or any RLlib
    checkpoint inside it); errors name what is missing. Used by ``--resume`` and the harness."""
    path = Path(path)
    if not path.is_dir():
        raise FileNotFoundError(f"no RLlib run or checkpoint at {path} (train one with train.py --backend rllib)")
    ckpt = path / CHECKPOINT if (path / CHECKPOINT / "rllib_checkpoint.json").exists() else path
    if not (ckpt / "rllib_checkpoint.json").exists():
        raise FileNotFoundError(
            f"{path}: neither an RLlib checkpoint (rllib_checkpoint.json) nor a run folder with checkpoint/"
        )
    for folder in (ckpt, *ckpt.parents):
        if (folder / CONFIG_FILE).exists():
            return folder, ckpt
    raise FileNotFoundError(f"{ckpt}: no {CONFIG_FILE} of train.py --backend rllib beside it or above it")


# -- the env ---------------------------------------------------------------------------------------
def runner_counts(cfg) -> list[int]:
    """The UAV count of each field of one env runner (the same for every runner)."""
    return [cfg.n_uavs[v % len(cfg.n_uavs)] for v in range(cfg.envs)]


def uav_slots(cfg) -> int:
    """UAV slots over every field of every runner (the train batch is ``n_steps`` of each)."""
    return cfg.env_runners * sum(runner_counts(cfg))


class RunnerSlots:
    """Builds one runner's ``UAVSlotVectorEnv`` (``make(num_envs)``) and gives its field streams
    seeds distinct across runners: RLlib resets runner w with ``seed + w``."""

    def __init__(self, options: dict[str, Any]) -> None:
        self.options = options

    def __call__(self, ctx) -> Any:
        from ewf_env.suite import SuiteFieldSampler

        from .config import TrainConfig
        from .envs import env_overrides, probe_target

        ctx = dict(ctx)
        num_envs = ctx.pop("num_envs", None)
        cfg = TrainConfig.from_dict(self.options)
        counts = runner_counts(cfg)
        if num_envs is not None and num_envs != sum(counts):
            raise ValueError(
                f"an env runner needs {sum(counts)} sub-envs (the UAVs of {counts}), RLlib asked {num_envs}"
            )
        fields = [SuiteFieldSampler(cfg.tier, "train", n_uavs=n, stop=cfg.val_start) for n in counts]
        return _RunnerSlotEnv(  # the env clips the Gaussian's samples (cheaper than RLlib's per-item connector)
            cfg.seed,
            fields,
            action_repeat=cfg.action_repeat,
            probe_target=probe_target(cfg),
            clip_actions=True,
            infos=False,  # nothing here reads them, and RLlib would copy every key per slot and step
            **env_overrides(cfg),
        )


class _RunnerSlotEnv(UAVSlotVectorEnv):
    """A runner's slot env: an int reset seed (RLlib's ``seed + w`` for runner w) seeds field v's
    stream from ``SeedSequence([seed, w, v])``, so that no two runners fly the same stream."""

    def __init__(self, base_seed: int, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.base_seed = int(base_seed)

    def reset(self, *, seed=None, options=None):
        if isinstance(seed, (int, np.integer)):
            w = int(seed) - self.base_seed
            firsts = {o: int(np.random.SeedSequence([self.base_seed, w, v]).generate_state(1)[0])
                      for v, o in enumerate(self.offsets[:-1])}  # fmt: skip
            seed = [firsts.get(j) for j in range(self.num_envs)]
        return super().reset(seed=seed, options=options)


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

    from .rllib_connectors import slot_actions, slot_observations

    return (
        PPOConfig()
        .environment(ENV_NAME, env_config=cfg.to_dict(), normalize_actions=False, clip_actions=False)
        .env_runners(
            num_env_runners=cfg.env_runners,
            num_envs_per_env_runner=sum(runner_counts(cfg)),
            num_cpus_per_env_runner=1,
            rollout_fragment_length=cfg.n_steps,
            create_env_on_local_worker=False,
            gym_env_vectorize_mode="vector_entry_point",
            # one array operation each side of the forward pass instead of RLlib's per-item
            # pipelines (rllib_connectors.py; they were a fifth of a runner's sample)
            env_to_module_connector=slot_observations,
            add_default_connectors_to_env_to_module_pipeline=False,
            module_to_env_connector=slot_actions,
            add_default_connectors_to_module_to_env_pipeline=False,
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
        # torch's intra-op threads in the env runners, as the SB3 path's (--torch-threads): a
        # runner's forward pass on ~20 rows is 5-10x slower with a thread per core fighting the
        # other runners for the cores (cProfile of a runner's sample)
        .python_environment(extra_python_environs_for_worker={"OMP_NUM_THREADS": str(cfg.torch_threads)})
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
    import torch

    torch.set_num_threads(cfg.torch_threads)  # the learner, in this process: as the SB3 path's
    with ray_session(ray, cfg.address, cfg.env_runners):
        register_env(ENV_NAME, RunnerSlots(cfg.to_dict()))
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
    write_text(out / "summary.json", json.dumps(summary, indent=2, default=float) + "\n")
    plot_progress(out)
    return summary


def plot_progress(out: Path) -> Path | None:
    """``learning_curve.png``: the mean episode return (one UAV's) against agent-steps."""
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
    ax.set_ylabel("episode return (one UAV)")
    ax.set_title(f"RLlib PPO: {out.name}")
    fig.tight_layout()
    path = out / "learning_curve.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def check_resume(cfg) -> None:
    """``--resume`` must name an RLlib checkpoint of a run with this run's observation layout
    (config.json's ``"observation"``), else ``ValueError`` naming the field; restoring one
    unpickles it, so it needs ``--trust-model`` (``UntrustedFileError`` otherwise)."""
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
    if not cfg.trust_model:
        raise refuse_untrusted(cfg.resume, "an RLlib checkpoint")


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
