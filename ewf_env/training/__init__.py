"""Training on the env with Stable-Baselines3 (the library part of ``train.py``).

- ``vec_env``: ``AgentVecEnv``, every UAV a sub-environment of one SB3 VecEnv;
- ``subproc``: ``SubprocAgentVecEnv``, several of them in worker processes;
- ``config``: ``TrainConfig``, train.py's typed configuration (round-trips to config.json);
- ``probe``: the learnability probe's reward; ``diagnostics``: the per-run log and plot;
- ``runlog``: reading a run folder (no SB3 needed).

Stable-Baselines3 is imported by the modules that need it, on first use of their names here.
"""

from __future__ import annotations

import importlib
from typing import Any

_LAZY = {"AgentVecEnv": "vec_env", "formation_success": "vec_env", "uav_flags": "vec_env",
         "SubprocAgentVecEnv": "subproc"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = sorted(_LAZY)
