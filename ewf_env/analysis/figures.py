"""The paper's simulation figures (Sec. 5.2, Figs. 7-11) drawn from one recorded :class:`Trajectory`.

    from ewf_env.analysis.figures import paper_figures
    paths = paper_figures(traj, Path("results/paper"), env.scenario)

writes ``fig7_trajectories.png`` (trajectories over the obstacles with their safety and sensing
ranges), ``fig8_elastic_structure.png`` (snapshots of the formation structure), ``fig9_speed_heading.png``,
``fig10_ewf.png`` (E_uav of each UAV) and ``fig11_formation_error.png`` (distance from each UAV to
its formation position). Every range, speed limit and formation edge drawn comes from the scenario
flown (:func:`figure_geometry`); obstacles, goal and axis limits from the trajectory. Figures are
built as bare :class:`matplotlib.figure.Figure` objects on an Agg canvas, so no pyplot state or
display is touched.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from ..core.scenario import Scenario
from ..guidance.formation import formation_offsets
from .paper import CONVERGENCE_TOLERANCE
from .rollout import Trajectory

DPI = 120
LOG_FLOOR = 1e-4  # m, formation errors below this are drawn at the floor of the log axis
FIG_NAMES = (
    "fig7_trajectories.png",
    "fig8_elastic_structure.png",
    "fig9_speed_heading.png",
    "fig10_ewf.png",
    "fig11_formation_error.png",
)


def uav_colour(i: int) -> str:
    """Matplotlib's tab10 cycle, the palette render.py also uses, so UAVi matches across outputs."""
    return f"C{i % 10}"


def uav_label(i: int) -> str:
    return f"UAV{i + 1}"


def obstacle_ranges(obstacles: np.ndarray, d_safe: float, d_sense: float) -> np.ndarray:
    """(M, 2) safety and sensing ranges measured from each obstacle's centre (radius + surface range)."""
    r = obstacles[:, 2:3]
    return np.hstack([r + d_safe, r + d_sense])


@dataclass(frozen=True)
class FigureGeometry:
    """What the figures draw from the scenario: obstacle circles, speed limits, formation edges."""

    ranges: np.ndarray  # (M, 2) safety and sensing ranges from each obstacle's centre
    d_safe_obstacle: float  # surface ranges the circles were built from
    d_sense_obstacle: float
    v_min: float
    v_max: float
    edges: list[tuple[int, int]]  # slot pairs joined in Fig. 8
    scenario_name: str  # "paper" keeps the paper's figure titles


def spanning_edges(points: np.ndarray) -> list[tuple[int, int]]:
    """Edges of the Euclidean minimum spanning tree of (N, 2) ``points`` (Prim; ties to the lower index)."""
    n = len(points)
    if n < 2:
        return []
    d = np.hypot(*(points[:, None, :] - points[None, :, :]).transpose(2, 0, 1))
    inside = np.zeros(n, dtype=bool)
    inside[0] = True
    best, parent = d[0].copy(), np.zeros(n, dtype=int)
    edges = []
    for _ in range(n - 1):
        j = int(np.argmin(np.where(inside, np.inf, best)))
        edges.append((int(parent[j]), j))
        inside[j] = True
        closer = d[j] < best
        best[closer], parent[closer] = d[j][closer], j
    return edges


def structure_edges(scenario: Scenario) -> list[tuple[int, int]]:
    """Fig. 8's edges: the V of the paper (:func:`formation_edges`) for ``formation_shape="v"``,
    else the minimum spanning tree of the formation offsets."""
    n = scenario.n_uavs
    if scenario.formation_offsets is None and scenario.formation_shape == "v":
        return formation_edges(n)
    offsets = scenario.formation_offsets
    if offsets is None:
        offsets = formation_offsets(scenario.formation_shape, n, scenario.formation_spacing, scenario.v_half_angle)
    return spanning_edges(np.asarray(offsets, dtype=float))


def figure_geometry(
    traj: Trajectory,
    scenario: Scenario | None = None,
    *,
    d_safe_obstacle: float | None = None,
    d_sense_obstacle: float | None = None,
    v_min: float | None = None,
    v_max: float | None = None,
    edges: Sequence[tuple[int, int]] | None = None,
) -> FigureGeometry:
    """The ranges, speed limits and edges the figures draw, from ``scenario`` (the one flown, e.g.
    ``env.scenario``); keywords given override it. Without a scenario: the surface ranges recorded
    in ``traj`` (``run_episode`` records the scenario's), else the :class:`Scenario` defaults (Table 1),
    the default speed limits and the V of :func:`formation_edges`."""
    base = Scenario() if scenario is None else scenario
    if scenario is None and (traj.d_safe_obstacle or traj.d_sense_obstacle):
        safe, sense = traj.d_safe_obstacle, traj.d_sense_obstacle
    else:
        safe, sense = base.d_safe_obstacle, base.d_sense_obstacle
    safe = float(safe if d_safe_obstacle is None else d_safe_obstacle)
    sense = float(sense if d_sense_obstacle is None else d_sense_obstacle)
    n = traj.position.shape[1]
    if edges is None:
        edges = formation_edges(n) if scenario is None else structure_edges(scenario)
    return FigureGeometry(
        ranges=obstacle_ranges(np.asarray(traj.obstacles, dtype=float).reshape(-1, 3), safe, sense),
        d_safe_obstacle=safe,
        d_sense_obstacle=sense,
        v_min=float(base.v_min if v_min is None else v_min),
        v_max=float(base.v_max if v_max is None else v_max),
        edges=[(int(a), int(b)) for a, b in edges],
        scenario_name="paper" if scenario is None else scenario.name,
    )


def titled(title: str, geometry: FigureGeometry) -> str:
    """``title`` as is for the paper scenario, else with the scenario's name first."""
    if geometry.scenario_name == "paper":
        return title
    return f"{geometry.scenario_name}: {title}".replace("(paper Fig.", "(cf. paper Fig.")


def flying_mask(traj: Trajectory) -> np.ndarray:
    """(T+1, N) rows to draw: alive, plus the step on which a UAV was removed (where it collided)."""
    alive = traj.alive.astype(bool)
    died_now = np.zeros_like(alive)
    died_now[1:] = alive[:-1] & ~alive[1:]
    return alive | died_now


def masked(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``values`` as float with NaN where ``mask`` is False (broadcast over trailing axes)."""
    out = np.array(values, dtype=float)
    out[~mask] = np.nan
    return out


def wrapped_degrees(heading: np.ndarray) -> np.ndarray:
    """Heading in degrees on (-180, 180], with NaN inserted at wrap-arounds so lines do not jump."""
    deg = np.degrees(np.angle(np.exp(1j * heading)))
    out = deg.copy()
    jump = np.zeros_like(deg, dtype=bool)
    jump[1:] = np.abs(np.diff(deg, axis=0)) > 180.0
    out[jump] = np.nan
    return out


def formation_edges(n: int) -> list[tuple[int, int]]:
    """Edges of the V of ``formation_offsets("v", n, ...)``: leader to both arms, along each arm.

    The slots run leader, left arm outwards, right arm inwards, so the ring of consecutive slots
    minus the edge joining the two arm tips is the V (for n = 5: 1-2-3 and 1-5-4).
    """
    if n < 3:
        return [(0, 1)] if n == 2 else []
    tip_left = n // 2
    return [(i, (i + 1) % n) for i in range(n) if i != tip_left]


def new_figure(size: tuple[float, float]) -> Figure:
    fig = Figure(figsize=size, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def range_labels(obstacles: np.ndarray, ranges: np.ndarray) -> tuple[str, str]:
    """Legend texts of the safety and sensing circles: from the centre when every obstacle has the
    same radius (the paper's 50 m and 100 m), else the surface ranges."""
    radii = obstacles[:, 2]
    if len(radii) == 0 or np.all(radii == radii[0]):
        safe, sense = ranges[0] if len(ranges) else (0.0, 0.0)
        where = "centre"
    else:
        safe, sense = ranges[0] - radii[0]
        where = "surface"
    return f"safety range ({safe:g} m from {where})", f"sensing range ({sense:g} m from {where})"


def draw_obstacles(ax: Axes, traj: Trajectory, ranges: np.ndarray, labels: bool = True) -> None:
    """Filled obstacles, dashed safety and dotted sensing circles, each obstacle numbered."""
    safe_label, sense_label = range_labels(np.asarray(traj.obstacles, dtype=float).reshape(-1, 3), ranges)
    for m, ((x, y, r), (safe, sense)) in enumerate(zip(traj.obstacles, ranges)):
        first = labels and m == 0
        ax.add_patch(
            Circle((x, y), r, facecolor="0.55", edgecolor="0.3", zorder=1, label="obstacle" if first else None)
        )
        ax.add_patch(
            Circle(
                (x, y),
                safe,
                fill=False,
                edgecolor="0.35",
                linestyle="--",
                lw=1.0,
                zorder=1,
                label=safe_label if first else None,
            )
        )
        ax.add_patch(
            Circle(
                (x, y),
                sense,
                fill=False,
                edgecolor="0.5",
                linestyle=":",
                lw=1.2,
                zorder=1,
                label=sense_label if first else None,
            )
        )
        ax.annotate(f"O{m + 1}", (x, y), ha="center", va="center", fontsize=8, color="white", zorder=2)


def plan_limits(traj: Trajectory, ranges: np.ndarray, margin: float = 20.0) -> tuple[tuple, tuple]:
    """x and y limits covering the flight, the goal and every obstacle's sensing circle."""
    xy = traj.position[flying_mask(traj)]
    pts = [xy, traj.goal[None, :]]
    if len(traj.obstacles):
        c, s = traj.obstacles[:, :2], ranges[:, 1:2]
        pts += [c - s, c + s]
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0) - margin, allp.max(axis=0) + margin
    return (lo[0], hi[0]), (lo[1], hi[1])


def plan_axes(fig: Figure, traj: Trajectory, ranges: np.ndarray) -> Axes:
    ax = fig.add_subplot()
    draw_obstacles(ax, traj, ranges)
    xlim, ylim = plan_limits(traj, ranges)
    ax.set_xlim(*xlim)
    ax.set_ylim(*ylim)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(True, alpha=0.3)
    return ax


def mark_start_goal(ax: Axes, traj: Trajectory) -> None:
    start = traj.position[0]
    ax.scatter(start[:, 0], start[:, 1], s=22, marker="o", facecolor="white", edgecolor="k", zorder=4, label="start")
    ax.scatter(*traj.goal, s=160, marker="*", color="gold", edgecolor="k", zorder=4, label="goal of $P_{GC}$")


def mark_collisions(ax: Axes, traj: Trajectory) -> None:
    """A red cross where each UAV was removed, so a lost UAV is not mistaken for a short flight."""
    alive = traj.alive.astype(bool)
    steps, uavs = np.nonzero(alive[:-1] & ~alive[1:])
    for k, i in zip(steps + 1, uavs):
        ax.scatter(*traj.position[k, i], marker="x", s=60, color="red", zorder=5)


def fig7_trajectories(traj: Trajectory, geometry: FigureGeometry) -> Figure:
    fig = new_figure((14.0, 5.2))
    ax = plan_axes(fig, traj, geometry.ranges)
    pos = masked(traj.position, flying_mask(traj))
    for i in range(pos.shape[1]):
        ax.plot(pos[:, i, 0], pos[:, i, 1], color=uav_colour(i), lw=1.3, label=uav_label(i), zorder=3)
    mark_start_goal(ax, traj)
    mark_collisions(ax, traj)
    ax.set_title(titled("Trajectories of UAVs (paper Fig. 7)", geometry))
    ax.legend(loc="upper right", fontsize=8, ncol=2, framealpha=0.9)
    return fig


def snapshot_steps(traj: Trajectory, count: int) -> np.ndarray:
    """``count`` evenly spaced steps from reset to the last recorded row."""
    last = traj.position.shape[0] - 1
    return np.unique(np.round(np.linspace(0, last, count)).astype(int))


def draw_structure(
    ax: Axes,
    xy: np.ndarray,
    show: np.ndarray,
    edges: Sequence[tuple[int, int]],
    label: str | None = None,
    **line: object,
) -> None:
    """One line per edge between shown slots; ``label`` goes on the first only, for one legend entry."""
    for a, b in edges:
        if show[a] and show[b]:
            ax.plot(xy[[a, b], 0], xy[[a, b], 1], label=label, **line)
            label = None


def fig8_elastic_structure(traj: Trajectory, geometry: FigureGeometry, count: int) -> Figure:
    edges = geometry.edges
    fig = new_figure((14.0, 5.7))
    ax = plan_axes(fig, traj, geometry.ranges)
    flying = flying_mask(traj)
    pos = masked(traj.position, flying)
    for i in range(pos.shape[1]):
        ax.plot(pos[:, i, 0], pos[:, i, 1], color=uav_colour(i), lw=0.6, alpha=0.35, zorder=2)
    for n_snap, k in enumerate(snapshot_steps(traj, count)):
        first = n_snap == 0
        show = flying[k]
        draw_structure(
            ax,
            traj.formation_position[k],
            show,
            edges,
            color="0.4",
            lw=0.9,
            ls="--",
            zorder=3,
            label="virtual structure (formation positions)" if first else None,
        )
        ax.scatter(*traj.formation_position[k][show].T, s=10, facecolor="white", edgecolor="0.4", lw=0.6, zorder=3)
        draw_structure(
            ax,
            traj.position[k],
            show,
            edges,
            color="k",
            lw=1.4,
            zorder=4,
            label="formation structure (UAVs)" if first else None,
        )
        for i in np.nonzero(show)[0]:
            ax.scatter(
                *traj.position[k, i],
                s=22,
                color=uav_colour(i),
                edgecolor="k",
                lw=0.4,
                zorder=5,
                label=uav_label(i) if first else None,
            )
        top = traj.position[k][show]
        ax.annotate(
            f"{traj.time[k]:.0f} s",
            (top[:, 0].mean(), top[:, 1].max()),
            xytext=(0, 6),
            textcoords="offset points",
            ha="center",
            va="bottom",
            fontsize=8,
            color="0.15",
            zorder=6,
            bbox=dict(boxstyle="round,pad=0.1", fc="white", ec="none", alpha=0.7),
        )
    ax.scatter(*traj.goal, s=160, marker="*", color="gold", edgecolor="k", zorder=4, label="goal of $P_{GC}$")
    ax.set_title(titled("Elastic behaviour of the formation structure (paper Fig. 8)", geometry))
    fig.legend(*ax.get_legend_handles_labels(), loc="outside lower center", ncol=6, fontsize=8)
    return fig


def time_axes(fig: Figure, rows: int = 1) -> list[Axes]:
    axes = fig.subplots(rows, 1, sharex=True, squeeze=False)[:, 0]
    for ax in axes:
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time (s)")
    return list(axes)


def plot_per_uav(ax: Axes, t: np.ndarray, values: np.ndarray, mask: np.ndarray, labels: bool = True) -> None:
    v = masked(values, mask)
    for i in range(v.shape[1]):
        ax.plot(t, v[:, i], color=uav_colour(i), lw=1.1, label=uav_label(i) if labels else None)


def fig9_speed_heading(traj: Trajectory, geometry: FigureGeometry) -> Figure:
    v_min, v_max = geometry.v_min, geometry.v_max
    fig = new_figure((10.0, 7.0))
    ax_v, ax_h = time_axes(fig, 2)
    mask = flying_mask(traj)
    plot_per_uav(ax_v, traj.time, traj.speed, mask)
    for v, name in ((v_max, "$V_{max}$"), (v_min, "$V_{min}$")):
        ax_v.axhline(v, color="k", ls="--", lw=1.0)
        ax_v.annotate(
            f"{name} = {v:g} m/s",
            (traj.time[-1], v),
            xytext=(-4, 3),
            textcoords="offset points",
            ha="right",
            va="bottom",
            fontsize=8,
        )
    pad = 0.1 * (v_max - v_min)
    ax_v.set_ylim(v_min - pad, v_max + 2 * pad)
    ax_v.set_ylabel("speed (m/s)")
    ax_v.set_title(titled("Speed and heading angle histories of UAVs (paper Fig. 9)", geometry))
    ax_v.legend(loc="lower left", bbox_to_anchor=(0.0, 0.1), fontsize=8, ncol=5)
    plot_per_uav(ax_h, traj.time, wrapped_degrees(traj.heading), mask, labels=False)
    ax_h.set_ylim(-180, 180)
    ax_h.set_yticks(np.arange(-180, 181, 45))
    ax_h.set_ylabel("heading (deg)")
    return fig


def fig10_ewf(traj: Trajectory, geometry: FigureGeometry) -> Figure:
    fig = new_figure((10.0, 4.5))
    (ax,) = time_axes(fig)
    plot_per_uav(ax, traj.time, traj.ewf, flying_mask(traj))
    ax.set_ylim(-0.05, 1.05)
    ax.set_ylabel("$E_{uav}$")
    ax.set_title(titled("Elastic weighting factor histories of UAVs (paper Fig. 10)", geometry))
    ax.legend(loc="lower right", fontsize=8, ncol=5)
    return fig


def fig11_formation_error(traj: Trajectory, geometry: FigureGeometry) -> Figure:
    fig = new_figure((10.0, 7.0))
    ax_log, ax_lin = time_axes(fig, 2)
    mask = flying_mask(traj)
    err = traj.formation_error
    plot_per_uav(ax_log, traj.time, np.maximum(err, LOG_FLOOR), mask)
    ax_log.set_yscale("log")
    ax_log.set_ylim(LOG_FLOOR * 0.7, None)
    ax_log.axhline(CONVERGENCE_TOLERANCE, color="k", ls="--", lw=1.0)
    ax_log.annotate(
        f"{CONVERGENCE_TOLERANCE:g} m",
        (traj.time[-1], CONVERGENCE_TOLERANCE),
        xytext=(-4, 3),
        textcoords="offset points",
        ha="right",
        va="bottom",
        fontsize=8,
    )
    ax_log.set_ylabel(f"distance (m), clipped at {LOG_FLOOR:g}")
    ax_log.set_title(titled("Distance from each UAV to its formation position (paper Fig. 11)", geometry))
    ax_log.legend(loc="lower center", fontsize=8, ncol=5)
    plot_per_uav(ax_lin, traj.time, err, mask, labels=False)
    ax_lin.set_ylim(0, None)
    ax_lin.set_ylabel("distance (m)")
    return fig


def paper_figures(
    traj: Trajectory,
    out_dir: Path,
    scenario: Scenario | None = None,
    *,
    d_safe_obstacle: float | None = None,
    d_sense_obstacle: float | None = None,
    v_min: float | None = None,
    v_max: float | None = None,
    snapshots: int = 12,
    edges: Sequence[tuple[int, int]] | None = None,
) -> list[Path]:
    """Write the five PNGs of Figs. 7-11 into ``out_dir`` and return their paths in figure order.

    ``scenario`` is the one flown (``env.scenario``): its obstacle surface ranges (added to each
    obstacle's radius: the paper's 30 m and 80 m give 50 m and 100 m from the centre of a 20 m
    obstacle), speed limits and formation shape are drawn; the keywords override single values
    (see :func:`figure_geometry`). ``edges`` are the slot pairs joined in Fig. 8.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    geometry = figure_geometry(
        traj,
        scenario,
        d_safe_obstacle=d_safe_obstacle,
        d_sense_obstacle=d_sense_obstacle,
        v_min=v_min,
        v_max=v_max,
        edges=edges,
    )
    figs = (
        fig7_trajectories(traj, geometry),
        fig8_elastic_structure(traj, geometry, snapshots),
        fig9_speed_heading(traj, geometry),
        fig10_ewf(traj, geometry),
        fig11_formation_error(traj, geometry),
    )
    paths = []
    for fig, name in zip(figs, FIG_NAMES):
        path = out_dir / name
        fig.savefig(path, dpi=DPI)
        paths.append(path)
    return paths
