"""The generalisation variants (``ewf_env.suite.VARIANTS``): a tier's own fields with one thing
changed, drawn from its seed stream, flown by the harness, refused by training."""

from __future__ import annotations

import json

import pytest

from ewf_env.suite import (
    VARIANTS,
    SuiteFieldSampler,
    is_solvable,
    suite_n_uavs,
    suite_scenario,
    suite_seeds,
    tier_base,
    tier_n_uavs,
)

SEEDS = suite_seeds("open", "test", 40)


def test_open_large_is_open_with_six_more_uavs():
    assert tier_n_uavs("open_large") == (11, 16) and tier_n_uavs("open") == (5, 10)
    same_obstacles = 0
    for seed in SEEDS:
        base, large = suite_scenario("open", seed), suite_scenario("open_large", seed)
        assert len(large["start_positions"]) == len(base["start_positions"]) + 6
        assert suite_n_uavs("open_large", seed) == len(large["start_positions"])
        assert large["goal"] == base["goal"] and large["k_neighbours"] == base["k_neighbours"] == 9
        assert large["name"] == f"open_large_{seed}" and is_solvable(large)
        same_obstacles += large["obstacles"] == base["obstacles"]
    # the wider V's start clearance moves an obstacle now and then, not the layout as a whole
    assert same_obstacles >= 0.9 * len(SEEDS)


def test_medium_short_sense_is_medium_sensed_from_half_as_far():
    for seed in suite_seeds("medium", "test", 10):
        base, short = suite_scenario("medium", seed), suite_scenario("medium_short_sense", seed)
        assert short["d_sense_obstacle"] == base["d_sense_obstacle"] / 2 == 25.0
        assert {k for k in base if base[k] != short[k]} == {"name", "description", "d_sense_obstacle"}
        assert "Variant medium_short_sense: d_sense_obstacle 25 (the base's 50)." in short["description"]


def test_a_variant_samples_from_its_own_counts_and_names_are_checked():
    sampler = SuiteFieldSampler("open_large", "test", n_uavs=14)
    assert len(sampler(3)["start_positions"]) == 14
    with pytest.raises(ValueError, match="draws 11..16 UAVs"):
        SuiteFieldSampler("open_large", "test", n_uavs=10)
    with pytest.raises(ValueError, match=r"variant \['open_large', 'medium_short_sense'\], got 'opn'"):
        tier_base("opn")
    assert {tier_base(v) for v in VARIANTS} == {"open", "medium"}


def test_the_harness_flies_a_variant_and_training_refuses_one(tmp_path, capsys):
    from baselines.evaluate import main as evaluate
    from ewf_env.training.config import TrainConfig

    out = tmp_path / "ms"
    argv = ["--policies", "ewf", "--suite", "medium_short_sense", "--episodes", "1", "--workers", "1"]
    assert evaluate([*argv, "--out", str(out), "--no-progress"]) == 0
    assert json.loads((out / "results.json").read_text())["suite"] == "medium_short_sense"
    with pytest.raises(SystemExit):
        evaluate([*argv[:3], "medium_short", "--out", str(tmp_path / "x")])
    assert "open, open_large, medium_short_sense, got 'medium_short'" in capsys.readouterr().err
    with pytest.raises(ValueError, match="--tier: 'open_large' is not one of"):
        TrainConfig(tier="open_large")
