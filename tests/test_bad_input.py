"""Bad input is rejected with a clear error that names the field or agent, and leaves the env
unchanged; degenerate (but legal) geometry never produces NaN."""

from __future__ import annotations

import copy
import math
import re

import numpy as np
import pytest

import ewf_env
from ewf_env import ScenarioError, parallel_env

JITTER = dict(start_jitter=2.0, heading_jitter=0.1)


def fresh(seed: int = 3, steps: int = 5):
    env = parallel_env("paper", **JITTER, max_cycles=200)
    env.reset(seed=seed)
    for _ in range(steps):
        env.step(zeros(env))
    return env


def zeros(env) -> dict[str, np.ndarray]:
    return {a: np.zeros(2, dtype=np.float32) for a in env.agents}


def valid(env, value=(0.3, -0.2)) -> dict[str, np.ndarray]:
    return {a: np.array(value, dtype=np.float32) for a in env.agents}


def with_action(env, agent: str, action) -> dict:
    acts = valid(env)
    acts[agent] = action
    return acts


# -- bad actions ---------------------------------------------------------------------------------

# (name, builder env -> actions, exception type, regex the message must match)
BAD_ACTIONS = [
    ("nan", lambda e: with_action(e, "uav_2", np.array([np.nan, 0.0], np.float32)), ValueError, r"uav_2.*finite"),
    ("nan-speed", lambda e: with_action(e, "uav_0", [0.0, float("nan")]), ValueError, r"uav_0.*finite"),
    ("inf", lambda e: with_action(e, "uav_1", np.array([0.0, np.inf])), ValueError, r"uav_1.*finite"),
    ("-inf", lambda e: with_action(e, "uav_4", np.array([-np.inf, 0.0])), ValueError, r"uav_4.*finite"),
    ("shape3", lambda e: with_action(e, "uav_3", np.zeros(3, np.float32)), ValueError, r"uav_3.*shape \(2,\).*\(3,\)"),
    ("shape1x2", lambda e: with_action(e, "uav_3", np.zeros((1, 2), np.float32)), ValueError, r"uav_3.*shape \(2,\)"),
    ("scalar", lambda e: with_action(e, "uav_0", np.float32(0.5)), ValueError, r"uav_0.*shape \(2,\).*\(\)"),
    ("python-scalar", lambda e: with_action(e, "uav_0", 0.5), ValueError, r"uav_0.*shape"),
    ("none", lambda e: with_action(e, "uav_1", None), ValueError, r"uav_1"),
    ("complex", lambda e: with_action(e, "uav_1", np.array([0.5 + 0.1j, 0.0])), ValueError, r"uav_1.*real"),
    ("complex-list", lambda e: with_action(e, "uav_1", [0.5j, 0.0]), ValueError, r"uav_1.*real"),
    ("numeric-strings", lambda e: with_action(e, "uav_1", ["0.5", "0.1"]), ValueError, r"uav_1.*real"),
    ("bytes", lambda e: with_action(e, "uav_1", b"\x00\x01"), ValueError, r"uav_1.*real"),
    ("bool-array", lambda e: with_action(e, "uav_1", np.array([True, False])), ValueError, r"uav_1.*real"),
    ("bool-in-list", lambda e: with_action(e, "uav_1", [True, 0.5]), ValueError, r"uav_1.*real"),
    (
        "object-array",
        lambda e: with_action(e, "uav_1", np.array([0.5, None], dtype=object)),
        ValueError,
        r"uav_1.*real",
    ),
    (
        "out-of-range",
        lambda e: with_action(e, "uav_2", np.array([1.5, 0.0], np.float32)),
        ValueError,
        r"uav_2.*\[-1, 1\]",
    ),
    (
        "out-of-range-neg",
        lambda e: with_action(e, "uav_2", np.array([0.0, -1.01], np.float32)),
        ValueError,
        r"uav_2.*\[-1, 1\]",
    ),
    ("unknown-agent", lambda e: {**valid(e), "uav_9": np.zeros(2, np.float32)}, ValueError, r"unknown agent.*uav_9"),
    ("unknown-agent-type", lambda e: {**valid(e), 3: np.zeros(2, np.float32)}, ValueError, r"unknown agent.*3"),
    ("missing-agent", lambda e: {a: v for a, v in valid(e).items() if a != "uav_1"}, ValueError, r"missing.*uav_1"),
    ("empty-dict", lambda e: {}, ValueError, r"missing.*uav_0"),
    ("list", lambda e: [np.zeros(2, np.float32)] * 5, TypeError, r"actions must be a dict.*list"),
    ("array", lambda e: np.zeros((5, 2), np.float32), TypeError, r"actions must be a dict.*ndarray"),
    ("none-actions", lambda e: None, TypeError, r"actions must be a dict.*NoneType"),
]


@pytest.mark.parametrize("build, exc, match", [b[1:] for b in BAD_ACTIONS], ids=[b[0] for b in BAD_ACTIONS])
def test_bad_action_rejected_and_env_unchanged(build, exc, match):
    env, twin = fresh(), fresh()
    before = env.state().copy()
    t, agents, pos = env.field.t, list(env.agents), env.field.position.copy()
    with pytest.raises(exc, match=match):
        env.step(build(env))
    # nothing moved
    assert np.array_equal(env.state(), before)
    assert env.field.t == t and env.agents == agents
    assert np.array_equal(env.field.position, pos)
    # and the env still works exactly like its twin that never saw the bad call
    for _ in range(3):
        acts = valid(env)
        out1, out2 = env.step(acts), twin.step({a: v.copy() for a, v in acts.items()})
        for d1, d2 in zip(out1[:4], out2[:4]):
            assert d1.keys() == d2.keys()
            for a in d1:
                assert np.array_equal(d1[a], d2[a])
        assert out1[4] == out2[4]
    assert np.array_equal(env.state(), twin.state())
    # the generator was not touched either
    assert all(np.array_equal(env.reset()[0][a], twin.reset()[0][a]) for a in env.possible_agents)
    env.close()
    twin.close()


def test_string_action_names_the_agent():
    env = fresh()
    with pytest.raises(ValueError, match=r"uav_1"):
        env.step(with_action(env, "uav_1", "fast"))
    env.close()


def test_action_for_finished_agent_ignored():
    # TorchRL's PettingZooWrapper (use_mask=True) sends an action for every agent of its group
    env = parallel_env(
        dict(
            start_positions=[[0.0, 0.0], [10.0, 0.0], [0.0, 500.0]],
            start_headings=[0.0, math.pi, 0.0],
            obstacles=[],
            goal=[5000.0, 0.0],
            action_mode="absolute",
        )
    )
    env.reset(seed=0)
    fly = {
        "uav_0": np.array([0.0, 0.0], np.float32),
        "uav_1": np.array([1.0, 0.0], np.float32),
        "uav_2": np.zeros(2, np.float32),
    }
    while len(env.agents) == 3:
        env.step({a: fly[a] for a in env.agents})
    assert env.agents == ["uav_2"]
    twin = copy.deepcopy(env)
    bad = {**fly, "uav_2": np.array([2.0, 0.0], np.float32)}
    before = env.state().copy()
    with pytest.raises(ValueError, match=r"uav_2"):  # the live agent's action is still checked
        env.step(bad)
    assert np.array_equal(env.state(), before)
    with pytest.raises(ValueError, match=r"unknown agent.*uav_7"):  # and unknown names rejected
        env.step({**fly, "uav_7": fly["uav_2"]})
    obs, *_ = env.step(fly)  # finished agents' actions ignored: as if only uav_2's were given
    obs_twin, *_ = twin.step({"uav_2": fly["uav_2"]})
    assert list(obs) == ["uav_2"] and np.array_equal(obs["uav_2"], obs_twin["uav_2"])
    env.close()
    twin.close()


def test_tolerance_on_bounds_is_tiny():
    env = fresh()
    env.step(with_action(env, "uav_0", np.array([1.0, -1.0], np.float32)))  # the bounds themselves are fine
    with pytest.raises(ValueError, match=r"uav_0.*\[-1, 1\]"):
        env.step(with_action(env, "uav_0", np.array([1.001, 0.0])))
    env.close()


# -- life cycle ------------------------------------------------------------------------------------


def test_step_before_reset():
    env = parallel_env("paper")
    with pytest.raises(RuntimeError, match=r"reset"):
        env.step({a: np.zeros(2, np.float32) for a in env.possible_agents})
    # the failed call did not break anything
    env.reset(seed=0)
    env.step(zeros(env))
    env.close()


def test_step_after_episode_end():
    env = parallel_env("paper", max_cycles=2)
    env.reset(seed=0)
    env.step(zeros(env))
    env.step(zeros(env))
    assert env.agents == []
    with pytest.raises(RuntimeError, match=r"reset"):
        env.step({a: np.zeros(2, np.float32) for a in env.possible_agents})
    env.close()


def test_step_after_close():
    env = fresh()
    acts = zeros(env)
    env.close()
    with pytest.raises(RuntimeError, match=r"close"):
        env.step(acts)
    with pytest.raises(RuntimeError, match=r"close"):
        env.reset(seed=0)
    env.close()  # closing twice is harmless


@pytest.mark.parametrize("method", ["observation_space", "action_space"])
@pytest.mark.parametrize("agent", ["uav_5", "bogus", "", 0])
def test_unknown_agent_spaces(method, agent):
    env = parallel_env("paper")
    with pytest.raises(KeyError, match=r"unknown agent " + repr(agent).replace("'", "\\'")):
        getattr(env, method)(agent)
    assert getattr(env, method)("uav_4") is getattr(env, method)("uav_4")
    env.close()


# -- impossible scenarios --------------------------------------------------------------------------

BAD_SCENARIOS = [
    ("d_safe_uav>=d_sense_uav", dict(d_safe_uav=12.0, d_sense_uav=12.0), r"d_safe_uav.*d_sense_uav"),
    ("d_safe_uav>d_sense_uav", dict(d_safe_uav=20.0), r"d_safe_uav"),
    ("d_safe_obst>=d_sense_obst", dict(d_safe_obstacle=80.0), r"d_safe_obstacle.*d_sense_obstacle"),
    ("v_min>v_max", dict(v_min=21.0, v_ref=16.0), r"v_min.*v_max"),
    ("v_ref<v_min", dict(v_ref=11.0), r"v_ref.*\[12, 20\]"),
    ("v_ref>v_max", dict(v_ref=25.0), r"v_ref"),
    ("dt<0", dict(dt=-0.02), r"'dt'"),
    ("dt=0", dict(dt=0.0), r"'dt'"),
    ("dt-nan", dict(dt=float("nan")), r"'dt'"),
    ("start_positions-nan", dict(start_positions=[[0.0, 0.0], [float("nan"), 1.0]]), r"start_positions.*finite"),
    ("start_positions-inf", dict(start_positions=[[0.0, float("inf")]]), r"start_positions"),
    ("start_positions-shape", dict(start_positions=[[0.0, 0.0, 0.0]]), r"start_positions.*shape"),
    ("start_positions-empty", dict(start_positions=[]), r"start_positions"),
    ("obstacles-shape", dict(obstacles=[[1.0, 2.0]]), r"obstacles.*shape"),
    ("obstacles-flat", dict(obstacles=[1.0, 2.0, 3.0]), r"obstacles.*shape"),
    ("obstacles-radius", dict(obstacles=[[1.0, 2.0, -3.0]]), r"obstacles.*radius"),
    ("obstacles-nan", dict(obstacles=[[1.0, float("nan"), 3.0]]), r"obstacles"),
    ("unknown-field", dict(bogus_field=1), r"unknown scenario field.*bogus_field"),
    ("formation_shape", dict(formation_shape="hexagon"), r"formation_shape.*hexagon"),
    ("n_rays-2", dict(n_rays=2), r"n_rays"),
    ("n_rays-0", dict(n_rays=0), r"n_rays"),
    ("n_rays-float", dict(n_rays=7.5), r"n_rays.*integer"),
    ("max_cycles-0", dict(max_cycles=0), r"max_cycles"),
    ("start_speeds-count", dict(start_speeds=[16.0, 16.0]), r"start_speeds"),
    ("sensing", dict(sensing="lidar"), r"sensing"),
    ("action_mode", dict(action_mode="delta"), r"action_mode"),
    ("goal-shape", dict(goal=[1.0, 2.0, 3.0]), r"goal"),
    ("goal-string", dict(goal="far"), r"goal"),
    ("v_max-string", dict(v_max="20"), r"v_max.*number"),
    # finite but absurd: each field has a physical range, named in the message
    ("goal-1e200", dict(goal=[1e200, 0.0]), r"'goal'.*coordinates.*\[-1e\+06, 1e\+06\].*1e\+200"),
    (
        "start_positions-far",
        dict(start_positions=[[0.0, 0.0], [0.0, 12.0], [0.0, -12.0], [-12.0, 24.0], [2e6, 0.0]]),
        r"'start_positions'.*\[-1e\+06, 1e\+06\].*2000000",
    ),
    ("start_speeds-1e300", dict(start_speeds=1e300), r"'start_speeds'.*\[0, 20\]"),
    ("start_speeds-above-v_max", dict(start_speeds=[16.0, 16.0, 16.0, 16.0, 25.0]), r"'start_speeds'.*\[0, 20\].*25"),
    ("start_speeds-negative", dict(start_speeds=-1.0), r"'start_speeds'.*\[0, 20\]"),
    ("start_headings-1e300", dict(start_headings=1e300), r"'start_headings'.*\[-12.5664, 12.5664\]"),
    ("start_headings-degrees", dict(start_headings=90.0), r"'start_headings'.*angles.*\[-12.5664, 12.5664\]"),
    ("start_headings-ragged", dict(start_headings=[[0.0], [0.0, 1.0]]), r"'start_headings'.*numeric array"),
    ("start_headings-2d", dict(start_headings=[[0.0, 1.0]]), r"'start_headings'.*scalar or 5 values"),
    ("start_headings-string", dict(start_headings="north"), r"'start_headings'.*numeric array"),
    ("start_headings-bools", dict(start_headings=[True, False, True, False, True]), r"'start_headings'.*numeric"),
    ("start_jitter-1e300", dict(start_jitter=1e300), r"'start_jitter'.*\[0, 100000\]"),
    ("look_ahead-1e300", dict(look_ahead=1e300), r"'look_ahead'.*\[1e-06, 100000\]"),
    ("look_ahead-1e-300", dict(look_ahead=1e-300), r"'look_ahead'.*\[1e-06, 100000\]"),
    ("uav_radius-1e30", dict(uav_radius=1e30), r"'uav_radius'.*\(0, 1000\]"),
    ("altitude-1e9", dict(altitude=1e9), r"'altitude'.*\(0, 10000\]"),
    ("formation_spacing-1e6", dict(formation_spacing=1e6), r"'formation_spacing'.*\[1e-06, 100000\]"),
    (
        "formation_offsets-1e300",
        dict(formation_offsets=[[0.0, 0.0]] * 4 + [[1e300, 0.0]]),
        r"'formation_offsets'.*\[-100000, 100000\]",
    ),
    ("goal_radius-1e300", dict(goal_radius=1e300), r"'goal_radius'.*\[1e-06, 100000\]"),
    ("d_sense_uav-1e300", dict(d_sense_uav=1e300), r"'d_sense_uav'.*\[1e-06, 100000\]"),
    ("d_safe_uav-5e-324", dict(d_safe_uav=5e-324), r"'d_safe_uav'.*\[1e-06, 100000\]"),
    ("d_sense_obstacle-1e300", dict(d_sense_obstacle=1e300), r"'d_sense_obstacle'.*\[1e-06, 100000\]"),
    ("comm_range-1e300", dict(comm_range=1e300), r"'comm_range'.*\[1e-06, 100000\]"),
    ("ray_length-1e300", dict(ray_length=1e300), r"'ray_length'.*\[80, 200000\]"),
    (
        "obstacles-radius-1e6",
        dict(obstacles=[[90.0, 0.0, 1e6]]),
        r"'obstacles'.*radius in \[1e-06, 100000\] m, got \[\[90.0, 0.0, 1000000.0\]\]",
    ),
    ("obstacles-centre-1e200", dict(obstacles=[[1e200, 0.0, 20.0]]), r"'obstacles'.*x, y.*\[-1e\+06, 1e\+06\]"),
    ("obstacles-bool", dict(obstacles=[[90.0, 0.0, True]]), r"'obstacles'.*numeric"),
    ("goal-numeric-strings", dict(goal=["600", "0"]), r"'goal'.*numeric array"),
    ("goal-bools", dict(goal=[True, False]), r"'goal'.*numeric array"),
    ("goal-complex", dict(goal=[1j, 0.0]), r"'goal'.*numeric array"),
    ("v_max-1e300", dict(v_max=1e300), r"'v_max'.*\[1e-06, 1000\]"),
    ("v_min-1e-300", dict(v_min=1e-300, v_ref=16.0), r"'v_min'.*\[1e-06, 1000\]"),
    ("tau_speed-1e300", dict(tau_speed=1e300), r"'tau_speed'.*\(0, 1000\]"),
    ("tau_heading-0", dict(tau_heading=0.0), r"'tau_heading'.*\(0, 1000\]"),
    ("dt-5", dict(dt=5.0), r"'dt'.*\[1e-06, 1\]"),
    ("dt-1e-300", dict(dt=1e-300), r"'dt'.*\[1e-06, 1\]"),
    ("max_cycles-1e12", dict(max_cycles=10**12), r"'max_cycles'.*\[1, 1e\+07\]"),
    ("n_rays-1e9", dict(n_rays=10**9), r"'n_rays'.*\[3, 3276\]"),
    ("k_obstacles-1000", dict(k_obstacles=1000), r"'k_obstacles'.*\[0, 64\]"),
    ("k_neighbours-1000", dict(k_neighbours=1000), r"'k_neighbours'.*\[0, 64\]"),
    ("w_collision-1e300", dict(w_collision=1e300), r"'w_collision'.*\[0, 1e\+06\]"),
    ("w_goal-negative", dict(w_goal=-1.0), r"'w_goal'.*\[0, 1e\+06\]"),
    ("w_progress-bool", dict(w_progress=True), r"'w_progress'.*number"),
    ("residual_speed_scale-1e300", dict(residual_speed_scale=1e300), r"'residual_speed_scale'.*\[0, 1000\]"),
    (
        "absolute-constant-speed",
        dict(action_mode="absolute", v_min=16.0, v_max=16.0),
        r"'v_max'.*> v_min \(16\).*absolute",
    ),
    ("sensing-list", dict(sensing=["rays"]), r"'sensing'.*one of"),
    ("anchor-none", dict(anchor=None), r"'anchor'.*one of"),
    # integers beyond float range: a ScenarioError with the range, not an OverflowError
    ("max_cycles-10**400", dict(max_cycles=10**400), r"'max_cycles'.*integer in \[1, 1e\+07\]"),
    ("dt-10**400", dict(dt=10**400), r"'dt'.*\[1e-06, 1\]"),
    ("w_goal-10**400", dict(w_goal=-(10**400)), r"'w_goal'.*\[0, 1e\+06\]"),
    ("n_rays-10**5000", dict(n_rays=10**5000), r"'n_rays'.*\[3, 3276\].*too large to print"),
    ("goal-10**400", dict(goal=[10**400, 0.0]), r"'goal'.*\[-1e\+06, 1e\+06\]"),
    ("start_positions-10**400", dict(start_positions=[[10**400, 0.0]]), r"'start_positions'.*\[-1e\+06, 1e\+06\]"),
    ("start_speeds-10**400", dict(start_speeds=10**400), r"'start_speeds'.*\[0, 20\]"),
    (
        "start_headings-10**400",
        dict(start_headings=[0, 0, 0, 0, -(10**400)]),
        r"'start_headings'.*\[-12.5664, 12.5664\]",
    ),
    ("obstacles-10**400", dict(obstacles=[[90.0, 0.0, 10**400]]), r"'obstacles'.*radius in \[1e-06, 100000\]"),
    (
        "formation_offsets-10**400",
        dict(formation_offsets=[[0, 0]] * 4 + [[0, 10**400]]),
        r"'formation_offsets'.*\[-100000, 100000\]",
    ),
]


@pytest.mark.parametrize("fields, match", [b[1:] for b in BAD_SCENARIOS], ids=[b[0] for b in BAD_SCENARIOS])
def test_impossible_scenario_override(fields, match):
    with pytest.raises(ScenarioError, match=match):
        parallel_env("paper", **fields)


@pytest.mark.parametrize("fields, match", [b[1:] for b in BAD_SCENARIOS], ids=[b[0] for b in BAD_SCENARIOS])
def test_impossible_scenario_dict(fields, match):
    data = ewf_env.load_scenario("paper").to_dict()
    data.update(fields)
    with pytest.raises(ScenarioError, match=match):
        parallel_env(data)


def test_long_values_are_cut_in_the_message():
    with pytest.raises(ScenarioError, match=r"'max_cycles'") as err:
        parallel_env("paper", max_cycles=10**400)
    assert len(str(err.value)) < 400 and str(err.value).endswith("...")


def _paper_extremes(big: bool) -> dict:
    """Every numeric field at one end of its range (and a far corner of the map)."""
    if big:
        weights = {name: 1e6 for name in ewf_env.core.scenario.REWARD_WEIGHTS}
        return dict(
            start_positions=[[-1e6, -1e6], [-1e6, -1e6 + 12.0], [-1e6 + 5e3, -1e6]],
            goal=[1e6, 1e6],
            obstacles=[[-7e5, -8e5, 1e5], [1e6, -1e6, 1e5]],
            dt=1.0,
            max_cycles=10**7,
            start_headings=[4 * math.pi, -4 * math.pi, 0.0],
            start_speeds=1e3,
            start_jitter=1e5,
            heading_jitter=math.pi,
            v_min=1e-6,
            v_max=1e3,
            v_ref=1e3,
            tau_speed=1e3,
            tau_heading=1e3,
            uav_radius=1e3,
            altitude=1e4,
            formation_spacing=1e5,
            look_ahead=1e5,
            goal_radius=1e5,
            d_safe_uav=1e5 - 1,
            d_sense_uav=1e5,
            d_safe_obstacle=1e5 - 1,
            d_sense_obstacle=1e5,
            comm_range=1e5,
            ray_length=2e5,
            n_rays=16384 // 3,
            k_neighbours=64,
            k_obstacles=64,
            residual_heading_scale=math.pi,
            residual_speed_scale=1e3,
            **weights,
        )
    return dict(
        start_positions=[[0.0, 0.0], [0.0, 1e-5], [1e-5, 0.0]],
        goal=[1e-3, 0.0],
        obstacles=[[5e-4, 0.0, 1e-6]],
        dt=1e-6,
        tau_speed=1e-6,
        tau_heading=1e-6,
        v_min=1e-6,
        v_max=2e-6,
        v_ref=1e-6,
        start_speeds=0.0,
        formation_spacing=1e-6,
        look_ahead=1e-6,
        d_safe_uav=1e-6,
        d_sense_uav=2e-6,
        d_safe_obstacle=1e-6,
        d_sense_obstacle=2e-6,
        goal_radius=1e-6,
        uav_radius=1e-9,
        altitude=1e-9,
        case22_angle=1e-9,
        v_half_angle=1e-9,
        comm_range=1e-6,
        n_rays=3,
        k_neighbours=0,
        k_obstacles=0,
    )


@pytest.mark.parametrize("big", [True, False], ids=["largest", "smallest"])
@pytest.mark.parametrize("frame, sensing, mode", [("inertial", "rays", "residual"), ("body", "exact", "absolute")])
def test_range_limits_fly_finite(big, frame, sensing, mode):
    """The ends of every range are legal and keep the episode finite."""
    env = parallel_env(
        dict(
            _paper_extremes(big),
            observation_frame=frame,
            sensing=sensing,
            action_mode=mode,
            anchor="centroid" if big else "reference",
        )
    )
    n, _ = _fly_finite(env, steps=3)
    assert n == 3
    env.close()


def test_large_uav_radius_still_touches():
    """At the largest uav_radius contacts are still reported (1e30 reported none)."""
    env = parallel_env(dict(_paper_extremes(True), start_jitter=0.0))
    env.reset(seed=0)
    _, _, terms, _, infos = env.step(zeros(env))
    assert terms == {"uav_0": True, "uav_1": True, "uav_2": False}
    assert infos["uav_0"]["collided_with"] == ["uav_1"]
    env.close()


def test_shipped_and_suite_scenarios_inside_the_ranges():
    from ewf_env.suite import suite_scenario

    for name in ewf_env.core.scenario.scenario_names():
        ewf_env.load_scenario(name)
    for tier in ("easy", "medium", "hard", "open"):
        for seed in (0, 1, 2, 99_999, 100_000, 100_999):
            ewf_env.load_scenario(suite_scenario(tier, seed))


@pytest.mark.parametrize(
    "field, value", [("max_cycles", float("nan")), ("n_rays", float("inf")), ("max_cycles", 10.5), ("k_obstacles", -1)]
)
def test_non_finite_or_fractional_integers_name_the_field(field, value):
    with pytest.raises(ScenarioError, match=field):
        parallel_env("paper", **{field: value})


def test_invalid_json_file(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ScenarioError, match="not valid JSON"):
        parallel_env(str(bad))


def test_unknown_scenario_name():
    with pytest.raises(ScenarioError, match=r"unknown scenario 'no_such_scenario'.*paper"):
        parallel_env("no_such_scenario")


def test_missing_json_path(tmp_path):
    with pytest.raises(ScenarioError, match=r"missing\.json"):
        parallel_env(str(tmp_path / "missing.json"))


def test_bad_scenario_type():
    with pytest.raises(ScenarioError, match=r"scenario must be"):
        parallel_env(42)


def test_missing_start_positions():
    with pytest.raises(ScenarioError, match=r"start_positions"):
        parallel_env({"obstacles": []})


def test_state_before_reset():
    env = parallel_env("paper")
    with pytest.raises(RuntimeError, match=r"state\(\) before reset\(\).*call reset\(\) first"):
        env.state()
    env.reset(seed=0)
    assert env.state().shape == env.state_space.shape
    env.close()


@pytest.mark.parametrize("render_mode", [None, "rgb_array"])
def test_render_after_close_does_not_reopen_pybullet(render_mode):
    env = parallel_env("paper", render_mode=render_mode)
    env.reset(seed=0)
    env.close()
    with pytest.raises(RuntimeError, match=r"render\(\) after close\(\).*new env"):
        env.render()
    assert env.core.world._client is None  # no pybullet client was opened again
    env.close()


def test_render_before_reset():
    env = parallel_env("paper", render_mode="rgb_array")
    with pytest.raises(RuntimeError, match=r"render\(\) before reset\(\).*call reset\(\) first"):
        env.render()
    env.close()


@pytest.mark.parametrize("method", ["observation_space", "action_space"])
@pytest.mark.parametrize("agent", [["uav_0"], {"uav_0": 1}, None, b"uav_0", ("uav_0",)], ids=repr)
def test_unhashable_or_non_string_agent_spaces(method, agent):
    env = parallel_env("paper")
    with pytest.raises(KeyError, match=r"unknown agent " + re.escape(repr(agent)) + r"; agents are \['uav_0'"):
        getattr(env, method)(agent)
    env.close()


def test_unknown_render_mode():
    with pytest.raises(ValueError, match=r"render_mode.*'ansi'"):
        parallel_env("paper", render_mode="ansi")


# -- degenerate geometry -----------------------------------------------------------------------


def _all_finite(obj) -> bool:
    if isinstance(obj, dict):
        return all(_all_finite(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return all(_all_finite(v) for v in obj)
    if isinstance(obj, str):
        return True
    if isinstance(obj, (bool, np.bool_)):
        return True
    return bool(np.all(np.isfinite(np.asarray(obj, dtype=float))))


def _fly_finite(env, steps: int = 6, seed: int = 0):
    obs, infos = env.reset(seed=seed)
    assert _all_finite(obs), obs
    assert _all_finite(env.state())
    for a, o in obs.items():
        assert env.observation_space(a).contains(o), (a, o)
    n_steps = 0
    while env.agents and n_steps < steps:
        obs, rew, te, tr, infos = env.step(zeros(env))
        for name, d in (("obs", obs), ("rewards", rew), ("infos", infos)):
            assert _all_finite(d), (name, env.field.t, d)
        for a, o in obs.items():
            assert env.observation_space(a).contains(o), (a, env.field.t, o)
        assert _all_finite(env.state())
        n_steps += 1
    return n_steps, infos


SENSING = ["exact", "rays"]


@pytest.mark.parametrize("sensing", SENSING)
def test_coincident_uavs(sensing):
    env = parallel_env(
        dict(
            start_positions=[[0.0, 0.0], [0.0, 0.0], [0.0, 300.0]],
            obstacles=[[60.0, 0.0, 10.0]],
            d_safe_obstacle=10.0,
            d_sense_obstacle=70.0,
            goal=[500.0, 0.0],
            sensing=sensing,
        )
    )
    n, infos = _fly_finite(env)
    assert n == 6  # uav_2 flies on
    assert env.agents == ["uav_2"]
    env.close()


def test_coincident_uavs_all_in_one_spot():
    env = parallel_env(dict(start_positions=[[5.0, 5.0]] * 4, obstacles=[], goal=[500.0, 0.0], anchor="centroid"))
    obs, _ = env.reset(seed=0)
    assert _all_finite(obs)
    _, _, te, _, infos = env.step(zeros(env))
    assert all(te.values())
    assert _all_finite(infos)
    assert sorted(infos["uav_0"]["collided_with"]) == ["uav_1", "uav_2", "uav_3"]
    env.close()


def _on_obstacle(where: str, sensing: str, estimate: str = "fit"):
    r = 20.0
    pos = {
        "centre": [100.0, 0.0],
        "surface": [100.0 - r, 0.0],
        "surface_diag": [100.0 + r / math.sqrt(2), r / math.sqrt(2)],
        "inside": [100.0 - 0.5 * r, 0.3],
    }[where]
    return parallel_env(
        dict(
            start_positions=[pos, [0.0, 200.0]],
            obstacles=[[100.0, 0.0, r]],
            goal=[900.0, 0.0],
            sensing=sensing,
            threat_estimate=estimate,
        )
    )


@pytest.mark.parametrize("sensing, estimate", [("exact", "fit"), ("rays", "fit"), ("rays", "nearest_hit")])
@pytest.mark.parametrize("where", ["centre", "surface", "surface_diag", "inside"])
def test_uav_on_obstacle(where, sensing, estimate):
    env = _on_obstacle(where, sensing, estimate)
    n, infos = _fly_finite(env)
    assert n == 6  # the far UAV keeps flying
    assert "uav_0" not in env.agents
    env.close()


@pytest.mark.parametrize("sensing", SENSING)
def test_uav_just_outside_obstacle_surface(sensing):
    """Tangent to the surface (1e-9 m outside): legal, must stay finite however it ends."""
    env = parallel_env(
        dict(
            start_positions=[[80.0 - 1e-9, 0.0], [80.0 - 1e-9, 40.0]],
            obstacles=[[100.0, 0.0, 20.0]],
            goal=[900.0, 0.0],
            sensing=sensing,
            uav_radius=1e-6,
        )
    )
    _fly_finite(env)
    env.close()


def test_goal_at_start_centre():
    env = parallel_env(dict(start_positions=[[0.0, 0.0], [0.0, 12.0]], obstacles=[], goal=[0.0, 6.0]))
    n, infos = _fly_finite(env)
    assert n == 1 and env.field.goal_reached
    env.close()


def test_scenario_files_are_shipped_names_or_regular_json_files(tmp_path, monkeypatch):
    import os

    from ewf_env.core.scenario import MAX_FILE_BYTES, MAX_OBSTACLES, SCENARIO_DIR

    # a name is a shipped name: it cannot reach a file beside or above the shipped scenarios
    assert (SCENARIO_DIR / "../models/recommended/config.json").resolve().is_file()
    monkeypatch.chdir(tmp_path)
    with pytest.raises(ScenarioError, match=r"'\.\./models/recommended/config' does not exist"):
        ewf_env.load_scenario("../models/recommended/config")
    fifo = tmp_path / "fifo.json"
    os.mkfifo(fifo)
    for path in (fifo, "/dev/zero"):  # a FIFO blocked, a device read without end
        with pytest.raises(ScenarioError, match="is not a regular file"):
            ewf_env.load_scenario(path)
    big = tmp_path / "big.json"
    big.write_text(" " * (MAX_FILE_BYTES + 1) + "{}")
    with pytest.raises(ScenarioError, match="MAX_FILE_BYTES"):
        ewf_env.load_scenario(big)
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    with pytest.raises(ScenarioError, match="nested too deeply"):
        ewf_env.load_scenario(deep)
    twice = tmp_path / "twice.json"
    twice.write_text('{"start_positions": [[0, 0]], "dt": 0.01, "dt": 0.02}')
    with pytest.raises(ScenarioError, match=r"twice\.json': key 'dt' given twice"):
        ewf_env.load_scenario(twice)
    with pytest.raises(ScenarioError, match=rf"'obstacles' must be at most {MAX_OBSTACLES} rows.*got 2200000"):
        ewf_env.load_scenario("paper", obstacles=np.zeros((2_200_000, 3)))
    assert ewf_env.load_scenario("paper").name == "paper"  # from any working directory


def test_single_uav_env_checks_the_learners_action_and_index():
    from ewf_env.core.single_agent import SingleUAVEnv

    env = SingleUAVEnv("paper", max_cycles=20)
    env.reset(seed=0)
    for bad, words in (
        ([True, False], "2 real numbers"),
        (1 + 5j, "2 real numbers"),
        (0.5, r"shape \(2,\)"),  # no longer broadcast to both components
        ([0.1, float("nan")], "finite"),
        ([2.0, 0.0], r"\[-1, 1\]"),
    ):
        with pytest.raises(ValueError, match=rf"action of uav_0 must .*{words}"):
            env.step(bad)
    assert env.par_env.field.t == 0  # nothing flew
    env.step([0.1, -0.2])
    for learner in (1.5, True, "1"):
        with pytest.raises(ValueError, match="learner must be a UAV index"):
            SingleUAVEnv("paper", learner=learner)
    env.close()
