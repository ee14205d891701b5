"""``train.py --tier open,medium,hard``: one model trained on several tiers (issue 23, part 3).
Each training field has a tier (``training.envs.slot_plan``), the tiers' batches fly side by side
(``ConcatVecEnv``), validation takes the tiers in turn, and every tier flies one observation."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from ewf_env.training.config import parse_args

pytestmark = pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None, reason="needs the train extra")
ROOT = Path(__file__).resolve().parent.parent
MIX = ["--tier", "open,medium,hard", "--observation-frame", "body", "--out", "/nonexistent"]


def test_each_field_flies_a_tier_that_draws_its_count_and_validation_takes_the_tiers_in_turn():
    from ewf_env.suite import tier_n_uavs
    from ewf_env.training.envs import env_overrides, observation_config, slot_plan, validation_fields

    cfg = parse_args([*MIX, "--n-uavs", "5,8,12,15", "--envs", "8", "--eval-episodes", "7"])
    plan = slot_plan(cfg)
    assert [n for _, n in plan] == [5, 8, 12, 15] * 2
    assert [t for t, _ in plan] == ["open", "open", "medium", "hard", "medium", "medium", "hard", "hard"]
    assert all(tier_n_uavs(t)[0] <= n <= tier_n_uavs(t)[1] for t, n in plan)
    fields = validation_fields(cfg)
    assert [t for t, _ in fields] == ["open", "medium", "hard"] * 2 + ["open"]
    assert all(s >= cfg.val_start for _, s in fields)
    assert env_overrides(cfg)["k_neighbours"] == 9 == observation_config(cfg)["k_neighbours"]  # open's, for all
    one = parse_args(["--tier", "open", "--n-uavs", "5,8", "--envs", "3", "--out", "/nonexistent"])
    assert slot_plan(one) == [("open", 5), ("open", 8), ("open", 5)] and "k_neighbours" not in env_overrides(one)
    assert str(parse_args(["--tier", "open,hard"]).out) == "runs/ppo_open+hard_s0"


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--tier", "open,open"], "--tier: 'open,open' is not one of"),
        (["--tier", "open,opn"], "--tier: 'open,opn' is not one of"),
        (["--tier", "open,hard", "--failed-fields", "results/x"], "--tier: a mix of tiers trains on the sb3"),
        (["--tier", "open,hard", "--backend", "rllib"], "--tier: a mix of tiers trains on the sb3"),
    ],
)
def test_bad_mixes_are_usage_errors(argv, message, capsys):
    with pytest.raises(SystemExit) as exit_:
        parse_args(argv)
    assert exit_.value.code == 2 and message in capsys.readouterr().err


def test_a_teacher_is_fitted_on_a_mix_and_its_model_flies_every_tier(tmp_path):
    spec = importlib.util.spec_from_file_location("train_script", ROOT / "train.py")
    train = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(train)
    out = tmp_path / "mix"
    argv = ["--tier", "open,hard", "--n-uavs", "8,13", "--envs", "3", "--action-repeat", "5", "--timesteps", "200",
            "--n-steps", "8", "--batch-size", "64", "--n-epochs", "1", "--eval-freq", "100", "--eval-episodes", "3",
            "--checkpoint-freq", "0", "--observation-frame", "body", "--residual-gate", "none", "--teacher", "cbf",
            "--teacher-decisions", "600", "--teacher-epochs", "2", "--max-cycles", "100", "--net-arch", "16,16",
            "--out", str(out), "--verbose", "0", "--no-progress-bar"]  # fmt: skip
    assert train.main(argv) == 0
    config = json.loads((out / "config.json").read_text())
    assert config["resolved"]["validation_tiers"] == ["open", "hard", "open"]
    assert config["observation"]["k_neighbours"] == 9 and config["resolved"]["num_envs"] == 8 + 13 + 8
    summary = json.loads((out / "summary.json").read_text())
    assert summary["teacher_samples"] >= 600 and 0.0 < summary["teacher_active_fraction"] < 1.0
    from baselines.learned import ResidualModelPolicy, model_env
    from ewf_env.suite import suite_scenario

    for tier in ("open", "medium", "hard"):  # medium was never trained on: the observation fits it too
        env = model_env(suite_scenario(tier, 95_100), out / "teacher")
        policy = ResidualModelPolicy(env, out / "teacher")
        obs, _ = env.reset(seed=0)
        assert policy.act(obs).keys() == obs.keys()
        env.close()
