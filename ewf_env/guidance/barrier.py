"""A control-barrier-function safety filter on a (heading, speed) command (not part of the
paper's law; numpy only). After Wang, Ames and Egerstedt, "Safety barrier certificates for
collisions-free multirobot systems" (IEEE T-RO 2017), in their single-integrator form.

Each UAV filters its own command u_ref = V_c (cos theta_c, sin theta_c) into the velocity u
closest to it that keeps every barrier

    h_j = |p_i - p_j|^2 - D_uav^2        (a heard neighbour j inside d_sense)
    h_o = |p_i - o|^2  - D_obstacle^2    (a sensed obstacle's nearest surface point o)

from falling faster than ``gamma`` h: dh/dt >= -gamma h, i.e. the half-planes

    2 (p_i - p_j) . u >= 2 (p_i - p_j) . v_j - gamma h_j      (v_j: the neighbour's velocity now)
    2 (p_i - o)   . u >= -gamma h_o                          (an obstacle does not move)

solved exactly per UAV (``half_planes.closest_in_half_planes``). Deviations from the paper's
model, named here and in docs/evaluation.md:

- Eq. (33) has first-order lags in speed and heading: the velocity commanded is reached only
  over tau. The barriers treat the command as the velocity, and the distances D carry a margin
  above the safety ranges (7 m for d_safe_uav 5 m, 32 m for d_safe_obstacle 30 m) for the lag.
- Each UAV assumes its neighbours keep their current velocity (the non-cooperative form): it
  does not know whether they filter too.
- The speed is bounded below (V_min > 0), which no half-plane can say: u is projected onto the
  speed band afterwards, and onto the command's authority (at most ``max_turn`` of heading and
  ``max_speed_change`` of speed from the command: the correction a residual can fly), so the
  barriers hold only where that projection keeps them.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .dynamics import wrap_angle
from .expert import GuidanceParams, Perception, expert_command
from .half_planes import closest_in_half_planes


@dataclass
class Surroundings:
    """What the barriers read of a ``Perception``: any frame will do, the same for every vector
    (a barrier is unchanged by a rotation), e.g. each UAV's own, heading 0
    (``core.observation.BodyObservationLayout.surroundings``)."""

    heading: np.ndarray  # (N,)
    speed: np.ndarray  # (N,)
    neighbour_rel: np.ndarray  # (N, k, 2) P_j - P_i
    neighbour_vel: np.ndarray  # (N, k, 2) V_j - V_i
    neighbour_mask: np.ndarray  # (N, k) bool
    obstacle_rel: np.ndarray  # (N, m, 2) nearest sensed surface point - P_i
    obstacle_mask: np.ndarray  # (N, m) bool


@dataclass(frozen=True)
class BarrierParams:
    """Constants of ``barrier_command``; distances in m, times in s, angles in radians."""

    d_uav: float = 7.0  # barrier distance between UAV centres (d_safe_uav 5 m + a margin for the lags)
    d_obstacle: float = 32.0  # from the nearest sensed surface point (d_safe_obstacle 30 m + a margin)
    gamma: float = 1.0  # 1/s: how fast a barrier may fall toward zero
    d_sense: float = 12.0  # neighbours farther than this (centre to centre) are ignored
    max_turn: float = np.pi / 4  # the largest rotation of the command (the residual's authority)
    max_speed_change: float = 2.0  # m/s, likewise
    v_min: float = 10.0
    v_max: float = 20.0

    def __post_init__(self) -> None:
        for name in ("d_uav", "d_obstacle", "gamma", "d_sense", "v_max"):
            if not np.isfinite(getattr(self, name)) or getattr(self, name) <= 0.0:
                raise ValueError(f"BarrierParams.{name} must be a finite number > 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.max_turn <= np.pi:
            raise ValueError(f"BarrierParams.max_turn must lie in [0, pi], got {self.max_turn!r}")
        if not (np.isfinite(self.max_speed_change) and self.max_speed_change >= 0.0):
            raise ValueError(f"BarrierParams.max_speed_change must be >= 0, got {self.max_speed_change!r}")
        if not 0.0 <= self.v_min <= self.v_max:
            raise ValueError(f"BarrierParams needs 0 <= v_min <= v_max, got {self.v_min!r}, {self.v_max!r}")


def barrier_constraints(p: Perception | Surroundings, bp: BarrierParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The half-planes a . u >= b of every barrier: a (N, k + m, 2), b (N, k + m), mask (N, k + m)."""
    own = np.stack([np.cos(p.heading), np.sin(p.heading)], axis=-1) * p.speed[:, None]
    d_nb = -p.neighbour_rel  # p_i - p_j
    v_nb = p.neighbour_vel + own[:, None, :]
    dist2 = np.einsum("nkd,nkd->nk", d_nb, d_nb)
    h_nb = dist2 - bp.d_uav**2
    a_nb = 2.0 * d_nb
    b_nb = np.einsum("nkd,nkd->nk", a_nb, v_nb) - bp.gamma * h_nb
    m_nb = p.neighbour_mask & (dist2 < bp.d_sense**2)
    d_ob = -p.obstacle_rel
    h_ob = np.einsum("nkd,nkd->nk", d_ob, d_ob) - bp.d_obstacle**2
    a = np.concatenate([a_nb, 2.0 * d_ob], axis=1)
    b = np.concatenate([b_nb, -bp.gamma * h_ob], axis=1)
    return a, b, np.concatenate([m_nb, p.obstacle_mask], axis=1)


def barrier_command(
    p: Perception | Surroundings, heading: np.ndarray, speed: np.ndarray, bp: BarrierParams
) -> tuple[np.ndarray, np.ndarray]:
    """(heading, speed) (N,) each: the command ``(heading, speed)`` filtered by the barriers."""
    u_ref = np.stack([np.cos(heading), np.sin(heading)], axis=-1) * speed[:, None]
    a, b, mask = barrier_constraints(p, bp)
    u, _ = closest_in_half_planes(u_ref, a, b, mask)
    return velocity_command(u, heading, speed, bp)


def velocity_command(u: np.ndarray, heading: np.ndarray, speed: np.ndarray, bp) -> tuple[np.ndarray, np.ndarray]:
    """The velocities ``u`` (N, 2) as (heading, speed), within ``bp``'s authority around the
    command (``max_turn``, ``max_speed_change``) and its speed band (``v_min``, ``v_max``)."""
    norm = np.hypot(u[:, 0], u[:, 1])
    turn = np.where(norm > 1e-9, wrap_angle(np.arctan2(u[:, 1], u[:, 0]) - heading), 0.0)
    lo = np.maximum(bp.v_min, speed - bp.max_speed_change)
    hi = np.minimum(bp.v_max, speed + bp.max_speed_change)
    return heading + np.clip(turn, -bp.max_turn, bp.max_turn), np.clip(norm, lo, np.maximum(lo, hi))


TIGHT_LOOK_AHEAD = 0.5  # cbf_tight: the law it filters looks half as far ahead (K of Eqs. 9, 17)


def tight_barrier_command(
    p: Perception, g: GuidanceParams, bp: BarrierParams, heading: np.ndarray, speed: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The ``cbf_tight`` command: the barrier filter on the EWF law flown with ``TIGHT_LOOK_AHEAD``
    x K instead of K, kept within ``bp``'s authority (``max_turn``, ``max_speed_change``) of the
    law with K itself, ``(heading, speed)``, so that a residual on that law can fly it.

    Not the paper's law: a shorter look-ahead pulls each UAV back to its slot sooner after an
    avoidance. With the paper's K (20 m) the barrier filter failed 36 of 100 ``medium`` validation
    fields by the formation's recovery alone (no safety range entered); the filter on K 10 m
    recovered 24 of the first 50 fields where it recovered 15 (docs/training.md, seventh look)."""
    tight = expert_command(p, replace(g, look_ahead=g.look_ahead * TIGHT_LOOK_AHEAD))
    h, v = barrier_command(p, tight.heading, tight.speed, bp)
    turn = np.clip(wrap_angle(h - heading), -bp.max_turn, bp.max_turn)
    v = np.clip(v, speed - bp.max_speed_change, speed + bp.max_speed_change)
    return wrap_angle(heading + turn), np.clip(v, bp.v_min, bp.v_max)


# cbf_gate: barrier constants that leave the `hard` tier's gates open. A gate's surface gap g is at
# least 2 (d_safe_obstacle + uav_radius) = 62 m (``suite.solvability.min_gap``), and the lane it
# leaves between two obstacle barriers is g - 2 d_obstacle wide: with the 2 m margin (32 m) 4 m
# narrower than the safety ranges allow, and none at all below 64 m, where no velocity keeps both
# barriers and the filter flies the least-violating one (``half_planes``). At the range itself
# (30 m) every gate keeps a lane, at the price of the margin for the lags of Eq. (33). A barrier
# allowed to fall twice as fast lets a UAV close on a range it is not inside. Chosen on 48 `hard`
# validation fields against gamma 1 / 2 / 3 / 4 and margins 5 / 2 / 0.5 / 0 m (docs/training.md,
# eighth look).
GATE_GAMMA = 2.0
GATE_OBSTACLE_MARGIN = 0.0
UAV_MARGIN = 2.0  # m: every barrier filter's d_uav over d_safe_uav, for the lags of Eq. (33)

# (gamma in 1/s, obstacle margin in m) of each barrier filter by its baseline's name, as the
# baseline, the teacher of that name and a shield of that name fly it (cbf_tight differs from cbf
# in the law it filters, not in its barriers)
BARRIERS = {"cbf": (1.0, 2.0), "cbf_tight": (1.0, 2.0), "cbf_gate": (GATE_GAMMA, GATE_OBSTACLE_MARGIN)}


def named_barrier(name: str, sc) -> BarrierParams:
    """The barriers of ``BARRIERS[name]`` on scenario ``sc``'s safety and sensing ranges, speed band
    and residual authority (``max_turn``, ``max_speed_change``: its residual scales)."""
    if name not in BARRIERS:
        raise ValueError(f"unknown barrier {name!r}; the named ones are {', '.join(BARRIERS)}")
    gamma, margin = BARRIERS[name]
    return BarrierParams(
        d_uav=float(sc.d_safe_uav + UAV_MARGIN),
        d_obstacle=float(sc.d_safe_obstacle + margin),
        gamma=float(gamma),
        d_sense=float(sc.d_sense_uav),
        max_turn=float(sc.residual_heading_scale),
        max_speed_change=float(sc.residual_speed_scale),
        v_min=float(sc.v_min),
        v_max=float(sc.v_max),
    )
