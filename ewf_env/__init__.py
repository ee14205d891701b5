"""ewf-env: multi-UAV formation flight with collision avoidance (Kang, Choi and Kim) in pybullet.

    from ewf_env import parallel_env
    env = parallel_env(scenario="paper")           # a PettingZoo ParallelEnv
    obs, infos = env.reset(seed=0)

``env()`` gives the AEC view (order-enforced), ``raw_env()`` the unwrapped AEC view;
``vector_env`` and ``uav_slot_env`` the Gymnasium vector envs on the batched core. After
``import ewf_env``: ``pettingzoo.make("parallel", "ewf/Formation-v1")`` (and ``"aec"``),
``gymnasium.make("ewf/SingleUAV-v0")`` (one UAV learns, the others fly the expert) and
``gymnasium.make_vec("ewf/UAVSlots-v0", num_envs=K, vectorization_mode="vector_entry_point")``.

Layers (each imports only the ones above it; ``tests/test_layout.py`` checks):

- ``ewf_env.guidance``: the paper's law, numpy only;
- ``ewf_env.core``: scenario, pybullet world, sensing, observation, rewards, the env and its views;
- ``ewf_env.suite``: seeded tiers of obstacle fields, train/test splits;
- ``ewf_env.analysis``: rollouts, the paper reproduction, figures, readings;
- ``ewf_env.training``: the Stable-Baselines3 adapter, train.py's library part, the RLlib backend.

The names below are imported on first use and the ids registered when Gymnasium or PettingZoo
is first imported, so ``import ewf_env.guidance`` needs numpy alone.
"""

from __future__ import annotations

import importlib
import importlib.abc
import sys
from typing import Any

__version__ = "0.4.0"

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


# The module paths of ewf-env 0.1 (one flat package), removed in 0.4: importing one raises an
# ImportError that names the new path (PettingZoo's deprecated modules do the same).
REMOVED_MODULES = {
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
REMOVED_MODULES["ewf_env.sb3"] = (
    "ewf_env.training (AgentVecEnv, SubprocAgentVecEnv, BatchAgentVecEnv), ewf_env.core.wrappers "
    "(FormationEnvFactory, ActionRepeat, ZeroScaleResidual) and ewf_env.suite (SuiteFieldSampler)"
)


class _RemovedFinder(importlib.abc.MetaPathFinder):
    """Last on ``sys.meta_path``: reached only by a module no other finder has, and for a removed
    path it says where the module went."""

    def find_spec(self, name, path=None, target=None):
        if name in REMOVED_MODULES:
            raise ImportError(
                f"{name} was removed in ewf-env 0.4 (it moved in 0.2): import {REMOVED_MODULES[name]} instead",
                name=name,
            )
        return None


if not any(isinstance(f, _RemovedFinder) for f in sys.meta_path):
    sys.meta_path.append(_RemovedFinder())


def _register_gymnasium(gymnasium) -> None:
    if "ewf/SingleUAV-v0" not in gymnasium.registry:
        gymnasium.register("ewf/SingleUAV-v0", entry_point="ewf_env.core.single_agent:SingleUAVEnv")
    if "ewf/UAVSlots-v0" not in gymnasium.registry:
        gymnasium.register(
            "ewf/UAVSlots-v0",
            entry_point="ewf_env.suite.envs:single_slot_env",
            vector_entry_point="ewf_env.suite.envs:uav_slot_env",
        )


def _register_pettingzoo(pettingzoo) -> None:
    register = getattr(pettingzoo, "register", None)
    if register is None:  # PettingZoo < 1.27 has no registry
        return
    try:
        pettingzoo.spec("parallel", "ewf/Formation-v1")
    except Exception:
        register("parallel", "ewf/Formation-v1", entry_point="ewf_env.core.make:parallel_env")
        register("aec", "ewf/Formation-v1", entry_point="ewf_env.core.make:env")
        register("parallel", "ewf/Formation-v0", entry_point="ewf_env.core.make:parallel_env_v0")
        register("aec", "ewf/Formation-v0", entry_point="ewf_env.core.make:env_v0")


_REGISTER = {"gymnasium": _register_gymnasium, "pettingzoo": _register_pettingzoo}


class _RegisterOnImport(importlib.abc.MetaPathFinder):
    """Registers the ids once Gymnasium or PettingZoo is imported, by whom and whenever, so that
    ``import ewf_env`` (and ``import ewf_env.guidance``, the numpy-only law) loads neither."""

    def find_spec(self, name, path=None, target=None):
        if name not in _REGISTER:
            return None
        for finder in sys.meta_path:
            if finder is self or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(name, path, target)
            if spec is not None and spec.loader is not None and hasattr(spec.loader, "exec_module"):
                run = spec.loader.exec_module

                def exec_module(module, run=run, name=name):
                    run(module)
                    _REGISTER[name](module)

                spec.loader.exec_module = exec_module
                return spec
        return None


for _name, _fn in _REGISTER.items():
    if _name in sys.modules:  # imported before ewf_env: register now
        _fn(sys.modules[_name])
if not any(isinstance(f, _RegisterOnImport) for f in sys.meta_path):
    sys.meta_path.insert(0, _RegisterOnImport())

__all__ = sorted(_PUBLIC)
