"""Geometric collision avoidance (paper Sec. 3, Eqs. 19-26), for every UAV-threat pair at once."""

from __future__ import annotations

import numpy as np

SIDE_RULES = ("relative", "literal")
_EPS = 1e-9


def command_vectors(dx: np.ndarray, dy: np.ndarray) -> tuple[np.ndarray, ...]:
    """Eqs. (20)-(24): P_cmd_i = P_U-T + T_i P_U-T for i = 1 (+90 deg) and i = 2 (-90 deg).

    ``dx, dy`` are the components of P_U-T = P_UAV - P_Threat (Eq. 21). Eq. (24) in closed form,
    P_cmd = [dx + (-1)^i dy, dy - (-1)^i dx], returned as components (cmd1_x, cmd1_y, cmd2_x, cmd2_y).
    """
    return dx - dy, dy + dx, dx + dy, dy - dx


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

    Eq. (19) picks P_cmd1 where ||P_goal - P_cmd1|| / ||P_goal - P_cmd2|| < 1. Squared norms are
    compared instead of the ratio, so a zero denominator cannot occur; ties (ratio = 1) take
    P_cmd2 as written. Every returned vector has a positive component along P_U-T:
    r_c . P_U-T = |P_U-T| / sqrt(2), so avoidance never moves toward the threat.
    """
    if side_rule == "relative":
        goal = goal_rel
    elif side_rule == "literal":
        if goal_abs is None:
            raise ValueError("side_rule='literal' needs goal_abs, the inertial goal position")
        goal = goal_abs
    else:
        raise ValueError(f"side_rule must be one of {SIDE_RULES}, got {side_rule!r}")
    dx, dy = p_u_t[..., 0], p_u_t[..., 1]
    c1x, c1y, c2x, c2y = command_vectors(dx, dy)
    gx, gy = goal[..., 0], goal[..., 1]
    use1 = (gx - c1x) ** 2 + (gy - c1y) ** 2 < (gx - c2x) ** 2 + (gy - c2y) ** 2  # Eq. (19)
    norm = np.sqrt(2.0 * (dx * dx + dy * dy))  # ||P_cmd||, Eq. (25)
    r_c = np.empty(p_u_t.shape)
    safe = norm > _EPS
    if safe.all():
        r_c[..., 0] = np.where(use1, c1x, c2x) / norm
        r_c[..., 1] = np.where(use1, c1y, c2y) / norm
    else:
        inv = 1.0 / np.where(safe, norm, 1.0)
        fb = fallback if fallback is not None else np.broadcast_to([1.0, 0.0], p_u_t.shape)
        r_c[..., 0] = np.where(safe, np.where(use1, c1x, c2x) * inv, fb[..., 0])
        r_c[..., 1] = np.where(safe, np.where(use1, c1y, c2y) * inv, fb[..., 1])
    return r_c, np.where(use1, 1, 2)


def heading_angle(vector: np.ndarray) -> np.ndarray:
    """Eqs. (11), (26), (32): theta = tan^-1(r_y / r_x), taken with atan2 so every quadrant is kept.

    The printed tan^-1(r_y / r_x) would fold headings into (-pi/2, pi/2); atan2 is the reading
    under which r = [cos theta, sin theta] holds, as Eqs. (9) and (25) state.
    """
    return np.arctan2(vector[..., 1], vector[..., 0])
