"""The residual-RL options: body-frame observation, closest approach, reward profiles, the threat
gate, masked neighbour padding, and the one definition of success (env, adapter, harness)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ewf_env import parallel_env
from ewf_env.core.outcome import episode_success, uav_success
from ewf_env.core.rewards import CPA_HORIZON, REWARD_PROFILES, REWARD_TERMS, predicted_approach
from ewf_env.core.scenario import ScenarioError, load_scenario
from ewf_env.guidance.dynamics import closest_approach, closing_speed
from ewf_env.guidance.formation import rotate
from ewf_env.suite import suite_scenario

ZERO = np.zeros(2, dtype=np.float32)


def _rotated(sc: dict, angle: float, shift=(0.0, 0.0)) -> dict:
    out = dict(sc)
    out["start_positions"] = (rotate(np.array(sc["start_positions"]), angle) + shift).tolist()
    out["goal"] = (rotate(np.array(sc["goal"]), angle) + shift).tolist()
    obst = np.array(sc["obstacles"])
    out["obstacles"] = np.column_stack([rotate(obst[:, :2], angle) + shift, obst[:, 2]]).tolist()
    out["start_headings"] = float(np.atleast_1d(sc["start_headings"])[0]) + angle
    return out


def _fly(sc, steps: int, **overrides):
    env = parallel_env(sc, **overrides)
    obs, _ = env.reset(seed=0)
    frames = [np.stack([obs[a] for a in env.agents])]
    for _ in range(steps):
        obs, *_ = env.step({a: ZERO for a in env.agents})
        frames.append(np.stack([obs[a] for a in env.possible_agents if a in obs]))
    env.close()
    return frames


def test_body_frame_is_invariant_to_rotating_and_moving_the_field():
    # exact sensing, so the expert's perception is rotation-free; the rays are still cast at fixed
    # inertial angles, and their body-frame resampling (an interpolation) differs with the rotation
    sc = suite_scenario("open", 95_003)
    a = _fly(sc, 400, observation_frame="body", sensing="exact")
    b = _fly(_rotated(sc, 1.1, (300.0, -200.0)), 400, observation_frame="body", sensing="exact")
    rays = parallel_env(sc, observation_frame="body").layout.slices["rays"]
    keep = np.ones(a[0].shape[1], dtype=bool)
    keep[rays] = False
    for fa, fb in zip(a, b):
        assert np.allclose(fa[:, keep], fb[:, keep], atol=2e-3)
        assert np.allclose(fa[:, rays], fb[:, rays], atol=0.15)
    # the inertial observation does change with the rotation
    c, d = _fly(sc, 1, sensing="exact")[0], _fly(_rotated(sc, 1.1), 1, sensing="exact")[0]
    assert not np.allclose(c, d, atol=1e-2)


def test_body_observation_is_scaled_and_inside_its_space():
    env = parallel_env(suite_scenario("open", 95_001), observation_frame="body")
    obs, _ = env.reset(seed=0)
    space = env.observation_space("uav_0")
    worst = 0.0
    for _ in range(1500):
        obs, *_ = env.step({a: ZERO for a in env.agents})
        for o in obs.values():
            assert space.contains(o)
            assert np.all(np.isfinite(o))
        worst = max(worst, float(np.abs(np.stack(list(obs.values()))).max()))
    assert worst < 20.0  # O(1) features: no raw metres
    s = env.layout.slices
    nb = obs["uav_0"][s["neighbours"]].reshape(-1, 8)
    assert nb.shape[0] == 9 and set(np.unique(nb[:, 4])) <= {0.0, 1.0}
    env.close()


def test_body_observation_cannot_be_decoded_for_scripted_policies():
    env = parallel_env("paper", observation_frame="body")
    obs, _ = env.reset(seed=0)
    with pytest.raises(NotImplementedError, match="inertial"):
        env.layout.decode(obs["uav_0"])
    env.close()


def test_closest_approach_and_closing_speed():
    # head-on at 10 m/s combined, 100 m apart, 3 m lateral offset: t* = 10 s, d* = 3 m
    rel, vel = np.array([100.0, 3.0]), np.array([-10.0, 0.0])
    t, d = closest_approach(rel, vel, horizon=20.0)
    assert math.isclose(float(t), 10.0) and math.isclose(float(d), 3.0)
    assert math.isclose(float(closing_speed(rel, vel)), 10.0 * 100.0 / math.hypot(100.0, 3.0))
    t, d = closest_approach(rel, vel, horizon=5.0)  # clipped: d at 5 s
    assert math.isclose(float(t), 5.0) and math.isclose(float(d), math.hypot(50.0, 3.0))
    t, d = closest_approach(rel, -vel, CPA_HORIZON)  # diverging: now is the closest
    assert float(t) == 0.0 and math.isclose(float(d), math.hypot(100.0, 3.0))
    t, d = closest_approach(rel, np.zeros(2), CPA_HORIZON)  # no relative motion
    assert float(t) == 0.0 and math.isclose(float(d), math.hypot(100.0, 3.0))


def test_predicted_approach_pays_for_a_coming_near_miss_only():
    pos = np.array([[0.0, 0.0], [40.0, 2.0]])
    vel_meet = np.array([[10.0, 0.0], [-10.0, 0.0]])  # 2 m pass in 2 s
    vel_part = -vel_meet
    pairs = ~np.eye(2, dtype=bool)
    none = np.zeros((0, 3))
    meet = predicted_approach(pos, vel_meet, pairs, none, np.ones(2, bool), 5.0, 30.0)
    part = predicted_approach(pos, vel_part, pairs, none, np.ones(2, bool), 5.0, 30.0)
    assert np.all(meet > 0.5) and np.all(part == 0.0)


def test_reward_profiles_fill_unset_weights_and_explicit_weights_win():
    sc = load_scenario("paper")
    assert {k: getattr(sc, k) for k in REWARD_PROFILES["default"]} == REWARD_PROFILES["default"]
    safe = load_scenario("paper", reward_profile="safety", w_collision=7.0)
    expected = dict(REWARD_PROFILES["safety"], w_collision=7.0)
    assert {k: getattr(safe, k) for k in expected} == expected
    # a profile change on a loaded scenario reaches the weights it filled, not the explicit one
    again = load_scenario(safe, reward_profile="default")
    assert again.w_formation == REWARD_PROFILES["default"]["w_formation"] and again.w_collision == 7.0
    with pytest.raises(ScenarioError, match="reward_profile"):
        load_scenario("paper", reward_profile="fast")
    for field, bad in (("residual_gate", "always"), ("observation_frame", "polar")):
        with pytest.raises(ScenarioError, match=field):
            load_scenario("paper", **{field: bad})


def test_safety_profile_reports_every_term_and_default_profile_pays_nothing_new():
    for profile in ("default", "safety"):
        env = parallel_env(suite_scenario("open", 95_001), reward_profile=profile)
        env.reset(seed=0)
        sums = dict.fromkeys(REWARD_TERMS, 0.0)
        while env.agents:
            _, rewards, _, _, infos = env.step({a: ZERO for a in env.agents})
            for a, info in infos.items():
                assert set(info["reward_terms"]) == set(REWARD_TERMS)
                assert math.isclose(sum(info["reward_terms"].values()), rewards[a], rel_tol=1e-9, abs_tol=1e-9)
                for k, v in info["reward_terms"].items():
                    sums[k] += v
        env.close()
        new = ("intrusion", "entry", "closest_approach")
        if profile == "default":
            assert all(sums[k] == 0.0 for k in new)
        else:  # this field has UAV-UAV near misses for the expert
            assert all(sums[k] < 0.0 for k in new), sums


def test_threat_gate_silences_the_residual_in_open_air():
    # no threat sensed at the start of the paper run (E_uav ~ 1): a gated residual changes ~nothing
    env = parallel_env("paper", residual_gate="threat")
    env.reset(seed=0)
    ref = parallel_env("paper")
    ref.reset(seed=0)
    push = np.array([1.0, 1.0], dtype=np.float32)
    for _ in range(50):
        assert np.all(env.field.expert.e_uav > 1.0 - 1e-5)  # slot neighbours sit right at the 12 m range
        env.step({a: push for a in env.agents})
        ref.step({a: ZERO for a in ref.agents})
    assert np.allclose(env.field.position, ref.field.position, atol=1e-4)
    # ungated, the same residual moves the UAVs
    free = parallel_env("paper")
    free.reset(seed=0)
    for _ in range(50):
        free.step({a: push for a in free.agents})
    assert not np.allclose(free.field.position, ref.field.position)
    for e in (env, ref, free):
        e.close()


def test_neighbour_slots_beyond_the_uav_count_are_masked_padding():
    env = parallel_env("paper", k_neighbours=9)
    obs, _ = env.reset(seed=0)
    nb = obs["uav_0"][env.layout.slices["neighbours"]].reshape(9, 5)
    assert np.all(nb[:4, 4] == 1.0) and np.all(nb[4:] == 0.0)
    # the expert flies as with exactly N - 1 slots
    exact = parallel_env("paper")
    exact.reset(seed=0)
    for _ in range(300):
        env.step({a: ZERO for a in env.agents})
        exact.step({a: ZERO for a in exact.agents})
    assert np.array_equal(env.field.position, exact.field.position)
    with pytest.raises(ScenarioError, match="k_neighbours"):
        load_scenario("paper", k_neighbours=65)
    env.close()
    exact.close()


def test_success_definition_is_one():
    ok = uav_success(True, np.array([False, False]), np.array([False, True]), np.array([0.1, 0.2]))
    assert ok.tolist() == [True, False] and not episode_success(ok)
    assert uav_success(False, np.zeros(2, bool), np.zeros(2, bool), None).tolist() == [False, False]
    assert uav_success(True, np.zeros(2, bool), np.zeros(2, bool), np.array([0.4, np.nan])).tolist() == [True, False]
    assert episode_success(np.array([True, True])) and not episode_success(np.array([], bool))


@pytest.mark.parametrize("seed", [95_001, 95_002])
def test_env_and_harness_agree_on_per_uav_success(seed):
    from baselines.metrics import episode_metrics
    from ewf_env.analysis.rollout import run_episode, zero_residual
    from ewf_env.core.formation_env import EWFFormationEnv

    env = EWFFormationEnv(suite_scenario("open", seed))
    traj = run_episode(env, zero_residual, seed=0)
    m = episode_metrics(traj, env.scenario)
    flags = env.uav_success()
    assert math.isclose(m["uav_success"], float(flags.mean()))
    assert m["success"] == episode_success(flags)
    assert m["success"] == (not m["collision"] and not m["violation"] and m["goal"] and m["recovered"])
    env.close()
