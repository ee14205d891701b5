"""Overlay the learning curves of several train.py runs on one figure.

    python scripts/plot_runs.py runs/ppo_hard_mix_a runs/ppo_hard_mix_rep5 --out docs/images/runs.png
    python scripts/plot_runs.py runs/final_s0 runs/final_s1 runs/final_s2 --mean-of "final, 3 seeds" --out curves.png

Left: rolling mean of the training episodes' per-UAV return; right: rolling training success
(``ewf_env.core.outcome``'s episode success) and the validation success of each evaluation (markers).
With ``--mean-of LABEL`` the runs are seeds of one configuration: one line, their mean, and a band
from the lowest to the highest seed, on the steps all of them reached. The x axis is simulated
0.02 s UAV-steps (timesteps x the run's --action-repeat), so runs with and without held actions
compare at equal flight time. Reads each run's train.monitor.csv, eval/evaluations.npz and
config.json.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ewf_env.training.runlog import action_repeat, monitor_episodes, rolling_mean, rolling_window


def load_run(folder: Path) -> dict:
    repeat = action_repeat(folder)
    episodes = monitor_episodes(folder / "train.monitor.csv")
    if episodes is None:
        raise ValueError(f"{folder}/train.monitor.csv has no episodes")
    ok = episodes["successes"]
    out = {
        "name": folder.name,
        "repeat": repeat,
        "steps": episodes["steps"] * repeat,
        "return": episodes["returns"],
        "success": np.zeros(len(episodes["returns"])) if ok is None else ok,
    }
    evals = folder / "eval" / "evaluations.npz"
    if evals.exists():
        data = np.load(evals)
        if "successes" in data.files and len(data["successes"]):
            out["eval_steps"] = data["timesteps"][-len(data["successes"]) :] * repeat
            out["eval_success"] = 100 * np.asarray(data["successes"], dtype=float).mean(axis=1)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", type=Path, help="train.py output folders")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--window", type=int, default=1000, help="rolling window in per-UAV episodes")
    parser.add_argument("--mean-of", default=None, help="the runs are seeds of one configuration: plot mean and range")
    args = parser.parse_args(argv)

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 4.2))
    if args.mean_of:
        runs = [load_run(f) for f in args.runs]
        end = min(r["steps"][-1] for r in runs)
        grid = np.linspace(0, end, 200)
        for ax, key, scale in ((ax1, "return", 1.0), (ax2, "success", 100.0)):
            curves = []
            for r in runs:
                w = rolling_window(len(r[key]), args.window)
                curves.append(np.interp(grid, r["steps"][w - 1 :], scale * rolling_mean(r[key], w)))
            c = np.array(curves)
            ax.plot(grid, c.mean(axis=0), label=f"{args.mean_of}: mean of {len(runs)}")
            ax.fill_between(grid, c.min(axis=0), c.max(axis=0), alpha=0.25, label="seed range")
        args.runs = []
    for folder in args.runs:
        run = load_run(folder)
        w = rolling_window(len(run["return"]), args.window)
        label = run["name"] + (f" (repeat {run['repeat']})" if run["repeat"] > 1 else "")
        (line,) = ax1.plot(run["steps"][w - 1 :], rolling_mean(run["return"], w), label=label)
        ax2.plot(run["steps"][w - 1 :], 100 * rolling_mean(run["success"], w), color=line.get_color(), label=label)
        if "eval_success" in run:
            ax2.plot(run["eval_steps"], run["eval_success"], "o", color=line.get_color(), alpha=0.6)
    ax1.set_ylabel(f"training return of one UAV (rolling {args.window} episodes)")
    ax2.set_ylabel("episode success %")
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
