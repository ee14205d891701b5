"""Success: the one definition used by the env, the training adapter and the evaluation harness.

A UAV **succeeds** in an episode when the formation's centre reached the goal, the UAV never
touched anything (pybullet contact), never entered a safety range (a live UAV closer than
``d_safe_uav``, centre to centre, or an obstacle surface closer than ``d_safe_obstacle``) and,
at the goal step, was within ``RECOVERY_TOLERANCE`` of its formation position (it recovered the
formation). An **episode succeeds** when every UAV succeeds. The per-UAV success rate of an episode
is the fraction of its UAVs that succeed, so it separates policies where no episode succeeds.

Pure numpy: ``baselines.metrics`` applies it to a recorded trajectory, the env
(``EWFFormationEnv.uav_success``) to what it tracked while stepping.
"""

from __future__ import annotations

import numpy as np

RECOVERY_TOLERANCE = 0.5  # m from the formation position at the goal step


def uav_success(
    goal: bool,
    contact: np.ndarray,
    intrusion: np.ndarray,
    goal_error: np.ndarray | None,
    tolerance: float = RECOVERY_TOLERANCE,
) -> np.ndarray:
    """(N,) bool: which UAVs succeeded (see the module docstring).

    ``contact`` and ``intrusion``: (N,) bool over the whole episode; ``goal_error``: (N,) distance
    to the formation position at the goal step (NaN for a UAV no longer flying), or None if the
    goal was never reached."""
    contact = np.asarray(contact, dtype=bool)
    if not goal or goal_error is None:
        return np.zeros(contact.shape, dtype=bool)
    err = np.asarray(goal_error, dtype=float)
    recovered = np.isfinite(err) & (err <= tolerance)
    return ~contact & ~np.asarray(intrusion, dtype=bool) & recovered


def episode_success(per_uav: np.ndarray) -> bool:
    """The episode succeeded: every UAV did."""
    return bool(np.all(per_uav)) and np.size(per_uav) > 0
