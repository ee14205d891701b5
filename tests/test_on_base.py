"""Residual RL on a frozen base (``train.py --base RUN --base-scale S``, ``training.on_base``): the
env flies the base's residual plus at most S of the learner's, in training and in the harness."""

from __future__ import annotations

import importlib.util
import json

import numpy as np
import pytest

pytestmark = pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None, reason="needs the train extra")

SMALL = ["--tier", "easy", "--n-uavs", "3", "--max-cycles", "60", "--envs", "2", "--timesteps", "300",
         "--n-steps", "32", "--batch-size", "64", "--n-epochs", "1", "--eval-freq", "0", "--checkpoint-freq", "0",
         "--net-arch", "16,16", "--verbose", "0", "--no-progress-bar"]  # fmt: skip


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    from ewf_env.training.cli import main

    root = tmp_path_factory.mktemp("on_base")
    base, on = root / "base_run", root / "on"
    assert main([*SMALL, "--log-std-init", "0", "--seed", "1", "--out", str(base)]) == 0
    assert main([*SMALL, "--base", str(base), "--base-scale", "0.3", "--log-std-init", "0", "--out", str(on)]) == 0
    # a learner far from zero (300 steps barely move SB3's small action head): its part must show
    from safetensors.torch import load_file, save_file

    weights = load_file(str(on / "model.safetensors"))
    weights["policy/action_net.weight"] = weights["policy/action_net.weight"] * 300.0
    save_file(weights, str(on / "model.safetensors"))
    return base, on


def _fields_obs(cfg_out, n=40):
    """Raw observations of a few steps of an easy field, and its env (residual mode)."""
    from baselines.learned import model_env
    from ewf_env.suite import suite_scenario

    env = model_env(suite_scenario("easy", 3), cfg_out)
    obs, _ = env.reset(seed=0)
    rows = []
    for _ in range(n):
        rows.append(np.stack([obs[a] for a in env.agents]))
        obs, *_ = env.step({a: np.array([0.3, -0.2], dtype=np.float32) for a in env.agents})
    return env, np.concatenate(rows)


def test_the_harness_flies_the_base_plus_at_most_the_scale(runs):
    from baselines.learned import ResidualModelPolicy
    from ewf_env.training import on_base, policy_file
    from ewf_env.training.stats import read_stats

    base, on = runs
    assert sorted(p.name for p in (on / "base").iterdir()) == sorted(on_base.BASE_FILES)
    cfg = json.loads((on / "config.json").read_text())
    assert cfg["base"] == str(base) and cfg["base_scale"] == 0.3
    env, obs = _fields_obs(on)
    flown = ResidualModelPolicy(env, on).act_batch(obs)
    from_base = ResidualModelPolicy(env, base).act_batch(obs)
    own = policy_file.Actor(policy_file.PolicyFile(on / "model.json"))(
        read_stats(on / "vecnormalize.json").normalize_obs(obs)
    )
    np.testing.assert_array_equal(flown, on_base.compose(from_base, own, 0.3))
    assert np.all(np.abs(flown - from_base) <= 0.3 + 1e-6)
    assert np.abs(flown - from_base).max() > 0.2  # the learner's part is there
    best = ResidualModelPolicy(env, on / "model.json")
    np.testing.assert_array_equal(best.act_batch(obs), flown)
    env.close()


def test_the_threat_gate_leaves_the_base_alone_where_no_threat_is_sensed(runs, tmp_path):
    import shutil

    from baselines.learned import ResidualModelPolicy
    from ewf_env.core.observation import make_layout
    from ewf_env.core.scenario import Scenario
    from ewf_env.training import on_base

    base, on = runs
    gated = tmp_path / "gated"
    shutil.copytree(on, gated)
    cfg = json.loads((gated / "config.json").read_text())
    (gated / "config.json").write_text(json.dumps({**cfg, "base_gate": "threat"}))
    env, obs = _fields_obs(on)
    free_policy = ResidualModelPolicy(env, on)
    e_column = free_policy.layout.slices["expert"].start + 3
    assert e_column == obs.shape[1] - 1 and on_base.E_UAV_COLUMN == -1  # the layout ends with E_uav
    for frame in ("inertial", "body"):
        layout = make_layout(Scenario(observation_frame=frame))
        assert layout.slices["expert"].stop == layout.size  # E_uav last in either frame
    obs[:, e_column] = np.clip(np.linspace(-0.2, 1.2, len(obs)), 0, 1)  # open air (1) to inside (0)
    e_uav = obs[:, e_column]
    flown = ResidualModelPolicy(env, gated).act_batch(obs)
    from_base = ResidualModelPolicy(env, base).act_batch(obs)
    free = free_policy.act_batch(obs)
    np.testing.assert_array_equal(flown[e_uav == 1], from_base[e_uav == 1])
    np.testing.assert_allclose(flown - from_base, (1 - e_uav)[:, None] * (free - from_base), atol=1e-6)
    env.close()


def test_training_flies_the_same_composition(runs):
    from ewf_env.core.scenario import RESIDUAL_GATES
    from ewf_env.training import on_base
    from ewf_env.training.config import parse_args
    from ewf_env.training.envs import make_train_venv

    base, on = runs
    venv = make_train_venv(parse_args([*SMALL, "--base", str(base), "--out", str(on)]))
    sent = []
    step_async = venv.step_async
    venv.step_async = lambda a: (sent.append(a.copy()), step_async(a))[1]
    frozen = on_base.FrozenActor(on / "base")
    rng = np.random.default_rng(0)
    for gate in RESIDUAL_GATES:
        wrapped = on_base.OnBase(venv, on / "base", 0.3, gate)
        obs = wrapped.reset()
        for _ in range(12):
            a = rng.uniform(-1.5, 1.5, (wrapped.num_envs, 2)).astype(np.float32)
            wrapped.step_async(a)
            np.testing.assert_array_equal(sent[-1], on_base.compose(frozen(obs), a, 0.3, obs, gate))
            obs, *_ = wrapped.step_wait()
    venv.close()


def _rc(argv) -> int:
    from ewf_env.training.cli import main

    try:
        return main(argv)
    except SystemExit as exc:  # argparse's usage errors
        return int(exc.code)


def test_bad_bases_are_usage_errors(runs, tmp_path, capsys):
    base, on = runs
    for extra, words in (
        (["--base", str(tmp_path / "none")], "not a trained model's folder"),
        (["--base", str(on)], "trained on a base itself"),
        (["--base", str(base), "--observation-frame", "body"], "trained on observations"),
        (["--base", str(base), "--base-scale", "0"], "--base-scale must be in (0, 1]"),
        (["--base", str(base), "--teacher", "cbf"], "leave out --teacher"),
        (["--base-gate", "threat"], "give --base too"),
        (["--base", str(base), "--base-gate", "far"], "--base-gate"),
    ):
        assert _rc([*SMALL, *extra, "--out", str(tmp_path / "x")]) == 2, extra
        assert words in capsys.readouterr().err, extra


def test_a_shielded_base_is_trained_behind_its_shield_as_the_harness_flies_each_field(runs, tmp_path):
    """Two parts of a mix (a ConcatVecEnv, as --tier open,medium builds) whose UAV ranges differ,
    close enough for the barriers to bind: each field's training actions are the harness's own
    (``ResidualModelPolicy.finish`` on that field's env), bit for bit."""
    from baselines.learned import ResidualModelPolicy, model_env
    from baselines.shield import write_shielded
    from ewf_env.core.shield import BarrierShield
    from ewf_env.core.wrappers import FormationEnvFactory
    from ewf_env.suite import SuiteFieldSampler
    from ewf_env.training import on_base
    from ewf_env.training.batch_vec_env import BatchAgentVecEnv, ConcatVecEnv
    from ewf_env.training.config import parse_args
    from ewf_env.training.envs import env_overrides

    base, _ = runs
    shielded = write_shielded(base, tmp_path / "shielded")
    on = tmp_path / "on"
    assert _rc([*SMALL, "--base", str(shielded), "--base-scale", "0.3", "--out", str(on)]) == 0
    assert json.loads((on / "config.json").read_text())["flight"] == {"shield": "cbf_gate", "action_repeat": 1}

    factory = FormationEnvFactory(**env_overrides(parse_args([*SMALL, "--out", str(on)])))
    sampler = SuiteFieldSampler("easy", "train", n_uavs=3)

    def close(spacing: float, **extra):  # three UAVs abreast just outside the UAV barrier: it binds
        start = [[0.0, 0.0], [0.0, spacing], [0.0, 2 * spacing]]
        return [
            lambda seed: {
                **sampler(seed),
                "start_positions": start,
                "start_headings": 0.0,
                "goal": [700.0, 0.0],
                **extra,
            }
        ]

    parts = [BatchAgentVecEnv(factory, close(7.5)), BatchAgentVecEnv(factory, close(6.5, d_safe_uav=4.0))]
    venv = ConcatVecEnv(parts)
    sent = []
    step_async = venv.step_async
    venv.step_async = lambda a: (sent.append(a.copy()), step_async(a))[1]
    wrapped = on_base.OnBase(venv, on / "base", 0.3, "none", "cbf_gate")
    frozen, rng = on_base.FrozenActor(on / "base"), np.random.default_rng(1)
    bound, other_part_differs = [0, 0], 0
    venv.seed(0)
    obs = wrapped.reset()
    for _ in range(40):
        a = rng.uniform(-1.0, 1.0, (wrapped.num_envs, 2)).astype(np.float32)
        wrapped.step_async(a)
        composed = on_base.compose(frozen(obs), a, 0.3)
        for k, (part, start) in enumerate(zip(parts, venv.bounds)):
            rows = slice(start, start + part.num_envs)
            env = model_env(part.core.scenarios[0], on)
            flown = ResidualModelPolicy(env, on)
            np.testing.assert_array_equal(sent[-1][rows], flown.finish(obs[rows], composed[rows]))
            bound[k] += int(np.any(sent[-1][rows] != composed[rows]))
            env.close()
        first = BarrierShield("cbf_gate", parts[0].core.sc)(parts[0].core.layout, obs[3:], composed[3:])
        other_part_differs += int(np.any(first != sent[-1][3:]))  # part 0's shield on part 1 would show
        obs, *_ = wrapped.step_wait()
    assert min(bound) > 0 and other_part_differs > 0, (bound, other_part_differs)
    venv.close()


def test_a_shielded_base_is_refused_where_it_cannot_fly_as_the_harness_flies_it(runs, tmp_path, capsys):
    from baselines.shield import write_shielded

    base, _ = runs
    shielded = write_shielded(base, tmp_path / "shielded")
    held = write_shielded(base, tmp_path / "held", action_repeat=None)  # flown at its trained rate
    cfg = json.loads((held / "config.json").read_text())
    (held / "config.json").write_text(json.dumps({**cfg, "action_repeat": 5}))
    for extra, words in (
        (["--base", str(shielded), "--action-repeat", "5"], "give --action-repeat 1"),
        (["--base", str(held)], "flown with action_repeat 5"),
        (["--base", str(shielded), "--stepping", "loop"], "train with --stepping batch --subproc 1"),
        (["--base", str(shielded), "--subproc", "2"], "train with --stepping batch --subproc 1"),
    ):
        assert _rc([*SMALL, *extra, "--out", str(tmp_path / "x")]) == 2, extra
        assert words in capsys.readouterr().err, extra

    on = tmp_path / "on"  # a run whose config.json says no flight (trained before shields were)
    assert _rc([*SMALL, "--base", str(shielded), "--base-scale", "0.3", "--out", str(on)]) == 0
    cfg = json.loads((on / "config.json").read_text())
    (on / "config.json").write_text(json.dumps({k: v for k, v in cfg.items() if k != "flight"}))
    assert _rc(["--resume", str(on), "--timesteps", "600"]) == 2
    assert "was trained with flight {}" in capsys.readouterr().err


def test_a_checkpoint_of_a_shielded_run_is_refused_without_its_config(runs, tmp_path):
    import shutil

    from baselines.learned import ResidualModelPolicy, model_env
    from baselines.shield import write_shielded
    from ewf_env.suite import suite_scenario

    base, _ = runs
    on = tmp_path / "on"
    assert _rc([*SMALL, "--base", str(write_shielded(base, tmp_path / "s")), "--out", str(on)]) == 0
    (on / "checkpoints").mkdir(exist_ok=True)
    for name in ("model.json", "model.safetensors"):
        shutil.copyfile(on / name, on / "checkpoints" / name)
    with pytest.raises(ValueError, match="behind a shield"):
        ResidualModelPolicy(model_env(suite_scenario("easy", 3), on), on / "checkpoints" / "model.json")
