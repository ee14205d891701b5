"""A Gymnasium single-agent view of the formation env: one UAV learns, the others fly the expert.

    import gymnasium, ewf_env                     # importing ewf_env registers the id
    env = gymnasium.make("ewf/SingleUAV-v0", scenario="paper", learner=0)
    # or: from ewf_env.core.single_agent import SingleUAVEnv; env = SingleUAVEnv("paper")

**Action**: the learner's residual ``Box(-1, 1, (2,), float32)`` (the env must be in residual
mode); every other live UAV gets a zero residual, i.e. flies the EWF expert exactly.
**Observation, reward, info**: the learner's. **Episode end**: when the learner terminates (it
touched something, or the formation reached the goal) or is truncated (``max_cycles``). Other
UAVs that collide leave the env as usual (their count is in ``info["others_out"]``); the learner
flies on. ``scenario_fn`` (``episode_seed -> scenario``, e.g. ``ewf_env.suite.SuiteFieldSampler``)
gives a new field at every reset, drawn with the env's ``np_random``; the learner's index must
exist in every field. ``residual_scale`` multiplies the default residual scales as in
``ewf_env.core.wrappers.FormationEnvFactory`` (0: the learner's action is ignored and the expert flies bit
for bit). Needs only gymnasium (not stable_baselines3).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium
import numpy as np

from .actions import check_action
from .episodes import EPISODE_SEED_BOUND, mask_zero_scale, zero_scale_keep
from .formation_env import EWFFormationEnv
from .scenario import residual_scales

ENV_ID = "ewf/SingleUAV-v0"


class SingleUAVEnv(gymnasium.Env):
    """``SingleUAVEnv(scenario="paper", learner=0, scenario_fn=None, render_mode=None,
    residual_scale=None, **overrides)``; ``overrides`` are scenario fields or ``max_cycles``."""

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 50}

    def __init__(
        self,
        scenario: Any = "paper",
        learner: int = 0,
        scenario_fn: Callable[[int], Any] | None = None,
        render_mode: str | None = None,
        residual_scale: float | None = None,
        **overrides: Any,
    ) -> None:
        overrides = {**residual_scales(residual_scale), **overrides}
        self.overrides = dict(overrides, render_mode=render_mode)
        self.scenario_fn = scenario_fn
        if isinstance(learner, (bool, np.bool_)) or not isinstance(learner, (int, np.integer)):
            raise ValueError(f"learner must be a UAV index (an integer), got {learner!r}")
        self.learner_index = int(learner)
        self.render_mode = render_mode
        self.par_env = self._build(scenario_fn(0) if scenario_fn is not None else scenario)
        if self.par_env.scenario.action_mode != "residual":
            raise ValueError("SingleUAVEnv needs action_mode='residual' (the others fly a zero residual)")
        self.observation_space = self.par_env.observation_space(self.learner)
        self.action_space = self.par_env.action_space(self.learner)
        self._zero = np.zeros(2, dtype=np.float32)

    def _build(self, scenario: Any) -> EWFFormationEnv:
        env = EWFFormationEnv(scenario, **self.overrides)
        sc = env.scenario
        self._keep = zero_scale_keep(sc)  # the batched views' mask (core.episodes)
        if not 0 <= self.learner_index < len(env.possible_agents):
            raise ValueError(
                f"learner {self.learner_index} does not exist: the scenario has {len(env.possible_agents)} UAVs"
            )
        self.learner = env.possible_agents[self.learner_index]
        return env

    @property
    def unwrapped_parallel(self):
        """The underlying ``EWFFormationEnv``."""
        return self.par_env

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        env_seed = seed
        if self.scenario_fn is not None:
            env_seed = int(self.np_random.integers(EPISODE_SEED_BOUND))
            self.par_env.close()
            self.par_env = self._build(self.scenario_fn(env_seed))
            if self.par_env.observation_space(self.learner) != self.observation_space:
                raise ValueError("scenario_fn gave a field with a different observation space")
        obs, infos = self.par_env.reset(seed=env_seed, options=options)
        return obs[self.learner], dict(infos[self.learner])

    def step(self, action):
        env = self.par_env
        actions = {a: self._zero for a in env.agents}
        check_action(self.learner, action)  # before any conversion: bools, complex, a scalar are refused
        actions[self.learner] = mask_zero_scale(np.asarray(action, dtype=np.float32), self._keep)
        obs, rewards, terms, truncs, infos = env.step(actions)
        a = self.learner
        info = dict(infos[a])
        info["others_out"] = len(env.possible_agents) - len(env.agents) - (a not in env.agents)
        return obs[a], float(rewards[a]), bool(terms[a]), bool(truncs[a]), info

    def render(self):
        return self.par_env.render()

    def close(self) -> None:
        self.par_env.close()
