"""The per-UAV observation vector: its layout, its bounds, and how to read a Perception back.

All vectors are in the inertial frame (as in the paper, Eq. 1), in metres and m/s.

=====================  ====  =====================================================================
field                  size  meaning
=====================  ====  =====================================================================
position               2     own x, y
speed                  1     own V
heading                2     cos(theta), sin(theta)
to_formation           2     P_form - P (vector to the formation position)
direction              2     dP_form/dt / V_ref (unit direction of the structure, 0 once parked)
to_look_ahead          2     P_form + K dP_form/dt / V_ref - P (Eq. 9 look-ahead point, constant K)
to_destination         2     own final destination (goal + own slot) - P
neighbours             5 k   per slot: dx, dy, dvx, dvy (relative to self), mask; nearest first,
                             only UAVs within communication range
obstacles              3 m   per slot: dx, dy to the nearest sensed point of one obstacle, mask;
                             nearest first, only obstacles sensed (by rays, unless sensing="exact")
rays                   R     hit distance / ray length per ray (1 = nothing within range); ray r
                             points at inertial angle 2 pi r / R
expert                 4     the EWF expert's command: cos(theta_c), sin(theta_c), V_c, E_uav
=====================  ====  =====================================================================
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from gymnasium import spaces

from ..guidance.barrier import Surroundings
from ..guidance.dynamics import closest_approach, closing_speed
from ..guidance.expert import Perception
from .rewards import CPA_HORIZON

E_UAV_COLUMN = -1  # both layouts end with the expert's four columns, E_uav last (a test checks)


@dataclass(frozen=True)
class ObservationBounds:
    """Bounds that hold for every observation of every valid scenario with the same ``v_max``, in m
    and m/s: ``position`` (|x|, |y| of any UAV), ``speed`` (any UAV's V), ``offset`` (|component|
    of a vector from a UAV to a formation point or destination), ``separation`` (|component| of a
    UAV-UAV vector) and ``obstacle`` (|component| of a UAV-to-sensed-point vector)."""

    position: float = math.inf
    speed: float = math.inf
    offset: float = math.inf
    separation: float = math.inf
    obstacle: float = math.inf


def observation_bounds(sc) -> ObservationBounds:
    """Bounds from ``v_max`` and the scenario schema's ranges (``core.scenario``), not from one
    field's geometry: so every field of a tier, and a model trained on them, share one Box (SB3's
    ``PPO.load(..., env=...)`` and Gymnasium's vector envs compare spaces exactly). Speeds stay in
    [0, v_max] (starts are at most v_max, commands in [v_min, v_max], the lag only approaches
    them); a UAV starts within MAX_COORDINATE (+ jitter) and moves at most v_max dt per step for
    at most MAX_CYCLES steps of at most 1 s; a sensed point lies within the ray length (at most
    2 MAX_LENGTH, as d_sense_obstacle plus a radius with exact sensing). Positions are thus bounded
    loosely (about 1e10 m at v_max = 1,000 m/s); speeds, rays, masks, cosines, E and times tightly."""
    from .scenario import MAX_COORDINATE, MAX_CYCLES, MAX_LENGTH

    v = float(sc.v_max)
    position = MAX_COORDINATE + MAX_LENGTH + v * 1.0 * MAX_CYCLES
    # why 1.01: a float32 margin, so that a value exactly at a bound is inside the Box
    return ObservationBounds(
        position=1.01 * position,
        speed=1.01 * v,
        offset=1.01 * (2.0 * position + MAX_LENGTH),
        separation=1.01 * 2.0 * position,
        obstacle=1.01 * 2.0 * MAX_LENGTH,
    )


def _sym(low: np.ndarray, high: np.ndarray, index, bound: float) -> None:
    low[index], high[index] = -bound, bound


class _Fields:
    """Slices and size of a layout from its ``fields`` (name, size) list, in order."""

    fields: list[tuple[str, int]]

    @property
    def slices(self) -> dict[str, slice]:
        out, start = {}, 0
        for name, size in self.fields:
            out[name] = slice(start, start + size)
            start += size
        return out

    @property
    def size(self) -> int:
        return sum(size for _, size in self.fields)

    @cached_property
    def slices_cached(self) -> dict[str, slice]:
        return self.slices

    @cached_property
    def size_cached(self) -> int:
        return self.size


@dataclass(frozen=True)
class ObservationLayout(_Fields):
    """``observation_frame="inertial"`` (the default): the table of the module docstring."""

    k_neighbours: int
    k_obstacles: int
    n_rays: int
    v_min: float
    v_max: float
    look_ahead: float
    bounds: ObservationBounds | None = None  # None: unbounded (inf) where no bound is structural
    frame = "inertial"

    @property
    def fields(self) -> list[tuple[str, int]]:
        return [
            ("position", 2),
            ("speed", 1),
            ("heading", 2),
            ("to_formation", 2),
            ("direction", 2),
            ("to_look_ahead", 2),
            ("to_destination", 2),
            ("neighbours", 5 * self.k_neighbours),
            ("obstacles", 3 * self.k_obstacles),
            ("rays", self.n_rays),
            ("expert", 4),
        ]

    def space(self) -> spaces.Box:
        b = self.bounds or ObservationBounds()
        low = np.full(self.size, -np.inf, dtype=np.float32)
        high = np.full(self.size, np.inf, dtype=np.float32)
        s = self.slices
        _sym(low, high, s["position"], b.position)
        low[s["speed"]], high[s["speed"]] = 0.0, b.speed
        for name in ("heading", "direction"):
            low[s[name]], high[s[name]] = -1.0, 1.0
        _sym(low, high, s["to_formation"], b.offset)
        _sym(low, high, s["to_look_ahead"], b.offset + self.look_ahead)
        _sym(low, high, s["to_destination"], b.offset)
        nb = np.arange(s["neighbours"].start, s["neighbours"].stop)
        _sym(low, high, np.concatenate([nb[0::5], nb[1::5]]), b.separation)
        _sym(low, high, np.concatenate([nb[2::5], nb[3::5]]), 2.0 * b.speed)
        mask_idx = nb[4::5]
        low[mask_idx], high[mask_idx] = 0.0, 1.0
        ob = np.arange(s["obstacles"].start, s["obstacles"].stop)
        _sym(low, high, np.concatenate([ob[0::3], ob[1::3]]), b.obstacle)
        low[ob[2::3]], high[ob[2::3]] = 0.0, 1.0
        low[s["rays"]], high[s["rays"]] = 0.0, 1.0
        e = s["expert"].start
        low[e : e + 2], high[e : e + 2] = -1.0, 1.0
        low[e + 2], high[e + 2] = self.v_min, self.v_max
        low[e + 3], high[e + 3] = 0.0, 1.0
        return spaces.Box(low, high, dtype=np.float32)

    def encode(
        self,
        p: Perception,
        rays: np.ndarray,
        expert_heading: np.ndarray,
        expert_speed: np.ndarray,
        expert_e: np.ndarray,
        heading_vector: np.ndarray | None = None,
        spacing: np.ndarray | None = None,
    ) -> np.ndarray:
        """Write a Perception (and rays, expert command) into an (N, size) float32 array.

        ``heading_vector``: (N, 2) [cos, sin] of ``p.heading`` if the caller already has it;
        ``spacing``: unused here (the body frame's per-row formation spacing)."""
        n, s = p.position.shape[0], self.slices_cached
        out = np.empty((n, self.size_cached), dtype=np.float32)
        out[:, s["position"]] = p.position
        out[:, s["speed"].start] = p.speed
        h = s["heading"].start
        if heading_vector is None:
            out[:, h] = np.cos(p.heading)
            out[:, h + 1] = np.sin(p.heading)
        else:
            out[:, h : h + 2] = heading_vector
        out[:, s["to_formation"]] = p.to_formation
        out[:, s["direction"]] = p.direction
        out[:, s["to_look_ahead"]] = p.to_formation + self.look_ahead * p.direction
        out[:, s["to_destination"]] = p.to_destination
        # views into out (a row's slice is contiguous, so the reshape never copies)
        nb = out[:, s["neighbours"]].reshape(n, self.k_neighbours, 5)
        nb[..., 0:2] = p.neighbour_rel
        nb[..., 2:4] = p.neighbour_vel
        nb[..., 4] = p.neighbour_mask
        ob = out[:, s["obstacles"]].reshape(n, self.k_obstacles, 3)
        ob[..., 0:2] = p.obstacle_rel
        ob[..., 2] = p.obstacle_mask
        out[:, s["rays"]] = rays
        e = s["expert"].start
        out[:, e] = np.cos(expert_heading)
        out[:, e + 1] = np.sin(expert_heading)
        out[:, e + 2] = expert_speed
        out[:, e + 3] = expert_e
        return out

    def decode(self, obs: np.ndarray) -> Perception:
        """Read a Perception back from observations (N, size) or (size,); float64 out."""
        o = np.atleast_2d(np.asarray(obs, dtype=float))
        n, s = o.shape[0], self.slices
        nb = o[:, s["neighbours"]].reshape(n, self.k_neighbours, 5)
        ob = o[:, s["obstacles"]].reshape(n, self.k_obstacles, 3)
        head = o[:, s["heading"]]
        return Perception(
            position=o[:, s["position"]],
            heading=np.arctan2(head[:, 1], head[:, 0]),
            speed=o[:, s["speed"]][:, 0],
            to_formation=o[:, s["to_formation"]],
            direction=o[:, s["direction"]],
            to_destination=o[:, s["to_destination"]],
            neighbour_rel=nb[..., 0:2],
            neighbour_vel=nb[..., 2:4],
            neighbour_mask=nb[..., 4] > 0.5,
            obstacle_rel=ob[..., 0:2],
            obstacle_mask=ob[..., 2] > 0.5,
        )

    def surroundings(self, obs: np.ndarray) -> tuple[Surroundings, np.ndarray, np.ndarray]:
        """(what the barriers read, the expert's heading, its speed), inertial, from observations."""
        p = self.decode(obs)
        e = np.atleast_2d(np.asarray(obs, dtype=float))[:, self.slices["expert"]]
        fields = {k: getattr(p, k) for k in Surroundings.__dataclass_fields__}
        return Surroundings(**fields), np.arctan2(e[:, 1], e[:, 0]), e[:, 2]


@dataclass(frozen=True)
class BodyObservationLayout(_Fields):
    """``observation_frame="body"``: what a shared policy learns from most easily.

    Every vector is in the UAV's own heading frame (x along its velocity, y to its left): the
    heading is always defined, the residual turns that heading, and the frame makes the
    observation independent of the field's rotation (the structure direction, the other choice,
    is zero once the structure parks). No absolute position; every feature is O(1): distances to
    UAVs divided by ``d_sense_uav``, to obstacles by ``d_sense_obstacle``, formation offsets by
    ``formation_spacing``, speeds by ``v_ref``, times by ``rewards.CPA_HORIZON``. Per neighbour
    and obstacle slot it adds the closing speed and the constant-velocity time and distance of
    closest approach (``guidance.dynamics.closest_approach``; for an obstacle, to its sensed point), so an
    encounter shows before it enters the expert's sensing range (neighbours are heard at any
    distance unless ``comm_range`` is set). The expert acts on the same perception either way:
    only the encoding differs.

    =====================  ====  ================================================================
    speed                  1     V / V_ref
    to_formation           2     P_form - P, body frame, / formation_spacing
    direction              2     structure direction (unit, 0 once parked), body frame
    to_look_ahead          2     Eq. 9 look-ahead point - P, body frame, / look_ahead
    to_destination         2     own destination - P, body frame, scaled to length min(d, 100 m) / 100 m
    neighbours             8 k   per slot: dx, dy / d_sense_uav, dvx, dvy / V_ref, mask,
                                 closing speed / V_ref, t* / T, d* / d_sense_uav
    obstacles              6 m   per slot: dx, dy / d_sense_obstacle, mask, closing speed / V_ref,
                                 t* / T, d* / d_sense_obstacle
    rays                   R     hit distance / ray length; ray r at body angle 2 pi r / R
                                 (linear interpolation of the inertial rays the UAV cast)
    expert                 4     cos, sin of (theta_expert - theta), V_expert / V_ref, E_uav
    =====================  ====  ================================================================

    Slots no UAV or obstacle fills are zero with mask 0.
    """

    k_neighbours: int
    k_obstacles: int
    n_rays: int
    v_ref: float
    look_ahead: float
    spacing: float
    d_sense_uav: float
    d_sense_obstacle: float
    bounds: ObservationBounds | None = None
    frame = "body"
    destination_scale = 100.0

    @property
    def fields(self) -> list[tuple[str, int]]:
        return [
            ("speed", 1),
            ("to_formation", 2),
            ("direction", 2),
            ("to_look_ahead", 2),
            ("to_destination", 2),
            ("neighbours", 8 * self.k_neighbours),
            ("obstacles", 6 * self.k_obstacles),
            ("rays", self.n_rays),
            ("expert", 4),
        ]

    def space(self) -> spaces.Box:
        b = self.bounds or ObservationBounds()
        v, du, do = self.v_ref, self.d_sense_uav, self.d_sense_obstacle
        low = np.full(self.size, -np.inf, dtype=np.float32)
        high = np.full(self.size, np.inf, dtype=np.float32)
        s = self.slices
        low[s["speed"]], high[s["speed"]] = 0.0, b.speed / v
        _sym(low, high, s["to_formation"], b.offset / self.spacing)
        low[s["direction"]], high[s["direction"]] = -1.0, 1.0
        _sym(low, high, s["to_look_ahead"], (b.offset + self.look_ahead) / self.look_ahead)
        low[s["to_destination"]], high[s["to_destination"]] = -1.0, 1.0
        nb = np.arange(s["neighbours"].start, s["neighbours"].stop)
        _sym(low, high, np.concatenate([nb[0::8], nb[1::8]]), b.separation / du)
        _sym(low, high, np.concatenate([nb[2::8], nb[3::8], nb[5::8]]), 2.0 * b.speed / v)  # dv, closing speed
        low[nb[4::8]], high[nb[4::8]] = 0.0, 1.0  # mask
        low[nb[6::8]], high[nb[6::8]] = 0.0, 1.0  # t*
        low[nb[7::8]], high[nb[7::8]] = 0.0, b.separation * math.sqrt(2.0) / du  # d*
        ob = np.arange(s["obstacles"].start, s["obstacles"].stop)
        _sym(low, high, np.concatenate([ob[0::6], ob[1::6]]), b.obstacle / do)
        low[ob[2::6]], high[ob[2::6]] = 0.0, 1.0
        _sym(low, high, ob[3::6], b.speed / v)  # closing speed
        low[ob[4::6]], high[ob[4::6]] = 0.0, 1.0
        low[ob[5::6]], high[ob[5::6]] = 0.0, b.obstacle * math.sqrt(2.0) / do
        low[s["rays"]], high[s["rays"]] = 0.0, 1.0
        e = s["expert"].start
        low[e : e + 2], high[e : e + 2] = -1.0, 1.0
        low[e + 2], high[e + 2] = 0.0, b.speed / v
        low[e + 3], high[e + 3] = 0.0, 1.0
        return spaces.Box(low, high, dtype=np.float32)

    def encode(
        self,
        p: Perception,
        rays: np.ndarray,
        expert_heading: np.ndarray,
        expert_speed: np.ndarray,
        expert_e: np.ndarray,
        heading_vector: np.ndarray | None = None,
        spacing: np.ndarray | None = None,
    ) -> np.ndarray:
        """As ``ObservationLayout.encode``; ``spacing`` (N,): each row's formation spacing (a
        batch's fields may differ in it), else the layout's."""
        n, s = p.position.shape[0], self.slices_cached
        spacing_col = self.spacing if spacing is None else spacing[:, None]
        hv = heading_vector if heading_vector is not None else np.stack([np.cos(p.heading), np.sin(p.heading)], 1)
        c, sn = hv[:, 0], hv[:, 1]

        def body(v: np.ndarray) -> np.ndarray:  # inertial (N, ..., 2) -> body frame
            cc = c.reshape((n,) + (1,) * (v.ndim - 2))
            ss = sn.reshape((n,) + (1,) * (v.ndim - 2))
            return np.stack([cc * v[..., 0] + ss * v[..., 1], -ss * v[..., 0] + cc * v[..., 1]], axis=-1)

        out = np.zeros((n, self.size_cached), dtype=np.float32)
        out[:, s["speed"].start] = p.speed / self.v_ref
        out[:, s["to_formation"]] = body(p.to_formation) / spacing_col
        out[:, s["direction"]] = body(p.direction)
        out[:, s["to_look_ahead"]] = body(p.to_formation + self.look_ahead * p.direction) / self.look_ahead
        dest = body(p.to_destination)
        d = np.maximum(np.hypot(dest[:, 0], dest[:, 1]), 1e-9)
        out[:, s["to_destination"]] = (
            dest * (np.minimum(d, self.destination_scale) / d / self.destination_scale)[:, None]
        )

        nb = out[:, s["neighbours"]].reshape(n, self.k_neighbours, 8)
        if self.k_neighbours:
            rel, vel, mask = body(p.neighbour_rel), body(p.neighbour_vel), p.neighbour_mask
            t, dstar = closest_approach(rel, vel, CPA_HORIZON)
            feats = np.concatenate(
                [
                    rel / self.d_sense_uav,
                    vel / self.v_ref,
                    np.ones(mask.shape + (1,)),
                    (closing_speed(rel, vel) / self.v_ref)[..., None],
                    (t / CPA_HORIZON)[..., None],
                    (dstar / self.d_sense_uav)[..., None],
                ],
                axis=-1,
            )
            nb[:] = np.where(mask[..., None], feats, 0.0)
        ob = out[:, s["obstacles"]].reshape(n, self.k_obstacles, 6)
        if self.k_obstacles:
            rel, mask = body(p.obstacle_rel), p.obstacle_mask
            vel = np.zeros_like(rel)
            vel[..., 0] = -p.speed[:, None]  # a static point seen from the body frame
            t, dstar = closest_approach(rel, vel, CPA_HORIZON)
            feats = np.concatenate(
                [
                    rel / self.d_sense_obstacle,
                    np.ones(mask.shape + (1,)),
                    (closing_speed(rel, vel) / self.v_ref)[..., None],
                    (t / CPA_HORIZON)[..., None],
                    (dstar / self.d_sense_obstacle)[..., None],
                ],
                axis=-1,
            )
            ob[:] = np.where(mask[..., None], feats, 0.0)
        out[:, s["rays"]] = body_rays(rays, p.heading)
        e = s["expert"].start
        dh = expert_heading - p.heading
        out[:, e] = np.cos(dh)
        out[:, e + 1] = np.sin(dh)
        out[:, e + 2] = expert_speed / self.v_ref
        out[:, e + 3] = expert_e
        return out

    def surroundings(self, obs: np.ndarray) -> tuple[Surroundings, np.ndarray, np.ndarray]:
        """(what the barriers read, the expert's heading, its speed) in each UAV's own frame
        (heading 0), from observations: a barrier needs no absolute position."""
        o = np.atleast_2d(np.asarray(obs, dtype=float))
        n, s = o.shape[0], self.slices_cached
        nb = o[:, s["neighbours"]].reshape(n, self.k_neighbours, 8)
        ob = o[:, s["obstacles"]].reshape(n, self.k_obstacles, 6)
        e = o[:, s["expert"]]
        around = Surroundings(
            heading=np.zeros(n),
            speed=o[:, s["speed"].start] * self.v_ref,
            neighbour_rel=nb[..., 0:2] * self.d_sense_uav,
            neighbour_vel=nb[..., 2:4] * self.v_ref,
            neighbour_mask=nb[..., 4] > 0.5,
            obstacle_rel=ob[..., 0:2] * self.d_sense_obstacle,
            obstacle_mask=ob[..., 2] > 0.5,
        )
        return around, np.arctan2(e[:, 1], e[:, 0]), e[:, 2] * self.v_ref

    def decode(self, obs: np.ndarray) -> Perception:
        raise NotImplementedError(
            "body-frame observations carry no absolute position, so they cannot be decoded into the "
            "inertial Perception the scripted policies act on: fly scripted policies with "
            "observation_frame='inertial'"
        )


def body_rays(rays: np.ndarray, heading: np.ndarray) -> np.ndarray:
    """Rays (N, R) cast at inertial angles 2 pi r / R, resampled (linear interpolation around the
    circle) at body angles theta + 2 pi r / R."""
    n, r = rays.shape
    pos = np.mod(heading / (2.0 * np.pi) * r, r)
    i0 = np.floor(pos).astype(np.int64)
    f = (pos - i0)[:, None]
    idx = (i0[:, None] + np.arange(r)[None, :]) % r
    rows = np.arange(n)[:, None]
    return (1.0 - f) * rays[rows, idx] + f * rays[rows, (idx + 1) % r]


def make_layout(sc) -> ObservationLayout | BodyObservationLayout:
    """The observation layout of a scenario (``observation_frame``), bounded by ``observation_bounds``."""
    bounds = observation_bounds(sc)
    if sc.observation_frame == "body":
        return BodyObservationLayout(
            sc.neighbours,
            sc.k_obstacles,
            sc.n_rays,
            sc.v_ref,
            sc.look_ahead,
            sc.formation_spacing,
            sc.d_sense_uav,
            sc.d_sense_obstacle,
            bounds,
        )
    return ObservationLayout(sc.neighbours, sc.k_obstacles, sc.n_rays, sc.v_min, sc.v_max, sc.look_ahead, bounds)
