"""A trained residual policy (Stable-Baselines3) behind the same interface as the scripted baselines.

torch (and safetensors) are imported inside ``ResidualModelPolicy`` only, so ``baselines`` and
``ewf_env`` work without them (install the ``train`` extra to load models; the error says how).

**Trust.** By default nothing read here can run code: the model is read from ``model.json`` +
``model.safetensors`` (``ewf_env.training.policy_file``, acting as SB3's ``predict`` does, bit for
bit, without Stable-Baselines3), the statistics from ``vecnormalize.json``
(``ewf_env.training.stats``) and the run's ``config.json``. An SB3 ``model.zip`` or a
``vecnormalize.pkl`` holds pickled data, which runs code when read: they are read only with
``trust=True`` (``--trust-model`` in the harness), otherwise ``UntrustedFileError`` says how to
convert them. Every loading error names the file.
"""

from __future__ import annotations

import hashlib
import json
import math
import warnings
from pathlib import Path

import numpy as np

from ewf_env.core.assets import assets_dir
from ewf_env.core.shield import BarrierShield, flight_options, flight_rate
from ewf_env.core.wrappers import HoldSchedule
from ewf_env.guidance.dynamics import wrap_angle
from ewf_env.training import on_base, policy_file
from ewf_env.training.config import TrainConfig
from ewf_env.training.files import refuse_untrusted

from .base import ObservationPolicy

MODEL_NAME = "model"  # model.json + model.safetensors (training.policy_file); model.zip for SB3
VECNORMALIZE_FILE = "vecnormalize.pkl"  # SB3's pickle, read only where the JSON is missing, if trusted
VECNORMALIZE_JSON = "vecnormalize.json"  # the same statistics, safe to read (ewf_env.training.stats)
CONFIG_FILE = "config.json"  # written by train.py beside the model
SHIPPED_MODEL_DIR = assets_dir() / "models"


def shipped_models() -> list[str]:
    """Names of the models shipped as package data (``assets/models/<name>/``), usable as
    ``residual:<name>`` from anywhere, an installed wheel included."""
    return sorted(p.parent.name for p in SHIPPED_MODEL_DIR.glob(f"*/{MODEL_NAME}.json"))


def _model_file(path: Path) -> Path:
    """The model's stem ``X`` (``X.json`` + ``X.safetensors``, or the SB3 ``X.zip``): ``path`` is
    ``X`` with or without a suffix, a folder holding ``model.*``, or a shipped model's name."""
    if not path.exists() and len(path.parts) == 1 and (SHIPPED_MODEL_DIR / path.name).is_dir():
        path = SHIPPED_MODEL_DIR / path.name  # a shipped model by name
    if path.is_dir():
        path = path / MODEL_NAME
    path = policy_file.stem(path)
    if not (policy_file.exists(path) or path.with_suffix(".zip").is_file()):
        raise FileNotFoundError(
            f"no model at {path} ({MODEL_NAME}.json + .safetensors, or an SB3 .zip; shipped models, "
            f"by name: {', '.join(shipped_models())})"
        )
    return path


def model_observation(path: str | Path) -> dict:
    """The scenario fields a model needs in every env it flies: config.json's ``"observation"``
    (``observation_frame``, ``k_neighbours``, ``k_obstacles``, ``n_rays``, ``residual_gate``, ...;
    written by ``train.py``), without ``reward_profile`` (rewards do not enter acting). Models
    saved before the key existed give {}: they were trained on the default (inertial) layout."""
    folder = _model_file(Path(path)).parent
    obs = _train_config(folder).get("observation", {})
    if not isinstance(obs, dict):
        raise ValueError(f"{folder / CONFIG_FILE}: 'observation' must be a dict")
    return {k: v for k, v in obs.items() if k != "reward_profile"}


def model_env(scenario, path: str | Path, **overrides):
    """A residual-mode ``EWFFormationEnv`` on ``scenario`` (a name, path, dict or Scenario) with
    the observation fields the model at ``path`` was trained with; ``overrides`` win over them."""
    from ewf_env.core.formation_env import EWFFormationEnv

    return EWFFormationEnv(scenario, **{"action_mode": "residual", **model_observation(path), **overrides})


def _train_config(folder: Path) -> dict:
    path = folder / CONFIG_FILE
    if not path.exists():
        return {}
    try:
        with open(path, encoding="utf-8") as fh:
            cfg = json.load(fh)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a JSON file ({exc})") from None
    if not isinstance(cfg, dict):
        raise ValueError(f"{path}: a run's config.json is a JSON object of train.py options")
    TrainConfig.from_dict(cfg, path)  # every option in its range (action_repeat 2.7 or 1e9 flew before)
    return cfg


def _refuse_bare_checkpoint(model: Path) -> None:
    """A model without config.json beside it, inside a run flown on a base or behind a shield
    (``RUN/checkpoints/N``), would fly without them: ``ValueError`` naming what to copy."""
    if (model.parent / CONFIG_FILE).exists():
        return
    for run in (model.parent.parent, model.parent.parent.parent):
        cfg = _train_config(run) if (run / CONFIG_FILE).is_file() else {}
        if cfg.get("base") is not None or cfg.get("flight"):
            raise ValueError(
                f"{model}: no {CONFIG_FILE} beside it, inside {run}, which is flown on a base or behind a shield: "
                f"copy {run / CONFIG_FILE} (and the run's {on_base.BASE_DIR}/) beside the model to fly it"
            )


def _base_folder(folder: Path) -> Path:
    """The frozen base of a model trained with ``--base``: ``base/`` in its run's folder (the model's
    own, or for ``RUN/best`` and ``RUN/checkpoints/N`` the run's)."""
    for run in (folder, folder.parent, folder.parent.parent):
        if (run / on_base.BASE_DIR).is_dir():
            return run / on_base.BASE_DIR
    raise FileNotFoundError(
        f"{folder / CONFIG_FILE} names a base (train.py --base), but no {on_base.BASE_DIR}/ is beside it"
    )


def _stats_file(folder: Path) -> Path | None:
    """``vecnormalize.json`` in ``folder``, else ``vecnormalize.pkl``, else None."""
    for name in (VECNORMALIZE_JSON, VECNORMALIZE_FILE):
        if (folder / name).exists():
            return folder / name
    return None


def model_files(path: str | Path) -> list[Path]:
    """Every file the model at ``path`` is flown from: the model, its statistics and config.json
    beside it, and a ``--base`` run's frozen base."""
    stem = _model_file(Path(path))
    folder = stem.parent
    names = [stem.with_suffix(s) for s in (".json", ".safetensors", ".zip")]
    names += [folder / n for n in (CONFIG_FILE, VECNORMALIZE_JSON, VECNORMALIZE_FILE)]
    if _train_config(folder).get("base") is not None:
        names += sorted(_base_folder(folder).rglob("*"))
    return [p for p in names if p.is_file()]


def model_digest(path: str | Path) -> str:
    """SHA-256 over the names and bytes of ``model_files(path)``: what the harness pins at the start
    of a run, so that a model replaced mid-run is refused instead of flying part of its row."""
    h = hashlib.sha256()
    for f in model_files(path):
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()


class ModelChangedError(ValueError):
    """The model's files are not those a harness run pinned when it started."""


class ResidualModelPolicy(ObservationPolicy):
    """A PPO (or SAC) model's deterministic residual actions: SB3's ``predict(normalised obs, deterministic=True)``.

    Args:
        env: a residual-mode env (``action_mode="residual"``): the model's actions are residuals on
            the env's EWF expert, so any other mode raises ``ValueError``.
        path: the model saved by ``train.py`` (``X.json`` + ``X.safetensors``, suffix optional), a
            folder holding ``model.*``, or a shipped model's name (``shipped_models()``).
        vecnormalize: observation statistics. ``"auto"`` (default) loads ``vecnormalize.json``
            beside the model, or where there is none ``vecnormalize.pkl`` (warning: a pickle
            runs code when read, load it only from a trusted source; ``python -m
            ewf_env.training.stats PKL`` writes the JSON), or raw observations if neither exists.
            A path loads that file (it must exist; for ``X.pkl`` the ``X.json`` beside it if
            there is one); None uses raw observations. Only observations are normalised (with
            the saved clip); rewards do not enter acting.
        device: torch device for a trusted SB3 ``.zip`` (the safe format flies on the CPU).
        trust: read an SB3 ``X.zip`` where no ``X.json`` is beside it, and a ``vecnormalize.pkl``
            where no JSON is: both unpickle, which runs whatever code the file names. Without it
            they raise ``UntrustedFileError`` (a ``ValueError``) naming the converter.
        pin: a ``model_digest`` the files must still have once read (the harness's pin of the
            run); otherwise ``ModelChangedError``. ``self.digest`` is theirs, taken after loading.

    A missing model or statistics file raises ``FileNotFoundError``, a corrupt one ``ValueError``,
    both naming the file; without torch a ``ModuleNotFoundError`` says what to install.

    The model's observation and action shapes must match the env's (size of ``env.layout`` and
    (2,)). Actions are clipped to [-1, 1] and returned as float32. A model trained with
    ``train.py --action-repeat k`` (``"action_repeat"`` in config.json) gets a new action every
    k-th step of the env's clock and holds it in between, as in training. config.json's
    ``"flight"`` may say otherwise, and put a barrier shield on the model's command
    (``ewf_env.core.shield``).

    ``config.json`` beside the model (written by ``train.py``), if present, gives the algorithm
    (``"algo"``: ppo or sac; without it PPO) and the residual scales the model was trained with
    (``resolved.residual_heading_scale`` / ``residual_speed_scale``). When they differ from the
    env's, actions are rescaled so that the env flies the command the model meant:
    ``a_env = a_model * trained_scale / env_scale`` (a model trained with scale 0 gives exactly 0,
    the expert). Where that needs more than [-1, 1] the action is clipped (warned once, at load);
    an env scale of 0 under a model trained with a non-zero scale raises ``ValueError``.
    """

    name = "residual"
    rows_independent = False  # a torch matrix product over another batch size rounds differently

    def __init__(
        self,
        env,
        path: str | Path,
        vecnormalize: str | Path | None = "auto",
        device: str = "cpu",
        trust: bool = False,
        pin: str | None = None,
    ) -> None:
        super().__init__(env)
        if self.mode != "residual":
            raise ValueError(f"ResidualModelPolicy needs an env with action_mode='residual', got {self.mode!r}")
        self.path = _model_file(Path(path))
        self.config = _train_config(self.path.parent)
        _refuse_bare_checkpoint(self.path)
        algo = str(self.config.get("algo", "ppo")).lower()
        if algo not in ("ppo", "sac"):
            raise ValueError(f"{self.path.parent / CONFIG_FILE}: unknown algo {algo!r}")
        sc = self.env.scenario
        for key, want in self.config.get("observation", {}).items():
            if key == "reward_profile":
                continue
            have = sc.neighbours if key == "k_neighbours" else getattr(sc, key, None)
            if have != want:
                raise ValueError(
                    f"model {self.path} was trained with {key}={want!r}; this env has {key}={have!r}: "
                    "build the env with baselines.learned.model_env(scenario, path)"
                )
        self.trust = trust
        self.actor, obs_shape, act_shape = self._load_actor(algo, device)
        self.action_gain = self._action_gain()
        if obs_shape != (self.layout.size,) or act_shape != (2,):
            raise ValueError(
                f"model {self.path} has observation shape {obs_shape} and action shape {act_shape}; "
                f"this env needs ({self.layout.size},) and (2,)"
            )
        self.observation_shape = obs_shape
        if vecnormalize == "auto":
            vecnormalize = _stats_file(self.path.parent)
        self.normaliser = None if vecnormalize is None else self._load_normaliser(Path(vecnormalize))
        self.base, self.base_scale = None, float(self.config.get("base_scale") or 0.0)
        self.base_gate = self.config.get("base_gate", "none")
        if self.config.get("base") is not None:  # trained with --base: a correction on a frozen base
            self.base = on_base.FrozenActor(_base_folder(self.path.parent))
        flight = flight_options(self.config, self.path.parent / CONFIG_FILE)
        self.action_repeat = flight_rate(self.config, flight)
        self.shield = None if flight.get("shield") is None else BarrierShield(flight["shield"], sc)
        self._schedule = HoldSchedule(self.action_repeat)
        self._held: dict[str, np.ndarray] = {}
        self.digest = model_digest(self.path)  # after reading: a file replaced meanwhile shows here
        if pin is not None and self.digest != pin:
            raise ModelChangedError(
                f"model {self.path} changed after the run started (files {self.digest[:12]}, pinned "
                f"{pin[:12]}): a row flown by two models is refused; fly it again into a new --out"
            )

    def _load_actor(self, algo: str, device: str):
        """(actions of normalised observations, observation shape, action shape): from the safe
        files, or from a trusted SB3 zip (the only path that needs Stable-Baselines3)."""
        if policy_file.exists(self.path):
            pf = policy_file.PolicyFile(self.path)
            if "algo" in self.config and pf.spec["algo"] != algo:
                raise ValueError(
                    f"{pf.json_path}: a {pf.spec['algo']} model; {self.path.parent / CONFIG_FILE} says {algo}"
                )
            return policy_file.Actor(pf), (pf.spec["observation_size"],), (pf.spec["action_size"],)
        zip_path = self.path.with_suffix(".zip")
        if not self.trust:
            raise refuse_untrusted(zip_path, "an SB3 model .zip")
        from ewf_env.training.optional import train_extra

        with train_extra("a residual policy from an SB3 .zip"):
            from stable_baselines3 import PPO, SAC
        warnings.warn(f"{zip_path}: unpickling a trusted SB3 model (trust=True)", UserWarning, stacklevel=3)
        try:
            model = (SAC if algo == "sac" else PPO).load(str(zip_path), device=device)
        except Exception as exc:  # a corrupt zip raises anything: BadZipFile, KeyError, JSON or pickle errors
            raise ValueError(
                f"{zip_path}: not a readable SB3 {algo.upper()} model ({type(exc).__name__}: {exc})"
            ) from None
        shapes = tuple(model.observation_space.shape or ()), tuple(model.action_space.shape or ())
        return (lambda obs: model.predict(obs, deterministic=True)[0]), *shapes

    def _action_gain(self) -> np.ndarray:
        """Per-component factor from the model's residual units to this env's."""
        trained = self.config.get("resolved", {})
        gain = np.ones(2)
        for c, (key, env_scale) in enumerate(
            (("residual_heading_scale", self.heading_scale), ("residual_speed_scale", self.speed_scale))
        ):
            if key not in trained:
                continue
            t = float(trained[key])
            if math.isclose(t, env_scale, rel_tol=1e-12, abs_tol=0.0):
                continue
            if env_scale == 0.0:
                raise ValueError(
                    f"model {self.path} was trained with {key}={t:g}; this env has {key}=0 and cannot fly its residual"
                )
            gain[c] = t / env_scale
        if np.any(gain > 1.0):
            warnings.warn(
                f"model {self.path} was trained with larger residual scales than this env's "
                f"(gain {gain.tolist()}): residuals beyond the env's range are clipped",
                stacklevel=3,
            )
        return gain

    def _load_normaliser(self, stats: Path):
        """The statistics as ``ewf_env.training.stats.NormalizationStats`` (JSON preferred)."""
        from ewf_env.training.stats import read_stats

        normaliser = read_stats(stats, trust=self.trust)
        shape = self.observation_shape
        if normaliser.obs_mean.shape != shape:
            raise ValueError(
                f"{stats}: statistics of observations of shape {normaliser.obs_mean.shape}; "
                f"model {self.path} has {shape}"
            )
        return normaliser

    def normalise(self, obs: np.ndarray) -> np.ndarray:
        """Observations (N, size) as the model saw them in training."""
        obs = np.asarray(obs, dtype=np.float32)
        return obs if self.normaliser is None else self.normaliser.normalize_obs(obs).astype(np.float32)

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """As trained: with ``action_repeat`` k (config.json) a decision held for k env steps, by
        ``ewf_env.core.wrappers.HoldSchedule``, the rule ``ActionRepeat`` follows in training."""
        if self._schedule.due(self.env.field.t, observations) or not set(observations) <= set(self._held):
            self._held = super().act(observations)
        return {a: self._held[a] for a in observations}

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.atleast_2d(obs)  # not cast to float64 as ObservationPolicy's: the shield reads them as given
        return self.finish(obs, self.decide(obs))

    def decide(self, obs: np.ndarray) -> np.ndarray:
        """The model's residuals for ``obs`` (N, size), before the shield (if any)."""
        obs = np.atleast_2d(obs)
        actions = self.actor(self.normalise(obs))
        actions = np.clip(np.asarray(actions, dtype=np.float64).reshape(obs.shape[0], 2), -1.0, 1.0)
        if self.base is not None:  # as in training (ewf_env.training.on_base.OnBase)
            actions = on_base.compose(self.base(obs), actions.astype(np.float32), self.base_scale, obs, self.base_gate)
        if np.any(self.action_gain != 1.0):
            actions = np.clip(actions * self.action_gain, -1.0, 1.0)
        return actions.astype(np.float32)

    def finish(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """``actions`` through the shield, if the model has one; each row on its own, so the
        harness calls this once for the rows of every field (``analysis.rollout.run_episodes``)."""
        if self.shield is None:
            return np.asarray(actions, dtype=np.float32)
        return self.shield(self.layout, np.atleast_2d(obs), actions)

    def commands(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The (heading, speed) commands the env flies for these observations: expert + residual
        (inertial layout, no gate: the other cases need the env's state, not just observations)."""
        obs = np.atleast_2d(np.asarray(obs, dtype=float))
        if self.layout.frame != "inertial" or self.env.scenario.residual_gate != "none":
            raise NotImplementedError(
                "commands() reads inertial observations of an ungated env; "
                "use act() and the env's infos['heading_cmd'] otherwise"
            )
        a = self.act_batch(obs).astype(float)
        e = self.layout.slices["expert"].start
        heading = wrap_angle(np.arctan2(obs[:, e + 1], obs[:, e]) + self.heading_scale * a[:, 0])
        speed = np.clip(obs[:, e + 2] + self.speed_scale * a[:, 1], self.v_min, self.v_max)
        return heading, speed

    def command(self, p):
        raise NotImplementedError("ResidualModelPolicy acts on raw observations: use act, act_batch or commands")

    def __repr__(self) -> str:
        return f"ResidualModelPolicy({str(self.path)!r}, normalised={self.normaliser is not None})"
