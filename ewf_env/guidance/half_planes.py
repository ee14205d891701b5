"""The velocity closest to a preferred one inside a set of half-planes: the small QP that a
control-barrier-function filter and ORCA both solve, once per UAV and step (numpy only).

    minimise |u - u_ref|^2  subject to  a_k . u >= b_k  for every real constraint k

In two dimensions the optimum is exact by enumeration: it is ``u_ref`` itself, or the projection
of ``u_ref`` onto one constraint line, or the intersection of two lines, whichever is feasible
and nearest (a convex QP's optimum lies on the face of its active set, and in the plane an
active set has at most two independent lines). With K constraints that is 1 + K + K(K-1)/2
candidates, each checked against all K: for K <= 16, a few thousand products per UAV.

Where no point satisfies every constraint (two neighbours closing from opposite sides faster than
the lags allow), the same candidates are ranked by their largest violation instead, and the
least-violating one is taken: a documented fallback, not an exact minimax.
"""

from __future__ import annotations

import numpy as np

FEASIBLE_TOL = 1e-9  # a constraint met to this slack counts as met (rounding on the lines)


def closest_in_half_planes(
    u_ref: np.ndarray, a: np.ndarray, b: np.ndarray, mask: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """(u (N, 2), feasible (N,)) for preferred points ``u_ref`` (N, 2), constraint normals ``a``
    (N, K, 2), offsets ``b`` (N, K) and ``mask`` (N, K) (False: no constraint in that slot).
    ``feasible`` is False where the constraints had no common point (then ``u`` is the
    least-violating candidate, see the module docstring)."""
    n, k = mask.shape
    active = int(mask.sum(axis=1).max(initial=0))
    if active < k:  # the real constraints first, in their order, and no more slots than a row fills:
        # the same candidates in the same order, so the same answer, for far fewer pairs
        order = np.argsort(~mask, axis=1, kind="stable")[:, :active]
        a = np.take_along_axis(a, order[..., None], axis=1)
        b, mask, k = np.take_along_axis(b, order, axis=1), np.take_along_axis(mask, order, axis=1), active
    if k == 0:
        return u_ref.copy(), np.ones(n, dtype=bool)
    a = np.where(mask[..., None], a, 0.0)
    b = np.where(mask, b, -np.inf)  # an empty slot is met by every point
    norm2 = np.einsum("nkd,nkd->nk", a, a)
    safe = np.where(norm2 > 0.0, norm2, 1.0)
    # projections of u_ref onto each line a.u = b (only where u_ref violates it is that useful)
    excess = b - np.einsum("nkd,nd->nk", a, u_ref)
    proj = u_ref[:, None, :] + (np.where(mask, excess, 0.0) / safe)[..., None] * a  # (n, k, 2)
    # intersections of every pair of lines
    i, j = np.triu_indices(k, 1)
    a1, a2, b1, b2 = a[:, i], a[:, j], np.where(mask, b, 0.0)[:, i], np.where(mask, b, 0.0)[:, j]
    det = a1[..., 0] * a2[..., 1] - a1[..., 1] * a2[..., 0]
    ok_pair = mask[:, i] & mask[:, j] & (np.abs(det) > 1e-12)
    det = np.where(ok_pair, det, 1.0)
    x = np.stack([(b1 * a2[..., 1] - b2 * a1[..., 1]) / det, (a1[..., 0] * b2 - a2[..., 0] * b1) / det], axis=-1)
    cand = np.concatenate([u_ref[:, None, :], proj, x], axis=1)  # (n, 1 + k + pairs, 2)
    real = np.concatenate([np.ones((n, 1), bool), mask, ok_pair], axis=1)
    slack = np.einsum("nkd,ncd->nck", a, cand) - b[:, None, :]  # (n, c, k)
    worst = np.where(real, np.min(slack, axis=-1), -np.inf)  # the most violated constraint
    dist = np.einsum("ncd,ncd->nc", cand - u_ref[:, None, :], cand - u_ref[:, None, :])
    feasible_c = real & (worst >= -FEASIBLE_TOL)
    feasible = feasible_c.any(axis=1)
    pick = np.where(feasible, np.argmin(np.where(feasible_c, dist, np.inf), axis=1), np.argmax(worst, axis=1))
    return cand[np.arange(n), pick], feasible
