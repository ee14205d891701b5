"""A closest-approach safety filter on a heading command (not part of the paper's law; numpy only).

Where the expert fails on the ``open`` tier (docs/training.md, sixth attempt) two UAVs of one arm of
the V pass just inside the 5 m UAV safety range while both avoid an obstacle: Eq. (25) steers a
UAV along the tangent of its neighbour's safety circle, i.e. it aims to graze d_safe, and the
neighbour's own motion and the heading lag carry it inside. This filter keeps the command's speed
and rotates its heading by the smallest angle (at most ``max_turn``) for which the predicted
closest approach to every heard neighbour inside ``d_sense`` is at least ``margin``, predicted at
constant velocities (the neighbour's current one, the UAV's own at the rotated heading and the
commanded speed) over ``horizon`` seconds. If no rotation reaches the margin it takes the one with
the widest closest approach. Candidates are the rotations 0, -step, +step, -2 step, ... (ties
of equal size go to the right turn first, an arbitrary but fixed choice).

It is the scripted teacher of ``train.py --teacher filter`` and the ``filter`` baseline
(``baselines.safety_filter``); its correction is one a residual can fly (a heading residual of at
most 45 degrees, the speed residual unused).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .dynamics import closest_approach
from .expert import Perception


@dataclass(frozen=True)
class FilterParams:
    """Constants of ``filter_heading``; distances in m, times in s, angles in radians."""

    margin: float = 7.0  # wanted closest approach, centre to centre (d_safe_uav is 5 m)
    horizon: float = 4.0  # look-ahead of the constant-velocity prediction
    max_turn: float = np.pi / 4  # the largest rotation of the command (the residual's authority)
    step: float = np.radians(5.0)  # spacing of the candidate rotations
    d_sense: float = 12.0  # neighbours farther than this (centre to centre) are ignored

    def __post_init__(self) -> None:
        for name in ("margin", "horizon", "step", "d_sense"):
            if not np.isfinite(getattr(self, name)) or getattr(self, name) <= 0.0:
                raise ValueError(f"FilterParams.{name} must be a finite number > 0, got {getattr(self, name)!r}")
        if not 0.0 <= self.max_turn <= np.pi:
            raise ValueError(f"FilterParams.max_turn must lie in [0, pi], got {self.max_turn!r}")

    def rotations(self) -> np.ndarray:
        k = int(np.floor(self.max_turn / self.step + 1e-9))
        steps = np.arange(-k, k + 1) * self.step
        return steps[np.argsort(np.abs(steps), kind="stable")]  # 0 first, then -step, +step, ...


def filter_heading(p: Perception, heading: np.ndarray, speed: np.ndarray, fp: FilterParams) -> np.ndarray:
    """(N,) rotation to add to the heading command ``heading`` (N,) flown at ``speed`` (N,)."""
    rot = fp.rotations()
    rel, mask = p.neighbour_rel, p.neighbour_mask  # (N, k, 2), (N, k)
    if rel.shape[1] == 0:
        return np.zeros(heading.shape[0])
    near = mask & (np.sqrt(rel[..., 0] ** 2 + rel[..., 1] ** 2) < fp.d_sense)
    out = np.zeros(heading.shape[0])
    rows = np.nonzero(near.any(axis=1))[0]
    if rows.size == 0:
        return out
    own = np.stack([np.cos(p.heading[rows]), np.sin(p.heading[rows])], axis=-1) * p.speed[rows, None]
    v_nb = p.neighbour_vel[rows] + own[:, None, :]  # (n, k, 2) the neighbours' inertial velocities
    theta = heading[rows, None] + rot[None, :]  # (n, D)
    v_own = np.stack([np.cos(theta), np.sin(theta)], axis=-1) * speed[rows, None, None]  # (n, D, 2)
    _, d = closest_approach(rel[rows][:, None], v_nb[:, None] - v_own[:, :, None], fp.horizon)  # (n, D, k)
    worst = np.where(near[rows][:, None, :], d, np.inf).min(axis=-1)  # (n, D)
    ok = worst >= fp.margin
    pick = np.where(ok.any(axis=1), ok.argmax(axis=1), worst.argmax(axis=1))
    out[rows] = rot[pick]
    return out
