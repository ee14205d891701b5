"""Where the harness's tasks fly, and what of a run survives a fault.

- ``Journal``: ``OUT/episodes.jsonl``, one line per finished episode, appended and flushed as each
  task lands, so a kill, a crash or Ctrl-C loses only the episodes in flight; ``--resume OUT``
  flies what it does not hold. The metrics go through JSON either way, so a resumed run's tables
  are an uninterrupted run's.
- ``run_tasks``: the tasks in this process, in worker processes, or as Ray tasks. A task whose
  worker dies (or that raises) is flown once more, in a new pool, then reported as failed.
  Workers ignore SIGINT (the harness stops them), and die with the harness even when it is
  killed with SIGKILL (``PR_SET_PDEATHSIG``, and a check of the parent at start).
- ``uav_count_buckets``: a task's fields cut into batches of neighbouring UAV counts;
- ``run_on_ray``: the same tasks as Ray tasks on a cluster (``--ray-address``);
- ``signals_interrupt``: SIGTERM raises ``Interrupted`` as SIGINT raises ``KeyboardInterrupt``,
  so the harness stops its workers and exits within seconds, the journal whole.
- ``pin_models``: each residual model's digest, taken once when a run starts and kept in
  ``run.json``; every load in a worker checks it (``baselines.learned.ModelChangedError``), and
  ``--resume`` refuses a run whose model changed, so no row mixes two models.
"""

from __future__ import annotations

import ctypes
import json
import os
import signal
import sys
import threading
from collections.abc import Callable, Iterator
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from contextlib import contextmanager
from pathlib import Path
from typing import Any

JOURNAL = "episodes.jsonl"
RUN_FILE = "run.json"  # the arguments of the run the journal belongs to
PR_SET_PDEATHSIG = 1  # linux/prctl.h


class Interrupted(KeyboardInterrupt):
    """SIGTERM, raised in the main thread as SIGINT raises ``KeyboardInterrupt``."""


class Journal:
    """``path`` (``OUT/episodes.jsonl``): ``{"policy": ..., "seed": ..., "metrics": {...}}`` a line."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)

    def read(self) -> dict[tuple[str, int], dict[str, Any]]:
        """The finished episodes by (policy, seed). A last line without its newline (the harness
        killed mid-write) is dropped from the file, so appends start on a line of their own."""
        if not self.path.is_file():
            return {}
        data = self.path.read_bytes()
        whole = data[: data.rfind(b"\n") + 1]
        if len(whole) != len(data):
            with open(self.path, "r+b") as fh:
                fh.truncate(len(whole))
        done = {}
        for n, line in enumerate(whole.decode("utf-8").splitlines(), 1):
            try:
                row = json.loads(line)
                done[(str(row["policy"]), int(row["seed"]))] = dict(row["metrics"])
            except (ValueError, KeyError, TypeError) as exc:
                raise ValueError(f"{self.path}:{n}: not an episode line ({exc})") from None
        return done

    def append(self, rows: list[tuple[str, int, dict[str, Any]]]) -> None:
        with open(self.path, "a", encoding="utf-8") as fh:
            fh.writelines(json.dumps({"policy": p, "seed": s, "metrics": m}) + "\n" for p, s, m in rows)
            fh.flush()


def as_saved(metrics: dict[str, Any]) -> dict[str, Any]:
    """``metrics`` as the journal gives them back (JSON's types), for every row of every run."""
    return json.loads(json.dumps(metrics))


@contextmanager
def signals_interrupt() -> Iterator[None]:
    """Inside: SIGTERM raises ``Interrupted("SIGTERM")`` (main thread only; elsewhere a no-op)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise Interrupted("SIGTERM")

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _init_worker(parent: int) -> None:
    """A pool worker: Ctrl-C is the harness's to handle; die with the harness, even on SIGKILL."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, signal.SIGKILL)
    except (OSError, AttributeError):  # not Linux: the parent check below still catches a dead parent
        pass
    if os.getppid() != parent:  # the harness died before prctl took effect
        os._exit(1)


def _stop(pool: ProcessPoolExecutor, kill: bool) -> None:
    """Shut ``pool`` down; with ``kill`` (an interrupt, a failure) without waiting for its tasks."""
    if not kill:
        pool.shutdown(wait=True)
        return
    processes = list(getattr(pool, "_processes", {}).values())  # the executor has no public kill
    pool.shutdown(wait=False, cancel_futures=True)
    for p in processes:
        p.terminate()
    for p in processes:
        p.join(timeout=5)
        if p.is_alive():
            p.kill()


def run_tasks(
    tasks: list, runner: Callable[[Any], Any], workers: int, on_result: Callable[[Any, Any], None]
) -> list[tuple[Any, str]]:
    """``on_result(task, runner(task))`` for every task, as each lands (in this process when
    ``workers`` <= 1, else in a pool of that many); returns (task, error) of the tasks that failed
    twice. ``KeyboardInterrupt`` (and ``Interrupted``) stop every worker and propagate."""
    attempts = [0] * len(tasks)
    failed: list[tuple[Any, str]] = []
    pending = list(range(len(tasks)))
    retry: list[int] = []

    def failure(i: int, exc: BaseException) -> None:
        attempts[i] += 1
        if attempts[i] < 2:
            retry.append(i)
        else:
            failed.append((tasks[i], f"{type(exc).__name__}: {exc}"))

    while pending:
        retry.clear()

        if workers <= 1:
            for i in pending:
                try:
                    result = runner(tasks[i])
                except Exception as exc:
                    failure(i, exc)
                    continue
                on_result(tasks[i], result)
        else:
            pool = ProcessPoolExecutor(
                max_workers=min(workers, len(pending)), initializer=_init_worker, initargs=(os.getpid(),)
            )
            kill = True
            try:
                futures = {pool.submit(runner, tasks[i]): i for i in pending}
                waiting = set(futures)
                while waiting:
                    done, waiting = wait(waiting, timeout=1.0, return_when=FIRST_COMPLETED)  # a signal gets in
                    for f in done:
                        try:
                            result = f.result()
                        except Exception as exc:  # the task raised, or its worker died (BrokenProcessPool)
                            failure(futures[f], exc)
                            continue
                        on_result(tasks[futures[f]], result)
                kill = bool(retry)
            finally:
                _stop(pool, kill)
        pending = list(retry)
    return failed


def run_on_ray(tasks: list, address: str, runner, on_result) -> list[tuple[Any, str]]:
    """Every task a Ray task (one CPU) on the cluster at ``address``; the same ``run_one`` (or
    ``run_batch``) as the local workers, so the same metrics for the same seeds. Ray retries a
    task whose worker dies; one that raises is returned with its error."""
    from ewf_env.training.rllib import connect, require_rllib

    ray = require_rllib("--ray-address")
    connect(ray, address, 0)
    try:
        remote = ray.remote(num_cpus=1)(runner)
        pending = {remote.remote(t): t for t in tasks}
        failed = []
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1)
            for ref in done:
                task = pending.pop(ref)
                try:
                    on_result(task, ray.get(ref))
                except ray.exceptions.RayError as exc:
                    failed.append((task, f"{type(exc).__name__}: {exc}"))
        return failed
    finally:
        ray.shutdown()


class EpisodesFailed(RuntimeError):
    """Tasks that failed twice: ``failures`` is a list of (policy, seeds, error)."""

    def __init__(self, failures: list[tuple[str, list[int], str]]) -> None:
        self.failures = failures
        n = sum(len(seeds) for _, seeds, _ in failures)
        super().__init__(f"{n} episode(s) failed twice: " + "; ".join(f"{p} seeds {s}: {e}" for p, s, e in failures))


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(total: int, enabled: bool):
    if not enabled:
        return _NoBar()
    try:
        from tqdm import tqdm
    except ImportError:
        return _NoBar()
    return tqdm(total=total, desc="episodes", unit="ep")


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


def pin_models(policies: list[str]) -> dict[str, str]:
    """``{spec: model_digest}`` of the ``residual:PATH`` specs among ``policies``."""
    from baselines.learned import model_digest

    return {p: model_digest(p.partition(":")[2]) for p in policies if p.startswith("residual:")}


def changed_models(saved: dict[str, str], pins: dict[str, str]) -> list[str]:
    """The specs whose digest in a run's record (``saved``) is not their files' now."""
    return [p for p, d in saved.items() if pins.get(p) != d]


def command_name() -> str:
    """The command as typed: the console script's name (``ewf-evaluate``), else the module form."""
    name = Path(sys.argv[0]).name if sys.argv and sys.argv[0] else ""
    return "ewf-evaluate" if name.startswith("ewf-evaluate") else "python -m baselines.evaluate"


def cannot_write(exc: OSError, journal: Journal, out: Path) -> int:
    print(
        f"cannot write in {out}: {exc.strerror or exc}; {len(journal.read())} episode(s) kept in {journal.path}. "
        f"Make room, then {command_name()} --resume {out}",
        file=sys.stderr,
    )
    return 1
