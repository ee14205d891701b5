"""VecNormalize statistics in a file that cannot run code: ``vecnormalize.json``.

SB3 saves ``VecNormalize`` by pickling it (``vecnormalize.pkl``), and unpickling a file runs
whatever code it names: a pickle is as trusted as a script. ``train.py`` therefore writes, beside
every ``*vecnormalize*.pkl`` (run folder, ``best/``, checkpoints), the same statistics as JSON
(same name, ``.json``), and ``baselines.learned`` and ``train.py --resume`` read the JSON; the
pickle stays for readers that expect it (``VecNormalize.load``). The JSON (``FORMAT``, version 1)::

    {"format": "ewf_env.vecnormalize", "version": 1,
     "norm_obs": true, "norm_reward": true,      # what VecNormalize normalised
     "clip_obs": 10.0, "clip_reward": 10.0,      # clip of normalised observations / rewards
     "epsilon": 1e-08, "gamma": 0.99,            # sqrt(var + epsilon); the return's discount
     "obs_rms": {"mean": [...], "var": [...], "count": 123.0},   # per observation component
     "ret_rms": {"mean": 0.1, "var": 2.3, "count": 123.0}}       # the discounted return

Floats are written with ``repr`` (exact for float64), so ``NormalizationStats.normalize_obs``
gives bit for bit what the ``VecNormalize`` gave. Reading needs numpy only; ``to_vecnormalize``
(and pickles) need Stable-Baselines3. Convert old folders with
``python -m ewf_env.training.stats PATH/vecnormalize.pkl ...`` (trusted pickles only).

Every reading error names the file (``FileNotFoundError``, or ``ValueError`` for a corrupt one).
A pickle is read only when asked (``trust=True``); otherwise ``training.files.UntrustedFileError``.
"""

from __future__ import annotations

import json
import math
import pickle
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .files import atomic_path, convert_main, refuse_untrusted, write_text

FORMAT, VERSION = "ewf_env.vecnormalize", 1
PICKLE_NAME, SAFE_NAME = "vecnormalize.pkl", "vecnormalize.json"


def safe_path(path: str | Path) -> Path:
    """The JSON statistics written beside a VecNormalize pickle (``X.pkl`` -> ``X.json``)."""
    return Path(path).with_suffix(".json")


@dataclass(frozen=True, eq=False)
class NormalizationStats:
    """What a ``VecNormalize`` applies, as plain numbers (see the module docstring)."""

    obs_mean: np.ndarray
    obs_var: np.ndarray
    obs_count: float
    ret_mean: float
    ret_var: float
    ret_count: float
    clip_obs: float = 10.0
    clip_reward: float = 10.0
    epsilon: float = 1e-8
    gamma: float = 0.99
    norm_obs: bool = True
    norm_reward: bool = True

    def __post_init__(self) -> None:
        """Statistics a model can be flown with: finite means, finite non-negative variances and
        counts, positive clips and epsilon, gamma in (0, 1] (a negative clip flew silently wrong,
        a NaN variance crashed at the first step naming no file)."""
        checks = (
            ("obs_rms mean", np.isfinite(self.obs_mean).all(), "finite"),
            ("obs_rms var", (np.isfinite(self.obs_var) & (self.obs_var >= 0)).all(), "finite and >= 0"),
            ("ret_rms mean", math.isfinite(self.ret_mean), "finite"),
            ("ret_rms var", math.isfinite(self.ret_var) and self.ret_var >= 0, "finite and >= 0"),
            ("counts", all(math.isfinite(c) and c >= 0 for c in (self.obs_count, self.ret_count)), "finite and >= 0"),
            ("clip_obs", math.isfinite(self.clip_obs) and self.clip_obs > 0, "finite and > 0"),
            ("clip_reward", math.isfinite(self.clip_reward) and self.clip_reward > 0, "finite and > 0"),
            ("epsilon", math.isfinite(self.epsilon) and self.epsilon > 0, "finite and > 0"),
            ("gamma", 0 < self.gamma <= 1, "in (0, 1]"),
        )
        for name, ok, allowed in checks:
            if not ok:
                raise ValueError(f"{name} must be {allowed}")

    def normalize_obs(self, obs: np.ndarray) -> np.ndarray:
        """As ``VecNormalize.normalize_obs``: clip((obs - mean) / sqrt(var + eps)), float32."""
        if not self.norm_obs:
            return np.asarray(obs)
        z = (np.asarray(obs) - self.obs_mean) / np.sqrt(self.obs_var + self.epsilon)
        return np.clip(z, -self.clip_obs, self.clip_obs).astype(np.float32)

    def normalize_reward(self, reward: np.ndarray) -> np.ndarray:
        """As ``VecNormalize.normalize_reward``: clip(r / sqrt(return var + eps)), float32."""
        reward = np.asarray(reward)
        if self.norm_reward:
            reward = np.clip(reward / np.sqrt(self.ret_var + self.epsilon), -self.clip_reward, self.clip_reward)
        return reward.astype(np.float32)

    def to_dict(self) -> dict[str, Any]:
        return {
            "format": FORMAT,
            "version": VERSION,
            "norm_obs": bool(self.norm_obs),
            "norm_reward": bool(self.norm_reward),
            "clip_obs": float(self.clip_obs),
            "clip_reward": float(self.clip_reward),
            "epsilon": float(self.epsilon),
            "gamma": float(self.gamma),
            "obs_rms": {"mean": self.obs_mean.tolist(), "var": self.obs_var.tolist(), "count": self.obs_count},
            "ret_rms": {"mean": self.ret_mean, "var": self.ret_var, "count": self.ret_count},
        }

    @classmethod
    def from_dict(cls, d: Any, source: str | Path = "<dict>") -> NormalizationStats:
        """Checked: a ``ValueError`` naming ``source`` for anything that is not version-1 statistics."""
        try:
            if not isinstance(d, dict) or d.get("format") != FORMAT:
                raise ValueError(f'not {FORMAT} statistics (no "format": "{FORMAT}")')
            if d.get("version") != VERSION:
                raise ValueError(f"version {d.get('version')!r}, this reader knows {VERSION}")
            obs, ret = d["obs_rms"], d["ret_rms"]
            mean, var = np.asarray(obs["mean"], dtype=np.float64), np.asarray(obs["var"], dtype=np.float64)
            if mean.ndim != 1 or mean.shape != var.shape:
                raise ValueError(
                    f"obs_rms mean and var must be vectors of one length, got {mean.shape} and {var.shape}"
                )
            flags = {k: d[k] for k in ("norm_obs", "norm_reward")}
            if not all(isinstance(v, bool) for v in flags.values()):
                raise ValueError(f"norm_obs and norm_reward must be true or false, got {flags}")
            return cls(
                mean,
                var,
                float(obs["count"]),
                float(ret["mean"]),
                float(ret["var"]),
                float(ret["count"]),
                clip_obs=float(d["clip_obs"]),
                clip_reward=float(d["clip_reward"]),
                epsilon=float(d["epsilon"]),
                gamma=float(d["gamma"]),
                **flags,
            )
        except (KeyError, TypeError, ValueError) as exc:
            what = f"missing key {exc}" if isinstance(exc, KeyError) else str(exc)
            raise ValueError(f"{source}: invalid VecNormalize statistics: {what}") from None

    @classmethod
    def from_vecnormalize(cls, vn: Any, source: str | Path = "VecNormalize") -> NormalizationStats:
        """The statistics of a ``VecNormalize`` (one Box observation; dict observations are not supported)."""
        rms = getattr(vn, "obs_rms", None)
        if rms is None or isinstance(rms, dict) or not hasattr(vn, "ret_rms"):
            raise ValueError(f"{source}: not the VecNormalize of a Box observation (got {type(vn).__name__})")
        return cls(
            np.array(rms.mean, dtype=np.float64).reshape(-1),
            np.array(rms.var, dtype=np.float64).reshape(-1),
            float(rms.count),
            float(vn.ret_rms.mean),
            float(vn.ret_rms.var),
            float(vn.ret_rms.count),
            clip_obs=float(vn.clip_obs),
            clip_reward=float(vn.clip_reward),
            epsilon=float(vn.epsilon),
            gamma=float(vn.gamma),
            norm_obs=bool(vn.norm_obs),
            norm_reward=bool(vn.norm_reward),
        )

    def to_vecnormalize(self, venv, training: bool = True, source: str | Path = "statistics"):
        """A ``VecNormalize`` around ``venv`` holding these statistics (needs Stable-Baselines3)."""
        from .optional import train_extra

        with train_extra("NormalizationStats.to_vecnormalize"):
            from stable_baselines3.common.vec_env import VecNormalize

        shape = tuple(venv.observation_space.shape or ())
        if shape != self.obs_mean.shape:
            raise ValueError(
                f"{source}: statistics of observations of shape {self.obs_mean.shape}, the env's are {shape}"
            )
        vn = VecNormalize(
            venv,
            training=training,
            norm_obs=self.norm_obs,
            norm_reward=self.norm_reward,
            clip_obs=self.clip_obs,
            clip_reward=self.clip_reward,
            gamma=self.gamma,
            epsilon=self.epsilon,
        )
        vn.obs_rms.mean, vn.obs_rms.var, vn.obs_rms.count = self.obs_mean.copy(), self.obs_var.copy(), self.obs_count
        vn.ret_rms.mean, vn.ret_rms.var = np.float64(self.ret_mean), np.float64(self.ret_var)
        vn.ret_rms.count = self.ret_count
        return vn


def write_json(stats: NormalizationStats, path: str | Path) -> Path:
    return write_text(path, json.dumps(stats.to_dict(), indent=1) + "\n")


def read_json(path: str | Path) -> NormalizationStats:
    """Statistics from a ``vecnormalize.json`` (no code runs)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no VecNormalize statistics at {path}")
    try:
        d = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise ValueError(f"{path}: not a JSON file ({exc})") from None
    return NormalizationStats.from_dict(d, path)


def read_pickle(path: str | Path, warn: bool = True) -> NormalizationStats:
    """Statistics from a ``VecNormalize.save`` pickle. Unpickling runs code: trusted files only."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no VecNormalize statistics at {path}")
    if warn:
        warnings.warn(
            f"{path}: reading a pickle, which runs code: load it only from a trusted source "
            f"(python -m ewf_env.training.stats {path} writes {safe_path(path).name}, read instead)",
            UserWarning,
            stacklevel=3,
        )
    try:
        with open(path, "rb") as fh:
            vn = pickle.load(fh)
    except ModuleNotFoundError as exc:
        from .optional import TRAIN_MODULES, missing_train_extra

        if (exc.name or "").split(".")[0] in TRAIN_MODULES:
            raise missing_train_extra(exc, f"reading {path}") from exc
        raise ValueError(f"{path}: not a readable VecNormalize pickle ({exc})") from None
    except Exception as exc:  # a corrupt pickle raises anything: UnpicklingError, EOFError, ValueError, ...
        raise ValueError(f"{path}: not a readable VecNormalize pickle ({type(exc).__name__}: {exc})") from None
    return NormalizationStats.from_vecnormalize(vn, path)


def read_stats(path: str | Path, trust: bool = False) -> NormalizationStats:
    """``X.json``, or for ``X.pkl`` the ``X.json`` beside it when there is one, else the pickle:
    only with ``trust=True`` (unpickling runs code; warned), ``UntrustedFileError`` otherwise."""
    path = Path(path)
    if path.suffix == ".json" or safe_path(path).is_file():
        return read_json(safe_path(path))
    if not path.is_file():
        raise FileNotFoundError(f"no VecNormalize statistics at {safe_path(path)} (or {path.name})")
    if not trust:
        raise refuse_untrusted(path, "a VecNormalize pickle")
    return read_pickle(path)


def save_vecnormalize(vn, pkl_path: str | Path) -> tuple[Path, Path]:
    """``vn.save(X.pkl)`` (for SB3's ``VecNormalize.load``) and the same statistics as ``X.json``."""
    pkl_path = Path(pkl_path)
    with atomic_path(pkl_path) as tmp:
        vn.save(str(tmp))
    return pkl_path, write_json(NormalizationStats.from_vecnormalize(vn), safe_path(pkl_path))


def load_vecnormalize(path: str | Path, venv, training: bool = True, trust: bool = False):
    """A ``VecNormalize`` around ``venv`` from ``read_stats(path, trust)`` (JSON preferred)."""
    return read_stats(path, trust).to_vecnormalize(venv, training=training, source=path)


def convert(pkl_path: str | Path) -> Path:
    """Write ``X.json`` beside the trusted pickle ``X.pkl``; the JSON reads back to equal numbers."""
    stats = read_pickle(pkl_path, warn=False)
    out = write_json(stats, safe_path(pkl_path))
    back = read_json(out)
    if not (
        np.array_equal(back.obs_mean, stats.obs_mean, equal_nan=True)
        and np.array_equal(back.obs_var, stats.obs_var, equal_nan=True)
    ):
        raise ValueError(f"{out}: does not read back to the statistics of {pkl_path}")
    return out


if __name__ == "__main__":
    raise SystemExit(
        convert_main(
            convert,
            "usage: python -m ewf_env.training.stats VECNORMALIZE.pkl ...  (writes VECNORMALIZE.json beside "
            "each; unpickles them, so trusted files only)",
        )
    )
