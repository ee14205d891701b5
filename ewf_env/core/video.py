"""Save an episode's ``render_mode="rgb_array"`` frames as an MP4 (or a GIF where no encoder is found).

    from ewf_env import parallel_env
    from ewf_env.core.video import save_video

    env = parallel_env("paper", render_mode="rgb_array")
    env.reset(seed=0)
    frames = [env.render()]
    while env.agents:
        env.step({a: np.zeros(2, np.float32) for a in env.agents})
        if env.field.t % 20 == 0:
            frames.append(env.render())
    save_video(frames, "paper.mp4", fps=10)

or, with :func:`ewf_env.analysis.rollout.run_episode`, a :class:`FrameRecorder`
(``python -m ewf_env.paper --video paper.mp4`` does this).

Encoders, in order: ``imageio-ffmpeg`` if it is installed (it ships an ffmpeg binary:
``pip install imageio-ffmpeg``), matplotlib's ``FFMpegWriter`` if an ``ffmpeg`` binary is on PATH,
else a GIF through Pillow (always there: matplotlib depends on it). A ``.gif`` path is always written
with Pillow. Asking for ``.mp4`` where no encoder exists writes ``.gif`` beside it and warns.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .formation_env import EWFFormationEnv

VIDEO_SUFFIXES = (".mp4", ".gif")
INSTALL_HINT = "pip install imageio-ffmpeg (or put an ffmpeg binary on PATH)"


def _imageio_ffmpeg_exe() -> str | None:
    try:
        import imageio_ffmpeg
    except ImportError:
        return None
    try:
        return imageio_ffmpeg.get_ffmpeg_exe()
    except RuntimeError:  # installed without its binary and none found elsewhere
        return None


def _matplotlib_ffmpeg() -> bool:
    from matplotlib.animation import FFMpegWriter

    return bool(FFMpegWriter.isAvailable())


def mp4_encoder() -> str | None:
    """``"imageio-ffmpeg"``, ``"matplotlib-ffmpeg"`` or None: what :func:`save_video` would use for .mp4."""
    if _imageio_ffmpeg_exe() is not None:
        return "imageio-ffmpeg"
    if _matplotlib_ffmpeg():
        return "matplotlib-ffmpeg"
    return None


def _check_frames(frames: Iterable[np.ndarray]) -> list[np.ndarray]:
    out = [np.asarray(f) for f in frames]
    if not out:
        raise ValueError("save_video needs at least one frame")
    shape = out[0].shape
    for k, f in enumerate(out):
        if f.dtype != np.uint8 or f.ndim != 3 or f.shape[2] != 3:
            raise ValueError(f"frame {k} must be an (H, W, 3) uint8 array, got {f.dtype} {f.shape}")
        if f.shape != shape:
            raise ValueError(f"frame {k} has shape {f.shape}, frame 0 has {shape}: all frames must match")
    return out


def _even(frame: np.ndarray) -> np.ndarray:
    """Pad to even height and width (H.264 in yuv420p needs them) by repeating the last row/column."""
    h, w = frame.shape[:2]
    return np.ascontiguousarray(np.pad(frame, ((0, h % 2), (0, w % 2), (0, 0)), mode="edge"))


def _write_imageio_ffmpeg(frames: list[np.ndarray], path: Path, fps: float) -> None:
    import imageio_ffmpeg

    first = _even(frames[0])
    writer = imageio_ffmpeg.write_frames(
        str(path), (first.shape[1], first.shape[0]), fps=fps, codec="libx264", pix_fmt_out="yuv420p", macro_block_size=2
    )
    writer.send(None)  # seed the generator
    try:
        for f in frames:
            writer.send(_even(f))
    finally:
        writer.close()


def _write_matplotlib_ffmpeg(frames: list[np.ndarray], path: Path, fps: float) -> None:
    from matplotlib.animation import FFMpegWriter
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    first = _even(frames[0])
    h, w = first.shape[:2]
    fig = Figure(figsize=(w, h), dpi=1)  # one inch a pixel: the canvas is exactly the frame
    FigureCanvasAgg(fig)
    image = fig.figimage(first, origin="upper")
    writer = FFMpegWriter(fps=fps, codec="libx264", extra_args=["-pix_fmt", "yuv420p"])
    with writer.saving(fig, str(path), dpi=1):
        for f in frames:
            image.set_data(_even(f))
            writer.grab_frame()


def _write_gif(frames: list[np.ndarray], path: Path, fps: float) -> None:
    from PIL import Image

    images = [Image.fromarray(f) for f in frames]
    # GIF delays are in hundredths of a second; Pillow takes milliseconds
    duration = max(20, round(100.0 / fps) * 10)
    images[0].save(path, format="GIF", save_all=True, append_images=images[1:], duration=duration, loop=0)


def save_video(frames: Iterable[np.ndarray], path: str | Path, fps: float = 10.0) -> Path:
    """Write (H, W, 3) uint8 ``frames`` to ``path`` (``.mp4`` or ``.gif``) at ``fps`` frames a second.

    Returns the path written: ``path`` itself, or ``path`` with ``.gif`` (and a warning naming what
    to install) when an ``.mp4`` was asked for and no encoder is available.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_SUFFIXES:
        raise ValueError(f"video path must end in one of {VIDEO_SUFFIXES}, got {str(path)!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a finite number > 0, got {fps!r}")
    frames = _check_frames(frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".mp4":
        encoder = mp4_encoder()
        if encoder == "imageio-ffmpeg":
            _write_imageio_ffmpeg(frames, path, fps)
            return path
        if encoder == "matplotlib-ffmpeg":
            _write_matplotlib_ffmpeg(frames, path, fps)
            return path
        gif = path.with_suffix(".gif")
        warnings.warn(
            f"no MP4 encoder found (imageio-ffmpeg is not installed and there is no ffmpeg on "
            f"PATH): writing {gif} instead; for MP4: {INSTALL_HINT}",
            UserWarning,
            stacklevel=2,
        )
        path = gif
    _write_gif(frames, path, fps)
    return path


class FrameRecorder:
    """Keep ``env.render()`` (``render_mode="rgb_array"``) at reset, every ``every`` steps and at the
    last step. Rendering only reads the env's state, so the flight is the same with or without it.

        rec = FrameRecorder(env, every=20)
        traj = run_episode(env, rec.policy(expert.act), seed=0, on_step=rec.on_step)
        save_video(rec.frames, "episode.mp4", fps=10)
    """

    def __init__(self, env: EWFFormationEnv, every: int = 20) -> None:
        if env.render_mode != "rgb_array":
            raise ValueError(f'FrameRecorder needs an env with render_mode="rgb_array", got {env.render_mode!r}')
        if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
            raise ValueError(f"every must be an int >= 1, got {every!r}")
        self.env = env
        self.every = int(every)
        self.frames: list[np.ndarray] = []
        self.steps: list[int] = []  # env.field.t of each frame

    def record(self) -> None:
        if self.steps and self.steps[-1] == self.env.field.t:
            return
        self.frames.append(self.env.render())
        self.steps.append(self.env.field.t)

    def policy(self, act: Callable[[dict], dict]) -> Callable[[dict], dict]:
        """``act`` that first records the frame at reset (the first call after ``reset``)."""

        def wrapped(obs: dict) -> dict:
            if self.env.field.t == 0:
                self.record()
            return act(obs)

        return wrapped

    def on_step(self, env: EWFFormationEnv) -> None:
        """For ``run_episode(..., on_step=...)``: record every ``every`` steps and at the end."""
        if env.field.t % self.every == 0 or not env.agents:
            self.record()
