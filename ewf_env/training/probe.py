"""The learnability probe: an objective any working residual-RL pipeline must learn.

``HeadingOffsetReward`` replaces the env's reward with -|delta - target| per UAV and step, where
delta = wrap(theta_flown - theta_expert) / residual_heading_scale is the heading residual the env
actually flew (``infos["heading_cmd"]`` and ``infos["expert_heading"]``). The optimum is known and
independent of the state: a heading residual of exactly ``target`` (any speed residual), return 0.
The residual starts at ~0 (return about -|target| per step), so a pipeline that learns shows the
return rising toward 0 and the mean heading action moving toward ``target``; one that does not
has a bug that no tuning of the real reward would fix (``train.py --objective heading-offset``,
``tests/test_learnability.py``).
"""

from __future__ import annotations

import numpy as np
from pettingzoo.utils.wrappers import BaseParallelWrapper

from ..guidance.dynamics import wrap_angle

PROBE_TARGET = 0.5  # the heading residual (action units) the probe pays for


class HeadingOffsetReward(BaseParallelWrapper):
    """Reward = -|heading residual flown - target| (see the module docstring); the env's own
    reward terms stay in ``infos`` for reference, under ``"reward_terms"``."""

    def __init__(self, env, target: float = PROBE_TARGET) -> None:
        super().__init__(env)
        if not -1.0 <= target <= 1.0:
            raise ValueError(f"probe target must lie in [-1, 1] (the action range), got {target}")
        sc = env.unwrapped.scenario
        if sc.action_mode != "residual" or sc.residual_heading_scale == 0.0:
            raise ValueError("the heading-offset probe needs action_mode='residual' and residual_heading_scale > 0")
        self.target = float(target)
        self._scale = sc.residual_heading_scale

    def step(self, actions):
        obs, _, terms, truncs, infos = self.env.step(actions)
        rewards = {}
        for a, info in infos.items():
            delta = float(wrap_angle(np.float64(info["heading_cmd"] - info["expert_heading"]))) / self._scale
            rewards[a] = -abs(delta - self.target)
        return obs, rewards, terms, truncs, infos
