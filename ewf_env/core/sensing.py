"""From ray hits to obstacle threats (pure numpy; the rays themselves come from ``world.py``).

A UAV does not know the obstacles. Each step its rays return, per ray, a hit distance, the hit
body and the surface normal there. For each obstacle it has hit (grouped by hit body) it needs
one threat point, the P_Threat of Eq. (21) and the d_U-O of Eq. (30):

- ``threat="fit"`` (default): the obstacles are vertical cylinders, so every hit k satisfies
  h_k = c + rho n_k for the unknown centre c and radius rho. With two or more hits the
  least-squares solution is rho = sum (h_k - h_mean).(n_k - n_mean) / sum |n_k - n_mean|^2,
  c = h_mean - rho n_mean, exact for a circle, and the threat point is the nearest surface point
  c + rho (P - c) / |P - c|. With a single hit (or a degenerate fit) the hit itself is used.
- ``threat="nearest_hit"``: the nearest hit of each obstacle, as the rays give it. Its direction is
  quantised to the ray spacing, which flips Eq. (19)'s side choice when a UAV flies at an obstacle
  head-on (docs/paper_readings.md).

``exact_threats`` is the ablation with perfect knowledge of the obstacles within sensing range.
"""

from __future__ import annotations

import numpy as np

THREAT_ESTIMATES = ("fit", "nearest_hit")
_PARTITION_FROM = 64  # UAVs: nearest_neighbours sorts fully up to here


def _top_k(ui: np.ndarray, d: np.ndarray, rel: np.ndarray, n: int, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Scatter per-(UAV, obstacle) threats into (n, k) slots, nearest first."""
    out = np.zeros((n, k, 2))
    mask = np.zeros((n, k), dtype=bool)
    if ui.size == 0 or k == 0:
        return out, mask
    order = np.lexsort((d, ui))
    ui, rel = ui[order], rel[order]
    rank = np.arange(ui.size) - np.searchsorted(ui, ui, side="left")
    keep = rank < k
    out[ui[keep], rank[keep]] = rel[keep]
    mask[ui[keep], rank[keep]] = True
    return out, mask


def ray_threats(
    position: np.ndarray,
    ray_angles: np.ndarray,
    distance: np.ndarray,
    hit_body: np.ndarray,
    normal: np.ndarray | None,
    k: int,
    estimate: str = "fit",
    hits: tuple[np.ndarray, ...] | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Threat points of the k nearest sensed obstacles per UAV, relative to the UAV.

    Args:
        position: (N, 2) UAV positions (the ray origins).
        ray_angles: (R,) inertial ray directions.
        distance: (N, R) hit distances; hit_body: (N, R) obstacle index or -1; normal: (N, R, 2).
        k: slots per UAV.
        hits: the same hits as flat lists (``world.BulletWorld.scan``), read instead of
            searching ``hit_body`` (``normal`` may then be None).

    Returns:
        rel (N, k, 2) threat point - P_UAV, and mask (N, k).
    """
    n, r = hit_body.shape
    if hits is None:
        body = hit_body.reshape(-1)
        idx = np.flatnonzero(body >= 0)  # flat (UAV, ray) indices of the hits: one gather per array
        hits = (idx, body[idx], distance.reshape(-1)[idx], normal.reshape(-1, 2)[idx])
    idx, oi, d, hit_normal = hits
    if idx.size == 0 or k == 0:
        return np.zeros((n, k, 2)), np.zeros((n, k), dtype=bool)
    ui = idx // r
    # Sort hits by (UAV, obstacle, distance): each (UAV, obstacle) group is contiguous, nearest first.
    order = np.lexsort((d, ui * (int(oi.max()) + 1) + oi))
    idx, ui, oi, d, hit_normal = idx[order], ui[order], oi[order], d[order], hit_normal[order]
    ri = idx % r
    new = np.empty(ui.size, dtype=bool)
    new[0] = True
    new[1:] = (ui[1:] != ui[:-1]) | (oi[1:] != oi[:-1])
    first = np.nonzero(new)[0]
    g_uav = ui[first]
    # columns: hit point - P_UAV (x, y), normal (x, y), h.n, n.n, 1
    cols = np.empty((ui.size, 7))
    cols[:, 0] = d * np.cos(ray_angles[ri])
    cols[:, 1] = d * np.sin(ray_angles[ri])
    rel = cols[first, 0:2]
    if estimate == "fit":
        cols[:, 2:4] = hit_normal
        cols[:, 4] = cols[:, 0] * cols[:, 2] + cols[:, 1] * cols[:, 3]
        cols[:, 5] = cols[:, 2] ** 2 + cols[:, 3] ** 2
        cols[:, 6] = 1.0
        sums = np.add.reduceat(cols, first, axis=0)  # per group, the groups being contiguous
        cnt = sums[:, 6]
        h_mean = sums[:, 0:2] / cnt[:, None]
        n_mean = sums[:, 2:4] / cnt[:, None]
        # sum (h - h_mean).(n - n_mean) and sum |n - n_mean|^2, expanded
        num = sums[:, 4] - cnt * (h_mean[:, 0] * n_mean[:, 0] + h_mean[:, 1] * n_mean[:, 1])
        den = sums[:, 5] - cnt * (n_mean[:, 0] * n_mean[:, 0] + n_mean[:, 1] * n_mean[:, 1])
        ok = den > 1e-8
        rho = np.where(ok, num / np.where(ok, den, 1.0), 0.0)
        ok &= rho > 0.0
        centre = h_mean - rho[:, None] * n_mean  # relative to the UAV
        dist_c = np.sqrt(centre[:, 0] ** 2 + centre[:, 1] ** 2)
        ok &= dist_c > rho  # the UAV must be outside the fitted circle
        if ok.any():
            fitted = centre * (1.0 - rho / np.where(ok, dist_c, 1.0))[:, None]
            rel = np.where(ok[:, None], fitted, rel)
    elif estimate != "nearest_hit":
        raise ValueError(f"threat estimate must be one of {THREAT_ESTIMATES}, got {estimate!r}")
    return _top_k(g_uav, np.sqrt(rel[:, 0] ** 2 + rel[:, 1] ** 2), rel, n, k)


def exact_threats(
    position: np.ndarray,
    obstacles: np.ndarray,
    alive: np.ndarray,
    d_sense: float,
    k: int,
    valid: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Ablation: the exact nearest surface point of every obstacle within ``d_sense`` of the surface.

    ``obstacles``: (M, 3) shared by every UAV, or (N, M, 3) one set per UAV (a batch's rows, with
    ``valid`` (N, M) False for padding)."""
    n = position.shape[0]
    if obstacles.shape[-2] == 0 or k == 0:
        return np.zeros((n, k, 2)), np.zeros((n, k), dtype=bool)
    obst = obstacles if obstacles.ndim == 3 else obstacles[None]
    to_c = obst[..., :2] - position[:, None, :]
    dc = np.hypot(to_c[..., 0], to_c[..., 1])
    surface = np.maximum(dc - obst[..., 2], 0.0)  # a UAV inside an obstacle is on its surface
    near = (surface <= d_sense) & alive[:, None]
    if valid is not None:
        near &= valid
    ui, oi = np.nonzero(near)
    safe = dc[ui, oi] > 1e-9
    unit = np.where(safe[:, None], to_c[ui, oi] / np.where(safe, dc[ui, oi], 1.0)[:, None], [1.0, 0.0])
    rel = surface[ui, oi][:, None] * unit
    return _top_k(ui, surface[ui, oi], rel, n, k)


def nearest_neighbours(distances: np.ndarray, k: int) -> np.ndarray:
    """(..., N, k) indices of each UAV's k nearest others by ``distances`` (..., N, N), inf for a
    UAV not heard (and on the diagonal), nearest first, ties in index order. With more slots than
    others heard, the extra slots hold an inf entry (the UAV itself when k > N - 1), so a mask
    ``isfinite`` of the distances they index marks them as padding.

    A full stable sort up to ``_PARTITION_FROM`` UAVs: it orders ties by index whatever the
    padding, so a field of a batch gets the slots it gets alone; beyond, a partition first (a
    full sort of (N, N) dominates at large N)."""
    n = distances.shape[-1]
    if n > _PARTITION_FROM and k < n - 1:
        if k == 0:
            return np.zeros(distances.shape[:-1] + (0,), dtype=np.int64)
        part = np.argpartition(distances, k - 1, axis=-1)[..., :k]
        part = np.sort(part, axis=-1)  # ties by index, as the full sort
        sub = np.take_along_axis(distances, part, axis=-1)
        return np.take_along_axis(part, np.argsort(sub, axis=-1, kind="stable"), axis=-1)
    order = np.argsort(distances, axis=-1, kind="stable")[..., :k]
    pad = k - order.shape[-1]
    if pad > 0:
        rows = np.broadcast_to(np.arange(n)[:, None], distances.shape[:-1] + (pad,))
        order = np.concatenate([order, rows], axis=-1)
    return order
