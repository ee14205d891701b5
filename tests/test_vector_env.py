"""The batched env: E fields at once fly bit for bit as each field alone, auto-resets included."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from ewf_env import parallel_env, vector_env
from ewf_env.core.rewards import REWARD_TERMS
from ewf_env.core.scenario import ScenarioError
from ewf_env.suite import suite_scenario

OPEN = [suite_scenario("open", s) for s in (95_100, 95_101, 95_102, 95_104)]  # 7, 6, 6, 8 UAVs; 7, 7, 5, 3 obstacles


def _episodes_batched(scenarios, seed, steps, actions, mode, **kw):
    """Each field's episodes as the vector env flies them: [reset obs, (acted, uav rewards, flags,
    infos, obs after), ...]; field e's k-th transition takes ``actions[k, e]`` whatever the mode."""
    venv = vector_env(scenarios, autoreset_mode=mode, **kw)
    obs, infos = venv.reset(seed=seed)
    E = len(scenarios)
    eps = [[[obs[e].copy()]] for e in range(E)]
    count = np.zeros(E, dtype=int)
    active = infos["active"].copy()
    while count.min() < steps:
        act = actions[np.minimum(count, steps - 1), np.arange(E)]
        obs, rew, term, trunc, infos = venv.step(act)
        assert rew.shape == term.shape == trunc.shape == (E,)
        for e in range(E):
            if mode == AutoresetMode.NEXT_STEP and not active[e].any():  # the reset step
                assert rew[e] == 0.0 and not term[e] and not trunc[e]
                eps[e].append([obs[e].copy()])
                continue
            last = obs[e] if mode == AutoresetMode.NEXT_STEP or not (term[e] or trunc[e]) else infos["final_obs"][e]
            step_infos = infos["final_info"] if mode == AutoresetMode.SAME_STEP and (term[e] or trunc[e]) else infos
            assert rew[e] == infos["uav_reward"][e].sum() and not infos["uav_reward"][e][~active[e]].any()
            eps[e][-1].append(
                (
                    active[e].copy(),
                    infos["uav_reward"][e].copy(),
                    infos["uav_terminated"][e].copy(),
                    infos["uav_truncated"][e].copy(),
                    {k: step_infos["reward_terms"][k][e].copy() for k in REWARD_TERMS},
                    step_infos["heading_cmd"][e].copy(),
                    np.array(last),
                    bool(term[e] or trunc[e]),
                )
            )
            count[e] += 1
            if mode == AutoresetMode.SAME_STEP and (term[e] or trunc[e]):
                eps[e].append([obs[e].copy()])
        active = infos["active"].copy()
    venv.close()
    return eps


def _episodes_alone(scenario, e, seed, steps, actions, **kw):
    """Field e as a ParallelEnv: reset with seed + e, reset again (no seed) whenever it ends."""
    env = parallel_env(scenario, **kw)
    obs, _ = env.reset(seed=seed + e)
    eps = [[obs]]
    for t in range(steps):
        act = {a: actions[t, e, env._index[a]].astype(np.float32) for a in env.agents}
        obs, rew, term, trunc, infos = env.step(act)
        eps[-1].append((rew, term, trunc, infos, obs, not env.agents))
        if not env.agents:
            obs, _ = env.reset()
            eps.append([obs])
    env.close()
    return eps


def _compare(scenarios, steps, seed=3, **kw):
    rng = np.random.default_rng(seed)
    n_max = max(len(s["start_positions"]) for s in scenarios)
    actions = rng.uniform(-1, 1, size=(steps, len(scenarios), n_max, 2)).astype(np.float32)
    ends = collisions = 0
    for mode in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
        batched = _episodes_batched(scenarios, seed, steps, actions, mode, **kw)
        for e, sc in enumerate(scenarios):
            alone = _episodes_alone(sc, e, seed, steps, actions, **kw)
            got = batched[e][: len(alone)]
            assert len(got) == len(alone)
            for k, (b_ep, a_ep) in enumerate(zip(got, alone)):
                for a, o in a_ep[0].items():
                    assert np.array_equal(b_ep[0][int(a[4:])], o), (mode, e, k, "reset", a)
                for t, (b, a_step) in enumerate(zip(b_ep[1:], a_ep[1:])):
                    acted, rew, term, trunc, terms, heading, last, done = b
                    a_rew, a_term, a_trunc, a_infos, a_obs, a_done = a_step
                    assert sorted(int(a[4:]) for a in a_rew) == np.nonzero(acted)[0].tolist(), (mode, e, k, t)
                    assert done == a_done
                    for a in a_rew:
                        i = int(a[4:])
                        assert rew[i] == a_rew[a] and term[i] == a_term[a] and trunc[i] == a_trunc[a], (mode, e, t, a)
                        assert all(terms[n][i] == a_infos[a]["reward_terms"][n] for n in REWARD_TERMS)
                        assert heading[i] == a_infos[a]["heading_cmd"]
                        assert np.array_equal(last[i], a_obs[a]), (mode, e, k, t, a)
                        collisions += bool(a_infos[a]["collided_with"])
            ends += len(alone) - 1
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
    assert obs.shape == (4, max(n), venv.core.layout.space().shape[0]) and obs.dtype == np.float32
    assert infos["active"].sum(axis=1).tolist() == n
    pad = ~infos["active"]
    assert (obs[pad] == venv.episodes.padding_obs).all()  # padding rows: zeros moved into the bounds
    assert venv.observation_space.contains(obs)
    assert venv.observation_space.shape == (4, *venv.single_observation_space.shape) == obs.shape
    assert venv.single_action_space.shape == (max(n), 2) and venv.action_space.shape == (4, max(n), 2)
    obs, rew, term, trunc, infos = venv.step(np.zeros((4, max(n), 2), np.float32))
    assert rew.shape == term.shape == trunc.shape == (4,)
    assert not infos["uav_reward"][pad].any() and not infos["uav_terminated"][pad].any()
    assert venv.observation_space.contains(obs)
    venv.close()


@pytest.mark.parametrize(
    "bad, match",
    [
        (lambda a: a[:, :3], r"shape \(2, 7, 2\).*\(2, 3, 2\)"),
        (lambda a: a.astype(str), r"real numbers"),
        (lambda a: _set(a, (1, 2), np.nan), r"field 1, uav_2 must be finite"),
        (lambda a: _set(a, (0, 4), 1.5), r"field 0, uav_4 must be in \[-1, 1\]"),
    ],
)
def test_bad_actions_name_the_field_and_change_nothing(bad, match):
    venv = vector_env(OPEN[:2])
    venv.reset(seed=0)
    before = (venv.core.kin.position.copy(), venv.core.clock.t.copy())
    with pytest.raises(ValueError, match=match):
        venv.step(bad(np.zeros((2, 7, 2), np.float32)))
    assert np.array_equal(venv.core.kin.position, before[0]) and np.array_equal(venv.core.clock.t, before[1])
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
        runs.append(
            [venv.step(np.where(venv.active[..., None], actions[t], 0.0))[4]["collided"].copy() for t in range(200)]
        )
        venv.close()
    assert sum(c.sum() for c in runs[0]) >= 2
    assert all(np.array_equal(a, b) for a, b in zip(*runs))
