"""The EWF law with a closest-approach safety filter on its heading (``ewf_env.guidance.safety_filter``)."""

from __future__ import annotations

import numpy as np

from ewf_env.guidance.expert import Perception, expert_command
from ewf_env.guidance.safety_filter import FilterParams, filter_heading

from .base import ObservationPolicy


class SafetyFilterPolicy(ObservationPolicy):
    """The paper's law (``expert_command``), its heading rotated by ``filter_heading``.

    The speed is the expert's; the rotation is at most the env's ``residual_heading_scale``
    (45 degrees by default), so this is a correction a residual policy could fly. ``margin``,
    ``horizon`` and ``step`` are ``FilterParams``' (defaults chosen on the ``open`` tier's
    validation fields, docs/training.md, sixth attempt); neighbours count inside the scenario's
    ``d_sense_uav``.
    """

    name = "filter"

    def __init__(self, env, margin: float = 7.0, horizon: float = 4.0, step_deg: float = 5.0) -> None:
        super().__init__(env)
        self.filter = FilterParams(
            margin=float(margin),
            horizon=float(horizon),
            max_turn=float(self.heading_scale),
            step=float(np.radians(step_deg)),
            d_sense=float(self.params.d_sense_uav),
        )

    def command(self, p: Perception) -> tuple[np.ndarray, np.ndarray]:
        cmd = expert_command(p, self.params)
        return cmd.heading + filter_heading(p, cmd.heading, cmd.speed, self.filter), cmd.speed

    def __repr__(self) -> str:
        f = self.filter
        return f"SafetyFilterPolicy(margin={f.margin}, horizon={f.horizon}, {self.mode} mode)"
