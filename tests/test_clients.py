"""Real clients of the env: TorchRL's PettingZooWrapper (skipped without torchrl), PettingZoo's converters."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ewf_env import parallel_env

HEAD_ON = dict(
    start_positions=[[0.0, 0.0], [10.0, 0.0], [0.0, 500.0]],
    start_headings=[0.0, math.pi, 0.0],
    obstacles=[],
    goal=[5000.0, 0.0],
    action_mode="absolute",
    max_cycles=200,
)


def test_reset_infos_have_the_step_infos_keys():
    for numeric in (False, True):
        env = parallel_env(HEAD_ON, numeric_infos=numeric)
        _, reset_infos = env.reset(seed=0)
        _, _, _, _, step_infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
        for a in env.possible_agents:
            assert reset_infos[a].keys() == step_infos[a].keys()
            if numeric:
                assert all(isinstance(v, (int, float)) for v in step_infos[a].values()), step_infos[a]
        env.close()


def test_torchrl_pettingzoo_wrapper_across_a_collision():
    pytest.importorskip("torchrl", reason="torchrl not installed (pip install 'ewf-env[clients]')")
    import torch
    from torchrl.envs import PettingZooWrapper

    env = PettingZooWrapper(parallel_env(HEAD_ON, numeric_infos=True), use_mask=True, done_on_any=False)
    assert env.group_map == {"uav": ["uav_0", "uav_1", "uav_2"]}
    td = env.reset(seed=0)
    assert ("uav", "info", "formation_error") in td.keys(True)
    action = torch.zeros(3, 2)
    action[1, 0] = 1.0  # uav_1 keeps flying -x at uav_0
    collided_at = None
    for t in range(80):
        td.set(("uav", "action"), action)  # an action for every agent of the group, finished or not
        td = env.step(td)["next"]
        mask = td[("uav", "mask")]
        if collided_at is None and not mask.all():
            collided_at = t
            assert mask.tolist() == [False, False, True]
            assert td[("uav", "info", "collided")].flatten().tolist()[:2] == [1.0, 1.0]
    assert collided_at is not None, "the head-on UAVs never collided"
    assert td[("uav", "mask")].tolist() == [False, False, True]  # uav_2 flew on after the collision
    assert torch.isfinite(td[("uav", "observation")]).all()
    env.close()


def test_pettingzoo_converters():
    from pettingzoo.utils.conversions import aec_to_parallel, parallel_to_aec

    aec = parallel_to_aec(parallel_env("paper", max_cycles=5))
    aec.reset(seed=0)
    for _ in aec.agent_iter():
        obs, _, term, trunc, _ = aec.last()
        aec.step(None if term or trunc else np.zeros(2, np.float32))
    par = aec_to_parallel(parallel_to_aec(parallel_env("paper", max_cycles=5)))
    obs, _ = par.reset(seed=0)
    while par.agents:
        obs, *_ = par.step({a: np.zeros(2, np.float32) for a in par.agents})
    par.close()
