"""The EWF guidance law as a scripted policy that acts on observations only."""

from __future__ import annotations

import numpy as np

from ..guidance.expert import Perception, expert_command
from .policy import ObservationPolicy


class EWFExpert(ObservationPolicy):
    """The paper's law (``expert_command``) on each UAV's decoded observation.

    It decodes each observation into the ``Perception`` it came from (own state, formation vectors,
    neighbours, sensed obstacle points; never the expert fields of the observation) and runs the
    EWF law on it. In residual mode its action is zero wherever its command equals the env's
    built-in expert (about 1e-7 here, the float32 rounding of the observation); in absolute mode it
    returns the command in the env's normalised units.

        expert = EWFExpert(env)
        actions = expert.act(observations)   # {agent: action}
    """

    name = "ewf"

    def command(self, p: Perception) -> tuple[np.ndarray, np.ndarray]:
        cmd = expert_command(p, self.params)
        return cmd.heading, cmd.speed
