"""Run one episode through the PettingZoo API and keep what the paper's tables and figures need."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..core.episodes import AgentInfo, contact_names
from ..core.formation_env import EWFFormationEnv
from ..core.state import Snapshot

Policy = Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]]
SNAPSHOT_FIELDS = tuple(f.name for f in dataclasses.fields(Snapshot))


def _items(snap: Snapshot):
    return ((f, getattr(snap, f)) for f in SNAPSHOT_FIELDS)


@dataclass
class Trajectory:
    """Per-step records of one episode; arrays have a leading time axis (T + 1 rows, reset first)."""

    dt: float
    agents: list[str]
    obstacles: np.ndarray  # (M, 3)
    goal: np.ndarray
    position: np.ndarray  # (T+1, N, 2)
    heading: np.ndarray  # (T+1, N)
    speed: np.ndarray  # (T+1, N)
    ewf: np.ndarray  # (T+1, N) E_uav of the expert
    speed_case: np.ndarray  # (T+1, N)
    formation_position: np.ndarray  # (T+1, N, 2)
    alive: np.ndarray  # (T+1, N)
    rewards: dict[str, np.ndarray] = field(default_factory=dict)  # term -> (T, N), 0 when not live
    collisions: list[tuple[int, str, list[str]]] = field(default_factory=list)  # (step, agent, with)
    goal_step: int | None = None
    steps: int = 0
    d_safe_obstacle: float = 0.0  # surface ranges of the scenario, for drawing
    d_sense_obstacle: float = 0.0

    @property
    def time(self) -> np.ndarray:
        return np.arange(self.position.shape[0]) * self.dt

    @property
    def formation_error(self) -> np.ndarray:
        """(T+1, N) distance from each UAV to its formation position (Fig. 11)."""
        d = self.formation_position - self.position
        return np.hypot(d[..., 0], d[..., 1])

    def uav_distances(self) -> np.ndarray:
        """(T+1, N, N) centre distances between UAVs; inf where either UAV is not flying."""
        d = self.position[:, None, :, :] - self.position[:, :, None, :]
        out = np.hypot(d[..., 0], d[..., 1])
        both = self.alive[:, None, :] & self.alive[:, :, None]
        n = out.shape[1]
        out[:, np.arange(n), np.arange(n)] = np.inf
        return np.where(both, out, np.inf)

    def obstacle_centre_distances(self) -> np.ndarray:
        """(T+1, M, N) distances from obstacle centres to UAVs (Table 3's convention)."""
        d = self.position[:, None, :, :] - self.obstacles[None, :, None, :2]
        out = np.hypot(d[..., 0], d[..., 1])
        return np.where(self.alive[:, None, :], out, np.inf)


def _snapshot(env: EWFFormationEnv) -> Snapshot:
    """What a Trajectory keeps of one step of the single env: its field's ``FieldBatch.snapshot``."""
    return env.core.snapshot().field(0, env.n)


def run_episode(
    env: EWFFormationEnv,
    policy: Policy,
    seed: int | None = None,
    on_step: Callable[[EWFFormationEnv], None] | None = None,
) -> Trajectory:
    """Reset ``env`` with ``seed`` and fly ``policy`` (observations -> actions) to the episode end."""
    obs, _ = env.reset(seed=seed)
    snaps = [_snapshot(env)]
    rewards: dict[str, list[np.ndarray]] = {}
    collisions = []
    goal_step = None
    index = {a: i for i, a in enumerate(env.possible_agents)}
    while env.agents:
        obs, _, terms, truncs, infos = env.step(policy({a: obs[a] for a in env.agents}))
        snaps.append(_snapshot(env))
        for name in infos[next(iter(infos))]["reward_terms"]:
            row = np.zeros(env.n)
            for a, info in infos.items():
                row[index[a]] = info["reward_terms"][name]
            rewards.setdefault(name, []).append(row)
        for a, info in infos.items():
            if info["collided_with"]:
                collisions.append((env.field.t, a, info["collided_with"]))
        if goal_step is None and env.field.goal_reached:
            goal_step = env.field.t
        if on_step is not None:
            on_step(env)
    return _trajectory(env.scenario, list(env.possible_agents), snaps, rewards, collisions, goal_step, env.field.t)


def _trajectory(sc, agents: list[str], snaps: list[Snapshot], rewards, collisions, goal_step, steps: int) -> Trajectory:
    """A Trajectory from per-step snapshots of one field and reward rows."""
    cols = Snapshot(*(np.array([getattr(s, f) for s in snaps]) for f in SNAPSHOT_FIELDS))
    return _from_columns(sc, agents, cols, {k: np.array(v) for k, v in rewards.items()}, collisions, goal_step, steps)


def _from_columns(
    sc, agents: list[str], cols: Snapshot, rewards: dict, collisions, goal_step, steps: int
) -> Trajectory:
    """A Trajectory from one field's snapshots stacked over time and (T, N) reward arrays."""
    return Trajectory(
        dt=sc.dt,
        agents=agents,
        obstacles=sc.obstacles.copy(),
        goal=sc.goal.copy(),
        position=cols.position,
        heading=cols.heading,
        speed=cols.speed,
        ewf=cols.ewf,
        speed_case=cols.speed_case,
        formation_position=cols.formation_position,
        alive=cols.alive,
        rewards=rewards,
        collisions=collisions,
        goal_step=goal_step,
        steps=steps,
        d_safe_obstacle=sc.d_safe_obstacle,
        d_sense_obstacle=sc.d_sense_obstacle,
    )


def run_episodes(scenarios: list, policy, seeds: list[int | None], batch: int | None = None) -> list[Trajectory]:
    """One episode of each scenario, flown ``batch`` at a time (default: all) in one
    ``core.episodes.EpisodeBatch``; a field that ends takes the next scenario at once, so the
    batch stays full. Returns, in order, the trajectories ``run_episode(EWFFormationEnv(sc),
    policy.act, seed)`` records, bit for bit (tests/test_evaluate.py). The scenarios must share a
    batch (``core.batch.check_batch``).

    ``policy`` is an ``ObservationPolicy`` (``act_batch(obs) = finish(obs, decide(obs))``) built
    for an env of this configuration. Its rows are computed in one ``act_batch`` call for every
    live UAV of every field when the policy says its rows are independent (``rows_independent``,
    True for the numpy baselines); else ``decide`` is called once per field (a torch model: a
    matrix product over another batch size rounds differently) and ``finish`` (each row on its
    own: ``ResidualModelPolicy``'s shield) once over them all. A policy
    with ``action_repeat`` k decides every k-th step of a field's clock and whenever its live UAVs
    change, as ``core.wrappers.HoldSchedule`` rules (``ResidualModelPolicy``):
    the policy holds its decisions, so the batch steps one 0.02 s step at a time and every step is
    recorded. A field is reset by the harness (``DISABLED``), after its last step is recorded.
    """
    from ..core.episodes import AutoresetMode, EpisodeBatch
    from ..core.wrappers import HoldSchedule

    jobs = len(scenarios)
    E = min(batch or jobs, jobs)
    eb = EpisodeBatch(
        list(scenarios[:E]), autoreset_mode=AutoresetMode.DISABLED, n_slots=max(sc.n_uavs for sc in scenarios)
    )
    core, N = eb.core, eb.N
    obs = eb.reset(seeds=list(seeds[:E])).reshape(E * N, -1)
    together = policy.rows_independent
    repeat = int(policy.action_repeat)
    job = list(range(E))  # the scenario each field flies
    next_job = E
    record = _BatchRecord(core, max(sc.max_cycles for sc in scenarios) + 2)
    schedules = [HoldSchedule(repeat) for _ in range(E)]
    held = np.zeros((E * N, 2), dtype=np.float32)
    done: dict[int, Trajectory] = {}
    for e in range(E):
        record.start(core, e)
    while eb.active.any():
        agents = eb.active
        decide = [
            e
            for e in np.nonzero(agents.any(axis=1))[0]
            if schedules[e].due(int(core.clock.t[e]), np.nonzero(agents[e])[0].tolist())
        ]
        if decide:
            if together:
                rows = np.concatenate([e * N + np.nonzero(agents[e])[0] for e in decide])
                held[rows] = policy.act_batch(obs[rows])
            else:  # the row-dependent part per field, the rest in one call
                rows = [e * N + np.nonzero(agents[e])[0] for e in decide]
                for r in rows:
                    held[r] = policy.decide(obs[r])
                rows = np.concatenate(rows)
                held[rows] = policy.finish(obs[rows], held[rows])
        s = eb.step(held.astype(float).reshape(E, N, 2))
        obs = s.obs.reshape(E * N, -1)  # the step's observations; observed again after a refill
        record.step(core, s.info, s.acted)
        refill = []
        for e in np.nonzero(s.ended)[0].tolist():
            done[job[e]] = record.trajectory(core, e)
            if next_job < jobs:  # the next scenario in this field
                eb.assign(e, scenarios[next_job])
                job[e], next_job = next_job, next_job + 1
                schedules[e] = HoldSchedule(repeat)
                refill.append(e)
        if refill:
            obs = eb.reset(seeds=[seeds[job[e]] for e in refill], fields=refill).reshape(E * N, -1)
            for e in refill:
                record.start(core, e)
    eb.close()
    return [done[j] for j in range(jobs)]


class _BatchRecord:
    """What ``run_episode`` keeps of each field's episode, written for the whole batch at once.

    Every step's quantities go into ring buffers of ``capacity`` steps (E, N, ...) in one write
    each, and a field's Trajectory is its slice of them from its reset to its end (the snapshot at
    its reset is kept apart, since a refilled field resets after the step its predecessor ended
    on). One write per quantity and step, not one per field: at E = 16 the per-field records
    were as many numpy calls as the step itself. ``capacity`` must exceed every field's
    episode length (its scenario's ``max_cycles``).
    """

    def __init__(self, core, capacity: int) -> None:
        self.capacity = capacity
        self.count = 0  # steps written so far
        self.buffers: dict[str, np.ndarray] | None = None
        self.terms: dict[str, np.ndarray] = {}
        E = core.E
        self.first = [0] * E  # the step index of each field's first step since its reset
        self.reset_snap: list[Snapshot | None] = [None] * E
        self.collisions: list[list[tuple[int, str, list[str]]]] = [[] for _ in range(E)]
        self.goal_step: list[int | None] = [None] * E

    def start(self, core, e: int) -> None:
        n = int(core.geometry.n[e])
        self.reset_snap[e] = core.snapshot().field(e, n)
        self.first[e] = self.count
        self.collisions[e], self.goal_step[e] = [], None

    def step(self, core, info: AgentInfo, was: np.ndarray) -> None:
        """Record the step just taken (its per-agent infos); ``was`` (E, N): the agents live before
        it (fields not running have none)."""
        snap = core.snapshot()
        if self.buffers is None:
            self.buffers = {f: np.empty((self.capacity,) + a.shape, dtype=a.dtype) for f, a in _items(snap)}
        row = self.count % self.capacity
        for f, a in _items(snap):
            self.buffers[f][row] = a
        for name, v in info.reward_terms.items():
            if name not in self.terms:
                self.terms[name] = np.empty((self.capacity,) + v.shape)
            np.copyto(self.terms[name][row], np.where(was, v, 0.0))
        self.count += 1
        for e, i in zip(*np.nonzero(was & info.collided)):
            self.collisions[e].append(
                (int(core.clock.t[e]), f"uav_{i}", contact_names(info.touch_uu[e, i], info.touch_uo[e, i]))
            )
        for e in np.nonzero(core.outcome.goal_reached & was.any(axis=1))[0]:
            if self.goal_step[e] is None:
                self.goal_step[e] = int(core.clock.t[e])

    def trajectory(self, core, e: int) -> Trajectory:
        n, first = int(core.geometry.n[e]), self.first[e]
        if self.count - first > self.capacity:
            raise RuntimeError(f"field {e} flew {self.count - first} steps, more than the record holds")
        rows = np.arange(first, self.count) % self.capacity
        assert self.buffers is not None
        first_snap = self.reset_snap[e]
        assert first_snap is not None
        cols = Snapshot(
            *(np.concatenate([getattr(first_snap, f)[None], self.buffers[f][rows, e, :n]]) for f in SNAPSHOT_FIELDS)
        )
        rewards = {name: buf[rows, e, :n] for name, buf in self.terms.items()}
        agents = [f"uav_{i}" for i in range(n)]
        return _from_columns(
            core.scenarios[e], agents, cols, rewards, self.collisions[e], self.goal_step[e], int(core.clock.t[e])
        )


def zero_residual(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The policy that flies the built-in expert exactly in residual mode."""
    return {a: np.zeros(2, dtype=np.float32) for a in obs}
