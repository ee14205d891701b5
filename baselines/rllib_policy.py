"""A residual trained with ``train.py --backend rllib``, flown by the harness as ``rllib:PATH``.

``PATH`` is the run folder (``config.json`` + ``checkpoint/``) or any RLlib checkpoint inside it
(``checkpoint/``, ``checkpoints/agent_steps_N/``). The shared module's deterministic action is
the mean of its Gaussian, clipped to [-1, 1], held for ``action_repeat`` env steps as in
training (``ResidualModelPolicy``'s schedule and residual-scale handling). ray[rllib] is
imported here only; loading an RLlib checkpoint unpickles its classes, so it needs ``trust=True``
(``--trust-model``): ``UntrustedFileError`` otherwise.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ewf_env.core.wrappers import HoldSchedule
from ewf_env.training.files import refuse_untrusted
from ewf_env.training.rllib import CONFIG_FILE, run_files

from .base import ObservationPolicy
from .learned import ResidualModelPolicy, _train_config

MODULES = ("learner_group", "learner", "rl_module")  # where a checkpoint keeps its modules
MODULE_IDS = ("default_policy", "shared")  # the UAVs' one module: ewf-env 0.4's, then earlier runs'


def rllib_observation(path: str | Path) -> dict:
    """The scenario fields the run was trained with (config.json's ``"observation"``, no reward)."""
    folder, _ = run_files(path)
    obs = _train_config(folder).get("observation", {})
    return {k: v for k, v in obs.items() if k != "reward_profile"}


def rllib_env(scenario, path: str | Path, **overrides):
    """A residual-mode env on ``scenario`` with the run's observation fields (``overrides`` win)."""
    from ewf_env.core.formation_env import EWFFormationEnv

    return EWFFormationEnv(scenario, **{"action_mode": "residual", **rllib_observation(path), **overrides})


class RLlibModelPolicy(ResidualModelPolicy):
    """The shared RLModule of an RLlib run, acting deterministically (see the module docstring)."""

    name = "rllib"

    def __init__(self, env, path: str | Path, trust: bool = False) -> None:
        ObservationPolicy.__init__(self, env)
        if self.mode != "residual":
            raise ValueError(f"RLlibModelPolicy needs an env with action_mode='residual', got {self.mode!r}")
        from ewf_env.training.rllib import require_rllib

        require_rllib("an rllib: policy (baselines.rllib_policy)")
        import torch
        from ray.rllib.core.rl_module.rl_module import RLModule

        folder, ckpt = run_files(path)
        self.path, self.config = ckpt, _train_config(folder)
        if self.config.get("resolved", {}).get("backend") != "rllib":
            raise ValueError(f"{folder / CONFIG_FILE}: not a run of train.py --backend rllib")
        sc = self.env.scenario
        for key, want in self.config.get("observation", {}).items():
            have = sc.neighbours if key == "k_neighbours" else getattr(sc, key, None)
            if key != "reward_profile" and have != want:
                raise ValueError(
                    f"RLlib run {folder} was trained with {key}={want!r}; this env has {key}={have!r}: "
                    "build the env with baselines.rllib_policy.rllib_env(scenario, path)"
                )
        if not trust:  # after the layout checks, which read only config.json
            raise refuse_untrusted(ckpt, "an RLlib checkpoint")
        modules = ckpt.joinpath(*MODULES)
        found = [m for m in MODULE_IDS if (modules / m).is_dir()]
        if not found:
            raise ValueError(f"{ckpt}: no module {' or '.join(MODULE_IDS)} under {modules}")
        self.module = RLModule.from_checkpoint(str((modules / found[0]).resolve()))
        self.module.eval()
        self._torch = torch
        shape = tuple(self.module.observation_space.shape or ())
        if shape != (self.layout.size,):
            raise ValueError(f"RLlib run {folder} has observation shape {shape}; this env needs ({self.layout.size},)")
        self.action_gain = self._action_gain()
        self.normaliser = None
        self.action_repeat = int(self.config.get("action_repeat", 1))
        self._schedule = HoldSchedule(self.action_repeat)
        self._held: dict[str, np.ndarray] = {}
        self.shield = None  # no flight options for RLlib runs (baselines.shield)

    def decide(self, obs: np.ndarray) -> np.ndarray:
        """The module's deterministic residuals (``act_batch`` is ``finish(obs, decide(obs))``)."""
        obs = np.atleast_2d(np.asarray(obs, dtype=np.float32))
        with self._torch.no_grad():
            out = self.module.forward_inference({"obs": self._torch.from_numpy(obs)})
        mean = out["action_dist_inputs"].numpy()[:, :2].astype(np.float64)
        actions = np.clip(mean * self.action_gain, -1.0, 1.0)
        return actions.astype(np.float32)

    def __repr__(self) -> str:
        return f"RLlibModelPolicy({str(self.path)!r})"
