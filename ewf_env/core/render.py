"""Top-down frames: pybullet's TinyRenderer draws the bodies, numpy draws the overlays.

Overlays: obstacle safety (red) and sensing (orange) circles, each UAV's safety and sensing
circles, its formation position (cross), its rays to their hit points, and the UAV itself; then
(Pillow's ImageDraw, always there through matplotlib) the simulated time in the top-left corner and
a labelled scale bar in the bottom-left corner, since the view zooms with the formation.
"""

from __future__ import annotations

import os
import sys
import warnings

import numpy as np

from .state import FieldView

FRAME_SIZE = (640, 360)  # width, height in pixels
UAV_COLOURS = np.array(
    [
        [31, 119, 180],
        [255, 127, 14],
        [44, 160, 44],
        [214, 39, 40],
        [148, 103, 189],
        [140, 86, 75],
        [227, 119, 194],
        [127, 127, 127],
        [188, 189, 34],
        [23, 190, 207],
    ],
    dtype=np.uint8,
)
LABEL_MARGIN = 8  # px from the frame edge to the time label and the scale bar
SCALE_BAR_FRACTION = 0.25  # the bar is the longest 1, 2 or 5 x 10^k m that fits in this share of the width
NON_INTERACTIVE_BACKENDS = ("agg", "pdf", "svg", "ps", "cairo", "template", "pgf")
_warned_no_display = False  # render_mode="human" warns once per process when nothing can be shown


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


def scale_bar_length(width_m: float, fraction: float = SCALE_BAR_FRACTION) -> float:
    """The longest 1, 2 or 5 x 10^k metres that is at most ``fraction`` of ``width_m``."""
    target = fraction * width_m
    if not np.isfinite(target) or target <= 0:
        raise ValueError(f"width_m must be a finite number > 0, got {width_m!r}")
    decade = 10.0 ** np.floor(np.log10(target))
    return float(max(m * decade for m in (1.0, 2.0, 5.0, 10.0) if m * decade <= target * (1 + 1e-9)))


def _font(size_px: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size_px)
    except TypeError:  # Pillow < 10.1: the fixed bitmap font
        return ImageFont.load_default()


def draw_labels(img: np.ndarray, time_s: float, metres_per_px: float) -> np.ndarray:
    """Draw ``t = 12.34 s`` in the top-left corner and a labelled scale bar in the bottom-left
    corner of the (H, W, 3) uint8 ``img`` in place (each on a translucent white box); returns ``img``."""
    from PIL import Image, ImageDraw

    h, w = img.shape[:2]
    font = _font(max(10, round(h / 26)))
    pil = Image.fromarray(img)
    draw = ImageDraw.Draw(pil, "RGBA")
    m = LABEL_MARGIN
    box = (255, 255, 255, 190)
    ink = (0, 0, 0, 255)
    text = f"t = {time_s:.2f} s"
    x0, y0, x1, y1 = draw.textbbox((m, m), text, font=font)
    draw.rectangle((x0 - 3, y0 - 3, x1 + 3, y1 + 3), fill=box)
    draw.text((m, m), text, fill=ink, font=font)
    length_m = scale_bar_length(w * metres_per_px)
    length_px = round(length_m / metres_per_px)
    label = f"{length_m:g} m"
    _, ly0, lx1, ly1 = draw.textbbox((0, 0), label, font=font)
    bar_y = h - m - 2
    text_y = bar_y - 6 - ly1
    draw.rectangle((m - 3, text_y + ly0 - 3, m + max(length_px, lx1) + 3, h - m + 2), fill=box)
    draw.text((m + (length_px - lx1) // 2, text_y), label, fill=ink, font=font)
    draw.rectangle((m, bar_y - 1, m + length_px, bar_y + 1), fill=ink)
    for x in (m, m + length_px):
        draw.rectangle((x - 1, bar_y - 5, x + 1, bar_y + 1), fill=ink)
    img[...] = np.asarray(pil)
    return img


def render_frame(core, e: int = 0, size: tuple[int, int] = FRAME_SIZE) -> np.ndarray:
    """Field ``e`` of a ``core.batch.FieldBatch`` as an (H, W, 3) uint8 frame centred on the live
    UAVs, at least 2.5 obstacle sensing ranges wide and wide enough that every live UAV's sensing
    circle is in view, with the time and a scale bar (the single env's and the vector envs' frames)."""
    view = FieldView(core, e)
    sc = view.scenario
    alive = view.alive
    live = view.position[alive] if alive.any() else view.position
    centre = live.mean(axis=0)
    width = max(
        2.5 * (sc.d_sense_obstacle + float(sc.obstacles[:, 2].max(initial=0.0))),
        4.0 * float(np.ptp(view.position[:, 0])) + 4 * sc.d_sense_uav,
        2.2 * (float(np.abs(live[:, 1] - centre[1]).max()) + sc.d_sense_uav) * size[0] / size[1],
    )
    extent = (width, width * size[1] / size[0])
    img = core.world.camera_image(centre, extent, size, field=None if core.E == 1 else e)
    cv = _Canvas(img, centre, extent)
    for x, y, r in sc.obstacles:
        c = np.array([x, y])
        cv.circle(c, r + sc.d_safe_obstacle, (220, 40, 40))
        cv.circle(c, r + sc.d_sense_obstacle, (255, 170, 60))
    form = view.position + view.perception.to_formation
    for i in np.nonzero(alive)[0]:
        colour = UAV_COLOURS[i % len(UAV_COLOURS)]
        p = view.position[i]
        hits = view.ray_hits[i] >= 0
        for r in np.nonzero(hits)[0]:
            ang = view.ray_angles[r]
            end = p + view.ray_distances[i, r] * np.array([np.cos(ang), np.sin(ang)])
            cv.segment(p, end, (150, 150, 230))
        cv.circle(p, sc.d_safe_uav, (230, 90, 90))
        cv.circle(p, sc.d_sense_uav, (120, 200, 120))
        f = form[i]
        arm = 0.5 * sc.d_safe_uav
        cv.segment(f - [arm, arm], f + [arm, arm], colour)
        cv.segment(f - [arm, -arm], f + [arm, -arm], colour)
        cv.dots(p, colour, radius_px=3)
    cv.dots(sc.goal, (0, 0, 0), radius_px=4)
    return draw_labels(cv.img, view.t * sc.dt, 1.0 / cv.sx)


def no_display_reason() -> str | None:
    """Why a matplotlib window cannot be shown here (None if it can, as far as can be told)."""
    import matplotlib

    backend = matplotlib.get_backend()
    if backend.lower() in NON_INTERACTIVE_BACKENDS:
        return f"matplotlib's backend is the non-interactive {backend!r}"
    if sys.platform.startswith("linux") and not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")):
        return "neither DISPLAY nor WAYLAND_DISPLAY is set"
    return None


def show_frame(frame: np.ndarray, figure=None):
    """Show a frame in a matplotlib window (human mode). Where no window can be shown, warn once
    (per process) and do nothing."""
    global _warned_no_display
    reason = no_display_reason()
    if reason is not None:
        if not _warned_no_display:
            _warned_no_display = True
            warnings.warn(
                f'render_mode="human" shows nothing here: {reason}. Use render_mode="rgb_array" '
                "and save the frames, e.g. with ewf_env.core.video.save_video(frames, path).",
                UserWarning,
                stacklevel=2,
            )
        return figure
    import matplotlib.pyplot as plt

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
