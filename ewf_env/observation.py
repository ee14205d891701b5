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

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from gymnasium import spaces

from .guidance.expert import Perception


@dataclass(frozen=True)
class ObservationLayout:
    k_neighbours: int
    k_obstacles: int
    n_rays: int
    v_min: float
    v_max: float
    look_ahead: float

    @property
    def fields(self) -> list[tuple[str, int]]:
        return [
            ("position", 2), ("speed", 1), ("heading", 2), ("to_formation", 2), ("direction", 2),
            ("to_look_ahead", 2), ("to_destination", 2), ("neighbours", 5 * self.k_neighbours),
            ("obstacles", 3 * self.k_obstacles), ("rays", self.n_rays), ("expert", 4),
        ]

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

    def space(self) -> spaces.Box:
        low = np.full(self.size, -np.inf, dtype=np.float32)
        high = np.full(self.size, np.inf, dtype=np.float32)
        s = self.slices
        low[s["speed"]] = 0.0
        for name in ("heading", "direction"):
            low[s[name]], high[s[name]] = -1.0, 1.0
        nb = np.arange(s["neighbours"].start, s["neighbours"].stop)
        mask_idx = nb[4::5]
        low[mask_idx], high[mask_idx] = 0.0, 1.0
        ob = np.arange(s["obstacles"].start, s["obstacles"].stop)
        low[ob[2::3]], high[ob[2::3]] = 0.0, 1.0
        low[s["rays"]], high[s["rays"]] = 0.0, 1.0
        e = s["expert"].start
        low[e:e + 2], high[e:e + 2] = -1.0, 1.0
        low[e + 2], high[e + 2] = self.v_min, self.v_max
        low[e + 3], high[e + 3] = 0.0, 1.0
        return spaces.Box(low, high, dtype=np.float32)

    def encode(self, p: Perception, rays: np.ndarray, expert_heading: np.ndarray,
               expert_speed: np.ndarray, expert_e: np.ndarray, heading_vector: np.ndarray | None = None) -> np.ndarray:
        """Write a Perception (and rays, expert command) into an (N, size) float32 array.

        ``heading_vector``: (N, 2) [cos, sin] of ``p.heading`` if the caller already has it."""
        n, s = p.position.shape[0], self.slices_cached
        out = np.empty((n, self.size_cached), dtype=np.float32)
        out[:, s["position"]] = p.position
        out[:, s["speed"].start] = p.speed
        h = s["heading"].start
        if heading_vector is None:
            out[:, h] = np.cos(p.heading)
            out[:, h + 1] = np.sin(p.heading)
        else:
            out[:, h:h + 2] = heading_vector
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

    @cached_property
    def slices_cached(self) -> dict[str, slice]:
        return self.slices

    @cached_property
    def size_cached(self) -> int:
        return self.size

    def decode(self, obs: np.ndarray) -> Perception:
        """Read a Perception back from observations (N, size) or (size,); float64 out."""
        o = np.atleast_2d(np.asarray(obs, dtype=float))
        n, s = o.shape[0], self.slices
        nb = o[:, s["neighbours"]].reshape(n, self.k_neighbours, 5)
        ob = o[:, s["obstacles"]].reshape(n, self.k_obstacles, 3)
        head = o[:, s["heading"]]
        return Perception(
            position=o[:, s["position"]], heading=np.arctan2(head[:, 1], head[:, 0]),
            speed=o[:, s["speed"]][:, 0], to_formation=o[:, s["to_formation"]],
            direction=o[:, s["direction"]], to_destination=o[:, s["to_destination"]],
            neighbour_rel=nb[..., 0:2], neighbour_vel=nb[..., 2:4], neighbour_mask=nb[..., 4] > 0.5,
            obstacle_rel=ob[..., 0:2], obstacle_mask=ob[..., 2] > 0.5,
        )
