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


def test_torchrl_gym_wrapper_on_the_batched_core():
    """TorchRL onto the batch: its GymWrapper over the UAV-slot vector env (auto-reset DISABLED, which
    TorchRL prefers: it resets the sub-envs that are done itself; numeric infos: no nested dicts)."""
    pytest.importorskip("torchrl", reason="torchrl not installed (pip install 'ewf-env[clients]')")
    from gymnasium.vector import AutoresetMode
    from torchrl.collectors import Collector
    from torchrl.envs import GymWrapper
    from torchrl.envs.utils import check_env_specs

    from ewf_env import uav_slot_env

    slots = uav_slot_env("open", num_envs=10, max_cycles=50, action_repeat=5, autoreset_mode=AutoresetMode.DISABLED,
                         numeric_infos=True)  # fmt: skip
    env = GymWrapper(slots)
    assert tuple(env.batch_size) == (10,)
    check_env_specs(env)
    td = env.rollout(30, break_when_any_done=False)  # 10 decisions per episode: 3 episodes per slot
    assert td["next", "done"].sum().item() == 30 and td["observation"].shape == (
        10,
        30,
        slots.single_observation_space.shape[0],
    )
    frames = 0
    collector = Collector(env, policy=None, frames_per_batch=100, total_frames=200)
    for batch in collector:
        frames += batch.numel()
    collector.shutdown()
    assert frames == 200
