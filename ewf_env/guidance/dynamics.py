"""Point-mass UAV kinematics with first-order speed and heading lags (paper Eq. 33), and the
constant-velocity prediction of a pair's closest approach (not in the paper; used by the
observation, the rewards and the safety filter)."""

from __future__ import annotations

import numpy as np


def wrap_angle(angle: np.ndarray | float) -> np.ndarray:
    """Wrap angles to [-pi, pi)."""
    return (np.asarray(angle) + np.pi) % (2.0 * np.pi) - np.pi


def step_kinematics(
    position: np.ndarray,
    heading: np.ndarray,
    speed: np.ndarray,
    heading_cmd: np.ndarray,
    speed_cmd: np.ndarray,
    dt: float,
    tau_heading: float,
    tau_speed: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One explicit-Euler step of Eq. (33) for every UAV.

    x' = V cos(theta), y' = V sin(theta), V' = (V_c - V) / tau_V, theta' = (theta_c - theta) / tau_theta.

    All derivatives use the state at the start of the step (forward Euler, the paper's fixed
    "step size 0.02"). The heading error theta_c - theta is wrapped to [-pi, pi) before the lag is
    applied, so a UAV always turns the short way round (theta = 179 deg, theta_c = -179 deg is a 2 deg
    turn, not 358 deg); the new heading is wrapped to [-pi, pi) again. Eq. (3) prints
    x' = V_a cos(theta_a), a typo for the V cos(theta) of Eq. (33), which is what is used.
    """
    new_position = np.empty_like(position)
    new_position[:, 0] = position[:, 0] + dt * speed * np.cos(heading)
    new_position[:, 1] = position[:, 1] + dt * speed * np.sin(heading)
    new_speed = speed + dt * (speed_cmd - speed) / tau_speed
    new_heading = wrap_angle(heading + dt * wrap_angle(heading_cmd - heading) / tau_heading)
    return new_position, new_heading, new_speed


def closest_approach(rel: np.ndarray, vel: np.ndarray, horizon: float) -> tuple[np.ndarray, np.ndarray]:
    """(t*, d*) of constant-velocity closest approach for relative positions ``rel`` (..., 2)
    (other minus self) and relative velocities ``vel`` (..., 2); t* clipped to [0, horizon]
    (s), and t* = 0 where the pair does not move relative to each other."""
    rx, ry, wx, wy = rel[..., 0], rel[..., 1], vel[..., 0], vel[..., 1]
    ww = wx * wx + wy * wy
    t = np.clip(-(rx * wx + ry * wy) / np.where(ww > 1e-12, ww, 1.0), 0.0, horizon)
    t = np.where(ww > 1e-12, t, 0.0)
    dx, dy = rx + wx * t, ry + wy * t
    return t, np.sqrt(dx * dx + dy * dy)


def closing_speed(rel: np.ndarray, vel: np.ndarray) -> np.ndarray:
    """Rate at which the distance shrinks, -d|r|/dt = -r.w / |r| (m/s; > 0 when closing)."""
    d = np.sqrt(rel[..., 0] ** 2 + rel[..., 1] ** 2)
    return -(rel[..., 0] * vel[..., 0] + rel[..., 1] * vel[..., 1]) / np.maximum(d, 1e-9)
