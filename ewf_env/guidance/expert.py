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


def _unit_or(vectors: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    norm = np.sqrt(np.sum(vectors**2, axis=-1))
    safe = norm > _EPS
    return np.where(safe[..., None], vectors / np.where(safe, norm, 1.0)[..., None], fallback)


def expert_command(p: Perception, g: GuidanceParams) -> ExpertCommand:
    """Heading and speed commands of the EWF law (Eqs. 9-32) for every UAV at once.

    The speed command is the formation law's (Eqs. 17-18): the paper blends headings only
    (Eq. 31) and attributes the speed fluctuations of Fig. 9 to UAVs entering and leaving the
    stable region, i.e. to the formation speed cases.
    """
    own_dir = np.stack([np.cos(p.heading), np.sin(p.heading)], axis=1)
    r_form, v_c, case = formation_command(
        p.to_formation, p.direction, p.heading, g.look_ahead, g.case22_angle,
        g.v_ref, g.v_min, g.v_max,
    )

    # UAV threats: the goal of Eq. (19) is the UAV's own formation position. Coincident UAVs
    # (P_U-T = 0) back away from where the other is moving (antisymmetric, so a pair separates),
    # or turn left of their heading if their velocities coincide too.
    k = p.neighbour_rel.shape[1]
    p_u_t = -p.neighbour_rel
    left = np.stack([-own_dir[:, 1], own_dir[:, 0]], axis=1)
    fallback_u = _unit_or(-p.neighbour_vel, np.broadcast_to(left[:, None, :], p_u_t.shape))
    goal_rel = np.broadcast_to(p.to_formation[:, None, :], p_u_t.shape)
    goal_abs = goal_rel + p.position[:, None, :]
    r_uav, _ = avoidance_heading(p_u_t, goal_rel, goal_abs, g.side_rule, fallback_u)
    d_uav = np.sqrt(np.sum(p_u_t**2, axis=-1))
    e_uav_threat = np.where(
        p.neighbour_mask, elastic_weighting_factor(d_uav, g.d_safe_uav, g.d_sense_uav, g.e_g), 1.0
    )

    # Obstacle threats: the goal is the UAV's final destination; on the threat point, reverse.
    q_u_t = -p.obstacle_rel
    fallback_o = np.broadcast_to(-own_dir[:, None, :], q_u_t.shape)
    goal_rel_o = np.broadcast_to(p.to_destination[:, None, :], q_u_t.shape)
    goal_abs_o = goal_rel_o + p.position[:, None, :]
    r_obs, _ = avoidance_heading(q_u_t, goal_rel_o, goal_abs_o, g.side_rule, fallback_o)
    d_obs = np.sqrt(np.sum(q_u_t**2, axis=-1))
    e_obs_threat = np.where(
        p.obstacle_mask,
        elastic_weighting_factor(d_obs, g.d_safe_obstacle, g.d_sense_obstacle, g.e_g),
        1.0,
    )

    r_ca = np.concatenate([r_uav, r_obs], axis=1) if k else r_obs
    e_threat = np.concatenate([e_uav_threat, e_obs_threat], axis=1) if k else e_obs_threat
    r_c, e_total = combine_headings(r_form, r_ca, e_threat, own_dir)
    return ExpertCommand(heading_angle(r_c), v_c, e_total, case, e_threat)
