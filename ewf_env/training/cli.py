"""train.py: train a residual policy on top of the EWF expert with Stable-Baselines3 (PPO, or SAC).

The same program as ``python train.py`` in a checkout, ``ewf-train`` and
``python -m ewf_env.training`` where ewf-env is installed (a wheel has no train.py).

Every UAV is one sub-environment of an SB3 VecEnv (``ewf_env.training.AgentVecEnv``) and all UAVs share
one policy. The policy outputs a residual in [-1, 1]^2 that the env adds to the expert's command
(heading + a_h * scale * pi/4, speed + a_v * scale * 2 m/s); a zero residual is the expert.

    python train.py --tier hard --n-uavs 10 --envs 4 --subproc 2 --timesteps 2000000 --out runs/hard
    python train.py --config runs/hard/config.json --out runs/hard_again      # the same run again
    python train.py --resume runs/hard                   # after Ctrl-C, a kill or a crash: finish the run
    python train.py --resume runs/hard --timesteps 4000000                    # train on, to 4 M in all
    tensorboard --logdir runs/hard/tb

Ctrl-C or SIGTERM stops at the next step and saves the run as at a normal end (a second one stops
at once); ``--resume RUN`` reads the run's own config.json and continues from the latest of its
model and checkpoints.

Flying the result (model.json + model.safetensors + vecnormalize.json + config.json of a run folder;
none of them runs code when read):

    from baselines.learned import ResidualModelPolicy
    env = EWFFormationEnv(suite_scenario("hard", 100_000))        # a default residual-mode env
    policy = ResidualModelPolicy(env, "runs/hard")                # rescales to the trained scales
    trajectory = ewf_env.analysis.rollout.run_episode(env, policy.act, seed=0)

Fields: training draws a new suite field of ``--tier`` at every episode from the train split's
seeds below ``--val-start``; evaluation (EvalCallback) flies ``--eval-episodes`` fixed fields from
the train split's seeds at and above ``--val-start`` (a validation window disjoint from training).
The test split is never used here. Every field has exactly one of the ``--n-uavs`` counts (SB3
needs a fixed number of sub-environments, see ewf_env/training/vec_env.py). ``--tier
open,medium,hard`` trains one model on several tiers: each field flies one of the tiers that draw
its count, in turn (``envs.slot_plan``), validation takes the tiers in turn, and every tier flies
the first tier's observation size.

Outputs in --out: model.json + model.safetensors + vecnormalize.json (what
``baselines.learned.ResidualModelPolicy`` loads, ``ewf_env.training.policy_file``; the same model and
statistics as SB3's model.zip and vecnormalize.pkl, which are written too for SB3's loaders, and are
read back here only with ``--trust-model``: unpickling runs code), config.json (the
exact resolved configuration; ``--config`` accepts it), best/ (the best model on the validation
fields, same layout), checkpoints/, eval/evaluations.npz, train.monitor.csv (per-UAV episodes),
log/progress.csv and diagnostics.png (ewf_env.training.diagnostics), tb/ (TensorBoard),
learning_curve.png, summary.json.

Configuration precedence: built-in defaults < ``--config FILE`` (JSON, keys are the option names
below with dashes as underscores) < options given on the command line.
"""

from __future__ import annotations

import json
import platform
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from . import config as train_config
from . import policy_file
from .algo import algo_class, algo_kwargs, new_model, resume_files
from .config import TrainConfig
from .envs import (
    env_overrides,
    failed_seeds,
    make_eval_venv,
    make_train_venv,
    observation_config,
    tiers,
    validation_fields,
)
from .files import read_json, write_text
from .optional import require_train
from .runlog import plot_learning_curve
from .stats import PICKLE_NAME, SAFE_NAME, load_vecnormalize, save_vecnormalize

__all__ = ["TrainConfig", "env_overrides", "main", "parse_args", "resolved_config"]


# ------------------------------------------------------------------------------------------------
# 1. Command line: one TrainConfig (ewf_env/training/config.py: every option, its help and checks)
# ------------------------------------------------------------------------------------------------
def parse_args(argv: list[str] | None = None) -> TrainConfig:
    """Defaults < ``--config FILE`` < ``argv``, as a checked ``TrainConfig``."""
    return train_config.parse_args(argv, __doc__)


# ------------------------------------------------------------------------------------------------
# 2. What config.json records beside the options
# ------------------------------------------------------------------------------------------------
def resolved_config(
    cfg: TrainConfig, train_num_envs: int, val_fields: list[tuple[str, int]], command: list[str] | None = None
) -> dict[str, Any]:
    """config.json's ``"observation"`` (the fields a model needs in every env it flies) and
    ``"resolved"`` (everything derived from the options, and the versions)."""
    import gymnasium
    import stable_baselines3
    import torch

    resolved = {
        **env_overrides(cfg),
        "num_envs": train_num_envs,
        "train_seed_window": [0, cfg.val_start],
        "validation_seeds": [s for _, s in val_fields],
        **({"validation_tiers": [t for t, _ in val_fields]} if len(tiers(cfg)) > 1 else {}),
        "algo_kwargs": {k: (repr(v) if k == "policy_kwargs" else v) for k, v in algo_kwargs(cfg).items()},
        "command": command,
        "versions": {
            "python": platform.python_version(),
            "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__,
            "gymnasium": gymnasium.__version__,
            "numpy": np.__version__,
        },
    }
    return {"observation": observation_config(cfg), "resolved": resolved}


# ------------------------------------------------------------------------------------------------
# 3. Main: envs, model, callbacks, learn, save, report
# ------------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    command = sys.argv if argv is None else None  # the command line, as config.json records it
    cfg = parse_args(argv)  # --help works without SB3
    if cfg.backend == "rllib":  # ewf_env/training/rllib.py: the same options on Ray RLlib
        from .rllib import train as train_rllib

        summary = train_rllib(cfg)
        print(f"throughput: {summary['agent_steps_per_s']:.0f} agent-steps/s; saved {cfg.out}/checkpoint")
        return 0
    torch, *_ = require_train("train.py")
    from stable_baselines3.common.logger import Logger, make_output_format
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    from . import on_base
    from .callbacks import PhaseTimer, StopOnSignal, make_callbacks
    from .diagnostics import plot_diagnostics

    out: Path = cfg.out
    out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(cfg.torch_threads)
    set_random_seed(cfg.seed)

    # environments: training fields behind VecMonitor -> VecNormalize; fixed validation fields
    try:
        resume = resume_files(cfg.resume, cfg.trust_model) if cfg.resume is not None else None
    except (OSError, ValueError) as exc:  # missing, corrupt, or untrusted (a pickle without --trust-model)
        print(
            f"train.py: error: {exc}" if "--resume" in str(exc) else f"train.py: error: --resume: {exc}",
            file=sys.stderr,
        )
        return 2
    start_steps = 0 if resume is None else resume.timesteps
    if start_steps >= cfg.timesteps:
        print(
            f"train.py: error: {resume.model} has {start_steps} agent-steps, --timesteps {cfg.timesteps} "
            "(the run's total with --resume) leaves nothing to train",
            file=sys.stderr,
        )
        return 2
    base, flight = None, {}
    try:
        if cfg.failed_fields is not None:
            failed_seeds(cfg.failed_fields, cfg.tier, cfg.val_start)
        if cfg.base is not None:  # residual RL on a frozen base (training.on_base); the run keeps a copy
            kept = resume is not None and (out / on_base.BASE_DIR).is_dir()  # resumed: the run's own base
            base = on_base.copy_base(on_base.base_files(out / on_base.BASE_DIR if kept else cfg.base), out)
            on_base.check_observation(base, observation_config(cfg))
            flight = on_base.base_flight(base, cfg.action_repeat)  # the run is flown as its base is
            if resume is not None and flight != (had := read_json(out / "config.json").get("flight", {})):
                raise ValueError(f"--resume {out}: the run was trained with flight {had}; its base now says {flight}")
            if flight.get("shield") is not None and (cfg.stepping != "batch" or cfg.subproc != 1):
                raise ValueError(
                    f"--base {cfg.base}: flown behind a {flight['shield']} shield; train with --stepping batch "
                    f"--subproc 1 (got --stepping {cfg.stepping} --subproc {cfg.subproc})"
                )
    except ValueError as exc:
        print(f"train.py: error: {exc}", file=sys.stderr)
        return 2
    raw = on_base.learner_view(make_train_venv(cfg), cfg, base, flight)
    monitor_name = "train" if resume is None else f"train_from{start_steps}"
    venv = VecMonitor(raw, filename=str(out / monitor_name), info_keywords=("is_success", "uav_success"))
    if resume is None:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=cfg.norm_reward, gamma=cfg.gamma)
    else:
        venv = load_vecnormalize(resume.stats, venv, training=True, trust=cfg.trust_model)  # .json, or trusted .pkl
    eval_env = None
    if cfg.eval_freq > 0:
        evals = on_base.learner_view(make_eval_venv(cfg), cfg, base, flight)
        eval_env = VecNormalize(VecMonitor(evals), training=False, norm_reward=False, gamma=cfg.gamma)

    config_name = "config.json" if resume is None else f"config_from{start_steps}.json"  # the first stays
    config_file = cfg.to_json(
        out / config_name,
        **resolved_config(cfg, venv.num_envs, validation_fields(cfg) if cfg.eval_freq > 0 else [], command),
        **({"flight": flight} if flight else {}),
    )
    print(
        f"{venv.num_envs} sub-environments ({cfg.subproc} process(es) x {cfg.envs} envs, UAV counts "
        f"{cfg.n_uavs}); config -> {config_file}"
    )

    # model: new, or continued from a checkpoint with a fresh, reproducible field stream
    observation = observation_config(cfg)
    if resume is None:
        model = new_model(cfg, venv)
    else:
        if policy_file.exists(resume.model):  # the safe files: a fresh model, every tensor put back
            model = new_model(cfg, venv)
            policy_file.restore(model, policy_file.PolicyFile(resume.model))
        else:  # an SB3 zip, read only with --trust-model (resume_files checked)
            model = algo_class(cfg.algo).load(
                str(resume.model.with_suffix(".zip")), env=venv, device=cfg.device, tensorboard_log=str(out / "tb")
            )
        model.set_random_seed(cfg.seed + model.num_timesteps)
        if resume.buffer is not None and cfg.algo == "sac":
            if cfg.trust_model:
                model.load_replay_buffer(str(resume.buffer))
            else:
                print(f"{resume.buffer} (a pickle) not read without --trust-model: SAC resumes with an empty buffer")
    taught: dict[str, Any] = {}
    if cfg.teacher is not None and resume is None:  # the actor starts from the teacher (training.imitation)
        from ewf_env.training.imitation import pretrain

        taught = pretrain(model, venv, cfg)
        (out / "teacher").mkdir(exist_ok=True)
        policy_file.save_model(model, out / "teacher" / "model.zip", observation)  # the fit, flown like any model
        save_vecnormalize(venv, out / "teacher" / PICKLE_NAME)
        write_text(out / "teacher" / "config.json", config_file.read_text())
        print(f"teacher: {taught['teacher_samples']} decisions, fit loss {taught['teacher_loss_per_epoch'][-1]:.4f}")
    callbacks, evaluator = make_callbacks(
        cfg, venv.num_envs, eval_env, config_file, "eval" if resume is None else f"eval_from{start_steps}"
    )

    # progress.csv (ewf_env.training.diagnostics reads it) in log/, TensorBoard events in tb/
    suffix = "" if resume is None else f"_from{start_steps}"
    formats = [
        make_output_format("csv", str(out / f"log{suffix}")),
        make_output_format("tensorboard", str(out / "tb" / f"{cfg.algo.upper()}{suffix or '_1'}")),
    ]
    if cfg.verbose:
        formats.append(make_output_format("stdout", str(out)))
    model.set_logger(Logger(folder=str(out), output_formats=formats))

    # learn
    t0 = time.perf_counter()
    model.learn(
        total_timesteps=cfg.timesteps - start_steps,
        callback=callbacks,
        progress_bar=cfg.progress_bar,
        tb_log_name=cfg.algo.upper(),
        reset_num_timesteps=resume is None,
    )
    wall = time.perf_counter() - t0

    # save (model.json + .safetensors + .zip, vecnormalize.json + .pkl) and report
    policy_file.save_model(model, out / "model.zip", observation)
    save_vecnormalize(venv, out / PICKLE_NAME)
    steps = model.num_timesteps - start_steps
    eval_s = evaluator.seconds if evaluator is not None else 0.0
    timer = next(c for c in callbacks if isinstance(c, PhaseTimer))
    summary = {
        "agent_steps": steps,
        "wall_s": wall,
        "agent_steps_per_s": steps / wall,
        "eval_s": eval_s,
        "agent_steps_per_s_excluding_eval": steps / max(wall - eval_s, 1e-9),
        "num_timesteps": model.num_timesteps,
        "num_envs": venv.num_envs,
        "subproc": cfg.subproc,
        "envs_per_process": cfg.envs,
        "best_mean_reward": getattr(evaluator, "best_mean_reward", None),
        "action_repeat": cfg.action_repeat,
        # 0.02 s UAV-steps simulated (an upper bound with a repeat: an episode may end mid-hold)
        "simulated_agent_steps_per_s": steps * cfg.action_repeat / wall,
        # where the time goes: rollouts (env steps + policy forward passes) and updates
        "rollout_s": timer.rollout_s,
        "update_s": timer.update_s,
        "stepping": cfg.stepping,
        "stopped_by": next(c for c in callbacks if isinstance(c, StopOnSignal)).stopped_by,  # SIGINT, SIGTERM
        **taught,
    }
    write_text(
        out / ("summary.json" if resume is None else f"summary_from{start_steps}.json"),
        json.dumps(summary, indent=2, default=float) + "\n",
    )
    curve = plot_learning_curve(out)
    plot_diagnostics(out)
    venv.close()
    if eval_env is not None:
        eval_env.close()
    print(
        f"throughput: {summary['agent_steps_per_s']:.0f} agent-steps/s ({steps} agent-steps in {wall:.1f} s; "
        f"{summary['agent_steps_per_s_excluding_eval']:.0f} agent-steps/s excluding {eval_s:.1f} s of evaluation)"
    )
    if cfg.action_repeat > 1:
        print(
            f"with --action-repeat {cfg.action_repeat}: a timestep is one decision; "
            f"<= {summary['simulated_agent_steps_per_s']:.0f} simulated 0.02 s agent-steps/s"
        )
    print(
        f"saved {out / 'model.json'} + .safetensors, {out / SAFE_NAME} (and model.zip, {PICKLE_NAME})"
        + (f", {curve}" if curve else "")
        + (f"; stopped by {summary['stopped_by']}" if summary["stopped_by"] else "")
    )
    return 0
