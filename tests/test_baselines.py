"""The baselines of ``baselines/``: valid actions over whole episodes in both action modes, the EWF
policy against the env's own expert, and hand-built perceptions with known answers (blends, mode
switching, potential field, degenerate geometry), plus the trained-residual loader on a tiny PPO."""

from __future__ import annotations

import importlib.util
import math

import numpy as np
import pytest
from gymnasium import Env

from baselines import (
    POLICIES,
    BarrierFilterPolicy,
    ConstantWeightPolicy,
    FormationOnlyPolicy,
    GateBarrierPolicy,
    ModeSwitchPolicy,
    OrcaPolicy,
    PotentialFieldPolicy,
    ResidualModelPolicy,
    SafetyFilterPolicy,
    TightBarrierPolicy,
    make_policy,
)
from baselines.potential_field import khatib_gain
from ewf_env import EWFExpert, EWFFormationEnv
from ewf_env.analysis.paper import summarise
from ewf_env.analysis.rollout import run_episode, zero_residual
from ewf_env.guidance.expert import Perception, expert_command

HAS_SB3 = importlib.util.find_spec("stable_baselines3") is not None


@pytest.fixture(scope="module")
def abs_env():
    env = EWFFormationEnv("paper", action_mode="absolute")
    yield env
    env.close()


@pytest.fixture(scope="module")
def res_env():
    env = EWFFormationEnv("paper")
    yield env
    env.close()


def live_only(env, policy):
    """Act for the live agents only (step() returns observations of agents that just finished)."""
    return lambda obs: policy.act({a: obs[a] for a in env.agents})


def checked(env, policy, record: list):
    """``live_only`` plus: every action is a finite float32 (2,) inside the action space."""

    def act(obs):
        actions = policy.act({a: obs[a] for a in env.agents})
        assert list(actions) == env.agents
        for a, action in actions.items():
            assert action.dtype == np.float32 and action.shape == (2,)
            assert np.isfinite(action).all()
            assert env.action_space(a).contains(action), (a, action)
        record.append(len(actions))
        return actions

    return act


def perception(
    heading=0.0,
    to_formation=(0.0, 0.0),
    direction=(1.0, 0.0),
    to_destination=(900.0, 0.0),
    neighbours=(),
    obstacles=(),
    k=4,
    m=4,
    speed=16.0,
    neighbour_vel=None,
) -> Perception:
    """One UAV at the origin; ``neighbours`` / ``obstacles`` are relative points filling the first slots."""
    nb_rel, ob_rel = np.zeros((1, k, 2)), np.zeros((1, m, 2))
    nb_vel = np.zeros((1, k, 2))
    nb_mask, ob_mask = np.zeros((1, k), bool), np.zeros((1, m), bool)
    for i, rel in enumerate(neighbours):
        nb_rel[0, i], nb_mask[0, i] = rel, True
        if neighbour_vel is not None:
            nb_vel[0, i] = neighbour_vel[i]
    for i, rel in enumerate(obstacles):
        ob_rel[0, i], ob_mask[0, i] = rel, True
    return Perception(
        position=np.zeros((1, 2)),
        heading=np.array([heading]),
        speed=np.array([speed]),
        to_formation=np.array([to_formation], float),
        direction=np.array([direction], float),
        to_destination=np.array([to_destination], float),
        neighbour_rel=nb_rel,
        neighbour_vel=nb_vel,
        neighbour_mask=nb_mask,
        obstacle_rel=ob_rel,
        obstacle_mask=ob_mask,
    )


def heading_of(policy, p: Perception) -> float:
    heading, speed = policy.command(p)
    assert np.isfinite(heading).all() and np.isfinite(speed).all()
    return float(heading[0])


def same_angle(a: float, b: float, tol: float = 1e-9) -> bool:
    return abs(math.remainder(a - b, 2 * math.pi)) <= tol


# -- registry -----------------------------------------------------------------------------------
def test_registry_and_errors(abs_env):
    assert POLICIES == {
        "ewf": EWFExpert,
        "constant": ConstantWeightPolicy,
        "switch": ModeSwitchPolicy,
        "formation": FormationOnlyPolicy,
        "apf": PotentialFieldPolicy,
        "filter": SafetyFilterPolicy,
        "cbf": BarrierFilterPolicy,
        "cbf_tight": TightBarrierPolicy,
        "cbf_gate": GateBarrierPolicy,
        "orca": OrcaPolicy,
    }
    assert make_policy("constant", abs_env, weight=0.3).weight == 0.3
    names = "ewf, constant, switch, formation, apf, filter, cbf, cbf_tight, cbf_gate, orca"
    with pytest.raises(KeyError, match=f"valid names are {names}"):
        make_policy("nope", abs_env)
    with pytest.raises(ValueError, match="weight"):
        ConstantWeightPolicy(abs_env, weight=1.5)
    with pytest.raises(ValueError, match="aggregate"):
        ConstantWeightPolicy(abs_env, aggregate="max")
    with pytest.raises(ValueError, match="attract"):
        PotentialFieldPolicy(abs_env, attract="goal")
    with pytest.raises(ValueError, match="k_att"):
        PotentialFieldPolicy(abs_env, k_att=0.0)
    assert make_policy("ewf", abs_env).act({}) == {}


# -- whole episodes -----------------------------------------------------------------------------
@pytest.mark.parametrize("name", list(POLICIES))
def test_whole_paper_episode_valid_actions(abs_env, name):
    policy = make_policy(name, abs_env)
    steps: list[int] = []
    summary = summarise(run_episode(abs_env, checked(abs_env, policy, steps), seed=0))
    assert len(steps) == summary["steps"] > 0
    if name == "ewf":
        assert summary["collisions"] == [] and summary["time_to_goal"] is not None
    if name == "formation":  # obstacle 1 sits on the straight path: the lower bound hits it
        assert any("obstacle_0" in c[2] for c in summary["collisions"])


@pytest.mark.parametrize("name", list(POLICIES))
def test_residual_mode_valid_actions(res_env, name):
    policy = make_policy(name, res_env)
    obs, _ = res_env.reset(seed=0)
    for _ in range(60):
        batch = policy.act_batch(np.stack([obs[a] for a in res_env.agents]))
        assert batch.dtype == np.float32 and batch.shape == (len(res_env.agents), 2)
        assert np.isfinite(batch).all() and np.abs(batch).max() <= 1.0
        if name == "ewf":
            assert np.abs(batch).max() < 1e-4  # the env's expert, up to float32 observations
        obs, *_ = res_env.step(dict(zip(res_env.agents, batch)))


def test_ewf_absolute_flies_the_zero_residual_expert(abs_env, res_env):
    policy = EWFExpert(abs_env)
    obs_a, _ = abs_env.reset(seed=0)
    res_env.reset(seed=0)
    e_min = 1.0
    for _ in range(400):
        obs_a, *_ = abs_env.step(policy.act(obs_a))
        res_env.step(zero_residual({a: None for a in res_env.agents}))
        e_min = min(e_min, float(res_env.field.expert.e_uav.min()))
    assert abs_env.field.t == res_env.field.t == 400
    assert np.abs(abs_env.field.position - res_env.field.position).max() < 1e-3
    assert e_min < 0.5  # the first obstacle was being avoided


def test_act_matches_act_batch_and_commands(abs_env):
    obs, _ = abs_env.reset(seed=0)
    for name in POLICIES:
        policy = make_policy(name, abs_env)
        batch = np.stack([obs[a] for a in abs_env.agents])
        actions = policy.act(obs)
        assert np.array_equal(np.stack(list(actions.values())), policy.act_batch(batch))
        heading, speed = policy.commands(batch)
        h_back, v_back = abs_env.absolute_commands(policy.act_batch(batch).astype(float))
        assert np.allclose(np.cos(h_back), np.cos(heading), atol=1e-6)
        assert np.allclose(v_back, speed, atol=1e-5)


# -- hand-built perceptions with known answers ----------------------------------------------------
def test_single_obstacle_known_headings(abs_env):
    """Obstacle point 40 m dead ahead (inside its 80 m sensing range), destination ahead and a little
    left, formation heading +x: r_CA = (-1, 1)/sqrt(2) (Eqs. 19-25, the +y side is nearer the goal)."""
    p = perception(obstacles=[(40.0, 0.0)], to_destination=(900.0, 10.0))
    assert same_angle(heading_of(FormationOnlyPolicy(abs_env), p), 0.0)
    assert same_angle(heading_of(ModeSwitchPolicy(abs_env), p), 3 * math.pi / 4)
    assert same_angle(heading_of(ConstantWeightPolicy(abs_env, weight=0.5), p), 3 * math.pi / 8)
    assert same_angle(heading_of(ConstantWeightPolicy(abs_env, weight=0.0), p), 3 * math.pi / 4)
    w = 0.25  # r = w (1, 0) + (1 - w) (-1, 1) / sqrt(2)
    expected = math.atan2((1 - w) / math.sqrt(2), w - (1 - w) / math.sqrt(2))
    assert same_angle(heading_of(ConstantWeightPolicy(abs_env, weight=w), p), expected)


def test_constant_weight_mean_and_sum(abs_env):
    """Two obstacles at +-90 deg, 40 m: r_CA = (-1, -1)/sqrt2 and (-1, 1)/sqrt2 (or mirrored)."""
    p = perception(obstacles=[(0.0, 40.0), (0.0, -40.0)], to_destination=(900.0, 0.0))
    r_form = np.array([1.0, 0.0])
    from baselines.base import sense_threats

    t = sense_threats(p, abs_env.core.guidance)
    r_sum = t.r_ca[0, 4] + t.r_ca[0, 5]
    for aggregate, r_avoid in (("mean", r_sum / 2), ("sum", r_sum)):
        r = 0.5 * r_form + 0.5 * r_avoid
        policy = ConstantWeightPolicy(abs_env, weight=0.5, aggregate=aggregate)
        assert same_angle(heading_of(policy, p), math.atan2(r[1], r[0]))
    assert np.isclose(abs(r_sum[0]), math.sqrt(2)) and np.isclose(r_sum[1], 0.0)


def test_constant_weight_one_equals_formation_only(abs_env):
    constant, formation = ConstantWeightPolicy(abs_env, weight=1.0), FormationOnlyPolicy(abs_env)
    obs, _ = abs_env.reset(seed=0)
    for step in range(400):
        batch = np.stack([obs[a] for a in abs_env.agents])
        if step % 20 == 0:
            assert np.array_equal(constant.act_batch(batch), formation.act_batch(batch))
        obs, *_ = abs_env.step(live_only(abs_env, formation)(obs))
        if not abs_env.agents:
            break
    p = perception(obstacles=[(40.0, 0.0)], neighbours=[(3.0, 1.0)], to_formation=(5.0, -7.0))
    assert np.allclose(constant.command(p)[0], formation.command(p)[0], rtol=0, atol=1e-12)
    assert np.array_equal(constant.command(p)[1], formation.command(p)[1])


def test_mode_switch(abs_env):
    switch, formation = ModeSwitchPolicy(abs_env), FormationOnlyPolicy(abs_env)
    g = abs_env.core.guidance
    out = perception(
        to_formation=(3.0, 4.0), obstacles=[(g.d_sense_obstacle + 1.0, 0.0)], neighbours=[(0.0, g.d_sense_uav + 0.5)]
    )
    assert np.array_equal(switch.command(out)[0], formation.command(out)[0])
    assert np.array_equal(switch.command(out)[1], formation.command(out)[1])
    headings = set()
    for to_form in [(0.0, 0.0), (30.0, -20.0), (-10.0, 50.0)]:
        inside = perception(
            to_formation=to_form, obstacles=[(g.d_sense_obstacle - 1.0, 0.0)], neighbours=[(0.0, g.d_sense_uav + 0.5)]
        )
        headings.add(round(heading_of(switch, inside), 12))
    assert len(headings) == 1  # no formation component: the formation vector does not matter
    (h,) = headings
    assert math.cos(h) < 0  # pure avoidance of the obstacle ahead
    both = perception(obstacles=[(50.0, 0.0)], neighbours=[(0.0, 8.0)], to_destination=(900.0, -10.0))
    from baselines.base import sense_threats

    t = sense_threats(both, g)
    r = t.r_ca[0, 0] + t.r_ca[0, 4]
    assert same_angle(heading_of(switch, both), math.atan2(r[1], r[0]))


def test_formation_only_ignores_threats(abs_env):
    formation = FormationOnlyPolicy(abs_env)
    clear = perception(to_formation=(10.0, 5.0))
    crowded = perception(
        to_formation=(10.0, 5.0), obstacles=[(5.0, 0.0), (0.0, 0.0)], neighbours=[(0.0, 0.0), (1.0, 1.0)]
    )
    for a, b in zip(formation.command(clear), formation.command(crowded)):
        assert np.array_equal(a, b)
    assert same_angle(heading_of(formation, clear), math.atan2(5.0, 10.0 + abs_env.core.guidance.look_ahead))


def test_ewf_policy_is_the_expert_and_its_limits(abs_env):
    ewf, switch, formation = EWFExpert(abs_env), ModeSwitchPolicy(abs_env), FormationOnlyPolicy(abs_env)
    g = abs_env.core.guidance
    p = perception(obstacles=[(55.0, 3.0)], neighbours=[(-4.0, 9.0)], to_formation=(2.0, 1.0))
    cmd = expert_command(p, g)
    assert np.array_equal(ewf.command(p)[0], cmd.heading) and np.array_equal(ewf.command(p)[1], cmd.speed)
    beyond = perception(obstacles=[(g.d_sense_obstacle, 0.0)], to_formation=(2.0, 1.0))
    assert same_angle(heading_of(ewf, beyond), heading_of(formation, beyond))
    safe = perception(obstacles=[(g.d_safe_obstacle - 1.0, 0.0)], to_formation=(2.0, 1.0))
    assert same_angle(heading_of(ewf, safe), heading_of(switch, safe))  # E = 0: pure avoidance


def test_potential_field(abs_env):
    g = abs_env.core.guidance
    apf = PotentialFieldPolicy(abs_env)
    close = perception(obstacles=[(10.0, 0.0)], to_formation=(100.0, 0.0))  # goal straight behind it
    assert same_angle(heading_of(apf, close), math.pi)
    free = perception(to_formation=(30.0, 10.0))
    assert same_angle(heading_of(apf, free), math.atan2(10.0, 30.0 + g.look_ahead))
    to_slot = PotentialFieldPolicy(abs_env, attract="formation")
    assert same_angle(heading_of(to_slot, free), math.atan2(10.0, 30.0))
    far = perception(obstacles=[(g.d_sense_obstacle + 1.0, 0.0)], to_formation=(30.0, 10.0))
    assert same_angle(heading_of(apf, far), heading_of(apf, free))
    at_safe = perception(obstacles=[(g.d_safe_obstacle, 0.0)], neighbours=[(0.0, g.d_safe_uav)])
    f_att, f_rep = PotentialFieldPolicy(abs_env, safety_gain=3.0, k_rep_uav=0.0).forces(at_safe)
    assert np.allclose(f_rep, [[-3.0, 0.0]]) and np.allclose(np.hypot(*f_att[0]), 1.0)
    f_att, f_rep = PotentialFieldPolicy(abs_env, k_rep=0.0).forces(at_safe)
    assert np.allclose(f_rep, [[0.0, -2.0]])
    eta = khatib_gain(g.d_safe_obstacle, g.d_sense_obstacle, 2.0)
    assert np.isclose(apf.k_rep, eta) and np.isclose(eta * (1 / 30 - 1 / 80) / 30**2, 2.0)
    assert np.array_equal(apf.command(free)[1], FormationOnlyPolicy(abs_env).command(free)[1])


def test_degenerate_geometry_is_finite(abs_env):
    g = abs_env.core.guidance
    cases = {
        "on a UAV": perception(neighbours=[(0.0, 0.0)], neighbour_vel=[(1.0, 0.0)]),
        "on a UAV, same velocity": perception(neighbours=[(0.0, 0.0)]),
        "on an obstacle point": perception(obstacles=[(0.0, 0.0)]),
        "on the look-ahead point": perception(to_formation=(-g.look_ahead, 0.0)),
        "parked on the slot": perception(direction=(0.0, 0.0), to_formation=(0.0, 0.0), to_destination=(0.0, 0.0)),
        "everything at once": perception(
            direction=(0.0, 0.0),
            to_formation=(0.0, 0.0),
            to_destination=(0.0, 0.0),
            neighbours=[(0.0, 0.0), (0.0, 0.0)],
            obstacles=[(0.0, 0.0)],
        ),
        "symmetric threats": perception(obstacles=[(0.0, 40.0), (0.0, -40.0)], neighbours=[(0.0, 3.0), (0.0, -3.0)]),
    }
    layout = abs_env.layout
    for label, p in cases.items():
        obs = layout.encode(p, np.ones((1, layout.n_rays)), np.zeros(1), np.full(1, g.v_ref), np.ones(1))
        for name in POLICIES:
            policy = make_policy(name, abs_env)
            heading, speed = policy.command(p)
            assert np.isfinite(heading).all() and np.isfinite(speed).all(), (label, name)
            assert g.v_min <= speed[0] <= g.v_max, (label, name)
            a = policy.act_batch(obs)
            assert np.isfinite(a).all() and np.abs(a).max() <= 1.0, (label, name)
    on_point = cases["on an obstacle point"]
    for policy in (ModeSwitchPolicy(abs_env), PotentialFieldPolicy(abs_env), EWFExpert(abs_env)):
        assert same_angle(heading_of(policy, on_point), math.pi)  # reverses, as the expert does


# -- the trained residual loader --------------------------------------------------------------------
@pytest.mark.skipif(not HAS_SB3, reason="stable_baselines3 is not installed")
def test_residual_model_policy(tmp_path, res_env, abs_env):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    obs_space, act_space = res_env.observation_space("uav_0"), res_env.action_space("uav_0")

    class Dummy(Env):
        observation_space, action_space = obs_space, act_space

        def reset(self, seed=None, options=None):
            super().reset(seed=seed)
            return self.observation_space.sample(), {}

        def step(self, action):
            return self.observation_space.sample(), 0.0, False, False, {}

    model = PPO("MlpPolicy", Dummy(), n_steps=16, batch_size=16, policy_kwargs=dict(net_arch=[8]), seed=0, device="cpu")
    from ewf_env.training.policy_file import save_model
    from ewf_env.training.stats import save_vecnormalize

    save_model(model, tmp_path / "model.zip")  # + model.json + model.safetensors, what is read
    obs, _ = res_env.reset(seed=0)
    batch = np.stack([obs[a] for a in res_env.agents])

    plain = ResidualModelPolicy(res_env, tmp_path / "model")
    assert plain.normaliser is None
    expected, _ = model.predict(batch, deterministic=True)
    assert np.array_equal(plain.act_batch(batch), np.clip(expected, -1, 1))  # SB3's, without SB3

    venv = VecNormalize(DummyVecEnv([Dummy]), norm_reward=False)
    venv.reset()
    for _ in range(5):
        venv.step(np.zeros((1, 2), dtype=np.float32))
    venv.obs_rms.mean[:] = batch.mean(axis=0)
    save_vecnormalize(venv, tmp_path / "vecnormalize.pkl")
    policy = ResidualModelPolicy(res_env, tmp_path / "model.zip")
    assert policy.normaliser is not None
    expected, _ = model.predict(venv.normalize_obs(batch), deterministic=True)
    actions = policy.act(obs)
    got = np.stack([actions[a] for a in res_env.agents])
    assert got.dtype == np.float32 and got.shape == (5, 2) and np.abs(got).max() <= 1.0
    assert np.array_equal(got, np.clip(expected, -1, 1))
    assert not np.allclose(got, plain.act_batch(batch))
    heading, speed = policy.commands(batch)
    assert np.isfinite(heading).all() and (speed >= res_env.scenario.v_min).all()
    steps: list[int] = []
    act = checked(res_env, policy, steps)
    obs, _ = res_env.reset(seed=0)
    for _ in range(20):
        obs, *_ = res_env.step(act(obs))
    assert steps == [5] * 20

    with pytest.raises(ValueError, match="action_mode='residual'"):
        ResidualModelPolicy(abs_env, tmp_path / "model.zip")
    with pytest.raises(FileNotFoundError):
        ResidualModelPolicy(res_env, tmp_path / "missing.zip")
    with pytest.raises(FileNotFoundError):
        ResidualModelPolicy(res_env, tmp_path / "model.zip", vecnormalize=tmp_path / "none.pkl")
    small = EWFFormationEnv("paper", k_obstacles=2)
    try:
        with pytest.raises(ValueError, match="observation shape"):
            ResidualModelPolicy(small, tmp_path / "model.zip")
    finally:
        small.close()
