"""The env's pure numpy pieces: action validation and mapping, reward terms, neighbour selection
(imported and tested here without building a pybullet world; the last test checks the hold rule
against ActionRepeat on real envs)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from ewf_env.core.actions import (
    absolute_actions,
    absolute_commands,
    action_deviation,
    residual_commands,
    validate_actions,
)
from ewf_env.core.rewards import REWARD_TERMS, reward_terms, safety_depths
from ewf_env.core.scenario import load_scenario
from ewf_env.core.sensing import nearest_neighbours

AGENTS = ["uav_0", "uav_1", "uav_2"]
INDEX = {a: i for i, a in enumerate(AGENTS)}


def test_validate_actions_orders_rows_and_zeroes_the_absent():
    acts = {"uav_2": [0.5, -0.5], "uav_0": np.array([1.0, 0.0], np.float32)}
    out = validate_actions(acts, ["uav_0", "uav_2"], INDEX, 3)
    assert out.tolist() == [[1.0, 0.0], [0.0, 0.0], [0.5, -0.5]]


def test_validate_actions_ignores_finished_and_rejects_unknown():
    acts = {"uav_0": [0.1, 0.1], "uav_1": [0.2, 0.2]}
    assert validate_actions(acts, ["uav_1"], INDEX, 3).tolist() == [[0.0, 0.0], [0.2, 0.2], [0.0, 0.0]]
    with pytest.raises(ValueError, match="unknown agent"):
        validate_actions({**acts, "x": [0.0, 0.0]}, ["uav_1"], INDEX, 3)
    with pytest.raises(ValueError, match="missing actions.*uav_1"):
        validate_actions({"uav_0": [0.0, 0.0]}, ["uav_1"], INDEX, 3)


@pytest.mark.parametrize("bad", [[True, 0.0], np.array([1j, 0.0]), "ab", b"ab", [0.1], [0.0, 1.5], [math.nan, 0.0]])
def test_validate_actions_rejects_and_names_the_agent(bad):
    with pytest.raises(ValueError, match="uav_1"):
        validate_actions({"uav_0": [0.0, 0.0], "uav_1": bad}, ["uav_0", "uav_1"], INDEX, 3)


def test_the_tolerance_is_clipped_away():
    out = validate_actions({"uav_0": [1.0 + 1e-7, -1.0 - 1e-7]}, ["uav_0"], {"uav_0": 0}, 1)
    assert out.tolist() == [[1.0, -1.0]]


def test_residual_zero_is_the_expert_bit_for_bit():
    h, v = np.array([3.1415926, -2.0, 0.3]), np.array([16.0, 19.0, 20.0])
    heading, speed = residual_commands(np.zeros((3, 2)), h, v, math.pi / 4, 2.0, 12.0, 20.0)
    assert heading is h and np.array_equal(speed, v)
    heading, speed = residual_commands(
        np.array([[0.0, 0.0], [1.0, 1.0], [0.0, -1.0]]), h, v, math.pi / 4, 2.0, 12.0, 20.0
    )
    assert heading[0] == h[0] and heading[1] == pytest.approx(-2.0 + math.pi / 4)
    assert speed.tolist() == [16.0, 20.0, 18.0]  # 21 clipped to v_max


def test_absolute_actions_invert_absolute_commands():
    rng = np.random.default_rng(0)
    a = rng.uniform(-1, 1, size=(50, 2))
    back = absolute_actions(*absolute_commands(a, 12.0, 20.0), 12.0, 20.0)
    assert np.allclose(back, a)
    dev = action_deviation(np.array([[0.99, 0.0]]), np.array([[-0.99, 0.0]]))  # headings close across +-pi
    assert dev[0, 0] == pytest.approx(-0.02)


def test_reward_terms_follow_the_table_and_the_weights():
    sc = load_scenario("paper", reward_profile="safety")
    n = sc.n_uavs
    d_uu = np.full((n, n), np.inf)
    d_uu[0, 1] = d_uu[1, 0] = 3.0  # 2 m inside the 5 m range
    d_uo = np.full((n, sc.n_obstacles), 100.0)
    uu, uo = safety_depths(d_uu, d_uo, sc.d_safe_uav, sc.d_safe_obstacle)
    assert uu.tolist()[:3] == [2.0, 2.0, 0.0] and not uo.any()
    inside = uu > 0
    terms = reward_terms(
        sc,
        np.ones(n),
        uu,
        uo,
        inside,
        inside,
        None,
        np.zeros(n, bool),
        np.full(n, 0.32),
        np.zeros((n, 2)),
        goal_reached=True,
    )
    assert tuple(terms) == REWARD_TERMS
    assert terms["formation"][0] == -sc.w_formation and terms["uav_safety"][0] == -2.0 * sc.w_uav_safety
    assert terms["intrusion"].tolist()[:3] == [-sc.w_intrusion] * 2 + [0.0]
    assert terms["entry"][0] == -sc.w_entry and not terms["closest_approach"].any()
    assert terms["progress"][0] == pytest.approx(0.32 * sc.w_progress) and terms["goal"][2] == sc.w_goal


def test_nearest_neighbours_sorted_with_padding():
    d = np.array([[np.inf, 5.0, 1.0], [5.0, np.inf, np.inf], [1.0, np.inf, np.inf]])  # 1 and 2 do not hear each other
    order = nearest_neighbours(d, 2)
    rows = np.arange(3)[:, None]
    assert order[0].tolist() == [2, 1]
    assert order[1, 0] == 0 and not np.isfinite(d[rows, order])[1, 1]  # padding is masked
    wide = nearest_neighbours(d, 4)  # more slots than UAVs
    assert wide.shape == (3, 4) and np.isfinite(d[rows, wide]).sum() == 4
    rng = np.random.default_rng(1)
    big = rng.uniform(0, 100, size=(40, 40))
    np.fill_diagonal(big, np.inf)
    part = nearest_neighbours(big, 6)  # the partition path agrees with a full sort
    assert np.array_equal(part, np.argsort(big, axis=1, kind="stable")[:, :6])


def test_hold_schedule_decides_when_action_repeat_does():
    # a policy holding its decisions on the bare env flies exactly what ActionRepeat flies in training,
    # including the early stop when an agent leaves (a head-on collision at step ~12)
    from ewf_env import parallel_env
    from ewf_env.core.wrappers import ActionRepeat, HoldSchedule

    sc = dict(
        start_positions=[[0.0, 0.0], [10.0, 0.0], [0.0, 500.0]],
        start_headings=[0.0, math.pi, 0.0],
        obstacles=[],
        goal=[5000.0, 0.0],
        max_cycles=60,
    )

    def decide(k: int, agents) -> dict:  # a deterministic policy whose action depends on the decision count
        return {a: np.array([np.sin(k + i), np.cos(k * i)], np.float32) * 0.5 for i, a in enumerate(agents)}

    wrapped = ActionRepeat(parallel_env(sc), 5)
    wrapped.reset(seed=0)
    k = 0
    while wrapped.agents:
        wrapped.step(decide(k, wrapped.agents))
        k += 1
    bare, schedule = parallel_env(sc), HoldSchedule(5)
    bare.reset(seed=0)
    k, held = 0, {}
    while bare.agents:
        if schedule.due(bare.field.t, bare.agents):
            held, k = decide(k, bare.agents), k + 1
        bare.step({a: held[a] for a in bare.agents})
    assert (
        np.array_equal(bare.field.position, wrapped.unwrapped.field.position)
        and bare.field.t == wrapped.unwrapped.field.t
    )
    with pytest.raises(ValueError, match="integer >= 1"):
        HoldSchedule(0)
