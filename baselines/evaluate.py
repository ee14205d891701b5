"""Evaluate policies on the same scenarios: one command, tables, JSON, CSV and figures.

    python -m baselines.evaluate --policies ewf,constant,switch,apf,formation --suite hard \\
        --split test --episodes 100 --seed 0 --out results/hard

Every policy flies the same episodes: the seeds ``suite_seeds(suite, split, episodes, offset=seed)``
of the chosen tier (``--suite paper`` is the paper scenario, one episode). Scripted policies fly in
``action_mode="absolute"``; a trained residual (``--policies residual:path/to/model.zip``) flies in
residual mode, and so does one trained on Ray RLlib (``--policies rllib:RUN``, a run folder of
``train.py --backend rllib``). Episodes run in ``--workers`` processes (default: all cores), or as
Ray tasks on a cluster with ``--ray-address auto|HOST:PORT``; results are sorted by
(policy, seed) before anything is computed from them, so the numbers do not depend on the number
of workers. Metric definitions: ``baselines.metrics``.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from baselines.metrics import aggregate, episode_metrics
from baselines.report import markdown_table, write_outputs
from ewf_env.analysis.rollout import Trajectory, run_episode
from ewf_env.core.formation_env import EWFFormationEnv

DEFAULT_POLICIES = "ewf,constant,switch,apf,formation"
DEFAULT_EPISODES = 100  # per policy, for the tiers; the paper suite is one episode
DEFAULT_BATCH = 16  # fields flown at once by one worker (core.batch)


def scenario_for(suite: str, seed: int) -> Any:
    if suite == "paper":
        return "paper"
    from ewf_env.suite import suite_scenario

    return suite_scenario(suite, seed)


def episode_seeds(suite: str, split: str, episodes: int, offset: int) -> list[int]:
    if suite == "paper":
        return [0]
    from ewf_env.suite import suite_seeds

    return list(suite_seeds(suite, split, episodes, offset=offset))


def make_env_and_policy(spec: str, scenario: Any, policy: bool = True) -> tuple[EWFFormationEnv, Any]:
    """``spec`` is a policy name (see ``baselines.POLICIES``) or ``residual:PATH``; with
    ``policy=False`` the env alone (its scenario, as the policy needs it) and None."""
    from baselines import make_policy

    name, _, arg = spec.partition(":")
    if name == "residual":  # the env gets the observation fields the model was trained with
        from baselines.learned import ResidualModelPolicy, model_env

        env = model_env(scenario, arg)
        return env, ResidualModelPolicy(env, arg) if policy else None
    if name == "rllib":  # a run of train.py --backend rllib (baselines.rllib_policy)
        from baselines.rllib_policy import RLlibModelPolicy, rllib_env

        env = rllib_env(scenario, arg)
        return env, RLlibModelPolicy(env, arg) if policy else None
    env = EWFFormationEnv(scenario, action_mode="absolute")
    return env, make_policy(name, env) if policy else None


def _one_torch_thread() -> None:
    """A learned policy flies on one torch intra-op thread wherever its episode runs: a matmul
    sums in another order on more threads, and a last-bit difference in an action grows into
    another flight, so local workers and Ray tasks must agree. Called after the policy is built,
    because building it is what imports torch. (It is also faster: two threads on two busy cores
    made a 153x128 layer take milliseconds.)"""
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def fly(spec: str, suite: str, seed: int) -> tuple[dict[str, Any], Trajectory]:
    """One episode of one policy: its metrics and its trajectory."""
    env, policy = make_env_and_policy(spec, scenario_for(suite, seed))
    _one_torch_thread()
    try:
        traj = run_episode(env, policy.act, seed=seed)
        metrics = episode_metrics(traj, env.scenario)
    finally:
        env.close()
    metrics.update(policy=spec, seed=seed)
    return metrics, traj


def run_one(task: tuple[str, str, int]) -> tuple[str, int, dict[str, Any]]:
    """Worker entry point: metrics only (trajectories are large; the worst ones are re-flown)."""
    spec, suite, seed = task
    return spec, seed, fly(spec, suite, seed)[0]


def uav_count_buckets(seeds: list[int], n_uavs: list[int], size: int) -> list[list[int]]:
    """``seeds`` split into runs of neighbouring UAV counts, each of at least ``size`` fields
    where there are that many (the last run may be smaller, merged into the one before).

    A batch pads every field to its largest UAV count, and pairwise work grows with the square
    of it: on the hard tier (8-20 UAVs) one batch for all fields pays for 20 UAVs in a field of 8.
    Runs of a few neighbouring counts keep the padding small and each batch full. The order of
    the seeds inside a run, and so every flight, is unchanged (fly_batch's metrics are
    ``fly``'s, bit for bit, whatever the batches).
    """
    by_count: dict[int, list[int]] = {}
    for s, n in zip(seeds, n_uavs):
        by_count.setdefault(n, []).append(s)
    runs: list[list[int]] = []
    current: list[int] = []
    for n in sorted(by_count):
        current += by_count[n]
        if len(current) >= size:
            runs.append(current)
            current = []
    if current:
        if runs:
            runs[-1] += current
        else:
            runs.append(current)
    return [sorted(r, key=seeds.index) for r in runs]


def fly_batch(
    spec: str, suite: str, seeds: list[int], batch: int | None = None, worst: list | None = None
) -> list[tuple[str, int, dict[str, Any]]]:
    """The episodes of ``seeds``, ``batch`` fields at a time (default all) in one
    ``core.batch.FieldBatch`` per group of fields that can share one
    (``analysis.rollout.run_episodes``): the metrics ``fly`` gives, bit for bit, at a fraction of
    the time. With ``worst`` (a list), appends ``(seed, Trajectory)`` of the worst of these
    episodes (``_worst_rank``), the trajectory ``fly`` would record."""
    from ewf_env.analysis.rollout import run_episodes
    from ewf_env.core.batch import batch_key

    envs = {s: make_env_and_policy(spec, scenario_for(suite, s), policy=False)[0] for s in seeds}
    groups: dict[Any, list[int]] = {}
    for s in seeds:
        groups.setdefault(batch_key(envs[s].scenario), []).append(s)
    size = batch or len(seeds)
    buckets = [b for g in groups.values() for b in uav_count_buckets(g, [envs[s].scenario.n_uavs for s in g], size)]
    out = []
    kept = None  # (rank, seed, trajectory) of the worst episode so far
    for group in buckets:
        _, policy = make_env_and_policy(spec, scenario_for(suite, group[0]))
        _one_torch_thread()
        trajs = run_episodes([envs[s].scenario for s in group], policy, group, batch=batch)
        for s, traj in zip(group, trajs):
            metrics = episode_metrics(traj, envs[s].scenario)
            metrics.update(policy=spec, seed=s)
            out.append((spec, s, metrics))
            if worst is not None and (kept is None or _worst_rank(metrics) > kept[0]):
                kept = (_worst_rank(metrics), s, traj)
    if worst is not None and kept is not None:
        worst.append(kept[1:])
    return out


def run_batch(task: tuple[str, str, list[int], int]) -> tuple[list[tuple[str, int, dict[str, Any]]], tuple]:
    """Worker entry point of the batched harness (``fly_batch``): the metrics, and the seed and
    trajectory of the task's worst episode (so that ``evaluate`` need not fly it again)."""
    worst: list = []
    rows = fly_batch(*task, worst=worst)
    return rows, worst[0]


def _collect(results: list, r, count, bar, flown: dict | None = None) -> None:
    """Add one task's result (one episode, or a batch's rows and its worst episode when
    ``count`` is ``len``; that trajectory goes into ``flown``, by (policy, seed))."""
    if count is None:
        results.append(r)
        bar.update(1)
    else:
        rows, (seed, traj) = r
        results.extend(rows)
        if flown is not None and rows:
            flown[(rows[0][0], seed)] = traj
        bar.update(count(rows))


def _run_on_ray(tasks: list, address: str, bar, runner=None, flown: dict | None = None) -> list[tuple[str, int, dict]]:
    """Every task a Ray task (one CPU) on the cluster at ``address``; the same ``run_one`` (or
    ``run_batch``) as the local workers, so the same metrics for the same seeds."""
    from ewf_env.training.rllib import connect, require_rllib

    ray = require_rllib("--ray-address")
    connect(ray, address, 0)
    try:
        runner = runner or run_one
        remote = ray.remote(num_cpus=1)(runner)
        pending = [remote.remote(t) for t in tasks]
        results: list = []
        while pending:
            done, pending = ray.wait(pending, num_returns=1)
            for r in ray.get(done):
                _collect(results, r, len if runner is run_batch else None, bar, flown)
        return results
    finally:
        ray.shutdown()


def check_arguments(
    policies: list[str], suite: str, split: str, episodes: int, seed: int, workers: int, out: Path | None = None
) -> None:
    """Everything the harness can check before flying anything; ``ValueError`` naming the argument.

    So a bad command writes no partial output: policy names (each once, and that a ``residual:PATH``
    model exists and Stable-Baselines3 is installed), suite, seed range, episode and worker counts
    (one episode for the paper suite, its one deterministic field), and that neither ``out`` nor a
    folder above it is a file."""
    from baselines import POLICIES
    from ewf_env.suite import TIERS

    if not policies:
        raise ValueError("--policies: give at least one policy name (e.g. ewf) or residual:PATH")
    repeated = sorted({p for p in policies if policies.count(p) > 1}, key=policies.index)
    if repeated:
        raise ValueError(f"--policies: {', '.join(repeated)} given more than once; name each policy once")
    for spec in policies:
        name, _, arg = spec.partition(":")
        if name == "residual":
            if not arg:
                raise ValueError("--policies: residual needs a model path, residual:PATH")
            from baselines.learned import _model_file
            from ewf_env.training.optional import INSTALL_HINT, TRAIN_MODULES

            try:
                _model_file(Path(arg))
            except FileNotFoundError as exc:
                raise ValueError(f"--policies: {exc}") from None
            missing = [m for m in TRAIN_MODULES if importlib.util.find_spec(m) is None]
            if missing:
                raise ValueError(f"--policies residual:... needs {', '.join(missing)}: {INSTALL_HINT}")
        elif name == "rllib":
            from ewf_env.training.rllib import run_files

            try:
                run_files(arg or ".")
            except FileNotFoundError as exc:
                raise ValueError(f"--policies: {exc}") from None
            if importlib.util.find_spec("ray") is None:
                from ewf_env.training.rllib import RLLIB_HINT

                raise ValueError(f"--policies rllib:... needs ray[rllib]: {RLLIB_HINT}")
        elif name not in POLICIES:
            raise ValueError(
                f"--policies: unknown policy {spec!r}; use {', '.join(POLICIES)}, residual:PATH or rllib:PATH"
            )
    if suite != "paper" and suite not in TIERS:
        raise ValueError(f"--suite must be paper or one of {', '.join(TIERS)}, got {suite!r}")
    if isinstance(episodes, bool) or episodes < 1:
        raise ValueError(f"--episodes must be >= 1, got {episodes}")
    if suite == "paper" and episodes != 1:
        raise ValueError(
            f"--episodes must be 1 with --suite paper, got {episodes}: the paper suite is one deterministic "
            "field (Table 1), so more episodes would fly the same one again; use a tier for more"
        )
    if isinstance(workers, bool) or workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if suite != "paper":
        from ewf_env.suite import suite_seeds

        suite_seeds(suite, split, episodes, offset=seed)  # raises naming the split's seed range
    if out is not None:
        blocked = _file_in_the_way(out)
        if blocked == out:
            raise ValueError(f"--out {out} is a file; give a folder")
        if blocked is not None:
            raise ValueError(f"--out {out}: {blocked} is a file, so no folder can be made under it; give a folder")
        probe = out / f".write-test-{os.getpid()}"
        try:  # made and written to now, so a run never flies every episode to fail at the first write
            out.mkdir(parents=True, exist_ok=True)
            probe.write_bytes(b"")
            probe.unlink()
        except OSError as exc:
            raise ValueError(f"--out {out} cannot be written: {exc.strerror or exc}") from None


def _file_in_the_way(path: Path) -> Path | None:
    """``path`` or the nearest folder above it that exists and is not a folder, if any."""
    for p in (path, *path.parents):
        if p.exists():
            return None if p.is_dir() else p
    return None


def _badness(m: dict[str, Any]) -> tuple:
    return (m["collision"], m["violation_depth"], -m["min_uav_obstacle"], -m["min_uav_uav"])


def _worst_rank(m: dict[str, Any]) -> tuple:
    """The worst episode has the highest rank: ``_badness``, then the lowest seed."""
    return (_badness(m), -m["seed"])


def evaluate(
    policies: list[str],
    suite: str,
    split: str,
    episodes: int,
    seed: int,
    workers: int,
    keep_trajectories: bool = True,
    progress: bool = True,
    ray_address: str | None = None,
    batch: int = DEFAULT_BATCH,
) -> dict[str, Any]:
    """Run every policy on the same episodes; returns per-episode metrics, summaries and, per
    policy, the trajectory of its worst episode (collision first, then deepest safety intrusion,
    then smallest separation): the one a batched task flew and sent back, or (``batch`` 1) flown
    again from its seed. Each task flies up to ``batch`` fields
    of one policy at once (``fly_batch``; 1: one ``EWFFormationEnv`` per episode, ``fly``): the
    same metrics either way."""
    seeds = episode_seeds(suite, split, episodes, seed)
    results: list[tuple[str, int, dict]] = []
    bar = _progress(len(policies) * len(seeds), progress)
    if batch > 1:  # one task per policy and worker; each keeps ``batch`` fields in the air
        size = -(-len(seeds) // max(workers, 1))
        tasks = [(p, suite, seeds[i : i + size], batch) for p in policies for i in range(0, len(seeds), size)]
        runner, count = run_batch, len
    else:
        tasks = [(p, suite, s) for p in policies for s in seeds]
        runner, count = run_one, None
    flown: dict[tuple[str, int], Trajectory] = {}  # trajectories the tasks sent back
    if ray_address is not None:
        results = _run_on_ray(tasks, ray_address, bar, runner, flown)
    elif workers <= 1:
        for t in tasks:
            _collect(results, runner(t), count, bar, flown)
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            for r in pool.map(runner, tasks, chunksize=1 if batch > 1 else max(1, len(tasks) // (8 * workers))):
                _collect(results, r, count, bar, flown)
    bar.close()
    results.sort(key=lambda r: (policies.index(r[0]), r[1]))
    per_policy: dict[str, list[dict]] = {p: [] for p in policies}
    for spec, _, m in results:
        per_policy[spec].append(m)
    worst = {}
    if keep_trajectories:
        for spec in policies:
            m = max(per_policy[spec], key=_worst_rank)
            traj = flown.get((spec, m["seed"]))
            worst[spec] = (traj if traj is not None else fly(spec, suite, m["seed"])[1], m["seed"])
    return {
        "suite": suite,
        "split": split,
        "seeds": seeds,
        "policies": policies,
        "episodes": [m for spec in policies for m in per_policy[spec]],
        "summary": {spec: aggregate(per_policy[spec]) for spec in policies},
        "worst": worst,
    }


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(total: int, enabled: bool):
    if not enabled:
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:
        return _NoBar()
    return tqdm(total=total, desc="episodes", unit="ep")


def _prog() -> str:
    """The command as typed: the console script's name (``ewf-evaluate``), else the module form."""
    name = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ""
    return "ewf-evaluate" if name.startswith("ewf-evaluate") else "python -m baselines.evaluate"


def main(argv: list[str] | None = None) -> int:
    from ewf_env.suite import TIERS

    parser = argparse.ArgumentParser(
        prog=_prog(),
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__,
    )
    parser.add_argument(
        "--policies",
        default=DEFAULT_POLICIES,
        help=f"comma-separated policy names, residual:PATH or rllib:PATH (default {DEFAULT_POLICIES})",
    )
    parser.add_argument("--suite", default="hard", help=f"{', '.join(TIERS)} or paper (default hard)")
    parser.add_argument("--split", default="test", choices=["train", "test"])
    parser.add_argument(
        "--episodes",
        type=int,
        default=None,
        help=f"episodes per policy (default {DEFAULT_EPISODES}; --suite paper is one episode, its only field)",
    )
    parser.add_argument("--seed", type=int, default=0, help="offset into the split's seed range")
    parser.add_argument(
        "--workers", type=int, default=os.cpu_count() or 1, help="processes (default and at most: the machine's cores)"
    )
    parser.add_argument("--force-workers", action="store_true", help="allow --workers beyond the machine's cores")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default results/SUITE)")
    parser.add_argument(
        "--paper-figure",
        action="store_true",
        help="also fly the paper scenario with every policy and draw them side by side",
    )
    parser.add_argument(
        "--ray-address",
        default=None,
        help="fan the episodes out over the Ray cluster there (auto or HOST:PORT; --workers is then unused)",
    )
    parser.add_argument(
        "--batch",
        type=int,
        default=DEFAULT_BATCH,
        help=f"fields one worker flies at once (default {DEFAULT_BATCH}; 1: one env per episode; same metrics)",
    )
    parser.add_argument("--no-progress", action="store_true")
    args = parser.parse_args(argv)
    policies = [p.strip() for p in args.policies.split(",") if p.strip()]
    if args.episodes is None:
        args.episodes = 1 if args.suite == "paper" else DEFAULT_EPISODES
    out = args.out or Path("results") / args.suite
    cores = os.cpu_count() or 1
    if args.workers > cores and not args.force_workers and args.ray_address is None:
        print(
            f"--workers {args.workers} > this machine's {cores} cores: using {cores} (--force-workers to insist)",
            file=sys.stderr,
        )
        args.workers = cores
    try:
        if args.batch < 1:
            raise ValueError(f"--batch must be >= 1 (fields flown at once), got {args.batch}")
        check_arguments(policies, args.suite, args.split, args.episodes, args.seed, args.workers, out)
    except ValueError as exc:
        parser.error(str(exc))
    t0 = time.perf_counter()
    try:
        result = evaluate(
            policies,
            args.suite,
            args.split,
            args.episodes,
            args.seed,
            args.workers,
            progress=not args.no_progress,
            ray_address=args.ray_address,
            batch=args.batch,
        )
    except ConnectionError as exc:  # --ray-address with no cluster there: nothing was written
        parser.error(str(exc))
    wall = time.perf_counter() - t0
    for path in write_outputs(result, out):
        print("wrote", path)
    if args.paper_figure or args.suite == "paper":
        from baselines.plots import trajectories_grid

        paper = (
            result if args.suite == "paper" else evaluate(policies, "paper", "test", 1, 0, args.workers, progress=False)
        )
        path = trajectories_grid(
            {spec: t for spec, (t, _) in paper["worst"].items()},
            out / "paper_trajectories.png",
            title="Paper scenario, every policy",
        )
        print("wrote", path)
    print(markdown_table(result))
    print(f"wall clock {wall:.1f} s with {args.workers} worker(s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
