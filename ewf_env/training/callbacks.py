"""train.py's SB3 callbacks, and ``make_callbacks``, which puts together the ones a run asks for.

- ``StopOnTime``: ends learning after ``--time-budget`` minutes of wall clock;
- ``CriticWarmup``: the first ``--critic-warmup`` PPO updates train the critic only;
- ``Checkpoints``: SB3's ``CheckpointCallback``, also writing the statistics as JSON;
- ``TimedEval``: ``EvalCallback`` that counts the wall time it spends;
- ``SaveBest``: on a new best validation reward, ``best/{model.zip, vecnormalize.*, config.json}``;
- ``ewf_env.training.diagnostics``' ``DiagnosticsCallback`` (always).
"""

from __future__ import annotations

import time
from pathlib import Path

from .optional import train_extra

with train_extra("ewf_env.training.callbacks"):
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

from .files import atomic_path, save_model, write_text
from .stats import PICKLE_NAME, save_vecnormalize


class StopOnTime(BaseCallback):
    """Ends learning once ``minutes`` of wall clock have passed (checked every step)."""

    def __init__(self, minutes: float) -> None:
        super().__init__()
        self.deadline = time.perf_counter() + 60.0 * minutes

    def _on_step(self) -> bool:
        return time.perf_counter() < self.deadline


class CriticWarmup(BaseCallback):
    """Freezes the actor (its MLP, action head and log std) for the first ``updates`` PPO
    updates, so the critic learns the value around the expert before the policy moves."""

    def __init__(self, updates: int) -> None:
        super().__init__()
        self.updates, self.seen = updates, 0

    def _actor_params(self):
        p = self.model.policy
        return list(p.mlp_extractor.policy_net.parameters()) + list(p.action_net.parameters()) + [p.log_std]

    def _set(self, trainable: bool) -> None:
        for prm in self._actor_params():
            prm.requires_grad_(trainable)

    def _on_training_start(self) -> None:
        self._set(False)

    def _on_rollout_end(self) -> None:  # runs before the update of this rollout
        self.seen += 1
        if self.seen > self.updates:
            self._set(True)

    def _on_step(self) -> bool:
        return True


class Checkpoints(CheckpointCallback):
    """``CheckpointCallback`` that writes ``PREFIX_vecnormalize_N_steps.json`` beside the pickle."""

    def _on_step(self) -> bool:  # SB3's, every file written atomically (training.files)
        if self.n_calls % self.save_freq == 0:
            save_model(self.model, self._checkpoint_path(extension="zip"))
            if self.save_replay_buffer and getattr(self.model, "replay_buffer", None) is not None:
                with atomic_path(self._checkpoint_path("replay_buffer_", extension="pkl")) as tmp:
                    self.model.save_replay_buffer(tmp)
            vn = self.model.get_vec_normalize_env()
            if self.save_vecnormalize and vn is not None:
                save_vecnormalize(vn, self._checkpoint_path("vecnormalize_", extension="pkl"))
        return True


class PhaseTimer(BaseCallback):
    """Wall time in rollouts (env steps and the policy's forward passes) and in updates (between a
    rollout's end and the next one's start), for train.py's summary: where the time goes."""

    def __init__(self) -> None:
        super().__init__()
        self.rollout_s = self.update_s = 0.0
        self._mark: float | None = None

    def _on_rollout_start(self) -> None:
        now = time.perf_counter()
        if self._mark is not None:
            self.update_s += now - self._mark
        self._mark = now

    def _on_rollout_end(self) -> None:
        now = time.perf_counter()
        self.rollout_s += now - self._mark
        self._mark = now

    def _on_step(self) -> bool:
        return True

    def _on_training_end(self) -> None:
        if self._mark is not None:  # the last update
            self.update_s += time.perf_counter() - self._mark
            self._mark = None


class TimedEval(EvalCallback):
    """EvalCallback that also counts the wall time spent evaluating (for the throughput)."""

    seconds = 0.0

    def _on_step(self) -> bool:
        t0 = time.perf_counter()
        try:
            return super()._on_step()
        finally:
            self.seconds += time.perf_counter() - t0


class SaveBest(BaseCallback):
    """On a new best validation reward: ``folder/{model.zip, vecnormalize.pkl, vecnormalize.json,
    config.json}`` (config.json a copy of the run's ``config_file``)."""

    def __init__(self, folder: Path, config_file: Path) -> None:
        super().__init__()
        self.folder, self.config_file = Path(folder), Path(config_file)

    def _on_step(self) -> bool:
        self.folder.mkdir(parents=True, exist_ok=True)
        save_model(self.model, self.folder / "model.zip")
        save_vecnormalize(self.model.get_vec_normalize_env(), self.folder / PICKLE_NAME)
        write_text(self.folder / "config.json", self.config_file.read_text(encoding="utf-8"))
        return True


def make_callbacks(cfg, train_num_envs: int, eval_env, config_file: Path, eval_dir: str = "eval"):
    """(callbacks, the ``TimedEval`` or None) for the ``TrainConfig`` ``cfg``; frequencies in
    agent-steps become calls of the vec env (``// train_num_envs``); ``config_file`` (the run's
    config.json) is copied to ``best/``."""
    from .diagnostics import make_callback

    out = Path(cfg.out)
    callbacks = [make_callback(), PhaseTimer()]
    if cfg.time_budget is not None:
        callbacks.append(StopOnTime(cfg.time_budget))
    if cfg.critic_warmup > 0 and cfg.algo == "ppo":
        callbacks.append(CriticWarmup(cfg.critic_warmup))
    if cfg.checkpoint_freq > 0:
        callbacks.append(
            Checkpoints(
                max(cfg.checkpoint_freq // train_num_envs, 1),
                str(out / "checkpoints"),
                name_prefix=cfg.algo,
                save_vecnormalize=True,
                save_replay_buffer=cfg.algo == "sac",
            )
        )
    evaluator = None
    if cfg.eval_freq > 0:
        evaluator = TimedEval(
            eval_env,
            callback_on_new_best=SaveBest(out / "best", config_file),
            n_eval_episodes=eval_env.num_envs,
            eval_freq=max(cfg.eval_freq // train_num_envs, 1),
            log_path=str(out / eval_dir),
            deterministic=True,
            verbose=cfg.verbose,
        )
        callbacks.append(evaluator)
    return callbacks, evaluator
