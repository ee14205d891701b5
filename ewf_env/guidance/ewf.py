"""The elastic weighting factor (paper Sec. 4, Eqs. 27-32)."""

from __future__ import annotations

import numpy as np


def elastic_weighting_factor(
    distance: np.ndarray | float, d_safe: np.ndarray | float, d_sense: np.ndarray | float, e_g: float = 0.5
) -> np.ndarray:
    """E for a UAV at ``distance`` from one threat (Definition 4.1, Eqs. 27-28).

    T = d_sense - d_U-T, T_s = 0, T_f = d_sense - d_safe, T_g = (T_s + T_f) / 2 (Eq. 28).

    Eq. (28) defines E_s, E_g, E_f as E evaluated at T_s, T_g, T_f, which is circular. Continuity of
    Eq. (27) with its outer branches forces E_s = 1 and E_f = 0; E_g is free as printed, and
    E_g = 0.5 (the default) is the only value that also makes E continuously differentiable at
    T_g. ``e_g`` is exposed for ablations. Eq. (28) also prints T_s = d_sense - d_sense (= 0):
    taken as written, it places the start of the transition at the sensing range.

    ``d_safe`` and ``d_sense`` broadcast against ``distance`` (one range pair per threat slot).
    Returns E in [0, 1]: 1 beyond the sensing range, 0 inside the safety range.
    """
    t = d_sense - np.asarray(distance, dtype=float)
    t_s = 0.0
    t_f = d_sense - np.asarray(d_safe, dtype=float)
    t_g = 0.5 * (t_s + t_f)
    e_s, e_f = 1.0, 0.0
    # T is clipped to [T_s, T_f]: the rising branch gives exactly E_s = 1 at T_s and the falling
    # branch exactly E_f = 0 at T_f, which are the outer branches of Eq. (27).
    tc = np.minimum(np.maximum(t, t_s), t_f)
    rising = (e_s - e_g) * np.cos(0.5 * np.pi * (tc - t_s) / (t_g - t_s)) + e_g
    falling = (e_f - e_g) * np.cos(0.5 * np.pi * (tc - t_f) / (t_g - t_f)) + e_g
    return np.where(tc < t_g, rising, falling)


def combine_headings(
    r_form: np.ndarray, r_ca: np.ndarray, e_threat: np.ndarray, fallback: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Eqs. (29), (31): blend formation and avoidance heading vectors with the EWF.

    Args:
        r_form: (N, 2) formation heading vectors (Eq. 9).
        r_ca: (N, T, 2) avoidance heading vectors (Eq. 25), one per threat slot.
        e_threat: (N, T) E_j / e_k of each slot (Eq. 30); padded slots and threats beyond the
            sensing range carry 1, so they leave the product and the sum unchanged.
        fallback: (N, 2) unit vectors used when the blend cancels to zero (current heading).

    Returns:
        r_c (N, 2), Eq. (31) normalised to unit length (only its direction enters Eq. 32), and
        E_uav (N,), Eq. (29).
    """
    e_uav = np.prod(e_threat, axis=1)
    r_c = e_uav[:, None] * r_form + np.matmul((1.0 - e_threat)[:, None, :], r_ca)[:, 0, :]
    norm = np.sqrt(r_c[:, 0] ** 2 + r_c[:, 1] ** 2)
    safe = norm > 1e-12
    if not safe.all():
        r_c = np.where(safe[:, None], r_c / np.where(safe, norm, 1.0)[:, None], fallback)
    else:
        r_c /= norm[:, None]
    return r_c, e_uav
