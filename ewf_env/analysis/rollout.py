"""Run one episode through the PettingZoo API and keep what the paper's tables and figures need."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..core.formation_env import EWFFormationEnv

Policy = Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]]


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


def _snapshot(env: EWFFormationEnv) -> tuple:
    form = env.position + env.perception.to_formation
    return (
        env.position.copy(),
        env.heading.copy(),
        env.speed.copy(),
        env.expert.e_uav.copy(),
        env.expert.case.copy(),
        form,
        env.alive.copy(),
    )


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
                collisions.append((env.t, a, info["collided_with"]))
        if goal_step is None and env.goal_reached:
            goal_step = env.t
        if on_step is not None:
            on_step(env)
    cols = list(zip(*snaps))
    sc = env.scenario
    return Trajectory(
        dt=sc.dt,
        agents=list(env.possible_agents),
        obstacles=sc.obstacles.copy(),
        goal=sc.goal.copy(),
        position=np.array(cols[0]),
        heading=np.array(cols[1]),
        speed=np.array(cols[2]),
        ewf=np.array(cols[3]),
        speed_case=np.array(cols[4]),
        formation_position=np.array(cols[5]),
        alive=np.array(cols[6]),
        rewards={k: np.array(v) for k, v in rewards.items()},
        collisions=collisions,
        goal_step=goal_step,
        steps=env.t,
        d_safe_obstacle=sc.d_safe_obstacle,
        d_sense_obstacle=sc.d_sense_obstacle,
    )


def zero_residual(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The policy that flies the built-in expert exactly in residual mode."""
    return {a: np.zeros(2, dtype=np.float32) for a in obs}
