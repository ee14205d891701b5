"""The behaviour-cloning term of ``train.py --teacher-bc`` (``training.callbacks.TeacherTerm``):
its labels are the teacher's residual on the very states of the rollout, and it pulls the actor
toward them."""

from __future__ import annotations

import importlib.util

import numpy as np
import pytest

pytestmark = pytest.mark.skipif(importlib.util.find_spec("stable_baselines3") is None, reason="needs the train extra")

ARGV = ["--tier", "open", "--n-uavs", "8", "--envs", "2", "--action-repeat", "5", "--n-steps", "96",
        "--batch-size", "256", "--n-epochs", "4", "--residual-gate", "none", "--observation-frame", "inertial",
        "--teacher", "cbf", "--teacher-bc-decay", "1", "--out", "/nonexistent"]  # fmt: skip


def _train(coef: float, norm_obs: bool):
    """PPO from the zero residual for 5 updates with the term at weight ``coef``: (cfg, model, term)."""
    from stable_baselines3.common.vec_env import VecNormalize

    from ewf_env.training.algo import new_model
    from ewf_env.training.callbacks import TeacherTerm
    from ewf_env.training.config import parse_args
    from ewf_env.training.envs import make_train_venv

    cfg = parse_args([*ARGV, "--teacher-bc", str(coef)])
    venv = VecNormalize(make_train_venv(cfg), norm_obs=norm_obs, gamma=cfg.gamma)
    model = new_model(cfg, venv)
    term = TeacherTerm("cbf", coef, cfg.teacher_bc_decay, active_weight=10.0)
    model.learn(cfg.n_steps * venv.num_envs * 5, callback=term)
    venv.close()
    return cfg, model, term


def _active(labels: np.ndarray) -> np.ndarray:
    return np.any(np.abs(labels) > 1e-3, axis=-1)


def _error(model, term) -> float:
    """Mean |actor mean - label| where the teacher corrects, on the last rollout."""
    import torch

    from ewf_env.training.imitation import actor_mean

    with torch.no_grad():
        mean = actor_mean(model.policy, term.x).clamp(-1, 1).numpy()
    y = term.labels.reshape(-1, 2)
    return float(np.abs(mean - y)[_active(y)].mean())


def test_teacher_term_labels_every_rollout_state_and_pulls_the_actor_toward_the_teacher():
    from baselines.barrier import BarrierFilterPolicy
    from ewf_env.core.formation_env import EWFFormationEnv
    from ewf_env.suite import suite_scenario
    from ewf_env.training.envs import env_overrides

    cfg, plain, term = _train(0.0, norm_obs=False)  # the term labels, adds nothing; the buffer holds raw observations

    # the labels are the obs-only cbf baseline's residual on the same entries, not on their neighbours
    env = EWFFormationEnv(suite_scenario("open", 95_100), **env_overrides(cfg))
    from_obs = BarrierFilterPolicy(env).act_batch(term.x.numpy()).reshape(term.labels.shape)
    env.close()
    labels = term.labels
    active = _active(labels) | _active(from_obs)
    assert active.sum() > 20  # the rollout has encounters
    same = np.all(np.isclose(labels, from_obs, atol=1e-3), axis=-1)
    assert same[active].mean() > 0.9
    err = np.abs(labels - from_obs)[active].mean()
    err_shifted = np.abs(labels[1:] - from_obs[:-1])[active[1:]].mean()  # labels one decision late
    assert err < 0.2 * err_shifted, (err, err_shifted)
    assert len(term.history) == 0 and term.history_coef == [0.0] * 5  # weight 0: nothing was added

    # with the term, the actor is nearer the teacher's corrections than the same PPO without it
    _, model, taught = _train(20.0, norm_obs=True)
    assert len(taught.history) == 4 and taught.history_coef == [20.0] * 5
    assert _error(model, taught) < 0.7 * _error(plain, term)
