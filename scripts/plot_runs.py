"""Overlay the learning curves of several train.py runs on one figure.

    python scripts/plot_runs.py runs/ppo_hard_mix_a runs/ppo_hard_mix_rep5 --out docs/images/runs.png

Left: rolling mean of the training episodes' per-UAV return; right: rolling training success (goal,
no contact) and the validation success of each evaluation (markers). The x axis is simulated
0.02 s UAV-steps (timesteps x the run's --action-repeat), so runs with and without held actions
compare at equal flight time. Reads each run's train.monitor.csv, eval/evaluations.npz and
config.json.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ewf_env.runlog import action_repeat, monitor_episodes, rolling_mean, rolling_window


def load_run(folder: Path) -> dict:
    repeat = action_repeat(folder)
    episodes = monitor_episodes(folder / "train.monitor.csv")
    if episodes is None:
        raise ValueError(f"{folder}/train.monitor.csv has no episodes")
    ok = episodes["successes"]
    out = {"name": folder.name, "repeat": repeat, "steps": episodes["steps"] * repeat,
           "return": episodes["returns"], "success": np.zeros(len(episodes["returns"])) if ok is None else ok}
    evals = folder / "eval" / "evaluations.npz"
    if evals.exists():
        data = np.load(evals)
        if "successes" in data.files and len(data["successes"]):
            out["eval_steps"] = data["timesteps"][-len(data["successes"]):] * repeat
            out["eval_success"] = 100 * np.asarray(data["successes"], dtype=float).mean(axis=1)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="train.py output folders")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--window", type=int, default=1000, help="rolling window in per-UAV episodes")
    args = parser.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2))
    for folder in args.runs:
        run = load_run(folder)
        w = rolling_window(len(run["return"]), args.window)
        label = run["name"] + (f" (repeat {run['repeat']})" if run["repeat"] > 1 else "")
        line, = ax1.plot(run["steps"][w - 1:], rolling_mean(run["return"], w), label=label)
        ax2.plot(run["steps"][w - 1:], 100 * rolling_mean(run["success"], w), color=line.get_color(), label=label)
        if "eval_success" in run:
            ax2.plot(run["eval_steps"], run["eval_success"], "o", color=line.get_color(), alpha=0.6)
    ax1.set_ylabel(f"training return of one UAV (rolling {args.window} episodes)")
    ax2.set_ylabel("success % (goal, no contact)")
    ax2.set_title("lines: training (rolling), dots: validation", fontsize=9)
    for ax in (ax1, ax2):
        ax.set_xlabel("simulated 0.02 s UAV-steps")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    plt.close(fig)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
