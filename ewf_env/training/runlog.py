"""Reading what ``train.py`` leaves in a run folder (no Stable-Baselines3 needed).

``train.monitor.csv`` (VecMonitor: one row per finished UAV episode), ``eval*/evaluations.npz``
(EvalCallback) and ``config.json``; used by ``scripts/plot_runs.py`` and by
``plot_learning_curve`` (train.py's ``learning_curve.png``; matplotlib, no SB3).
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np

ROLLING_CAP = 1000  # one monitor row per UAV: ~1,000 rows are ~70 hard fields


def action_repeat(folder: Path) -> int:
    """The run's ``--action-repeat`` from its config.json (1 without one)."""
    try:
        return int(json.loads((Path(folder) / "config.json").read_text()).get("action_repeat", 1))
    except (OSError, ValueError):
        return 1


def segment_start(path: Path) -> int:
    """The timestep a resumed segment's log starts at (``train_from123.monitor.csv``: 123), else 0."""
    m = re.search(r"from(\d+)", Path(path).name)
    return int(m.group(1)) if m else 0


def monitor_episodes(path: Path) -> dict[str, np.ndarray] | None:
    """``steps`` (cumulative timesteps at each episode end, from the segment's start), ``returns``
    and ``successes`` (float 0/1, or None if the log has no ``is_success``); None if empty."""
    with open(path, encoding="utf-8") as fh:
        rows = list(csv.DictReader(line for line in fh if not line.startswith("#")))
    if not rows:
        return None
    return {
        "steps": segment_start(path) + np.cumsum([float(r["l"]) for r in rows]),
        "returns": np.array([float(r["r"]) for r in rows]),
        "successes": (
            np.array([r["is_success"] == "True" for r in rows], dtype=float) if "is_success" in rows[0] else None
        ),
    }


def rolling_window(n: int, cap: int = ROLLING_CAP) -> int:
    """A smoothing window for n episodes: a tenth of them, at most ``cap``, at least 1."""
    return max(1, min(cap, n // 10))


def rolling_mean(x: np.ndarray, w: int) -> np.ndarray:
    return np.convolve(x, np.ones(w) / w, mode="valid")


def plot_learning_curve(out: Path) -> Path | None:
    """DIR/learning_curve.png: validation return and success (evaluations.npz) and the rolling mean
    of the training episodes' per-UAV return (train.monitor.csv), against agent-steps."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    evals = sorted(out.glob("eval*/evaluations.npz"), key=lambda p: segment_start(p.parent))
    monitors = sorted(out.glob("*.monitor.csv"), key=segment_start)
    if not evals and not monitors:
        return None
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for path in evals:
        data = np.load(path)
        t, r = data["timesteps"], data["results"]
        ax1.plot(t, r.mean(axis=1), "o-", label=f"validation return, mean +- std ({path.parent.name})")
        ax1.fill_between(t, r.mean(axis=1) - r.std(axis=1), r.mean(axis=1) + r.std(axis=1), alpha=0.2)
        if "successes" in data.files and len(data["successes"]):
            ax2.plot(
                t[-len(data["successes"]) :],
                100 * np.asarray(data["successes"], dtype=float).mean(axis=1),
                "o-",
                label=f"validation success % ({path.parent.name})",
            )
    for path in monitors:
        episodes = monitor_episodes(path)
        if episodes is None:
            continue
        steps, ret, ok = episodes["steps"], episodes["returns"], episodes["successes"]
        w = rolling_window(len(ret))
        ax1.plot(steps[w - 1 :], rolling_mean(ret, w), alpha=0.7, label=f"training return ({path.name}, rolling {w})")
        if ok is not None:
            ax2.plot(steps[w - 1 :], 100 * rolling_mean(ok, w), alpha=0.7, label=f"training success % (rolling {w})")
    repeat = action_repeat(out)
    xlabel = "agent-steps" if repeat == 1 else f"agent-decisions (each held {repeat} x 0.02 s)"
    ax1.set_xlabel(xlabel)
    ax1.set_ylabel("episode return of one UAV")
    ax2.set_xlabel(xlabel)
    ax2.set_ylabel("success (goal, no contact) %")
    for ax in (ax1, ax2):
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    fig.suptitle(out.name)
    fig.tight_layout()
    path = out / "learning_curve.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
