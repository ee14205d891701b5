"""ewf-env: multi-UAV formation flight with collision avoidance (Kang, Choi and Kim) in pybullet.

    from ewf_env import parallel_env
    env = parallel_env(scenario="paper")           # a PettingZoo ParallelEnv
    obs, infos = env.reset(seed=0)

``env()`` gives the AEC version (order-enforced), ``raw_env()`` the unwrapped AEC version, and
``pettingzoo.make("parallel", "ewf/Formation-v0")`` goes through PettingZoo's registry.
"""

from __future__ import annotations

from typing import Any

from pettingzoo.utils import OrderEnforcingWrapper, parallel_to_aec

from .formation_env import REWARD_TERMS, EWFFormationEnv
from .expert import EWFExpert
from .scenario import Scenario, ScenarioError, load_scenario, scenario_names

__version__ = "0.1.0"


def parallel_env(scenario: Any = "paper", **kwargs: Any) -> EWFFormationEnv:
    """The native ParallelEnv; ``kwargs`` are ``render_mode``, ``max_cycles`` or scenario fields."""
    return EWFFormationEnv(scenario, **kwargs)


def raw_env(scenario: Any = "paper", **kwargs: Any):
    """The AEC view of ``parallel_env`` without the order-enforcing wrapper."""
    return parallel_to_aec(parallel_env(scenario, **kwargs))


def env(scenario: Any = "paper", **kwargs: Any):
    """The AEC view of ``parallel_env``, order-enforced, as PettingZoo's own ``env()`` functions."""
    return OrderEnforcingWrapper(raw_env(scenario, **kwargs))


def _register() -> None:
    try:
        import pettingzoo
        from pettingzoo import register
    except ImportError:  # PettingZoo < 1.27 has no registry
        return
    try:
        pettingzoo.spec("parallel", "ewf/Formation-v0")
    except Exception:
        register("parallel", "ewf/Formation-v0", entry_point="ewf_env:parallel_env")
        register("aec", "ewf/Formation-v0", entry_point="ewf_env:env")


_register()

__all__ = [
    "EWFExpert",
    "EWFFormationEnv",
    "REWARD_TERMS",
    "Scenario",
    "ScenarioError",
    "env",
    "load_scenario",
    "parallel_env",
    "raw_env",
    "scenario_names",
]
