"""A scripted teacher's residual fitted into PPO's actor before PPO learns (``train.py --teacher``).

Five attempts of PPO from the zero residual did not beat the expert on ``open`` (docs/training.md):
the expert's failures are near misses decided within a second, rare per decision, and the policy
gradient of a Gaussian residual does not find the correction in 3-6 M decisions. A scripted
correction that does beat the expert exists (``ewf_env.guidance.safety_filter``, the ``filter``
baseline), so the actor starts from it: the teacher flies the training fields through the same
VecEnv, VecNormalize and action repeat PPO will use; the actor's mean is fitted to the teacher's
residual (mean squared error, Adam) on the observations normalised with the final statistics; its
log std is set to ``teacher_log_std``; PPO then learns on from there (with ``--critic-warmup``
the critic first learns the teacher's values with the actor frozen).

**DAgger** (``--teacher-dagger K``; Ross, Gordon and Bagnell 2011): a fit on the teacher's own
flights only ever saw the states the teacher reaches, and an actor that errs a little in an
encounter meets states it was never shown. After the first fit, K more rounds: the fitted actor
(its deterministic mean) flies ``teacher_decisions`` more decisions, the teacher labels every state
the actor visits with the action it would take there, and the actor is fitted again on all the
labelled states so far (``teacher_epochs`` passes). The learner flies alone (DAgger's beta = 0
after the first round).

The ``filter`` teacher's residual is the filter's heading rotation on the env's own expert command
divided by the residual's heading scale; its speed residual is 0. The ``cbf`` teacher's is the
barrier filter's heading and speed change (``guidance.barrier``, the ``cbf`` baseline's
constants) over the two scales; the env's gate, if any, applies to it as to any residual.
With ``residual_gate="threat"`` the env flies the filter's rotation times the gate 1 - E_uav, as
the scripted filter was validated (a residual flown at action repeat 5 with the gate: 126 of 150
validation fields against the expert's 110, docs/training.md, sixth attempt); in open air
(E_uav = 1) it flies nothing, so the fit's small errors there cannot spoil the formation's
recovery.
"""

from __future__ import annotations

import math
import time
from functools import partial
from typing import Any

import numpy as np

from ..core.actions import residual_actions
from ..guidance.barrier import BARRIERS, barrier_command, named_barrier, tight_barrier_command
from ..guidance.safety_filter import FilterParams, filter_heading

TEACHERS = ("filter", *BARRIERS)


def teacher_residual(core, params: FilterParams | None = None, teacher: str = "filter") -> np.ndarray:
    """(E * N, 2) residual actions of ``teacher`` for every row of a ``FieldBatch``: ``filter``
    (the closest-approach heading rotation; speed residual 0) or ``cbf`` (the barrier filter's
    heading and speed change, ``guidance.barrier`` with the ``cbf`` baseline's constants) or
    ``cbf_tight`` (the same filter on the law with half its look-ahead, ``tight_barrier_command``)
    or ``cbf_gate`` (``cbf_tight`` with the barrier constants that keep the narrowest gate open)."""
    sc, p, expert = core.sc, core.perception, core.expert
    act = np.zeros((p.heading.shape[0], 2), dtype=np.float32)
    if teacher in BARRIERS:
        bp = named_barrier(teacher, sc)
        if teacher == "cbf":
            heading, speed = barrier_command(p, expert.heading, expert.speed, bp)
        else:
            heading, speed = tight_barrier_command(p, core.guidance, bp, expert.heading, expert.speed)
        return residual_actions(
            heading, speed, expert.heading, expert.speed, sc.residual_heading_scale, sc.residual_speed_scale
        )
    if params is None:
        params = FilterParams(max_turn=sc.residual_heading_scale, d_sense=sc.d_sense_uav)
    if sc.residual_heading_scale <= 0.0:
        return act
    turn = filter_heading(p, expert.heading, expert.speed, params)
    act[:, 0] = np.clip(turn / sc.residual_heading_scale, -1.0, 1.0)
    return act


def teacher_act(env, teacher: str, repeat: int = 1):
    """A policy (observations -> actions) flying ``teacher``'s residual on a residual-mode
    ``EWFFormationEnv``, each decision held ``repeat`` steps of the field's clock (a new one also
    when the live UAVs change), as a learned residual with that action repeat is flown."""
    held: dict[str, np.ndarray] = {}
    index = {a: i for i, a in enumerate(env.possible_agents)}

    def act(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        if env.field.t % repeat == 0 or not set(obs) <= set(held):
            rows = teacher_residual(env.core, teacher=teacher)  # (N, 2), UAV i at row i
            held.update({a: rows[i] for a, i in index.items()})
        return {a: held[a] for a in obs}

    return act


def actor_mean(policy, x):
    """The action mean of an SB3 ``ActorCriticPolicy`` on normalised observations ``x`` (a tensor)."""
    return policy.action_net(policy.mlp_extractor.forward_actor(policy.extract_features(x)))


def active_weights(y, active_weight: float):
    """(B, 1) weights of targets ``y`` (B, 2): ``active_weight`` where the teacher corrects (a target
    not 0), 1 elsewhere, normalised to mean 1 so that a loss keeps its scale whatever the weight."""
    w = 1.0 + (active_weight - 1.0) * (y != 0).any(dim=1).float()
    return (w / w.mean()).unsqueeze(1)


def batch_env(venv):
    inner = venv.unwrapped
    if not hasattr(inner, "per_slot"):
        raise ValueError("--teacher needs the batched training VecEnv (--stepping batch, --subproc 1)")
    return inner


def collect(venv, decisions: int, model=None, teacher: str = "filter") -> tuple[np.ndarray, np.ndarray]:
    """Fly ``venv`` (VecNormalize on a ``BatchAgentVecEnv``) for about ``decisions`` decisions and
    label every state with the teacher's action; the teacher flies, or with ``model`` the model's
    deterministic action (DAgger). Returns the raw observations and the teacher's actions."""
    inner = batch_env(venv)
    flown = venv.reset()
    obs, act = [], []
    steps = max(1, -(-decisions // venv.num_envs))
    for _ in range(steps):
        a = inner.per_slot(partial(teacher_residual, teacher=teacher))
        obs.append(venv.get_original_obs().copy())
        act.append(a)
        if model is not None:
            a, _ = model.predict(flown, deterministic=True)
        flown, *_ = venv.step(a)
    return np.concatenate(obs), np.concatenate(act)


def cosine_step_size(lr: float, lr_end: float, done: float) -> float:
    """The step size a share ``done`` (0 to 1) of the way along a cosine from ``lr`` to ``lr_end``."""
    return lr_end + 0.5 * (lr - lr_end) * (1.0 + math.cos(math.pi * done))


def fit_actor(
    model,
    obs: np.ndarray,
    target: np.ndarray,
    epochs: int,
    log_std: float,
    seed: int,
    active_weight: float = 1.0,
    lr: float = 1e-3,
    lr_end: float | None = None,
) -> dict[str, Any]:
    """Fit ``model.policy``'s action mean to ``target`` on ``obs`` (already normalised); a decision
    where the teacher corrects (a target not 0) weighs ``active_weight`` in the squared error, the
    others 1: the corrections are rare (7 % of the cbf teacher's decisions on ``open``) and decide
    the encounters. With ``lr_end`` the step size falls from ``lr`` to it along a cosine over the
    ``epochs`` passes: at a constant 1e-3 the loss still fell at every pass of every round of the
    cbf fits (docs/training.md, issue 23, fifth look)."""
    import torch

    policy = model.policy
    params = list(policy.mlp_extractor.policy_net.parameters()) + list(policy.action_net.parameters())
    opt = torch.optim.Adam(params, lr=lr)
    x = torch.as_tensor(obs, dtype=torch.float32)
    y = torch.as_tensor(target, dtype=torch.float32)
    active = (y != 0).any(dim=1)
    w = active_weights(y, active_weight)
    gen = torch.Generator().manual_seed(seed)
    batch, losses = 1024, []
    per_epoch = -(-x.shape[0] // batch)
    policy.set_training_mode(True)
    for epoch in range(epochs):
        order = torch.randperm(x.shape[0], generator=gen)
        total = 0.0
        for j, s in enumerate(range(0, x.shape[0], batch)):
            if lr_end is not None:
                opt.param_groups[0]["lr"] = cosine_step_size(lr, lr_end, (epoch * per_epoch + j) / (epochs * per_epoch))
            idx = order[s : s + batch]
            mean = actor_mean(policy, x[idx])
            if active_weight == 1.0:  # as the shipped models were fitted, bit for bit
                loss = torch.nn.functional.mse_loss(mean, y[idx])
            else:
                loss = (w[idx] * (mean - y[idx]) ** 2).mean()
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * idx.numel()
        losses.append(total / x.shape[0])
    policy.set_training_mode(False)
    with torch.no_grad():
        policy.log_std.fill_(log_std)
        mean = actor_mean(policy, x)
        active = active.numpy()
        err = (mean.clamp(-1, 1) - y).abs().numpy()
    return {
        "teacher_loss_per_epoch": losses,
        "teacher_active_fraction": float(active.mean()),
        "teacher_abs_error_active": float(err[active].mean()) if active.any() else 0.0,
        "teacher_abs_error_idle": float(err[~active].mean()) if (~active).any() else 0.0,
    }


def pretrain(model, venv, cfg) -> dict[str, Any]:
    """``collect`` then ``fit_actor``, then ``cfg.teacher_dagger`` DAgger rounds; returns what
    summary.json records (sizes, losses, seconds; per round in ``teacher_rounds``)."""
    if cfg.teacher not in TEACHERS:
        raise ValueError(f"--teacher must be one of {TEACHERS}, got {cfg.teacher!r}")
    raws, targets, rounds = [], [], []
    for k in range(1 + cfg.teacher_dagger):
        t0 = time.perf_counter()
        raw, target = collect(venv, cfg.teacher_decisions, model if k > 0 else None, cfg.teacher)
        raws.append(raw)
        targets.append(target)
        t1 = time.perf_counter()
        all_raw, all_target = np.concatenate(raws), np.concatenate(targets)
        x = venv.normalize_obs(all_raw)  # the statistics as they stand now, as PPO will see them
        out = fit_actor(
            model,
            x,
            all_target,
            cfg.teacher_epochs,
            cfg.teacher_log_std,
            cfg.seed + k,
            cfg.teacher_active_weight,
            cfg.teacher_lr,
            cfg.teacher_lr_end,
        )
        flown_by = "teacher" if k == 0 else "actor"
        rounds.append({"flown_by": flown_by, "collect_s": t1 - t0, "fit_s": time.perf_counter() - t1, **out})
    venv.reset()  # PPO starts on fresh fields
    return {
        "teacher": cfg.teacher,
        "teacher_samples": int(all_raw.shape[0]),
        "teacher_collect_s": sum(r["collect_s"] for r in rounds),
        "teacher_fit_s": sum(r["fit_s"] for r in rounds),
        "teacher_rounds": rounds,
        **out,
    }
