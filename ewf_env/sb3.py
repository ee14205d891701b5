"""Moved: ``ewf_env.training`` (the SB3 adapter), ``ewf_env.core.wrappers`` (PettingZoo wrappers,
the env factory) and ``ewf_env.suite`` (fixed-N field streams); this path keeps old imports working."""

from .core.scenario import Scenario
from .core.wrappers import ActionRepeat, FormationEnvFactory, ZeroScaleResidual
from .suite.sampling import SuiteFieldSampler, suite_field_seeds, suite_fields, suite_n_uavs
from .training.subproc import SubprocAgentVecEnv
from .training.vec_env import AgentVecEnv, formation_success, uav_flags

DEFAULT_HEADING_SCALE = float(Scenario.residual_heading_scale)
DEFAULT_SPEED_SCALE = float(Scenario.residual_speed_scale)

__all__ = [
    "ActionRepeat",
    "AgentVecEnv",
    "FormationEnvFactory",
    "SubprocAgentVecEnv",
    "SuiteFieldSampler",
    "ZeroScaleResidual",
    "formation_success",
    "suite_field_seeds",
    "suite_fields",
    "suite_n_uavs",
    "uav_flags",
]
