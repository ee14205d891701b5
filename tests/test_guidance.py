"""The guidance law against hand-worked values (paper equation numbers in each test) and properties."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ewf_env.core.scenario import load_scenario
from ewf_env.guidance.avoidance import avoidance_heading, command_vectors, heading_angle
from ewf_env.guidance.dynamics import step_kinematics, wrap_angle
from ewf_env.guidance.ewf import combine_headings, elastic_weighting_factor
from ewf_env.guidance.expert import GuidanceParams, Perception, expert_command
from ewf_env.guidance.formation import (
    CASE_PURSUED,
    CASE_PURSUING,
    CASE_STABLE,
    FORMATION_SHAPES,
    advance_reference,
    centroid_anchor,
    formation_command,
    formation_offsets,
    geometric_center,
)

PAPER = GuidanceParams(
    look_ahead=20.0,
    case22_angle=0.1,
    v_ref=16.0,
    v_min=12.0,
    v_max=20.0,
    d_safe_uav=5.0,
    d_sense_uav=12.0,
    d_safe_obstacle=30.0,
    d_sense_obstacle=80.0,
)
finite = st.floats(-200.0, 200.0, allow_nan=False, allow_infinity=False)


# -- Eqs. 27-28: the elastic weighting factor ----------------------------------------------------
@pytest.mark.parametrize(
    "d, expected",
    [
        (20.0, 1.0),
        (12.0, 1.0),  # beyond / at the sensing range: T <= T_s = 0
        (10.25, 0.5 + 0.5 * math.cos(math.pi / 4)),  # T = 1.75, rising branch
        (8.5, 0.5),  # T = T_g = 3.5
        (6.75, 0.5 - 0.5 * math.cos(math.pi / 4)),  # T = 5.25, falling branch
        (5.0, 0.0),
        (1.0, 0.0),
        (0.0, 0.0),  # at / inside the safety range
    ],
)
def test_ewf_hand_values(d, expected):
    assert elastic_weighting_factor(d, 5.0, 12.0) == pytest.approx(expected, abs=1e-12)


@given(st.floats(0.0, 50.0), st.floats(0.0, 50.0))
def test_ewf_in_unit_interval_monotone_and_lipschitz(d1, d2):
    e1, e2 = elastic_weighting_factor(np.array([d1, d2]), 5.0, 12.0)
    assert 0.0 <= e1 <= 1.0 and 0.0 <= e2 <= 1.0
    if d1 <= d2:
        assert e1 <= e2 + 1e-12
    # max slope (1 - E_g) * pi / (2 (T_g - T_s)) = 0.5 * pi / 7 per metre: continuous everywhere
    assert abs(e1 - e2) <= 0.5 * math.pi / 7.0 * abs(d1 - d2) + 1e-12


def test_ewf_default_e_g_is_the_continuously_differentiable_one():
    h = 1e-6
    for e_g, smooth in [(0.5, True), (0.3, False)]:
        left = (elastic_weighting_factor(8.5, 5, 12, e_g) - elastic_weighting_factor(8.5 + h, 5, 12, e_g)) / h
        right = (elastic_weighting_factor(8.5 - h, 5, 12, e_g) - elastic_weighting_factor(8.5, 5, 12, e_g)) / h
        assert (abs(left - right) < 1e-4) == smooth


def test_ewf_per_slot_ranges_broadcast():
    d = np.array([[8.5, 55.0]])
    e = elastic_weighting_factor(d, np.array([5.0, 30.0]), np.array([12.0, 80.0]))
    assert e == pytest.approx(np.array([[0.5, 0.5]]))


# -- Eqs. 19-26: geometric collision avoidance --------------------------------------------------
def _rotation(i: int) -> np.ndarray:
    a = -math.pi / 2 * (-1) ** i  # Eq. (23)
    return np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])


@given(finite, finite)
def test_eq24_closed_form_equals_eqs_20_to_23(dx, dy):
    p = np.array([dx, dy])
    c1x, c1y, c2x, c2y = command_vectors(p[0], p[1])
    cmd1, cmd2 = np.array([c1x, c1y]), np.array([c2x, c2y])
    assert cmd1 == pytest.approx(p + _rotation(1) @ p, abs=1e-9)
    assert cmd2 == pytest.approx(p + _rotation(2) @ p, abs=1e-9)


def test_avoidance_hand_values_and_side_choice():
    p_u_t = np.array([[1.0, 0.0], [1.0, 0.0], [3.0, 4.0]])
    goal = np.array([[0.0, 10.0], [0.0, -10.0], [-4.0, 3.0]])  # up, down, along +90 deg of P_U-T
    r, mode = avoidance_heading(p_u_t, goal)
    s = 1 / math.sqrt(2)
    assert r[0] == pytest.approx([s, s])  # cmd1 (+90 deg) is closer to a goal above
    assert r[1] == pytest.approx([s, -s])
    assert r[2] == pytest.approx(np.array([3 - 4, 4 + 3]) / math.sqrt(50))  # Eq. (25)
    assert mode.tolist() == [1, 2, 1]


def test_eq19_tie_takes_cmd2_as_written():
    # goal straight behind the threat: both candidates are equally far from it
    r, mode = avoidance_heading(np.array([-10.0, 0.0]), np.array([50.0, 0.0]))
    assert mode == 2
    assert r == pytest.approx([-1 / math.sqrt(2), 1 / math.sqrt(2)])


def test_literal_side_rule_uses_the_inertial_goal():
    # UAV at (0, 100), threat at (0, 90): relative goal (10, -100) vs inertial goal (10, 0)
    p_u_t = np.array([0.0, 10.0])
    _, rel_mode = avoidance_heading(p_u_t, np.array([10.0, -100.0]), np.array([10.0, 0.0]), "relative")
    _, lit_mode = avoidance_heading(p_u_t, np.array([10.0, -100.0]), np.array([10.0, 0.0]), "literal")
    assert rel_mode == lit_mode == 2  # both pick the +x side here...
    _, lit_mode = avoidance_heading(p_u_t, np.array([10.0, -100.0]), np.array([-10.0, 0.0]), "literal")
    assert lit_mode == 1  # ...but only the literal rule depends on where the origin is


@given(finite, finite, finite, finite, st.sampled_from(["relative", "literal"]))
def test_avoidance_always_moves_away_from_the_threat(dx, dy, gx, gy, rule):
    p = np.array([dx, dy])
    r, _ = avoidance_heading(p, np.array([gx, gy]), np.array([gx, gy]), rule)
    assert np.all(np.isfinite(r))
    assert np.linalg.norm(r) == pytest.approx(1.0)
    if np.linalg.norm(p) > 1e-6:
        assert r @ p == pytest.approx(np.linalg.norm(p) / math.sqrt(2), rel=1e-6)  # 45 deg off P_U-T


def test_avoidance_on_the_threat_uses_the_fallback_not_nan():
    r, _ = avoidance_heading(np.zeros((3, 2)), np.ones((3, 2)), fallback=np.array([[0.0, 1.0]] * 3))
    assert r.tolist() == [[0.0, 1.0]] * 3


def test_heading_angle_keeps_quadrants():
    v = np.array([[-1.0, 0.0], [-1.0, -1.0], [0.0, 1.0]])
    assert heading_angle(v) == pytest.approx([math.pi, -3 * math.pi / 4, math.pi / 2])


# -- Eqs. 6-18: formation ----------------------------------------------------------------------
def test_geometric_center_eq6():
    p = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 3.0]])
    assert geometric_center(p) == pytest.approx([1.0, 1.0])
    assert geometric_center(p, np.array([True, True, False])) == pytest.approx([1.0, 0.0])


def test_centroid_anchor_is_p_gc_when_everyone_is_heard():
    rng = np.random.default_rng(0)
    pos, off = rng.normal(size=(5, 2)), formation_offsets("v", 5, 12.0)
    anchor = centroid_anchor(pos, off, np.ones((5, 5), dtype=bool))
    assert anchor == pytest.approx(np.broadcast_to(pos.mean(axis=0), (5, 2)))


def test_paper_v_formation_matches_table1():
    sc = load_scenario("paper")
    rel = sc.start_positions - sc.start_positions.mean(axis=0)
    assert np.abs(rel - formation_offsets("v", 5, 12.0, math.pi / 6)).max() < 0.03


@pytest.mark.parametrize("shape", FORMATION_SHAPES)
@pytest.mark.parametrize("n", [1, 2, 3, 5, 8, 20])
def test_formation_shapes_are_centred_and_spaced(shape, n):
    off = formation_offsets(shape, n, 10.0)
    assert off.shape == (n, 2)
    assert off.mean(axis=0) == pytest.approx([0.0, 0.0], abs=1e-9)
    if n > 1:
        d = np.hypot(*(off[:, None] - off[None]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        assert d.min() >= 10.0 - 1e-9


def _formation(to_form, k=20.0, e=0.1):
    to_form = np.atleast_2d(np.asarray(to_form, dtype=float))
    direction = np.broadcast_to([1.0, 0.0], to_form.shape)
    return formation_command(to_form, direction, np.zeros(len(to_form)), k, e, 16.0, 12.0, 20.0)


def test_formation_in_slot_flies_v_ref_straight():  # Eqs. (9), (14), (17)
    r, v, case = _formation([0.0, 0.0])
    assert r[0] == pytest.approx([1.0, 0.0]) and v[0] == pytest.approx(16.0) and case[0] == CASE_STABLE


def test_formation_stable_speed_eq17():
    r, v, case = _formation([0.0, -5.0])  # 5 m left of the slot: d_look = sqrt(20^2 + 5^2)
    assert case[0] == CASE_STABLE
    assert v[0] == pytest.approx(16.0 / 20.0 * math.hypot(20.0, 5.0))
    assert heading_angle(r)[0] == pytest.approx(math.atan2(-5.0, 20.0))


def test_formation_pursuing_case21():  # 10 m behind: d_look = 30 > 25 and d1 <= d2
    r, v, case = _formation([10.0, 0.0])
    assert case[0] == CASE_PURSUING and v[0] == 20.0 and r[0] == pytest.approx([1.0, 0.0])


def test_formation_pursued_case22():  # 10 m ahead, 3 m to the left of the track: d_look < 15
    r, v, case = _formation([-10.0, -3.0], e=0.1)
    assert case[0] == CASE_PURSUED and v[0] == 12.0
    # K = d_form-ver + d_ver tan(e): the UAV aims e radians ahead of the perpendicular to the track
    assert heading_angle(r)[0] == pytest.approx(-math.pi / 2 + 0.1)


def test_formation_on_the_look_ahead_point_is_finite():
    r, v, _ = _formation([-20.0, 0.0])
    assert np.all(np.isfinite(r)) and np.all(np.isfinite(v))


def test_reference_moves_at_v_ref_and_parks_on_the_goal():  # Eqs. (7)-(8)
    ref, direction = advance_reference(np.zeros(2), np.array([10.0, 0.0]), 16.0, 0.02)
    assert ref == pytest.approx([0.32, 0.0]) and direction == pytest.approx([1.0, 0.0])
    ref, direction = advance_reference(np.array([9.9, 0.0]), np.array([10.0, 0.0]), 16.0, 0.02)
    assert ref.tolist() == [10.0, 0.0] and direction.tolist() == [0.0, 0.0]


# -- Eq. 33: dynamics ----------------------------------------------------------------------------
def test_euler_step_hand_values():
    p, h, v = step_kinematics(
        np.zeros((1, 2)), np.zeros(1), np.array([16.0]), np.array([math.pi / 2]), np.array([20.0]), 0.02, 0.2, 0.2
    )
    assert p[0] == pytest.approx([0.32, 0.0]) and v[0] == pytest.approx(16.4)
    assert h[0] == pytest.approx(0.1 * math.pi / 2)


def test_heading_lag_turns_the_short_way():
    h0, hc = math.radians(179.0), math.radians(-179.0)
    _, h, _ = step_kinematics(np.zeros((1, 2)), np.array([h0]), np.ones(1), np.array([hc]), np.ones(1), 0.02, 0.2, 0.2)
    assert math.degrees(h[0]) == pytest.approx(179.2)
    _, h, _ = step_kinematics(
        np.zeros((1, 2)), np.array([h0 + 0.05]), np.ones(1), np.array([h0 + 0.05]), np.ones(1), 0.02, 0.2, 0.2
    )
    assert -math.pi <= h[0] < math.pi  # wrapped


@given(st.floats(-50, 50))
def test_wrap_angle_range(a):
    w = wrap_angle(a)
    assert -math.pi <= w < math.pi and math.cos(w) == pytest.approx(math.cos(a), abs=1e-9)


# -- Eqs. 29-32: the blend -------------------------------------------------------------------------
def test_blend_limits():
    r_form = np.array([[1.0, 0.0]])
    r_ca = np.array([[[0.0, 1.0], [0.0, -1.0]]])
    r, e = combine_headings(r_form, r_ca, np.array([[1.0, 1.0]]), r_form)
    assert r[0] == pytest.approx([1.0, 0.0]) and e[0] == 1.0  # nothing sensed: formation only
    r, e = combine_headings(r_form, r_ca, np.array([[0.0, 1.0]]), r_form)
    assert r[0] == pytest.approx([0.0, 1.0]) and e[0] == 0.0  # inside a safety range: avoidance only
    r, e = combine_headings(r_form, r_ca, np.array([[0.5, 0.5]]), r_form)
    assert e[0] == 0.25 and r[0] == pytest.approx([1.0, 0.0])  # Eq. (29) product; symmetric threats cancel


def test_blend_that_cancels_keeps_the_fallback():
    r, _ = combine_headings(
        np.array([[1.0, 0.0]]), np.array([[[-1.0, 0.0]]]), np.array([[0.5]]), np.array([[0.0, 1.0]])
    )
    assert r[0].tolist() == [0.0, 1.0]


# -- the composed expert -------------------------------------------------------------------------
def _perception(n, k, m, rng, zero_some=False):
    def vec(*shape):
        v = rng.normal(scale=30.0, size=shape)
        if zero_some:
            v[rng.random(shape[:-1]) < 0.3] = 0.0
        return v

    direction = vec(n, 2)
    direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-12)
    return Perception(
        position=vec(n, 2),
        heading=rng.uniform(-math.pi, math.pi, n),
        speed=rng.uniform(12, 20, n),
        to_formation=vec(n, 2),
        direction=direction,
        to_destination=vec(n, 2),
        neighbour_rel=vec(n, k, 2) / 5,
        neighbour_vel=vec(n, k, 2) / 5,
        neighbour_mask=rng.random((n, k)) < 0.7,
        obstacle_rel=vec(n, m, 2),
        obstacle_mask=rng.random((n, m)) < 0.7,
    )


@settings(max_examples=60, deadline=None)
@given(
    st.integers(1, 6),
    st.integers(0, 4),
    st.integers(0, 4),
    st.integers(0, 2**31),
    st.booleans(),
    st.sampled_from(["relative", "literal"]),
)
def test_expert_is_finite_and_in_range_for_any_geometry(n, k, m, seed, zero_some, rule):
    rng = np.random.default_rng(seed)
    p = _perception(n, k, m, rng, zero_some)
    g = GuidanceParams(**{**PAPER.__dict__, "side_rule": rule})
    cmd = expert_command(p, g)
    for a in (cmd.heading, cmd.speed, cmd.e_uav, cmd.e_threat):
        assert np.all(np.isfinite(a))
    assert np.all((cmd.speed >= 12.0) & (cmd.speed <= 20.0))
    assert np.all((cmd.e_uav >= 0.0) & (cmd.e_uav <= 1.0))
    assert np.all(np.abs(cmd.heading) <= math.pi)


def test_expert_without_threats_is_the_formation_law():
    rng = np.random.default_rng(1)
    p = _perception(4, 3, 2, rng)
    p.neighbour_mask[:] = False
    p.obstacle_mask[:] = False
    cmd = expert_command(p, PAPER)
    r, v, _ = formation_command(p.to_formation, p.direction, p.heading, 20.0, 0.1, 16.0, 12.0, 20.0)
    assert cmd.heading == pytest.approx(heading_angle(r)) and cmd.speed == pytest.approx(v)
    assert np.all(cmd.e_uav == 1.0)


def test_expert_inside_a_safety_range_flies_pure_avoidance_away_from_the_threat():
    rng = np.random.default_rng(2)
    p = _perception(3, 1, 1, rng)
    p.neighbour_mask[:] = False
    p.obstacle_mask[:] = True
    p.obstacle_rel[:] = [[[10.0, 0.0]], [[0.0, -25.0]], [[-3.0, 4.0]]]  # all inside 30 m of the surface
    cmd = expert_command(p, PAPER)
    assert np.all(cmd.e_uav == 0.0)
    away = -p.obstacle_rel[:, 0]
    heading = np.stack([np.cos(cmd.heading), np.sin(cmd.heading)], axis=1)
    assert np.all(np.sum(heading * away, axis=1) > 0.0)


def test_coincident_uavs_separate():
    # two UAVs on the same point, flying different velocities: each backs away from the other's motion
    p = Perception(
        position=np.zeros((2, 2)),
        heading=np.zeros(2),
        speed=np.full(2, 16.0),
        to_formation=np.zeros((2, 2)),
        direction=np.array([[1.0, 0.0]] * 2),
        to_destination=np.array([[900.0, 0]] * 2),
        neighbour_rel=np.zeros((2, 1, 2)),
        neighbour_vel=np.array([[[0.0, 1.0]], [[0.0, -1.0]]]),
        neighbour_mask=np.ones((2, 1), dtype=bool),
        obstacle_rel=np.zeros((2, 0, 2)),
        obstacle_mask=np.zeros((2, 0), bool),
    )
    cmd = expert_command(p, PAPER)
    assert cmd.e_uav.tolist() == [0.0, 0.0]
    assert math.sin(cmd.heading[0]) < 0 < math.sin(cmd.heading[1])
