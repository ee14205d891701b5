"""The closest-approach safety filter (ewf_env.guidance.safety_filter), its baseline and the
teacher of train.py --teacher (ewf_env.training.imitation)."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from baselines import SafetyFilterPolicy, make_policy
from ewf_env.core.formation_env import EWFFormationEnv
from ewf_env.guidance.dynamics import closest_approach, wrap_angle
from ewf_env.guidance.expert import Perception
from ewf_env.guidance.safety_filter import FilterParams, filter_heading

ROOT = Path(__file__).resolve().parent.parent
HAS_SB3 = importlib.util.find_spec("stable_baselines3") is not None


def two_uavs(rel, nb_vel_inertial, heading=0.0, speed=16.0) -> Perception:
    """UAV 0 at the origin flying ``heading``; one neighbour at ``rel`` moving at ``nb_vel_inertial``."""
    own = np.array([np.cos(heading), np.sin(heading)]) * speed
    z = np.zeros((1, 2))
    return Perception(
        position=z,
        heading=np.array([heading]),
        speed=np.array([speed]),
        to_formation=z,
        direction=np.array([[1.0, 0.0]]),
        to_destination=z,
        neighbour_rel=np.array([[rel]], dtype=float),
        neighbour_vel=np.array([[np.asarray(nb_vel_inertial, float) - own]]),
        neighbour_mask=np.array([[True]]),
        obstacle_rel=np.zeros((1, 0, 2)),
        obstacle_mask=np.zeros((1, 0), dtype=bool),
    )


def test_closest_approach_of_a_straight_pass():
    # 10 m ahead, 3 m to the left, closing at 10 m/s along x: passes at 3 m after 1 s
    assert closest_approach(np.array([10.0, 3.0]), np.array([-10.0, 0.0]), 4.0)[1] == pytest.approx(3.0)
    # receding: the closest approach is now
    assert closest_approach(np.array([10.0, 3.0]), np.array([10.0, 0.0]), 4.0)[1] == pytest.approx(np.hypot(10, 3))
    # the horizon cuts a pass that comes later
    assert closest_approach(np.array([100.0, 0.0]), np.array([-10.0, 0.0]), 4.0)[1] == pytest.approx(60.0)


def test_no_turn_where_nothing_is_near_or_the_pass_is_wide():
    fp = FilterParams()
    far = two_uavs([30.0, 0.0], [-16.0, 0.0])  # head-on, but beyond the 12 m of d_sense
    assert filter_heading(far, far.heading, far.speed, fp)[0] == 0.0
    wide = two_uavs([10.0, 8.0], [16.0, 0.0])  # abreast, same velocity: stays 12.8 m away
    assert filter_heading(wide, wide.heading, wide.speed, fp)[0] == 0.0


def test_a_converging_neighbour_is_passed_at_the_margin_turning_away():
    fp = FilterParams()
    p = two_uavs([10.0, 2.0], [0.0, 0.0])  # a neighbour hovering 10 m ahead, 2 m to the left
    turn = filter_heading(p, p.heading, p.speed, fp)[0]
    assert -fp.max_turn <= turn < 0.0  # right, away from it
    v = np.array([np.cos(turn), np.sin(turn)]) * 16.0
    assert closest_approach(np.array([10.0, 2.0]), -v, fp.horizon)[1] >= fp.margin
    # the smallest such turn: one step less does not keep the margin
    v_less = np.array([np.cos(turn + fp.step), np.sin(turn + fp.step)]) * 16.0
    assert closest_approach(np.array([10.0, 2.0]), -v_less, fp.horizon)[1] < fp.margin


def test_the_turn_is_bounded_and_takes_the_widest_pass_when_none_is_wide_enough():
    fp = FilterParams(margin=50.0, max_turn=np.radians(20.0))
    p = two_uavs([8.0, 0.0], [-16.0, 0.0])
    turn = filter_heading(p, p.heading, p.speed, fp)[0]
    assert abs(turn) == pytest.approx(np.radians(20.0))


@pytest.mark.parametrize(
    "field, value", [("margin", 0.0), ("horizon", -1.0), ("step", float("nan")), ("max_turn", 4.0)]
)
def test_bad_params_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"FilterParams.{field}"):
        FilterParams(**{field: value})


def test_baseline_is_the_expert_plus_the_filter_and_within_the_residual_authority():
    env = EWFFormationEnv("paper", action_mode="absolute")
    policy = make_policy("filter", env)
    assert isinstance(policy, SafetyFilterPolicy) and policy.filter.max_turn == pytest.approx(np.pi / 4)
    obs, _ = env.reset(seed=0)
    ewf = make_policy("ewf", env)
    for _ in range(300):
        o = np.stack([obs[a] for a in env.agents])
        h, v = policy.commands(o)
        h0, v0 = ewf.commands(o)
        assert np.array_equal(v, v0)
        assert np.all(np.abs(np.angle(np.exp(1j * (h - h0)))) <= np.pi / 4 + 1e-9)
        obs, *_ = env.step(policy.act(obs))
        if not env.agents:
            break
    env.close()


@pytest.mark.parametrize("gate", ["none", "threat"])
def test_teacher_residual_flies_the_filter_turn_on_the_env_expert(gate):
    from ewf_env.core.batch import FieldBatch
    from ewf_env.core.scenario import load_scenario
    from ewf_env.suite import suite_scenario
    from ewf_env.training.imitation import teacher_residual

    core = FieldBatch([load_scenario(dict(suite_scenario("open", 95_105), residual_gate=gate))])
    core.reset_fields([0], [0])
    fp = FilterParams(max_turn=core.sc.residual_heading_scale, d_sense=core.sc.d_sense_uav)
    turned = 0
    zero = np.zeros((core.E, core.N, 2))
    for _ in range(1500):
        a = teacher_residual(core)
        assert a.dtype == np.float32 and np.all(a[:, 1] == 0.0) and np.all(np.abs(a) <= 1.0)
        turn = filter_heading(core.perception, core.expert.heading, core.expert.speed, fp)
        heading, speed = core.commands(a.astype(float))
        flown = np.angle(np.exp(1j * (heading - core.expert.heading)))
        live = core.kin.alive.reshape(-1)
        if gate == "none":
            assert np.allclose(flown[live], turn[live], atol=1e-6)
        else:  # the gate scales the rotation down where the threat is weak
            assert np.allclose(flown[live], (turn * (1.0 - core.expert.e_uav))[live], atol=1e-6)
        assert np.allclose(speed, core.expert.speed)
        turned += int(np.count_nonzero(turn[live]))
        core.step(zero)
        if not core.kin.alive.any():
            break
    assert turned > 0  # the field has encounters where the filter turns


@pytest.mark.skipif(not HAS_SB3, reason="needs the train extra")
def test_train_with_a_teacher_fits_the_actor_and_saves_it(tmp_path, capsys):
    spec = importlib.util.spec_from_file_location("train_script", ROOT / "train.py")
    train = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(train)
    out = tmp_path / "taught"
    argv = ["--tier", "open", "--n-uavs", "5", "--envs", "2", "--timesteps", "300", "--n-steps", "32",
            "--batch-size", "64", "--n-epochs", "1", "--eval-freq", "0", "--checkpoint-freq", "0",
            "--action-repeat", "5", "--residual-gate", "none", "--teacher", "filter", "--teacher-decisions", "3000",
            "--teacher-epochs", "2", "--teacher-dagger", "1", "--out", str(out), "--verbose", "0",
            "--no-progress-bar"]  # fmt: skip
    assert train.main(argv) == 0
    summary = json.loads((out / "summary.json").read_text())
    assert summary["teacher"] == "filter" and summary["teacher_samples"] >= 2 * 3000  # two rounds of 3,000
    assert [r["flown_by"] for r in summary["teacher_rounds"]] == ["teacher", "actor"]
    loss = summary["teacher_loss_per_epoch"]
    assert len(loss) == 2 and loss[1] < loss[0]  # the fit learns
    assert 0.0 < summary["teacher_active_fraction"] < 1.0
    assert (out / "teacher" / "model.json").exists() and (out / "teacher" / "vecnormalize.json").exists()
    from baselines.learned import ResidualModelPolicy
    from ewf_env.suite import suite_scenario

    env = EWFFormationEnv(suite_scenario("open", 95_100))
    policy = ResidualModelPolicy(env, out / "teacher")
    obs, _ = env.reset(seed=0)
    assert policy.act(obs).keys() == obs.keys()
    env.close()
    for bad, message in (
        (["--teacher", "filter", "--algo", "sac"], "--teacher needs PPO"),
        (["--teacher", "filter", "--stepping", "loop"], "--teacher needs PPO"),
        (["--teacher", "filter", "--teacher-decisions", "0"], "--teacher-decisions"),
        (["--teacher", "filter", "--teacher-dagger", "-1"], "--teacher-dagger"),
    ):
        with pytest.raises(SystemExit):
            train.main([*bad, "--out", str(tmp_path / "bad")])
        assert message in capsys.readouterr().err


def test_dagger_collection_flies_the_actor_and_labels_its_states_with_the_teacher():
    from stable_baselines3.common.vec_env import VecNormalize

    from ewf_env.training.config import parse_args
    from ewf_env.training.envs import make_train_venv
    from ewf_env.training.imitation import collect

    cfg = parse_args(["--tier", "open", "--n-uavs", "5", "--envs", "2", "--action-repeat", "5"])
    venv = VecNormalize(make_train_venv(cfg))

    class HardLeft:  # an "actor" that always turns left by the whole residual authority
        def __init__(self) -> None:
            self.seen: list[np.ndarray] = []

        def predict(self, obs, deterministic):
            assert deterministic and obs.shape == (venv.num_envs,) + venv.observation_space.shape
            self.seen.append(obs)
            return np.tile(np.array([1.0, 0.0], dtype=np.float32), (obs.shape[0], 1)), None

    actor = HardLeft()
    raw, labels = collect(venv, 40 * venv.num_envs, model=actor)
    assert len(actor.seen) == 40 and raw.shape[0] == labels.shape[0] == 40 * venv.num_envs
    assert np.all(np.abs(labels) <= 1.0) and not np.all(labels[:, 0] == 1.0)  # the teacher's, not the actor's
    np.testing.assert_array_equal(labels[:, 1], 0.0)  # the filter leaves the speed alone
    core = venv.unwrapped.core  # the actor's turn was flown: every UAV heads left of its expert
    turned = wrap_angle(core.kin.heading.ravel() - core.expert.heading)[core.kin.alive.ravel()]
    assert np.median(turned) > 0.5 * core.sc.residual_heading_scale
    venv.close()


@pytest.mark.skipif(not HAS_SB3, reason="needs the train extra")
def test_fit_step_size_falls_along_a_cosine_and_a_constant_one_is_the_default_fit():
    import torch

    from ewf_env.training.algo import new_model
    from ewf_env.training.config import parse_args
    from ewf_env.training.envs import make_train_venv
    from ewf_env.training.imitation import cosine_step_size, fit_actor

    sizes = [cosine_step_size(1e-3, 1e-5, k / 10) for k in range(11)]
    assert sizes[0] == pytest.approx(1e-3) and sizes[-1] == pytest.approx(1e-5) and sizes[5] == pytest.approx(5.05e-4)
    assert all(a > b for a, b in zip(sizes, sizes[1:]))
    cfg = parse_args(["--tier", "open", "--n-uavs", "5", "--envs", "1", "--net-arch", "16,16", "--out", "/nonexistent"])
    venv = make_train_venv(cfg)
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(3000, venv.observation_space.shape[0])).astype(np.float32)
    target = np.clip(obs[:, :2] * 0.3, -1, 1).astype(np.float32)

    def fitted(**kw):
        torch.manual_seed(0)
        model = new_model(cfg, venv)
        out = fit_actor(model, obs, target, epochs=4, log_std=-2.5, seed=0, **kw)
        return out["teacher_loss_per_epoch"], [p.detach().clone() for p in model.policy.action_net.parameters()]

    constant, w_constant = fitted()
    same, w_same = fitted(lr=1e-3, lr_end=1e-3)  # a cosine from a rate to itself is that rate
    assert constant == same and all(torch.equal(a, b) for a, b in zip(w_constant, w_same))
    decayed, _ = fitted(lr=1e-3, lr_end=0.0)
    assert decayed != constant and decayed[-1] < decayed[0]  # the schedule is flown, and the fit learns
    venv.close()
