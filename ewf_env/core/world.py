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

import math
import os
from itertools import chain

import numpy as np
import pybullet
from pybullet_utils import bullet_client

_PARKED_Z = -1.0e4  # where the bodies of UAVs that left the episode are kept, out of everyone's way
_OBSTACLE_GROUP = 2  # pybullet's default collision group of mass-0 bodies
_WINDOW_MARGIN = 1e-3  # rad added to each obstacle's angular window, against round-off
MAX_RAYS_PER_CALL = 16384  # pybullet's rayTestBatch limit


class _DirectClient(bullet_client.BulletClient):
    """A DIRECT ``BulletClient`` connected without ``options``: pybullet's C code prints
    "argv[0]=" on stdout whenever ``connect`` is given options, even empty ones, which
    ``BulletClient.__init__`` always passes (the line would interleave with a CLI's tables and
    JSON). Silencing it by pointing fd 1 at /dev/null around the connection lost other threads'
    output, and with two threads connecting at once, stdout for good; not passing options prints
    nothing to hide. The rest (``__getattr__``, ``__del__``) is ``BulletClient``'s."""

    def __init__(self) -> None:  # BulletClient.__init__'s attributes, its connect without options
        self._shapes: dict = {}
        self._pid = os.getpid()
        self._client = pybullet.connect(pybullet.DIRECT)
        if self._client < 0:
            raise RuntimeError("pybullet could not start a DIRECT physics server")


def _per_uav(length, n: int) -> np.ndarray:
    """One ray length per UAV, from one or (n,) lengths."""
    if isinstance(length, np.ndarray) and length.shape == (n,):
        return length
    return np.full(n, float(length))


def _surface(positions: np.ndarray, obstacles: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """(U, M) distances from UAV centres to obstacle surfaces (inf for padding rows)."""
    d = (
        np.hypot(obstacles[..., 0] - positions[:, None, 0], obstacles[..., 1] - positions[:, None, 1])
        - obstacles[..., 2]
    )
    return np.where(valid, d, np.inf)


class BulletWorld:
    """UAV spheres and cylinder obstacles of E fields in one private pybullet DIRECT client.

    Field e lives in its own altitude layer: every body of it is lifted by ``layer_z[e]`` = e x
    ``layer_gap``, a gap larger than any layer's height (obstacle capsules with their caps), so
    fields never touch or see each other, and one ``rayTestBatch`` and one contact query serve
    every field. Layers are stacked in z rather than laid side by side: pybullet's horizontal ray
    hits and normals are bit-identical under a vertical translation and are not under a
    horizontal one (measured: 1e-14 m at 1 km; docs/design.md), so a field flies the same in a
    batch as alone. Collision filter groups were the other choice; pybullet has one mask per
    ``rayTestBatch`` call, so they cannot separate more than a handful of fields.

    The single-field methods (``build``, ``push_uavs``, ``contacts``, ``cast_rays``) are the
    E = 1 case of the batched ones (``build_fields``, ``push``, ``contacts_batch``, ``cast``).
    """

    def __init__(self, cull_rays: bool = True) -> None:
        self.cull_rays = cull_rays
        self._client: bullet_client.BulletClient | None = None
        self._keys: list[tuple] = []
        self._uav_ids: list[list[int]] = []
        self._obstacle_ids: list[list[int]] = []
        self._placed = np.zeros((0, 0), dtype=bool)  # (E, N) spheres not parked
        self._ids = np.zeros((0, 0), dtype=np.int64)  # (E, N) UAV body ids, -1 where a field has fewer
        self._fresh: set[int] = set()  # fields whose UAV bodies were just created (parked)
        self.obstacles = np.zeros((1, 0, 3))  # (E, M, 3), padded rows have radius 0
        self.obstacle_valid = np.zeros((1, 0), dtype=bool)
        self.altitude = 10.0
        self.layer_gap = 0.0
        self.layer_z = np.zeros(1)
        self._body_field = np.zeros(0, dtype=np.int64)
        self._body_uav = np.zeros(0, dtype=np.int64)
        self._body_obstacle = np.zeros(0, dtype=np.int64)
        self._empty_scan: tuple | None = None
        self._directions: tuple | None = None
        # Bodies get visual shapes only once a camera image is asked for: rays and contacts never
        # read them, and one costs a third of a body's creation (a batch's reset is mostly that).
        self.visuals = False
        self._pushed: tuple | None = None  # the last push, to place the UAVs of a rebuilt world

    # -- life cycle -------------------------------------------------------------------------
    @property
    def client(self) -> bullet_client.BulletClient:
        if self._client is None:
            raise RuntimeError("the pybullet world is closed or not built yet: call reset() first")
        return self._client

    @property
    def uav_ids(self) -> list[int]:
        """Body ids of field 0's UAVs (the single-field view)."""
        return self._uav_ids[0] if self._uav_ids else []

    @property
    def obstacle_ids(self) -> list[int]:
        """Body ids of field 0's obstacles (the single-field view)."""
        return self._obstacle_ids[0] if self._obstacle_ids else []

    @property
    def n_fields(self) -> int:
        return len(self._keys)

    def build(self, n_uavs: int, uav_radius: float, altitude: float, obstacles: np.ndarray) -> None:
        """One field: ``build_fields`` with E = 1."""
        self.build_fields([(n_uavs, uav_radius, altitude, obstacles)])

    def build_fields(self, fields: list[tuple[int, float, float, np.ndarray]]) -> None:
        """Bodies of E fields, each ``(n_uavs, uav_radius, altitude, obstacles (M, 3))``; every
        field shares the altitude. Bodies are reused (obstacles moved) where a field keeps its
        UAV count, radii and obstacle radii."""
        if not fields:
            raise ValueError("build_fields needs at least one field")
        specs = [(int(n), float(r), float(alt), np.asarray(o, dtype=float).reshape(-1, 3)) for n, r, alt, o in fields]
        self.altitude = specs[0][2]
        if self._client is None:
            self._client = _DirectClient()
        gap = self._gap(specs)
        if gap > self.layer_gap or len(specs) != len(self._keys):  # re-lay every layer
            self.client.resetSimulation()
            self.client.setGravity(0, 0, 0)
            self._keys, self._uav_ids, self._obstacle_ids = [], [], []
            self._placed = np.zeros((0, 0), dtype=bool)
            self.layer_gap = gap
        self.layer_z = self.layer_gap * np.arange(len(specs), dtype=float)
        m = max(s[3].shape[0] for s in specs)
        self.obstacles = np.zeros((len(specs), m, 3))
        self.obstacle_valid = np.zeros((len(specs), m), dtype=bool)
        for e, spec in enumerate(specs):
            self._place(e, *spec)
        self._index_bodies()

    def set_field(self, e: int, n_uavs: int, uav_radius: float, altitude: float, obstacles: np.ndarray) -> None:
        """Replace field ``e``'s bodies (an auto-reset to another field); the other fields stay."""
        obstacles = np.asarray(obstacles, dtype=float).reshape(-1, 3)
        spec = (int(n_uavs), float(uav_radius), float(altitude), obstacles)
        if self._gap([spec]) > self.layer_gap or obstacles.shape[0] > self.obstacles.shape[1]:
            fields = self._field_specs()
            fields[e] = spec
            self.build_fields(fields)
            return
        self._place(e, *spec)
        self._index_bodies()

    def _field_specs(self) -> list[tuple[int, float, float, np.ndarray]]:
        """``build_fields``' arguments for the fields as they are now."""
        return [
            (len(u), k[1], self.altitude, self.obstacles[i][self.obstacle_valid[i]])
            for i, (u, k) in enumerate(zip(self._uav_ids, self._keys))
        ]

    @staticmethod
    def _gap(specs) -> float:
        """A layer gap above every layer's height: capsules span [-r, 2 alt + r] in their layer."""
        top = max(2.0 * (alt + float(o[:, 2].max(initial=0.0)) + r) for _, r, alt, o in specs)
        return float(2.0 ** math.ceil(math.log2(top + 1.0)))

    def _place(self, e: int, n_uavs: int, uav_radius: float, altitude: float, obstacles: np.ndarray) -> None:
        p, z0 = self.client, float(self.layer_z[e])
        key = (n_uavs, uav_radius, altitude, tuple(obstacles[:, 2]))
        m = obstacles.shape[0]
        self.obstacles[e] = 0.0
        self.obstacles[e, :m] = obstacles
        self.obstacle_valid[e] = False
        self.obstacle_valid[e, :m] = True
        if e < len(self._keys) and self._keys[e] == key:
            for body, (x, y, _) in zip(self._obstacle_ids[e], obstacles):
                p.resetBasePositionAndOrientation(body, [x, y, altitude + z0], [0, 0, 0, 1])
            return
        if e < len(self._keys):
            for body in self._uav_ids[e] + self._obstacle_ids[e]:
                p.removeBody(body)
        uav_col = p.createCollisionShape(pybullet.GEOM_SPHERE, radius=uav_radius)
        uav_vis = (
            p.createVisualShape(pybullet.GEOM_SPHERE, radius=uav_radius, rgbaColor=[0.1, 0.3, 0.9, 1])
            if self.visuals
            else -1
        )
        uavs = []
        for i in range(n_uavs):
            body = p.createMultiBody(1.0, uav_col, uav_vis, [0.0, 0.0, self._parked_z(e, i)])
            p.changeDynamics(body, -1, activationState=pybullet.ACTIVATION_STATE_DISABLE_SLEEPING)
            uavs.append(body)
        obst = []
        for x, y, r in obstacles:
            col = p.createCollisionShape(pybullet.GEOM_CAPSULE, radius=r, height=2.0 * altitude)
            vis = (
                p.createVisualShape(
                    pybullet.GEOM_CYLINDER, radius=r, length=2.0 * altitude, rgbaColor=[0.45, 0.45, 0.45, 1]
                )
                if self.visuals
                else -1
            )
            obst.append(p.createMultiBody(0.0, col, vis, [x, y, altitude + z0]))
        self._fresh.add(e)
        if e < len(self._keys):
            self._keys[e], self._uav_ids[e], self._obstacle_ids[e] = key, uavs, obst
        else:
            self._keys.append(key)
            self._uav_ids.append(uavs)
            self._obstacle_ids.append(obst)

    def _parked_z(self, e: int, i: int) -> float:
        return _PARKED_Z - 10.0 * (i + e * 4096)

    def _index_bodies(self) -> None:
        ids = [b for f in self._uav_ids + self._obstacle_ids for b in f]
        size = max(ids, default=-1) + 2
        self._body_field = np.full(size, -1, dtype=np.int64)
        self._body_uav = np.full(size, -1, dtype=np.int64)
        self._body_obstacle = np.full(size, -1, dtype=np.int64)
        n_max = max(map(len, self._uav_ids), default=0)
        old, placed = self._placed, np.zeros((len(self._uav_ids), n_max), dtype=bool)
        self._ids = np.full((len(self._uav_ids), n_max), -1, dtype=np.int64)
        for e, uavs in enumerate(self._uav_ids):
            self._ids[e, : len(uavs)] = uavs
            if e not in self._fresh and e < old.shape[0]:
                k = min(len(uavs), old.shape[1])
                placed[e, :k] = old[e, :k]
        self._placed, self._fresh = placed, set()
        for e, (uavs, obst) in enumerate(zip(self._uav_ids, self._obstacle_ids)):
            self._body_field[uavs + obst] = e
            self._body_uav[uavs] = np.arange(len(uavs))
            self._body_obstacle[obst] = np.arange(len(obst))

    def close(self) -> None:
        if self._client is not None:
            try:
                self._client.disconnect()
            except pybullet.error:
                pass
        self._client = None
        self._keys = []
        self.layer_gap = 0.0

    def __getstate__(self) -> dict:
        # A live client must never be copied: a copy's __del__ would disconnect the original.
        state = self.__dict__.copy()
        state["_client"] = None
        state["_keys"] = []
        state["layer_gap"] = 0.0
        return state

    # -- per step -----------------------------------------------------------------------------
    def push_uavs(self, positions: np.ndarray, alive: np.ndarray) -> None:
        """One field (E = 1): ``push``."""
        self.push(positions[None], alive[None])

    def push(self, positions: np.ndarray, alive: np.ndarray, near: np.ndarray | None = None) -> None:
        """Teleport UAV spheres onto the numpy state (E, N, 2); UAVs no longer flying (and padding
        rows, ``alive`` False) are parked far below every layer. With ``near`` (E, N), only those
        UAVs are placed and the others parked (once): a sphere far from everything can touch
        nothing, and one ``resetBasePositionAndOrientation`` per UAV and step is most of a
        batch's pybullet time."""
        self._pushed = (positions.copy(), alive.copy(), None if near is None else near.copy())
        reset = self.client.resetBasePositionAndOrientation  # one bound call for the whole loop
        orn = (0.0, 0.0, 0.0, 1.0)
        ids = self._ids
        n = ids.shape[1]
        want = alive[:, :n] if near is None else alive[:, :n] & near[:, :n]
        want = want & (ids >= 0)
        todo = (ids >= 0) if near is None else want | self._placed
        z = self.altitude + self.layer_z
        for e, i in zip(*np.nonzero(todo)):
            if want[e, i]:
                reset(int(ids[e, i]), (float(positions[e, i, 0]), float(positions[e, i, 1]), float(z[e])), orn)
            else:
                reset(int(ids[e, i]), (0.0, 0.0, self._parked_z(e, i)), orn)
        self._placed = want

    def contacts(self, n_uavs: int) -> tuple[np.ndarray, np.ndarray]:
        """One field (E = 1): touching pairs, (N, N) UAV-UAV and (N, M) UAV-obstacle."""
        uu, uo = self.contacts_batch(n_uavs)
        return uu[0], uo[0]

    def contacts_batch(self, n_uavs: int) -> tuple[np.ndarray, np.ndarray]:
        """Touching pairs of every field this step: (E, N, N) and (E, N, M) boolean arrays (N =
        ``n_uavs`` slots, M the most obstacles of any field); one collision query for all."""
        p = self.client
        p.performCollisionDetection()
        e_count = len(self._keys)
        uu = np.zeros((e_count, n_uavs, n_uavs), dtype=bool)
        uo = np.zeros((e_count, n_uavs, self.obstacles.shape[1]), dtype=bool)
        placed = self._placed
        for c in p.getContactPoints():
            if c[8] > 0.0:  # inside the contact-breaking margin but not touching
                continue
            a, b = c[1], c[2]
            ua, ub = self._body_uav[a], self._body_uav[b]
            # a parked sphere touches nothing (parked spheres of a large radius overlap each other)
            if (ua >= 0 and not placed[self._body_field[a], ua]) or (ub >= 0 and not placed[self._body_field[b], ub]):
                continue
            if ua >= 0 and ub >= 0:
                f = self._body_field[a]
                uu[f, ua, ub] = uu[f, ub, ua] = True
            elif ua >= 0:
                uo[self._body_field[a], ua, self._body_obstacle[b]] = True
            elif ub >= 0:
                uo[self._body_field[b], ub, self._body_obstacle[a]] = True
        return uu, uo

    def ray_candidates(
        self,
        positions: np.ndarray,
        alive: np.ndarray,
        angles: np.ndarray,
        length: float | np.ndarray,
        surface: np.ndarray | None = None,
        field: np.ndarray | None = None,
    ) -> np.ndarray:
        """(U, R) mask of the rays that can reach an obstacle surface within ``length``.

        ``positions`` (U, 2) are UAVs of the fields ``field`` (U,) (None: all of field 0),
        ``length`` one ray length or one per UAV; ``surface`` (U, M), the UAV-to-surface
        distances (inf for padding), may be passed when already computed.
        """
        n, r = positions.shape[0], angles.shape[0]
        if not self.cull_rays:
            return np.broadcast_to(alive[:, None], (n, r)).copy()
        mask = np.zeros((n, r), dtype=bool)
        if self.obstacles.shape[1] == 0:
            return mask
        if surface is None:
            obst = self.obstacles[0][None] if field is None else self.obstacles[field]  # (1 or U, M, 3)
            surface = _surface(
                positions, obst, self.obstacle_valid[0][None] if field is None else self.obstacle_valid[field]
            )
        ui, oi = np.nonzero((surface <= _per_uav(length, n)[:, None]) & alive[:, None])
        if ui.size == 0:
            return mask
        o = self.obstacles[0, oi] if field is None else self.obstacles[field[ui], oi]  # (pairs, 3)
        rad = o[:, 2]
        dx = o[:, 0] - positions[ui, 0]
        dy = o[:, 1] - positions[ui, 1]
        dc = surface[ui, oi] + rad
        inside = dc <= rad
        # a ray is in the window when its angle to the bearing is at most ``half``: as a dot
        # product with the unit bearing, which needs no angle wrapping
        half = np.arcsin(np.minimum(1.0, rad / np.maximum(dc, 1e-12))) + _WINDOW_MARGIN
        inv = 1.0 / np.maximum(dc, 1e-12)
        cos_k, sin_k = self._ray_directions(angles)
        dot = np.multiply.outer(dx * inv, cos_k)
        dot += np.multiply.outer(dy * inv, sin_k)
        hit = (dot >= np.cos(half)[:, None]) | inside[:, None]
        # ui is sorted (np.nonzero's row-major order): OR each UAV's pairs with one reduceat
        new = np.empty(ui.size, dtype=bool)
        new[0] = True
        np.not_equal(ui[1:], ui[:-1], out=new[1:])
        first = new.nonzero()[0]
        mask[ui[first]] = np.logical_or.reduceat(hit, first, axis=0)
        return mask

    def _ray_directions(self, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """cos and sin of the ray angles, kept for the last angles seen (a scenario's are fixed)."""
        cached = self._directions  # the batch passes its own array every step: known by identity
        if cached is None or not (cached[0] is angles or np.array_equal(cached[1], angles)):
            cached = self._directions = (angles, angles.copy(), np.cos(angles), np.sin(angles))
        return cached[2], cached[3]

    def cast_rays(
        self,
        positions: np.ndarray,
        alive: np.ndarray,
        angles: np.ndarray,
        length: float | np.ndarray,
        surface: np.ndarray | None = None,
        field: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Horizontal rays from every UAV at the inertial ``angles`` (one ``rayTestBatch`` call per
        16,384 rays, pybullet's limit).

        ``positions`` (U, 2) are UAVs of the fields ``field`` (U,) (None: field 0), ``length`` one
        ray length or one per UAV. Returns (U, R) hit distances (the ray length where nothing is
        hit), (U, R) the obstacle index within its field of each hit (-1 for a miss) and
        (U, R, 2) horizontal surface normals at the hits (0 for a miss). Rays ignore UAV bodies.
        ``surface``: see ``ray_candidates``. When no obstacle is in reach the three arrays are a
        shared, read-only all-miss scan: copy before writing.
        """
        dist, which, hits = self.scan(positions, alive, angles, length, surface, field)
        normal = np.zeros(which.shape + (2,))
        normal.reshape(-1, 2)[hits[0]] = hits[3]
        return dist, which, normal

    def scan(
        self,
        positions: np.ndarray,
        alive: np.ndarray,
        angles: np.ndarray,
        length: float | np.ndarray,
        surface: np.ndarray | None = None,
        field: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, ...]]:
        """``cast_rays``'s distances and hit obstacles, with the hits as flat lists instead of the
        dense normals: (flat UAV-ray index u R + r in row-major order, obstacle, distance, (hits, 2)
        normal), what ``sensing.ray_threats`` reads (the batch's hot path: no densify-and-search)."""
        n, r = positions.shape[0], angles.shape[0]
        lengths = _per_uav(length, n)
        ui, ri = np.nonzero(self.ray_candidates(positions, alive, angles, lengths, surface, field))
        if ui.size == 0:  # no ray can reach an obstacle: every ray misses
            return self._no_hits(lengths, r)
        starts = np.empty((ui.size, 3))
        starts[:, 0] = positions[ui, 0]
        starts[:, 1] = positions[ui, 1]
        starts[:, 2] = self.altitude + (self.layer_z[0] if field is None else self.layer_z[field[ui]])
        ends = starts.copy()
        ray_len = lengths[ui]
        ends[:, 0] += ray_len * np.cos(angles[ri])
        ends[:, 1] += ray_len * np.sin(angles[ri])
        results = []
        for s in range(0, ui.size, MAX_RAYS_PER_CALL):
            results += self.client.rayTestBatch(
                starts[s : s + MAX_RAYS_PER_CALL], ends[s : s + MAX_RAYS_PER_CALL], collisionFilterMask=_OBSTACLE_GROUP
            )
        # each result is (body, link, fraction, position, normal): transposed in C, not per ray
        body_ids, _, fractions, _, normals = zip(*results)
        body = np.array(body_ids, dtype=np.int64)
        hit = body >= 0
        flat = (ui * r + ri)[hit]
        obstacle = self._body_obstacle[body[hit]]
        d = np.array(fractions)[hit] * ray_len[hit]
        dist = np.repeat(lengths[:, None], r, axis=1)
        which = np.full((n, r), -1, dtype=np.int64)
        dist.reshape(-1)[flat] = d
        which.reshape(-1)[flat] = obstacle
        normal = np.fromiter(chain.from_iterable(normals), dtype=float, count=3 * ui.size).reshape(-1, 3)[hit, :2]
        return dist, which, (flat, obstacle, d, normal)

    def _no_hits(self, lengths: np.ndarray, r: int) -> tuple[np.ndarray, np.ndarray, tuple[np.ndarray, ...]]:
        """The all-miss scan, built once per shape and read-only (so it can be shared between
        steps): in open air this saves the allocations of a scan per step."""
        n = lengths.shape[0]
        if (
            self._empty_scan is None
            or self._empty_scan[0] != (n, r)
            or not np.array_equal(self._empty_scan[1][0][:, 0], lengths)
        ):
            no = np.zeros(0, dtype=np.int64)
            arrays = (
                np.repeat(lengths[:, None], r, axis=1),
                np.full((n, r), -1, dtype=np.int64),
                (no, no, np.zeros(0), np.zeros((0, 2))),
            )
            for a in arrays[:2]:
                a.flags.writeable = False
            self._empty_scan = ((n, r), arrays)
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
    def _add_visuals(self) -> None:
        """Rebuild every layer with visual shapes, the UAVs placed as last pushed. The bodies and
        their collision shapes are the same, so rays and contacts are too (tests/test_world.py)."""
        self.visuals = True
        self.layer_gap = 0.0  # build_fields re-lays every layer
        self.build_fields(self._field_specs())
        if self._pushed is not None:
            self.push(*self._pushed)

    def camera_image(
        self, center: np.ndarray, extent: tuple[float, float], size: tuple[int, int], field: int | None = None
    ) -> np.ndarray:
        """Top-down orthographic RGB image (H, W, 3) uint8 of the bodies, from the TinyRenderer.

        World x maps to image columns (left to right) and world y to rows (bottom to top) over
        ``extent`` = (width, height) metres around ``center``. ``field``: the image of that
        field's layer alone (the clipping planes are moved in to its height; None: field 0 as the
        single env has always drawn it).
        """
        if not self.visuals:
            self._add_visuals()
        p = self.client
        width_px, height_px = size
        half_w, half_h = extent[0] / 2.0, extent[1] / 2.0
        cx, cy = float(center[0]), float(center[1])
        # A far, narrow perspective camera is orthographic to within 0.1 %: the TinyRenderer
        # draws nothing with a hand-made orthographic matrix.
        distance = 20.0 * max(half_w, half_h)
        z = self.altitude + (0.0 if field is None else float(self.layer_z[field]))
        view = p.computeViewMatrix([cx, cy, z + distance], [cx, cy, z], [0.0, 1.0, 0.0])
        fov = float(np.degrees(2.0 * np.arctan(half_h / distance)))
        near, far = distance * 0.5, distance * 1.5
        if field is not None and self.layer_gap > 0.0:  # the layers above and below lie beyond the planes
            near, far = distance - 0.5 * self.layer_gap, distance + 0.5 * self.layer_gap
        proj = p.computeProjectionMatrixFOV(fov, half_w / half_h, near, far)
        _, _, rgba, _, _ = p.getCameraImage(width_px, height_px, view, proj, renderer=pybullet.ER_TINY_RENDERER)
        img = np.asarray(rgba, dtype=np.uint8).reshape(height_px, width_px, 4)
        return img[:, :, :3].copy()
