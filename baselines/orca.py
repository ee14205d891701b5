"""The EWF law with ORCA on its command (``ewf_env.guidance.orca``)."""

from __future__ import annotations

import numpy as np

from ewf_env.guidance.expert import Perception, expert_command
from ewf_env.guidance.orca import OrcaParams, orca_command

from .base import ObservationPolicy


class OrcaPolicy(ObservationPolicy):
    """The paper's law (``expert_command``), its velocity the nearest ORCA permits.

    Within the env's residual authority (``residual_heading_scale``, ``residual_speed_scale``);
    radii carry a margin above the scenario's safety ranges; neighbours count inside its
    ``d_sense_uav``; the collision-case step is the scenario's ``dt``.
    """

    name = "orca"

    def __init__(self, env, tau: float = 2.0, tau_obstacle: float = 2.0, margin: float = 2.0) -> None:
        super().__init__(env)
        g, sc = self.params, self.env.scenario
        self.orca = OrcaParams(
            d_uav=float(g.d_safe_uav + margin),
            d_obstacle=float(g.d_safe_obstacle + margin),
            tau=float(tau),
            tau_obstacle=float(tau_obstacle),
            dt=float(sc.dt),
            d_sense=float(g.d_sense_uav),
            max_turn=float(self.heading_scale),
            max_speed_change=float(self.speed_scale),
            v_min=float(self.v_min),
            v_max=float(self.v_max),
        )

    def command(self, p: Perception) -> tuple[np.ndarray, np.ndarray]:
        cmd = expert_command(p, self.params)
        return orca_command(p, cmd.heading, cmd.speed, self.orca)

    def __repr__(self) -> str:
        o = self.orca
        return f"OrcaPolicy(tau={o.tau}, d_uav={o.d_uav}, d_obstacle={o.d_obstacle}, {self.mode} mode)"
