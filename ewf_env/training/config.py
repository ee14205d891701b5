"""``TrainConfig``: train.py's whole configuration, typed, in five parts (no SB3 needed).

The parts (``PARTS``) are the groups of ``--help``: ``run`` (``RunOptions``), ``env``,
``evaluation``, ``algorithm`` and ``rllib``. Every field is a command-line option
(``--name-with-dashes``; its help and choices are the field's metadata, so the parser is built
from the dataclasses), read and set flat on the config (``cfg.gamma`` is ``cfg.algorithm.gamma``),
and a key of the run's ``config.json``, which adds ``JSON_EXTRAS`` beside the options
(``"observation"``, ``"resolved"`` and, for a run on a shielded base, ``"flight"``;
``to_json(path, observation=..., resolved=...)``; ``from_json`` ignores them). So::

    cfg = parse_args(["--tier", "open", "--n-uavs", "5,6"])      # defaults < --config FILE < argv
    cfg.to_json("runs/x/config.json")
    assert TrainConfig.from_json("runs/x/config.json") == cfg

``TrainConfig(...)`` takes flat options or parts; it normalises and checks its values in
``__post_init__`` (``"5,6"`` -> [5, 6], reward weights checked, the algorithm-dependent defaults
filled, ``out`` defaulted), raising ``ValueError``; ``parse_args`` turns that into the parser's
usage error. config.json stays flat (runs of earlier versions load as they are).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import json
import sys
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from ewf_env.core.parts import flat_fields, set_parts
from ewf_env.core.scenario import RESIDUAL_GATES
from ewf_env.suite.tiers import TIERS

from .files import write_text

ALGO_DEFAULTS = {  # options whose default depends on the algorithm (None on the command line)
    "ppo": {"batch_size": 1024, "learning_rate": 3e-4},
    "sac": {"batch_size": 256, "learning_rate": 3e-4},
}
JSON_EXTRAS = ("observation", "resolved", "flight")  # what a config.json holds beside the options


# Every numeric option's allowed values: (low, high[, low excluded]); a list's entries each. A
# value outside, NaN included, is a usage error naming the option and the range.
RANGES: dict[str, tuple] = {
    "timesteps": (1, 10**12), "seed": (0, 2**32 - 1), "time_budget": (0, 10**6, True), "torch_threads": (1, 256),
    "verbose": (0, 2), "k_neighbours": (0, 64), "n_uavs": (1, 1000), "max_cycles": (1, 10**7),
    "action_repeat": (1, 1000), "residual_scale": (0, 4), "heading_residual_scale": (0, 4), "envs": (1, 4096),
    "subproc": (1, 512), "val_start": (1, 10**9), "eval_freq": (0, 10**12), "eval_episodes": (1, 10**6),
    "checkpoint_freq": (0, 10**12), "learning_rate": (0, 1, True), "gamma": (0, 1, True), "net_arch": (1, 65536),
    "log_std_init": (-20, 2), "sde_sample_freq": (-1, 10**9), "n_steps": (1, 10**7), "batch_size": (1, 10**8),
    "n_epochs": (1, 10**4), "gae_lambda": (0, 1), "clip_range": (0, 10, True), "ent_coef": (0, 10),
    "vf_coef": (0, 100), "max_grad_norm": (0, 10**6, True), "target_kl": (0, 10, True), "critic_warmup": (0, 10**9),
    "teacher_decisions": (1, 10**10), "teacher_epochs": (1, 10**4), "teacher_dagger": (0, 1000),
    "teacher_log_std": (-20, 2), "teacher_active_weight": (1, 10**4), "teacher_bc": (0, 10**4),
    "teacher_lr": (0, 1, True), "teacher_lr_end": (0, 1),
    "teacher_bc_decay": (0, 1), "base_scale": (0, 1, True), "success_bonus": (0, 10**6), "failed_share": (0, 1),
    "buffer_size": (1, 10**9), "learning_starts": (0, 10**12),
    "train_freq": (1, 10**6), "gradient_steps": (1, 10**6), "tau": (0, 1, True), "sac_ent_coef_init": (0, 10, True),
    "env_runners": (1, 4096),
}  # fmt: skip


def _check_range(name: str, value: Any, lo: float, hi: float, lo_open: bool = False) -> None:
    for v in value if isinstance(value, list) else [value]:
        if v is not None and not ((lo < v if lo_open else lo <= v) and v <= hi):  # NaN fails both
            entries = "entries " if isinstance(value, list) else ""
            low, high = (f"{x:,}" if isinstance(x, int) else f"{x:g}" for x in (lo, hi))
            raise ValueError(
                f"--{_flag(name)} {entries}must be in {'(' if lo_open else '['}{low}, {high}], got {value!r}"
            )


def opt(default: Any, help: str, choices: list[str] | None = None, cli: Any = None, **kw: Any):
    """A field that is also an option: ``cli`` is its command-line default where the field's own
    (a list or dict) is written differently on the command line."""
    meta = {"help": help, "choices": choices, "cli": cli}
    if isinstance(default, (list, dict)):
        return field(default_factory=lambda: type(default)(default), metadata=meta, **kw)
    return field(default=default, metadata=meta, **kw)


@dataclass
class RunOptions:
    """What to train, for how long, and where it goes."""

    algo: str = opt("ppo", "the SB3 algorithm", ["ppo", "sac"])
    backend: str = opt("sb3", "sb3: Stable-Baselines3 in this process; rllib: PPO on Ray RLlib", ["sb3", "rllib"])
    timesteps: int = opt(
        1_000_000,
        "agent-steps to train (one UAV for one 0.02 s step is one timestep); with --resume, the run's total "
        "(by default the resumed run's own --timesteps: an interrupted run is finished)",
    )
    seed: int = opt(0, "seeds python, numpy, torch and the field streams")
    out: Path | None = opt(None, "output folder (None: runs/ALGO_TIER_sSEED)")
    config: Path | None = opt(None, "JSON file of option values (e.g. a saved config.json)")
    resume: Path | None = opt(
        None,
        "continue a run: its folder (the latest of its model and checkpoints) or one checkpoint; the "
        "run's own config.json gives every option (those given here win), --out defaults to the run, "
        "and the resumed segment's options go to config_fromN.json (config.json is kept)",
    )
    trust_model: bool = opt(
        False,
        "read SB3 .zip models and pickles where the safe files (model.json + .safetensors, "
        "vecnormalize.json) are missing: unpickling runs whatever code the file names, so trusted files only",
    )
    time_budget: float | None = opt(
        None, "stop after this many minutes of wall clock (the budget of an ablation arm), or at --timesteps"
    )
    device: str = opt("cpu", "torch device")
    torch_threads: int = opt(1, "torch intra-op threads (the result depends on it; 1 leaves the cores to the envs)")
    progress_bar: bool = opt(True, "tqdm/rich bar")
    verbose: int = opt(1, "SB3 verbosity")


@dataclass
class EnvOptions:
    """The fields trained on and how the envs are stepped."""

    tier: str = opt(
        "hard", "suite tier of the fields (easy, medium, hard, open), or several: open,medium,hard (envs.slot_plan)"
    )
    observation_frame: str = opt(
        "inertial",
        "observation layout (ewf_env.core.observation): inertial, or body (egocentric, O(1), closest approach)",
        ["inertial", "body"],
    )
    k_neighbours: int | None = opt(None, "neighbour slots (None: the field's own); slots no UAV fills are masked")
    reward_profile: str = opt(
        "default",
        "reward weights' defaults (ewf_env.core.rewards); --reward overrides single weights",
        ["default", "safety"],
    )
    residual_gate: str = opt(
        "none",
        "threat: the residual is multiplied by (1 - E_uav), acting only where a threat is sensed",
        ["none", "threat"],
    )
    objective: str = opt(
        "env",
        "env: the env's reward; heading-offset: the learnability probe (ewf_env.training.probe)",
        ["env", "heading-offset"],
    )
    n_uavs: list[int] = opt(
        [10],
        "UAV count(s) of the fields, comma-separated; env k of each process flies the "
        "k-th count (cyclically), every episode on a new field with that count",
        cli="10",
    )
    max_cycles: int | None = opt(None, "episode step limit (None: the field's own)")
    action_repeat: int = opt(
        1,
        "hold each action for this many 0.02 s env steps (ewf_env.core.wrappers."
        "ActionRepeat); a timestep is then one decision of one UAV; the harness's loader holds "
        "the model's actions the same way",
    )
    reward: dict[str, float] = opt(
        {},
        "reward weights for training and validation, e.g. "
        "'w_obstacle_safety=1,w_collision=200' (any scenario w_* field; unset ones keep "
        "the scenario defaults)",
        cli="",
    )
    residual_scale: float = opt(1.0, "multiplier of the residual scales (pi/4 rad, 2 m/s); 0 = the expert exactly")
    heading_residual_scale: float | None = opt(
        None, "multiplier of the heading residual scale alone (None: --residual-scale's)"
    )
    envs: int = opt(4, "formation envs per process")
    stepping: str = opt(
        "batch",
        "how a process steps its envs: 'batch' (one batched core, training.batch_vec_env) or 'loop' "
        "(one env after another, training.vec_env); both give the same rollouts bit for bit",
        ["batch", "loop"],
    )
    subproc: int = opt(1, "processes running envs, --envs each (1: this process only; N>1: this one + N-1 workers)")
    val_start: int = opt(90_000, "train-split seeds below it train, from it up validate (EvalCallback)")
    failed_fields: Path | None = opt(
        None,
        "a harness results folder (python -m baselines.evaluate --policies P --suite TIER --split train "
        "--out F) of one policy: the training fields it failed are flown again, in --failed-share of "
        "the training episodes (training.envs.failed_seeds)",
    )
    failed_share: float = opt(0.5, "--failed-fields: the share of training episodes that fly one of those fields")


@dataclass
class EvalOptions:
    """Validation and checkpoints (frequencies in agent-steps)."""

    eval_freq: int = opt(1_000_000, "evaluate every this many agent-steps (0: never)")
    eval_episodes: int = opt(8, "validation fields flown per evaluation")
    checkpoint_freq: int = opt(1_000_000, "checkpoint every this many agent-steps (0: never)")


@dataclass
class AlgoOptions:
    """The learner: PPO unless marked SAC."""

    learning_rate: float | None = opt(None, "Adam step size (None: 3e-4)")
    gamma: float = opt(0.99, "discount (per 0.02 s step)")
    net_arch: list[int] = opt([128, 128], "hidden layer sizes of actor and critic", cli="128,128")
    log_std_init: float = opt(
        -1.5, "initial log std of the Gaussian residual (-1.5: std 0.22, early rollouts stay near the expert)"
    )
    use_sde: bool = opt(
        False,
        "PPO: state-dependent exploration (gSDE): the noise is a function of the state, redrawn every "
        "--sde-sample-freq decisions, so one perturbation lasts through an encounter instead of "
        "averaging out at 10 Hz; --log-std-init then sets the std of gSDE's weights",
    )
    sde_sample_freq: int = opt(-1, "PPO with --use-sde: redraw the noise every this many decisions (-1: per rollout)")
    norm_reward: bool = opt(True, "VecNormalize rewards")
    n_steps: int = opt(256, "rollout steps per sub-environment")
    batch_size: int | None = opt(None, "minibatch size (None: 1024 PPO, 256 SAC)")
    n_epochs: int = opt(10, "passes over each rollout")
    gae_lambda: float = opt(0.95, "GAE lambda")
    clip_range: float = opt(0.2, "policy ratio clip")
    ent_coef: float = opt(0.0, "entropy bonus")
    vf_coef: float = opt(0.5, "value loss weight")
    max_grad_norm: float = opt(0.5, "gradient clip")
    target_kl: float | None = opt(None, "stop an update's epochs past this KL (None: never)")
    critic_warmup: int = opt(0, "PPO: the first this many updates train the critic only (actor frozen)")
    teacher: str | None = opt(
        None,
        "PPO: before learning, fit the actor's mean to a scripted teacher's residual on the teacher's own "
        "flights (ewf_env.training.imitation; filter: the closest-approach safety filter; cbf: the "
        "control-barrier-function filter; cbf_tight: cbf on the law with half its look-ahead K; cbf_gate: "
        "cbf_tight keeping the narrowest gate open)",
        [None, "filter", "cbf", "cbf_tight", "cbf_gate"],
    )
    teacher_decisions: int = opt(600_000, "--teacher: decisions flown by the teacher for the fit")
    teacher_epochs: int = opt(8, "--teacher: passes over the teacher's decisions")
    teacher_lr: float = opt(1e-3, "--teacher: the fit's Adam learning rate")
    teacher_lr_end: float | None = opt(
        None, "--teacher: the fit's step size falls to this along a cosine over each round (None: constant)"
    )
    teacher_dagger: int = opt(0, "--teacher: DAgger rounds after the first fit (the actor flies, the teacher labels)")
    teacher_log_std: float = opt(
        -2.5, "--teacher: the actor's log std after the fit (-2.5: std 0.08, PPO explores near the teacher)"
    )
    teacher_active_weight: float = opt(
        1.0, "--teacher: the fit's weight on decisions where the teacher corrects (the others weigh 1)"
    )
    teacher_bc: float = opt(
        0.0,
        "--teacher: during PPO, the weight of a behaviour-cloning term toward the teacher's residual on "
        "every rollout state (training.callbacks.TeacherTerm; 0: none)",
    )
    teacher_bc_decay: float = opt(0.97, "--teacher-bc: its weight is multiplied by this after every PPO update")
    success_bonus: float = opt(
        0.0,
        "added to the last reward of each UAV-episode that succeeded (training.shaping; the env's "
        "reward and the harness are unchanged; 0: none)",
    )
    base: Path | None = opt(
        None,
        "a trained model's folder (e.g. RUN/teacher, a distilled actor): frozen, the learner's action "
        "corrects it by at most --base-scale (training.on_base; residual RL on a base policy)",
    )
    base_scale: float = opt(0.25, "--base: the largest correction, in residual units, on the base's action")
    base_gate: str = opt(
        "none",
        "--base: 'threat' multiplies the correction by 1 - E_uav (the observation's EWF), so it is zero "
        "where no threat is sensed and the base alone flies the formation there",
        list(RESIDUAL_GATES),
    )
    buffer_size: int = opt(300_000, "SAC replay buffer")
    learning_starts: int = opt(
        0, "SAC: uniform random actions before learning (0: random residuals would leave the expert)"
    )
    train_freq: int = opt(1, "SAC: vec-env steps between updates")
    gradient_steps: int = opt(2, "SAC: gradient steps per update")
    tau: float = opt(0.005, "SAC: target smoothing")
    sac_ent_coef_init: float = opt(
        1.0, "SAC: the entropy coefficient's start (SB3 tunes it from there toward an entropy of -2)"
    )


@dataclass
class RllibOptions:
    """Ray RLlib (--backend rllib; ewf_env/training/rllib.py maps the options above)."""

    address: str | None = opt(
        None, "Ray cluster to join: auto or HOST:PORT (None: start a local Ray with the CPUs needed)"
    )
    env_runners: int = opt(1, "RLlib env runners (one CPU each, spread over the nodes), --envs envs each")


PARTS = {  # part -> its options (and its --help group's title: the class docstring)
    "run": RunOptions,
    "env": EnvOptions,
    "evaluation": EvalOptions,
    "algorithm": AlgoOptions,
    "rllib": RllibOptions,
}
PART_OF = {f.name: part for part, cls in PARTS.items() for f in fields(cls)}  # option -> part


def options() -> list[dataclasses.Field]:
    """Every option's field, part by part (the order of --help and of config.json)."""
    return [f for cls in PARTS.values() for f in fields(cls)]


@dataclass(init=False)
class TrainConfig:
    """train.py's options in five typed parts (``PARTS``); each option is read and set flat too
    (``cfg.gamma`` is ``cfg.algorithm.gamma``), and ``TrainConfig(...)`` takes flat options or
    parts (objects or dicts)."""

    run: RunOptions
    env: EnvOptions
    evaluation: EvalOptions
    algorithm: AlgoOptions
    rllib: RllibOptions

    def __init__(self, **values: Any) -> None:
        set_parts(self, PARTS, values, ValueError, "option")
        self.__post_init__()

    def __post_init__(self) -> None:
        from ewf_env.core.scenario import parse_reward_weights

        for f in options():  # scalar types (JSON and argparse give the right ones; a --config file may not)
            value, kind = getattr(self, f.name), str(f.type).split(" |")[0]
            if value is None and "None" in str(f.type):
                continue
            if kind == "bool" and not isinstance(value, bool):
                raise ValueError(f"--{_flag(f.name)} must be true or false, got {value!r}")
            try:
                caster = {"int": _int, "float": float, "str": str, "Path": Path}.get(kind)
                if caster is not None:
                    setattr(self, f.name, caster(value))
            except (TypeError, ValueError):
                article = "an" if kind == "int" else "a"
                raise ValueError(f"--{_flag(f.name)}: {value!r} is not {article} {kind}") from None
        for name, value in ALGO_DEFAULTS.get(self.algo, {}).items():
            if getattr(self, name) is None:
                setattr(self, name, value)
        try:
            self.n_uavs = _ints(self.n_uavs)
            self.net_arch = _ints(self.net_arch)
        except ValueError as exc:
            raise ValueError(f"--n-uavs / --net-arch: {exc}") from None
        try:
            self.reward = parse_reward_weights(self.reward)
        except ValueError as exc:
            raise ValueError(f"--reward: {exc}") from None
        if self.out is None:
            self.out = Path("runs") / f"{self.algo}_{self.tier.replace(',', '+')}_s{self.seed}"
        for f in options():
            choices = f.metadata["choices"]
            if choices is not None and getattr(self, f.name) not in choices:
                raise ValueError(f"--{_flag(f.name)}: {getattr(self, f.name)!r} is not one of {choices}")
        tiers = self.tier.split(",")
        if len(set(tiers)) != len(tiers) or not set(tiers) <= set(TIERS):
            raise ValueError(f"--tier: {self.tier!r} is not one of {list(TIERS)} or several of them, comma-separated")
        if len(tiers) > 1 and (self.failed_fields is not None or self.backend != "sb3"):
            raise ValueError("--tier: a mix of tiers trains on the sb3 backend, without --failed-fields")
        if not self.n_uavs:
            raise ValueError("--n-uavs: give at least one UAV count")
        if self.backend == "rllib" and self.algo != "ppo":
            raise ValueError("--backend rllib trains PPO only (--algo ppo)")
        if self.use_sde and (self.algo != "ppo" or self.backend != "sb3"):
            raise ValueError("--use-sde: gSDE is wired for PPO on the sb3 backend only (--algo ppo --backend sb3)")
        if self.sde_sample_freq == 0 or self.sde_sample_freq < -1:
            raise ValueError("--sde-sample-freq must be -1 (once per rollout) or >= 1 decisions")
        if self.teacher is not None and (
            self.algo != "ppo" or self.backend != "sb3" or self.stepping != "batch" or self.subproc != 1
        ):
            raise ValueError("--teacher needs PPO on the sb3 backend with --stepping batch and --subproc 1")
        if self.base is not None and (self.teacher is not None or self.backend != "sb3"):
            raise ValueError("--base trains a fresh learner on the sb3 backend: leave out --teacher")
        if self.base is None and self.base_gate != "none":
            raise ValueError("--base-gate gates a correction on a base: give --base too")
        if self.teacher_bc > 0 and self.teacher is None:
            raise ValueError("--teacher-bc needs --teacher (the teacher whose residual the term pulls toward)")
        for name, bounds in RANGES.items():
            _check_range(name, getattr(self, name), *bounds)

    # -- conversions
    @classmethod
    def from_args(cls, args: argparse.Namespace) -> TrainConfig:
        return cls(**vars(args))

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str | Path = "<dict>") -> TrainConfig:
        """From a ``to_dict()`` (or a config.json's content; its ``JSON_EXTRAS`` are ignored).
        Unknown keys raise ``ValueError`` naming ``source``."""
        if not isinstance(d, dict):
            raise ValueError(f"{source}: a configuration is a JSON object, got {type(d).__name__}")
        d = {k: v for k, v in d.items() if k not in JSON_EXTRAS}
        try:
            return cls(**d)
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from None

    def to_dict(self) -> dict[str, Any]:
        """The options, flat and JSON-ready (paths as strings), part by part (config.json's keys)."""
        out = {f.name: getattr(self, f.name) for f in options()}
        return {k: (str(v) if isinstance(v, Path) else copy.deepcopy(v)) for k, v in out.items()}

    @classmethod
    def from_json(cls, path: str | Path) -> TrainConfig:
        return cls.from_dict(read_json(path), path)

    def to_json(self, path: str | Path, **extras: Any) -> Path:
        """``path`` holds ``to_dict()`` plus ``extras`` (config.json: ``JSON_EXTRAS``)."""
        path = Path(path)
        return write_text(path, json.dumps({**self.to_dict(), **extras}, indent=2) + "\n")


def read_json(path: str | Path) -> Any:
    path = Path(path)
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise FileNotFoundError(f"no configuration at {path}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a JSON file ({exc})") from None


def _flag(name: str) -> str:
    return name.replace("_", "-")


def _int(value: Any) -> int:
    if isinstance(value, float) and not value.is_integer():
        raise ValueError(value)
    return int(value)


def _ints(value: Any) -> list[int]:
    if isinstance(value, (list, tuple)):
        return [_int(v) for v in value]
    return [int(x) for x in str(value).replace("[", "").replace("]", "").split(",") if x.strip()]


# -- the command line ---------------------------------------------------------------------------
class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    pass


def _prog() -> str:
    """The command as typed: train.py, ewf-train, or the module form."""
    name = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ""
    return name if name in ("train.py", "ewf-train") else "python -m ewf_env.training"


def build_parser(doc: str | None = None) -> argparse.ArgumentParser:
    """One option per ``TrainConfig`` field, in groups; ``doc``'s first paragraph is the
    description, the rest the epilog (train.py passes its docstring)."""
    doc = doc or "Train a residual policy (train.py)."
    parts = doc.split("\n\n", 1)
    p = argparse.ArgumentParser(
        prog=_prog(), description=parts[0], epilog=parts[1] if len(parts) > 1 else None, formatter_class=_Formatter
    )
    groups = {part: p.add_argument_group(f"{part}: {cls.__doc__.rstrip('.')}") for part, cls in PARTS.items()}
    for f in options():
        meta, kind = f.metadata, str(f.type).split(" |")[0]
        default = meta["cli"] if meta["cli"] is not None else f.default
        kw: dict[str, Any] = {"default": default, "help": meta["help"]}
        if kind == "bool":
            kw["action"] = argparse.BooleanOptionalAction
        elif meta["choices"] is not None:
            kw["choices"] = meta["choices"]
        elif kind in ("int", "float", "Path"):
            kw["type"] = {"int": int, "float": float, "Path": Path}[kind]
        groups[PART_OF[f.name]].add_argument(f"--{_flag(f.name)}", **kw)
    return p


def parse(argv: list[str] | None = None, doc: str | None = None) -> argparse.Namespace:
    """The raw options: built-in defaults < ``--config FILE`` (a saved config.json; its ``config``,
    ``resume`` and ``trust_model`` are dropped: a saved configuration neither chains, resumes nor
    trusts again) < argv. ``--resume RUN`` without ``--config`` reads RUN's config.json, and its
    ``out`` is RUN."""
    parser = build_parser(doc)
    pre = argparse.ArgumentParser(add_help=False)
    pre.add_argument("--config", type=Path, default=None)
    pre.add_argument("--resume", type=Path, default=None)
    known = pre.parse_known_args(argv)[0]
    config_path, run = known.config, None
    if known.resume is not None:  # the run's own options: nothing to repeat
        run = run_folder(known.resume)  # None: a model outside a run, the options as given
        if run is not None and config_path is None:
            config_path = run / "config.json"
    if config_path is not None:
        try:
            cfg = read_json(config_path)
        except (OSError, ValueError) as exc:
            parser.error(f"--config: {exc}")
        if not isinstance(cfg, dict):
            parser.error(f"--config: {config_path} holds a {type(cfg).__name__}, not an object of options")
        cfg = {k: v for k, v in cfg.items() if k not in JSON_EXTRAS}
        for part in set(cfg) & set(PARTS):  # a part written as an object: its options
            if isinstance(cfg[part], dict):
                cfg.update(cfg.pop(part))
        unknown = sorted(set(cfg) - set(PART_OF))
        if unknown:
            parser.error(f"{config_path}: unknown option(s) {unknown}")
        for key in ("config", "resume", "trust_model"):
            cfg.pop(key, None)
        if known.resume is not None and run is not None:
            cfg["out"] = run  # where the run is now, not where config.json says it was written
        parser.set_defaults(**cfg)
    return parser.parse_args(argv)


def run_folder(path: str | Path) -> Path | None:
    """The run a ``--resume`` path belongs to: the nearest folder from it up two levels
    (``RUN``, ``RUN/best/model``, ``RUN/checkpoints/ppo_N_steps.json``) holding config.json."""
    path = Path(path)
    for folder in [path, *path.parents][:3]:
        if (folder / "config.json").is_file():
            return folder
    return None


def parse_args(argv: list[str] | None = None, doc: str | None = None) -> TrainConfig:
    """``TrainConfig.from_args(parse(argv))``, a bad value exiting with the parser's usage error."""
    args = parse(argv, doc)
    try:
        return TrainConfig.from_args(args)
    except ValueError as exc:
        build_parser(doc).error(str(exc))


flat_fields(TrainConfig, PART_OF)
