"""The scenario suite (ewf_env.suite): reproducible from (tier, seed), disjoint splits, every field
loadable and solvable, coverage of UAV counts and shapes, the solvability rule on hand-built bad
cases, the shipped example and swarm files, the command line."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from ewf_env import load_scenario, parallel_env
from ewf_env.core.scenario import SCENARIO_DIR
from ewf_env.guidance.formation import FORMATION_SHAPES
from ewf_env.suite import (
    SPLITS,
    SUITE_TIERS,
    TIERS,
    fly_expert,
    formation_width,
    is_solvable,
    min_gap,
    solvability_violations,
    suite_scenario,
    suite_seeds,
    surface_gaps,
    swarm_scenario,
)
from ewf_env.suite.cli import main

SEEDS = range(30)


@pytest.fixture(scope="module")
def generated() -> dict[str, list[dict]]:
    return {t: [suite_scenario(t, s) for s in SEEDS] for t in TIERS}


def test_same_tier_and_seed_give_the_same_dict():
    for tier in TIERS:
        a, b = suite_scenario(tier, 12345), suite_scenario(tier, 12345)
        assert a == b
        assert json.dumps(a) == json.dumps(b)


def test_different_seeds_and_tiers_give_different_fields():
    for tier in TIERS:
        fields = {json.dumps(suite_scenario(tier, s)["obstacles"]) for s in range(10)}
        assert len(fields) == 10
    assert suite_scenario("easy", 7)["obstacles"] != suite_scenario("medium", 7)["obstacles"]


def test_splits_are_disjoint_and_seeds_come_from_them():
    train, test = set(SPLITS["train"]), set(SPLITS["test"])
    assert train and test and not train & test
    for tier in TIERS:
        seeds = suite_seeds(tier, "test", 100)
        assert seeds == list(range(SPLITS["test"].start, SPLITS["test"].start + 100))
        assert suite_seeds(tier, "train", 5, offset=10) == [10, 11, 12, 13, 14]
        assert set(suite_seeds(tier, "train", 50)).isdisjoint(suite_seeds(tier, "test", 50))
    with pytest.raises(ValueError, match="split"):
        suite_seeds("easy", "val", 1)
    with pytest.raises(ValueError, match="tier"):
        suite_seeds("extreme", "test", 1)
    with pytest.raises(ValueError, match="has 1000 seeds"):
        suite_seeds("easy", "test", 1001)
    with pytest.raises(ValueError, match="tier"):
        suite_scenario("extreme", 0)
    with pytest.raises(ValueError, match="seed"):
        suite_scenario("easy", -1)


def test_every_generated_field_loads_and_is_solvable(generated):
    for tier, scenarios in generated.items():
        if tier == "open":  # its own rules: test_open_tier_follows_the_papers_regime
            assert all(is_solvable(sc) for sc in scenarios)
            continue
        spec = SUITE_TIERS[tier]
        for sc in scenarios:
            s = load_scenario(sc)
            assert is_solvable(sc), (sc["name"], solvability_violations(sc))
            assert spec["n_uavs"][0] <= s.n_uavs <= spec["n_uavs"][1]
            assert s.formation_shape in spec["shapes"]
            assert spec["spacing"][0] <= s.formation_spacing <= spec["spacing"][1]
            assert s.formation_spacing >= 10.0
            assert (s.d_safe_uav, s.d_sense_uav, s.goal_radius) == (5.0, 12.0, 10.0)
            r = s.obstacles[:, 2]
            assert np.all((r >= spec["radius"][0]) & (r <= spec["radius"][1]))
            assert 0 < s.n_obstacles <= spec["max_obstacles"] + 2 * spec["gates"][1]
            centre = s.start_positions.mean(axis=0)
            to_goal = s.goal - centre
            assert np.allclose(s.start_headings, math.atan2(to_goal[1], to_goal[0]), atol=1e-5)
            length = float(np.hypot(*to_goal))
            assert spec["path_length"][0] - 0.01 <= length <= spec["path_length"][1] + 0.01
            assert abs(s.max_cycles - 1.5 * length / s.v_ref / s.dt) <= 2.0  # 1.5 x the time at V_ref


def test_uav_counts_shapes_and_directions_cover_the_suite(generated):
    generated = {t: v for t, v in generated.items() if t in SUITE_TIERS}
    counts = set().union(*(range(t["n_uavs"][0], t["n_uavs"][1] + 1) for t in SUITE_TIERS.values()))
    assert counts == set(range(3, 21))
    assert set().union(*(t["shapes"] for t in SUITE_TIERS.values())) == set(FORMATION_SHAPES)
    drawn = {sc["formation_shape"] for scs in generated.values() for sc in scs}
    assert drawn == set(FORMATION_SHAPES)
    headings = [sc["start_headings"] for scs in generated.values() for sc in scs]
    assert min(headings) < -2.0 and max(headings) > 2.0  # the goal direction varies


def test_hard_has_gaps_narrower_than_the_formation_but_not_the_rule(generated):
    for sc in generated["hard"]:
        _, w_f = formation_width(sc)
        gaps = surface_gaps(sc["obstacles"])
        assert gaps.min() < w_f, sc["name"]
        assert gaps.min() >= min_gap(sc["d_safe_obstacle"], sc["uav_radius"]) - 1e-9
    # tiers are graded in what they throw at the formation
    mean_count = {t: np.mean([len(sc["obstacles"]) for sc in scs]) for t, scs in generated.items()}
    assert mean_count["easy"] < mean_count["medium"] < mean_count["hard"]


def _two_uavs(**kw) -> dict:
    sc = {
        "start_positions": [[0.0, 6.0], [0.0, -6.0]],
        "start_headings": 0.0,
        "formation_shape": "line_abreast",
        "formation_spacing": 12.0,
        "goal": [600.0, 0.0],
        "d_safe_obstacle": 15.0,
        "d_sense_obstacle": 40.0,
        "obstacles": [[200.0, 0.0, 10.0], [300.0, 60.0, 10.0]],
    }
    sc.update(kw)
    return sc


def test_is_solvable_accepts_a_clean_case_and_rejects_bad_ones():
    assert is_solvable(_two_uavs())
    assert is_solvable(_two_uavs(obstacles=[]))
    # the narrowest allowed gap passes, a hair less does not
    g = min_gap(15.0, 1.0)
    assert is_solvable(_two_uavs(obstacles=[[200.0, 0.0, 10.0], [200.0, 20.0 + g, 10.0]]))
    bad = {
        "overlapping obstacles": [[200.0, 0.0, 10.0], [205.0, 5.0, 10.0]],
        "gap below the rule": [[200.0, 0.0, 10.0], [200.0, 20.0 + g - 0.5, 10.0]],
        "obstacle on a start position": [[0.0, 6.0, 5.0]],
        "obstacle sensed at the start": [[45.0, 6.0, 10.0]],
        "obstacle on a destination slot": [[600.0, 6.0, 5.0]],
        "obstacle behind the start": [[-100.0, 0.0, 10.0]],
        "obstacle beyond the goal": [[700.0, 0.0, 10.0]],
    }
    for what, obstacles in bad.items():
        assert not is_solvable(_two_uavs(obstacles=obstacles)), what
        assert solvability_violations(_two_uavs(obstacles=obstacles)), what
    assert not is_solvable(_two_uavs(start_positions=[[0.0, 2.0], [0.0, -2.0]], obstacles=[]))


def test_slots_follow_the_goal_direction():
    # goal straight up: the line abreast's slots at the goal lie across +y, an obstacle there is caught
    sc = _two_uavs(
        start_positions=[[-6.0, 0.0], [6.0, 0.0]], start_headings=math.pi / 2, goal=[0.0, 600.0], obstacles=[]
    )
    assert is_solvable(sc)
    assert not is_solvable({**sc, "obstacles": [[-6.0, 630.0, 5.0]]})
    assert is_solvable({**sc, "obstacles": [[100.0, 300.0, 5.0]]})


def test_shipped_examples_are_the_first_test_seed_and_run():
    for tier in TIERS:
        shipped = json.loads((SCENARIO_DIR / f"{tier}_example.json").read_text())
        fresh = suite_scenario(tier, SPLITS["test"][0])
        for key in ("name", "description"):
            shipped.pop(key), fresh.pop(key)
        assert shipped == fresh, f"{tier}_example.json differs from suite_scenario: rerun --write-assets"
        env = parallel_env(f"{tier}_example")
        obs, _ = env.reset(seed=0)
        assert len(obs) == env.n
        env.close()


def test_expert_flies_the_easy_example_to_the_goal():
    r = fly_expert("easy_example")
    assert r["goal"] and r["contacts"] == 0 and r["steps"] < r["max_cycles"]


def test_swarm50_loads_and_steps():
    shipped = json.loads((SCENARIO_DIR / "swarm50.json").read_text())
    assert shipped == swarm_scenario()
    assert is_solvable("swarm50")
    env = parallel_env("swarm50")
    sc = env.scenario
    assert env.n == 50 and sc.formation_shape == "box" and sc.neighbours == 6 and 0 < sc.n_obstacles <= 20
    obs, _ = env.reset(seed=0)
    zero = {a: np.zeros(2, np.float32) for a in env.agents}
    for _ in range(20):
        obs, rew, term, trunc, _ = env.step(zero)
    assert len(env.agents) == 50 and all(np.all(np.isfinite(o)) for o in obs.values())
    env.close()


def test_command_line_writes_a_scenario(tmp_path, capsys):
    out = tmp_path / "hard3.json"
    assert main(["--tier", "hard", "--seed", "3", "--out", str(out)]) == 0
    line = capsys.readouterr().out.strip()
    assert "\n" not in line and line.startswith("hard_3:") and "UAVs" in line
    assert json.loads(out.read_text()) == suite_scenario("hard", 3)
    assert load_scenario(out).n_uavs == len(suite_scenario("hard", 3)["start_positions"])


def test_open_tier_follows_the_papers_regime(generated):
    from ewf_env.guidance.formation import rotate
    from ewf_env.suite import OPEN_TIER

    paper = load_scenario("paper")
    paper_local = paper.start_positions - paper.start_positions.mean(axis=0)
    counts = set()
    for sc in generated["open"]:
        s = load_scenario(sc)
        counts.add(s.n_uavs)
        assert 5 <= s.n_uavs <= 10 and s.formation_shape == "v" and s.formation_spacing == 12.0
        assert math.isclose(s.v_half_angle, math.pi / 6)
        assert (s.d_safe_obstacle, s.d_sense_obstacle, s.d_safe_uav, s.d_sense_uav) == (30.0, 80.0, 5.0, 12.0)
        assert np.all(s.start_speeds == 16.0)
        centre = s.start_positions.mean(axis=0)
        to_goal = s.goal - centre
        assert abs(np.hypot(*to_goal) - 1200.0) < 0.02
        assert np.allclose(s.start_headings, math.atan2(to_goal[1], to_goal[0]), atol=1e-5)
        # into the path frame: start centre at the origin, goal along +x
        angle = math.atan2(to_goal[1], to_goal[0])
        local = rotate(s.obstacles[:, :2] - centre, -angle)
        starts = rotate(s.start_positions - centre, -angle)
        if s.n_uavs == 5:  # Table 1's V and numbering
            assert np.allclose(starts, paper_local, atol=0.02)
        assert 3 <= s.n_obstacles <= 8 and np.all(s.obstacles[:, 2] == 20.0)
        assert np.all((local[:, 0] >= 150 - 0.01) & (local[:, 0] <= 850 + 0.01))
        assert np.all(np.abs(local[:, 1]) <= 100 + 0.01)
        d = np.hypot(*(s.obstacles[:, None, :2] - s.obstacles[None, :, :2]).transpose(2, 0, 1))
        assert d[np.triu_indices(len(d), 1)].min(initial=np.inf) >= OPEN_TIER["min_separation"] - 0.01
        start_d = np.hypot(*(s.start_positions[:, None, :] - s.obstacles[None, :, :2]).transpose(2, 0, 1))
        assert start_d.min() >= 120 - 0.01
        assert np.hypot(*(s.obstacles[:, :2] - s.goal).T).min() >= 150 - 0.01
        assert s.neighbours == 9  # one observation size for every count (masked padding)
    assert counts == set(range(5, 11))


@pytest.mark.parametrize(
    ("argv", "flag"),
    [
        (["--fly", "--episodes", "0"], "--episodes"),
        (["--fly", "--episodes", "-2"], "--episodes"),
        (["--fly", "--episodes", "1001"], "--episodes"),
        (["--fly", "--workers", "0"], "--workers"),
        (["--fly", "--offset", "-1"], "--offset"),
        (["--fly", "--offset", "995", "--episodes", "10"], "--offset"),
        (["--fly", "--split", "train", "--offset", "99999", "--episodes", "2"], "--offset"),
        (["--seed", "-1"], "--seed"),
        (["--write-assets", "--workers", "0"], "--workers"),
    ],
)
def test_command_line_checks_its_arguments_before_anything(tmp_path, capsys, monkeypatch, argv, flag):
    from ewf_env.suite import cli

    def never(*args, **kwargs):
        raise AssertionError("flew or wrote before checking the arguments")

    monkeypatch.setattr(cli, "_fly_one", never)
    monkeypatch.setattr(cli, "_write_assets", never)
    out = tmp_path / "never" / "field.json"
    with pytest.raises(SystemExit) as exc:
        main([*argv, "--out", str(out)])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"error: {flag} must be" in err and "Traceback" not in err
    assert not out.parent.exists()


def test_command_line_help_names_every_tiers_example(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = "".join(capsys.readouterr().out.split())  # argparse wraps the help text anywhere
    assert "{" + ",".join(TIERS) + "}_example.json" in text and "open" in TIERS and "swarm50.json" in text
