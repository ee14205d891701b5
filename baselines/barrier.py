"""The EWF law with a control-barrier-function filter on its command (``ewf_env.guidance.barrier``)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from ewf_env.guidance.barrier import UAV_MARGIN, barrier_command, named_barrier, tight_barrier_command
from ewf_env.guidance.expert import Perception, expert_command

from .base import ObservationPolicy


class BarrierFilterPolicy(ObservationPolicy):
    """The paper's law (``expert_command``), its velocity filtered by pairwise barriers.

    The filter may turn the command by at most the env's ``residual_heading_scale`` and change its
    speed by at most ``residual_speed_scale`` (a correction a residual policy could fly); the
    barrier distances carry a margin above the scenario's safety ranges (``d_uav_margin``,
    ``d_obstacle_margin``), and neighbours count inside its ``d_sense_uav``. ``gamma`` and the
    obstacle margin default to ``guidance.barrier.BARRIERS[name]``.
    """

    name = "cbf"

    def __init__(
        self, env, gamma: float | None = None, d_uav_margin: float = UAV_MARGIN, d_obstacle_margin: float | None = None
    ) -> None:
        super().__init__(env)
        g, named = self.params, named_barrier(self.name, self.env.scenario)
        self.barrier = replace(
            named,
            d_uav=float(g.d_safe_uav + d_uav_margin),
            d_obstacle=named.d_obstacle if d_obstacle_margin is None else float(g.d_safe_obstacle + d_obstacle_margin),
            gamma=named.gamma if gamma is None else float(gamma),
        )

    def command(self, p: Perception) -> tuple[np.ndarray, np.ndarray]:
        cmd = expert_command(p, self.params)
        return barrier_command(p, cmd.heading, cmd.speed, self.barrier)

    def __repr__(self) -> str:
        b = self.barrier
        return f"BarrierFilterPolicy(gamma={b.gamma}, d_uav={b.d_uav}, d_obstacle={b.d_obstacle}, {self.mode} mode)"


class TightBarrierPolicy(BarrierFilterPolicy):
    """``cbf`` on the EWF law with half its look-ahead K (``guidance.barrier.tight_barrier_command``):
    the formation recovers sooner after an avoidance. Kept within the filter's authority of the
    paper's law (K itself), so that it is a correction a residual could fly, and a teacher
    (``train.py --teacher cbf_tight``)."""

    name = "cbf_tight"

    def command(self, p: Perception) -> tuple[np.ndarray, np.ndarray]:
        cmd = expert_command(p, self.params)
        return tight_barrier_command(p, self.params, self.barrier, cmd.heading, cmd.speed)


class GateBarrierPolicy(TightBarrierPolicy):
    """``cbf_tight`` with barriers that leave the suite's narrowest gate open: the obstacle barrier
    at the safety range itself (``GATE_OBSTACLE_MARGIN``) instead of 2 m beyond it, and falling up
    to ``GATE_GAMMA`` times faster (``guidance.barrier``, the reason there). The teacher of
    ``train.py --teacher cbf_gate``."""

    name = "cbf_gate"
