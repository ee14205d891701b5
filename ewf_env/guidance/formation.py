"""Formation flight guidance (paper Sec. 2): virtual structure, look-ahead heading, speed cases.

Everything here is pure numpy and vectorised over UAVs: arrays have a leading UAV axis ``(N, ...)``
and 2-D vectors live on a trailing axis of size 2, in the inertial frame (paper Eq. 1).
"""

from __future__ import annotations

import math

import numpy as np

FORMATION_SHAPES = ("v", "wedge", "line_abreast", "column", "echelon", "box", "diamond", "circle")

# Speed-command cases of Sec. 2.3.2, reported per UAV so that users can plot them.
CASE_STABLE = 1  # Case 1: Eq. (14) holds
CASE_PURSUING = 21  # Case 2.1: Eq. (15), d1 <= d2, the UAV is behind its formation position
CASE_PURSUED = 22  # Case 2.2: Eq. (16), d1 > d2, the UAV is ahead of its formation position

_EPS = 1e-9


def _centred(offsets: np.ndarray) -> np.ndarray:
    return offsets - offsets.mean(axis=0, keepdims=True)


def formation_offsets(shape: str, n: int, spacing: float, v_half_angle: float = np.pi / 6) -> np.ndarray:
    """Formation positions relative to the geometric centre, in the structure frame (x forward).

    The offsets sum to zero, so the geometric centre of UAVs flying exactly in formation is the
    structure's anchor (Eq. 6). ``spacing`` is the distance between neighbouring slots.

    Shapes (``n`` UAVs, slot 0 first):

    - ``v``: the paper's Table 1: a leader with two trailing arms at +-``v_half_angle`` from the
      backward axis; order leader, left arm outwards, right arm inwards (Table 1's UAV1..UAV5).
    - ``wedge``: a filled triangle, rows of 1, 2, 3, ... slots, rows ``spacing`` apart.
    - ``line_abreast``: one row across the direction of travel.
    - ``column``: one file along the direction of travel.
    - ``echelon``: one diagonal line trailing to the right at 45 degrees.
    - ``box``: a square-ish grid of ceil(sqrt(n)) columns.
    - ``diamond``: the box rotated by 45 degrees.
    - ``circle``: a ring whose chord between neighbours is ``spacing``.
    """
    if n < 1:
        raise ValueError(f"formation size n must be >= 1, got {n}")
    if not spacing > 0:
        raise ValueError(f"formation_spacing must be > 0, got {spacing}")
    idx = np.arange(n, dtype=float)
    if shape == "v":
        n_left = n // 2  # the left arm takes the odd one out
        n_right = n - 1 - n_left
        back = np.array([-np.cos(v_half_angle), np.sin(v_half_angle)])
        left = [k * spacing * back for k in range(1, n_left + 1)]
        right = [k * spacing * back * [1.0, -1.0] for k in range(n_right, 0, -1)]
        pts = np.array([[0.0, 0.0], *left, *right])
    elif shape == "wedge":
        pts, row = [], 0
        while len(pts) < n:
            for k in range(row + 1):
                pts.append([-row * spacing, (k - row / 2) * spacing])
            row += 1
        pts = np.array(pts[:n])
    elif shape == "line_abreast":
        pts = np.stack([np.zeros(n), -idx * spacing], axis=1)
    elif shape == "column":
        pts = np.stack([-idx * spacing, np.zeros(n)], axis=1)
    elif shape == "echelon":
        pts = np.stack([-idx, -idx], axis=1) * spacing / np.sqrt(2.0)
    elif shape in ("box", "diamond"):
        cols = int(np.ceil(np.sqrt(n)))
        pts = np.stack([-(idx // cols), idx % cols], axis=1) * spacing
        if shape == "diamond":
            c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
            pts = pts @ np.array([[c, s], [-s, c]])
    elif shape == "circle":
        if n == 1:
            pts = np.zeros((1, 2))
        else:
            radius = spacing / (2.0 * np.sin(np.pi / n))
            ang = 2.0 * np.pi * idx / n
            pts = radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    else:
        raise ValueError(f"formation_shape must be one of {FORMATION_SHAPES}, got {shape!r}")
    return _centred(np.asarray(pts, dtype=float))


def structure_offsets(
    offsets: np.ndarray | None, shape: str, n: int, spacing: float, v_half_angle: float = np.pi / 6
) -> np.ndarray:
    """The formation's slots relative to its geometric centre in the structure frame: given
    ``offsets`` (a scenario's own ``formation_offsets``) centred, else the ``shape``'s."""
    if offsets is not None:
        return offsets - offsets.mean(axis=0)
    return formation_offsets(shape, n, spacing, v_half_angle)


def structure_frame(start_centre: np.ndarray, goal: np.ndarray, local_offsets: np.ndarray) -> tuple[float, np.ndarray]:
    """(heading, slot offsets) of a structure that flies from ``start_centre`` to ``goal``: the
    heading of the line between them and the local offsets rotated onto it (Sec. 2.1). The UAVs'
    destinations are ``goal + offsets``."""
    to_goal = goal - start_centre
    heading = math.atan2(to_goal[1], to_goal[0])
    return heading, rotate(local_offsets, heading)


def rotate(vectors: np.ndarray, angle: float) -> np.ndarray:
    """Rotate 2-D vectors (..., 2) counter-clockwise by ``angle`` radians."""
    c, s = np.cos(angle), np.sin(angle)
    return vectors @ np.array([[c, s], [-s, c]])


def geometric_center(positions: np.ndarray, alive: np.ndarray | None = None) -> np.ndarray:
    """Eq. (6): P_GC = (1/n) sum_i P_UAV_i, over the UAVs still flying."""
    if alive is None:
        return positions.mean(axis=0)
    return positions[alive].mean(axis=0)


def centroid_anchor(positions: np.ndarray, offsets: np.ndarray, heard: np.ndarray) -> np.ndarray:
    """Each UAV's estimate of the structure anchor from the UAVs it hears (Eq. 6, decentralised).

    ``heard[..., i, j]`` is True when UAV i has UAV j's position (Assumption 2.2), including j = i.
    UAV i takes mean_j (P_j - o_j). When every UAV hears every other, this is exactly P_GC of Eq. (6)
    because the offsets sum to zero; with a finite communication range or lost UAVs it is the
    natural generalisation (the centroid of what is heard, corrected for the slots heard).
    Leading axes are batch axes. The sum over j runs in order (not a matrix product), so UAVs
    that nobody hears (padding) at the end of the axis change no bit.
    """
    w = heard.astype(float)
    count = np.maximum(w.sum(axis=-1), 1.0)[..., None]
    terms = w[..., :, :, None] * (positions - offsets)[..., None, :, :]  # [.., i, j] = w_ij (P_j - o_j)
    return np.add.accumulate(terms, axis=-2)[..., -1, :] / count


def structure_direction(anchor: np.ndarray, goal: np.ndarray, arrive: float) -> np.ndarray:
    """theta_r of Eqs. (7)-(8) as unit vectors (..., 2) from each anchor toward the goal; zero once
    an anchor is within ``arrive`` of the goal (the structure parks there)."""
    to_goal = goal - anchor
    dist = np.sqrt(np.sum(to_goal**2, axis=-1, keepdims=True))
    moving = dist > arrive
    return np.where(moving, to_goal / np.where(moving, dist, 1.0), 0.0)


_hypot = np.frompyfunc(math.hypot, 2, 1)  # math.hypot element by element (np.hypot differs in the last bit)


def advance_reference(
    reference: np.ndarray, goal: np.ndarray, v_ref: float, dt: float
) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (7)-(8): move the structure reference point toward the goal at V_ref (Euler step).

    ``reference`` and ``goal``: (2,) or (E, 2), one structure per row. Returns the new points and
    their velocity divided by V_ref (the unit direction theta_r, or zero once the goal is reached:
    the reference stops on the goal instead of overshooting it). The distance is ``math.hypot``'s,
    element by element, so a batch of structures moves bit for bit as each alone.
    """
    step = v_ref * dt
    ref, g = np.atleast_2d(reference), np.atleast_2d(goal)
    if ref.shape[0] == 1:  # one structure: Python floats, the same operations (the single env's hot path)
        x, y = float(g[0, 0] - ref[0, 0]), float(g[0, 1] - ref[0, 1])
        d = math.hypot(x, y)
        if d <= step:
            new, direction = g.astype(float), np.zeros((1, 2))
        else:
            direction = np.array([[x / d, y / d]])
            new = ref + step * direction
        return (new[0], direction[0]) if np.ndim(reference) == 1 else (new, direction)
    dx, dy = g[:, 0] - ref[:, 0], g[:, 1] - ref[:, 1]
    dist = _hypot(dx, dy).astype(float)
    arrive = dist <= step
    safe = np.where(arrive, 1.0, dist)
    direction = np.stack([dx / safe, dy / safe], axis=1)
    new = np.where(arrive[:, None], g, ref + step * direction)
    direction = np.where(arrive[:, None], 0.0, direction)
    if np.ndim(reference) == 1:
        return new[0], direction[0]
    return new, direction


def distance_to(points: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """(E,) ``math.dist`` of rows of (E, 2) points and targets (bit for bit, unlike ``np.hypot``)."""
    return _hypot(points[:, 0] - targets[:, 0], points[:, 1] - targets[:, 1]).astype(float)


def formation_command(
    to_form: np.ndarray,
    direction: np.ndarray,
    heading: np.ndarray,
    look_ahead: float,
    case22_angle: float,
    v_ref: float,
    v_min: float,
    v_max: float,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Formation heading vector and speed command for every UAV (Eqs. 9-18).

    Args:
        to_form: (N, 2) P_form - P_UAV.
        direction: (N, 2) dP_form/dt / V_ref, the unit direction theta_r of the structure (zero
            rows once the structure has stopped on its goal).
        heading: (N,) current heading, used only when the look-ahead point coincides with the UAV.
        look_ahead: the look-ahead factor K (metres; Ṗ_form / V_ref is a unit vector).
        case22_angle: the small angle e of Eq. (18), case 2.2.

    Returns:
        r_form (N, 2), the unit heading vector of Eq. (9); V_c (N,), Eqs. (17)-(18) clipped to
        Eq. (5); case (N,), one of CASE_STABLE, CASE_PURSUING, CASE_PURSUED.

    Readings (docs/paper_readings.md): the foot of the perpendicular of Fig. 4 is taken on the
    line through P_form along theta_r, so d_form-ver = s = (P_UAV - P_form) . theta_r is the
    along-track lead of the UAV and d_ver its cross-track distance. Case 2.1 (d1 <= d2) is s <= 0
    and case 2.2 (d1 > d2) is s > 0: the same as comparing distances to the goal while the
    projection lies before the goal. Case 2.2 sets K = d_form-ver + d_ver tan(e), which aims the
    UAV at the point of the track just ahead of its own projection, at V_min, so that its formation
    position catches up.
    """
    fx, fy = to_form[:, 0], to_form[:, 1]
    ux, uy = direction[:, 0], direction[:, 1]
    along = -(fx * ux + fy * uy)  # (P_UAV - P_form) . theta_r
    k = look_ahead
    lx, ly = fx + k * ux, fy + k * uy  # L - P with constant K, Eq. (9) numerator
    d_look = np.sqrt(lx * lx + ly * ly)
    stable = (d_look >= k * v_min / v_ref) & (d_look <= k * v_max / v_ref)  # Eq. (14)
    moving = (ux != 0.0) | (uy != 0.0)
    behind = along <= 0.0
    case = np.where(stable, CASE_STABLE, np.where(behind, CASE_PURSUING, CASE_PURSUED))
    speed = np.where(stable, v_ref / k * d_look, np.where(behind, v_max, v_min))  # Eqs. (17)-(18)
    d_used = d_look
    pursued = ~stable & ~behind & moving
    if pursued.any():
        cross = np.abs(fx * uy - fy * ux)
        k_used = along + cross * np.tan(case22_angle)
        lx = np.where(pursued, fx + k_used * ux, lx)
        ly = np.where(pursued, fy + k_used * uy, ly)
        d_used = np.sqrt(lx * lx + ly * ly)
    if not moving.all():  # structure parked on its goal: fly to the slot, Eq. (17) speed law
        speed = np.where(moving, speed, v_ref / k * d_look)
        case = np.where(moving, case, CASE_STABLE)
    speed = np.minimum(np.maximum(speed, v_min), v_max)  # Eq. (5)

    r_form = np.empty_like(to_form)
    safe = d_used > _EPS
    if safe.all():
        r_form[:, 0] = lx / d_used
        r_form[:, 1] = ly / d_used
    else:  # on the look-ahead point: keep flying along the structure (or the current heading)
        inv = 1.0 / np.where(safe, d_used, 1.0)
        fb_x = np.where(moving, ux, np.cos(heading))
        fb_y = np.where(moving, uy, np.sin(heading))
        r_form[:, 0] = np.where(safe, lx * inv, fb_x)
        r_form[:, 1] = np.where(safe, ly * inv, fb_y)
    return r_form, speed, case
