"""The batched env: E fields at once fly bit for bit as each field alone, auto-resets included."""

from __future__ import annotations

import numpy as np
import pytest

from ewf_env import parallel_env, vector_env
from ewf_env.core.rewards import REWARD_TERMS
from ewf_env.core.scenario import ScenarioError
from ewf_env.suite import suite_scenario

OPEN = [suite_scenario("open", s) for s in (95_100, 95_101, 95_102, 95_104)]  # 7, 6, 6, 8 UAVs; 7, 7, 5, 3 obstacles


def _fly_batched(scenarios, seed, steps, actions, **kw):
    venv = vector_env(scenarios, **kw)
    obs, infos = venv.reset(seed=seed)
    log = [(obs.copy(), None, None, None, infos["active"].copy())]
    for t in range(steps):
        obs, rew, term, trunc, infos = venv.step(actions[t])
        log.append((obs.copy(), rew, term, trunc, infos))
    venv.close()
    return log


def _fly_alone(scenario, e, seed, steps, actions, **kw):
    """Field e as a ParallelEnv: reset with seed + e, reset again (no seed) whenever it ends."""
    env = parallel_env(scenario, **kw)
    obs, _ = env.reset(seed=seed + e)
    log = [(obs, None, None, None, None)]
    for t in range(steps):
        act = {a: actions[t, e, env._index[a]].astype(np.float32) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(act)
        final = obs
        if not env.agents:
            obs, _ = env.reset()
        log.append((obs, rew, term, trunc, infos, final))
    env.close()
    return log


def _compare(scenarios, steps, seed=3, **kw):
    rng = np.random.default_rng(seed)
    n_max = max(len(s["start_positions"]) for s in scenarios)
    actions = rng.uniform(-1, 1, size=(steps, len(scenarios), n_max, 2)).astype(np.float32)
    batched = _fly_batched(scenarios, seed, steps, actions, **kw)
    ends = sum(int(b[4]["episode_end"].sum()) for b in batched[1:])
    collisions = sum(int(b[4]["collided"].sum()) for b in batched[1:])
    for e, sc in enumerate(scenarios):
        alone = _fly_alone(sc, e, seed, steps, actions, **kw)
        for t in range(steps + 1):
            b_obs = batched[t][0][e]
            a_obs = alone[t][0]
            for a, o in a_obs.items():
                assert np.array_equal(b_obs[int(a[4:])], o), (e, t, a)
            if t == 0:
                continue
            _, rew, term, trunc, infos = batched[t]
            _, a_rew, a_term, a_trunc, a_infos, a_final = alone[t]
            assert (
                sorted(int(a[4:]) for a in a_rew)
                == np.nonzero(batched[t - 1][4][e] if t == 1 else batched[t - 1][4]["active"][e])[0].tolist()
            )
            for a in a_rew:
                i = int(a[4:])
                assert rew[e, i] == a_rew[a] and term[e, i] == a_term[a] and trunc[e, i] == a_trunc[a], (e, t, a)
                for k in REWARD_TERMS:
                    assert infos["reward_terms"][k][e, i] == a_infos[a]["reward_terms"][k]
                assert infos["heading_cmd"][e, i] == a_infos[a]["heading_cmd"]
            if infos["episode_end"][e]:
                for a, o in a_final.items():
                    assert np.array_equal(infos["final_observation"][e, int(a[4:])], o)
    return ends, collisions


def test_batched_fields_fly_as_each_field_alone_across_auto_resets():
    # short episodes (max_cycles) so that every field ends and restarts inside the run
    ends, _ = _compare(
        OPEN, 260, max_cycles=120, observation_frame="body", reward_profile="safety", residual_gate="threat"
    )
    assert ends >= len(OPEN) * 2


def test_batched_exact_sensing_centroid_anchor_and_comm_range():
    ends, _ = _compare(
        OPEN[:3], 150, max_cycles=70, sensing="exact", anchor="centroid", comm_range=40.0, k_neighbours=6
    )
    assert ends >= 3


def test_collisions_end_a_uav_not_the_field_and_match_alone():
    # absolute actions with random headings make UAVs of a tight formation collide
    ends, collisions = _compare(
        [suite_scenario("open", 95_103), suite_scenario("open", 95_104)],
        200,
        seed=5,
        max_cycles=90,
        action_mode="absolute",
        formation_spacing=3.0,
    )
    assert ends >= 2 and collisions >= 2


def test_shapes_spaces_and_padding():
    venv = vector_env(OPEN)
    obs, infos = venv.reset(seed=0)
    n = [len(s["start_positions"]) for s in OPEN]
    assert obs.shape == (4, max(n), venv.single_observation_space.shape[0]) and obs.dtype == np.float32
    assert infos["active"].sum(axis=1).tolist() == n
    pad = ~infos["active"]
    assert not obs[pad].any()  # padding rows are zeros
    obs, rew, term, trunc, infos = venv.step(np.zeros((4, max(n), 2), np.float32))
    assert rew.shape == term.shape == trunc.shape == (4, max(n))
    assert not rew[pad].any() and not term[pad].any()
    venv.close()


@pytest.mark.parametrize(
    "bad, match",
    [
        (lambda a: a[:, :3], r"shape \(num_envs, n_uavs, 2\) = \(2, 7, 2\).*\(2, 3, 2\)"),
        (lambda a: a.astype(str), r"real numbers"),
        (lambda a: _set(a, (1, 2), np.nan), r"field 1, uav_2 must be finite"),
        (lambda a: _set(a, (0, 4), 1.5), r"field 0, uav_4 must be in \[-1, 1\]"),
    ],
)
def test_bad_actions_name_the_field_and_change_nothing(bad, match):
    venv = vector_env(OPEN[:2])
    venv.reset(seed=0)
    before = (venv.core.position.copy(), venv.core.t.copy())
    with pytest.raises(ValueError, match=match):
        venv.step(bad(np.zeros((2, 7, 2), np.float32)))
    assert np.array_equal(venv.core.position, before[0]) and np.array_equal(venv.core.t, before[1])
    venv.step(np.zeros((2, 7, 2), np.float32))  # still usable
    venv.close()


def _set(a, idx, value):
    a[idx] = value
    return a


def test_inactive_rows_are_ignored_even_when_nan():
    venv = vector_env(OPEN[:2])  # field 1 has 6 UAVs: row 6 is padding
    venv.reset(seed=0)
    act = np.zeros((2, 7, 2), np.float32)
    act[1, 6] = np.nan
    venv.step(act)
    venv.close()


def test_bad_scenarios_name_the_field():
    with pytest.raises(ScenarioError, match=r"field 1: .*v_max"):
        vector_env(["paper", dict(suite_scenario("open", 95_100), v_max=-1.0)])
    with pytest.raises(ScenarioError, match=r"field 1: d_safe_uav .*differs"):
        vector_env(OPEN[:1] + [dict(OPEN[1], d_safe_uav=4.0)])
    with pytest.raises(ScenarioError, match=r"field 1: k_neighbours resolves to 5"):
        vector_env([dict(OPEN[0], k_neighbours=None), dict(OPEN[1], k_neighbours=None)])  # min(N - 1, 6): 6 and 5
    with pytest.raises(ValueError, match="num_envs"):
        vector_env("paper", num_envs=0)
    with pytest.raises(RuntimeError, match="before reset"):
        vector_env("paper", num_envs=2).step(np.zeros((2, 5, 2)))


def test_only_near_spheres_are_placed_and_contacts_are_the_same():
    # the batch places only spheres that may touch something (FieldBatch._near); placing all
    # every step must give the same contacts, step by step
    fields = [suite_scenario("open", 95_103), suite_scenario("open", 95_104)]
    kw = dict(max_cycles=90, action_mode="absolute", formation_spacing=3.0)
    rng = np.random.default_rng(5)
    actions = rng.uniform(-1, 1, size=(200, 2, 8, 2)).astype(np.float32)
    runs = []
    for push_all in (False, True):
        venv = vector_env(fields, **kw)
        venv.core.push_all = push_all
        venv.reset(seed=5)
        runs.append([venv.step(actions[t])[4]["collided"].copy() for t in range(200)])
        venv.close()
    assert sum(c.sum() for c in runs[0]) >= 2
    assert all(np.array_equal(a, b) for a, b in zip(*runs))
