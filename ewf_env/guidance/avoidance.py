"""Geometric collision avoidance (paper Sec. 3, Eqs. 19-26), for every UAV-threat pair at once."""

from __future__ import annotations

import numpy as np

SIDE_RULES = ("relative", "literal")
_EPS = 1e-9


def command_vectors(p_u_t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (20)-(24): P_cmd_i = P_U-T + T_i P_U-T for i = 1 (+90 deg) and i = 2 (-90 deg).

    ``p_u_t`` is P_UAV - P_Threat (Eq. 21) with shape (..., 2). Eq. (24) in closed form:
    P_cmd = [dx + (-1)^i dy, dy - (-1)^i dx].
    """
    dx, dy = p_u_t[..., 0], p_u_t[..., 1]
    cmd1 = np.stack([dx - dy, dy + dx], axis=-1)
    cmd2 = np.stack([dx + dy, dy - dx], axis=-1)
    return cmd1, cmd2


def choose_side(
    cmd1: np.ndarray, cmd2: np.ndarray, goal: np.ndarray
) -> np.ndarray:
    """Eq. (19): True where P_cmd1 is chosen, i.e. ||P_goal - P_cmd1|| / ||P_goal - P_cmd2|| < 1.

    ``goal`` is what P_goal means under the chosen reading (see ``avoidance_heading``). Squared
    norms are compared instead of the ratio so that a zero denominator cannot occur; the ratio is
    < 1 exactly when the squared numerator is smaller. Ties (ratio = 1) take P_cmd2 as written.
    """
    n1 = np.sum((goal - cmd1) ** 2, axis=-1)
    n2 = np.sum((goal - cmd2) ** 2, axis=-1)
    return n1 < n2


def avoidance_heading(
    p_u_t: np.ndarray,
    goal_rel: np.ndarray,
    goal_abs: np.ndarray | None = None,
    side_rule: str = "relative",
    fallback: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Unit avoidance heading vector r_c (Eq. 25) and the chosen mode i (1 or 2) per pair.

    Args:
        p_u_t: (..., 2) P_UAV - P_Threat (Eq. 21).
        goal_rel: (..., 2) P_goal - P_UAV: the UAV's formation position for a UAV threat, its final
            destination for an obstacle (Sec. 3.1).
        goal_abs: (..., 2) P_goal in the inertial frame; needed only for ``side_rule="literal"``.
        side_rule: how Eq. (19), which compares a position with direction vectors, is read.
            ``"relative"`` (default) places P_cmd at the UAV, i.e. compares P_goal - P_UAV with
            P_cmd: the side whose direction points more toward the goal. ``"literal"`` compares the
            inertial P_goal with P_cmd as printed. Both P_cmd have the same norm, so either rule
            depends only on the direction of P_U-T, never on its length.
        fallback: (..., 2) unit vectors used where the UAV sits on the threat (P_U-T = 0), where
            Eq. (25) is 0/0. Defaults to +x.

    Every returned vector has a positive component along P_U-T: r_c . P_U-T = |P_U-T| / sqrt(2),
    so avoidance never moves toward the threat (Sec. 3.1's stability claim).
    """
    cmd1, cmd2 = command_vectors(p_u_t)
    if side_rule == "relative":
        use1 = choose_side(cmd1, cmd2, goal_rel)
    elif side_rule == "literal":
        if goal_abs is None:
            raise ValueError("side_rule='literal' needs goal_abs, the inertial goal position")
        use1 = choose_side(cmd1, cmd2, goal_abs)
    else:
        raise ValueError(f"side_rule must be one of {SIDE_RULES}, got {side_rule!r}")
    cmd = np.where(use1[..., None], cmd1, cmd2)
    # Eq. (25): ||P_cmd|| = sqrt(2 (dx^2 + dy^2)).
    norm = np.sqrt(2.0 * np.sum(p_u_t**2, axis=-1))
    safe = norm > _EPS
    if fallback is None:
        fallback = np.zeros_like(p_u_t)
        fallback[..., 0] = 1.0
    r_c = np.where(safe[..., None], cmd / np.where(safe, norm, 1.0)[..., None], fallback)
    return r_c, np.where(use1, 1, 2)


def heading_angle(vector: np.ndarray) -> np.ndarray:
    """Eqs. (11), (26), (32): theta = tan^-1(r_y / r_x), taken with atan2 so every quadrant is kept.

    The printed tan^-1(r_y / r_x) would fold headings into (-pi/2, pi/2); atan2 is the reading
    under which r = [cos theta, sin theta] holds, as Eqs. (9) and (25) state.
    """
    return np.arctan2(vector[..., 1], vector[..., 0])
