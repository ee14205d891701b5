"""Top-down frames: pybullet's TinyRenderer draws the bodies, numpy draws the overlays.

Overlays: obstacle safety (red) and sensing (orange) circles, each UAV's safety and sensing
circles, its formation position (cross), its rays to their hit points, and the UAV itself.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .formation_env import EWFFormationEnv

FRAME_SIZE = (640, 360)  # width, height in pixels
UAV_COLOURS = np.array([[31, 119, 180], [255, 127, 14], [44, 160, 44], [214, 39, 40], [148, 103, 189],
                        [140, 86, 75], [227, 119, 194], [127, 127, 127], [188, 189, 34], [23, 190, 207]],
                       dtype=np.uint8)


class _Canvas:
    def __init__(self, img: np.ndarray, center: np.ndarray, extent: tuple[float, float]) -> None:
        self.img = img
        self.h, self.w = img.shape[:2]
        self.x0 = center[0] - extent[0] / 2.0
        self.y0 = center[1] - extent[1] / 2.0
        self.sx = self.w / extent[0]
        self.sy = self.h / extent[1]

    def to_px(self, xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        xy = np.atleast_2d(xy)
        col = (xy[:, 0] - self.x0) * self.sx
        row = self.h - (xy[:, 1] - self.y0) * self.sy
        return col, row

    def dots(self, xy: np.ndarray, colour, radius_px: int = 0) -> None:
        col, row = self.to_px(xy)
        for dc in range(-radius_px, radius_px + 1):
            for dr in range(-radius_px, radius_px + 1):
                if dc * dc + dr * dr > radius_px * radius_px + radius_px:
                    continue
                c = np.round(col + dc).astype(int)
                r = np.round(row + dr).astype(int)
                ok = (c >= 0) & (c < self.w) & (r >= 0) & (r < self.h)
                self.img[r[ok], c[ok]] = colour

    def segment(self, a: np.ndarray, b: np.ndarray, colour) -> None:
        length_px = np.hypot((b[0] - a[0]) * self.sx, (b[1] - a[1]) * self.sy)
        t = np.linspace(0.0, 1.0, max(2, int(length_px) + 1))[:, None]
        self.dots(a[None, :] * (1 - t) + b[None, :] * t, colour)

    def circle(self, centre: np.ndarray, radius: float, colour) -> None:
        n = max(24, int(2 * np.pi * radius * self.sx))
        ang = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        self.dots(centre[None, :] + radius * np.stack([np.cos(ang), np.sin(ang)], axis=1), colour)


def render_frame(env: "EWFFormationEnv", size: tuple[int, int] = FRAME_SIZE) -> np.ndarray:
    """An (H, W, 3) uint8 frame centred on the live UAVs, 2.5 obstacle sensing ranges wide."""
    sc = env.scenario
    alive = env.alive
    centre = env.position[alive].mean(axis=0) if alive.any() else env.position.mean(axis=0)
    width = max(2.5 * (sc.d_sense_obstacle + float(sc.obstacles[:, 2].max(initial=0.0))),
                4.0 * float(np.ptp(env.position[:, 0])) + 4 * sc.d_sense_uav)
    extent = (width, width * size[1] / size[0])
    img = env.world.camera_image(centre, extent, size)
    cv = _Canvas(img, centre, extent)
    for x, y, r in sc.obstacles:
        c = np.array([x, y])
        cv.circle(c, r + sc.d_safe_obstacle, (220, 40, 40))
        cv.circle(c, r + sc.d_sense_obstacle, (255, 170, 60))
    form = env.position + env.perception.to_formation
    for i in np.nonzero(alive)[0]:
        colour = UAV_COLOURS[i % len(UAV_COLOURS)]
        p = env.position[i]
        hits = env.ray_hits[i] >= 0
        for r in np.nonzero(hits)[0]:
            ang = env.ray_angles[r]
            end = p + env.ray_distances[i, r] * np.array([np.cos(ang), np.sin(ang)])
            cv.segment(p, end, (150, 150, 230))
        cv.circle(p, sc.d_safe_uav, (230, 90, 90))
        cv.circle(p, sc.d_sense_uav, (120, 200, 120))
        f = form[i]
        arm = 0.5 * sc.d_safe_uav
        cv.segment(f - [arm, arm], f + [arm, arm], colour)
        cv.segment(f - [arm, -arm], f + [arm, -arm], colour)
        cv.dots(p, colour, radius_px=3)
    cv.dots(sc.goal, (0, 0, 0), radius_px=4)
    return cv.img


def show_frame(frame: np.ndarray, figure=None):
    """Show a frame in a matplotlib window (human mode); a no-op without an interactive backend."""
    import matplotlib
    import matplotlib.pyplot as plt

    if matplotlib.get_backend().lower() in ("agg", "pdf", "svg", "ps", "cairo", "template"):
        return figure
    if figure is None:
        figure = plt.figure("ewf-env")
        figure.add_subplot(1, 1, 1).axis("off")
    ax = figure.axes[0]
    if ax.images:
        ax.images[0].set_data(frame)
    else:
        ax.imshow(frame)
    plt.pause(0.001)
    return figure


def close_figure(figure) -> None:
    import matplotlib.pyplot as plt

    plt.close(figure)
