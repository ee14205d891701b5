"""The barrier shield behind a learned residual (baselines.shield) and the body-frame surroundings
it reads (core.observation.BodyObservationLayout.surroundings)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from baselines.learned import ResidualModelPolicy, model_env
from baselines.shield import main, write_shielded
from ewf_env.core.shield import BarrierShield, flight_options
from ewf_env.guidance.barrier import barrier_command, named_barrier
from ewf_env.guidance.dynamics import wrap_angle
from ewf_env.suite import suite_scenario

pytest.importorskip("torch")
pytest.importorskip("safetensors")

ROOT = Path(__file__).resolve().parents[1]
RECOMMENDED = ROOT / "assets" / "models" / "recommended"


def _flight(env, policy, steps: int, every: int):
    """(obs (N, size), inertial perception, expert) at every ``every``-th step of a flight."""
    obs, _ = env.reset(seed=95_101)
    for t in range(steps):
        if not obs:
            return
        if t % every == 0:
            yield np.stack([obs[a] for a in env.agents]), env.core.perception, env.core.expert
        obs, *_ = env.step(policy.act(obs))


def test_body_surroundings_give_the_barriers_of_the_inertial_perception():
    """Rotation changes no barrier: the body-frame observation's surroundings filter a command as
    the env's own inertial perception does, up to float32 rounding."""
    env = model_env(suite_scenario("hard", 95_101), RECOMMENDED)
    policy = ResidualModelPolicy(env, RECOMMENDED)
    bp = named_barrier("cbf_gate", env.scenario)
    checked = bound = 0
    for obs, p, ex in _flight(env, policy, 1_200, 20):
        alive = [env.possible_agents.index(a) for a in env.agents]
        around, heading, speed = env.layout.surroundings(obs)
        assert np.allclose(wrap_angle(heading - (ex.heading - p.heading)[alive]), 0.0, atol=1e-5)
        assert np.allclose(speed, ex.speed[alive], atol=1e-4)
        h_in, v_in = barrier_command(p, ex.heading, ex.speed, bp)
        h_body, v_body = barrier_command(around, heading, speed, bp)
        assert np.allclose(wrap_angle((h_in - p.heading)[alive] - h_body), 0.0, atol=1e-4)
        assert np.allclose(v_in[alive], v_body, atol=1e-3)
        checked += 1
        bound += int(np.any(np.abs(wrap_angle(h_in - ex.heading)) > 1e-3))
    env.close()
    assert checked >= 20 and bound >= 3  # some of the compared commands were turned by a barrier


@pytest.mark.parametrize("model", ["recommended", "ppo_hard_safe_rep5"])  # body frame; inertial
def test_a_shielded_model_flies_the_barrier_filter_of_its_own_command(tmp_path, model):
    source = ROOT / "assets" / "models" / model
    plain = write_shielded(source, tmp_path / "plain", shield=None, action_repeat=None)  # as trained
    shielded = write_shielded(source, tmp_path / "shielded")
    cfg = json.loads((shielded / "config.json").read_text())
    assert cfg["flight"] == {"shield": "cbf_gate", "action_repeat": 1} and cfg["action_repeat"] == 5
    assert json.loads((plain / "config.json").read_text())["flight"] == {}
    env = model_env(suite_scenario("hard", 95_101), shielded)
    plain, policy = ResidualModelPolicy(env, plain), ResidualModelPolicy(env, shielded)
    assert plain.shield is None and plain.action_repeat == 5
    assert repr(policy.shield) == "BarrierShield('cbf_gate')" and policy.action_repeat == 1
    sc, bp = env.scenario, named_barrier("cbf_gate", env.scenario)
    moved = 0
    for obs, p, ex in _flight(env, policy, 1_200, 10):
        if len(env.agents) < env.n:  # compare rows while every UAV flies
            continue
        a = plain.act_batch(obs).astype(float)
        # the shield's residual, from the env's inertial perception instead of the observations
        h, v = barrier_command(
            p,
            ex.heading + sc.residual_heading_scale * a[:, 0],
            np.clip(ex.speed + sc.residual_speed_scale * a[:, 1], sc.v_min, sc.v_max),
            bp,
        )
        turn, change = wrap_angle(h - ex.heading), v - ex.speed
        want = np.clip(np.stack([turn / sc.residual_heading_scale, change / sc.residual_speed_scale], 1), -1, 1)
        got = policy.act_batch(obs)
        assert np.allclose(got, want, atol=2e-4)
        moved += int(np.abs(got - a).max() > 1e-3)
    env.close()
    assert moved >= 3  # the shield changed some of the model's decisions


@pytest.mark.parametrize(
    ("flight", "words"),
    [
        ([1], "'flight' must be a JSON object"),
        ({"shields": "cbf"}, r"unknown flight option\(s\) \['shields'\]"),
        ({"shield": "orca"}, "flight.shield must be one of cbf, cbf_tight, cbf_gate or null, got 'orca'"),
        ({"action_repeat": 0}, r"flight.action_repeat must be an integer in \[1, 1000000\], got 0"),
        ({"action_repeat": 2.5}, "flight.action_repeat must be an integer"),
        ({"action_repeat": True}, "flight.action_repeat must be an integer"),
    ],
)
def test_bad_flight_options_are_refused_naming_the_file_and_field(tmp_path, flight, words):
    with pytest.raises(ValueError, match=f"cfg.json: {words}"):
        flight_options({"flight": flight}, "cfg.json")
    folder = write_shielded(RECOMMENDED, tmp_path / "m")
    cfg = json.loads((folder / "config.json").read_text())
    (folder / "config.json").write_text(json.dumps({**cfg, "flight": flight}))
    env = model_env("paper", folder)
    with pytest.raises(ValueError, match=words):
        ResidualModelPolicy(env, folder)
    env.close()


def test_a_shield_refuses_a_gated_env_and_the_writer_refuses_to_overwrite(tmp_path, capsys):
    gated = model_env("paper", RECOMMENDED, residual_gate="threat").scenario
    with pytest.raises(ValueError, match="needs residual_gate='none'"):
        BarrierShield("cbf_gate", gated)
    out = write_shielded(RECOMMENDED, tmp_path / "m", shield="cbf", action_repeat=None)
    assert json.loads((out / "config.json").read_text())["flight"] == {"shield": "cbf"}
    with pytest.raises(FileExistsError, match="choose a new folder"):
        write_shielded(RECOMMENDED, out)
    assert main([str(RECOMMENDED), str(out)]) == 2 and "exists" in capsys.readouterr().err
    assert main([str(tmp_path / "nothing"), str(tmp_path / "n")]) == 2
    assert "no model at" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([str(RECOMMENDED), str(tmp_path / "k"), "--action-repeat", "0"])
    assert "--action-repeat must be >= 1" in capsys.readouterr().err
    assert main([str(RECOMMENDED), str(tmp_path / "ok")]) == 0


def test_a_shielded_model_flies_the_same_in_the_harness_batch_as_alone(tmp_path):
    """The harness decides per field and shields every field's rows in one call
    (``run_episodes``); each flight is the one a single env flies, bit for bit."""
    from ewf_env.analysis.rollout import run_episode, run_episodes

    shielded = write_shielded(RECOMMENDED, tmp_path / "shielded")
    seeds = [95_100, 95_101]
    envs = [model_env(suite_scenario("open", s), shielded) for s in seeds]
    batched = run_episodes([e.scenario for e in envs], ResidualModelPolicy(envs[0], shielded), seeds, batch=2)
    for env, seed, traj in zip(envs, seeds, batched):
        alone = run_episode(env, ResidualModelPolicy(env, shielded).act, seed=seed)
        env.close()
        assert traj.steps == alone.steps and traj.collisions == alone.collisions
        for name in ("position", "heading", "speed", "alive"):
            assert np.array_equal(getattr(traj, name), getattr(alone, name)), name
