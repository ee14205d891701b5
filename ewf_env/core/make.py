"""The three PettingZoo views of the formation env, as PettingZoo's own env modules name them."""

from __future__ import annotations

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
