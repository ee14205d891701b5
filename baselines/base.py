"""What the baselines share beyond ``ewf_env.core.policy.ObservationPolicy``: the threat geometry of the
EWF law (``ewf_env.guidance.expert.threat_slots``) with the views a blending rule needs.

Run baselines with ``action_mode="absolute"`` (see ``ewf_env.core.policy``):

    env = EWFFormationEnv("paper", action_mode="absolute")
    policy = ConstantWeightPolicy(env, weight=0.5)
    actions = policy.act(observations)       # {agent: (2,) float32}
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ewf_env.core.policy import ObservationPolicy
from ewf_env.guidance.expert import GuidanceParams, Perception, ThreatSlots, heading_vectors, threat_slots
from ewf_env.guidance.formation import formation_command

__all__ = ["ObservationPolicy", "Threats", "formation", "own_direction", "sense_threats", "unit_or"]


def unit_or(vectors: np.ndarray, fallback: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """Rows of ``vectors`` (N, 2) scaled to unit length; ``fallback`` rows where the norm is <= eps."""
    norm = np.sqrt(vectors[:, 0] ** 2 + vectors[:, 1] ** 2)
    safe = norm > eps
    return np.where(safe[:, None], vectors / np.where(safe, norm, 1.0)[:, None], fallback)


def own_direction(p: Perception) -> np.ndarray:
    """(N, 2) unit vectors of the current headings, the fallback when a blend cancels to zero."""
    return heading_vectors(p.heading)


def formation(p: Perception, g: GuidanceParams) -> tuple[np.ndarray, np.ndarray]:
    """r_form (Eq. 9, with the case 2.2 look-ahead of Eq. 18) and V_c (Eqs. 17-18, clipped by Eq. 5)."""
    r_form, v_c, _ = formation_command(
        p.to_formation, p.direction, p.heading, g.look_ahead, g.case22_angle, g.v_ref, g.v_min, g.v_max
    )
    return r_form, v_c


@dataclass
class Threats:
    """``ThreatSlots`` plus the unit away-vectors and the in-range mask the blending rules use."""

    slots: ThreatSlots
    away: np.ndarray  # (N, T, 2) unit P_U-T, the degenerate-geometry fallback where it is 0
    in_range: np.ndarray  # (N, T) a real threat strictly inside the sensing range of its kind

    @property
    def r_ca(self) -> np.ndarray:
        return self.slots.r_ca

    @property
    def dist(self) -> np.ndarray:
        return self.slots.dist

    @property
    def d_safe(self) -> np.ndarray:
        return self.slots.d_safe

    @property
    def d_sense(self) -> np.ndarray:
        return self.slots.d_sense

    @property
    def k(self) -> int:
        return self.slots.k

    @property
    def any_in_range(self) -> np.ndarray:
        """(N,) some threat is inside its sensing range (where the EWF drops below 1)."""
        return self.in_range.any(axis=1)

    def avoidance_sum(self) -> np.ndarray:
        """(N, 2) sum of r_CA over the threats inside their sensing ranges (Eq. 31's sums, unweighted)."""
        return np.matmul(self.in_range.astype(float)[:, None, :], self.r_ca)[:, 0, :]


def sense_threats(p: Perception, g: GuidanceParams) -> Threats:
    """The threat geometry ``expert_command`` uses, with the same goals and fallbacks."""
    s = threat_slots(p, g, own_direction(p))
    safe = s.dist > 1e-9
    unit = s.p_u_t / np.where(safe, s.dist, 1.0)[..., None]
    away = unit if s.fallback is None else np.where(safe[..., None], unit, s.fallback)
    return Threats(s, away, s.mask & (s.dist < s.d_sense))
