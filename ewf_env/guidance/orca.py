"""Optimal reciprocal collision avoidance (ORCA) on a (heading, speed) command (not part of the
paper's law; numpy only). After van den Berg, Guy, Lin and Manocha, "Reciprocal n-body collision
avoidance" (ISRR 2011), the half-planes as their RVO2 library builds them.

For each heard neighbour j (relative position p = p_j - p_i, relative velocity v = v_i - v_j,
combined radius R, time horizon tau) the velocity obstacle VO^tau is the truncated cone of
relative velocities that bring the pair within R before tau. ``w`` is the smallest change of v
that leaves it, ``n`` the outward normal there; UAV i takes half of it (its neighbour is taken to
do the same), so its permitted velocities are the half-plane

    n . u >= n . (v_i + w / 2)

and for a sensed obstacle point (static, so all the responsibility is the UAV's) with its own
horizon ``tau_obstacle``, n . u >= n . (v_i + w). The velocity nearest the command inside every
half-plane is the exact 2-D QP of ``half_planes.closest_in_half_planes`` (RVO2 solves the same
program as a linear program with a speed circle; where it is infeasible both take the
least-violating velocity). Deviations, as for the barrier filter (``guidance.barrier``): the lags
of Eq. (33) are covered by a 2 m margin on R, and the speed band and the residual's authority are
applied after the QP.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .barrier import velocity_command
from .expert import Perception
from .half_planes import closest_in_half_planes


@dataclass(frozen=True)
class OrcaParams:
    """Constants of ``orca_command``; distances in m, times in s, angles in radians."""

    d_uav: float = 7.0  # combined radius of a pair (d_safe_uav 5 m + a margin for the lags)
    d_obstacle: float = 32.0  # from the nearest sensed surface point (d_safe_obstacle 30 m + a margin)
    tau: float = 2.0  # horizon of the neighbours' velocity obstacles
    tau_obstacle: float = 2.0  # horizon of the obstacles'
    dt: float = 0.02  # the step, for a pair already inside R (leave it within one step)
    d_sense: float = 12.0  # neighbours farther than this (centre to centre) are ignored
    max_turn: float = np.pi / 4
    max_speed_change: float = 2.0
    v_min: float = 10.0
    v_max: float = 20.0

    def __post_init__(self) -> None:
        for name in ("d_uav", "d_obstacle", "tau", "tau_obstacle", "dt", "d_sense", "v_max"):
            if not np.isfinite(getattr(self, name)) or getattr(self, name) <= 0.0:
                raise ValueError(f"OrcaParams.{name} must be a finite number > 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.max_turn <= np.pi:
            raise ValueError(f"OrcaParams.max_turn must lie in [0, pi], got {self.max_turn!r}")


def _det(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def orca_half_planes(
    rel: np.ndarray, rel_vel: np.ndarray, radius: float, tau: float, dt: float, share: float, own: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(a (N, k, 2), b (N, k)) of the half-planes a . u >= b for relative positions ``rel``
    (p_j - p_i), relative velocities ``rel_vel`` (v_i - v_j), one ``radius`` and horizon;
    ``share`` of the change is UAV i's (1/2 for a neighbour, 1 for an obstacle); ``own`` (N, 2)."""
    dist2 = np.einsum("nkd,nkd->nk", rel, rel)
    r2 = radius * radius
    inside = dist2 <= r2
    # outside: project on the cut-off circle or on a leg of the cone
    w = rel_vel - rel / tau
    w2 = np.einsum("nkd,nkd->nk", w, w)
    dot1 = np.einsum("nkd,nkd->nk", w, rel)
    on_circle = (dot1 < 0.0) & (dot1 * dot1 > r2 * w2)
    w_len = np.sqrt(np.maximum(w2, 1e-18))
    unit_w = w / w_len[..., None]
    u_circle = (radius / tau - w_len)[..., None] * unit_w
    dir_circle = np.stack([unit_w[..., 1], -unit_w[..., 0]], axis=-1)
    leg = np.sqrt(np.maximum(dist2 - r2, 0.0))
    safe = np.where(dist2 > 0.0, dist2, 1.0)
    x, y = rel[..., 0], rel[..., 1]
    left = _det(rel, w) > 0.0
    dir_left = np.stack([x * leg - y * radius, x * radius + y * leg], axis=-1) / safe[..., None]
    dir_right = -np.stack([x * leg + y * radius, -x * radius + y * leg], axis=-1) / safe[..., None]
    dir_leg = np.where(left[..., None], dir_left, dir_right)
    u_leg = np.einsum("nkd,nkd->nk", rel_vel, dir_leg)[..., None] * dir_leg - rel_vel
    # inside: leave within one step
    w_in = rel_vel - rel / dt
    w_in_len = np.sqrt(np.maximum(np.einsum("nkd,nkd->nk", w_in, w_in), 1e-18))
    unit_in = w_in / w_in_len[..., None]
    u_in = (radius / dt - w_in_len)[..., None] * unit_in
    dir_in = np.stack([unit_in[..., 1], -unit_in[..., 0]], axis=-1)
    direction = np.where(inside[..., None], dir_in, np.where(on_circle[..., None], dir_circle, dir_leg))
    change = np.where(inside[..., None], u_in, np.where(on_circle[..., None], u_circle, u_leg))
    point = own[:, None, :] + share * change
    normal = np.stack([-direction[..., 1], direction[..., 0]], axis=-1)  # the permitted side is the left
    return normal, np.einsum("nkd,nkd->nk", normal, point)


def orca_command(
    p: Perception, heading: np.ndarray, speed: np.ndarray, op: OrcaParams
) -> tuple[np.ndarray, np.ndarray]:
    """(heading, speed) (N,) each: the command filtered by ORCA's half-planes."""
    own = np.stack([np.cos(p.heading), np.sin(p.heading)], axis=-1) * p.speed[:, None]
    rel_nb = p.neighbour_rel
    near = p.neighbour_mask & (np.einsum("nkd,nkd->nk", rel_nb, rel_nb) < op.d_sense**2)
    a_nb, b_nb = orca_half_planes(rel_nb, -p.neighbour_vel, op.d_uav, op.tau, op.dt, 0.5, own)
    a_ob, b_ob = orca_half_planes(p.obstacle_rel, own[:, None, :] + 0.0 * p.obstacle_rel, op.d_obstacle,
                                  op.tau_obstacle, op.dt, 1.0, own)  # fmt: skip
    u_ref = np.stack([np.cos(heading), np.sin(heading)], axis=-1) * speed[:, None]
    a = np.concatenate([a_nb, a_ob], axis=1)
    b = np.concatenate([b_nb, b_ob], axis=1)
    u, _ = closest_in_half_planes(u_ref, a, b, np.concatenate([near, p.obstacle_mask], axis=1))
    return velocity_command(u, heading, speed, op)
