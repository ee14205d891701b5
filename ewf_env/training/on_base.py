"""Residual RL on a frozen base policy: ``train.py --base RUN --base-scale S``.

After residual RL on a base controller (Silver et al. 2018; ResiP, Ankile et al. 2024): the
actor ``RUN`` trained (a distilled teacher, say) is frozen, and the learner's action ``a`` in
[-1, 1]^2 is a correction of at most ``S`` on it; the env flies ``clip(base(obs) + S a, -1, 1)``.
This answers the two causes measured for PPO losing fields from a distilled actor
(docs/training.md): a run starts at the base (SB3's action head starts near zero), cannot leave
it by more than ``S`` anywhere, and its exploration noise is scaled by ``S``, so its rollouts stay
near the deterministic base instead of a noisy copy of it. With ``--base-gate threat`` the
correction is also multiplied by ``1 - E_uav``, the EWF the observation carries: zero where no
threat is sensed, so the learner cannot move the base's formation flight in open air (a free
correction traded the formation recovery away there, docs/training.md).

The base flies on raw observations with its own statistics, frozen: the learner's
``VecNormalize`` sits above this wrapper. Its files are copied to ``OUT/base/`` and
``baselines.learned.ResidualModelPolicy`` flies the same composition from there.

A base flown behind a barrier shield (its ``config.json`` ``"flight"``, ``ewf_env.core.shield``)
is trained behind the same shield: the composed residual is filtered by the shield's barriers at
every decision, as the harness flies it, and the run's ``config.json`` gets the base's ``"flight"``.
The learner then corrects what the shielded base flies, at the rate the base is flown
(``--action-repeat`` must be it), on ``--stepping batch`` in one process (the shield reads each
``FieldBatch``'s ranges). ``--resume`` keeps the run's own ``base/`` and refuses a flight that
changed.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

try:
    from stable_baselines3.common.vec_env import VecEnvWrapper
except ModuleNotFoundError:  # flying a model trained on a base needs torch alone (compose, FrozenActor)
    VecEnvWrapper = object  # type: ignore[assignment,misc]

from ewf_env.core.observation import E_UAV_COLUMN
from ewf_env.core.scenario import RESIDUAL_GATES
from ewf_env.core.shield import BarrierShield, flight_options, flight_rate

from . import policy_file
from .files import read_json
from .stats import read_stats

BASE_DIR = "base"  # beside a model trained with --base: the frozen base's files
BASE_FILES = ("model.json", "model.safetensors", "vecnormalize.json", "config.json")


def compose(base: np.ndarray, correction: np.ndarray, scale: float, obs=None, gate: str = "none") -> np.ndarray:
    """The residual the env flies: the base's plus ``scale`` times the clipped correction (times
    ``1 - E_uav`` of the raw observations ``obs`` with ``gate="threat"``), clipped."""
    if gate not in RESIDUAL_GATES:  # the env's gates (--residual-gate), here on the correction alone
        raise ValueError(f"base gate must be one of {RESIDUAL_GATES}, got {gate!r}")
    step = scale * np.clip(correction, -1.0, 1.0)
    if gate == "threat":
        step = step * (1.0 - np.asarray(obs, dtype=np.float32)[:, E_UAV_COLUMN])[:, None]
    return np.clip(base + step, -1.0, 1.0).astype(np.float32)


def base_files(folder: str | Path) -> Path:
    """``folder`` if it holds a base's safe files and was not itself trained on a base; else ValueError."""
    folder = Path(folder)
    missing = [name for name in BASE_FILES if not (folder / name).is_file()]
    if missing:
        raise ValueError(f"--base {folder}: not a trained model's folder (missing {', '.join(missing)})")
    if (folder / BASE_DIR).exists():
        raise ValueError(f"--base {folder}: trained on a base itself; give its base or a model without one")
    return folder


def base_flight(folder: Path, action_repeat: int) -> dict:
    """The base's ``"flight"`` (config.json), checked, with the rate it is flown at (the flight's,
    else the base's trained ``action_repeat``, as the harness flies it), and ``{}`` without one;
    ``ValueError`` when that rate is not ``action_repeat``, this run's (the learner decides with it)."""
    cfg = read_json(folder / "config.json")
    flight = flight_options(cfg, folder / "config.json")
    if not flight:
        return {}
    repeat = flight_rate(cfg, flight)
    if repeat != action_repeat:
        raise ValueError(
            f"--base {folder}: flown with action_repeat {repeat} (its flight); give --action-repeat {repeat}"
        )
    return {**flight, "action_repeat": repeat}


class ShieldedRows:
    """``shield(obs, actions) -> actions`` over the slots of a batched training VecEnv: each
    ``FieldBatch`` part (a tier of a mix) filtered by ``ewf_env.core.shield.BarrierShield`` on its own
    ranges and observation layout, as the harness flies each field."""

    def __init__(self, venv, name: str) -> None:
        parts = getattr(venv, "parts", [venv])
        if not all(hasattr(p, "core") and hasattr(p, "num_envs") for p in parts):
            raise ValueError(f"a base flown behind a {name} shield trains on --stepping batch with --subproc 1")
        self.spans, start = [], 0
        for p in parts:  # core.sc: what a FieldBatch's fields share (check_batch refuses others)
            self.spans.append((slice(start, start + p.num_envs), p, BarrierShield(name, p.core.sc)))
            start += p.num_envs

    def __call__(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        out = np.empty_like(actions)
        for rows, part, shield in self.spans:
            out[rows] = shield(part.core.layout, obs[rows], actions[rows])
        return out


def check_observation(folder: Path, observation: dict) -> None:
    """The base must see the observations this run's envs give (config.json's ``"observation"``)."""
    have = read_json(folder / "config.json").get("observation", {})
    if have != observation:
        raise ValueError(f"--base {folder}: trained on observations {have}, this run's are {observation}")


class FrozenActor:
    """A model folder's deterministic residual on raw observations (its statistics applied): the
    one way a base flies, in training (``OnBase``) and in the harness (``ResidualModelPolicy``)."""

    def __init__(self, folder: str | Path) -> None:
        folder = base_files(folder)
        self.actor = policy_file.Actor(policy_file.PolicyFile(folder / "model.json"))
        self.stats = read_stats(folder / "vecnormalize.json")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        return np.clip(self.actor(self.stats.normalize_obs(np.asarray(obs, dtype=np.float32))), -1.0, 1.0)


class OnBase(VecEnvWrapper):
    """The learner's actions as corrections of at most ``scale`` on a frozen base (module
    docstring), the composed residual filtered by the barriers ``shield`` names (if any)."""

    def __init__(self, venv, folder: str | Path, scale: float, gate: str = "none", shield: str | None = None) -> None:
        super().__init__(venv)
        self.base, self.scale, self.gate, self.obs = FrozenActor(folder), float(scale), gate, None
        self.shield = None if shield is None else ShieldedRows(venv, shield)

    def reset(self):
        self.obs = self.venv.reset()
        return self.obs

    def step_async(self, actions: np.ndarray) -> None:
        residual = compose(self.base(self.obs), actions, self.scale, self.obs, self.gate)
        self.venv.step_async(residual if self.shield is None else self.shield(self.obs, residual))

    def step_wait(self):
        self.obs, rewards, dones, infos = self.venv.step_wait()  # after an auto-reset: the new episode's
        return self.obs, rewards, dones, infos


def copy_base(folder: str | Path, out: Path) -> Path:
    """The base's files into ``out/base/`` (a run flies from its own folder alone)."""
    dest = out / BASE_DIR
    dest.mkdir(parents=True, exist_ok=True)
    if Path(folder).resolve() != dest.resolve():
        for name in BASE_FILES:
            shutil.copyfile(Path(folder) / name, dest / name)
    return dest


def learner_view(venv, cfg, base: Path | None, flight: dict | None = None):
    """``venv`` as the learner sees it, in training and validation alike: its actions a correction
    on ``base`` (with ``--base``) flown as the base's ``flight`` says (``base_flight``), its rewards
    with ``--success-bonus`` (``training.shaping``)."""
    from .shaping import SuccessBonus

    if base is not None:
        venv = OnBase(venv, base, cfg.base_scale, cfg.base_gate, (flight or {}).get("shield"))
    return venv if cfg.success_bonus == 0 else SuccessBonus(venv, cfg.success_bonus)
