"""Print a run's training diagnostics (DIR/log/progress.csv) as a compact table, every k-th update.

python scripts/progress.py runs/abl_body_safety_threat_s0 [--every 5]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ewf_env.training.diagnostics import progress_files, read_progress

COLUMNS = [
    ("time/total_timesteps", "steps", "{:.0f}"),
    ("rollout/ep_rew_mean", "return", "{:.1f}"),
    ("success/episode", "succ", "{:.2f}"),
    ("success/uav", "uav", "{:.2f}"),
    ("train/explained_variance", "ev", "{:.2f}"),
    ("train/value_loss", "vloss", "{:.3f}"),
    ("train/approx_kl", "kl", "{:.4f}"),
    ("train/clip_fraction", "clip", "{:.3f}"),
    ("train/std", "std", "{:.3f}"),
    ("residual/abs_mean", "|a|", "{:.3f}"),
    ("terms/formation", "form", "{:.1f}"),
    ("terms/closest_approach", "cpa", "{:.1f}"),
    ("terms/collision", "coll", "{:.1f}"),
    ("eval/success_rate", "val", "{:.2f}"),
]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("run", type=Path)
    parser.add_argument("--every", type=int, default=5)
    args = parser.parse_args(argv)
    for path in progress_files(args.run):
        data = read_progress(path)
        n = len(next(iter(data.values()), []))
        print(path)
        print(" ".join(f"{short:>8}" for _, short, _ in COLUMNS))
        for i in list(range(0, n, args.every)) + ([n - 1] if n and (n - 1) % args.every else []):
            cells = []
            for key, _, fmt in COLUMNS:
                v = data.get(key, np.full(n, np.nan))[i]
                cells.append(f"{fmt.format(v):>8}" if np.isfinite(v) else f"{'-':>8}")
            print(" ".join(cells))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
