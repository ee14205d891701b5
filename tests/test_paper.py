"""End to end: the paper's scenario through the PettingZoo env and the observation-only expert."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ewf_env.analysis.paper import PAPER_TABLE2, PAPER_TABLE3, main, passing_sides, run_paper
from ewf_env.analysis.rollout import Trajectory, run_episode, zero_residual
from ewf_env import parallel_env


@pytest.fixture(scope="module")
def paper_run():
    return run_paper()


def test_required_outcome(paper_run):
    _, s = paper_run
    assert s["min_uav_uav"] > 5.0  # every UAV pair beyond the 5 m safety range
    assert s["min_uav_obstacle"] > 50.0  # every UAV beyond 50 m of every obstacle centre
    assert s["recovered_before_goal"] and s["time_to_goal"] is not None
    assert max(s["final_formation_error"]) < 0.1
    assert not s["collisions"]


def test_tables_are_close_to_the_paper(paper_run):
    # Bounds, not values: the measured differences are in docs/paper_readings.md (about 0.5 m and
    # 4.4 m); a change of the law that moves them this far is worth a look.
    _, s = paper_run
    assert s["table2_mean_abs_diff"] < 1.5
    assert s["table3_mean_abs_diff"] < 6.0
    t2, t3 = np.array(s["table2"], dtype=float), np.array(s["table3"], dtype=float)
    assert t2.shape == PAPER_TABLE2.shape and t3.shape == PAPER_TABLE3.shape
    assert np.allclose(t2, t2.T, equal_nan=True)


def test_observation_expert_flies_the_built_in_expert(paper_run):
    traj, _ = paper_run
    env = parallel_env("paper")
    zero = run_episode(env, zero_residual, seed=0)
    env.close()
    assert zero.goal_step == traj.goal_step
    # float32 observations round the expert's inputs; the two flights stay within centimetres
    assert np.abs(zero.position - traj.position).max() < 0.05


def test_sides_are_reported_for_every_obstacle_and_uav(paper_run):
    _, s = paper_run
    assert len(s["sides"]) == 5 and all(len(row) == 5 for row in s["sides"])
    assert all(side in ("left", "right") for row in s["sides"] for side in row)


def test_passing_sides_on_a_hand_built_trajectory():
    # three UAVs fly +x past an obstacle at (50, 0): one above it, one below, one stops short
    t = np.linspace(0.0, 100.0, 101)
    pos = np.zeros((101, 3, 2))
    pos[:, 0] = np.stack([t, np.full_like(t, 30.0)], axis=1)
    pos[:, 1] = np.stack([t, np.full_like(t, -30.0)], axis=1)
    pos[:, 2] = np.stack([np.minimum(t, 40.0), np.zeros_like(t)], axis=1)
    traj = Trajectory(dt=1.0, agents=["a", "b", "c"], obstacles=np.array([[50.0, 0.0, 5.0]]),
                      goal=np.array([200.0, 0.0]), position=pos, heading=np.zeros((101, 3)),
                      speed=np.ones((101, 3)), ewf=np.ones((101, 3)), speed_case=np.ones((101, 3)),
                      formation_position=pos, alive=np.ones((101, 3), dtype=bool))
    assert passing_sides(traj) == [["left", "right", None]]
    assert traj.obstacle_centre_distances().min(axis=0)[0] == pytest.approx([30.0, 30.0, 10.0])


def test_cli_writes_json_and_figures(tmp_path):
    assert main(["--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "paper.json").read_text())
    for key in ("table2", "table3", "min_uav_uav", "min_uav_obstacle", "time_to_goal",
                "final_formation_error", "sides"):
        assert key in data
    for fig in ("fig7_trajectories", "fig8_elastic_structure", "fig9_speed_heading", "fig10_ewf",
                "fig11_formation_error"):
        png = tmp_path / f"{fig}.png"
        assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"
