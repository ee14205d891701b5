"""train.py's model: PPO / SAC with a residual-friendly initialisation, and checkpoint resolution.

``cfg`` is a ``TrainConfig``. Needs torch and Stable-Baselines3 (imported on use, with the
install hint of ``ewf_env.training.optional`` when missing).
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any, NamedTuple

from . import policy_file
from .files import refuse_untrusted
from .optional import train_extra
from .stats import PICKLE_NAME, safe_path


def algo_kwargs(cfg) -> dict[str, Any]:
    """The algorithm's keyword arguments (config.json records them under ``resolved.algo_kwargs``)."""
    with train_extra("train.py"):
        import torch

    common = dict(learning_rate=cfg.learning_rate, gamma=cfg.gamma, batch_size=cfg.batch_size)
    if cfg.algo == "ppo":
        # ortho_init (SB3's default) gives the action head gain 0.01: the first residuals are ~0
        policy = dict(
            net_arch=dict(pi=cfg.net_arch, vf=cfg.net_arch),
            activation_fn=torch.nn.Tanh,
            log_std_init=cfg.log_std_init,
            ortho_init=True,
        )
        return dict(
            common,
            n_steps=cfg.n_steps,
            n_epochs=cfg.n_epochs,
            gae_lambda=cfg.gae_lambda,
            clip_range=cfg.clip_range,
            ent_coef=cfg.ent_coef,
            vf_coef=cfg.vf_coef,
            max_grad_norm=cfg.max_grad_norm,
            target_kl=cfg.target_kl,
            use_sde=cfg.use_sde,
            sde_sample_freq=cfg.sde_sample_freq,
            policy_kwargs=policy,
        )
    policy = dict(net_arch=cfg.net_arch, activation_fn=torch.nn.ReLU)
    return dict(
        common,
        buffer_size=cfg.buffer_size,
        learning_starts=cfg.learning_starts,
        tau=cfg.tau,
        ent_coef=f"auto_{cfg.sac_ent_coef_init:g}",
        train_freq=cfg.train_freq,
        gradient_steps=cfg.gradient_steps,
        policy_kwargs=policy,
    )


def algo_class(name: str):
    with train_extra("train.py"):
        from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[name]


def new_model(cfg, venv):
    """A fresh model on ``venv``; SAC starts exactly at the expert (mean residual 0)."""
    model = algo_class(cfg.algo)(
        "MlpPolicy",
        venv,
        tensorboard_log=str(Path(cfg.out) / "tb"),
        seed=cfg.seed,
        device=cfg.device,
        verbose=cfg.verbose,
        **algo_kwargs(cfg),
    )
    if cfg.algo == "sac":
        import torch

        with torch.no_grad():  # start exactly at the expert (mean residual 0) with a small spread
            model.actor.mu.weight.zero_()
            model.actor.mu.bias.zero_()
            model.actor.log_std.weight.zero_()
            model.actor.log_std.bias.fill_(cfg.log_std_init)
    return model


class ResumeFiles(NamedTuple):
    model: Path  # the model's stem X: X.json + X.safetensors, or (trusted only) X.zip
    stats: Path  # its VecNormalize statistics: the .json, or the .pkl where no .json was written
    buffer: Path | None  # the SAC replay buffer .pkl, if there is one
    timesteps: int  # the agent-steps the model was trained for


def _checkpoint_files(model: Path) -> tuple[Path, Path]:
    """(statistics, replay buffer) of a model's stem: beside a checkpoint ``PREFIX_N_steps``,
    ``PREFIX_vecnormalize_N_steps.pkl``; beside any other model, ``vecnormalize.pkl``."""
    m = re.fullmatch(r"(.*)_(\d+)_steps", model.name)
    if m is None:
        return model.parent / PICKLE_NAME, model.parent / "replay_buffer.pkl"
    prefix, steps = m.groups()
    return (
        model.parent / f"{prefix}_vecnormalize_{steps}_steps.pkl",
        model.parent / f"{prefix}_replay_buffer_{steps}_steps.pkl",
    )


def saved_timesteps(model: Path, trust: bool = False) -> int:
    """``num_timesteps`` of a model's stem: from ``X.json``, or from a trusted ``X.zip``."""
    if policy_file.exists(model):
        try:
            return int(json.loads(model.with_suffix(".json").read_text(encoding="utf-8"))["num_timesteps"])
        except (ValueError, KeyError, TypeError, UnicodeDecodeError) as exc:
            raise ValueError(f"{model.with_suffix('.json')}: no num_timesteps ({exc})") from None
    if not trust:
        raise refuse_untrusted(model.with_suffix(".zip"), "an SB3 model .zip")
    with train_extra("train.py"):
        from stable_baselines3.common.save_util import load_from_zip_file

    try:
        data, _, _ = load_from_zip_file(str(model.with_suffix(".zip")), load_data=True, device="cpu")
        return int(data["num_timesteps"])
    except Exception as exc:  # a corrupt zip raises anything (BadZipFile, KeyError, JSON, pickle errors)
        raise ValueError(
            f"{model.with_suffix('.zip')}: not a readable SB3 model ({type(exc).__name__}: {exc})"
        ) from None


def resume_files(path: Path, trust: bool = False) -> ResumeFiles:
    """What ``--resume path`` continues from. A folder: the latest (most agent-steps) of its
    ``model``, ``checkpoints/*_steps`` and ``last/N/model`` (the state after every update), so
    that a run killed with SIGKILL resumes from its last update. Otherwise one model (``X``,
    ``X.json`` or ``X.zip``; a checkpoint's statistics are beside it). Without ``trust`` only the
    safe files are read."""
    path = Path(path)
    if path.is_dir():
        candidates = [
            path / "model",
            *(p.with_suffix("") for p in (path / "checkpoints").glob("*_steps.*")),
            *(p / "model" for p in (path / "last").glob("*")),  # training.callbacks.LastState
        ]
        found = [m for m in candidates if policy_file.exists(m) or (trust and m.with_suffix(".zip").is_file())]
        if not found and not trust and (path / "model.zip").is_file():
            raise refuse_untrusted(path / "model.zip", "an SB3 model .zip")
        if not found:
            raise FileNotFoundError(
                f"--resume: no model in {path} (model.json + model.safetensors, or checkpoints/*_steps.json"
                + ("; or an SB3 .zip with --trust-model)" if not trust else ")")
            )
        model = max(sorted(set(found)), key=lambda m: saved_timesteps(m, trust))
    else:
        model = policy_file.stem(path)
        if not (policy_file.exists(model) or model.with_suffix(".zip").is_file()):
            raise FileNotFoundError(f"--resume: no model {model}.json + .safetensors (or {model.name}.zip)")
        if not (policy_file.exists(model) or trust):
            raise refuse_untrusted(model.with_suffix(".zip"), "an SB3 model .zip")
    stats, buffer = _checkpoint_files(model)
    if safe_path(stats).exists():
        stats = safe_path(stats)
    elif not stats.exists():
        raise FileNotFoundError(f"--resume: {safe_path(stats)} (or {stats.name}) does not exist")
    return ResumeFiles(model, stats, buffer if buffer.exists() else None, saved_timesteps(model, trust))
