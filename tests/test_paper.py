"""End to end: the paper's scenario through the PettingZoo env and the observation-only expert."""

from __future__ import annotations

import json

import numpy as np
import pytest

from ewf_env import parallel_env
from ewf_env.analysis import figures
from ewf_env.analysis.figures import figure_geometry, formation_edges, spanning_edges, structure_edges
from ewf_env.analysis.paper import PAPER_TABLE2, PAPER_TABLE3, is_paper_geometry, main, passing_sides, run_paper
from ewf_env.analysis.rollout import Trajectory, run_episode, zero_residual
from ewf_env.core.scenario import SCENARIO_DIR, load_scenario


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
    traj = Trajectory(
        dt=1.0,
        agents=["a", "b", "c"],
        obstacles=np.array([[50.0, 0.0, 5.0]]),
        goal=np.array([200.0, 0.0]),
        position=pos,
        heading=np.zeros((101, 3)),
        speed=np.ones((101, 3)),
        ewf=np.ones((101, 3)),
        speed_case=np.ones((101, 3)),
        formation_position=pos,
        alive=np.ones((101, 3), dtype=bool),
    )
    assert passing_sides(traj) == [["left", "right", None]]
    assert traj.obstacle_centre_distances().min(axis=0)[0] == pytest.approx([30.0, 30.0, 10.0])


def test_cli_writes_json_and_figures(tmp_path):
    assert main(["--out", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "paper.json").read_text())
    for key in (
        "table2",
        "table3",
        "min_uav_uav",
        "min_uav_obstacle",
        "time_to_goal",
        "final_formation_error",
        "sides",
    ):
        assert key in data
    for fig in (
        "fig7_trajectories",
        "fig8_elastic_structure",
        "fig9_speed_heading",
        "fig10_ewf",
        "fig11_formation_error",
    ):
        png = tmp_path / f"{fig}.png"
        assert png.stat().st_size > 10_000 and png.read_bytes()[:4] == b"\x89PNG"


def test_paper_run_compares_with_the_paper_under_the_documented_check_names(paper_run):
    _, s = paper_run
    assert "paper_comparison" not in s and s["paper_table2"] is not None
    assert list(s["checks"]) == [
        "uav_pairs_beyond_5m",
        "obstacles_beyond_50m_centre",
        "recovered_within_0.1m_before_goal",
        "goal_reached",
    ]


def _short(*argv: str) -> list[str]:
    return [*argv, "--no-figures", "--set", "max_cycles=30"]


def test_cli_takes_a_shipped_scenario_name(tmp_path, capsys):
    assert main(_short("easy_example", "--out", str(tmp_path))) == 0
    data = json.loads((tmp_path / "paper.json").read_text())
    sc = load_scenario("easy_example")
    assert data["scenario"] == "easy_example" and data["steps"] == 30
    assert len(data["agents"]) == sc.n_uavs and len(data["table3"]) == sc.n_obstacles
    assert data["paper_table2"] is None and data["table2_mean_abs_diff"] is None
    assert data["paper_comparison"].startswith("skipped")
    out = capsys.readouterr().out
    assert "paper comparison skipped" in out and "(paper)" not in out


def test_cli_takes_a_json_path_positionally_or_with_option(tmp_path):
    sc = json.loads((SCENARIO_DIR / "paper.json").read_text())
    sc["name"] = "paper_shifted"
    sc["obstacles"] = [[x + 10.0, y, r] for x, y, r in sc["obstacles"]]
    path = tmp_path / "shifted.json"
    path.write_text(json.dumps(sc))
    for name, argv in (("positional", [str(path)]), ("option", ["--scenario", str(path)])):
        out = tmp_path / name
        assert main(_short(*argv, "--out", str(out))) == 0
        data = json.loads((out / "paper.json").read_text())
        assert data["scenario"] == str(path) and data["paper_table2"] is None
    # a copy of the paper's file compares with the paper
    out = tmp_path / "copy"
    assert main(_short("--scenario", str(SCENARIO_DIR / "paper.json"), "--out", str(out))) == 0
    assert json.loads((out / "paper.json").read_text())["paper_table2"] is not None
    with pytest.raises(SystemExit):
        main(_short("paper", "--scenario", "easy_example", "--out", str(tmp_path / "two")))
    with pytest.raises(SystemExit):
        main(_short("no_such_scenario", "--out", str(tmp_path / "bad")))


def test_is_paper_geometry():
    assert is_paper_geometry(load_scenario("paper"))
    assert is_paper_geometry(load_scenario("paper", anchor="centroid", d_safe_obstacle=40.0))
    assert not is_paper_geometry(load_scenario("paper", goal=[800.0, 0.0]))
    assert not is_paper_geometry(load_scenario("easy_example"))


def test_set_reaches_the_figures(tmp_path, monkeypatch):
    drawn = {}
    fig7, fig9 = figures.fig7_trajectories, figures.fig9_speed_heading
    monkeypatch.setattr(figures, "fig7_trajectories", lambda *a: drawn.setdefault("fig7", fig7(*a)))
    monkeypatch.setattr(figures, "fig9_speed_heading", lambda *a: drawn.setdefault("fig9", fig9(*a)))
    assert (
        main(
            ["--out", str(tmp_path), "--set", "d_safe_obstacle=40", "d_sense_obstacle=90", "v_max=22", "max_cycles=30"]
        )
        == 0
    )
    (ax,) = drawn["fig7"].axes
    radii = sorted({round(c.radius, 6) for c in ax.patches})
    assert radii == [20.0, 60.0, 110.0]  # obstacle, 20 + 40 and 20 + 90 from the centre
    assert "safety range (60 m from centre)" in ax.get_legend_handles_labels()[1]
    speed_lines = {
        round(line.get_ydata()[0], 6) for line in drawn["fig9"].axes[0].lines if len(set(line.get_ydata())) == 1
    }
    assert {12.0, 22.0} <= speed_lines


def test_figure_geometry_reads_the_scenario(paper_run):
    traj, _ = paper_run
    sc = load_scenario("paper", d_safe_obstacle=35.0, d_sense_obstacle=70.0, v_min=10.0)
    g = figure_geometry(traj, sc)
    assert np.allclose(g.ranges, [[55.0, 90.0]] * 5)
    assert (g.v_min, g.v_max) == (10.0, 20.0) and g.edges == formation_edges(5)
    assert figure_geometry(traj, sc, d_safe_obstacle=1.0).ranges[0, 0] == 21.0  # keywords win
    g0 = figure_geometry(traj)  # no scenario: the ranges the trajectory recorded
    assert np.allclose(g0.ranges, [[50.0, 100.0]] * 5)
    odd = Trajectory(**{**traj.__dict__, "obstacles": np.array([[0.0, 0.0, 10.0], [50.0, 0.0, 20.0]])})
    labels = figures.range_labels(odd.obstacles, figure_geometry(odd, sc).ranges)
    assert labels == ("safety range (35 m from surface)", "sensing range (70 m from surface)")


def test_structure_edges_follow_the_formation_shape():
    assert structure_edges(load_scenario("paper")) == formation_edges(5) == [(0, 1), (1, 2), (3, 4), (4, 0)]
    line = load_scenario("paper", formation_shape="line_abreast")
    assert sorted(tuple(sorted(e)) for e in structure_edges(line)) == [(0, 1), (1, 2), (2, 3), (3, 4)]
    pts = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 1.0], [10.0, 2.0]])
    assert sorted(tuple(sorted(e)) for e in spanning_edges(pts)) == [(0, 1), (0, 2), (1, 3)]


def test_cli_checks_its_output_paths_before_flying(tmp_path, capsys, monkeypatch):
    from ewf_env.analysis import paper

    def never(*args, **kwargs):
        raise AssertionError("flew before checking the output paths")

    monkeypatch.setattr(paper, "run_scenario", never)
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    a_folder = tmp_path / "folder.mp4"
    a_folder.mkdir()
    never_out = tmp_path / "never"
    bad = [
        (["--out", str(a_file)], "--out", "is a file"),
        (["--out", str(a_file / "sub")], "--out", f"{a_file} is a file, so no folder can be made under it"),
        (["--out", str(a_file / "sub" / "deeper")], "--out", f"{a_file} is a file, so no folder"),
        (["--out", str(never_out), "--video", str(a_file / "v.mp4")], "--video", f"{a_file} is a file"),
        (["--out", str(never_out), "--video", str(a_file / "a" / "v.gif")], "--video", f"{a_file} is a file"),
        (["--out", str(never_out), "--video", str(a_folder)], "--video", "is a folder"),
    ]
    for argv, flag, message in bad:
        with pytest.raises(SystemExit) as exc:
            main(argv)
        assert exc.value.code == 2, argv
        err = capsys.readouterr().err
        assert f"error: {flag} " in err and message in err and "Traceback" not in err, argv
        assert not never_out.exists()
    assert a_file.read_text() == "x" and not any(a_folder.iterdir())
