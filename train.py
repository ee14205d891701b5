#!/usr/bin/env python
"""Train a residual policy on top of the EWF expert with Stable-Baselines3 (PPO, or SAC).

Every UAV is one sub-environment of an SB3 VecEnv (``ewf_env.training.AgentVecEnv``) and all UAVs share
one policy. The policy outputs a residual in [-1, 1]^2 that the env adds to the expert's command
(heading + a_h * scale * pi/4, speed + a_v * scale * 2 m/s); a zero residual is the expert.

    python train.py --tier hard --n-uavs 10 --envs 4 --subproc 2 --timesteps 2000000 --out runs/hard
    python train.py --config runs/hard/config.json --out runs/hard_again      # the same run again
    python train.py --resume runs/hard/checkpoints/ppo_1000000_steps.zip --timesteps 1000000 --out runs/hard
    tensorboard --logdir runs/hard/tb

Flying the result (model.zip + vecnormalize.pkl + config.json of a run folder):

    from baselines.learned import ResidualModelPolicy
    env = EWFFormationEnv(suite_scenario("hard", 100_000))        # a default residual-mode env
    policy = ResidualModelPolicy(env, "runs/hard")                # rescales to the trained scales
    trajectory = ewf_env.analysis.rollout.run_episode(env, policy.act, seed=0)

Fields: training draws a new suite field of ``--tier`` at every episode from the train split's
seeds below ``--val-start``; evaluation (EvalCallback) flies ``--eval-episodes`` fixed fields from
the train split's seeds at and above ``--val-start`` (a validation window disjoint from training).
The test split is never used here. Every field has exactly one of the ``--n-uavs`` counts (SB3
needs a fixed number of sub-environments, see ewf_env/sb3.py).

Outputs in --out: model.zip + vecnormalize.pkl (what ``baselines.learned.ResidualModelPolicy``
loads), config.json (the exact resolved configuration; ``--config`` accepts it), best/ (the
best model on the validation fields, same layout), checkpoints/, eval/evaluations.npz,
train.monitor.csv (per-UAV episodes), tb/ (TensorBoard), learning_curve.png, summary.json.

Configuration precedence: built-in defaults < ``--config FILE`` (JSON, keys are the option names
below with dashes as underscores) < options given on the command line.
"""

from __future__ import annotations

import argparse
import json
import platform
import re
import sys
import time
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

# ------------------------------------------------------------------------------------------------
# 1. Command line
# ------------------------------------------------------------------------------------------------
ALGO_DEFAULTS = {  # options whose default depends on the algorithm (None on the command line)
    "ppo": {"batch_size": 1024, "learning_rate": 3e-4},
    "sac": {"batch_size": 256, "learning_rate": 3e-4},
}


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    pass


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], epilog=__doc__.split("\n\n", 1)[1],
                                formatter_class=_Formatter)
    g = p.add_argument_group("run")
    g.add_argument("--algo", choices=["ppo", "sac"], default="ppo", help="the SB3 algorithm")
    g.add_argument("--timesteps", type=int, default=1_000_000,
                   help="agent-steps to train (one UAV for one 0.02 s step is one timestep); with --resume, "
                        "this many more")
    g.add_argument("--seed", type=int, default=0, help="seeds python, numpy, torch and the field streams")
    g.add_argument("--out", type=Path, default=None, help="output folder (None: runs/ALGO_TIER_sSEED)")
    g.add_argument("--config", type=Path, default=None, help="JSON file of option values (e.g. a saved config.json)")
    g.add_argument("--resume", type=Path, default=None,
                   help="continue from a checkpoint .zip (its *_vecnormalize_*.pkl beside it) or a folder with "
                        "model.zip + vecnormalize.pkl")
    g.add_argument("--time-budget", type=float, default=None,
                   help="stop after this many minutes of wall clock (the budget of an ablation arm), or at --timesteps")
    g.add_argument("--device", default="cpu", help="torch device")
    g.add_argument("--torch-threads", type=int, default=1,
                   help="torch intra-op threads (the result depends on it; 1 leaves the cores to the envs)")
    g.add_argument("--progress-bar", action=argparse.BooleanOptionalAction, default=True, help="tqdm/rich bar")
    g.add_argument("--verbose", type=int, default=1, help="SB3 verbosity")

    g = p.add_argument_group("environment")
    g.add_argument("--tier", choices=["easy", "medium", "hard", "open"], default="hard", help="suite tier of the fields")
    g.add_argument("--observation-frame", choices=["inertial", "body"], default="inertial",
                   help="observation layout (ewf_env.core.observation): inertial, or body (egocentric, O(1), closest approach)")
    g.add_argument("--k-neighbours", type=int, default=None,
                   help="neighbour slots (None: the field's own); slots no UAV fills are masked")
    g.add_argument("--reward-profile", choices=["default", "safety"], default="default",
                   help="reward weights' defaults (ewf_env.core.rewards); --reward overrides single weights")
    g.add_argument("--residual-gate", choices=["none", "threat"], default="none",
                   help="threat: the residual is multiplied by (1 - E_uav), acting only where a threat is sensed")
    g.add_argument("--objective", choices=["env", "heading-offset"], default="env",
                   help="env: the env's reward; heading-offset: the learnability probe (ewf_env.training.probe)")
    g.add_argument("--n-uavs", default="10",
                   help="UAV count(s) of the fields, comma-separated; env k of each process flies the k-th "
                        "count (cyclically), every episode on a new field with that count")
    g.add_argument("--max-cycles", type=int, default=None, help="episode step limit (None: the field's own)")
    g.add_argument("--action-repeat", type=int, default=1,
                   help="hold each action for this many 0.02 s env steps (ewf_env.core.wrappers.ActionRepeat); a timestep "
                        "is then one decision of one UAV; the harness's loader holds the model's actions the same way")
    g.add_argument("--reward", default="",
                   help="reward weights for training and validation, e.g. 'w_obstacle_safety=1,w_collision=200' "
                        "(any scenario w_* field; unset ones keep the scenario defaults)")
    g.add_argument("--residual-scale", type=float, default=1.0,
                   help="multiplier of the residual scales (pi/4 rad, 2 m/s); 0 = the expert exactly")
    g.add_argument("--envs", type=int, default=4, help="formation envs per process")
    g.add_argument("--subproc", type=int, default=1,
                   help="processes running envs, --envs each (1: this process only; N>1: this one + N-1 workers)")
    g.add_argument("--val-start", type=int, default=90_000,
                   help="train-split seeds below it train, from it up validate (EvalCallback)")

    g = p.add_argument_group("evaluation and checkpoints (frequencies in agent-steps)")
    g.add_argument("--eval-freq", type=int, default=1_000_000, help="evaluate every this many agent-steps (0: never)")
    g.add_argument("--eval-episodes", type=int, default=8, help="validation fields flown per evaluation")
    g.add_argument("--checkpoint-freq", type=int, default=1_000_000, help="checkpoint every this many agent-steps (0: never)")

    g = p.add_argument_group("algorithm (PPO unless marked SAC)")
    g.add_argument("--learning-rate", type=float, default=None, help="Adam step size (None: 3e-4)")
    g.add_argument("--gamma", type=float, default=0.99, help="discount (per 0.02 s step)")
    g.add_argument("--net-arch", default="128,128", help="hidden layer sizes of actor and critic")
    g.add_argument("--log-std-init", type=float, default=-1.5,
                   help="initial log std of the Gaussian residual (-1.5: std 0.22, early rollouts stay near the expert)")
    g.add_argument("--norm-reward", action=argparse.BooleanOptionalAction, default=True, help="VecNormalize rewards")
    g.add_argument("--n-steps", type=int, default=256, help="rollout steps per sub-environment")
    g.add_argument("--batch-size", type=int, default=None, help="minibatch size (None: 1024 PPO, 256 SAC)")
    g.add_argument("--n-epochs", type=int, default=10, help="passes over each rollout")
    g.add_argument("--gae-lambda", type=float, default=0.95, help="GAE lambda")
    g.add_argument("--clip-range", type=float, default=0.2, help="policy ratio clip")
    g.add_argument("--ent-coef", type=float, default=0.0, help="entropy bonus")
    g.add_argument("--vf-coef", type=float, default=0.5, help="value loss weight")
    g.add_argument("--max-grad-norm", type=float, default=0.5, help="gradient clip")
    g.add_argument("--target-kl", type=float, default=None, help="stop an update's epochs past this KL (None: never)")
    g.add_argument("--critic-warmup", type=int, default=0,
                   help="PPO: the first this many updates train the critic only (actor frozen)")
    g.add_argument("--buffer-size", type=int, default=300_000, help="SAC replay buffer")
    g.add_argument("--learning-starts", type=int, default=0,
                   help="SAC: uniform random actions before learning (0: random residuals would leave the expert)")
    g.add_argument("--train-freq", type=int, default=1, help="SAC: vec-env steps between updates")
    g.add_argument("--gradient-steps", type=int, default=2, help="SAC: gradient steps per update")
    g.add_argument("--tau", type=float, default=0.005, help="SAC: target smoothing")
    return p


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = build_parser()
    config_path = _config_flag(argv)
    if config_path is not None:
        with open(config_path, encoding="utf-8") as fh:
            cfg = json.load(fh)
        cfg.pop("resolved", None)  # what a saved config.json adds beside the options
        cfg.pop("observation", None)
        known = {a.dest for a in parser._actions}
        unknown = sorted(set(cfg) - known)
        if unknown:
            parser.error(f"{config_path}: unknown option(s) {unknown}")
        for key in ("config", "resume"):  # a saved config.json neither chains nor resumes again
            cfg.pop(key, None)
        parser.set_defaults(**cfg)
    args = parser.parse_args(argv)
    for name, value in ALGO_DEFAULTS[args.algo].items():
        if getattr(args, name) is None:
            setattr(args, name, value)
    args.n_uavs = _counts(args.n_uavs)
    from ewf_env.core.scenario import parse_reward_weights

    try:
        args.reward = parse_reward_weights(args.reward)
    except ValueError as exc:
        parser.error(f"--reward: {exc}")
    args.net_arch = [int(x) for x in str(args.net_arch).replace("[", "").replace("]", "").split(",") if x.strip()]
    if args.out is None:
        args.out = Path("runs") / f"{args.algo}_{args.tier}_s{args.seed}"
    for name in ("envs", "subproc", "eval_episodes", "action_repeat"):
        if getattr(args, name) < 1:
            parser.error(f"--{name.replace('_', '-')} must be >= 1")
    if args.time_budget is not None and not args.time_budget > 0:
        parser.error("--time-budget must be > 0 minutes")
    if args.residual_scale < 0 or args.residual_scale > 4:
        parser.error("--residual-scale must be in [0, 4] (the heading scale pi/4 * s must stay <= pi)")
    return args


def _config_flag(argv: list[str] | None) -> Path | None:
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--config", type=Path, default=None)
    return pre.parse_known_args(argv)[0].config


def _counts(value: Any) -> list[int]:
    if isinstance(value, (list, tuple)):
        return [int(v) for v in value]
    return [int(v) for v in str(value).split(",") if v.strip()]


# ------------------------------------------------------------------------------------------------
# 2. Environments: training fields (new one every episode) and fixed validation fields
# ------------------------------------------------------------------------------------------------
def env_overrides(args) -> dict[str, Any]:
    """Scenario fields every env gets (the residual scales, reward weights and, if given, max_cycles)."""
    from ewf_env.core.scenario import residual_scales

    out: dict[str, Any] = {"action_mode": "residual", **residual_scales(args.residual_scale),
                           "observation_frame": args.observation_frame, "reward_profile": args.reward_profile,
                           "residual_gate": args.residual_gate}
    if args.k_neighbours is not None:
        out["k_neighbours"] = args.k_neighbours
    if args.max_cycles is not None:
        out["max_cycles"] = args.max_cycles
    out.update(args.reward)
    return out


def probe_target(args) -> float | None:
    from ewf_env.training.probe import PROBE_TARGET

    return PROBE_TARGET if args.objective == "heading-offset" else None


OBSERVATION_KEYS = ("observation_frame", "k_neighbours", "k_obstacles", "n_rays", "reward_profile", "residual_gate")


def observation_config(args) -> dict[str, Any]:
    """The scenario fields a model trained here needs in any env it flies (config.json "observation")."""
    from ewf_env.core.scenario import load_scenario
    from ewf_env.suite import suite_scenario

    sc = load_scenario(suite_scenario(args.tier, validation_seeds(args)[0]), **env_overrides(args))
    return {k: (sc.neighbours if k == "k_neighbours" else getattr(sc, k)) for k in OBSERVATION_KEYS}


def make_train_venv(args):
    """``--subproc`` processes x ``--envs`` formation envs, one slot per UAV."""
    from ewf_env.core.wrappers import FormationEnvFactory
    from ewf_env.suite import SuiteFieldSampler
    from ewf_env.training import AgentVecEnv, SubprocAgentVecEnv

    factory = FormationEnvFactory(action_repeat=args.action_repeat, probe_target=probe_target(args),
                                  **env_overrides(args))

    def samplers(process: int) -> list[SuiteFieldSampler]:
        counts = [args.n_uavs[(process * args.envs + k) % len(args.n_uavs)] for k in range(args.envs)]
        return [SuiteFieldSampler(args.tier, "train", n_uavs=n, stop=args.val_start) for n in counts]

    if args.subproc == 1:
        return AgentVecEnv([factory] * args.envs, scenario_fns=samplers(0))
    # N-1 worker processes + this one (its envs step while the workers step theirs)
    return SubprocAgentVecEnv([partial(AgentVecEnv, [factory] * args.envs, scenario_fns=samplers(p))
                               for p in range(args.subproc)], in_main=True)


def validation_seeds(args) -> list[int]:
    from ewf_env.suite import suite_field_seeds

    return suite_field_seeds(args.tier, "train", n_uavs=args.n_uavs, n=args.eval_episodes, start=args.val_start)


def make_eval_venv(args):
    """One env per validation field, each always that field: every evaluation flies the same episodes."""
    from ewf_env.core.wrappers import FormationEnvFactory
    from ewf_env.training import AgentVecEnv
    from ewf_env.suite import suite_scenario

    factory = FormationEnvFactory(action_repeat=args.action_repeat, probe_target=probe_target(args),
                                  **env_overrides(args))
    return AgentVecEnv([partial(factory, suite_scenario(args.tier, s)) for s in validation_seeds(args)])


# ------------------------------------------------------------------------------------------------
# 3. The model: residual-friendly initialisation
# ------------------------------------------------------------------------------------------------
def algo_kwargs(args) -> dict[str, Any]:
    import torch

    common = dict(learning_rate=args.learning_rate, gamma=args.gamma, batch_size=args.batch_size)
    if args.algo == "ppo":
        # ortho_init (SB3's default) gives the action head gain 0.01: the first residuals are ~0
        policy = dict(net_arch=dict(pi=args.net_arch, vf=args.net_arch), activation_fn=torch.nn.Tanh,
                      log_std_init=args.log_std_init, ortho_init=True)
        return dict(common, n_steps=args.n_steps, n_epochs=args.n_epochs, gae_lambda=args.gae_lambda,
                    clip_range=args.clip_range, ent_coef=args.ent_coef, vf_coef=args.vf_coef,
                    max_grad_norm=args.max_grad_norm, target_kl=args.target_kl, policy_kwargs=policy)
    policy = dict(net_arch=args.net_arch, activation_fn=torch.nn.ReLU)
    return dict(common, buffer_size=args.buffer_size, learning_starts=args.learning_starts, tau=args.tau,
                train_freq=args.train_freq, gradient_steps=args.gradient_steps, policy_kwargs=policy)


def algo_class(name: str):
    from stable_baselines3 import PPO, SAC

    return {"ppo": PPO, "sac": SAC}[name]


def new_model(args, venv):
    model = algo_class(args.algo)("MlpPolicy", venv, tensorboard_log=str(args.out / "tb"), seed=args.seed,
                                  device=args.device, verbose=args.verbose, **algo_kwargs(args))
    if args.algo == "sac":
        import torch

        with torch.no_grad():  # start exactly at the expert (mean residual 0) with a small spread
            model.actor.mu.weight.zero_()
            model.actor.mu.bias.zero_()
            model.actor.log_std.weight.zero_()
            model.actor.log_std.bias.fill_(args.log_std_init)
    return model


def resume_files(path: Path) -> tuple[Path, Path, Path | None]:
    """(model .zip, its VecNormalize .pkl, SAC replay buffer .pkl or None) of a checkpoint or folder."""
    if path.is_dir():
        model, stats, buffer = path / "model.zip", path / "vecnormalize.pkl", path / "replay_buffer.pkl"
    else:
        m = re.fullmatch(r"(.*)_(\d+)_steps\.zip", path.name)
        if m is None:
            model, stats, buffer = path, path.parent / "vecnormalize.pkl", path.parent / "replay_buffer.pkl"
        else:
            prefix, steps = m.groups()
            model = path
            stats = path.parent / f"{prefix}_vecnormalize_{steps}_steps.pkl"
            buffer = path.parent / f"{prefix}_replay_buffer_{steps}_steps.pkl"
    for f in (model, stats):
        if not f.exists():
            raise FileNotFoundError(f"--resume: {f} does not exist")
    return model, stats, (buffer if buffer.exists() else None)


def saved_timesteps(model_zip: Path) -> int:
    from stable_baselines3.common.save_util import load_from_zip_file

    data, _, _ = load_from_zip_file(str(model_zip), load_data=True, device="cpu")
    return int(data["num_timesteps"])


# ------------------------------------------------------------------------------------------------
# 4. Callbacks
# ------------------------------------------------------------------------------------------------
def make_callbacks(args, train_num_envs: int, eval_env, config: dict, eval_dir: str = "eval"):
    from stable_baselines3.common.callbacks import BaseCallback, CheckpointCallback, EvalCallback

    class SaveBest(BaseCallback):
        """On a new best validation reward: DIR/best/{model.zip, vecnormalize.pkl, config.json}."""

        def _on_step(self) -> bool:
            best = args.out / "best"
            best.mkdir(parents=True, exist_ok=True)
            self.model.save(best / "model.zip")
            self.model.get_vec_normalize_env().save(str(best / "vecnormalize.pkl"))
            (best / "config.json").write_text(json.dumps(config, indent=2) + "\n")
            return True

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

    class TimedEval(EvalCallback):
        """EvalCallback that also counts the wall time spent evaluating (for the throughput)."""

        seconds = 0.0

        def _on_step(self) -> bool:
            t0 = time.perf_counter()
            try:
                return super()._on_step()
            finally:
                self.seconds += time.perf_counter() - t0

    from ewf_env.training.diagnostics import make_callback

    class StopOnTime(BaseCallback):
        """Ends learning once ``minutes`` of wall clock have passed (checked every step)."""

        def __init__(self, minutes: float) -> None:
            super().__init__()
            self.deadline = time.perf_counter() + 60.0 * minutes

        def _on_step(self) -> bool:
            return time.perf_counter() < self.deadline

    callbacks = [make_callback()]
    if args.time_budget is not None:
        callbacks.append(StopOnTime(args.time_budget))
    if args.critic_warmup > 0 and args.algo == "ppo":
        callbacks.append(CriticWarmup(args.critic_warmup))
    if args.checkpoint_freq > 0:
        callbacks.append(CheckpointCallback(max(args.checkpoint_freq // train_num_envs, 1), str(args.out / "checkpoints"),
                                            name_prefix=args.algo, save_vecnormalize=True,
                                            save_replay_buffer=args.algo == "sac"))
    evaluator = None
    if args.eval_freq > 0:
        evaluator = TimedEval(eval_env, callback_on_new_best=SaveBest(), n_eval_episodes=eval_env.num_envs,
                              eval_freq=max(args.eval_freq // train_num_envs, 1), log_path=str(args.out / eval_dir),
                              deterministic=True, verbose=args.verbose)
        callbacks.append(evaluator)
    return callbacks, evaluator


# ------------------------------------------------------------------------------------------------
# 5. Learning curve
# ------------------------------------------------------------------------------------------------
def plot_learning_curve(out: Path) -> Path | None:
    """DIR/learning_curve.png: validation return and success (evaluations.npz) and the rolling mean
    of the training episodes' per-UAV return (train.monitor.csv), against agent-steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ewf_env.training.runlog import action_repeat, monitor_episodes, rolling_mean, rolling_window, segment_start

    evals = sorted(out.glob("eval*/evaluations.npz"), key=lambda p: segment_start(p.parent))
    monitors = sorted(out.glob("*.monitor.csv"), key=segment_start)
    if not evals and not monitors:
        return None
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for path in evals:
        data = np.load(path)
        t, r = data["timesteps"], data["results"]
        ax1.plot(t, r.mean(axis=1), "o-", label=f"validation return, mean +- std ({path.parent.name})")
        ax1.fill_between(t, r.mean(axis=1) - r.std(axis=1), r.mean(axis=1) + r.std(axis=1), alpha=0.2)
        if "successes" in data.files and len(data["successes"]):
            ax2.plot(t[-len(data["successes"]):], 100 * np.asarray(data["successes"], dtype=float).mean(axis=1),
                     "o-", label=f"validation success % ({path.parent.name})")
    for path in monitors:
        episodes = monitor_episodes(path)
        if episodes is None:
            continue
        steps, ret, ok = episodes["steps"], episodes["returns"], episodes["successes"]
        w = rolling_window(len(ret))
        ax1.plot(steps[w - 1:], rolling_mean(ret, w), alpha=0.7, label=f"training return ({path.name}, rolling {w})")
        if ok is not None:
            ax2.plot(steps[w - 1:], 100 * rolling_mean(ok, w), alpha=0.7, label=f"training success % (rolling {w})")
    repeat = action_repeat(out)
    xlabel = "agent-steps" if repeat == 1 else f"agent-decisions (each held {repeat} x 0.02 s)"
    ax1.set_xlabel(xlabel)
    ax1.set_ylabel("episode return of one UAV")
    ax2.set_xlabel(xlabel)
    ax2.set_ylabel("success (goal, no contact) %")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle(out.name)
    fig.tight_layout()
    path = out / "learning_curve.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


# ------------------------------------------------------------------------------------------------
# 6. Main
# ------------------------------------------------------------------------------------------------
def resolved_config(args, train_num_envs: int, val_seeds: list[int]) -> dict[str, Any]:
    import gymnasium
    import stable_baselines3
    import torch

    cfg = {k: (str(v) if isinstance(v, Path) else v) for k, v in vars(args).items()}
    cfg["observation"] = observation_config(args)
    cfg["resolved"] = {
        **env_overrides(args),
        "num_envs": train_num_envs,
        "train_seed_window": [0, args.val_start],
        "validation_seeds": val_seeds,
        "algo_kwargs": {k: (repr(v) if k == "policy_kwargs" else v) for k, v in algo_kwargs(args).items()},
        "command": sys.argv if __name__ == "__main__" else None,
        "versions": {"python": platform.python_version(), "stable_baselines3": stable_baselines3.__version__,
                     "torch": torch.__version__, "gymnasium": gymnasium.__version__, "numpy": np.__version__},
    }
    return cfg


def main(argv: list[str] | None = None) -> int:
    import torch
    from stable_baselines3.common.utils import set_random_seed
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    args = parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    torch.set_num_threads(args.torch_threads)
    set_random_seed(args.seed)

    # environments
    raw = make_train_venv(args)
    resume = resume_files(args.resume) if args.resume is not None else None
    start_steps = 0 if resume is None else saved_timesteps(resume[0])
    monitor_name = "train" if resume is None else f"train_from{start_steps}"
    venv = VecMonitor(raw, filename=str(args.out / monitor_name), info_keywords=("is_success", "uav_success"))
    if resume is None:
        venv = VecNormalize(venv, norm_obs=True, norm_reward=args.norm_reward, gamma=args.gamma)
    else:
        venv = VecNormalize.load(str(resume[1]), venv)
        venv.training = True
    eval_env = None
    if args.eval_freq > 0:
        eval_env = VecNormalize(VecMonitor(make_eval_venv(args)), training=False, norm_reward=False, gamma=args.gamma)

    config = resolved_config(args, venv.num_envs, validation_seeds(args) if args.eval_freq > 0 else [])
    (args.out / "config.json").write_text(json.dumps(config, indent=2) + "\n")
    print(f"{venv.num_envs} sub-environments ({args.subproc} process(es) x {args.envs} envs, UAV counts "
          f"{args.n_uavs}); config -> {args.out / 'config.json'}")

    # model
    if resume is None:
        model = new_model(args, venv)
    else:
        model = algo_class(args.algo).load(str(resume[0]), env=venv, device=args.device,
                                           tensorboard_log=str(args.out / "tb"))
        model.set_random_seed(args.seed + model.num_timesteps)  # a fresh, reproducible field stream
        if resume[2] is not None and args.algo == "sac":
            model.load_replay_buffer(str(resume[2]))
    callbacks, evaluator = make_callbacks(args, venv.num_envs, eval_env, config,
                                          "eval" if resume is None else f"eval_from{start_steps}")

    from stable_baselines3.common.logger import Logger, make_output_format

    # progress.csv (ewf_env.training.diagnostics reads it) in log/, TensorBoard events in tb/
    suffix = "" if resume is None else f"_from{start_steps}"
    formats = [make_output_format("csv", str(args.out / f"log{suffix}")),
               make_output_format("tensorboard", str(args.out / "tb" / f"{args.algo.upper()}{suffix or '_1'}"))]
    if args.verbose:
        formats.append(make_output_format("stdout", str(args.out)))
    model.set_logger(Logger(folder=str(args.out), output_formats=formats))

    # learn
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps, callback=callbacks, progress_bar=args.progress_bar,
                tb_log_name=args.algo.upper(), reset_num_timesteps=resume is None)
    wall = time.perf_counter() - t0

    # save and report
    model.save(args.out / "model.zip")
    venv.save(str(args.out / "vecnormalize.pkl"))
    steps = model.num_timesteps - start_steps
    eval_s = evaluator.seconds if evaluator is not None else 0.0
    summary = {"agent_steps": steps, "wall_s": wall, "agent_steps_per_s": steps / wall,
               "eval_s": eval_s, "agent_steps_per_s_excluding_eval": steps / max(wall - eval_s, 1e-9),
               "num_timesteps": model.num_timesteps, "num_envs": venv.num_envs, "subproc": args.subproc,
               "envs_per_process": args.envs, "best_mean_reward": getattr(evaluator, "best_mean_reward", None),
               "action_repeat": args.action_repeat,
               # 0.02 s UAV-steps simulated (an upper bound with a repeat: an episode may end mid-hold)
               "simulated_agent_steps_per_s": steps * args.action_repeat / wall}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2, default=float) + "\n")
    curve = plot_learning_curve(args.out)
    from ewf_env.training.diagnostics import plot_diagnostics

    plot_diagnostics(args.out)
    venv.close()
    if eval_env is not None:
        eval_env.close()
    print(f"throughput: {summary['agent_steps_per_s']:.0f} agent-steps/s ({steps} agent-steps in {wall:.1f} s; "
          f"{summary['agent_steps_per_s_excluding_eval']:.0f} agent-steps/s excluding {eval_s:.1f} s of evaluation)")
    if args.action_repeat > 1:
        print(f"with --action-repeat {args.action_repeat}: a timestep is one decision; "
              f"<= {summary['simulated_agent_steps_per_s']:.0f} simulated 0.02 s agent-steps/s")
    print(f"saved {args.out / 'model.zip'}, {args.out / 'vecnormalize.pkl'}" + (f", {curve}" if curve else ""))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
