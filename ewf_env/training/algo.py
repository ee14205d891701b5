"""train.py's model: PPO / SAC with a residual-friendly initialisation, and checkpoint resolution.

``cfg`` is a ``TrainConfig``. Needs torch and Stable-Baselines3 (imported on use, with the
install hint of ``ewf_env.training.optional`` when missing).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, NamedTuple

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
    model: Path  # the .zip
    stats: Path  # its VecNormalize statistics: the .json, or the .pkl where no .json was written
    buffer: Path | None  # the SAC replay buffer .pkl, if there is one


def resume_files(path: Path) -> ResumeFiles:
    """The model, statistics and replay buffer of a checkpoint ``PREFIX_N_steps.zip`` (beside it
    ``PREFIX_vecnormalize_N_steps.json``/``.pkl``), of another ``.zip`` (``vecnormalize.*`` in its
    folder) or of a folder (``model.zip``, ``vecnormalize.*``)."""
    path = Path(path)
    if path.is_dir():
        model, stats, buffer = path / "model.zip", path / PICKLE_NAME, path / "replay_buffer.pkl"
    else:
        m = re.fullmatch(r"(.*)_(\d+)_steps\.zip", path.name)
        if m is None:
            model, stats, buffer = path, path.parent / PICKLE_NAME, path.parent / "replay_buffer.pkl"
        else:
            prefix, steps = m.groups()
            model = path
            stats = path.parent / f"{prefix}_vecnormalize_{steps}_steps.pkl"
            buffer = path.parent / f"{prefix}_replay_buffer_{steps}_steps.pkl"
    if safe_path(stats).exists():
        stats = safe_path(stats)
    if not model.exists():
        raise FileNotFoundError(f"--resume: {model} does not exist")
    if not stats.exists():
        raise FileNotFoundError(f"--resume: {safe_path(stats)} (or {stats.name}) does not exist")
    return ResumeFiles(model, stats, buffer if buffer.exists() else None)


def saved_timesteps(model_zip: Path) -> int:
    """``num_timesteps`` stored in an SB3 model .zip (a trusted file: it holds pickled data)."""
    with train_extra("train.py"):
        from stable_baselines3.common.save_util import load_from_zip_file

    try:
        data, _, _ = load_from_zip_file(str(model_zip), load_data=True, device="cpu")
        return int(data["num_timesteps"])
    except Exception as exc:  # a corrupt zip raises anything (BadZipFile, KeyError, JSON, pickle errors)
        raise ValueError(f"{model_zip}: not a readable SB3 model ({type(exc).__name__}: {exc})") from None
