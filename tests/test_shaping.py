"""``train.py --success-bonus W`` (``training.shaping.SuccessBonus``): W on the last reward of each
UAV-episode that succeeded, nothing anywhere else."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

pytestmark = pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None, reason="needs the train extra")


class _Steps:
    """A VecEnv stand-in replaying (rewards, dones, infos) steps."""

    def __init__(self, steps):
        from gymnasium import spaces

        self.steps, self.num_envs = list(steps), 3
        self.observation_space = spaces.Box(-1, 1, (2,))
        self.action_space = spaces.Box(-1, 1, (2,))
        self.render_mode = None

    def reset(self):
        return np.zeros((3, 2), np.float32)

    def step_async(self, actions):
        pass

    def step_wait(self):
        rewards, dones, infos = self.steps.pop(0)
        return np.zeros((3, 2), np.float32), np.array(rewards, np.float32), np.array(dones), infos


def test_the_bonus_lands_on_the_last_reward_of_successful_uav_episodes_only():
    from ewf_env.training.shaping import SuccessBonus

    steps = [
        ([-1.0, -2.0, -3.0], [False, False, False], [{}, {}, {}]),
        ([-1.0, -2.0, -3.0], [True, True, False], [{"uav_success": True}, {"uav_success": False}, {}]),
        ([-1.0, -2.0, -3.0], [False, False, True], [{}, {}, {"uav_success": True}]),
    ]
    env = SuccessBonus(_Steps(steps), 50.0)
    env.reset()
    got = [env.step(np.zeros((3, 2)))[1].tolist() for _ in steps]
    assert got == [[-1.0, -2.0, -3.0], [49.0, -2.0, -3.0], [-1.0, -2.0, 47.0]]


def test_success_bonus_is_checked_where_it_enters(capsys):
    from ewf_env.training.config import parse_args

    with pytest.raises(SystemExit):
        parse_args(["--success-bonus", "-1"])
    assert "--success-bonus must be in [0, 1,000,000]" in capsys.readouterr().err
