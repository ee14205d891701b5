"""Reward terms and profiles, as pure numpy functions of the true geometry (no pybullet, no env).

Every term is reported on its own in ``infos[agent]["reward_terms"]``; the reward is their sum.
Each term is ``weight * value`` with the weight a scenario field ``w_<term>``:

=================  ==========================================================================
formation          -|P_form - P| (m)
uav_safety         -sum_j max(0, d_safe_uav - d_ij)           depth inside UAV safety ranges (m)
obstacle_safety    -sum_k max(0, d_safe_obstacle - d_ik)      depth inside obstacle ranges (m, surface)
intrusion          -1 on every step the UAV is inside any safety range
entry              -1 on the step the UAV enters a safety range (outside on the step before)
closest_approach   -sum over UAVs and obstacles of the predicted-approach penalty below
collision          -1 if the UAV touched anything (pybullet contact)
progress           decrease of the distance to its destination (m)
action             -|a|^2 (residual mode) or -|a - a_expert|^2 (absolute mode)
goal               +1 on the step the goal is reached
=================  ==========================================================================

**Predicted approach** (constant velocities, ``guidance.dynamics.closest_approach``): for a neighbour or an
obstacle at relative position r with relative velocity w, the time of closest approach
t* = clip(-r.w / |w|^2, 0, T) and the distance then, d* = |r + w t*| (minus the radius for an
obstacle: a surface distance). Its penalty is clip((d_safe + m - d*) / m, 0, 2) (1 - t* / T) with
margin m = d_safe_uav / 2 (``CPA_MARGIN``) and horizon T = ``CPA_HORIZON``: zero for encounters
predicted to pass more than m outside the safety range or later than T, growing as the predicted
pass gets closer and sooner. (With m = d_safe_uav the expert paid it through most of every
flight, 7-10 m passes included; with m = d_safe_uav / 2 it pays for passes under 7.5 m, which
the expert's near misses are: its median closest UAV pair on ``open`` fields is 6.7 m.) It is
dense where the sparse terms (intrusion, entry, collision) are not, and it sees an encounter
seconds before the expert's 12 m UAV sensing range reacts to it.

**Profiles** (``reward_profile``) give every weight a default; a ``w_*`` set in the scenario wins.
``default`` is the reward of ewf-env 0.1 (the three new terms weigh 0). ``safety`` makes safety
drive the gradient: for the expert on ``open`` fields the formation term is about a third (32 %)
of the return's magnitude (``python scripts/reward_terms.py --tier open --reward-profile safety``).
"""

from __future__ import annotations

import numpy as np

from ..guidance.dynamics import closest_approach

REWARD_TERMS = (
    "formation",
    "uav_safety",
    "obstacle_safety",
    "intrusion",
    "entry",
    "closest_approach",
    "collision",
    "progress",
    "action",
    "goal",
)
CPA_HORIZON = 5.0  # s: encounters predicted further ahead are not penalised
CPA_MARGIN = 0.5  # x d_safe_uav: how far outside a safety range a predicted pass is penalised

REWARD_PROFILES: dict[str, dict[str, float]] = {
    "default": {
        "w_formation": 0.05,
        "w_uav_safety": 1.0,
        "w_obstacle_safety": 0.2,
        "w_intrusion": 0.0,
        "w_entry": 0.0,
        "w_closest_approach": 0.0,
        "w_collision": 100.0,
        "w_progress": 0.5,
        "w_action": 0.05,
        "w_goal": 10.0,
    },
    "safety": {
        "w_formation": 0.002,
        "w_uav_safety": 2.0,
        "w_obstacle_safety": 1.0,
        "w_intrusion": 1.0,
        "w_entry": 50.0,
        "w_closest_approach": 0.2,
        "w_collision": 200.0,
        "w_progress": 0.05,
        "w_action": 0.2,
        "w_goal": 10.0,
    },
}


def ordered_sum(x: np.ndarray) -> np.ndarray:
    """Sum over the last axis, element by element in order (numpy's ``sum`` adds in pairs from 8
    elements on): padding a UAV or obstacle axis with zeros at the end then changes no bit, so a
    field sums the same in a batch as alone (``core.batch``)."""
    if x.shape[-1] == 0:
        return np.zeros(x.shape[:-1])
    return np.add.accumulate(x, axis=-1)[..., -1]


def safety_depths(
    d_uu: np.ndarray, d_uo: np.ndarray, d_safe_uav: float, d_safe_obstacle: float
) -> tuple[np.ndarray, np.ndarray]:
    """(..., N) summed depths inside the UAV safety ranges (centre distances d_uu (..., N, N), inf
    for no pair) and the obstacle safety ranges (surface distances d_uo (..., N, M), inf for padding)."""
    return (ordered_sum(np.maximum(0.0, d_safe_uav - d_uu)), ordered_sum(np.maximum(0.0, d_safe_obstacle - d_uo)))


def reward_terms(
    sc,
    formation_error: np.ndarray,
    uav_depth: np.ndarray,
    obstacle_depth: np.ndarray,
    inside: np.ndarray,
    entered: np.ndarray,
    approach: np.ndarray | None,
    collided: np.ndarray,
    progress: np.ndarray,
    action_deviation: np.ndarray,
    goal_reached: bool | np.ndarray,
) -> dict[str, np.ndarray]:
    """Every term of the table above, (N,) each, weighted by the scenario's ``w_<term>`` fields;
    ``approach`` is the unweighted ``predicted_approach`` (None when its weight is 0);
    ``goal_reached`` one flag or one per UAV (a batch's rows)."""
    n = formation_error.shape[0]
    return {
        "formation": -sc.w_formation * formation_error,
        "uav_safety": -sc.w_uav_safety * uav_depth,
        "obstacle_safety": -sc.w_obstacle_safety * obstacle_depth,
        "intrusion": -sc.w_intrusion * inside,
        "entry": -sc.w_entry * entered,
        "closest_approach": np.zeros(n) if approach is None else -sc.w_closest_approach * approach,
        "collision": -sc.w_collision * collided,
        "progress": sc.w_progress * progress,
        "action": -sc.w_action * np.sum(action_deviation**2, axis=1),
        "goal": np.where(goal_reached, float(sc.w_goal), 0.0)
        if np.ndim(goal_reached)
        else np.full(n, sc.w_goal if goal_reached else 0.0),
    }


def approach_penalty(
    d_star: np.ndarray, t_star: np.ndarray, d_safe: float, margin: float, horizon: float = CPA_HORIZON
) -> np.ndarray:
    """The predicted-approach penalty of each encounter (see the module docstring), >= 0."""
    return np.clip((d_safe + margin - d_star) / margin, 0.0, 2.0) * (1.0 - t_star / horizon)


def predicted_approach(
    position: np.ndarray,
    velocity: np.ndarray,
    pair_mask: np.ndarray,
    obstacles: np.ndarray,
    alive: np.ndarray,
    d_safe_uav: float,
    d_safe_obstacle: float,
    horizon: float = CPA_HORIZON,
    obstacle_valid: np.ndarray | None = None,
) -> np.ndarray:
    """(..., N) the ``closest_approach`` value of every UAV (before its weight), from the true
    positions (..., N, 2), velocities (..., N, 2), the live-pair mask (..., N, N) (False on the
    diagonal), obstacles (..., M, 3) (``obstacle_valid`` (..., M) marks padding False) and the
    live mask (..., N)."""
    rel = position[..., None, :, :] - position[..., :, None, :]
    vel = velocity[..., None, :, :] - velocity[..., :, None, :]
    t, d = closest_approach(rel, vel, horizon)
    margin = CPA_MARGIN * d_safe_uav
    uav = ordered_sum(np.where(pair_mask, approach_penalty(d, t, d_safe_uav, margin, horizon), 0.0))
    if obstacles.shape[-2] == 0:
        return uav
    orel = obstacles[..., None, :, :2] - position[..., :, None, :]
    ovel = np.broadcast_to(-velocity[..., :, None, :], orel.shape)
    t, d = closest_approach(orel, ovel, horizon)
    pen = approach_penalty(d - obstacles[..., None, :, 2], t, d_safe_obstacle, margin, horizon)
    if obstacle_valid is not None:
        pen = np.where(obstacle_valid[..., None, :], pen, 0.0)
    return uav + np.where(alive, ordered_sum(pen), 0.0)
