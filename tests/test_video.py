"""Frames and videos: the time label and scale bar on rgb_array frames, save_video, FrameRecorder,
the paper CLI's --video, and render_mode="human" without a display."""

from __future__ import annotations

import json
import sys
import warnings

import matplotlib
import numpy as np
import pytest
from PIL import Image

from ewf_env import parallel_env
from ewf_env.analysis.paper import main
from ewf_env.core import render, video
from ewf_env.core.render import LABEL_MARGIN, draw_labels, scale_bar_length
from ewf_env.core.video import FrameRecorder, save_video


def small_frames(n: int = 6, h: int = 24, w: int = 32) -> list[np.ndarray]:
    """``n`` distinct frames: grey level 30 k with a red block moving right."""
    frames = []
    for k in range(n):
        f = np.full((h, w, 3), 30 * k, np.uint8)
        f[4:10, 2 + 4 * k : 6 + 4 * k] = (255, 0, 0)
        frames.append(f)
    return frames


def zeros(env) -> dict:
    return {a: np.zeros(2, np.float32) for a in env.agents}


# -- save_video ---------------------------------------------------------------------------------


def test_save_video_writes_a_readable_gif_with_every_frame(tmp_path):
    frames = small_frames()
    path = save_video(frames, tmp_path / "sub" / "clip.gif", fps=10)
    assert path == tmp_path / "sub" / "clip.gif"
    with Image.open(path) as im:
        assert im.format == "GIF" and im.n_frames == len(frames) and im.size == (32, 24)
        assert im.info["duration"] == 100
        for k in range(len(frames)):
            im.seek(k)
            rgb = np.asarray(im.convert("RGB"))
            assert np.abs(rgb.astype(int) - frames[k]).max() <= 8  # palette rounding only


def test_save_video_mp4(tmp_path):
    encoder = video.mp4_encoder()
    if encoder is None:
        pytest.skip("no MP4 encoder here: neither imageio-ffmpeg nor an ffmpeg binary on PATH")
    frames = small_frames(5, 23, 31)  # odd sizes are padded to even
    path = save_video(frames, tmp_path / "clip.mp4", fps=10)
    assert path.suffix == ".mp4" and path.stat().st_size > 0
    if encoder == "imageio-ffmpeg":
        import imageio_ffmpeg

        assert imageio_ffmpeg.count_frames_and_secs(str(path))[0] == len(frames)


def test_mp4_without_an_encoder_writes_a_gif_and_says_what_to_install(tmp_path, monkeypatch):
    monkeypatch.setattr(video, "mp4_encoder", lambda: None)
    with pytest.warns(UserWarning, match="imageio-ffmpeg"):
        path = save_video(small_frames(3), tmp_path / "clip.mp4")
    assert path == tmp_path / "clip.gif" and not (tmp_path / "clip.mp4").exists()
    with Image.open(path) as im:
        assert im.n_frames == 3


@pytest.mark.parametrize(
    "frames, name, match",
    [
        ([], "a.gif", "at least one frame"),
        ([np.zeros((4, 4, 3), np.uint8), np.zeros((4, 5, 3), np.uint8)], "a.gif", "frame 1 has shape"),
        ([np.zeros((4, 4), np.uint8)], "a.gif", r"\(H, W, 3\) uint8"),
        ([np.zeros((4, 4, 3), np.float32)], "a.gif", r"\(H, W, 3\) uint8"),
        ([np.zeros((4, 4, 3), np.uint8)], "a.avi", "must end in"),
    ],
)
def test_save_video_rejects_bad_input(tmp_path, frames, name, match):
    with pytest.raises(ValueError, match=match):
        save_video(frames, tmp_path / name)


# -- the overlay --------------------------------------------------------------------------------


def test_scale_bar_length_is_a_round_number():
    assert scale_bar_length(250.0) == 50.0
    assert scale_bar_length(400.0) == 100.0
    assert scale_bar_length(1000.0) == 200.0
    assert scale_bar_length(3.0) == 0.5
    with pytest.raises(ValueError):
        scale_bar_length(0.0)


def test_draw_labels_draws_the_time_top_left_and_the_bar_bottom_left():
    h, w, mpp = 360, 640, 0.625  # 400 m wide: a 100 m bar of 160 px
    blank = np.full((h, w, 3), 255, np.uint8)
    a = draw_labels(blank.copy(), 12.34, mpp)
    b = draw_labels(blank.copy(), 56.78, mpp)
    dark = a.min(axis=2) < 128
    assert dark[: h // 6, : w // 4].sum() > 30  # the time label
    assert dark[-h // 6 :, : w // 3].sum() > 160  # the bar and its label
    assert not dark[h // 6 : -h // 6].any() and not dark[:, w // 2 :].any()  # nothing elsewhere
    changed = np.any(a != b, axis=2)  # only the time differs
    assert changed[: h // 6, : w // 4].any() and not changed[h // 6 :].any()
    # the bar: one dark row of 100 m / 0.625 m/px + 1 pixels, from the margin on
    row = dark[h - LABEL_MARGIN - 2]
    cols = np.nonzero(row)[0]
    assert cols.min() == LABEL_MARGIN - 1 and cols.max() - cols.min() + 1 in (161, 162, 163)


def test_rendered_frames_carry_the_labels(monkeypatch):
    env = parallel_env("paper", render_mode="rgb_array", max_cycles=5)
    env.reset(seed=0)
    for _ in range(3):
        env.step(zeros(env))
    labelled = env.render()
    monkeypatch.setattr(render, "draw_labels", lambda img, t, mpp: img)
    bare = env.render()
    env.close()
    h, w = labelled.shape[:2]
    changed = np.any(labelled != bare, axis=2)
    assert changed[: h // 6, : w // 4].any() and changed[-h // 6 :, : w // 3].any()
    assert not changed[h // 6 : -h // 6].any() and not changed[:, w // 2 :].any()


# -- recording ----------------------------------------------------------------------------------


def test_frame_recorder_keeps_reset_every_k_steps_and_the_last():
    env = parallel_env("paper", render_mode="rgb_array", max_cycles=25)
    rec = FrameRecorder(env, every=10)
    act = rec.policy(lambda obs: {a: np.zeros(2, np.float32) for a in obs})
    env.reset(seed=0)
    while env.agents:
        env.step(act({a: None for a in env.agents}))
        rec.on_step(env)
    env.close()
    assert rec.steps == [0, 10, 20, 25] and len(rec.frames) == 4
    assert all(f.shape == rec.frames[0].shape and f.dtype == np.uint8 for f in rec.frames)
    with pytest.raises(ValueError, match="rgb_array"):
        FrameRecorder(parallel_env("paper"), every=10)
    with pytest.raises(ValueError, match="every"):
        FrameRecorder(parallel_env("paper", render_mode="rgb_array"), every=0)


def test_paper_video_flag_records_without_changing_the_flight(tmp_path):
    common = ["--no-figures", "--set", "max_cycles=40"]
    assert main(["--out", str(tmp_path / "plain"), *common]) == 0
    clip = tmp_path / "video" / "episode.gif"
    assert main(["--out", str(tmp_path / "video"), *common, "--video", str(clip), "--video-every", "10"]) == 0

    def flight(name: str) -> dict:
        data = json.loads((tmp_path / name / "paper.json").read_text())
        return {k: v for k, v in data.items() if "wall" not in k}

    assert flight("plain") == flight("video")
    with Image.open(clip) as im:
        assert im.n_frames == 5  # steps 0, 10, 20, 30, 40
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path / "bad"), *common, "--video", str(tmp_path / "x.avi")])
    with pytest.raises(SystemExit):
        main(["--out", str(tmp_path / "bad"), *common, "--video", str(clip), "--video-every", "0"])


# -- human mode ---------------------------------------------------------------------------------


def test_human_mode_with_a_non_interactive_backend_warns_once(monkeypatch):
    monkeypatch.setattr(render, "_warned_no_display", False)
    monkeypatch.setattr(matplotlib, "get_backend", lambda: "agg")
    env = parallel_env("paper", render_mode="human", max_cycles=3)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match=r"non-interactive 'agg'.*rgb_array"):
        env.step(zeros(env))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.step(zeros(env))  # once only
    env.close()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="DISPLAY / WAYLAND_DISPLAY are Linux's")
def test_human_mode_without_a_display_warns(monkeypatch):
    monkeypatch.setattr(render, "_warned_no_display", False)
    monkeypatch.setattr(matplotlib, "get_backend", lambda: "TkAgg")
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.warns(UserWarning, match="neither DISPLAY nor WAYLAND_DISPLAY"):
        assert render.show_frame(np.zeros((4, 4, 3), np.uint8)) is None
