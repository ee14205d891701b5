"""The classic artificial potential field (Khatib, 1986), on the same perception as the EWF law.

The paper's Sec. 1 names the potential field method as the intuitive alternative to its geometric
approach; this is its textbook form, with no escape from local minima.
"""

from __future__ import annotations

import numpy as np

from ewf_env.guidance.avoidance import heading_angle
from ewf_env.guidance.expert import Perception

from .base import ObservationPolicy, formation, own_direction, sense_threats, unit_or

ATTRACTORS = ("look_ahead", "formation")


def khatib_gain(d_safe: float, d0: float, force: float) -> float:
    """The eta for which the Khatib repulsion eta (1/d - 1/d0) / d^2 has magnitude ``force`` at d_safe."""
    return force * d_safe**2 / (1.0 / d_safe - 1.0 / d0)


class PotentialFieldPolicy(ObservationPolicy):
    """Heading along the total force of an attractive and a repulsive potential; V_c of Eqs. 17-18.

    Attraction (conic potential U = k_att |L - P|): a pull of constant magnitude ``k_att`` toward
    the look-ahead point L = P_form + K dP_form/dt / V_ref of Eq. (9) (``attract="look_ahead"``,
    default; constant K) or toward the formation position P_form (``attract="formation"``). A
    constant pull keeps the gains below comparable whatever the formation error.

    Repulsion (Khatib's U = eta/2 (1/d - 1/d0)^2 for d < d0): from each threat in range, the force
    -grad U = eta (1/d - 1/d0) / d^2 along the unit vector from the threat to the UAV, where d is
    the distance to the threat (centre to centre for a neighbour, to the sensed surface point for
    an obstacle) and d0 is that threat's sensing range (Table 1). ``k_rep`` (obstacles) and
    ``k_rep_uav`` (neighbours) are eta; left at None, each is set so that the repulsion at the
    safety range is ``safety_gain`` times the pull (``khatib_gain``): a UAV flying straight at a
    threat with its goal behind it stops closing in before the safety range, and for the paper
    scenario (gain 2) at about 36 m from an obstacle's surface and 6 m from a UAV.

    Heading: theta_c = angle of the total force (current heading if it is zero). Speed: the
    formation law's V_c (Eqs. 17-18), as in the EWF law, so the comparison is of headings only.

    Degenerate geometry: d is floored at ``d_min`` (the force stays finite) and the repulsion's
    direction where the UAV sits on a threat is the fallback of ``sense_threats`` (away from the
    other UAV's relative motion, or reversing on an obstacle point).
    """

    name = "apf"

    def __init__(
        self,
        env,
        k_att: float = 1.0,
        k_rep: float | None = None,
        k_rep_uav: float | None = None,
        safety_gain: float = 2.0,
        attract: str = "look_ahead",
        d_min: float = 1e-3,
    ) -> None:
        super().__init__(env)
        if attract not in ATTRACTORS:
            raise ValueError(f"attract must be one of {ATTRACTORS}, got {attract!r}")
        for label, value in (("k_att", k_att), ("safety_gain", safety_gain), ("d_min", d_min)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{label} must be a finite number > 0, got {value}")
        g = self.params
        if k_rep is None:
            k_rep = khatib_gain(g.d_safe_obstacle, g.d_sense_obstacle, safety_gain * k_att)
        if k_rep_uav is None:
            k_rep_uav = khatib_gain(g.d_safe_uav, g.d_sense_uav, safety_gain * k_att)
        for label, value in (("k_rep", k_rep), ("k_rep_uav", k_rep_uav)):
            if not (np.isfinite(value) and value >= 0):
                raise ValueError(f"{label} must be a finite number >= 0, got {value}")
        self.k_att, self.k_rep, self.k_rep_uav = float(k_att), float(k_rep), float(k_rep_uav)
        self.safety_gain, self.attract, self.d_min = float(safety_gain), attract, float(d_min)

    def forces(self, p: Perception, r_form: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(attractive (N, 2), repulsive (N, 2)) forces.

        On the attractor itself the pull follows r_form (Eq. 9 and its fallbacks) toward the
        look-ahead point, or the structure's direction (else the current heading) toward P_form.
        """
        g = self.params
        if self.attract == "look_ahead":
            if r_form is None:
                r_form, _ = formation(p, g)
            f_att = self.k_att * unit_or(p.to_formation + g.look_ahead * p.direction, r_form)
        else:
            f_att = self.k_att * unit_or(p.to_formation, unit_or(p.direction, own_direction(p)))
        t = sense_threats(p, g)
        d = np.maximum(t.dist, self.d_min)
        eta = np.where(np.arange(d.shape[1]) < t.k, self.k_rep_uav, self.k_rep)
        mag = np.where(t.in_range, eta * (1.0 / d - 1.0 / t.d_sense) / d**2, 0.0)
        f_rep = np.sum(mag[..., None] * t.away, axis=1)
        return f_att, f_rep

    def command(self, p: Perception) -> tuple[np.ndarray, np.ndarray]:
        r_form, v_c = formation(p, self.params)
        f_att, f_rep = self.forces(p, r_form)
        return heading_angle(unit_or(f_att + f_rep, own_direction(p))), v_c

    def __repr__(self) -> str:
        return (
            f"PotentialFieldPolicy(k_att={self.k_att}, k_rep={self.k_rep:.4g}, k_rep_uav={self.k_rep_uav:.4g}, "
            f"attract={self.attract!r}, {self.mode} mode)"
        )
