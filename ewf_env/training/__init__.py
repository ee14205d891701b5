"""Training on the env with Stable-Baselines3 (the library part of ``train.py``).

- ``vec_env``: ``AgentVecEnv``, every UAV a sub-environment of one SB3 VecEnv;
- ``batch_vec_env``: ``BatchAgentVecEnv``, the same contract on one batched core (train.py's default);
- ``subproc``: ``SubprocAgentVecEnv``, several of them in worker processes;
- ``config``: ``TrainConfig``, train.py's typed configuration and command line (round-trips to config.json);
- ``envs``: train.py's training and validation vec envs, and the observation fields of config.json;
- ``algo``: PPO / SAC with the residual-friendly initialisation, ``--resume`` files;
- ``callbacks``: ``StopOnTime``, ``CriticWarmup``, ``TeacherTerm``, ``Checkpoints``, ``PhaseTimer``,
  ``TimedEval``, ``SaveBest``;
- ``stats``: VecNormalize statistics as JSON (``vecnormalize.json``: reading it runs no code);
- ``optional``: the install hint when torch or Stable-Baselines3 is missing;
- ``probe``: the learnability probe's reward; ``diagnostics``: the per-run log and plot;
- ``runlog``: reading a run folder and its learning curve (no SB3 needed);
- ``rllib``: ``train.py --backend rllib``, the same configuration on Ray RLlib (ray imported there only).

Stable-Baselines3 is imported by the modules that need it, on first use of their names here;
``config``, ``stats``, ``optional``, ``runlog`` and ``probe`` work without it.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {
    "AgentVecEnv": "vec_env",
    "BatchAgentVecEnv": "batch_vec_env",
    "formation_success": "vec_env",
    "uav_flags": "vec_env",
    "SubprocAgentVecEnv": "subproc",
    "TrainConfig": "config",
    "NormalizationStats": "stats",
    "require_train": "optional",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = sorted(_LAZY)
