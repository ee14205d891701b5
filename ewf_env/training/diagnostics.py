"""What tells a flat learning curve's cause, logged and plotted for every run.

``DiagnosticsCallback`` records, once per rollout, beside SB3's own ``train/*`` values
(explained variance, value loss, approx KL, clip fraction, action std):

- ``terms/<name>``: the mean per-UAV episode sum of every reward term, over the episodes that
  ended in the rollout (which term the return is made of, and which one moves);
- ``success/episode`` and ``success/uav``: ``ewf_env.core.outcome``'s success of those episodes, per
  episode and per UAV (per-UAV under the adapter's episode cut, see ``ewf_env.training.vec_env.uav_flags``);
- ``residual/heading_mean``, ``residual/speed_mean`` and ``residual/abs_mean``: the actions the
  policy took (clipped to the action space), i.e. where the residual is going;
- ``residual/noise_std``: the policy's action std on (up to 1,024 of) the rollout's observations,
  i.e. the exploration actually flown; SB3's ``train/std`` is exp(log std), which with
  ``--use-sde`` is the std of gSDE's weights, not of the actions.

``train.py`` writes them with SB3's logger to ``DIR/log/progress.csv`` (and TensorBoard);
``plot_diagnostics(DIR)`` draws ``DIR/diagnostics.png`` from it.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

PANELS = (
    ("rollout/ep_rew_mean", "episode return (one UAV)"),
    ("success/episode", "success"),
    ("train/explained_variance", "explained variance"),
    ("train/value_loss", "value loss"),
    ("train/approx_kl", "approx KL"),
    ("train/clip_fraction", "clip fraction"),
    ("train/std", "action std"),
    ("residual/heading_mean", "mean residual"),
    ("terms/", "reward terms (episode sums)"),
)


def make_callback():
    """A ``DiagnosticsCallback`` (defined here so that SB3 is imported only when one is made)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class DiagnosticsCallback(BaseCallback):
        def _on_training_start(self) -> None:
            n = self.training_env.num_envs
            self._open: list[dict[str, float]] = [{} for _ in range(n)]
            self._done_terms: list[dict[str, float]] = []
            self._ok: list[float] = []
            self._uav_ok: list[float] = []
            self._act_sum = np.zeros(2)
            self._act_abs = 0.0
            self._act_n = 0

        def _on_step(self) -> bool:
            infos, dones = self.locals["infos"], self.locals["dones"]
            actions = self.locals.get("clipped_actions", self.locals.get("actions"))
            if actions is not None:
                a = np.asarray(actions, dtype=float).reshape(len(infos), -1)
                self._act_sum += a[:, :2].sum(axis=0)
                self._act_abs += float(np.abs(a[:, :2]).sum())
                self._act_n += a.shape[0]
            for i, info in enumerate(infos):
                terms = info.get("reward_terms")
                if terms:
                    acc = self._open[i]
                    for k, v in terms.items():
                        acc[k] = acc.get(k, 0.0) + v
                if dones[i]:
                    self._done_terms.append(self._open[i])
                    self._open[i] = {}
                    if "is_success" in info:
                        self._ok.append(float(info["is_success"]))
                    if "uav_success" in info:
                        self._uav_ok.append(float(info["uav_success"]))
            return True

        def _on_rollout_end(self) -> None:
            if self._done_terms:
                for k in self._done_terms[0]:
                    self.logger.record(f"terms/{k}", float(np.mean([t.get(k, 0.0) for t in self._done_terms])))
            if self._ok:
                self.logger.record("success/episode", float(np.mean(self._ok)))
            if self._uav_ok:
                self.logger.record("success/uav", float(np.mean(self._uav_ok)))
            self.logger.record("success/ended_uav_episodes", len(self._done_terms))
            if self._act_n:
                mean = self._act_sum / self._act_n
                self.logger.record("residual/heading_mean", float(mean[0]))
                self.logger.record("residual/speed_mean", float(mean[1]))
                self.logger.record("residual/abs_mean", self._act_abs / (2 * self._act_n))
            buffer = getattr(self.model, "rollout_buffer", None)
            if buffer is not None and hasattr(self.model.policy, "get_distribution"):
                import torch

                obs = buffer.observations.reshape(-1, buffer.observations.shape[-1])
                rows = np.random.default_rng(0).choice(len(obs), size=min(1024, len(obs)), replace=False)
                with torch.no_grad():
                    dist = self.model.policy.get_distribution(torch.as_tensor(obs[rows], device=self.model.device))
                self.logger.record("residual/noise_std", float(dist.distribution.stddev.mean()))
            self._done_terms, self._ok, self._uav_ok = [], [], []
            self._act_sum[:] = 0.0
            self._act_abs, self._act_n = 0.0, 0

    return DiagnosticsCallback()


def read_progress(path: Path) -> dict[str, np.ndarray]:
    """Columns of an SB3 ``progress.csv`` as float arrays (NaN where a row has no value)."""
    with open(path, newline="", encoding="utf-8") as fh:
        rows = list(csv.DictReader(fh))
    keys = rows[0].keys() if rows else []
    return {k: np.array([float(r[k]) if r.get(k) not in (None, "") else np.nan for r in rows]) for k in keys}


def progress_files(out: Path) -> list[Path]:
    return sorted(Path(out).glob("log*/progress.csv"))


def plot_diagnostics(out: Path) -> Path | None:
    """DIR/diagnostics.png: one panel per quantity of ``PANELS`` against agent-steps."""
    files = progress_files(out)
    if not files:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 3, figsize=(14, 10))
    for path in files:
        data = read_progress(path)
        t = data.get("time/total_timesteps")
        if t is None:
            continue
        for ax, (key, title) in zip(axes.ravel(), PANELS):
            if key.endswith("/"):
                for k in sorted(c for c in data if c.startswith(key)):
                    ok = np.isfinite(data[k])
                    if ok.any() and np.nanmax(np.abs(data[k])) > 0:
                        ax.plot(t[ok], data[k][ok], label=k[len(key) :])
            else:
                extra = {
                    "success/episode": ["success/uav"],
                    "residual/heading_mean": ["residual/speed_mean", "residual/abs_mean"],
                    "train/std": ["residual/noise_std"],
                }
                for k in [key] + extra.get(key, []):
                    if k in data and np.isfinite(data[k]).any():
                        ok = np.isfinite(data[k])
                        ax.plot(t[ok], data[k][ok], label=k.split("/")[-1])
            ax.set_title(title, fontsize=10)
            ax.grid(alpha=0.3)
    for ax in axes.ravel():
        ax.set_xlabel("agent-steps", fontsize=8)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.suptitle(f"{Path(out).name}: training diagnostics")
    fig.tight_layout()
    path = Path(out) / "diagnostics.png"
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
