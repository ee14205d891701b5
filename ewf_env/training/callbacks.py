"""train.py's SB3 callbacks, and ``make_callbacks``, which puts together the ones a run asks for.

- ``StopOnTime``: ends learning after ``--time-budget`` minutes of wall clock;
- ``StopOnSignal``: ends learning at the next step after SIGINT or SIGTERM, so the run is saved;
- ``LastState``: the run's state after every update in ``RUN/last/N/`` (what a SIGKILL leaves);
- ``CriticWarmup``: the first ``--critic-warmup`` PPO updates train the critic only;
- ``TeacherTerm``: PPO with a behaviour-cloning term toward the teacher (``--teacher-bc``);
- ``Checkpoints``: SB3's ``CheckpointCallback``, also writing the statistics as JSON;
- ``TimedEval``: ``EvalCallback`` that counts the wall time it spends;
- ``SaveBest``: on a new best validation reward, ``best/{model.zip, vecnormalize.*, config.json}``;
- ``ewf_env.training.diagnostics``' ``DiagnosticsCallback`` (always).
"""

from __future__ import annotations

import json
import shutil
import signal
import sys
import threading
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from .optional import train_extra

with train_extra("ewf_env.training.callbacks"):
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

from .files import atomic_path, write_text
from .policy_file import save_model, save_policy
from .stats import PICKLE_NAME, SAFE_NAME, NormalizationStats, save_vecnormalize, write_json


class StopOnTime(BaseCallback):
    """Ends learning once ``minutes`` of wall clock have passed (checked every step)."""

    def __init__(self, minutes: float) -> None:
        super().__init__()
        self.deadline = time.perf_counter() + 60.0 * minutes

    def _on_step(self) -> bool:
        return time.perf_counter() < self.deadline


class StopOnSignal(BaseCallback):
    """SIGINT (Ctrl-C) or SIGTERM ends learning at the next step, and train.py then saves the
    model, statistics and summary as at a normal end (``summary.json``'s ``"stopped_by"``). A
    second signal interrupts at once. The handlers are set in the main thread only, for the
    time of ``learn``."""

    def __init__(self) -> None:
        super().__init__()
        self.stopped_by: str | None = None
        self._previous: dict[int, Any] = {}

    def _handle(self, signum: int, frame: Any) -> None:
        if self.stopped_by is not None:
            self._restore()
            raise KeyboardInterrupt
        self.stopped_by = signal.Signals(signum).name
        print(f"{self.stopped_by}: saving the run after this step (again to stop at once)", file=sys.stderr, flush=True)

    def _on_training_start(self) -> None:
        if threading.current_thread() is threading.main_thread():
            self._previous = {s: signal.signal(s, self._handle) for s in (signal.SIGINT, signal.SIGTERM)}

    def _restore(self) -> None:
        for s, handler in self._previous.items():
            signal.signal(s, handler)
        self._previous = {}

    def _on_step(self) -> bool:
        return self.stopped_by is None

    def _on_training_end(self) -> None:
        self._restore()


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


class TeacherTerm(BaseCallback):
    """PPO with a behaviour-cloning term toward the teacher that decays (``--teacher-bc C``;
    after DAPG, Rajeswaran et al. 2018, with the teacher's labels on the learner's own states as
    in DAgger instead of a fixed set of demonstrations).

    Every state of a rollout is labelled with the teacher's residual as it is flown
    (``imitation.teacher_residual`` on the batch's core, before each decision). Before every
    optimiser step of the update that follows, the gradient of ``C * decay**k * w * |mean(obs) -
    label|^2`` on a random minibatch of the rollout (k: the updates so far; w: ``active_weight``
    where the teacher corrects, else 1, normalised to mean 1) is added to PPO's, after PPO's own
    gradient clipping. Nothing is added while the actor is frozen (``CriticWarmup``).
    """

    def __init__(self, teacher: str, coef: float, decay: float, active_weight: float = 1.0, batch: int = 1024):
        super().__init__()
        self.teacher, self.coef, self.decay, self.active_weight, self.batch = teacher, coef, decay, active_weight, batch
        self.updates, self.losses, self.x = 0, [], None
        self.history: list[float] = []  # the mean term of each update
        self.history_coef: list[float] = []  # its weight

    def _on_training_start(self) -> None:
        import torch

        from .imitation import batch_env

        self.inner, self.torch = batch_env(self.training_env), torch
        self.labels = np.zeros((self.model.n_steps, self.training_env.num_envs, 2), dtype=np.float32)
        self.gen = torch.Generator().manual_seed(int(self.model.seed or 0) + 7)
        self.model.policy.optimizer.register_step_pre_hook(self._pre_step)

    def _label(self) -> None:
        from .imitation import teacher_residual

        if self.pos < self.labels.shape[0]:  # the state of the buffer's next entry
            self.labels[self.pos] = self.inner.per_slot(partial(teacher_residual, teacher=self.teacher))

    def _on_rollout_start(self) -> None:
        self.pos = 0
        self._label()

    def _on_step(self) -> bool:
        self.pos += 1
        self._label()
        return True

    def _on_rollout_end(self) -> None:
        from .imitation import active_weights

        torch = self.torch
        obs = self.model.rollout_buffer.observations  # (n_steps, envs, size), step-major as the labels
        self.x = torch.as_tensor(obs.reshape(-1, obs.shape[-1]), dtype=torch.float32)
        self.y = torch.as_tensor(self.labels.reshape(-1, 2))
        self.w = active_weights(self.y, self.active_weight)
        self.scale = self.coef * self.decay**self.updates
        self.history_coef.append(self.scale)
        self.updates += 1
        if self.losses:
            self.history.append(float(np.mean(self.losses)))
            self.logger.record("train/teacher_bc_loss", self.history[-1])
        self.logger.record("train/teacher_bc_coef", self.scale)
        self.losses = []

    def _pre_step(self, optimizer, args, kwargs) -> None:
        from .imitation import actor_mean

        policy = self.model.policy
        if self.x is None or self.scale <= 0.0 or not policy.log_std.requires_grad:
            return
        idx = self.torch.randint(0, self.x.shape[0], (self.batch,), generator=self.gen)
        loss = (self.w[idx] * (actor_mean(policy, self.x[idx]) - self.y[idx]) ** 2).mean()
        (self.scale * loss).backward()
        self.losses.append(float(loss.detach()))


class Checkpoints(CheckpointCallback):
    """``CheckpointCallback`` that also writes the safe files: ``PREFIX_N_steps.json`` +
    ``.safetensors`` beside the zip, ``PREFIX_vecnormalize_N_steps.json`` beside the pickle."""

    def __init__(self, *args: Any, observation: dict | None = None, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.observation = observation

    def _on_step(self) -> bool:  # SB3's, every file written atomically (training.files)
        if self.n_calls % self.save_freq == 0:
            save_model(self.model, self._checkpoint_path(extension="zip"), self.observation)
            if self.save_replay_buffer and getattr(self.model, "replay_buffer", None) is not None:
                with atomic_path(self._checkpoint_path("replay_buffer_", extension="pkl")) as tmp:
                    self.model.save_replay_buffer(tmp)
            vn = self.model.get_vec_normalize_env()
            if self.save_vecnormalize and vn is not None:
                save_vecnormalize(vn, self._checkpoint_path("vecnormalize_", extension="pkl"))
        return True


class LastState(BaseCallback):
    """After every update, the run's state in ``RUN/last/N/`` (N its agent-steps): model.json +
    model.safetensors and vecnormalize.json, the safe files only, ``model.json`` written last so
    that a folder without it is an unfinished one. Older folders are removed once a newer is
    whole. A run killed with SIGKILL then loses the rollout in flight, and ``--resume RUN`` takes
    the latest whole state (``algo.resume_files``)."""

    def __init__(self, folder: Path, observation: dict | None = None) -> None:
        super().__init__()
        self.folder, self.observation = Path(folder), observation
        self._saved = 0

    def _on_rollout_start(self) -> None:  # the state after the update that ended the last rollout
        steps = self.model.num_timesteps
        if steps == self._saved or steps == 0:
            return
        here = self.folder / str(steps)
        here.mkdir(parents=True, exist_ok=True)
        write_json(NormalizationStats.from_vecnormalize(self.model.get_vec_normalize_env()), here / SAFE_NAME)
        save_policy(self.model, here / "model", self.observation)  # .safetensors, then .json: the commit
        for old in self.folder.iterdir():
            if old != here and old.name.isdigit():
                shutil.rmtree(old, ignore_errors=True)
        self._saved = steps

    def _on_step(self) -> bool:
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
    """On a new best validation reward: ``folder/{model.json, model.safetensors, model.zip,
    vecnormalize.json, vecnormalize.pkl, config.json}`` (config.json a copy of the run's ``config_file``)."""

    def __init__(self, folder: Path, config_file: Path) -> None:
        super().__init__()
        self.folder, self.config_file = Path(folder), Path(config_file)

    def _on_step(self) -> bool:
        self.folder.mkdir(parents=True, exist_ok=True)
        observation = json.loads(self.config_file.read_text(encoding="utf-8")).get("observation")
        save_model(self.model, self.folder / "model.zip", observation)
        save_vecnormalize(self.model.get_vec_normalize_env(), self.folder / PICKLE_NAME)
        write_text(self.folder / "config.json", self.config_file.read_text(encoding="utf-8"))
        return True


def make_callbacks(cfg, train_num_envs: int, eval_env, config_file: Path, eval_dir: str = "eval"):
    """(callbacks, the ``TimedEval`` or None) for the ``TrainConfig`` ``cfg``; frequencies in
    agent-steps become calls of the vec env (``// train_num_envs``); ``config_file`` (the run's
    config.json) is copied to ``best/``."""
    from .diagnostics import make_callback
    from .envs import observation_config

    out = Path(cfg.out)
    callbacks = [make_callback(), PhaseTimer(), StopOnSignal(), LastState(out / "last", observation_config(cfg))]
    if cfg.time_budget is not None:
        callbacks.append(StopOnTime(cfg.time_budget))
    if cfg.critic_warmup > 0 and cfg.algo == "ppo":
        callbacks.append(CriticWarmup(cfg.critic_warmup))
    if getattr(cfg, "teacher_bc", 0.0) > 0 and cfg.algo == "ppo":
        callbacks.append(TeacherTerm(cfg.teacher, cfg.teacher_bc, cfg.teacher_bc_decay, cfg.teacher_active_weight))
    if cfg.checkpoint_freq > 0:
        callbacks.append(
            Checkpoints(
                max(cfg.checkpoint_freq // train_num_envs, 1),
                str(out / "checkpoints"),
                name_prefix=cfg.algo,
                save_vecnormalize=True,
                save_replay_buffer=cfg.algo == "sac",
                observation=observation_config(cfg),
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
