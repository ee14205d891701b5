"""Training-only reward shaping: ``train.py --success-bonus W``.

The env's return does not rank policies as success does (measured in docs/training.md: a policy
that recovers the formation in 1 field of 40 returns more than the expert, which recovers it in
33): the formation term sums the error over the whole flight, where the avoidance manoeuvres
dominate it, and success asks for every UAV within 0.5 m of its slot at the goal step. This
wrapper adds ``W`` to the last reward of every UAV that succeeded in its episode
(``info["uav_success"]``, the one definition in ``ewf_env.core.outcome``), so the return pays
for exactly what success counts. The env's reward and its terms, and every harness number, are
unchanged: it shapes what the learner sees, nothing else.
"""

from __future__ import annotations

import numpy as np

try:
    from stable_baselines3.common.vec_env import VecEnvWrapper
except ModuleNotFoundError:  # importable for its docstring without the train extra
    VecEnvWrapper = object  # type: ignore[assignment,misc]


class SuccessBonus(VecEnvWrapper):
    """``bonus`` on the final reward of each UAV-episode that succeeded (module docstring)."""

    def __init__(self, venv, bonus: float) -> None:
        super().__init__(venv)
        self.bonus = float(bonus)

    def reset(self):
        return self.venv.reset()

    def step_wait(self):
        obs, rewards, dones, infos = self.venv.step_wait()
        for j in np.flatnonzero(dones):
            if infos[j].get("uav_success"):
                rewards[j] += self.bonus
        return obs, rewards, dones, infos
