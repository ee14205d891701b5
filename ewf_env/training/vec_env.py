"""Stable-Baselines3 on the ParallelEnv: one shared policy, every UAV a sub-environment.

    from ewf_env.core.wrappers import FormationEnvFactory
    from ewf_env.suite import SuiteFieldSampler
    from ewf_env.training import AgentVecEnv
    make = FormationEnvFactory(residual_scale=1.0)                  # scenario -> EWFFormationEnv
    fields = SuiteFieldSampler("hard", "train", n_uavs=10, stop=90_000)  # episode seed -> field
    venv = AgentVecEnv([make] * 4, scenario_fns=fields)              # 4 envs x 10 UAVs = 40 slots
    model = PPO("MlpPolicy", VecNormalize(VecMonitor(venv)), seed=0)

``AgentVecEnv`` follows ``DummyVecEnv``'s contract (stable_baselines3 2.9) exactly; the adapter
exists because SuperSuit 3.11 with SB3 2.9 breaks ``PPO(seed=...)``, ``get_attr`` and
``env_method``, never sets ``TimeLimit.truncated`` and copies envs by pickling
(measured before the project began; README, "Other libraries"). ``SubprocAgentVecEnv`` runs several
``AgentVecEnv`` in worker processes (both cores) behind the same contract (optionally one of them
in this process, ``in_main=True``).

**Slots.** Env ``k`` owns the consecutive slots ``offset_k .. offset_k + N_k - 1``, one per agent
of its ``possible_agents`` in that order; ``num_envs = sum_k N_k``. Every slot has the same
observation and action space (checked), and ``N_k`` is fixed for the life of the VecEnv (SB3's
``num_envs`` cannot change). Envs may have different ``N_k``.

**A new field every episode.** Without ``scenario_fns`` each ``env_fns[k]()`` is called once and
the env is reset at every episode (``seed=None`` continues its own generator). With
``scenario_fns``, at every episode start of env ``k`` the adapter draws an episode seed from the
env's generator (seeded by ``seed()``/``reset()``), calls ``scenario = scenario_fns[k](episode_seed)``,
closes the old env, builds
``env_fns[k](scenario)`` and resets it with ``seed=episode_seed``. The new env must have the same
number of agents and the same spaces, or ``ValueError`` is raised: the hard tier draws 8-20 UAVs
per field, so train it with a fixed-N field stream, ``SuiteFieldSampler(..., n_uavs=10)``, which
keeps only the suite fields (unchanged, as ``suite_scenario`` makes them) that have that many
UAVs. Every hard-tier count has the same observation space (``k_neighbours = min(N - 1, 6) = 6``
for N >= 7), so a policy trained on N = 10 flies any hard field, and different envs may train on
different counts (``train.py --n-uavs 8,12,16,20``). In the easy tier (3-6 UAVs) the observation
size depends on N, so one model serves one N. Envs are always built by calling factories, never
by pickling an env.

**An agent that terminates while others fly on** (a collision) **ends its env's episode for every
agent of that env**: the colliding agent's slot gets ``done=True`` with
``TimeLimit.truncated=False`` (a true terminal, no bootstrap); every other slot of that env gets
``done=True`` with ``TimeLimit.truncated=True`` and ``info["episode_cut"] = True`` (SB3
bootstraps their value from ``terminal_observation``, as at a time limit); all are reset
together. Why, instead of keeping finished slots alive with masked dummy steps (last obs, reward
0, ``info["inactive"]``): SB3 has no notion of an inactive slot, so PPO and SAC would train the
policy and the value function on every dummy transition (actions with no effect, zero rewards,
values of a frozen state), and those dummy "episodes" would show up in VecMonitor's statistics
and in ``evaluate_policy``. Cutting is exact RL for every transition kept: the colliding agent
sees its true terminal, the others a truncation. What it gives up is the rest of an episode that
is already a failure (the suite counts an episode with any contact as failed), so little is lost;
the cost is that survivors' post-collision behaviour (flying with a gap in the formation) is
never trained. It also keeps the slots of one env in lockstep, so ``evaluate_policy`` counts one
episode per slot per field. Reaching the goal (every agent terminates) and ``max_cycles`` (every
agent truncated) end every slot with the env's own flags.

**Infos** are the env's per-agent infos plus ``TimeLimit.truncated`` (every step, as
DummyVecEnv); at an episode end also ``terminal_observation``, ``episode_cut`` and
``is_success`` (from ``success_fn``; for the formation env the harness's episode success,
``ewf_env.core.outcome``; ``EvalCallback`` logs it as ``eval/success_rate``) and ``uav_success`` (this
slot's UAV, see ``uav_flags``). Rewards are per
agent, so VecMonitor's (and ``EvalCallback``'s) episode return is the return of one UAV.

**Seeding** follows DummyVecEnv: ``seed(s)`` stores ``s + i`` per slot; the next ``reset()`` seeds
env ``k`` with the seed of its first slot, ``s + offset_k`` (so the seeds do not depend on how
the envs are split across processes), then calls ``_reset_seeds``. Auto-resets pass no seed.

**get_attr / set_attr / env_method / env_is_wrapped** address slots, but act on the env that owns
them: ``get_attr`` returns the env's attribute for each slot; ``env_method`` calls the method
once per env and gives its result to each of the env's slots; ``set_attr`` sets it on the env
(and again on every env rebuilt for a new field).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable, Sequence
from typing import Any

import numpy as np
from gymnasium import spaces

from ..core.episodes import EPISODE_SEED_BOUND
from ..core.outcome import episode_success
from .optional import train_extra

with train_extra("ewf_env.training.vec_env (AgentVecEnv)"):
    from stable_baselines3.common.vec_env import VecEnv
    from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn


# -- success of an episode that just ended ---------------------------------------------------------
def formation_success(env, terminations: dict[str, bool], infos: dict[str, dict]) -> bool | None:
    """The harness's success (``ewf_env.core.outcome``) of an episode that just ended: every UAV
    succeeded (goal, no contact, no safety-range intrusion, formation recovered). None for envs
    that are not formation envs."""
    flags = uav_flags(env)
    return None if flags is None else episode_success(flags)


def uav_flags(env) -> np.ndarray | None:
    """(N,) per-UAV success of the formation env's current episode, or None for other envs.

    Under ``AgentVecEnv``'s episode cut a contact ends the episode before the goal, so every UAV
    of such an episode counts as failed: training's per-UAV success is a lower bound of the
    harness's (which flies survivors on) whenever a contact happens; episode success is the same."""
    base = getattr(env, "unwrapped", env)
    return base.uav_success() if hasattr(base, "uav_success") else None


# -- the adapter ------------------------------------------------------------------------------------
def _unwrap_chain(env) -> Iterable[Any]:
    seen = set()
    while env is not None and id(env) not in seen:
        seen.add(id(env))
        yield env
        env = env.__dict__.get("env") if hasattr(env, "__dict__") else None


def _owner(env, name: str):
    """The env in a wrapper chain whose own attribute ``name`` is (the innermost if none has it),
    so that ``set_attr`` through a PettingZoo wrapper changes the env that reads it."""
    chain = list(_unwrap_chain(env))
    for e in chain:
        if name in getattr(e, "__dict__", {}):
            return e
    return chain[-1]


class SlotVecEnv(VecEnv):
    """SB3's VecEnv calls that both adapters answer alike: the step_async / step_wait split
    around ``_step(actions)``, and the end of ``reset`` (SB3's seeds and options are used once)."""

    _actions: np.ndarray | None = None

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = np.asarray(actions)

    def step_wait(self) -> VecEnvStepReturn:
        actions, self._actions = self._actions, None
        if actions is None:
            raise RuntimeError("step_wait() without step_async()")
        return self._step(actions)

    def _step(self, actions: np.ndarray) -> VecEnvStepReturn:
        raise NotImplementedError

    def _reset_done(self, obs: np.ndarray) -> np.ndarray:
        self._reset_seeds()
        self._reset_options()
        return obs


class AgentVecEnv(SlotVecEnv):
    """K ParallelEnvs as one SB3 VecEnv with one slot per agent (see the module docstring).

    Args:
        env_fns: one factory per env. Called with no argument when ``scenario_fns`` is None (once),
            else with the episode's scenario (at every episode start).
        scenario_fns: None, one callable ``episode_seed -> scenario`` for every env, or one per env.
        success_fn: ``(env, terminations, infos) -> bool | None`` for ``info["is_success"]`` at
            episode ends; default ``formation_success``; None to leave it out.
    """

    def __init__(
        self,
        env_fns: Sequence[Callable[..., Any]],
        scenario_fns: Callable[[int], Any] | Sequence[Callable[[int], Any]] | None = None,
        success_fn: Callable[..., bool | None] | None = formation_success,
    ) -> None:
        if not env_fns:
            raise ValueError("AgentVecEnv needs at least one env factory")
        self.env_fns = list(env_fns)
        k = len(self.env_fns)
        if scenario_fns is None or callable(scenario_fns):
            self.scenario_fns = [scenario_fns] * k
        else:
            self.scenario_fns = list(scenario_fns)
            if len(self.scenario_fns) != k:
                raise ValueError(f"{len(self.scenario_fns)} scenario_fns for {k} env_fns")
        self.success_fn = success_fn
        self._rngs = [np.random.default_rng() for _ in range(k)]
        self._attr_overrides: list[dict[str, Any]] = [{} for _ in range(k)]
        self.episode_seeds: list[int | None] = [None] * k  # the seed of each env's current episode
        self.envs: list[Any] = []
        for i in range(k):
            if self.scenario_fns[i] is None:
                env = self.env_fns[i]()
            else:  # an env for the spaces only; replaced at the first reset
                env = self.env_fns[i](self.scenario_fns[i](0))
            if any(env is e for e in self.envs):
                raise ValueError("env_fns returned the same env instance twice: each call must build a new env")
            self.envs.append(env)
        self.agents_of = [list(env.possible_agents) for env in self.envs]
        first = self.agents_of[0][0]
        obs_space = self.envs[0].observation_space(first)
        act_space = self.envs[0].action_space(first)
        for i, env in enumerate(self.envs):
            self._check_spaces(i, env, obs_space, act_space, None)
        self.offsets = np.cumsum([0] + [len(a) for a in self.agents_of]).tolist()
        self._slot_env = np.repeat(np.arange(k), [len(a) for a in self.agents_of])
        self._obs = np.zeros((self.offsets[-1],) + obs_space.shape, dtype=obs_space.dtype)
        super().__init__(self.offsets[-1], obs_space, act_space)

    # -- helpers -----------------------------------------------------------------------------------
    def _check_spaces(self, i: int, env, obs_space: spaces.Space, act_space: spaces.Space, n: int | None) -> None:
        agents = list(env.possible_agents)
        if n is not None and len(agents) != n:
            raise ValueError(
                f"env {i}: the scenario of episode seed {self.episode_seeds[i]} has {len(agents)} agents, but this "
                f"env's slots were built for {n} (num_envs is fixed): draw fields with a fixed number of UAVs, "
                f"e.g. SuiteFieldSampler(tier, split, n_uavs={n})"
            )
        for a in agents:
            if env.observation_space(a) != obs_space or env.action_space(a) != act_space:
                raise ValueError(
                    f"env {i}, agent {a}: spaces {env.observation_space(a)} / {env.action_space(a)} "
                    f"differ from the first agent's {obs_space} / {act_space}; one shared policy "
                    "needs identical per-agent spaces"
                )

    def _start_episode(self, i: int, seed: int | None, options: dict | None) -> list[dict]:
        """Reset env ``i`` (on a new field if it has a scenario_fn); store its slots' obs."""
        if self.scenario_fns[i] is not None:
            episode_seed = int(self._rngs[i].integers(EPISODE_SEED_BOUND))
            self.episode_seeds[i] = episode_seed
            scenario = self.scenario_fns[i](episode_seed)
            self.envs[i].close()
            env = self.env_fns[i](scenario)
            self._check_spaces(i, env, self.observation_space, self.action_space, len(self.agents_of[i]))
            for name, value in self._attr_overrides[i].items():
                setattr(_owner(env, name), name, value)
            self.envs[i] = env
            self.agents_of[i] = list(env.possible_agents)
            seed = episode_seed
        else:
            self.episode_seeds[i] = seed
        kwargs = {"options": options} if options else {}
        obs, infos = self.envs[i].reset(seed=seed, **kwargs)
        lo = self.offsets[i]
        for j, a in enumerate(self.agents_of[i]):
            self._obs[lo + j] = obs[a]
        return [dict(infos.get(a, {})) for a in self.agents_of[i]]

    # -- VecEnv API --------------------------------------------------------------------------------
    def reset(self):
        for i in range(len(self.envs)):
            lo = self.offsets[i]
            seed = self._seeds[lo]
            if seed is not None:
                self._rngs[i] = np.random.default_rng(seed)
            infos = self._start_episode(i, seed, self._options[lo])
            self.reset_infos[lo : lo + len(infos)] = infos
        return self._reset_done(self._obs.copy())

    def _step(self, actions: np.ndarray) -> VecEnvStepReturn:
        n = self.num_envs
        rewards = np.zeros(n, dtype=np.float32)
        dones = np.zeros(n, dtype=bool)
        out_infos: list[dict] = [{} for _ in range(n)]
        for i, env in enumerate(self.envs):
            lo, agents = self.offsets[i], self.agents_of[i]
            obs, rew, terms, truncs, infos = env.step({a: actions[lo + j] for j, a in enumerate(agents)})
            ended = len(env.agents) < len(agents)  # an agent left: the episode of the whole env ends
            for j, a in enumerate(agents):
                rewards[lo + j] = rew[a]
                info = infos[a]
                if ended:
                    terminated = bool(terms[a])
                    truncated = bool(truncs[a]) or not terminated  # survivors of a collision are cut
                    info["TimeLimit.truncated"] = truncated and not terminated
                    info["terminal_observation"] = np.array(obs[a])
                    info["episode_cut"] = not (terms[a] or truncs[a])
                    dones[lo + j] = True
                else:
                    info["TimeLimit.truncated"] = False
                    self._obs[lo + j] = obs[a]
                out_infos[lo + j] = info
            if ended:
                if self.success_fn is not None:
                    success = self.success_fn(env, terms, infos)
                    if success is not None:
                        for j in range(len(agents)):
                            out_infos[lo + j]["is_success"] = success
                flags = uav_flags(env)
                if flags is not None:
                    for j in range(len(agents)):
                        out_infos[lo + j]["uav_success"] = bool(flags[j])
                reset_infos = self._start_episode(i, None, None)
                self.reset_infos[lo : lo + len(reset_infos)] = reset_infos
        return self._obs.copy(), rewards, dones, out_infos

    def close(self) -> None:
        for env in self.envs:
            env.close()

    def _env_slots(self, indices: VecEnvIndices) -> list[tuple[int, list[int]]]:
        """(env index, [positions in the index list]) for the targeted slots, envs in first-seen order."""
        groups: dict[int, list[int]] = {}
        for pos, slot in enumerate(self._get_indices(indices)):
            groups.setdefault(int(self._slot_env[slot]), []).append(pos)
        return list(groups.items())

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self.envs[int(self._slot_env[s])], attr_name) for s in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        for i, _ in self._env_slots(indices):
            setattr(_owner(self.envs[i], attr_name), attr_name, value)
            self._attr_overrides[i][attr_name] = value

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs) -> list[Any]:
        groups = self._env_slots(indices)
        out: list[Any] = [None] * sum(len(p) for _, p in groups)
        for i, positions in groups:
            result = getattr(self.envs[i], method_name)(*method_args, **method_kwargs)
            for pos in positions:
                out[pos] = result
        return out

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        return [
            any(isinstance(e, wrapper_class) for e in _unwrap_chain(self.envs[int(self._slot_env[s])]))
            for s in self._get_indices(indices)
        ]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            warnings.warn(f"The render mode is {self.render_mode}, but get_images assumes rgb_array", stacklevel=2)
            return [None] * self.num_envs
        frames = [env.render() for env in self.envs]
        return [frames[int(i)] for i in self._slot_env]

    def slot(self, index: int) -> tuple[int, str]:
        """(env index, agent name) of slot ``index``."""
        i = int(self._slot_env[index])
        return i, self.agents_of[i][index - self.offsets[i]]
