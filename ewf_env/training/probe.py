"""The learnability probe: an objective any working residual-RL pipeline must learn.

``HeadingOffsetReward`` replaces the env's reward with -|delta - target| per UAV and step, where
delta = wrap(theta_flown - theta_expert) / residual_heading_scale is the heading residual the env
actually flew (``infos["heading_cmd"]`` and ``infos["expert_heading"]``). The optimum is known and
independent of the state: a heading residual of exactly ``target`` (any speed residual), return 0.
The residual starts at ~0 (return about -|target| per step), so a pipeline that learns shows the
return rising toward 0 and the mean heading action moving toward ``target``; one that does not
has a bug that no tuning of the real reward would fix (``train.py --objective heading-offset``,
``tests/test_learnability.py``). The wrapper lives with the env's other wrappers
(``ewf_env.core.wrappers``), so that building envs never imports training code.
"""

from __future__ import annotations

from ..core.wrappers import PROBE_TARGET, HeadingOffsetReward

__all__ = ["PROBE_TARGET", "HeadingOffsetReward"]
