"""The PettingZoo API of EWFFormationEnv: PettingZoo's own test utilities, plus the checks they miss
(multi-step determinism, seeding of ``reset(seed=None)``, observation bounds and dtype, the
zero-residual / expert contract, reward terms, termination bookkeeping, registry and loading,
pickling, rendering)."""

from __future__ import annotations

import copy
import dataclasses
import gc
import json
import math
import pickle
import warnings

import numpy as np
import pettingzoo
import pytest
from pettingzoo.test import api_test, max_cycles_test, parallel_api_test, render_test, seed_test
from pettingzoo.utils import parallel_to_aec

import ewf_env
from ewf_env import REWARD_TERMS, EWFExpert, EWFFormationEnv, parallel_env

JITTER = dict(start_jitter=2.0, heading_jitter=0.1)


def jittered(max_cycles: int = 200, **kw) -> EWFFormationEnv:
    return parallel_env("paper", **JITTER, max_cycles=max_cycles, **kw)


def zeros(env) -> dict[str, np.ndarray]:
    return {a: np.zeros(2, dtype=np.float32) for a in env.agents}


def random_actions(env, rng: np.random.Generator) -> dict[str, np.ndarray]:
    return {a: rng.uniform(-1.0, 1.0, size=2).astype(np.float32) for a in env.agents}


def assert_obs_equal(o1: dict, o2: dict) -> None:
    assert list(o1) == list(o2)
    for a in o1:
        assert o1[a].dtype == o2[a].dtype
        assert np.array_equal(o1[a], o2[a]), f"observation of {a} differs"


def assert_infos_equal(i1: dict, i2: dict) -> None:
    """Exact equality of nested info dicts (floats compared with ==, lists element-wise)."""
    assert list(i1) == list(i2)
    for a in i1:
        assert i1[a].keys() == i2[a].keys(), a
        for k in i1[a]:
            assert i1[a][k] == i2[a][k], f"infos[{a}][{k}]: {i1[a][k]!r} != {i2[a][k]!r}"


def assert_step_equal(r1: tuple, r2: tuple) -> None:
    o1, rew1, te1, tr1, inf1 = r1
    o2, rew2, te2, tr2, inf2 = r2
    assert_obs_equal(o1, o2)
    assert rew1 == rew2
    assert te1 == te2
    assert tr1 == tr2
    assert_infos_equal(inf1, inf2)


# -- PettingZoo's test utilities --------------------------------------------------------------


def test_parallel_api_test():
    env = jittered(max_cycles=150)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(env, num_cycles=150)
    pz = [w for w in caught if "pettingzoo" in (w.filename or "")]
    assert not pz, [str(w.message) for w in pz]
    env.close()


def test_api_test_on_parallel_to_aec():
    api_test(parallel_to_aec(jittered(max_cycles=100)), num_cycles=100)


def test_api_test_on_module_env():
    api_test(ewf_env.env(**JITTER, max_cycles=100), num_cycles=100)


def test_seed_test():
    seed_test(lambda: parallel_to_aec(jittered(max_cycles=100)), num_cycles=60)


def test_render_test():
    render_test(lambda render_mode=None: ewf_env.env(render_mode=render_mode, max_cycles=50))


def test_max_cycles_test():
    max_cycles_test(ewf_env)


def test_truncation_exactly_at_max_cycles():
    env = jittered(max_cycles=7)
    env.reset(seed=3)
    for t in range(1, 8):
        _, _, te, tr, _ = env.step(zeros(env))
        assert not any(te.values())
        assert all(tr.values()) == (t == 7)
        assert env.agents == ([] if t == 7 else env.possible_agents)
    env.close()


# -- determinism and seeding -------------------------------------------------------------------


def test_multi_step_determinism_1000_steps():
    """Two envs, one seed, the same random actions: everything identical at every step."""
    e1, e2 = jittered(max_cycles=400), jittered(max_cycles=400)
    r1, r2 = e1.reset(seed=11), e2.reset(seed=11)
    assert_obs_equal(r1[0], r2[0])
    assert r1[1] == r2[1]
    rng = np.random.default_rng(12345)
    steps = resets = 0
    while steps < 1100:
        if not e1.agents:
            assert not e2.agents
            r1, r2 = e1.reset(), e2.reset()  # seed=None continues each env's own generator
            assert_obs_equal(r1[0], r2[0])
            resets += 1
            continue
        assert e1.agents == e2.agents
        actions = random_actions(e1, rng)
        out1 = e1.step(actions)
        out2 = e2.step({a: v.copy() for a, v in actions.items()})
        assert_step_equal(out1, out2)
        assert np.array_equal(e1.state(), e2.state())
        steps += 1
    assert resets >= 2  # the comparison went through resets with seed=None too
    e1.close()
    e2.close()


def test_different_seed_gives_different_observations():
    e1, e2 = jittered(), jittered()
    o1, _ = e1.reset(seed=1)
    o2, _ = e2.reset(seed=2)
    assert any(not np.array_equal(o1[a], o2[a]) for a in o1)
    assert not np.array_equal(e1.state(), e2.state())
    e1.close()
    e2.close()


def test_same_seed_after_other_episodes_gives_same_start():
    env = jittered()
    o1, _ = env.reset(seed=5)
    env.reset(seed=6)
    for _ in range(20):
        env.step(zeros(env))
    o2, _ = env.reset(seed=5)
    assert_obs_equal(o1, o2)
    env.close()


def test_reset_seed_none_continues_generator():
    e1, e2 = jittered(), jittered()
    seq1 = [e1.reset(seed=7)[0], e1.reset()[0], e1.reset(seed=None)[0]]
    seq2 = [e2.reset(seed=7)[0], e2.reset(seed=None)[0], e2.reset()[0]]
    for a, b in zip(seq1, seq2):
        assert_obs_equal(a, b)
    # the generator advanced: the resets after the seeded one are new starts
    assert any(not np.array_equal(seq1[0][a], seq1[1][a]) for a in seq1[0])
    assert any(not np.array_equal(seq1[1][a], seq1[2][a]) for a in seq1[0])
    # and a fresh seed=s reset reproduces the first one (it does not continue)
    assert_obs_equal(e1.reset(seed=7)[0], seq1[0])
    e1.close()
    e2.close()


def test_without_jitter_reset_is_deterministic_regardless_of_seed():
    env = parallel_env("paper")
    o1, _ = env.reset(seed=1)
    o2, _ = env.reset(seed=2)
    assert_obs_equal(o1, o2)
    env.close()


# -- spaces ------------------------------------------------------------------------------------


def _check_obs_in_space(env, obs):
    for a, o in obs.items():
        space = env.observation_space(a)
        assert o.dtype == np.float32, (a, o.dtype)
        assert o.shape == space.shape
        bad = np.nonzero((o < space.low) | (o > space.high) | ~np.isfinite(o))[0]
        assert space.contains(o), f"{a} at t={env.field.t}: out of bounds at {bad.tolist()}: {o[bad].tolist()}"
    s = env.state()
    assert s.dtype == np.float32
    assert env.state_space.contains(s)
    assert np.all(np.isfinite(s))


@pytest.mark.parametrize(
    "kwargs, policy",
    [
        (dict(), "zero"),  # the paper run, to the goal
        (dict(**JITTER, max_cycles=800), "random"),
        (dict(**JITTER, max_cycles=800, sensing="exact"), "random"),
        (dict(**JITTER, max_cycles=600, action_mode="absolute"), "random"),
        (dict(**JITTER, max_cycles=600, anchor="centroid", comm_range=30.0), "random"),
    ],
    ids=["paper-zero", "random", "exact-random", "absolute-random", "centroid-comm-random"],
)
def test_observations_in_space_whole_episode(kwargs, policy):
    env = parallel_env("paper", **kwargs)
    obs, _ = env.reset(seed=4)
    _check_obs_in_space(env, obs)
    rng = np.random.default_rng(4)
    steps = 0
    while env.agents:
        act = zeros(env) if policy == "zero" else random_actions(env, rng)
        obs, rew, _, _, _ = env.step(act)
        _check_obs_in_space(env, obs)
        assert all(isinstance(r, float) and math.isfinite(r) for r in rew.values())
        steps += 1
    if policy == "zero":
        assert env.field.goal_reached
    assert steps > 10
    env.close()


def test_spaces_are_cached_objects():
    env = jittered()
    for a in env.possible_agents:
        assert env.observation_space(a) is env.observation_space(a)
        assert env.action_space(a) is env.action_space(a)
        assert env.action_space(a).shape == (2,)
        assert env.action_space(a).dtype == np.float32
    env.close()


# -- the expert contract -----------------------------------------------------------------------


@pytest.fixture(scope="module")
def zero_residual_infos():
    """Infos of the whole paper run (to the goal) with zero residual actions."""
    env = parallel_env("paper")
    env.reset(seed=0)
    seen = []
    while env.agents:
        seen.append(env.step(zeros(env))[4])
    assert env.field.goal_reached
    env.close()
    return seen


def test_zero_residual_speed_is_expert_speed_exactly(zero_residual_infos):
    for infos in zero_residual_infos:
        for a, info in infos.items():
            assert info["speed_cmd"] == info["expert_speed"], (a, info)


def test_zero_residual_heading_is_expert_heading_up_to_wrap(zero_residual_infos):
    for infos in zero_residual_infos:
        for a, info in infos.items():
            d = (info["heading_cmd"] - info["expert_heading"] + math.pi) % (2 * math.pi) - math.pi
            assert abs(d) < 1e-12, (a, info)


def test_zero_residual_heading_is_expert_heading_exactly(zero_residual_infos):
    for infos in zero_residual_infos:
        for a, info in infos.items():
            assert info["heading_cmd"] == info["expert_heading"], (a, info)


def test_expert_policy_is_zero_residual():
    env = parallel_env("paper", **JITTER)
    expert = EWFExpert(env)
    obs, _ = env.reset(seed=2)
    worst = 0.0
    while env.agents and env.field.t < 1500:
        act = expert.act(obs)
        assert set(act) == set(env.agents)
        for a, v in act.items():
            assert v.shape == (2,) and v.dtype == np.float32
            assert env.action_space(a).contains(v)
            worst = max(worst, float(np.abs(v).max()))
        obs, *_ = env.step(zeros(env))
    assert worst < 1e-4
    env.close()


def test_expert_policy_absolute_mode_matches_zero_residual_trajectory():
    e_abs = parallel_env("paper", action_mode="absolute")
    e_res = parallel_env("paper")
    expert = EWFExpert(e_abs)
    obs, _ = e_abs.reset(seed=0)
    e_res.reset(seed=0)
    max_turn = 0.0
    for _ in range(400):
        obs, _, _, _, infos = e_abs.step(expert.act(obs))
        _, _, _, _, infos_res = e_res.step(zeros(e_res))
        assert e_abs.agents == e_res.agents == e_abs.possible_agents
        assert np.abs(e_abs.field.position - e_res.field.position).max() < 1e-3
        assert np.abs(e_abs.field.speed - e_res.field.speed).max() < 1e-3
        max_turn = max(max_turn, float(np.abs(e_res.field.heading).max()))
    # it must actually have been steering round the first obstacle (met within 400 steps)
    assert max_turn > 0.1, max_turn
    # and a zero action in absolute mode is *not* the expert (the modes really differ)
    e_abs.reset(seed=0)
    for _ in range(50):
        e_abs.step(zeros(e_abs))
    assert np.abs(e_abs.field.position - e_res.field.position).max() > 1.0
    e_abs.close()
    e_res.close()


# -- rewards and infos -------------------------------------------------------------------------

INFO_KEYS = {
    "reward_terms",
    "expert_heading",
    "expert_speed",
    "ewf",
    "speed_case",
    "heading_cmd",
    "speed_cmd",
    "formation_error",
    "collided_with",
}


def test_reward_terms_keys_and_sum():
    env = parallel_env("paper", **JITTER, max_cycles=600)
    obs, infos = env.reset(seed=9)
    assert all(set(i) == INFO_KEYS and not any(i["reward_terms"].values()) for i in infos.values())
    rng = np.random.default_rng(9)
    nonzero = set()
    while env.agents:
        _, rew, _, _, infos = env.step(random_actions(env, rng))
        assert rew.keys() == infos.keys()
        for a, info in infos.items():
            assert INFO_KEYS <= info.keys()
            terms = info["reward_terms"]
            assert set(terms) == set(REWARD_TERMS)
            assert all(isinstance(v, float) and math.isfinite(v) for v in terms.values())
            assert sum(terms.values()) == pytest.approx(rew[a], rel=1e-12, abs=1e-12)
            nonzero |= {k for k, v in terms.items() if v != 0.0}
    assert {"formation", "progress", "action"} <= nonzero
    env.close()


# -- termination bookkeeping ---------------------------------------------------------------------


def _head_on(third: bool):
    pos = [[0.0, 0.0], [10.0, 0.0]] + ([[0.0, 500.0]] if third else [])
    heads = [0.0, math.pi] + ([0.0] if third else [])
    return parallel_env(
        dict(
            start_positions=pos,
            start_headings=heads,
            obstacles=[],
            goal=[5000.0, 0.0],
            action_mode="absolute",
            max_cycles=500,
        )
    )


@pytest.mark.parametrize("third", [False, True])
def test_head_on_collision_terminates_both(third):
    env = _head_on(third)
    env.reset(seed=0)
    # absolute mode: a_heading = 0 -> theta_c = 0 (east), a_heading = 1 -> theta_c = pi (west)
    fly = {
        "uav_0": np.array([0.0, 0.0], np.float32),
        "uav_1": np.array([1.0, 0.0], np.float32),
        "uav_2": np.array([0.0, 0.0], np.float32),
    }
    for _ in range(100):
        live = list(env.agents)
        obs, rew, te, tr, infos = env.step({a: fly[a] for a in live})
        assert set(obs) == set(rew) == set(te) == set(tr) == set(infos) == set(live)
        if any(te.values()):
            break
    else:
        pytest.fail("the head-on UAVs never collided")
    assert te["uav_0"] and te["uav_1"]
    assert infos["uav_0"]["collided_with"] == ["uav_1"]
    assert infos["uav_1"]["collided_with"] == ["uav_0"]
    assert infos["uav_0"]["reward_terms"]["collision"] == -env.scenario.w_collision
    assert "uav_0" not in env.agents and "uav_1" not in env.agents
    assert not env.field.alive[0] and not env.field.alive[1]
    s = env.state()
    assert s[5] == 0.0 and s[11] == 0.0  # alive flags in state()
    if not third:
        assert env.agents == []
        return
    assert not te["uav_2"] and infos["uav_2"]["collided_with"] == []
    assert env.agents == ["uav_2"]
    x_dead = env.field.position[:2].copy()
    for _ in range(20):
        obs, rew, te, tr, infos = env.step({"uav_2": fly["uav_2"]})
        assert set(obs) == {"uav_2"}
        assert not te["uav_2"]
    assert env.agents == ["uav_2"]
    assert np.array_equal(env.field.position[:2], x_dead)  # dead UAVs stay put
    obs, *_ = env.step({"uav_0": fly["uav_0"], "uav_2": fly["uav_2"]})  # a finished agent's action: ignored
    assert set(obs) == {"uav_2"} and np.array_equal(env.field.position[:2], x_dead)
    env.close()


def test_goal_reached_terminates_everyone():
    env = parallel_env(
        dict(start_positions=[[0.0, 0.0], [0.0, 12.0], [0.0, -12.0]], obstacles=[], goal=[40.0, 0.0], max_cycles=1000)
    )
    env.reset(seed=0)
    assert env.field.goal_reached is False
    while env.agents:
        _, rew, te, tr, infos = env.step(zeros(env))
        if not env.field.goal_reached:
            assert not any(te.values())
    assert env.field.goal_reached is True
    assert env.field.t < 1000
    assert all(te.values()) and not any(tr.values())
    assert set(te) == set(env.possible_agents)
    for info in infos.values():
        assert info["reward_terms"]["goal"] == env.scenario.w_goal
        assert info["collided_with"] == []
    centre = env.field.position.mean(axis=0)
    assert np.hypot(*(centre - env.scenario.goal)) <= env.scenario.goal_radius
    env.close()


# -- construction paths ------------------------------------------------------------------------

SMALL = dict(
    start_positions=[[0.0, 0.0], [-10.0, 8.0], [-10.0, -8.0]],
    obstacles=[[60.0, 3.0, 10.0]],
    goal=[300.0, 0.0],
    d_safe_obstacle=10.0,
    d_sense_obstacle=40.0,
    start_jitter=1.0,
    max_cycles=300,
)


def _run(env, steps=30, seed=0):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for _ in range(steps):
        out.append(env.step(zeros(env))[0])
    env.close()
    return out


def test_registry_make():
    par = pettingzoo.make("parallel", "ewf/Formation-v1", max_cycles=20)
    assert isinstance(par.unwrapped, EWFFormationEnv)
    obs, _ = par.reset(seed=0)
    assert set(obs) == set(par.possible_agents) and len(obs) == 5
    for _ in range(20):
        par.step({a: np.zeros(2, np.float32) for a in par.agents})
    assert par.agents == []
    par.close()
    aec = pettingzoo.make("aec", "ewf/Formation-v1", max_cycles=5)
    aec.reset(seed=0)
    assert aec.agent_selection == "uav_0"
    aec.close()
    with pytest.warns(FutureWarning, match="Formation-v1"):  # the documented 0.1 id still works
        old = pettingzoo.make("parallel", "ewf/Formation-v0", max_cycles=5)
    assert isinstance(old.unwrapped, EWFFormationEnv) and old.metadata["name"] == "ewf_formation_v1"
    old.close()


def test_dict_and_json_path_scenarios(tmp_path):
    path = tmp_path / "small.json"
    path.write_text(json.dumps(SMALL))
    a = _run(parallel_env(scenario=dict(SMALL)))
    b = _run(parallel_env(str(path)))
    c = _run(parallel_env(path))
    d = _run(EWFFormationEnv(ewf_env.load_scenario(dict(SMALL))))
    assert len(a[0]) == 3
    for other in (b, c, d):
        for x, y in zip(a, other):
            assert_obs_equal(x, y)


def test_overrides_apply():
    env = parallel_env("paper", max_cycles=17, n_rays=8, k_obstacles=2)
    assert env.max_cycles == 17 and env.scenario.n_rays == 8
    assert env.observation_space("uav_0").shape[0] == parallel_env("paper").observation_space("uav_0").shape[0] - 24 - 6
    env.close()


def test_scenario_parts_partition_the_fields_and_load_flat_or_by_part(tmp_path):
    from ewf_env.core.scenario import FIELD_NAMES, PART_OF, PARTS, Scenario, ScenarioError, load_scenario

    assert len(FIELD_NAMES) == len(set(FIELD_NAMES)) == sum(len(dataclasses.fields(c)) for c in PARTS.values())
    flat = load_scenario("paper")
    by_part: dict = {}
    for name, value in flat.to_dict().items():
        by_part.setdefault(PART_OF[name], {})[name] = value
    path = tmp_path / "parts.json"
    path.write_text(json.dumps(by_part))
    nested = load_scenario(path)
    assert nested.to_dict() == flat.to_dict() and nested.guidance == flat.guidance
    assert nested.d_safe_uav is nested.guidance.d_safe_uav
    # a later value wins field by field, whichever way each is written
    sc = load_scenario(path, look_ahead=25.0, physics={"dt": 0.01})
    assert (sc.look_ahead, sc.dt, sc.v_min) == (25.0, 0.01, flat.v_min)
    with pytest.raises(ScenarioError, match=r"unknown field\(s\) \['look_ahed'\] in scenario part 'guidance'"):
        load_scenario("paper", guidance={"look_ahed": 25.0})
    with pytest.raises(ScenarioError, match="'dt' is given twice"):
        load_scenario({**by_part, "dt": 0.01})
    with pytest.raises(ScenarioError, match="part 'physics' must be a Physics or a dict"):
        Scenario(physics=3)
    with pytest.raises(ScenarioError, match=r"d_safe_uav must be|'d_safe_uav' must be"):
        load_scenario("paper", guidance={"d_safe_uav": -1.0})
    # a copy's fields are its own, as a flat record's were
    twin = copy.copy(flat)
    twin.dt = 0.01
    assert flat.dt == 0.02 and twin.physics is not flat.physics


def test_only_the_layout_part_may_differ_inside_a_batch():
    from ewf_env.core.batch import check_batch
    from ewf_env.core.scenario import LAYOUT_FIELDS, ScenarioError, load_scenario

    base = load_scenario("paper")
    check_batch([base, load_scenario("paper", goal=[800.0, 50.0], max_cycles=90, name="other")])
    for name, value in (("dt", 0.01), ("look_ahead", 25.0), ("n_rays", 16), ("goal_radius", 5.0)):
        assert name not in LAYOUT_FIELDS
        with pytest.raises(ScenarioError, match=rf"field 1: {name} = .* layout part"):
            check_batch([base, load_scenario("paper", **{name: value})])


# -- pickling / copying ----------------------------------------------------------------------


@pytest.mark.parametrize("how", ["pickle", "deepcopy"])
def test_copy_after_reset_steps_like_original(how):
    env = parallel_env("paper", **JITTER, max_cycles=300)
    env.reset(seed=21)
    for _ in range(150):  # well into the episode: the rays already see the first obstacle
        env.step(zeros(env))
    assert (env.field.ray_hits >= 0).any()
    twin = pickle.loads(pickle.dumps(env)) if how == "pickle" else copy.deepcopy(env)
    assert twin.core.world._client is not env.core.world._client
    assert np.array_equal(twin.state(), env.state())
    rng = np.random.default_rng(1)
    for _ in range(150):
        acts = random_actions(env, rng)
        out1 = env.step(acts)
        out2 = twin.step({a: v.copy() for a, v in acts.items()})
        assert_step_equal(out1, out2)
        if not env.agents:
            break
    # both continue the same generator
    assert_obs_equal(env.reset()[0], twin.reset()[0])
    # independent life cycles: closing / collecting the copy leaves the original connected
    twin.close()
    del twin
    gc.collect()
    env.step(zeros(env))
    assert env.render() is None  # render_mode None
    env.close()


def test_copy_of_copy_and_close_original_first():
    env = jittered()
    env.reset(seed=3)
    env.step(zeros(env))
    twin = copy.deepcopy(env)
    twin2 = pickle.loads(pickle.dumps(twin))
    env.close()
    del env
    gc.collect()
    o1 = twin.step(zeros(twin))
    o2 = twin2.step(zeros(twin2))
    assert_step_equal(o1, o2)
    twin2.close()
    twin.step(zeros(twin))
    twin.close()


def test_pickle_before_reset():
    env = jittered()
    twin = pickle.loads(pickle.dumps(env))
    env.close()
    o, _ = twin.reset(seed=0)
    assert len(o) == 5
    twin.step(zeros(twin))
    twin.close()


# -- rendering -----------------------------------------------------------------------------------


def test_rgb_array_render():
    env = jittered(render_mode="rgb_array")
    env.reset(seed=0)
    frames = [env.render()]
    for _ in range(3):
        env.step(zeros(env))
        frames.append(env.render())
    for f in frames:
        assert isinstance(f, np.ndarray)
        assert f.dtype == np.uint8 and f.ndim == 3 and f.shape[2] == 3
        assert f.shape[0] > 0 and f.shape[1] > 0
        assert f.std() > 0  # not a blank image
    env.close()


def test_render_mode_none_returns_none_and_bad_mode_rejected():
    env = jittered()
    env.reset(seed=0)
    assert env.render() is None
    env.close()
    with pytest.raises(ValueError, match="render_mode"):
        parallel_env("paper", render_mode="ansi")


def test_absolute_mode_action_term_measures_distance_from_the_expert():
    env = parallel_env("paper", action_mode="absolute")
    expert = EWFExpert(env)
    obs, _ = env.reset(seed=0)
    for _ in range(50):
        obs, _, _, _, infos = env.step(expert.act(obs))
        assert all(abs(i["reward_terms"]["action"]) < 1e-6 for i in infos.values())
    _, _, _, _, infos = env.step({a: np.array([1.0, 1.0], np.float32) for a in env.agents})
    assert all(i["reward_terms"]["action"] < -1e-3 for i in infos.values())
    env.close()


def test_shallow_copy_does_not_share_the_pybullet_world():
    import copy

    env = parallel_env("paper")
    env.reset(seed=0)
    twin = copy.copy(env)
    assert twin.core.world is not env.core.world
    twin.close()
    env.step({a: np.zeros(2, np.float32) for a in env.agents})  # the original still works
    deep = copy.deepcopy(env)
    deep.render_mode = "rgb_array"
    assert deep.render().dtype == np.uint8  # render rebuilds the world of a copy
    deep.close()
    env.close()


@pytest.mark.parametrize("frame", ["inertial", "body"])
def test_observation_bounds_are_finite_and_hold(frame):
    from ewf_env.suite import suite_scenario

    for sc in ("paper", suite_scenario("hard", 7)):
        env = parallel_env(sc, observation_frame=frame, max_cycles=1500)
        space = env.observation_space("uav_0")
        assert np.isfinite(space.low).all() and np.isfinite(space.high).all()
        obs, _ = env.reset(seed=0)
        rng = np.random.default_rng(0)
        while env.agents:
            assert all(space.contains(o) for o in obs.values())
            obs, *_ = env.step(random_actions(env, rng))
        env.close()


def test_api_test_does_not_warn_about_infinite_bounds():
    import warnings

    from pettingzoo.test import parallel_api_test

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        parallel_api_test(parallel_env("paper", max_cycles=30), num_cycles=30)
    assert not [w for w in caught if "infinity" in str(w.message)]


def test_one_box_for_every_field_of_a_tier():
    # a model trained on some fields loads on any other (SB3 compares spaces exactly)
    from ewf_env.suite import suite_scenario

    for frame in ("inertial", "body"):
        spaces = [
            parallel_env(suite_scenario("open", s), observation_frame=frame).observation_space("uav_0")
            for s in range(6)
        ]
        assert all(sp == spaces[0] for sp in spaces)


def test_the_field_state_is_env_field_and_old_names_say_so():
    env = parallel_env("paper")
    with pytest.raises(RuntimeError, match="field before reset"):
        env.field  # noqa: B018
    env.reset(seed=0)
    f = env.field
    assert f.position.shape == (5, 2) and f.t == 0 and f.alive.all() and f.perception.position.shape == (5, 2)
    before = f.position.copy()
    env.step({a: np.zeros(2, np.float32) for a in env.agents})
    assert f.t == 1 and not np.array_equal(f.position, before)  # each attribute is read when asked for
    for old in ("position", "t", "goal_reached", "perception", "expert", "ray_hits"):
        with pytest.raises(AttributeError, match=rf"env.field.{old}"):
            getattr(env, old)
    with pytest.raises(AttributeError, match=r"env.core.world"):
        env.world  # noqa: B018
    with pytest.raises(AttributeError, match="has no attribute 'nope'"):
        env.nope  # noqa: B018
    assert not hasattr(env, "position") and hasattr(env, "field")
    env.close()
