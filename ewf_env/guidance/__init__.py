"""The EWF guidance law of Kang, Choi and Kim, in pure numpy and vectorised over UAVs.

- ``formation``: virtual structure and formation commands (Sec. 2, Eqs. 6-18);
- ``avoidance``: geometric collision avoidance (Sec. 3, Eqs. 19-26);
- ``ewf``: the elastic weighting factor and the blended heading (Sec. 4, Eqs. 27-32);
- ``dynamics``: point-mass kinematics with lags (Sec. 5.1, Eq. 33);
- ``expert``: the three composed into one command per UAV from what each UAV perceives.
"""

from .avoidance import avoidance_heading, heading_angle
from .dynamics import step_kinematics, wrap_angle
from .ewf import combine_headings, elastic_weighting_factor
from .expert import GuidanceParams, Perception, expert_command
from .formation import FORMATION_SHAPES, formation_command, formation_offsets, geometric_center

__all__ = [
    "FORMATION_SHAPES",
    "GuidanceParams",
    "Perception",
    "avoidance_heading",
    "combine_headings",
    "elastic_weighting_factor",
    "expert_command",
    "formation_command",
    "formation_offsets",
    "geometric_center",
    "heading_angle",
    "step_kinematics",
    "wrap_angle",
]
