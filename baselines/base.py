"""What every baseline shares: observations -> ``Perception``, threat geometry, commands -> actions.

A baseline subclasses ``ObservationPolicy`` and implements only ``command(perception)``, which
returns one heading (rad) and one speed (m/s) command per UAV from what the UAVs perceive and the
env's ``GuidanceParams``. The base class decodes observations with ``env.layout.decode`` (never
reading the observation's ``expert`` field to decide, only to express a residual) and maps the
commands onto the env's action convention.

Action modes. Run baselines with ``action_mode="absolute"``: the action is
``env.absolute_actions(heading, speed)`` and the env flies the baseline's command exactly (up to
float32 rounding). In residual mode the action is the command's offset from the env's expert,
``(wrap(theta - theta_expert) / residual_heading_scale, (V - V_expert) / residual_speed_scale)``,
clipped to [-1, 1]: any baseline further than the residual scales (default pi/4 rad, 2 m/s) from
the expert is clipped toward it, so residual mode measures a blend of the baseline and the expert,
not the baseline.

    env = EWFFormationEnv("paper", action_mode="absolute")
    policy = ConstantWeightPolicy(env, weight=0.5)
    actions = policy.act(observations)       # {agent: (2,) float32}
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ewf_env.guidance.avoidance import avoidance_heading
from ewf_env.guidance.dynamics import wrap_angle
from ewf_env.guidance.expert import GuidanceParams, Perception
from ewf_env.guidance.formation import formation_command
from ewf_env.observation import ObservationLayout

_EPS = 1e-9


def unit_or(vectors: np.ndarray, fallback: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    """Rows of ``vectors`` (N, 2) scaled to unit length; ``fallback`` rows where the norm is <= eps."""
    norm = np.sqrt(vectors[:, 0] ** 2 + vectors[:, 1] ** 2)
    safe = norm > eps
    return np.where(safe[:, None], vectors / np.where(safe, norm, 1.0)[:, None], fallback)


def own_direction(p: Perception) -> np.ndarray:
    """(N, 2) unit vectors of the current headings, the fallback when a blend cancels to zero."""
    return np.stack([np.cos(p.heading), np.sin(p.heading)], axis=1)


def formation(p: Perception, g: GuidanceParams) -> tuple[np.ndarray, np.ndarray]:
    """r_form (Eq. 9, with the case 2.2 look-ahead of Eq. 18) and V_c (Eqs. 17-18, clipped by Eq. 5)."""
    r_form, v_c, _ = formation_command(
        p.to_formation, p.direction, p.heading, g.look_ahead, g.case22_angle, g.v_ref, g.v_min, g.v_max,
    )
    return r_form, v_c


@dataclass
class Threats:
    """Every threat slot of every UAV: k neighbour slots, then m obstacle slots (axis T = k + m)."""

    p_u_t: np.ndarray  # (N, T, 2) P_UAV - P_Threat (Eq. 21)
    dist: np.ndarray  # (N, T) |P_U-T|: centre distance for UAVs, to the sensed point for obstacles
    away: np.ndarray  # (N, T, 2) unit P_U-T, the degenerate-geometry fallback where it is 0
    r_ca: np.ndarray  # (N, T, 2) avoidance heading vector of each slot (Eq. 25)
    mask: np.ndarray  # (N, T) the slot holds a real threat
    in_range: np.ndarray  # (N, T) mask and dist < d_sense of the slot's kind
    d_safe: np.ndarray  # (T,)
    d_sense: np.ndarray  # (T,)
    k: int  # number of neighbour slots

    @property
    def any_in_range(self) -> np.ndarray:
        """(N,) some threat is inside its sensing range."""
        return self.in_range.any(axis=1)

    def avoidance_sum(self) -> np.ndarray:
        """(N, 2) sum of r_CA over the threats inside their sensing ranges (the sums of Eq. 31,
        unweighted)."""
        return np.matmul(self.in_range.astype(float)[:, None, :], self.r_ca)[:, 0, :]


def sense_threats(p: Perception, g: GuidanceParams) -> Threats:
    """The threat geometry ``expert_command`` uses, with the same goals and fallbacks.

    The goal of Eq. (19) is the formation position for a UAV threat and the final destination for
    an obstacle (Sec. 3.1). Where P_U-T = 0 (Eq. 25 is 0/0), a UAV on top of another backs away
    from where the other is moving, or turns left of its heading if their velocities coincide too;
    a UAV on an obstacle's threat point reverses. ``away`` uses the same fallback vectors.
    """
    n, k = p.neighbour_rel.shape[:2]
    m = p.obstacle_rel.shape[1]
    p_u_t = -np.concatenate([p.neighbour_rel, p.obstacle_rel], axis=1)
    dist = np.sqrt(p_u_t[..., 0] ** 2 + p_u_t[..., 1] ** 2)
    goal_rel = np.empty_like(p_u_t)
    goal_rel[:, :k] = p.to_formation[:, None, :]
    goal_rel[:, k:] = p.to_destination[:, None, :]
    goal_abs = goal_rel + p.position[:, None, :] if g.side_rule == "literal" else None

    own = own_direction(p)
    fallback = np.empty_like(p_u_t)
    rel_vel = -p.neighbour_vel
    rel_speed = np.sqrt(np.sum(rel_vel**2, axis=-1, keepdims=True))
    left = np.stack([-own[:, 1], own[:, 0]], axis=1)[:, None, :]
    fallback[:, :k] = np.where(rel_speed > _EPS, rel_vel / np.maximum(rel_speed, _EPS), left)
    fallback[:, k:] = -own[:, None, :]

    r_ca, _ = avoidance_heading(p_u_t, goal_rel, goal_abs, g.side_rule, fallback)
    safe = dist > _EPS
    away = np.where(safe[..., None], p_u_t / np.where(safe, dist, 1.0)[..., None], fallback)
    mask = np.concatenate([p.neighbour_mask, p.obstacle_mask], axis=1)
    d_safe, d_sense = g.slot_ranges(k, m)
    return Threats(p_u_t, dist, away, r_ca, mask, mask & (dist < d_sense), d_safe, d_sense, k)


class ObservationPolicy:
    """Base class of the baselines: ``Policy(env, **params)``, ``act``, ``act_batch``.

    Subclasses implement ``command(p) -> (heading (N,), speed (N,))``. ``env`` may be wrapped
    (``env.unwrapped`` is used); the policy keeps its layout, guidance constants and action mode,
    so one policy serves one env configuration.
    """

    name = "base"

    def __init__(self, env) -> None:
        base = env.unwrapped if hasattr(env, "unwrapped") else env
        self.env = base
        self.layout: ObservationLayout = base.layout
        self.params: GuidanceParams = base.guidance
        sc = base.scenario
        self.mode: str = sc.action_mode
        self.v_min, self.v_max = sc.v_min, sc.v_max
        self.heading_scale, self.speed_scale = sc.residual_heading_scale, sc.residual_speed_scale

    def command(self, p: Perception) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def perceive(self, obs: np.ndarray) -> Perception:
        return self.layout.decode(obs)

    def commands(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(heading, speed) commands for observations (N, size), speeds clipped to [V_min, V_max]."""
        heading, speed = self.command(self.perceive(obs))
        return np.asarray(heading, dtype=float), np.clip(np.asarray(speed, dtype=float), self.v_min, self.v_max)

    def to_actions(self, heading: np.ndarray, speed: np.ndarray, obs: np.ndarray) -> np.ndarray:
        """(heading, speed) commands -> (N, 2) float32 actions in [-1, 1] for this env's mode."""
        if self.mode == "absolute":
            a = self.env.absolute_actions(heading, speed)
        else:
            e = self.layout.slices["expert"].start
            env_heading = np.arctan2(obs[:, e + 1], obs[:, e])
            env_speed = obs[:, e + 2]
            dh = wrap_angle(heading - env_heading) / self.heading_scale if self.heading_scale > 0 else 0.0 * heading
            dv = (speed - env_speed) / self.speed_scale if self.speed_scale > 0 else 0.0 * speed
            a = np.stack([dh, dv], axis=1)
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.atleast_2d(np.asarray(obs, dtype=float))
        heading, speed = self.commands(obs)
        return self.to_actions(heading, speed, obs)

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents = list(observations)
        if not agents:
            return {}
        batch = self.act_batch(np.stack([observations[a] for a in agents]))
        return dict(zip(agents, batch))

    def __call__(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        return self.act(observations)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.mode} mode)"
