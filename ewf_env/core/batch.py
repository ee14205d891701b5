"""The batched core: E fields of up to N UAVs stepped at once, in one pybullet world.

``FieldBatch`` holds the state of every field as (E, N, ...) arrays and steps them together:
guidance, dynamics, perception, observation and rewards are vectorised over (E, N), with one
``rayTestBatch`` and one contact query per step for all fields (``world.BulletWorld``'s altitude
layers). ``EWFFormationEnv`` (the PettingZoo ParallelEnv) is its E = 1 view and
``vector.VectorFormationEnv`` its batched view: nothing is written twice.

**Which fields can share a batch** (``check_batch``): every scenario field must be equal except
those of a field's layout part (``scenario.FieldLayout``: the name, step limit, start, formation,
goal, obstacles, ray length); ``k_neighbours`` must resolve to the same slot count (the
observation size). So the fields of one suite tier batch together.

**Padding rule**: N is the largest UAV count and M the largest obstacle count of the batch. A
field with fewer UAVs has padding rows that are never alive (no agent, parked below every layer,
zero action, masked from every pairwise quantity); a field with fewer obstacles has padding
obstacles at infinite distance. Reductions over the UAV and obstacle axes are sequential sums
(``ordered_sum``), so padding adds exact zeros at the end and a field flies bit for bit as it
does alone (tests/test_vector_env.py).
"""

from __future__ import annotations

import copy
import dataclasses
import math

import numpy as np

from ..guidance.dynamics import step_kinematics, wrap_angle
from ..guidance.expert import ExpertCommand, GuidanceParams, Perception, expert_command, heading_vectors
from ..guidance.formation import (
    advance_reference,
    centroid_anchor,
    distance_to,
    structure_direction,
    structure_frame,
    structure_offsets,
)
from .actions import absolute_actions, absolute_commands, action_deviation, residual_commands
from .observation import make_layout
from .rewards import predicted_approach, reward_terms, safety_depths
from .scenario import FIELD_NAMES, LAYOUT_FIELDS, Scenario, ScenarioError
from .sensing import exact_threats, nearest_neighbours, ray_threats
from .state import Clock, Geometry, Kinematics, Outcome, Sensed, Snapshot, StepResult, Structure, flat_rows
from .world import BulletWorld

NEAR_MARGIN = 1.0  # m beyond touching within which a UAV's sphere is kept in the pybullet world


def norm(v: np.ndarray) -> np.ndarray:
    """|v| over the last axis of size 2."""
    return np.sqrt(v[..., 0] * v[..., 0] + v[..., 1] * v[..., 1])


def _same(a, b) -> bool:
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return isinstance(a, np.ndarray) and isinstance(b, np.ndarray) and np.array_equal(a, b)
    return a == b


def batch_key(sc: Scenario) -> tuple:
    """A hashable key equal for scenarios that can share a batch (``check_batch``)."""
    shared = (getattr(sc, name) for name in FIELD_NAMES if name not in LAYOUT_FIELDS)
    return (*(v.tobytes() if isinstance(v, np.ndarray) else v for v in shared), sc.neighbours)


def check_batch(scenarios: list[Scenario]) -> None:
    """Raise ``ScenarioError`` naming the field index and scenario field where a scenario cannot
    share a batch with scenario 0."""
    first = scenarios[0]
    for e, sc in enumerate(scenarios[1:], start=1):
        for name in FIELD_NAMES:
            if name not in LAYOUT_FIELDS and not _same(getattr(sc, name), getattr(first, name)):
                raise ScenarioError(
                    f"field {e}: {name} = {getattr(sc, name)!r} differs from field 0's {getattr(first, name)!r}; "
                    f"the fields of one batch may differ only in their layout part {sorted(LAYOUT_FIELDS)}"
                )
        if sc.neighbours != first.neighbours:
            raise ScenarioError(
                f"field {e}: k_neighbours resolves to {sc.neighbours} slots, field 0's to {first.neighbours}; "
                "set k_neighbours explicitly so that every field has the same observation size"
            )


class FieldBatch:
    """The state and the step of E fields (see the module docstring).

    The state, typed in groups (``core.state``), arrays (E, N, ...) per UAV and (E, ...) per field:
    ``geometry`` (what the scenario and the start fix), ``kin`` (positions, headings, speeds, who
    flies), ``structure`` (the virtual structure's reference and anchor), ``clock``, ``outcome``
    (what success is decided on), ``sensed`` (true distances, rays). What the guidance law reads
    and writes (``perception``, ``expert``, ``sensed``'s rays) is flat over the U = E N UAV rows,
    made by ``state.flat_rows`` (row e N + i is UAV i of field e)."""

    def __init__(self, scenarios: list[Scenario], n_slots: int = 0) -> None:
        """``n_slots``: UAV slots per field, at least the largest UAV count (more leave room for
        scenarios set later with ``set_scenario``)."""
        check_batch(scenarios)
        self.scenarios = list(scenarios)
        sc = self.sc = scenarios[0]  # the shared fields
        self.E = len(scenarios)
        self.N = max(max(s.n_uavs for s in scenarios), int(n_slots))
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
        self.ray_angles = 2.0 * np.pi * np.arange(sc.n_rays) / sc.n_rays
        self.k = sc.neighbours
        self.not_self = ~np.eye(self.N, dtype=bool)
        self.field_of_row = np.repeat(np.arange(self.E), self.N)
        rows = np.arange(self.E * self.N).reshape(self.E, self.N, 1)  # flat offsets of (E, N, k) gathers
        self._pair_base, self._uav_base = rows * self.N, rows - rows % self.N
        self.world = BulletWorld()
        self.push_all = False  # True: every sphere placed every step (the check of _near)
        self.rngs = [np.random.default_rng() for _ in range(self.E)]
        E, N = self.E, self.N
        self.geometry = Geometry.zeros(E, N)
        self.kin = Kinematics.zeros(E, N)
        self.structure = Structure.zeros(E)
        self.clock = Clock.zeros(E)
        self.outcome = Outcome.zeros(E, N)
        self.sensed: Sensed | None = None  # set by perceive
        for e, s in enumerate(scenarios):
            self._set_geometry(e, s)

    def _set_geometry(self, e: int, s: Scenario) -> None:
        n = s.n_uavs
        self.scenarios[e] = s
        self.geometry.n[e] = n
        self.geometry.valid[e] = np.arange(self.N) < n
        self.geometry.offsets_local[e] = 0.0
        self.geometry.offsets_local[e, :n] = structure_offsets(
            s.formation_offsets, s.formation_shape, n, s.formation_spacing, s.v_half_angle
        )
        self.geometry.spacing[e] = s.formation_spacing
        self.geometry.ray_length[e] = s.rays_reach
        self._row_ray_length = self.geometry.ray_length[self.field_of_row]  # per UAV row
        self._row_spacing = self.geometry.spacing[self.field_of_row]
        self.clock.max_cycles[e] = s.max_cycles
        self.geometry.goal[e] = s.goal

    def set_scenario(self, e: int, s: Scenario) -> None:
        """Fly scenario ``s`` in field ``e`` from its next reset (it must fit the batch: same shared
        fields, at most N UAVs)."""
        check_batch([self.sc, s])
        if s.n_uavs > self.N:
            raise ScenarioError(f"field {e}: {s.n_uavs} UAVs, but this batch has {self.N} UAV slots")
        self._set_geometry(e, s)

    # -- reset ------------------------------------------------------------------------------------
    def reset_fields(self, fields: list[int], seeds: list[int | None] | None = None) -> None:
        """Start fields ``fields`` afresh (each from its own generator, reseeded where a seed is
        given), then perceive every field."""
        rebuild = self.world._client is None or self.world.n_fields != self.E
        if rebuild:
            self.world.build_fields([self._bodies(e) for e in range(self.E)])
        for j, e in enumerate(fields):
            seed = None if seeds is None else seeds[j]
            if seed is not None:
                self.rngs[e] = np.random.default_rng(seed)
            self._reset_field(e)
            if not rebuild:
                self.world.set_field(e, *self._bodies(e))
        self.world.push(self.kin.position, self.kin.alive)
        self.perceive()
        for e in fields:
            self.outcome.dest_distance[e] = norm(self.geometry.destinations[e] - self.kin.position[e])
            uu, uo = safety_depths(
                self.sensed.true_uav_distances[e],
                self.sensed.true_obstacle_distances[e],
                self.sc.d_safe_uav,
                self.sc.d_safe_obstacle,
            )
            self.outcome.inside[e] = (uu > 0.0) | (uo > 0.0)
        self.outcome.intrusion[fields] = self.outcome.inside[fields]

    def _bodies(self, e: int) -> tuple:
        s = self.scenarios[e]
        return (s.n_uavs, s.uav_radius, s.altitude, s.obstacles)

    def _reset_field(self, e: int) -> None:
        s, n, rng = self.scenarios[e], int(self.geometry.n[e]), self.rngs[e]
        jitter = rng.uniform(-1.0, 1.0, size=(n, 2)) * s.start_jitter
        heading_jitter = rng.uniform(-1.0, 1.0, size=n) * s.heading_jitter
        self.kin.position[e] = 0.0
        self.kin.heading[e] = 0.0
        self.kin.speed[e] = 0.0
        self.kin.position[e, :n] = s.start_positions + jitter
        self.kin.heading[e, :n] = wrap_angle(s.start_headings + heading_jitter)
        self.kin.speed[e, :n] = s.start_speeds
        self.kin.alive[e] = self.geometry.valid[e]
        self.clock.t[e] = 0
        self.outcome.goal_reached[e] = False
        start_center = self.kin.position[e, :n].mean(axis=0)
        self.geometry.structure_heading[e], offsets = structure_frame(
            start_center, s.goal, self.geometry.offsets_local[e, :n]
        )
        self.geometry.offsets[e] = 0.0
        self.geometry.offsets[e, :n] = offsets
        self.geometry.destinations[e] = 0.0
        self.geometry.destinations[e, :n] = s.goal + offsets
        self.structure.reference[e] = start_center
        self.structure.reference_direction[e] = structure_direction(start_center, s.goal, 0.0)
        self.outcome.contact[e] = False
        self.outcome.goal_error[e] = np.nan
        self.outcome.goal_error_set[e] = False

    # -- perception -----------------------------------------------------------------------------
    def perceive(self) -> None:
        """What every UAV knows now (``perception``) and the expert's command on it (``expert``)."""
        sc, E, N = self.sc, self.E, self.N
        pos, alive = self.kin.position, self.kin.alive
        own_dir = heading_vectors(flat_rows(self.kin.heading))  # shared by velocities, the expert and encode
        vel = (own_dir * flat_rows(self.kin.speed)[:, None]).reshape(E, N, 2)
        # per component: a trailing axis of size 2 makes numpy's inner loops 2 long (10x slower)
        px, py = pos[..., 0].copy(), pos[..., 1].copy()
        dx = px[:, None, :] - px[:, :, None]  # [e, i, j] = x_j - x_i
        dy = py[:, None, :] - py[:, :, None]
        d_uu = np.sqrt(dx * dx + dy * dy)
        pair_alive = alive[:, :, None] & alive[:, None, :]
        heard = pair_alive if sc.comm_range is None else pair_alive & (d_uu <= sc.comm_range)
        others = heard & self.not_self

        if sc.anchor == "reference":
            anchor = self.structure.reference[:, None, :]
            direction = self.structure.reference_direction[self.field_of_row]
            self.structure.anchor = self.structure.reference.copy()
        else:
            anchor = centroid_anchor(pos, self.geometry.offsets, heard | ~self.not_self)
            direction = structure_direction(anchor, self.geometry.goal[:, None, :], sc.v_ref * sc.dt)
            for e in range(E):  # the live UAVs' mean estimate (kept once none is left)
                if alive[e].any():
                    self.structure.anchor[e] = anchor[e][alive[e]].mean(axis=0)

        # the candidates are the true distances when every live UAV hears every other
        true_uu = np.where(pair_alive & self.not_self, d_uu, np.inf)
        cand = true_uu if sc.comm_range is None else np.where(others, d_uu, np.inf)
        order = nearest_neighbours(cand, self.k)  # (E, N, k)
        # gathers as flat takes: [e, i, order] of an (E, N, N) array, [e, order] of an (E, N) one
        pair, uav = order + self._pair_base, order + self._uav_base
        nb_mask = np.isfinite(cand.take(pair))
        nb_rel = np.empty(order.shape + (2,))
        nb_rel[..., 0], nb_rel[..., 1] = dx.take(pair), dy.take(pair)
        vx, vy = vel[..., 0].copy(), vel[..., 1].copy()
        nb_vel = np.empty(order.shape + (2,))
        nb_vel[..., 0] = vx.take(uav) - vx[:, :, None]
        nb_vel[..., 1] = vy.take(uav) - vy[:, :, None]
        if not nb_mask.all():
            nb_rel = np.where(nb_mask[..., None], nb_rel, 0.0)
            nb_vel = np.where(nb_mask[..., None], nb_vel, 0.0)

        # obstacles: true geometry (for rewards, metrics and exact sensing) and rays
        obst, ovalid = self.world.obstacles, self.world.obstacle_valid  # (E, M, 3), (E, M)
        ox = obst[:, None, :, 0] - pos[:, :, None, 0]
        oy = obst[:, None, :, 1] - pos[:, :, None, 1]
        surface = np.where(ovalid[:, None, :], np.hypot(ox, oy) - obst[:, None, :, 2], np.inf)
        true_uo = np.where(alive[..., None], surface, np.inf)

        rows = self.field_of_row
        flat_pos, flat_alive = flat_rows(pos), flat_rows(alive)
        ray_len = self._row_ray_length
        ray_dist, ray_hit, hits = self.world.scan(
            flat_pos, flat_alive, self.ray_angles, ray_len, flat_rows(surface), rows
        )
        if sc.sensing == "rays":
            ob_rel, ob_mask = ray_threats(
                flat_pos, self.ray_angles, ray_dist, ray_hit, None, sc.k_obstacles, sc.threat_estimate, hits
            )
        else:
            ob_rel, ob_mask = exact_threats(
                flat_pos, obst[rows], flat_alive, sc.d_sense_obstacle, sc.k_obstacles, ovalid[rows]
            )

        self.perception = Perception(
            position=flat_pos,
            heading=flat_rows(self.kin.heading),
            speed=flat_rows(self.kin.speed),
            to_formation=flat_rows(anchor + self.geometry.offsets - pos),
            direction=direction.reshape(-1, 2),
            to_destination=flat_rows(self.geometry.destinations - pos),
            neighbour_rel=flat_rows(nb_rel),
            neighbour_vel=flat_rows(nb_vel),
            neighbour_mask=flat_rows(nb_mask),
            obstacle_rel=ob_rel,
            obstacle_mask=ob_mask,
        )
        self.expert: ExpertCommand = expert_command(self.perception, self.guidance, own_dir)
        self.sensed = Sensed(true_uu, true_uo, ray_dist, ray_hit, own_dir)

    def observe(self) -> np.ndarray:
        """(U, obs_dim) float32 observations of every UAV row."""
        e = self.expert
        rays = self.sensed.ray_distances / self._row_ray_length[:, None]
        return self.layout.encode(
            self.perception, rays, e.heading, e.speed, e.e_uav, self.sensed.own_dir, self._row_spacing
        )

    # -- step -----------------------------------------------------------------------------------
    def commands(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(heading, speed) commands (U,) of actions (U, 2) on this step's expert."""
        sc, expert = self.sc, self.expert
        if sc.action_mode == "residual":
            residual = action
            if sc.residual_gate == "threat":  # acts only where a threat is sensed (E_uav < 1)
                residual = action * (1.0 - expert.e_uav)[:, None]
            return residual_commands(
                residual,
                expert.heading,
                expert.speed,
                sc.residual_heading_scale,
                sc.residual_speed_scale,
                sc.v_min,
                sc.v_max,
            )
        return absolute_commands(action, sc.v_min, sc.v_max)

    def snapshot(self) -> Snapshot:
        """The trajectory quantities of every field now (views of the state: copy to keep)."""
        return Snapshot.of(self)

    def step(self, action: np.ndarray, hold: np.ndarray | None = None) -> StepResult:
        """Step every field with validated actions (E, N, 2) (padding and departed rows ignored);
        fields where ``hold`` (E,) is True keep their state (an action-repeat loop that has
        stopped for them, a field waiting for its reset) and their outputs are meaningless."""
        self.ensure_world()
        sc, E, N = self.sc, self.E, self.N
        flat_action = flat_rows(action)
        expert = self.expert
        heading_cmd, speed_cmd = self.commands(flat_action)
        alive = self.kin.alive
        held = np.zeros(E, dtype=bool) if hold is None else np.asarray(hold, dtype=bool)
        any_held = bool(held.any())  # without, every keep-where-held below is the identity: skipped
        moving = alive & ~held[:, None] if any_held else alive
        position, heading, speed = flat_rows(self.kin.position), flat_rows(self.kin.heading), flat_rows(self.kin.speed)
        new_pos, new_head, new_speed = step_kinematics(
            position,
            heading,
            speed,
            heading_cmd,
            speed_cmd,
            sc.dt,
            sc.tau_heading,
            sc.tau_speed,
        )
        if not moving.all():  # UAVs that left the episode stay where they were
            flat_alive = flat_rows(moving)
            new_pos = np.where(flat_alive[:, None], new_pos, position)
            new_head, new_speed = np.where(flat_alive, new_head, heading), np.where(flat_alive, new_speed, speed)
        self.kin.position, self.kin.heading = new_pos.reshape(E, N, 2), new_head.reshape(E, N)
        self.kin.speed = new_speed.reshape(E, N)
        reference, direction = advance_reference(self.structure.reference, self.geometry.goal, sc.v_ref, sc.dt)
        if any_held:
            reference = np.where(held[:, None], self.structure.reference, reference)
            direction = np.where(held[:, None], self.structure.reference_direction, direction)
        self.structure.reference, self.structure.reference_direction = reference, direction
        self.clock.t += ~held

        self.world.push(self.kin.position, alive, None if self.push_all else self._near(speed.reshape(E, N)))
        touch_uu, touch_uo = self.world.contacts_batch(N)
        self.perceive()
        obs = self.observe().reshape(E, N, -1)

        # rewards, from the true geometry
        d_uu, d_uo = self.sensed.true_uav_distances, self.sensed.true_obstacle_distances
        form_err = norm(self.perception.to_formation).reshape(E, N)
        dest = norm(self.geometry.destinations - self.kin.position)
        collided = moving & (touch_uu.any(axis=2) | touch_uo.any(axis=2))
        goal_reached = self._goal_check()
        if any_held:
            goal_reached = np.where(held, self.outcome.goal_reached, goal_reached)
        uu_depth, uo_depth = safety_depths(d_uu, d_uo, sc.d_safe_uav, sc.d_safe_obstacle)
        inside = (uu_depth > 0.0) | (uo_depth > 0.0)
        entered = inside & ~self.outcome.inside
        self.outcome.inside = np.where(held[:, None], self.outcome.inside, inside) if any_held else inside
        self.outcome.intrusion |= inside & ~held[:, None] if any_held else inside
        self.outcome.contact |= collided
        for e in np.nonzero(goal_reached & ~held)[0] if goal_reached.any() else ():
            self.outcome.goal_error[e] = np.where(alive[e] & ~collided[e], form_err[e], np.nan)
            self.outcome.goal_error_set[e] = True
        approach = None
        if sc.w_closest_approach != 0.0:
            approach = predicted_approach(
                self.kin.position,
                (self.sensed.own_dir * flat_rows(self.kin.speed)[:, None]).reshape(E, N, 2),
                np.isfinite(d_uu),
                self.world.obstacles,
                alive,
                sc.d_safe_uav,
                sc.d_safe_obstacle,
                obstacle_valid=self.world.obstacle_valid,
            ).reshape(-1)
        expert_action = (
            None if sc.action_mode == "residual" else absolute_actions(expert.heading, expert.speed, sc.v_min, sc.v_max)
        )
        terms = reward_terms(
            sc,
            flat_rows(form_err),
            flat_rows(uu_depth),
            flat_rows(uo_depth),
            flat_rows(inside),
            flat_rows(entered),
            approach,
            flat_rows(collided),
            flat_rows(self.outcome.dest_distance - dest),
            action_deviation(flat_action, expert_action),
            np.repeat(goal_reached, N),
        )
        terms = {k: v.reshape(E, N) for k, v in terms.items()}
        self.outcome.dest_distance = np.where(held[:, None], self.outcome.dest_distance, dest) if any_held else dest
        self.outcome.goal_reached = goal_reached
        reward = sum(terms.values())
        truncated = np.repeat((self.clock.t >= self.clock.max_cycles)[:, None], N, axis=1)
        terminated = collided | goal_reached[:, None]
        self.kin.alive = alive & ~collided
        return StepResult(
            obs=obs,
            reward=reward,
            terms=terms,
            terminated=terminated,
            truncated=truncated,
            collided=collided,
            touch_uu=touch_uu,
            touch_uo=touch_uo,
            heading_cmd=heading_cmd.reshape(E, N),
            speed_cmd=speed_cmd.reshape(E, N),
            formation_error=form_err,
            expert_heading=expert.heading.reshape(E, N),
            expert_speed=expert.speed.reshape(E, N),
            ewf=expert.e_uav.reshape(E, N),
            speed_case=expert.case.reshape(E, N),
            alive_before=alive,
        )

    def _near(self, speed: np.ndarray) -> np.ndarray:
        """(E, N) UAVs that may touch something after this step (from the distances of the last
        perception, less the distance flown): only their spheres need to be in the world."""
        sc, move = self.sc, speed * self.sc.dt
        gap_o = self.sensed.true_obstacle_distances.min(axis=2, initial=np.inf) - move
        gap_u = (self.sensed.true_uav_distances - move[:, :, None] - move[:, None, :]).min(axis=2, initial=np.inf)
        return (gap_o <= sc.uav_radius + NEAR_MARGIN) | (gap_u <= 2.0 * sc.uav_radius + NEAR_MARGIN)

    def _goal_check(self) -> np.ndarray:
        """(E,) the formation's centre, as the live UAVs place it, is within goal_radius: P_GC when
        all fly, and still the centre of the formation (not of the survivors' slots) once some
        have left. Sums run in order over the UAV axis (padding and departed UAVs add exact
        zeros), distances are ``math.dist``'s: a field decides as it does alone."""
        if self.E == 1:  # one field: the scalar form (the single env's hot path), the same operations
            n, alive = int(self.geometry.n[0]), self.kin.alive[0, : self.geometry.n[0]]
            if not alive.any():
                return np.zeros(1, dtype=bool)
            pos = self.kin.position[0, :n]
            centre = (
                pos.sum(axis=0) / n if alive.all() else (pos[alive] - self.geometry.offsets[0, :n][alive]).mean(axis=0)
            )
            return np.array([math.dist(centre.tolist(), self.geometry.goal[0].tolist()) <= self.sc.goal_radius])
        alive, valid = self.kin.alive, self.geometry.valid
        every = (alive == valid).all(axis=1)
        p_gc = (
            np.add.accumulate(np.where(valid[..., None], self.kin.position, 0.0), axis=1)[:, -1]
            / self.geometry.n[:, None]
        )
        live = np.where(alive[..., None], self.kin.position - self.geometry.offsets, 0.0)
        count = np.maximum(alive.sum(axis=1), 1)
        centre = np.where(every[:, None], p_gc, np.add.accumulate(live, axis=1)[:, -1] / count[:, None])
        return alive.any(axis=1) & (distance_to(centre, self.geometry.goal) <= self.sc.goal_radius)

    # -- life cycle ----------------------------------------------------------------------------
    def ensure_world(self) -> None:
        """A copied or unpickled batch has no pybullet client: rebuild the world from the state."""
        if self.world._client is None:
            self.world.build_fields([self._bodies(e) for e in range(self.E)])
            self.world.push(self.kin.position, self.kin.alive)

    def __getstate__(self) -> dict:
        # arrays are updated in place, so a copy gets its own; never share a world (or its client)
        state = {
            k: v.copy() if isinstance(v, np.ndarray) else copy.deepcopy(v) if dataclasses.is_dataclass(v) else v
            for k, v in self.__dict__.items()
        }
        state["world"] = copy.copy(self.world)
        state["rngs"] = list(self.rngs)
        return state

    def close(self) -> None:
        self.world.close()
