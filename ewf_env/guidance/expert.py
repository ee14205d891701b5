"""The full EWF guidance law: formation + avoidance blended by the EWF, from a UAV's perception.

``expert_command`` is the scripted expert. It takes only what a UAV can know (``Perception``):
its own state, where its formation position and destination are (from the virtual structure and
the positions heard over the communication link), the relative positions of the neighbours it
hears, and the nearest ray hit of each obstacle it has sensed. It never sees the obstacle list.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .avoidance import avoidance_heading, heading_angle
from .ewf import combine_headings, elastic_weighting_factor
from .formation import formation_command

_EPS = 1e-9
_UNIT_X = np.array([1.0, 0.0])


@dataclass(frozen=True)
class GuidanceParams:
    """Constants of the guidance law (paper Table 1 and Sec. 2-4). Distances in m, speeds in m/s."""

    look_ahead: float  # K of Eqs. (9), (17)
    case22_angle: float  # e of Eq. (18), radians, e << 1
    v_ref: float
    v_min: float
    v_max: float
    d_safe_uav: float  # centre-to-centre
    d_sense_uav: float
    d_safe_obstacle: float  # UAV centre to obstacle surface
    d_sense_obstacle: float
    e_g: float = 0.5  # E at T_g (Eq. 28), see elastic_weighting_factor
    side_rule: str = "relative"  # reading of Eq. (19), see avoidance_heading

    def slot_ranges(self, k: int, m: int) -> tuple[np.ndarray, np.ndarray]:
        """(d_safe, d_sense) of each threat slot: k UAV slots, then m obstacle slots."""
        key = (self, k, m)
        if key not in _SLOT_CACHE:
            _SLOT_CACHE[key] = (
                np.array([self.d_safe_uav] * k + [self.d_safe_obstacle] * m),
                np.array([self.d_sense_uav] * k + [self.d_sense_obstacle] * m),
            )
        return _SLOT_CACHE[key]


_SLOT_CACHE: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}


@dataclass
class Perception:
    """What each UAV knows at one instant; every array has a leading UAV axis N.

    Vectors are in the inertial frame. ``neighbour_*`` and ``obstacle_*`` are padded slot arrays;
    a slot is real where its mask is True.
    """

    position: np.ndarray  # (N, 2) own position
    heading: np.ndarray  # (N,)
    speed: np.ndarray  # (N,)
    to_formation: np.ndarray  # (N, 2) P_form - P_UAV
    direction: np.ndarray  # (N, 2) dP_form/dt / V_ref (unit, or 0 once the structure stopped)
    to_destination: np.ndarray  # (N, 2) own final destination - P_UAV
    neighbour_rel: np.ndarray  # (N, k, 2) P_j - P_i
    neighbour_vel: np.ndarray  # (N, k, 2) V_j - V_i
    neighbour_mask: np.ndarray  # (N, k) bool
    obstacle_rel: np.ndarray  # (N, m, 2) nearest sensed surface point - P_i
    obstacle_mask: np.ndarray  # (N, m) bool


@dataclass
class ExpertCommand:
    """The expert's output per UAV, with the intermediate quantities the paper plots."""

    heading: np.ndarray  # (N,) theta_c of Eq. (32)
    speed: np.ndarray  # (N,) V_c of Eqs. (17)-(18)
    e_uav: np.ndarray  # (N,) E_uav of Eq. (29)
    case: np.ndarray  # (N,) speed case, see formation.CASE_*
    e_threat: np.ndarray  # (N, k + m) E_j then e_k per slot (1 for empty slots)


@dataclass
class ThreatSlots:
    """Every threat slot of every UAV, k neighbour slots then m obstacle slots (axis T = k + m)."""

    p_u_t: np.ndarray  # (N, T, 2) P_UAV - P_Threat (Eq. 21); (1, 0) in empty slots
    dist: np.ndarray  # (N, T) |P_U-T|: centre distance to a UAV, distance to an obstacle's sensed point
    r_ca: np.ndarray  # (N, T, 2) avoidance heading vector (Eq. 25)
    mask: np.ndarray  # (N, T) the slot holds a real threat
    d_safe: np.ndarray  # (T,) safety range of the slot's kind
    d_sense: np.ndarray  # (T,) sensing range of the slot's kind
    fallback: np.ndarray | None  # (N, T, 2) direction used where P_U-T = 0 (None: nowhere)
    k: int  # number of neighbour slots


def threat_slots(p: Perception, g: GuidanceParams, own_dir: np.ndarray) -> ThreatSlots:
    """Eqs. (19)-(25) for every UAV-threat pair at once.

    The goal of Eq. (19) is the UAV's own formation position for a UAV threat and its final
    destination for an obstacle (Sec. 3.1). Degenerate geometry (Eq. 25 is 0/0 when P_U-T = 0): a
    UAV on top of another backs away from where the other is moving (antisymmetric, so the pair
    separates) or, if their velocities coincide too, turns left of its heading; a UAV on an
    obstacle's threat point reverses (``own_dir`` is the (N, 2) unit heading).
    """
    n, k = p.neighbour_rel.shape[:2]
    m = p.obstacle_rel.shape[1]
    mask = np.concatenate([p.neighbour_mask, p.obstacle_mask], axis=1)
    p_u_t = np.empty((n, k + m, 2))
    p_u_t[:, :k] = p.neighbour_rel
    p_u_t[:, k:] = p.obstacle_rel
    np.negative(p_u_t, out=p_u_t)
    if not mask.all():  # empty slots: any non-degenerate vector, their weight is 0
        p_u_t[~mask] = _UNIT_X
    dist = np.sqrt(p_u_t[..., 0] ** 2 + p_u_t[..., 1] ** 2)
    goal_rel = np.empty_like(p_u_t)
    goal_rel[:, :k] = p.to_formation[:, None, :]
    goal_rel[:, k:] = p.to_destination[:, None, :]
    goal_abs = goal_rel + p.position[:, None, :] if g.side_rule == "literal" else None
    fallback = None
    if (dist <= _EPS).any():
        fallback = np.empty_like(p_u_t)
        rel_vel = -p.neighbour_vel
        speed = np.sqrt(np.sum(rel_vel**2, axis=-1, keepdims=True))
        left = np.stack([-own_dir[:, 1], own_dir[:, 0]], axis=1)[:, None, :]
        fallback[:, :k] = np.where(speed > _EPS, rel_vel / np.maximum(speed, _EPS), left)
        fallback[:, k:] = -own_dir[:, None, :]
    r_ca, _ = avoidance_heading(p_u_t, goal_rel, goal_abs, g.side_rule, fallback)
    d_safe, d_sense = g.slot_ranges(k, m)
    return ThreatSlots(p_u_t, dist, r_ca, mask, d_safe, d_sense, fallback, k)


def heading_vectors(heading: np.ndarray) -> np.ndarray:
    """(N, 2) unit vectors [cos theta, sin theta]."""
    out = np.empty((heading.shape[0], 2))
    out[:, 0], out[:, 1] = np.cos(heading), np.sin(heading)
    return out


def expert_command(p: Perception, g: GuidanceParams, own_dir: np.ndarray | None = None) -> ExpertCommand:
    """Heading and speed commands of the EWF law (Eqs. 9-32) for every UAV at once.

    UAV threats (the neighbour slots) and obstacle threats (the obstacle slots) go through
    Eqs. (19)-(25) and (30) together (``threat_slots``). The speed command is the formation law's
    (Eqs. 17-18): the paper blends headings only (Eq. 31) and attributes the speed fluctuations of
    Fig. 9 to UAVs entering and leaving the stable region, i.e. to the formation speed cases.
    """
    if own_dir is None:  # the caller may pass heading_vectors(p.heading) it already has
        own_dir = heading_vectors(p.heading)
    r_form, v_c, case = formation_command(
        p.to_formation, p.direction, p.heading, g.look_ahead, g.case22_angle, g.v_ref, g.v_min, g.v_max
    )
    t = threat_slots(p, g, own_dir)
    e_threat = np.where(t.mask, elastic_weighting_factor(t.dist, t.d_safe, t.d_sense, g.e_g), 1.0)
    r_c, e_total = combine_headings(r_form, t.r_ca, e_threat, own_dir)
    return ExpertCommand(heading_angle(r_c), v_c, e_total, case, e_threat)
