"""Reading what ``train.py`` leaves in a run folder (no Stable-Baselines3 needed).

``train.monitor.csv`` (VecMonitor: one row per finished UAV episode), ``eval*/evaluations.npz``
(EvalCallback) and ``config.json``; used by ``train.py``'s learning curve and
``scripts/plot_runs.py``.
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
    return {"steps": segment_start(path) + np.cumsum([float(r["l"]) for r in rows]),
            "returns": np.array([float(r["r"]) for r in rows]),
            "successes": (np.array([r["is_success"] == "True" for r in rows], dtype=float)
                          if "is_success" in rows[0] else None)}


def rolling_window(n: int, cap: int = ROLLING_CAP) -> int:
    """A smoothing window for n episodes: a tenth of them, at most ``cap``, at least 1."""
    return max(1, min(cap, n // 10))


def rolling_mean(x: np.ndarray, w: int) -> np.ndarray:
    return np.convolve(x, np.ones(w) / w, mode="valid")
