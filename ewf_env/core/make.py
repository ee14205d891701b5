"""The three PettingZoo views of the formation env, as PettingZoo's own env modules name them."""

from __future__ import annotations

import warnings
from typing import Any

from pettingzoo.utils import OrderEnforcingWrapper, parallel_to_aec

from .formation_env import EWFFormationEnv


def parallel_env(scenario: Any = "paper", **kwargs: Any) -> EWFFormationEnv:
    """The native ParallelEnv; ``kwargs`` are ``render_mode``, ``max_cycles`` or scenario fields."""
    return EWFFormationEnv(scenario, **kwargs)


def raw_env(scenario: Any = "paper", **kwargs: Any):
    """The AEC view of ``parallel_env`` without the order-enforcing wrapper."""
    return parallel_to_aec(parallel_env(scenario, **kwargs))


def env(scenario: Any = "paper", **kwargs: Any):
    """The AEC view of ``parallel_env``, order-enforced, as PettingZoo's own ``env()`` functions."""
    return OrderEnforcingWrapper(raw_env(scenario, **kwargs))


V0_NOTE = (
    "ewf/Formation-v0 is ewf/Formation-v1 since ewf-env 0.2 (the same observations, with finite Box bounds; "
    "reset infos with the step infos' keys): make 'ewf/Formation-v1'"
)


def parallel_env_v0(scenario: Any = "paper", **kwargs: Any) -> EWFFormationEnv:
    """``ewf/Formation-v0``: the v1 env, with a warning (see the env's version history)."""
    warnings.warn(V0_NOTE, FutureWarning, stacklevel=2)
    return parallel_env(scenario, **kwargs)


def env_v0(scenario: Any = "paper", **kwargs: Any):
    """``ewf/Formation-v0`` (AEC): the v1 env, with a warning."""
    warnings.warn(V0_NOTE, FutureWarning, stacklevel=2)
    return env(scenario, **kwargs)
