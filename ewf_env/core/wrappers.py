"""PettingZoo wrappers of the formation env and the factory that builds one env configuration
for every field (no Stable-Baselines3 here)."""

from __future__ import annotations

from typing import Any

import numpy as np
from pettingzoo import ParallelEnv
from pettingzoo.utils.wrappers import BaseParallelWrapper

from .episodes import EPISODE_SEED_BOUND, check_probe, heading_offset_reward, mask_zero_scale, zero_scale_keep
from .scenario import residual_scales

PROBE_TARGET = 0.5  # the heading residual (action units) the learnability probe pays for


class ZeroScaleResidual(BaseParallelWrapper):
    """Zeroes the action components whose residual scale is 0, so the env flies the expert bit for bit.

    The mask is ``core.episodes.mask_zero_scale``, the batched views' own (``zero_scale_keep``
    says why it is needed). The reward's ``action`` term then sees the zeroed action too."""

    def __init__(self, env) -> None:
        super().__init__(env)
        self._keep = zero_scale_keep(env.unwrapped.scenario)

    def step(self, actions):
        return self.env.step({a: mask_zero_scale(np.asarray(act), self._keep) for a, act in actions.items()})


class HoldSchedule:
    """When a decision held for ``repeat`` env steps is due, by the one rule ``ActionRepeat``
    follows: at the first step, ``repeat`` steps after the last decision, and at once after an
    agent left (``ActionRepeat`` stops its inner loop there). A policy that flies the bare env
    (``baselines.learned.ResidualModelPolicy``) decides with it exactly when training did."""

    def __init__(self, repeat: int) -> None:
        if int(repeat) != repeat or repeat < 1:
            raise ValueError(f"action repeat must be an integer >= 1, got {repeat!r}")
        self.repeat = int(repeat)
        self._last: tuple[int, frozenset[str]] | None = None

    def due(self, t: int, agents) -> bool:
        """Whether to decide anew at env step ``t`` with these live ``agents``; records it if so."""
        live = frozenset(agents)
        last = self._last
        if last is None or not last[0] <= t < last[0] + self.repeat or live != last[1]:
            self._last = (t, live)
            return True
        return False


class ActionRepeat(BaseParallelWrapper):
    """Holds every action for ``repeat`` env steps: one ``step`` of the wrapper is up to ``repeat``
    steps of the env with the same actions (the expert's command, which a residual is added to,
    is recomputed at every inner step).

    Returns the last inner step's observations, flags and infos, each agent's reward summed over
    the inner steps, and ``infos[agent]["reward_terms"]`` summed the same way. It stops early as
    soon as an agent leaves (collision, goal, time limit), so an agent is never stepped after it
    has left and every returned agent was live in every inner step. Why: at 50 Hz behind a 0.2 s
    heading lag one action barely changes the return, and PPO's gradient drowns in the noise;
    held for 0.1 s (``repeat=5``) it acts like the guidance command it is. ``repeat=1`` is the env."""

    def __init__(self, env, repeat: int) -> None:
        self.repeat = HoldSchedule(repeat).repeat  # the same check
        super().__init__(env)

    def step(self, actions):
        total: dict[str, float] = {}
        terms_sum: dict[str, dict[str, float]] = {}
        for _ in range(self.repeat):
            live = len(self.env.agents)
            obs, rew, terms, truncs, infos = self.env.step({a: actions[a] for a in self.env.agents})
            for a, r in rew.items():
                total[a] = total.get(a, 0.0) + r
                step_terms = infos[a].get("reward_terms")
                if step_terms is not None:
                    acc = terms_sum.setdefault(a, dict.fromkeys(step_terms, 0.0))
                    for k, v in step_terms.items():
                        acc[k] += v
            if len(self.env.agents) < live:
                break
        for a, acc in terms_sum.items():
            infos[a]["reward_terms"] = acc
        return obs, total, terms, truncs, infos


class HeadingOffsetReward(BaseParallelWrapper):
    """The learnability probe (``ewf_env.training.probe``): reward = -|heading residual flown -
    target|, the optimum known and independent of the state; the env's own
    reward terms stay in ``infos`` for reference, under ``"reward_terms"``."""

    def __init__(self, env, target: float = PROBE_TARGET) -> None:
        super().__init__(env)
        sc = env.unwrapped.scenario
        check_probe(sc, target)
        self.target = float(target)
        self._scale = sc.residual_heading_scale

    def step(self, actions):
        obs, _, terms, truncs, infos = self.env.step(actions)
        agents = list(infos)
        flown = np.array([infos[a]["heading_cmd"] for a in agents])
        expert = np.array([infos[a]["expert_heading"] for a in agents])
        reward = heading_offset_reward(flown, expert, self.target, self._scale).tolist()
        return obs, dict(zip(agents, reward)), terms, truncs, infos


class FormationEnvFactory:
    """``factory(scenario) -> EWFFormationEnv``: one env configuration for every field.

    ``residual_scale`` multiplies the default residual scales (pi/4 rad, 2 m/s): 0 flies the
    expert exactly (through ``ZeroScaleResidual``), 1 the defaults. ``action_repeat`` > 1 wraps
    the env in ``ActionRepeat`` (each action held for that many 0.02 s steps). ``overrides`` are further
    scenario fields or ``max_cycles``; they win over the field's own values. Picklable."""

    def __init__(
        self,
        residual_scale: float | None = None,
        action_repeat: int = 1,
        probe_target: float | None = None,
        **overrides: Any,
    ) -> None:
        if int(action_repeat) != action_repeat or action_repeat < 1:
            raise ValueError(f"action_repeat must be an integer >= 1, got {action_repeat!r}")
        self.action_repeat = int(action_repeat)
        self.probe_target = probe_target  # not None: the learnability probe's reward (training.probe)
        self.overrides = {**residual_scales(residual_scale), **overrides}

    def __call__(self, scenario: Any = "paper"):
        from .formation_env import EWFFormationEnv

        env = EWFFormationEnv(scenario, **self.overrides)
        sc = env.scenario
        if sc.action_mode == "residual" and (sc.residual_heading_scale == 0.0 or sc.residual_speed_scale == 0.0):
            env = ZeroScaleResidual(env)
        if self.probe_target is not None:
            env = HeadingOffsetReward(env, self.probe_target)
        return ActionRepeat(env, self.action_repeat) if self.action_repeat > 1 else env

    def __repr__(self) -> str:
        repeat = f", action_repeat={self.action_repeat}" if self.action_repeat > 1 else ""
        probe = f", probe_target={self.probe_target}" if self.probe_target is not None else ""
        return f"FormationEnvFactory({self.overrides}{repeat}{probe})"


class FieldStream(ParallelEnv):
    """A PettingZoo ParallelEnv that flies a new field every episode: ``FieldStream(factory, scenario_fn)``.

    At every ``reset`` it draws an episode seed from its own generator (re-seeded by
    ``reset(seed=...)``), builds ``factory(scenario_fn(episode_seed))`` and resets that env with
    ``seed=episode_seed`` - the rule of ``core.episodes.FieldSource`` and ``AgentVecEnv``, so
    clients that take one ParallelEnv (TorchRL's ``PettingZooWrapper``, RLlib's
    ``ParallelPettingZooEnv``) fly the same field streams; train.py's RLlib runners step the
    batched core instead (``UAVSlotVectorEnv``). Every field must give the same agents and spaces
    (draw a fixed-N stream, ``SuiteFieldSampler(tier, split, n_uavs=N)``), else ``ValueError``
    names the episode seed.
    ``episode_seed`` and ``field`` (the inner env) say what is flying."""

    metadata = {"name": "ewf_field_stream", "render_modes": []}

    def __init__(self, factory, scenario_fn, seed: int | None = None) -> None:
        self.factory, self.scenario_fn = factory, scenario_fn
        self._rng = np.random.default_rng(seed)
        self.episode_seed: int | None = None
        self.field = factory(scenario_fn(0))  # for the spaces; replaced at the first reset
        self.possible_agents = list(self.field.possible_agents)
        first = self.possible_agents[0]
        self._spaces = (self.field.observation_space(first), self.field.action_space(first))

    @property
    def agents(self) -> list[str]:
        return self.field.agents

    @property
    def unwrapped(self):
        return self.field.unwrapped

    def observation_space(self, agent: str):
        return self.field.observation_space(agent)

    def action_space(self, agent: str):
        return self.field.action_space(agent)

    def reset(self, seed: int | None = None, options: dict | None = None):
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self.episode_seed = int(self._rng.integers(EPISODE_SEED_BOUND))
        env = self.factory(self.scenario_fn(self.episode_seed))
        agents = list(env.possible_agents)
        if agents != self.possible_agents or any(
            (env.observation_space(a), env.action_space(a)) != self._spaces for a in agents
        ):
            env.close()
            raise ValueError(
                f"the field of episode seed {self.episode_seed} has agents {agents} or spaces unlike the stream's "
                f"first field ({len(self.possible_agents)} agents): draw a fixed-N stream, "
                "SuiteFieldSampler(tier, split, n_uavs=N)"
            )
        self.field.close()
        self.field = env
        return env.reset(seed=self.episode_seed, options=options)

    def step(self, actions):
        return self.field.step(actions)

    def state(self):
        return self.field.state()

    def close(self) -> None:
        self.field.close()
