"""Scripted rivals of the EWF law, all built from the paper's own formation and avoidance vectors.

Every policy here flies the formation law's speed command V_c (Eqs. 17-18, clipped by Eq. 5), as
the EWF law does (the paper blends headings only, Eq. 31), so the policies differ only in how they
blend the formation heading vector r_form (Eq. 9) with the avoidance heading vectors r_CA (Eq. 25).
A threat is "in range" when it is in an observation slot and strictly closer than its sensing
range (d_sense_uav centre to centre for a UAV, d_sense_obstacle to the sensed surface point for an
obstacle), i.e. exactly where the EWF of Eq. (30) drops below 1. Where a blend cancels to the zero
vector, the UAV keeps its current heading (the fallback of ``combine_headings``).
"""

from __future__ import annotations

import numpy as np

from ewf_env.core.expert import EWFExpert
from ewf_env.guidance.avoidance import heading_angle
from ewf_env.guidance.expert import Perception

from .base import ObservationPolicy, formation, own_direction, sense_threats, unit_or

AGGREGATES = ("mean", "sum")


EWFPolicy = EWFExpert  # the 0.1 name of the ``ewf`` baseline: the expert itself, one class


class FormationOnlyPolicy(ObservationPolicy):
    """Formation flight alone (Eqs. 9-18): theta_c = angle of r_form, V_c of Eqs. (17)-(18).

    Ignores every threat, UAVs and obstacles alike; the lower bound of the comparison.
    """

    name = "formation"

    def command(self, p: Perception) -> tuple[np.ndarray, np.ndarray]:
        r_form, v_c = formation(p, self.params)
        return heading_angle(r_form), v_c


class ConstantWeightPolicy(ObservationPolicy):
    """Constant weighting of formation and avoidance (the paper's Refs. 9-10, Sec. 1).

    While any threat is in range, r = w r_form + (1 - w) r_avoid with a fixed ``weight`` w, where
    r_avoid aggregates r_CA (Eq. 25) over the threats in range: their ``"mean"`` (default: the
    avoidance side keeps the same total weight 1 - w however many threats there are, so w is the
    formation's share of the blend) or their ``"sum"`` (each threat adds 1 - w, the unweighted
    counterpart of Eq. 31's sums). With no threat in range, r = r_form. theta_c is the angle of r
    (Eq. 32); ``weight=1`` is ``FormationOnlyPolicy`` and ``weight=0`` with ``"sum"`` is
    ``ModeSwitchPolicy``.

    The contrast with Eq. (31): there the formation weight E_uav and each threat's weight 1 - E_j
    vary continuously with distance; here the weight jumps from 1 to w as the first threat enters
    its sensing range.
    """

    name = "constant"

    def __init__(self, env, weight: float = 0.5, aggregate: str = "mean") -> None:
        super().__init__(env)
        weight = float(weight)
        if not 0.0 <= weight <= 1.0:
            raise ValueError(f"weight must lie in [0, 1], got {weight}")
        if aggregate not in AGGREGATES:
            raise ValueError(f"aggregate must be one of {AGGREGATES}, got {aggregate!r}")
        self.weight, self.aggregate = weight, aggregate

    def command(self, p: Perception) -> tuple[np.ndarray, np.ndarray]:
        r_form, v_c = formation(p, self.params)
        t = sense_threats(p, self.params)
        r_avoid = t.avoidance_sum()
        if self.aggregate == "mean":
            r_avoid = r_avoid / np.maximum(t.in_range.sum(axis=1), 1)[:, None]
        w = self.weight
        blend = np.where(t.any_in_range[:, None], w * r_form + (1.0 - w) * r_avoid, r_form)
        return heading_angle(unit_or(blend, own_direction(p))), v_c

    def __repr__(self) -> str:
        return f"ConstantWeightPolicy(weight={self.weight}, aggregate={self.aggregate!r}, {self.mode} mode)"


class ModeSwitchPolicy(ObservationPolicy):
    """Hard switching between formation flight and collision avoidance (the paper's Ref. 8, Sec. 1).

    While any threat is in range, r = sum of r_CA (Eq. 25) over the threats in range, with no
    formation component; otherwise r = r_form (Eq. 9). theta_c is the angle of r (Eq. 32).
    """

    name = "switch"

    def command(self, p: Perception) -> tuple[np.ndarray, np.ndarray]:
        r_form, v_c = formation(p, self.params)
        t = sense_threats(p, self.params)
        r = np.where(t.any_in_range[:, None], t.avoidance_sum(), r_form)
        return heading_angle(unit_or(r, own_direction(p))), v_c
