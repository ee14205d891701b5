"""Figures of an evaluation: metrics with confidence intervals, trajectories side by side."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ewf_env.analysis.figures import (
    draw_obstacles,
    flying_mask,
    mark_collisions,
    mark_start_goal,
    masked,
    new_figure,
    obstacle_ranges,
    plan_limits,
    uav_colour,
)
from ewf_env.analysis.rollout import Trajectory
from ewf_env.training.files import atomic_path

BARS = [
    ("success", "success rate", True),
    ("collision", "collision rate", True),
    ("violation", "safety-range violation rate", True),
    ("formation_error_mean", "mean formation error (m)", False),
    ("time_to_goal", "time to goal (s)", False),
    ("control_effort", "control effort", False),
]


def bar_chart(summary: dict[str, dict], path: Path) -> Path:
    """One panel per main metric, one bar per policy, 95 % interval as error bar."""
    fig = new_figure((12.0, 6.5))
    axes = fig.subplots(2, 3)
    names = list(summary)
    x = np.arange(len(names))
    for ax, (key, label, is_rate) in zip(axes.ravel(), BARS):
        vals = np.array([summary[n][key]["rate" if is_rate else "mean"] for n in names], dtype=float)
        ci = np.array([summary[n][key]["ci95"] for n in names], dtype=float)
        err = np.abs(np.stack([vals - ci[:, 0], ci[:, 1] - vals]))
        err = np.where(np.isfinite(err), err, 0.0)
        ax.bar(x, np.nan_to_num(vals), yerr=err, capsize=4, color=[uav_colour(i) for i in range(len(names))])
        ax.set_xticks(x, names, rotation=20)
        ax.set_title(label, fontsize=10)
        if is_rate:
            ax.set_ylim(0, 1.05)
        ax.grid(True, axis="y", alpha=0.3)
    fig.suptitle("Policies on the same episodes (95 % intervals)")
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
    return path


def trajectories_grid(trajs: dict[str, Trajectory], path: Path, title: str) -> Path:
    """Each trajectory in its own panel, same axes limits when the obstacles are the same."""
    n = len(trajs)
    cols = min(n, 2 if n > 1 else 1)
    rows = math.ceil(n / cols)
    first = next(iter(trajs.values()))
    wide = np.ptp(first.position[..., 0]) > 2 * np.ptp(first.position[..., 1])
    fig = new_figure((7.5 * cols, (3.2 if wide else 6.0) * rows))
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    for ax, (name, traj) in zip(axes, trajs.items()):
        ranges = obstacle_ranges(traj.obstacles, traj.d_safe_obstacle, traj.d_sense_obstacle)
        draw_obstacles(ax, traj, ranges, labels=False)
        pos = masked(traj.position, flying_mask(traj))
        for i in range(pos.shape[1]):
            ax.plot(pos[:, i, 0], pos[:, i, 1], color=uav_colour(i), lw=1.0)
        mark_start_goal(ax, traj)
        mark_collisions(ax, traj)
        xlim, ylim = plan_limits(traj, ranges)
        ax.set_xlim(*xlim)
        ax.set_ylim(*ylim)
        ax.set_aspect("equal")
        ax.set_title(name, fontsize=10)
        ax.grid(True, alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle(title)
    with atomic_path(path) as tmp:
        fig.savefig(tmp)
    return path
