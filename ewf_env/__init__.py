"""ewf-env: multi-UAV formation flight with collision avoidance (Kang, Choi and Kim) in pybullet.

    from ewf_env import parallel_env
    env = parallel_env(scenario="paper")           # a PettingZoo ParallelEnv
    obs, infos = env.reset(seed=0)

``env()`` gives the AEC view (order-enforced), ``raw_env()`` the unwrapped AEC view. After
``import ewf_env``: ``pettingzoo.make("parallel", "ewf/Formation-v1")`` (and ``"aec"``) and
``gymnasium.make("ewf/SingleUAV-v0")`` (one UAV learns, the others fly the expert).

Layers (each imports only the ones above it; ``tests/test_layout.py`` checks):

- ``ewf_env.guidance``: the paper's law, numpy only;
- ``ewf_env.core``: scenario, pybullet world, sensing, observation, rewards, the env and its views;
- ``ewf_env.suite``: seeded tiers of obstacle fields, train/test splits;
- ``ewf_env.analysis``: rollouts, the paper reproduction, figures, readings;
- ``ewf_env.training``: the Stable-Baselines3 adapter and train.py's library part.

The names below are imported on first use, so ``import ewf_env.guidance`` needs numpy alone.
"""

from __future__ import annotations

import importlib
import importlib.abc
import importlib.util
import sys
from typing import Any

__version__ = "0.3.0"

_PUBLIC = {
    "parallel_env": "ewf_env.core.make",
    "env": "ewf_env.core.make",
    "raw_env": "ewf_env.core.make",
    "EWFFormationEnv": "ewf_env.core.formation_env",
    "vector_env": "ewf_env.core.vector",
    "VectorFormationEnv": "ewf_env.core.vector",
    "uav_slot_env": "ewf_env.suite.envs",
    "UAVSlotVectorEnv": "ewf_env.core.vector",
    "REWARD_TERMS": "ewf_env.core.rewards",
    "EWFExpert": "ewf_env.core.expert",
    "Scenario": "ewf_env.core.scenario",
    "ScenarioError": "ewf_env.core.scenario",
    "load_scenario": "ewf_env.core.scenario",
    "scenario_names": "ewf_env.core.scenario",
    "SingleUAVEnv": "ewf_env.core.single_agent",
}


def __getattr__(name: str) -> Any:
    if name in _PUBLIC:
        value = getattr(importlib.import_module(_PUBLIC[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'ewf_env' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(list(globals()) + list(_PUBLIC))


# The module paths of ewf-env 0.1 (one flat package), kept importable: each old name is the new
# module itself (``ewf_env.scenario is ewf_env.core.scenario``). ``paper``, ``readings`` (for
# ``python -m``) and ``sb3`` (split in three) are small files instead.
MOVED_MODULES = {
    f"ewf_env.{old}": f"ewf_env.{new}"
    for old, new in {
        "scenario": "core.scenario",
        "formation_env": "core.formation_env",
        "observation": "core.observation",
        "rewards": "core.rewards",
        "outcome": "core.outcome",
        "sensing": "core.sensing",
        "world": "core.world",
        "render": "core.render",
        "policy": "core.policy",
        "expert": "core.expert",
        "single_agent": "core.single_agent",
        "rollout": "analysis.rollout",
        "figures": "analysis.figures",
        "runlog": "training.runlog",
    }.items()
}


class _MovedFinder(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Imports an old module path as the module it moved to."""

    def find_spec(self, name, path=None, target=None):
        return importlib.util.spec_from_loader(name, self) if name in MOVED_MODULES else None

    def create_module(self, spec):
        module = importlib.import_module(MOVED_MODULES[spec.name])
        self._own_spec = module.__spec__  # importlib sets __spec__ to the alias's; put it back below
        return module

    def exec_module(self, module) -> None:
        module.__spec__ = self._own_spec


if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
    sys.meta_path.append(_MovedFinder())


def _register() -> None:
    """The PettingZoo and Gymnasium ids; skipped where those packages are not installed."""
    try:
        import gymnasium
    except ImportError:
        pass
    else:
        if "ewf/SingleUAV-v0" not in gymnasium.registry:
            gymnasium.register("ewf/SingleUAV-v0", entry_point="ewf_env.core.single_agent:SingleUAVEnv")
        if "ewf/UAVSlots-v0" not in gymnasium.registry:
            gymnasium.register(
                "ewf/UAVSlots-v0",
                entry_point="ewf_env.suite.envs:single_slot_env",
                vector_entry_point="ewf_env.suite.envs:uav_slot_env",
            )
    try:
        import pettingzoo
        from pettingzoo import register
    except ImportError:  # not installed, or PettingZoo < 1.27 (no registry)
        return
    try:
        pettingzoo.spec("parallel", "ewf/Formation-v1")
    except Exception:
        register("parallel", "ewf/Formation-v1", entry_point="ewf_env.core.make:parallel_env")
        register("aec", "ewf/Formation-v1", entry_point="ewf_env.core.make:env")
        register("parallel", "ewf/Formation-v0", entry_point="ewf_env.core.make:parallel_env_v0")
        register("aec", "ewf/Formation-v0", entry_point="ewf_env.core.make:env_v0")


_register()

__all__ = sorted(_PUBLIC)
