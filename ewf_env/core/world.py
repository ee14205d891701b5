"""The pybullet world: the one module that imports pybullet.

One ``BulletClient`` in DIRECT mode per world, created on the first ``build`` and closed by
``close``. UAVs are spheres and obstacles vertical cylinders; the numpy state is the truth and UAV
poses are teleported onto it every step (no rigid-body stepping: the kinematics are Eq. 33).

Choices measured on this machine (see docs/design.md):

- Obstacles collide and are ray-cast as vertical ``GEOM_CAPSULE``s whose straight part spans
  z in [0, 2 * altitude], drawn as cylinders. At the flight altitude their cross-section is the
  cylinder's circle, so horizontal rays and sphere contacts are those of the cylinder, at 2-4x
  lower ray cost than ``GEOM_CYLINDER``.
- UAV spheres have mass 1, no gravity and no sleeping: pybullet reports no contacts between two
  mass-0 bodies. One ``performCollisionDetection`` and one ``getContactPoints()`` per step.
- All rays of all UAVs go in one ``rayTestBatch`` call, masked to the obstacle group. A ray is only
  sent to pybullet when it can reach an obstacle (its direction lies in the angular window of an
  obstacle whose surface is within ray length); every other ray is a certain miss. This culling
  changes no reading (``cull_rays=False`` sends every ray; a test compares both).
"""

from __future__ import annotations

import os
import sys

import numpy as np
import pybullet
from pybullet_utils import bullet_client

_PARKED_Z = -1.0e4  # where the bodies of UAVs that left the episode are kept, out of everyone's way
_OBSTACLE_GROUP = 2  # pybullet's default collision group of mass-0 bodies
_WINDOW_MARGIN = 1e-3  # rad added to each obstacle's angular window, against round-off


def _connect_quietly() -> bullet_client.BulletClient:
    """A DIRECT client, without the "argv[0]=" line pybullet's C code prints on stdout at every
    connection (it would interleave with a CLI's tables and JSON)."""
    try:
        fd = sys.stdout.fileno()
    except (AttributeError, OSError, ValueError):  # stdout replaced (e.g. captured): nothing to hide
        return bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    sys.stdout.flush()
    saved, devnull = os.dup(fd), os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, fd)
        return bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    finally:
        os.dup2(saved, fd)
        os.close(saved)
        os.close(devnull)


class BulletWorld:
    """UAV spheres and cylinder obstacles in a private pybullet DIRECT client."""

    def __init__(self, cull_rays: bool = True) -> None:
        self.cull_rays = cull_rays
        self._client: bullet_client.BulletClient | None = None
        self._key: tuple | None = None
        self.uav_ids: list[int] = []
        self.obstacle_ids: list[int] = []
        self.obstacles = np.zeros((0, 3))
        self._body_to_uav = np.zeros(0, dtype=np.int64)
        self._body_to_obstacle = np.zeros(0, dtype=np.int64)
        self.altitude = 10.0
        self._empty_scan: tuple | None = None

    # -- life cycle -------------------------------------------------------------------------
    @property
    def client(self) -> bullet_client.BulletClient:
        if self._client is None:
            raise RuntimeError("the pybullet world is closed or not built yet: call reset() first")
        return self._client

    def build(self, n_uavs: int, uav_radius: float, altitude: float, obstacles: np.ndarray) -> None:
        """Create the bodies, or move the existing ones when only obstacle positions changed."""
        obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 3)
        key = (n_uavs, uav_radius, altitude, tuple(obstacles[:, 2]))
        self.obstacles = obstacles.copy()
        self.altitude = altitude
        if self._client is None:
            self._client = _connect_quietly()
        p = self._client
        if key == self._key:
            for body, (x, y, _) in zip(self.obstacle_ids, obstacles):
                p.resetBasePositionAndOrientation(body, [x, y, altitude], [0, 0, 0, 1])
            return
        p.resetSimulation()
        p.setGravity(0, 0, 0)
        uav_col = p.createCollisionShape(pybullet.GEOM_SPHERE, radius=uav_radius)
        uav_vis = p.createVisualShape(pybullet.GEOM_SPHERE, radius=uav_radius, rgbaColor=[0.1, 0.3, 0.9, 1])
        self.uav_ids = []
        for i in range(n_uavs):
            body = p.createMultiBody(1.0, uav_col, uav_vis, [0.0, 0.0, _PARKED_Z - 10.0 * i])
            p.changeDynamics(body, -1, activationState=pybullet.ACTIVATION_STATE_DISABLE_SLEEPING)
            self.uav_ids.append(body)
        self.obstacle_ids = []
        for x, y, r in obstacles:
            col = p.createCollisionShape(pybullet.GEOM_CAPSULE, radius=r, height=2.0 * altitude)
            vis = p.createVisualShape(
                pybullet.GEOM_CYLINDER, radius=r, length=2.0 * altitude, rgbaColor=[0.45, 0.45, 0.45, 1]
            )
            self.obstacle_ids.append(p.createMultiBody(0.0, col, vis, [x, y, altitude]))
        n_bodies = max(self.uav_ids + self.obstacle_ids, default=-1) + 2
        self._body_to_uav = np.full(n_bodies, -1, dtype=np.int64)
        self._body_to_uav[self.uav_ids] = np.arange(n_uavs)
        self._body_to_obstacle = np.full(n_bodies, -1, dtype=np.int64)
        self._body_to_obstacle[self.obstacle_ids] = np.arange(len(obstacles))
        self._key = key

    def close(self) -> None:
        if self._client is not None:
            try:
                self._client.disconnect()
            except pybullet.error:
                pass
        self._client = None
        self._key = None

    def __getstate__(self) -> dict:
        # A live client must never be copied: a copy's __del__ would disconnect the original.
        state = self.__dict__.copy()
        state["_client"] = None
        state["_key"] = None
        return state

    # -- per step -----------------------------------------------------------------------------
    def push_uavs(self, positions: np.ndarray, alive: np.ndarray) -> None:
        """Teleport UAV spheres onto the numpy state; UAVs no longer flying are parked far below."""
        reset = self.client.resetBasePositionAndOrientation  # one bound call for the whole loop
        orn = (0.0, 0.0, 0.0, 1.0)
        z = self.altitude
        for i, ((x, y), a) in enumerate(zip(positions.tolist(), alive.tolist())):
            reset(self.uav_ids[i], (x, y, z) if a else (0.0, 0.0, _PARKED_Z - 10.0 * i), orn)

    def contacts(self, n_uavs: int) -> tuple[np.ndarray, np.ndarray]:
        """Touching pairs this step: (N, N) UAV-UAV and (N, M) UAV-obstacle boolean matrices."""
        p = self.client
        p.performCollisionDetection()
        uu = np.zeros((n_uavs, n_uavs), dtype=bool)
        uo = np.zeros((n_uavs, len(self.obstacle_ids)), dtype=bool)
        for c in p.getContactPoints():
            if c[8] > 0.0:  # inside the contact-breaking margin but not touching
                continue
            a, b = c[1], c[2]
            ua, ub = self._body_to_uav[a], self._body_to_uav[b]
            if ua >= 0 and ub >= 0:
                uu[ua, ub] = uu[ub, ua] = True
            elif ua >= 0:
                uo[ua, self._body_to_obstacle[b]] = True
            elif ub >= 0:
                uo[ub, self._body_to_obstacle[a]] = True
        return uu, uo

    def ray_candidates(
        self,
        positions: np.ndarray,
        alive: np.ndarray,
        angles: np.ndarray,
        length: float,
        surface: np.ndarray | None = None,
    ) -> np.ndarray:
        """(N, R) mask of the rays that can reach an obstacle surface within ``length``.

        ``surface`` (N, M), the UAV-to-surface distances, may be passed when already computed.
        """
        n, r = positions.shape[0], angles.shape[0]
        if not self.cull_rays:
            return np.broadcast_to(alive[:, None], (n, r)).copy()
        mask = np.zeros((n, r), dtype=bool)
        if self.obstacles.shape[0] == 0:
            return mask
        rad = self.obstacles[None, :, 2]
        if surface is None:
            surface = (
                np.hypot(
                    self.obstacles[None, :, 0] - positions[:, None, 0],
                    self.obstacles[None, :, 1] - positions[:, None, 1],
                )
                - rad
            )
        ui, oi = np.nonzero((surface <= length) & alive[:, None])
        if ui.size == 0:
            return mask
        dx = self.obstacles[oi, 0] - positions[ui, 0]
        dy = self.obstacles[oi, 1] - positions[ui, 1]
        dc = surface[ui, oi] + rad[0, oi]
        inside = dc <= rad[0, oi]
        bearing = np.arctan2(dy, dx)
        half = np.arcsin(np.minimum(1.0, rad[0, oi] / np.maximum(dc, 1e-12))) + _WINDOW_MARGIN
        diff = np.abs((angles[None, :] - bearing[:, None] + np.pi) % (2 * np.pi) - np.pi)
        hit = (diff <= half[:, None]) | inside[:, None]
        np.logical_or.at(mask, ui, hit)
        return mask

    def cast_rays(
        self,
        positions: np.ndarray,
        alive: np.ndarray,
        angles: np.ndarray,
        length: float,
        surface: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Horizontal rays from every UAV at the inertial ``angles`` (one ``rayTestBatch`` call).

        Returns (N, R) hit distances (``length`` where nothing is hit), (N, R) obstacle index of
        each hit (-1 for a miss) and (N, R, 2) horizontal surface normals at the hits (0 for a
        miss). Rays ignore UAV bodies. ``surface``: see ``ray_candidates``. When no obstacle is in
        reach the three arrays are a shared, read-only all-miss scan: copy before writing.
        """
        n, r = positions.shape[0], angles.shape[0]
        if self.cull_rays and surface is not None and not (surface <= length).any():
            return self._no_hits(n, r, length)  # no obstacle within reach of any UAV: every ray misses
        dist = np.full((n, r), float(length))
        which = np.full((n, r), -1, dtype=np.int64)
        normal = np.zeros((n, r, 2))
        cast = self.ray_candidates(positions, alive, angles, length, surface)
        ui, ri = np.nonzero(cast)
        if ui.size == 0:
            return dist, which, normal
        z = self.altitude
        starts = np.empty((ui.size, 3))
        starts[:, 0] = positions[ui, 0]
        starts[:, 1] = positions[ui, 1]
        starts[:, 2] = z
        ends = starts.copy()
        ends[:, 0] += length * np.cos(angles[ri])
        ends[:, 1] += length * np.sin(angles[ri])
        results = self.client.rayTestBatch(starts, ends, collisionFilterMask=_OBSTACLE_GROUP)
        body = np.fromiter((h[0] for h in results), dtype=np.int64, count=ui.size)
        frac = np.fromiter((h[2] for h in results), dtype=float, count=ui.size)
        hit = body >= 0
        hu, hr = ui[hit], ri[hit]
        which[hu, hr] = self._body_to_obstacle[body[hit]]
        dist[hu, hr] = frac[hit] * length
        if hu.size:
            normal[hu, hr] = [results[j][4][:2] for j in np.nonzero(hit)[0]]
        return dist, which, normal

    def _no_hits(self, n: int, r: int, length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The all-miss scan, built once per shape and read-only (so it can be shared between
        steps): in open air this saves three allocations per step."""
        key = (n, r, float(length))
        if self._empty_scan is None or self._empty_scan[0] != key:
            arrays = (np.full((n, r), float(length)), np.full((n, r), -1, dtype=np.int64), np.zeros((n, r, 2)))
            for a in arrays:
                a.flags.writeable = False
            self._empty_scan = (key, arrays)
        return self._empty_scan[1]

    def closest_points(self, positions: np.ndarray) -> np.ndarray:
        """pybullet ``getClosestPoints`` distances (N, M) from UAV spheres' centres to obstacle
        surfaces, for checking the numpy geometry; slow (one call per pair), not for the hot path."""
        p = self.client
        out = np.full((positions.shape[0], len(self.obstacle_ids)), np.inf)
        for i, u in enumerate(self.uav_ids[: positions.shape[0]]):
            for m, o in enumerate(self.obstacle_ids):
                pts = p.getClosestPoints(u, o, 1.0e4)
                if pts:
                    out[i, m] = min(c[8] for c in pts)
        return out

    # -- rendering ----------------------------------------------------------------------------
    def camera_image(self, center: np.ndarray, extent: tuple[float, float], size: tuple[int, int]) -> np.ndarray:
        """Top-down orthographic RGB image (H, W, 3) uint8 of the bodies, from the TinyRenderer.

        World x maps to image columns (left to right) and world y to rows (bottom to top) over
        ``extent`` = (width, height) metres around ``center``.
        """
        p = self.client
        width_px, height_px = size
        half_w, half_h = extent[0] / 2.0, extent[1] / 2.0
        cx, cy = float(center[0]), float(center[1])
        # A far, narrow perspective camera is orthographic to within 0.1 %: the TinyRenderer
        # draws nothing with a hand-made orthographic matrix.
        distance = 20.0 * max(half_w, half_h)
        view = p.computeViewMatrix([cx, cy, self.altitude + distance], [cx, cy, self.altitude], [0.0, 1.0, 0.0])
        fov = float(np.degrees(2.0 * np.arctan(half_h / distance)))
        proj = p.computeProjectionMatrixFOV(fov, half_w / half_h, distance * 0.5, distance * 1.5)
        _, _, rgba, _, _ = p.getCameraImage(width_px, height_px, view, proj, renderer=pybullet.ER_TINY_RENDERER)
        img = np.asarray(rgba, dtype=np.uint8).reshape(height_px, width_px, 4)
        return img[:, :, :3].copy()
