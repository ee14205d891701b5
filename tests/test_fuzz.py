"""Fuzzing the scenario: any dict either raises ``ScenarioError`` when the env is built, or gives an
env that resets and flies with finite observations, rewards, infos and state.

Each case is a small scenario (2-4 UAVs, 0-3 obstacles, few rays) with a few fields replaced by
values drawn from their legal range or from a pool of bad ones (huge, tiny, negative, NaN, inf,
integers beyond float range, wrong types, ragged lists, strings, bools); the env flies a few steps
with zero actions.
"""

from __future__ import annotations

import copy
import math

import numpy as np
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

import ewf_env
from ewf_env.core.scenario import FIELD_NAMES, ScenarioError, load_scenario

STEPS = 5
CHOICES = {
    "formation_shape": ("v", "wedge", "line_abreast", "column", "echelon", "box", "diamond", "circle"),
    "anchor": ("reference", "centroid"),
    "sensing": ("rays", "exact"),
    "threat_estimate": ("fit", "nearest_hit"),
    "side_rule": ("relative", "left", "right"),
    "action_mode": ("residual", "absolute"),
    "residual_gate": ("none", "threat"),
    "observation_frame": ("inertial", "body"),
    "reward_profile": ("default", "safety"),
}


def _floats(lo: float, hi: float) -> st.SearchStrategy[float]:
    """Floats in [lo, hi], the bounds themselves drawn often."""
    return st.one_of(st.sampled_from([lo, hi]), st.floats(lo, hi))


def _coordinate() -> st.SearchStrategy[float]:
    return st.one_of(st.floats(-1000.0, 1000.0), _floats(-1e6, 1e6))


# legal values of single fields (cross-field rules, e.g. d_safe < d_sense or dt <= tau, may
# still fail: that must be a ScenarioError as well)
LENGTH = _floats(1e-6, 1e5)
VALID = {
    "dt": st.one_of(st.sampled_from([0.001, 0.02, 0.1, 0.2]), _floats(1e-6, 1.0)),
    "max_cycles": st.one_of(st.integers(1, 10), st.sampled_from([10**7])),
    "start_headings": lambda n: st.one_of(
        _floats(-4 * math.pi, 4 * math.pi), st.lists(st.floats(-math.pi, math.pi), min_size=n, max_size=n)
    ),
    "start_speeds": lambda n: st.one_of(_floats(0.0, 20.0), st.lists(st.floats(0.0, 20.0), min_size=n, max_size=n)),
    "start_jitter": _floats(0.0, 1e5),
    "heading_jitter": _floats(0.0, math.pi),
    "v_min": st.one_of(st.floats(1.0, 16.0), _floats(1e-6, 1e3)),
    "v_max": st.one_of(st.floats(16.0, 30.0), _floats(1e-6, 1e3)),
    "v_ref": st.floats(12.0, 20.0),
    "tau_speed": st.one_of(st.floats(0.02, 5.0), _floats(1e-6, 1e3)),
    "tau_heading": st.one_of(st.floats(0.02, 5.0), _floats(1e-6, 1e3)),
    "uav_radius": st.one_of(st.floats(0.1, 5.0), _floats(1e-9, 1e3)),
    "altitude": st.one_of(st.floats(1.0, 100.0), _floats(1e-9, 1e4)),
    "formation_shape": st.sampled_from(CHOICES["formation_shape"]),
    "formation_spacing": st.one_of(st.floats(1.0, 50.0), LENGTH),
    "v_half_angle": st.floats(1e-6, math.pi / 2 - 1e-6),
    "formation_offsets": lambda n: st.lists(
        st.lists(_floats(-1e5, 1e5), min_size=2, max_size=2), min_size=n, max_size=n
    ),
    "look_ahead": st.one_of(st.floats(1.0, 100.0), LENGTH),
    "case22_angle": st.floats(1e-9, math.pi / 4),
    "e_g": _floats(0.0, 1.0),
    "anchor": st.sampled_from(CHOICES["anchor"]),
    "goal": st.lists(_coordinate(), min_size=2, max_size=2),
    "goal_radius": st.one_of(st.floats(1.0, 50.0), LENGTH),
    "d_safe_uav": st.one_of(st.floats(0.5, 11.0), LENGTH),
    "d_sense_uav": st.one_of(st.floats(6.0, 40.0), LENGTH),
    "d_safe_obstacle": st.one_of(st.floats(1.0, 79.0), LENGTH),
    "d_sense_obstacle": st.one_of(st.floats(31.0, 200.0), LENGTH),
    "comm_range": st.one_of(st.none(), st.floats(1.0, 100.0), LENGTH),
    "obstacles": st.lists(
        st.lists(_coordinate(), min_size=2, max_size=2).flatmap(lambda xy: _floats(1e-6, 1e5).map(lambda r: xy + [r])),
        max_size=3,
    ),
    "sensing": st.sampled_from(CHOICES["sensing"]),
    "n_rays": st.integers(3, 16),
    "ray_length": st.one_of(st.none(), st.floats(80.0, 300.0), _floats(1e-6, 2e5)),
    "threat_estimate": st.sampled_from(CHOICES["threat_estimate"]),
    "k_neighbours": st.one_of(st.none(), st.integers(0, 8), st.just(64)),
    "k_obstacles": st.one_of(st.integers(0, 6), st.just(64)),
    "side_rule": st.sampled_from(CHOICES["side_rule"]),
    "action_mode": st.sampled_from(CHOICES["action_mode"]),
    "residual_heading_scale": _floats(0.0, math.pi),
    "residual_speed_scale": _floats(0.0, 1e3),
    "residual_gate": st.sampled_from(CHOICES["residual_gate"]),
    "observation_frame": st.sampled_from(CHOICES["observation_frame"]),
    "reward_profile": st.sampled_from(CHOICES["reward_profile"]),
    **{name: st.one_of(st.none(), _floats(0.0, 1e6)) for name in FIELD_NAMES if name.startswith("w_")},
}
FUZZED = sorted(VALID)
assert set(FUZZED) == set(FIELD_NAMES) - {"name", "start_positions"}, set(FIELD_NAMES) - set(FUZZED)

BAD_SCALARS = st.one_of(
    st.sampled_from(
        [
            1e300,
            -1e300,
            1e30,
            -1e30,
            1e7,
            -1e7,
            1e-300,
            -1e-300,
            5e-324,
            0.0,
            -0.0,
            -1.0,
            float("nan"),
            float("inf"),
            -float("inf"),
            10**400,
            -(10**400),
            10**20,
            2**63,
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(),
    st.booleans(),
    st.none(),
    st.sampled_from(["", "1", "nan", "rays", "v", "1e3"]),
    st.text(max_size=4),
    st.complex_numbers(max_magnitude=10.0),
)
BAD_VALUES = st.one_of(
    BAD_SCALARS,
    st.lists(BAD_SCALARS, max_size=4),
    st.lists(st.lists(st.floats(-100.0, 100.0), max_size=4), min_size=1, max_size=4),  # ragged or wrong shape
    st.sampled_from([[[0.0], [0.0, 1.0]], [[0.0, 0.0], [1.0]], [], [[]], {}, {"x": 1.0}, (1.0, 2.0), [None]]),
)


def _corrupt(value: list) -> st.SearchStrategy:
    """``value`` (a list, maybe nested) with one entry replaced by a bad scalar or row."""
    flat = [(i, None) for i in range(len(value))]
    flat += [(i, j) for i, row in enumerate(value) if isinstance(row, list) for j in range(len(row))]
    if not flat:
        return st.just(value)

    def put(args):
        (i, j), bad = args
        out = copy.deepcopy(value)
        if j is None:
            out[i] = bad
        else:
            out[i][j] = bad
        return out

    return st.tuples(st.sampled_from(flat), st.one_of(BAD_SCALARS, BAD_VALUES)).map(put)


@st.composite
def scenario_dicts(draw) -> dict:
    n = draw(st.integers(2, 4))
    shift = draw(st.sampled_from([0.0, 0.0, 0.0, 5e3, -5e5, 999_000.0]))  # far from the origin too
    start = [[draw(st.floats(-20.0, 20.0)) + shift, 12.0 * i + shift] for i in range(n)]
    obstacles = [
        [draw(st.floats(60.0, 400.0)) + shift, draw(st.floats(-80.0, 80.0)) + shift, draw(st.floats(2.0, 40.0))]
        for _ in range(draw(st.integers(0, 3)))
    ]
    data = dict(
        start_positions=start, obstacles=obstacles, goal=[600.0 + shift, shift], n_rays=draw(st.integers(3, 12))
    )
    for name in ("start_positions", "obstacles", "goal"):  # the base arrays may be broken too
        if draw(st.integers(0, 9)) == 0:
            data[name] = draw(st.one_of(_corrupt(data[name]), BAD_VALUES))
    for name in draw(st.lists(st.sampled_from(FUZZED), unique=True, max_size=6)):
        if draw(st.integers(0, 3)) == 0:  # a bad value: a quarter of the replaced fields
            value = VALID[name] if not callable(VALID[name]) else VALID[name](n)
            value = draw(value)
            data[name] = draw(st.one_of(BAD_VALUES, _corrupt(value))) if isinstance(value, list) else draw(BAD_VALUES)
        else:
            strategy = VALID[name](n) if callable(VALID[name]) else VALID[name]
            data[name] = draw(strategy)
    return data


def _finite(obj) -> bool:
    if isinstance(obj, dict):
        return all(_finite(v) for v in obj.values())
    if isinstance(obj, (list, tuple)):
        return all(_finite(v) for v in obj)
    if isinstance(obj, (str, bool, np.bool_)):
        return True
    return bool(np.all(np.isfinite(np.asarray(obj, dtype=float))))


def _check(env, obs, *others) -> None:
    for a, o in obs.items():
        assert o.dtype == np.float32 and np.all(np.isfinite(o)), (a, env.field.t, o)
        assert env.observation_space(a).contains(o), (a, env.field.t, o)
    for d in others:
        assert _finite(d), (env.field.t, d)
    assert np.all(np.isfinite(env.state())), (env.field.t, env.state())


@settings(max_examples=500, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(data=scenario_dicts(), seed=st.integers(0, 2**32 - 1), via_load=st.booleans())
def test_scenario_fuzz(data, seed, via_load):
    drawn = copy.deepcopy(data)
    try:
        if via_load:  # a validated scenario must validate again (parallel_env re-checks it)
            env = ewf_env.parallel_env(load_scenario(data))
        else:
            env = ewf_env.parallel_env(data)
    except ScenarioError as err:
        event("ScenarioError")
        assert any(f"'{name}'" in str(err) for name in FIELD_NAMES), str(err)
        return
    event("flown")
    assert repr(data) == repr(drawn)  # the caller's dict is left as it was
    try:
        obs, infos = env.reset(seed=seed)
        _check(env, obs, infos)
        for _ in range(STEPS):
            if not env.agents:
                break
            obs, rewards, terms, truncs, infos = env.step({a: np.zeros(2, np.float32) for a in env.agents})
            _check(env, obs, rewards, infos)
    finally:
        env.close()
