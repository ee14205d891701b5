"""The episode layer and the Gymnasium vector views: the two auto-reset modes give every slot the same
transitions, Gymnasium's vector wrappers and ``make_vec`` work on the batched core."""

from __future__ import annotations

import gymnasium
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from gymnasium.wrappers import vector as vw

import ewf_env
from ewf_env import parallel_env, uav_slot_env, vector_env
from ewf_env.core.vector import UAVSlotVectorEnv
from ewf_env.suite import SuiteFieldSampler, suite_scenario
from ewf_env.suite.envs import slot_fields

KW = dict(action_repeat=3, max_cycles=90, observation_frame="body", reward_profile="safety", residual_gate="threat")


def _slot_episodes(mode, steps: int, seed: int = 4, formation_spacing: float | None = None):
    """Per slot, its transitions (obs, reward, terminated, truncated, cut, next obs) in order; the
    slot's k-th transition takes ``actions[k, slot]`` whatever the mode."""
    extra = {} if formation_spacing is None else {"formation_spacing": formation_spacing, "action_mode": "absolute"}
    fields = [SuiteFieldSampler("open", "train", n_uavs=n, stop=95_000) for n in (5, 7)]
    env = UAVSlotVectorEnv(fields, autoreset_mode=mode, **KW, **extra)
    rng = np.random.default_rng(seed)
    actions = rng.uniform(-1, 1, size=(steps, env.num_envs, 2))
    obs, _ = env.reset(seed=seed)
    log = [[] for _ in range(env.num_envs)]
    count = np.zeros(env.num_envs, dtype=int)
    resetting = np.zeros(env.num_envs, dtype=bool)
    while count.min() < steps:
        act = actions[np.minimum(count, steps - 1), np.arange(env.num_envs)]
        nxt, rew, term, trunc, infos = env.step(act)
        for j in range(env.num_envs):
            if resetting[j]:  # NEXT_STEP: this call reset the slot
                assert rew[j] == 0.0 and not term[j] and not trunc[j]
                continue
            done = term[j] or trunc[j]
            last = infos["final_obs"][j] if mode == AutoresetMode.SAME_STEP and done else nxt[j]
            log[j].append((obs[j].copy(), rew[j], term[j], trunc[j], infos["episode_cut"][j], np.array(last)))
            count[j] += 1
        resetting = (term | trunc) if mode == AutoresetMode.NEXT_STEP else resetting
        obs = nxt.copy()
    seeds = env.episode_seeds
    env.close()
    return [slot[:steps] for slot in log], seeds


@pytest.mark.parametrize("spacing", [None, 3.0])
def test_next_step_and_same_step_give_every_slot_the_same_transitions(spacing):
    # 3.0 m spacing with absolute actions: collisions, so cut episodes
    a, _ = _slot_episodes(AutoresetMode.NEXT_STEP, 120, formation_spacing=spacing)
    b, _ = _slot_episodes(AutoresetMode.SAME_STEP, 120, formation_spacing=spacing)
    ends = cuts = 0
    for slot_a, slot_b in zip(a, b):
        for x, y in zip(slot_a, slot_b):
            assert np.array_equal(x[0], y[0]) and np.array_equal(x[5], y[5])
            assert x[1:5] == y[1:5]
            ends += bool(x[2] or x[3])
            cuts += bool(x[4])
    assert ends >= 12  # every slot's field ended at least once (max_cycles 90 = 30 decisions)
    if spacing is not None:
        assert cuts >= 1


def test_record_episode_statistics_counts_each_episode_whole():
    env = vw.RecordEpisodeStatistics(uav_slot_env("open", num_envs=10, n_uavs=5, max_cycles=40, action_repeat=2))
    obs, _ = env.reset(seed=0)
    returns = np.zeros(env.num_envs)
    resetting = np.zeros(env.num_envs, dtype=bool)
    seen = 0
    for _ in range(60):
        obs, rew, term, trunc, infos = env.step(np.zeros((env.num_envs, 2)))
        returns = np.where(resetting, 0.0, returns + rew)
        done = term | trunc
        if done.any():
            assert np.allclose(infos["episode"]["r"][done], returns[done])
            assert (infos["episode"]["l"][done] == 20).all()  # 40 steps held 2 at a time
            seen += int(done.sum())
        resetting = done
    assert seen >= 20


def test_gymnasium_vector_wrappers_on_both_views():
    for make in (
        lambda: vector_env("paper", num_envs=2, max_cycles=30),
        lambda: uav_slot_env("open", num_envs=11, n_uavs=(5, 6), max_cycles=30),
    ):
        env = vw.DictInfoToList(vw.ClipAction(vw.NormalizeObservation(vw.RecordEpisodeStatistics(make()))))
        obs, infos = env.reset(seed=1)
        assert isinstance(infos, list) and len(infos) == env.num_envs
        assert env.observation_space.shape == obs.shape
        big = np.full(env.action_space.shape, 3.0)  # out of range: clipped by ClipAction, not refused
        for _ in range(35):
            obs, rew, term, trunc, infos = env.step(big)
        assert np.isfinite(obs).all() and rew.shape == (env.num_envs,)
        assert isinstance(infos[0]["reward_terms"], dict)
        env.close()


def test_slots_without_infos_step_the_same():
    runs = []
    for infos in (True, False):
        env = uav_slot_env("open", num_envs=11, n_uavs=(5, 6), max_cycles=30, action_repeat=2, infos=infos)
        rng = np.random.default_rng(3)
        out = [env.reset(seed=4)]
        out += [env.step(rng.uniform(-1, 1, (11, 2))) for _ in range(40)]  # episodes end and reset
        runs.append(out)
        env.close()
    for full, lean in zip(*runs):
        assert lean[-1] == {} and full[-1]
        for a, b in zip(full[:-1], lean[:-1]):
            np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="infos=False drops the last observations"):
        uav_slot_env("open", num_envs=5, autoreset_mode=AutoresetMode.SAME_STEP, infos=False)


def test_make_vec_returns_the_batched_core_and_sync_the_single_envs():
    import ewf_env  # noqa: F401  (registers the ids)

    v = gymnasium.make_vec("ewf/UAVSlots-v0", num_envs=16, vectorization_mode="vector_entry_point", max_cycles=20)
    assert isinstance(v.unwrapped, UAVSlotVectorEnv) and v.num_envs == 16
    assert v.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    assert v.unwrapped.slots == [6, 5, 5]
    obs, _ = v.reset(seed=0)
    assert obs.shape == v.observation_space.shape
    v.close()
    s = gymnasium.make_vec("ewf/UAVSlots-v0", num_envs=2, vectorization_mode="sync", max_cycles=20)
    obs, _ = s.reset(seed=0)
    assert obs.shape == (2, *s.single_observation_space.shape) == (2, v.single_observation_space.shape[0])
    s.close()


def test_slot_counts_and_their_errors():
    assert slot_fields(64, [5], 5, 10) == [6] * 4 + [5] * 8
    assert slot_fields(11, [5, 6], 5, 10) == [5, 6]
    assert sum(slot_fields(97, [5, 6, 7], 5, 10)) == 97
    with pytest.raises(ValueError, match="3 slots cannot be split into fields of 5..10"):
        uav_slot_env("open", num_envs=3)
    with pytest.raises(ValueError, match=r"n_uavs=\[4\]: tier 'open' draws 5..10"):
        uav_slot_env("open", num_envs=8, n_uavs=4)
    with pytest.raises(ValueError, match="num_envs must be an integer"):
        uav_slot_env("open", num_envs=0)


def test_slot_actions_are_checked_and_change_nothing():
    env = uav_slot_env("open", num_envs=5)
    env.reset(seed=0)
    before = env.core.kin.position.copy()
    bad = np.zeros((5, 2))
    bad[3, 1] = np.nan
    with pytest.raises(ValueError, match=r"slot 3 must be finite"):
        env.step(bad)
    with pytest.raises(ValueError, match=r"shape \(5, 2\)"):
        env.step(np.zeros((4, 2)))
    assert np.array_equal(env.core.kin.position, before)
    env.step(np.zeros((5, 2)))
    env.close()


def test_vector_render_draws_each_field_as_the_single_env_does():
    scenarios = [suite_scenario("open", 95_100), suite_scenario("open", 95_104)]
    venv = vector_env(scenarios, render_mode="rgb_array", k_neighbours=6)
    venv.reset(seed=0)
    frames = venv.render()
    assert len(frames) == 2
    for e, sc in enumerate(scenarios):
        env = parallel_env(sc, render_mode="rgb_array", k_neighbours=6)
        env.reset(seed=e)
        assert np.array_equal(frames[e], env.render()), e
        env.close()
    venv.close()
    assert ewf_env.VectorFormationEnv.metadata["render_fps"] == 50


def test_clip_actions_clips_finite_actions_and_still_refuses_nan():
    fields = [SuiteFieldSampler("open", "train", n_uavs=5, stop=95_000)]
    a, b = UAVSlotVectorEnv(fields, clip_actions=True), UAVSlotVectorEnv(fields)
    a.reset(seed=0)
    b.reset(seed=0)
    big = np.full((5, 2), 3.0)
    assert np.array_equal(a.step(big)[0], b.step(np.ones((5, 2)))[0])  # 3 flies as 1
    big[2, 1] = np.nan
    with pytest.raises(ValueError, match="slot 2 must be finite"):
        a.step(big)
    with pytest.raises(ValueError, match=r"slot 0 must be in \[-1, 1\]"):
        b.step(np.full((5, 2), 3.0))
    a.close()
    b.close()
