"""Evaluation metrics on hand-built episodes with known answers."""

from __future__ import annotations

import math

import numpy as np
import pytest

from baselines.metrics import aggregate, episode_metrics, mean_interval, wilson_interval
from ewf_env.analysis.rollout import Trajectory
from ewf_env.core.scenario import load_scenario

SC = load_scenario(
    dict(
        start_positions=[[0, 20], [0, -12]],
        obstacles=[[50, 0, 5]],
        goal=[100, 0],
        d_safe_uav=5.0,
        d_sense_uav=12.0,
        d_safe_obstacle=10.0,
        d_sense_obstacle=30.0,
    )
)


def straight_pass(
    steps: int = 101,
    collision_step: int | None = None,
    goal_step: int | None = 100,
    y=(20.0, -12.0),
    form_offset: float = 0.0,
) -> Trajectory:
    """Two UAVs fly x = 0..100 m at 1 m/step along y = y[0] and y = y[1] past an obstacle at (50, 0)."""
    x = np.linspace(0.0, 100.0, steps)
    pos = np.zeros((steps, 2, 2))
    pos[:, 0] = np.stack([x, np.full(steps, y[0])], axis=1)
    pos[:, 1] = np.stack([x, np.full(steps, y[1])], axis=1)
    form = pos.copy()
    form[:, :, 0] += form_offset
    alive = np.ones((steps, 2), dtype=bool)
    collisions = []
    if collision_step is not None:
        alive[collision_step:, 1] = False
        collisions = [(collision_step, "uav_1", ["obstacle_0"])]
    return Trajectory(
        dt=0.5,
        agents=["uav_0", "uav_1"],
        obstacles=SC.obstacles,
        goal=SC.goal,
        position=pos,
        heading=np.zeros((steps, 2)),
        speed=np.full((steps, 2), 2.0),
        ewf=np.ones((steps, 2)),
        speed_case=np.ones((steps, 2)),
        formation_position=form,
        alive=alive,
        collisions=collisions,
        goal_step=goal_step,
        steps=steps - 1,
    )


def test_clean_pass_is_a_success():
    m = episode_metrics(straight_pass(y=(20.0, -20.0)), SC)
    assert m["success"] and not m["collision"] and not m["violation"]
    assert m["min_uav_obstacle"] == pytest.approx(15.0)  # 20 m from the centre, radius 5
    assert m["min_uav_uav"] == pytest.approx(40.0)
    assert m["violation_depth"] == 0.0 and m["violation_rate"] == 0.0
    assert m["time_to_goal"] == pytest.approx(50.0)  # step 100 at dt 0.5
    assert m["path_length"] == pytest.approx(100.0)
    assert m["control_effort"] == pytest.approx(0.0)


def test_known_violation_depth_and_rate():
    m = episode_metrics(straight_pass(y=(20.0, -12.0)), SC)
    assert m["min_uav_obstacle"] == pytest.approx(7.0)
    assert m["violation"] and not m["success"]
    assert m["violation_depth"] == pytest.approx(3.0)  # 10 m safety range, 7 m from the surface
    # UAV1 is inside the 10 m range where sqrt((x-50)^2 + 12^2) - 5 < 10, i.e. |x - 50| < 9: 17 steps
    assert m["violation_rate"] == pytest.approx(17 / (2 * 101))


def test_collision_at_a_known_step():
    m = episode_metrics(straight_pass(collision_step=40), SC)
    assert m["collision"] and m["collision_step"] == 40 and not m["success"]
    # the removed UAV stops counting: its path is 39 m, the other's 100 m
    assert m["path_length"] == pytest.approx((39.0 + 100.0) / 2)


def test_goal_and_recovery():
    m = episode_metrics(straight_pass(y=(20.0, -20.0), goal_step=None), SC)
    assert not m["goal"] and not m["success"] and math.isnan(m["time_to_goal"])
    m = episode_metrics(straight_pass(y=(20.0, -20.0), form_offset=0.4), SC)
    assert m["recovered"] and m["formation_error_mean"] == pytest.approx(0.4)
    m = episode_metrics(straight_pass(y=(20.0, -20.0), form_offset=0.6), SC)
    assert not m["recovered"] and not m["success"]


def test_control_effort_counts_turns_and_speed_changes():
    traj = straight_pass(y=(20.0, -20.0))
    traj.heading[50:, 0] = math.pi / 2  # one 90 degree turn for UAV0
    traj.speed[60:, 1] = 2.0 + SC.v_ref  # one speed step of V_ref for UAV1
    m = episode_metrics(traj, SC)
    assert m["control_effort"] == pytest.approx((math.pi / 2 + 1.0) / 2)


def test_wilson_interval_known_values():
    assert wilson_interval(0, 10) == pytest.approx((0.0, 0.2775), abs=1e-4)
    assert wilson_interval(5, 10) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    assert wilson_interval(10, 10) == pytest.approx((0.7225, 1.0), abs=1e-4)


def test_bootstrap_interval_is_seeded_and_brackets_the_mean():
    v = np.arange(20.0)
    a, b = mean_interval(v, seed=3), mean_interval(v, seed=3)
    assert a == b and a[0] == pytest.approx(9.5) and a[1] < 9.5 < a[2]
    assert mean_interval(np.full(5, 2.0)) == (2.0, 2.0, 2.0)


def test_aggregate_rates_and_separations():
    eps = [episode_metrics(straight_pass(y=(20.0, -20.0)), SC), episode_metrics(straight_pass(y=(20.0, -12.0)), SC)]
    s = aggregate(eps)
    assert s["success"]["rate"] == 0.5 and s["violation"]["rate"] == 0.5
    assert s["min_uav_obstacle"]["worst"] == pytest.approx(7.0)
    assert s["min_uav_obstacle"]["median"] == pytest.approx(11.0)
