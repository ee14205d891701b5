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

A run survives faults (``baselines.runs``): every finished episode is written to
``OUT/episodes.jsonl`` as it lands; Ctrl-C or SIGTERM stops the workers within seconds (rc 130 /
143) and ``--resume OUT`` flies only what is missing, giving the tables of one uninterrupted run; a
task whose worker dies is flown once more, then reported (rc 1, ``OUT/failures.json``). Each
``residual:`` model's files are pinned by digest when the run starts (``run.json``): a model
replaced mid-run fails the tasks that would load it, and ``--resume`` refuses it.

Models: ``residual:PATH`` reads model.json + model.safetensors and vecnormalize.json, which run no
code. An SB3 model.zip or a pickle (runs of ewf-env 0.4 and older) is read only with
``--trust-model``: unpickling runs whatever code the file names (convert a trusted one with
``python -m ewf_env.training.policy_file MODEL.zip``). ``rllib:`` checkpoints are pickles: they
always need ``--trust-model``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path
from typing import Any

from baselines.metrics import aggregate, episode_metrics
from baselines.report import markdown_table, write_outputs
from baselines.runs import (
    JOURNAL,
    RUN_FILE,
    EpisodesFailed,
    Interrupted,
    Journal,
    as_saved,
    cannot_write,
    changed_models,
    command_name,
    pin_models,
    progress_bar,
    run_on_ray,
    run_tasks,
    signals_interrupt,
    uav_count_buckets,
)
from baselines.specs import check_policy, make_env_and_policy, one_torch_thread, scenario_for
from ewf_env.analysis.outputs import prepare_folder
from ewf_env.analysis.rollout import Trajectory, run_episode

DEFAULT_POLICIES = "ewf,constant,switch,apf,formation"
DEFAULT_EPISODES = 100  # per policy, for the tiers; the paper suite is one episode
DEFAULT_BATCH = 16  # fields flown at once by one worker (core.batch)
TASK_FIELDS = 2  # a batched task flies this many batches of fields: a fault loses at most that


def episode_seeds(suite: str, split: str, episodes: int, offset: int) -> list[int]:
    if suite == "paper":
        return [0]
    from ewf_env.suite import suite_seeds

    return list(suite_seeds(suite, split, episodes, offset=offset))


def fly(
    spec: str, suite: str, seed: int, trust: bool = False, pin: str | None = None
) -> tuple[dict[str, Any], Trajectory]:
    """One episode of one policy: its metrics and its trajectory."""
    env, policy = make_env_and_policy(spec, scenario_for(suite, seed), trust=trust, pin=pin)
    one_torch_thread()
    try:
        traj = run_episode(env, policy.act, seed=seed)
        metrics = episode_metrics(traj, env.scenario)
    finally:
        env.close()
    metrics.update(policy=spec, seed=seed)
    return as_saved(metrics), traj


def run_one(task: tuple[str, str, int, bool, str | None]) -> tuple[str, int, dict[str, Any]]:
    """Worker entry point: metrics only (trajectories are large; the worst ones are re-flown)."""
    spec, suite, seed, trust, pin = task
    return spec, seed, fly(spec, suite, seed, trust, pin)[0]


def fly_batch(
    spec: str,
    suite: str,
    seeds: list[int],
    batch: int | None = None,
    worst: list | None = None,
    trust: bool = False,
    pin: str | None = None,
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
        _, policy = make_env_and_policy(spec, scenario_for(suite, group[0]), trust=trust, pin=pin)
        one_torch_thread()
        trajs = run_episodes([envs[s].scenario for s in group], policy, group, batch=batch)
        for s, traj in zip(group, trajs):
            metrics = episode_metrics(traj, envs[s].scenario)
            metrics.update(policy=spec, seed=s)
            metrics = as_saved(metrics)
            out.append((spec, s, metrics))
            if worst is not None and (kept is None or _worst_rank(metrics) > kept[0]):
                kept = (_worst_rank(metrics), s, traj)
    if worst is not None and kept is not None:
        worst.append(kept[1:])
    return out


def run_batch(
    task: tuple[str, str, list[int], int, bool, str | None],
) -> tuple[list[tuple[str, int, dict[str, Any]]], tuple]:
    """Worker entry point of the batched harness (``fly_batch``): the metrics, and the seed and
    trajectory of the task's worst episode (so that ``evaluate`` need not fly it again)."""
    spec, suite, seeds, batch, trust, pin = task
    worst: list = []
    rows = fly_batch(spec, suite, seeds, batch, worst=worst, trust=trust, pin=pin)
    return rows, worst[0]


def _rows(result, batched: bool) -> list[tuple[str, int, dict[str, Any]]]:
    return result[0] if batched else [result]


def check_arguments(
    policies: list[str],
    suite: str,
    split: str,
    episodes: int,
    seed: int,
    workers: int,
    out: Path | None = None,
    trust: bool = False,
) -> None:
    """Everything the harness can check before flying anything; ``ValueError`` naming the argument.

    So a bad command writes no partial output: policy names (each once; a ``residual:PATH`` model
    loaded once, so a missing, corrupt or untrusted one fails here; ``rllib:`` only with
    ``trust``), suite, seed range, episode and worker counts
    (one episode for the paper suite, its one deterministic field), and that neither ``out`` nor a
    folder above it is a file."""
    from ewf_env.suite import SUITE_NAMES

    if not policies:
        raise ValueError("--policies: give at least one policy name (e.g. ewf) or residual:PATH")
    repeated = sorted({p for p in policies if policies.count(p) > 1}, key=policies.index)
    if repeated:
        raise ValueError(f"--policies: {', '.join(repeated)} given more than once; name each policy once")
    for spec in policies:
        check_policy(spec, suite, trust)
    if suite != "paper" and suite not in SUITE_NAMES:
        raise ValueError(f"--suite must be paper or one of {', '.join(SUITE_NAMES)}, got {suite!r}")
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
    if out is not None:  # made and written to now, so a run never flies every episode to fail at the first write
        prepare_folder(out, "--out")


def _badness(m: dict[str, Any]) -> tuple:
    return (m["collision"], m["violation_depth"], -m["min_uav_obstacle"], -m["min_uav_uav"])


def _worst_rank(m: dict[str, Any]) -> tuple:
    """The worst episode has the highest rank: ``_badness``, then the lowest seed."""
    return (_badness(m), -m["seed"])


def _tasks(
    policy: str, suite: str, seeds: list[int], batch: int, trust: bool, workers: int, pin: str | None
) -> list[tuple]:
    """Small tasks, so that a fault loses little: one episode each (``batch`` 1), else at most
    ``TASK_FIELDS`` x ``batch`` fields and at most a worker's share, neighbouring UAV counts
    together (the order in which fields fly changes no metric: ``fly_batch``)."""
    if batch <= 1:
        return [(policy, suite, s, trust, pin) for s in seeds]
    if suite != "paper":
        seeds = sorted(seeds, key=lambda s: _n_uavs(suite, s))
    size = max(min(TASK_FIELDS * batch, -(-len(seeds) // max(workers, 1))), 1)
    return [(policy, suite, seeds[i : i + size], batch, trust, pin) for i in range(0, len(seeds), size)]


def _n_uavs(suite: str, seed: int) -> int:
    return len(scenario_for(suite, seed)["start_positions"])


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
    journal: Journal | None = None,
    trust: bool = False,
    pins: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Run every policy on the same episodes; returns per-episode metrics, summaries and, per
    policy, the trajectory of its worst episode (collision first, then deepest safety intrusion,
    then smallest separation): the one a batched task flew and sent back, or flown again from its
    seed. Each task flies up to ``batch`` fields of one policy at once (``fly_batch``; 1: one
    ``EWFFormationEnv`` per episode, ``fly``): the same metrics either way.

    With a ``journal``, the episodes it holds are not flown again and every new one is appended
    as its task lands. Tasks that fail twice raise ``EpisodesFailed`` (the journal keeps the rest).
    ``pins`` (spec: ``model_digest``, as ``pin_models`` gives) makes every load of a residual model
    check its files, so that a model replaced mid-run fails its tasks instead of flying them."""
    pins = pins or {}
    seeds = episode_seeds(suite, split, episodes, seed)
    wanted = {(p, s) for p in policies for s in seeds}
    done = {k: m for k, m in (journal.read() if journal is not None else {}).items() if k in wanted}
    todo_seeds = {p: [s for s in seeds if (p, s) not in done] for p in policies}
    results: list[tuple[str, int, dict]] = [(p, s, m) for (p, s), m in done.items()]
    bar = progress_bar(len(wanted), progress)
    bar.update(len(done))
    tasks = [t for p in policies for t in _tasks(p, suite, todo_seeds[p], batch, trust, workers, pins.get(p))]
    batched = batch > 1
    flown: dict[tuple[str, int], Trajectory] = {}  # trajectories the tasks sent back

    def landed(task, r) -> None:
        rows = _rows(r, batched)
        if journal is not None:
            journal.append(rows)
        results.extend(rows)
        if batched and rows:
            flown[(rows[0][0], r[1][0])] = r[1][1]
        bar.update(len(rows))

    runner = run_batch if batched else run_one
    try:
        if ray_address is not None:
            failed = run_on_ray(tasks, ray_address, runner, landed)
        else:
            failed = run_tasks(tasks, runner, workers, landed)
    finally:
        bar.close()
    if failed:
        raise EpisodesFailed([(t[0], t[2] if batched else [t[2]], err) for t, err in failed])
    results.sort(key=lambda r: (policies.index(r[0]), r[1]))
    per_policy: dict[str, list[dict]] = {p: [] for p in policies}
    for spec, _, m in results:
        per_policy[spec].append(m)
    worst = {}
    if keep_trajectories:
        for spec in policies:
            m = max(per_policy[spec], key=_worst_rank)
            traj = flown.get((spec, m["seed"]))
            worst[spec] = (
                traj if traj is not None else fly(spec, suite, m["seed"], trust, pins.get(spec))[1],
                m["seed"],
            )
    return {
        "suite": suite,
        "split": split,
        "seeds": seeds,
        "policies": policies,
        "episodes": [m for spec in policies for m in per_policy[spec]],
        "summary": {spec: aggregate(per_policy[spec]) for spec in policies},
        "worst": worst,
    }


def main(argv: list[str] | None = None) -> int:
    from ewf_env.suite import SUITE_NAMES

    parser = argparse.ArgumentParser(
        prog=command_name(),
        description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=__doc__,
    )
    parser.add_argument(
        "--policies",
        default=None,
        help=f"comma-separated policy names, residual:PATH or rllib:PATH (default {DEFAULT_POLICIES})",
    )
    parser.add_argument("--suite", default=None, help=f"{', '.join(SUITE_NAMES)} or paper (default hard)")
    parser.add_argument("--split", default=None, choices=["train", "test"], help="default test")
    parser.add_argument(
        "--episodes",
        type=int,
        default=None,
        help=f"episodes per policy (default {DEFAULT_EPISODES}; --suite paper is one episode, its only field)",
    )
    parser.add_argument("--seed", type=int, default=None, help="offset into the split's seed range (default 0)")
    parser.add_argument(
        "--workers", type=int, default=os.cpu_count() or 1, help="processes (default and at most: the machine's cores)"
    )
    parser.add_argument("--force-workers", action="store_true", help="allow --workers beyond the machine's cores")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default results/SUITE)")
    parser.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="OUT",
        help=f"finish the interrupted run in OUT: its {RUN_FILE} gives the policies, suite, split, episodes and "
        f"seed; only the episodes {JOURNAL} lacks are flown",
    )
    parser.add_argument(
        "--trust-model",
        action="store_true",
        help="read SB3 model.zip files and pickles (unpickling runs whatever code the file names: trusted files "
        "only); without it only model.json + model.safetensors and vecnormalize.json are read. rllib: needs it",
    )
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
    run_args = ("policies", "suite", "split", "episodes", "seed")
    if args.resume is not None:
        given = [f"--{k}" for k in run_args if getattr(args, k) is not None]
        if given or (args.out is not None and args.out != args.resume):
            parser.error(f"--resume {args.resume} takes {', '.join(given) or '--out'} from {RUN_FILE}: drop it")
        try:
            saved = json.loads((args.resume / RUN_FILE).read_text(encoding="utf-8"))
            for k in run_args:
                setattr(args, k, saved[k])
        except (OSError, ValueError, KeyError, TypeError) as exc:
            parser.error(f"--resume: {args.resume / RUN_FILE} is not a harness run's record ({exc})")
        args.out = args.resume
    defaults = dict(policies=DEFAULT_POLICIES, suite="hard", split="test", seed=0)
    for k, v in defaults.items():
        if getattr(args, k) is None:
            setattr(args, k, v)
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
        check_arguments(policies, args.suite, args.split, args.episodes, args.seed, args.workers, out, args.trust_model)
    except ValueError as exc:
        parser.error(str(exc))
    pins = pin_models(policies)
    if args.resume is not None and (changed := changed_models(saved.get("models", {}), pins)):
        parser.error(
            f"--resume {out}: {', '.join(changed)} changed since the run started ({RUN_FILE}'s digest): a row "
            "flown by two models is refused; fly it again into a new --out"
        )
    journal = Journal(out / JOURNAL)
    if args.resume is None:  # a new run: its own record, an empty journal
        record = {**{k: getattr(args, k) for k in run_args}, "models": pins}
        (out / RUN_FILE).write_text(json.dumps(record, indent=1) + "\n", encoding="utf-8")
        journal.path.unlink(missing_ok=True)
    t0 = time.perf_counter()
    try:
        with signals_interrupt():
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
                journal=journal,
                trust=args.trust_model,
                pins=pins,
            )
    except ConnectionError as exc:  # --ray-address with no cluster there: nothing was written
        parser.error(str(exc))
    except KeyboardInterrupt as exc:
        name = "SIGTERM" if isinstance(exc, Interrupted) else "SIGINT"
        print(
            f"\n{name}: stopped; {len(journal.read())} episode(s) kept in {journal.path}. "
            f"{command_name()} --resume {out} flies the rest",
            file=sys.stderr,
        )
        return 143 if name == "SIGTERM" else 130
    except EpisodesFailed as exc:
        (out / "failures.json").write_text(json.dumps(exc.failures, indent=1) + "\n", encoding="utf-8")
        print(
            f"{exc}\n(in {out / 'failures.json'}; the rest in {journal.path}; --resume {out} tries again)",
            file=sys.stderr,
        )
        return 1
    except OSError as exc:  # the journal cannot be written (a full disk): what it holds is whole
        return cannot_write(exc, journal, out)
    wall = time.perf_counter() - t0
    try:
        for path in write_outputs(result, out):
            print("wrote", path)
    except OSError as exc:
        return cannot_write(exc, journal, out)
    if args.paper_figure or args.suite == "paper":
        from baselines.plots import trajectories_grid

        paper = (
            result
            if args.suite == "paper"
            else evaluate(policies, "paper", "test", 1, 0, args.workers, progress=False, pins=pins)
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
