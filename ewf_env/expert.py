"""The EWF guidance law as a scripted policy that acts on observations only."""

from __future__ import annotations

import numpy as np

from .guidance.dynamics import wrap_angle
from .guidance.expert import GuidanceParams, expert_command
from .observation import ObservationLayout


class EWFExpert:
    """Acts on observations, in either action mode of the env it was made for.

    It decodes each observation into the ``Perception`` it came from (own state, formation vectors,
    neighbours, sensed obstacle points; never the expert fields of the observation) and runs the
    EWF law on it. In residual mode its action is zero wherever its command equals the env's
    built-in expert; in absolute mode it returns the command in the env's normalised units.

        expert = EWFExpert(env)
        actions = expert.act(observations)   # {agent: action}
    """

    def __init__(self, env) -> None:
        base = env.unwrapped if hasattr(env, "unwrapped") else env
        self._env = base
        self.layout: ObservationLayout = base.layout
        self.params: GuidanceParams = base.guidance
        sc = base.scenario
        self.mode = sc.action_mode
        self.v_min, self.v_max = sc.v_min, sc.v_max
        self.heading_scale, self.speed_scale = sc.residual_heading_scale, sc.residual_speed_scale

    def command(self, obs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(heading, speed, E) commands for a batch of observations (N, size)."""
        cmd = expert_command(self.layout.decode(obs), self.params)
        return cmd.heading, cmd.speed, cmd.e_uav

    def act_batch(self, obs: np.ndarray) -> np.ndarray:
        obs = np.atleast_2d(np.asarray(obs, dtype=float))
        heading, speed, _ = self.command(obs)
        if self.mode == "absolute":
            a = self._env.absolute_actions(heading, speed)
        else:
            e = self.layout.slices["expert"]
            env_heading = np.arctan2(obs[:, e.start + 1], obs[:, e.start])
            env_speed = obs[:, e.start + 2]
            dh = wrap_angle(heading - env_heading) / self.heading_scale if self.heading_scale > 0 else 0 * heading
            dv = (speed - env_speed) / self.speed_scale if self.speed_scale > 0 else 0 * speed
            a = np.stack([dh, dv], axis=1)
        return np.clip(a, -1.0, 1.0).astype(np.float32)

    def act(self, observations: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        agents = list(observations)
        if not agents:
            return {}
        batch = self.act_batch(np.stack([observations[a] for a in agents]))
        return dict(zip(agents, batch))
