"""The PettingZoo ParallelEnv: point-mass UAVs flying a virtual-structure formation past unknown
cylinder obstacles, with the EWF guidance law as the built-in expert."""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from ..guidance.dynamics import step_kinematics, wrap_angle
from ..guidance.expert import ExpertCommand, GuidanceParams, Perception, expert_command, heading_vectors
from ..guidance.formation import (
    advance_reference,
    centroid_anchor,
    structure_direction,
    structure_frame,
    structure_offsets,
)
from .actions import absolute_actions, absolute_commands, action_deviation, residual_commands, validate_actions
from .observation import make_layout
from .outcome import uav_success
from .rewards import REWARD_TERMS, predicted_approach, reward_terms, safety_depths
from .scenario import Scenario, load_scenario
from .sensing import exact_threats, nearest_neighbours, ray_threats
from .world import BulletWorld


def _norm(v: np.ndarray) -> np.ndarray:
    return np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1])


class EWFFormationEnv(ParallelEnv):
    """Formation flight with collision avoidance (Kang, Choi and Kim), as a PettingZoo ParallelEnv.

    **Agents**: ``uav_0`` ... ``uav_{N-1}``, in the scenario's start order (the paper's UAV1..UAV5).

    **Dynamics**: Eq. (33): x' = V cos(theta), y' = V sin(theta), first-order lags on speed and
    heading, explicit Euler with the scenario's ``dt`` (0.02 s). UAVs fly at one altitude.

    **Action** ``Box(-1, 1, (2,), float32)`` per agent, ``a = (a_heading, a_speed)``:

    - ``action_mode="residual"`` (default): theta_c = theta_expert + a_heading * residual_heading_scale,
      V_c = clip(V_expert + a_speed * residual_speed_scale, V_min, V_max). A zero action flies the
      EWF expert exactly. With ``residual_gate="threat"`` the residual is first multiplied by
      (1 - E_uav), the expert's EWF of this step: it acts only where a threat is sensed.
    - ``action_mode="absolute"``: theta_c = pi * a_heading, V_c = V_min + (a_speed + 1)/2 (V_max - V_min).

    Every live agent needs an action: 2 finite real numbers inside [-1, 1] (bools, complex numbers,
    strings and bytes are refused); actions for agents that already left are ignored, unknown names
    are not. A bad action dict raises ``ValueError`` (``TypeError`` if it is not a dict) naming the
    agent and leaves the env unchanged.

    **Observation** (``observation_frame="inertial"``, the default; ``"body"`` is the egocentric,
    O(1)-scaled layout with closest-approach features of ``ewf_env.core.observation.BodyObservationLayout``,
    size 13 + 8k + 6m + R): float32 ``Box`` per agent of size 17 + 5k + 3m + R (k neighbour slots,
    m obstacle slots, R rays; 81 for the paper scenario), inertial frame, metres and m/s, in order
    (slices by name: ``env.layout.slices``; finite bounds per layout, ``observation_bounds``: tight
    for cos/sin, speeds, masks, rays and E, loose for positions):

    ==============  =====  ==============================================================
    position        2      own x, y
    speed           1      own V
    heading         2      cos(theta), sin(theta)
    to_formation    2      P_form - P
    direction       2      dP_form/dt / V_ref (unit direction of the structure; 0 once parked)
    to_look_ahead   2      P_form + K dP_form/dt / V_ref - P (Eq. 9, constant K)
    to_destination  2      own final destination (goal + own slot) - P
    neighbours      5 k    per slot dx, dy, dvx, dvy relative to self, mask; nearest first, only
                           UAVs within ``comm_range``; k = ``k_neighbours`` (default min(N-1, 6))
    obstacles       3 m    per slot dx, dy to the sensed point of one obstacle, mask; nearest first;
                           m = ``k_obstacles`` (default 4)
    rays            R      hit distance / ray length; ray r points at inertial angle 2 pi r / R
    expert          4      the EWF expert's cos(theta_c), sin(theta_c), V_c, E_uav
    ==============  =====  ==============================================================

    Obstacles are unknown: nothing but the rays (or, with ``sensing="exact"``, the exact nearest
    surface point of obstacles within sensing range) tells a UAV about them. The expert (Eqs. 29-31)
    blends over the threats in these slots, so slots must cover every threat within sensing range
    (they do in the paper scenario; raise ``k_neighbours`` / ``k_obstacles`` for dense swarms).
    ``state()`` returns the global state (every UAV's x, y, V, cos, sin, alive flag, then the
    structure anchor and t / max_cycles).

    **Reward**: ``ewf_env.core.rewards`` (terms, the ``reward_profile`` that sets their default
    weights: ``"default"`` or ``"safety"``); in short, the sum of weighted terms, each reported per agent in
    ``infos[agent]["reward_terms"]``: ``formation`` = -w |P_form - P|; ``uav_safety`` =
    -w sum_j max(0, d_safe_uav - d_ij); ``obstacle_safety`` = -w sum_k max(0, d_safe_obstacle - d_ik)
    (surface distance); ``collision`` = -w if the UAV touched anything (pybullet contact);
    ``progress`` = w (decrease of the distance to its destination); ``action`` = -w |a|^2 in
    residual mode (the residual's size) and -w |a - a_expert|^2 in absolute mode (how far the
    command is from the expert's, in the same normalised units); ``goal`` = +w on the step the goal
    is reached.

    **Start**: the scenario's start positions, headings and speeds, plus uniform jitter drawn from
    the env's generator when the scenario asks for it.

    **Episode end**: a UAV that touches an obstacle or another UAV terminates (and leaves
    ``agents`` in that step); every UAV terminates when the formation's centre, as the live UAVs
    place it (mean of P_i - offset_i; P_GC while all fly), is within ``goal_radius`` of the goal;
    every UAV is truncated after ``max_cycles`` steps.

    **Success** (``uav_success()``, ``ewf_env.core.outcome``, the harness's definition): a UAV
    succeeds when the goal is reached and it never touched anything, never entered a safety range
    and is within 0.5 m of its formation position at the goal step; an episode when all do.

    **Version history** (``metadata["name"]``, ``pettingzoo.make("parallel", "ewf/Formation-v1")``):

    - v0 (ewf-env 0.1): the spaces above. Later additions left the default spaces unchanged and so
      kept v0: the ``body`` observation frame, ``k_neighbours`` beyond N - 1 as masked padding, the
      reward terms ``intrusion``, ``entry`` and ``closest_approach`` (weight 0 in the default
      profile, so the default reward is unchanged), the ``safety`` profile, ``residual_gate``.
      Shipped models record the fields they need (config.json ``"observation"``) and
      ``baselines.learned.model_env`` builds an env with them; a mismatch raises an error naming
      the field.
    - v1 (ewf-env 0.2): the same observations, with finite ``Box`` bounds (``observation_bounds``:
      one Box per layout, so checkers stop warning); reset infos carry the step infos' keys;
      ``numeric_infos``; actions for agents that already left are ignored. ``ewf/Formation-v0``
      still makes this env, with a ``FutureWarning``. Models trained on v0 fly v1 unchanged
      (``baselines.learned`` compares shapes); SB3's ``PPO.load(path, env=...)`` compares bounds
      too, so pass ``custom_objects={"observation_space": env.observation_space(agent)}`` there.

    **Infos** (after each step): ``reward_terms``, ``expert_heading``, ``expert_speed``,
    ``ewf`` (E_uav), ``speed_case`` (1, 21, 22), ``heading_cmd``, ``speed_cmd`` (what was flown),
    ``formation_error`` (m), ``collided_with`` (names). ``reset`` returns the same keys (reward
    terms 0, the expert's commands, no contact). With ``numeric_infos=True`` every value is a
    number (``reward_<term>`` for each term, ``collided`` 0/1 for ``collided_with``), which clients
    that turn infos into tensors need: TorchRL's ``PettingZooWrapper``, for example.

    **Agents that leave** (a contact, the goal, ``max_cycles``) are gone from ``agents``; an action
    dict may still hold actions for them (libraries with a fixed agent group send one for every
    agent): those are ignored, while unknown names are rejected.
    """

    metadata = {
        "render_modes": ["rgb_array", "human"],
        "name": "ewf_formation_v1",
        "render_fps": 25,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | dict | Scenario = "paper",
        render_mode: str | None = None,
        max_cycles: int | None = None,
        numeric_infos: bool = False,
        **overrides: Any,
    ) -> None:
        self.numeric_infos = bool(numeric_infos)
        if max_cycles is not None:
            overrides["max_cycles"] = max_cycles
        self.scenario = sc = load_scenario(scenario, **overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.max_cycles = sc.max_cycles
        self.n = n = sc.n_uavs
        self.possible_agents = [f"uav_{i}" for i in range(n)]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        self.guidance = GuidanceParams(
            look_ahead=sc.look_ahead,
            case22_angle=sc.case22_angle,
            v_ref=sc.v_ref,
            v_min=sc.v_min,
            v_max=sc.v_max,
            d_safe_uav=sc.d_safe_uav,
            d_sense_uav=sc.d_sense_uav,
            d_safe_obstacle=sc.d_safe_obstacle,
            d_sense_obstacle=sc.d_sense_obstacle,
            e_g=sc.e_g,
            side_rule=sc.side_rule,
        )
        self.layout = make_layout(sc)
        obs_space = self.layout.space()
        act_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {a: act_space for a in self.possible_agents}
        self.state_space = spaces.Box(-np.inf, np.inf, shape=(6 * n + 3,), dtype=np.float32)
        self.ray_angles = 2.0 * np.pi * np.arange(sc.n_rays) / sc.n_rays
        self.ray_length = sc.rays_reach
        self._offsets_local = structure_offsets(
            sc.formation_offsets, sc.formation_shape, n, sc.formation_spacing, sc.v_half_angle
        )
        self._not_self = ~np.eye(n, dtype=bool)
        self._all_pairs = np.ones((n, n), dtype=bool)
        self._rows = np.arange(n)[:, None]
        self._k = sc.neighbours
        self._world = BulletWorld()
        self._rng = np.random.default_rng()
        self._closed = False
        self._frame_figure = None
        self.t = 0

    # -- PettingZoo API -------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[self._check_agent(agent)]

    def _check_agent(self, agent: str) -> str:
        if not isinstance(agent, str) or agent not in self._index:  # unhashable names too (a list)
            raise KeyError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        return agent

    def reset(self, seed: int | None = None, options: dict | None = None):
        if self._closed:
            raise RuntimeError("reset() after close(): create a new env")
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        sc, n = self.scenario, self.n
        jitter = self._rng.uniform(-1.0, 1.0, size=(n, 2)) * sc.start_jitter
        heading_jitter = self._rng.uniform(-1.0, 1.0, size=n) * sc.heading_jitter
        self.position = sc.start_positions + jitter
        self.heading = wrap_angle(sc.start_headings + heading_jitter)
        self.speed = sc.start_speeds.copy()
        self.alive = np.ones(n, dtype=bool)
        self.t = 0
        self.goal_reached = False
        self.agents = list(self.possible_agents)

        start_center = self.position.mean(axis=0)
        self.structure_heading, self.offsets = structure_frame(start_center, sc.goal, self._offsets_local)
        self.destinations = sc.goal + self.offsets
        self.reference = start_center.copy()
        self.reference_direction = structure_direction(self.reference, sc.goal, 0.0)

        self._world.build(n, sc.uav_radius, sc.altitude, sc.obstacles)
        self._world.push_uavs(self.position, self.alive)
        self._perceive()
        self._dest_distance = _norm(self.destinations - self.position)
        self._contact = np.zeros(n, dtype=bool)
        uu_depth, uo_depth = safety_depths(
            self.true_uav_distances, self.true_obstacle_distances, sc.d_safe_uav, sc.d_safe_obstacle
        )
        self._inside = (uu_depth > 0.0) | (uo_depth > 0.0)
        self._intrusion = self._inside.copy()
        self._goal_error: np.ndarray | None = None
        obs = self._observe()
        e = self.expert
        infos = self._infos(
            self.agents,
            e,
            dict.fromkeys(REWARD_TERMS, np.zeros(n)),
            e.heading,
            e.speed,
            _norm(self.perception.to_formation),
            np.zeros(n, dtype=bool),
            None,
            None,
        )
        return {a: obs[self._index[a]] for a in self.agents}, infos

    def step(self, actions: dict[str, Any]):
        if self._closed:
            raise RuntimeError("step() after close(): create a new env")
        if not self.agents:
            raise RuntimeError("step() with no live agents: call reset() first (or after the episode ended)")
        action = validate_actions(actions, self.agents, self._index, self.n)
        self._ensure_world()
        sc, alive = self.scenario, self.alive
        expert = self.expert
        if sc.action_mode == "residual":
            residual = action
            if sc.residual_gate == "threat":  # acts only where a threat is sensed (E_uav < 1)
                residual = action * (1.0 - expert.e_uav)[:, None]
            heading_cmd, speed_cmd = residual_commands(
                residual,
                expert.heading,
                expert.speed,
                sc.residual_heading_scale,
                sc.residual_speed_scale,
                sc.v_min,
                sc.v_max,
            )
        else:
            heading_cmd, speed_cmd = self.absolute_commands(action)

        new_pos, new_head, new_speed = step_kinematics(
            self.position, self.heading, self.speed, heading_cmd, speed_cmd, sc.dt, sc.tau_heading, sc.tau_speed
        )
        all_alive = bool(alive.all())
        if all_alive:
            self.position, self.heading, self.speed = new_pos, new_head, new_speed
        else:  # UAVs that left the episode stay where they were
            self.position = np.where(alive[:, None], new_pos, self.position)
            self.heading = np.where(alive, new_head, self.heading)
            self.speed = np.where(alive, new_speed, self.speed)
        self.reference, self.reference_direction = advance_reference(self.reference, sc.goal, sc.v_ref, sc.dt)
        self.t += 1

        self._world.push_uavs(self.position, alive)
        touch_uu, touch_uo = self._world.contacts(self.n)
        self._perceive()
        obs = self._observe()

        # rewards, from the true geometry
        d_uu, d_uo = self.true_uav_distances, self.true_obstacle_distances
        form_err = _norm(self.perception.to_formation)
        dest = _norm(self.destinations - self.position)
        collided = alive & (touch_uu.any(axis=1) | touch_uo.any(axis=1))
        # the structure's centre as the live UAVs place it: P_GC when all fly, and still the
        # centre of the formation (not of the survivors' slots) once some have left
        goal_reached = False
        if alive.any():
            centre = (
                self.position.sum(axis=0) / self.n
                if all_alive
                else (self.position[alive] - self.offsets[alive]).mean(axis=0)
            )
            goal_reached = math.dist(centre.tolist(), sc.goal.tolist()) <= sc.goal_radius
        uu_depth, uo_depth = safety_depths(d_uu, d_uo, sc.d_safe_uav, sc.d_safe_obstacle)
        inside = (uu_depth > 0.0) | (uo_depth > 0.0)
        entered = inside & ~self._inside
        self._inside = inside
        self._intrusion |= inside
        self._contact |= collided
        if goal_reached:
            self._goal_error = np.where(alive & ~collided, form_err, np.nan)
        approach = None
        if sc.w_closest_approach != 0.0:
            approach = predicted_approach(
                self.position,
                self._own_dir * self.speed[:, None],
                np.isfinite(d_uu),
                sc.obstacles,
                self.alive,
                sc.d_safe_uav,
                sc.d_safe_obstacle,
            )
        expert_action = None if sc.action_mode == "residual" else self.absolute_actions(expert.heading, expert.speed)
        terms = reward_terms(
            sc,
            form_err,
            uu_depth,
            uo_depth,
            inside,
            entered,
            approach,
            collided,
            self._dest_distance - dest,
            action_deviation(action, expert_action),
            goal_reached,
        )
        self._dest_distance = dest
        self.goal_reached = goal_reached
        reward = sum(terms.values())
        truncated = self.t >= self.max_cycles

        observations, rewards, terminations, truncations = {}, {}, {}, {}
        reward_l, collided_l = reward.tolist(), collided.tolist()
        for a in self.agents:
            i = self._index[a]
            observations[a] = obs[i]
            rewards[a] = reward_l[i]
            terminations[a] = collided_l[i] or goal_reached
            truncations[a] = truncated
        infos = self._infos(self.agents, expert, terms, heading_cmd, speed_cmd, form_err, collided, touch_uu, touch_uo)
        self.alive = alive & ~collided
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _infos(
        self,
        agents: list[str],
        expert: ExpertCommand,
        terms: dict[str, np.ndarray],
        heading_cmd: np.ndarray,
        speed_cmd: np.ndarray,
        form_err: np.ndarray,
        collided: np.ndarray,
        touch_uu: np.ndarray | None,
        touch_uo: np.ndarray | None,
    ) -> dict[str, dict[str, Any]]:
        """Per-agent infos of the step that flew ``expert``'s command (plus the residual); reset gives
        the same keys (zero reward terms, the expert's commands)."""
        names = self.possible_agents
        term_names = tuple(terms)
        per_agent_terms = list(zip(*(v.tolist() for v in terms.values())))  # [i] = agent i's terms
        e_head, e_speed, e_ewf = expert.heading.tolist(), expert.speed.tolist(), expert.e_uav.tolist()
        e_case, h_cmd, v_cmd = expert.case.tolist(), heading_cmd.tolist(), speed_cmd.tolist()
        err_l, collided_l = form_err.tolist(), collided.tolist()
        infos = {}
        for a in agents:
            i = self._index[a]
            info: dict[str, Any] = {
                "reward_terms": dict(zip(term_names, per_agent_terms[i])),
                "expert_heading": e_head[i],
                "expert_speed": e_speed[i],
                "ewf": e_ewf[i],
                "speed_case": e_case[i],
                "heading_cmd": h_cmd[i],
                "speed_cmd": v_cmd[i],
                "formation_error": err_l[i],
                "collided_with": [names[j] for j in np.nonzero(touch_uu[i])[0]]
                + [f"obstacle_{m}" for m in np.nonzero(touch_uo[i])[0]]
                if collided_l[i]
                else [],
            }
            if self.numeric_infos:  # numbers only, for clients that turn infos into tensors (TorchRL)
                info.update({f"reward_{k}": v for k, v in info.pop("reward_terms").items()})
                info["collided"] = float(bool(info.pop("collided_with")))
            infos[a] = info
        return infos

    def state(self) -> np.ndarray:
        if not hasattr(self, "position"):
            raise RuntimeError("state() before reset(): call reset() first")
        per_uav = np.stack(
            [
                self.position[:, 0],
                self.position[:, 1],
                self.speed,
                np.cos(self.heading),
                np.sin(self.heading),
                self.alive.astype(float),
            ],
            axis=1,
        )
        return np.concatenate([per_uav.ravel(), self.anchor, [self.t / self.max_cycles]]).astype(np.float32)

    def uav_success(self) -> np.ndarray:
        """(N,) bool: which UAVs have succeeded so far in this episode (``ewf_env.core.outcome``: goal
        reached, no contact, never inside a safety range, recovered at the goal step); all False
        until the goal is reached."""
        return uav_success(self.goal_reached, self._contact, self._intrusion, self._goal_error)

    @property
    def anchor(self) -> np.ndarray:
        """The structure anchor: the reference point, or the mean of the live UAVs' estimates."""
        return self._anchor

    @property
    def world(self):
        """The pybullet world (``ewf_env.core.world.BulletWorld``) of this env."""
        return self._world

    # -- the two action modes (ewf_env.core.actions) --------------------------------------------
    def absolute_commands(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Absolute mode: normalised actions (N, 2) -> (heading, speed) commands."""
        return absolute_commands(action, self.scenario.v_min, self.scenario.v_max)

    def absolute_actions(self, heading: np.ndarray, speed: np.ndarray) -> np.ndarray:
        """Absolute mode: (heading, speed) commands -> normalised actions (N, 2), the inverse."""
        return absolute_actions(heading, speed, self.scenario.v_min, self.scenario.v_max)

    def render(self):
        if self._closed:  # never reopen a pybullet client on a closed env
            raise RuntimeError("render() after close(): create a new env")
        if self.render_mode is None:
            return None
        if not hasattr(self, "position"):
            raise RuntimeError("render() before reset(): call reset() first")
        from .render import render_frame, show_frame

        self._ensure_world()
        frame = render_frame(self)
        if self.render_mode == "rgb_array":
            return frame
        self._frame_figure = show_frame(frame, self._frame_figure)
        return None

    def close(self) -> None:
        self._world.close()
        self._closed = True
        if self._frame_figure is not None:
            from .render import close_figure

            close_figure(self._frame_figure)
            self._frame_figure = None

    # -- internals ------------------------------------------------------------------------------
    def _ensure_world(self) -> None:
        """A copied or unpickled env has no pybullet client: rebuild the world from the state."""
        if self._world._client is None:
            sc = self.scenario
            self._world.build(self.n, sc.uav_radius, sc.altitude, sc.obstacles)
            self._world.push_uavs(self.position, self.alive)

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["_world"] = copy.copy(self._world)  # never share a world (or its client) with a copy
        state["_frame_figure"] = None
        return state

    def _perceive(self) -> None:
        """What every UAV knows now (self.perception) and the expert's command on it (self.expert)."""
        sc, n, pos, alive = self.scenario, self.n, self.position, self.alive
        own_dir = heading_vectors(self.heading)  # shared by velocities, the expert and encode
        vel = own_dir * self.speed[:, None]
        dxy = pos[None, :, :] - pos[:, None, :]  # [i, j] = P_j - P_i
        d_uu = np.sqrt(dxy[..., 0] ** 2 + dxy[..., 1] ** 2)
        all_alive = bool(alive.all())
        pair_alive = self._all_pairs if all_alive else alive[:, None] & alive[None, :]
        heard = pair_alive if sc.comm_range is None else pair_alive & (d_uu <= sc.comm_range)
        others = heard & self._not_self

        if sc.anchor == "reference":
            anchor = self.reference
            direction = np.empty((n, 2))
            direction[:] = self.reference_direction
            self._anchor = anchor
        else:
            anchor = centroid_anchor(pos, self.offsets, heard | ~self._not_self)
            direction = structure_direction(anchor, sc.goal, sc.v_ref * sc.dt)
            self._anchor = anchor[alive].mean(axis=0) if alive.any() else self._anchor

        rows = self._rows
        cand = np.where(others, d_uu, np.inf)
        order = nearest_neighbours(cand, self._k)
        nb_mask = np.isfinite(cand[rows, order])
        nb_rel = dxy[rows, order]
        nb_vel = vel[order] - vel[:, None, :]
        if not nb_mask.all():
            nb_rel = np.where(nb_mask[..., None], nb_rel, 0.0)
            nb_vel = np.where(nb_mask[..., None], nb_vel, 0.0)

        # obstacles: true geometry (for rewards, metrics and exact sensing) and rays
        obst = sc.obstacles
        ox = obst[None, :, 0] - pos[:, None, 0]
        oy = obst[None, :, 1] - pos[:, None, 1]
        centre_dist = np.hypot(ox, oy)
        surface = centre_dist - obst[None, :, 2]
        self.true_obstacle_distances = surface if all_alive else np.where(alive[:, None], surface, np.inf)
        self.true_uav_distances = np.where(pair_alive & self._not_self, d_uu, np.inf)

        ray_dist, ray_hit, ray_normal = self._world.cast_rays(pos, alive, self.ray_angles, self.ray_length, surface)
        self.ray_distances, self.ray_hits = ray_dist, ray_hit
        if sc.sensing == "rays":
            ob_rel, ob_mask = ray_threats(
                pos, self.ray_angles, ray_dist, ray_hit, ray_normal, sc.k_obstacles, sc.threat_estimate
            )
        else:
            ob_rel, ob_mask = exact_threats(pos, obst, alive, sc.d_sense_obstacle, sc.k_obstacles)

        self.perception = Perception(
            position=pos,
            heading=self.heading,
            speed=self.speed,
            to_formation=anchor + self.offsets - pos,
            direction=direction,
            to_destination=self.destinations - pos,
            neighbour_rel=nb_rel,
            neighbour_vel=nb_vel,
            neighbour_mask=nb_mask,
            obstacle_rel=ob_rel,
            obstacle_mask=ob_mask,
        )
        self.expert: ExpertCommand = expert_command(self.perception, self.guidance, own_dir)
        self._own_dir = own_dir

    def _observe(self) -> np.ndarray:
        e = self.expert
        rays = self.ray_distances / self.ray_length
        return self.layout.encode(self.perception, rays, e.heading, e.speed, e.e_uav, self._own_dir)
