"""Policies that act on observations only: decode, command, map onto the env's action mode.

A policy subclasses ``ObservationPolicy`` and implements ``command(perception)``, which returns one
heading (rad) and one speed (m/s) command per UAV from what the UAVs perceive and the env's
``GuidanceParams``. The base class decodes observations with ``env.layout.decode`` (it reads the
observation's ``expert`` field only to express a residual, never to decide) and maps commands onto
the env's actions:

- ``action_mode="absolute"``: ``env.absolute_actions(heading, speed)``; the env flies the command
  exactly (up to float32 rounding). The way to run scripted baselines.
- ``action_mode="residual"``: the command's offset from the env's expert,
  ``(wrap(theta - theta_expert) / residual_heading_scale, (V - V_expert) / residual_speed_scale)``,
  clipped to [-1, 1]. A command further than the residual scales from the expert is clipped toward
  it, so residual mode measures a blend of the policy and the expert.
"""

from __future__ import annotations

import numpy as np

from ..guidance.dynamics import wrap_angle
from ..guidance.expert import GuidanceParams, Perception
from .observation import ObservationLayout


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
        self.params: GuidanceParams = base.core.guidance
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
