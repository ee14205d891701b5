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

from ..guidance.expert import GuidanceParams, Perception
from .actions import residual_actions
from .observation import ObservationLayout


class ObservationPolicy:
    """Base class of the baselines: ``Policy(env, **params)``, ``act``, ``act_batch``.

    Subclasses implement ``command(p) -> (heading (N,), speed (N,))``, or ``decide`` and
    ``finish`` (``act_batch`` is ``finish(obs, decide(obs))``): one with ``rows_independent =
    False`` overrides those two, not ``act_batch``, which the harness does not call for it. ``env`` may be wrapped
    (``env.unwrapped`` is used); the policy keeps its layout, guidance constants and action mode,
    so one policy serves one env configuration.
    """

    name = "base"
    rows_independent = True  # act_batch's rows each depend on their own observation alone
    action_repeat = 1  # decide at every step (a model may hold its decisions: baselines.learned)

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
            env_heading, env_speed = np.arctan2(obs[:, e + 1], obs[:, e]), obs[:, e + 2]
            return residual_actions(heading, speed, env_heading, env_speed, self.heading_scale, self.speed_scale)
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        """Actions (N, 2) for observations (N, size): ``finish(obs, decide(obs))``."""
        obs = np.atleast_2d(np.asarray(obs, dtype=float))
        return self.finish(obs, self.decide(obs))

    def decide(self, obs: np.ndarray) -> np.ndarray:
        """The actions before ``finish``. A policy whose rows depend on each other
        (``rows_independent = False``: a torch model rounds differently over another batch size)
        has this called once per field by the harness (``analysis.rollout.run_episodes``)."""
        obs = np.atleast_2d(np.asarray(obs, dtype=float))
        heading, speed = self.commands(obs)
        return self.to_actions(heading, speed, obs)

    def finish(self, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        """What follows ``decide``, each row on its own (a model's shield, ``ewf_env.core.shield``), so
        the harness calls it once over the rows of every field. Here: the actions as decided."""
        return actions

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
