"""Faults and hostile files: what the harness and train.py keep when killed or interrupted, and
that no model, statistics or checkpoint file runs code unless trusted (issue 22)."""

from __future__ import annotations

import base64
import json
import os
import pickle
import signal
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HARNESS = [sys.executable, "-m", "baselines.evaluate", "--no-progress"]
RUN = ["--policies", "ewf,filter", "--suite", "easy", "--episodes", "4", "--batch", "1"]


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _wait_for_lines(path: Path, n: int, proc: subprocess.Popen, timeout: float = 300) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.exists() and path.read_text().count("\n") >= n:
            return
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    raise AssertionError(f"{path}: fewer than {n} lines after {timeout} s")


def _start(out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*HARNESS, *RUN, "--workers", "2", "--out", str(out), *extra],
        cwd=ROOT,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.fixture(scope="module")
def reference(tmp_path_factory) -> dict:
    out = tmp_path_factory.mktemp("reference")
    subprocess.run([*HARNESS, *RUN, "--workers", "2", "--out", str(out)], cwd=ROOT, check=True, capture_output=True)
    return json.loads((out / "results.json").read_text())


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_an_interrupted_harness_stops_in_seconds_and_resumes_to_the_same_tables(tmp_path, reference, sig):
    out = tmp_path / "run"
    proc = _start(out)
    _wait_for_lines(out / "episodes.jsonl", 1, proc)
    workers = _children(proc.pid)
    assert workers
    t0 = time.monotonic()
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=30)
    assert time.monotonic() - t0 < 10, "the harness took more than 10 s to stop"
    assert proc.returncode == (143 if sig == signal.SIGTERM else 130), err
    assert "--resume" in err and "Traceback" not in err
    time.sleep(0.5)
    assert not [w for w in workers if _alive(w)], "workers left behind"
    kept = (out / "episodes.jsonl").read_text().count("\n")
    assert 1 <= kept < 8 and not (out / "results.json").exists()
    done = subprocess.run([*HARNESS, "--resume", str(out)], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert json.loads((out / "results.json").read_text()) == reference
    assert (out / "episodes.jsonl").read_text().count("\n") == 8  # the kept ones were not flown again


def test_a_killed_worker_is_retried_and_the_tables_are_whole(tmp_path, reference):
    out = tmp_path / "run"
    proc = _start(out)
    _wait_for_lines(out / "episodes.jsonl", 1, proc)
    os.kill(_children(proc.pid)[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=600)
    assert proc.returncode == 0, err
    assert json.loads((out / "results.json").read_text()) == reference


def test_workers_die_with_a_killed_harness(tmp_path):
    proc = _start(tmp_path / "run")
    _wait_for_lines(tmp_path / "run" / "episodes.jsonl", 1, proc)
    workers = _children(proc.pid)
    proc.kill()
    proc.communicate()
    t0 = time.monotonic()
    while [w for w in workers if _alive(w)] and time.monotonic() - t0 < 5:
        time.sleep(0.05)
    assert not [w for w in workers if _alive(w)], "SIGKILL of the harness left its workers running"
    lines = (tmp_path / "run" / "episodes.jsonl").read_text().splitlines()
    assert lines and all(json.loads(line)["metrics"] for line in lines)  # whole lines only


def test_a_torn_journal_line_is_dropped_and_flown_again(tmp_path):
    from baselines.runs import Journal

    j = Journal(tmp_path / "episodes.jsonl")
    j.append([("ewf", 1, {"success": True}), ("ewf", 2, {"success": False})])
    with open(j.path, "a") as fh:
        fh.write('{"policy": "ewf", "seed": 3, "metr')  # killed mid-write
    assert set(j.read()) == {("ewf", 1), ("ewf", 2)}
    j.append([("ewf", 3, {"success": True})])
    assert set(j.read()) == {("ewf", 1), ("ewf", 2), ("ewf", 3)}
    j.path.write_text("not json\n")
    with pytest.raises(ValueError, match="episodes.jsonl:1: not an episode line"):
        j.read()


def test_resume_refuses_changed_arguments_and_a_folder_without_a_run(tmp_path):
    for argv, words in (
        (["--resume", str(tmp_path), "--suite", "hard"], "takes --suite from run.json"),
        (["--resume", str(tmp_path)], "is not a harness run's record"),
    ):
        r = subprocess.run([*HARNESS, *argv], cwd=ROOT, capture_output=True, text=True)
        assert r.returncode == 2 and words in r.stderr and "Traceback" not in r.stderr, r.stderr


# -- hostile files --------------------------------------------------------------------------------------
class _Payload:
    """Unpickling it creates the file ``marker``: code that ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def _hostile_run(tmp_path: Path, marker: Path) -> Path:
    """A run folder of ewf-env 0.4's formats whose model.zip and vecnormalize.pkl run code."""
    pytest.importorskip("stable_baselines3")
    from test_training_files import HARD_MODEL, _sb3_files

    from ewf_env.core.formation_env import EWFFormationEnv

    folder = tmp_path / "hostile"
    folder.mkdir()
    env = EWFFormationEnv("hard_example", action_mode="residual")
    _sb3_files(folder, env.layout.size)
    env.close()
    (folder / "config.json").write_text((HARD_MODEL / "config.json").read_text())
    with zipfile.ZipFile(folder / "model.zip") as z:
        parts = {n: z.read(n) for n in z.namelist()}
    data = json.loads(parts["data"])
    data["observation_space"][":serialized:"] = base64.b64encode(pickle.dumps(_Payload(marker))).decode()
    parts["data"] = json.dumps(data).encode()
    with zipfile.ZipFile(folder / "model.zip", "w") as z:
        for n, b in parts.items():
            z.writestr(n, b)
    (folder / "vecnormalize.pkl").write_bytes(pickle.dumps(_Payload(marker)))
    return folder


def test_hostile_model_and_pickle_run_nothing_by_default(tmp_path):
    from baselines.learned import ResidualModelPolicy
    from ewf_env.core.formation_env import EWFFormationEnv
    from ewf_env.training.files import UntrustedFileError

    marker = tmp_path / "code_ran"
    folder = _hostile_run(tmp_path, marker)
    env = EWFFormationEnv("hard_example", action_mode="residual")
    with pytest.raises(UntrustedFileError, match="model.zip"):
        ResidualModelPolicy(env, folder)
    from ewf_env.training.stats import read_stats

    with pytest.raises(UntrustedFileError, match="vecnormalize.pkl"):
        read_stats(folder / "vecnormalize.pkl")
    r = subprocess.run(
        [
            *HARNESS,
            "--policies",
            f"residual:{folder}",
            "--suite",
            "hard",
            "--episodes",
            "1",
            "--out",
            str(tmp_path / "o"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert r.returncode == 2 and "holds pickled data" in r.stderr and "--trust-model" in r.stderr, r.stderr
    r = subprocess.run(
        [sys.executable, "train.py", "--resume", str(folder), "--timesteps", "10"],
        cwd=ROOT,
        capture_output=True,
        text=True,
    )
    assert r.returncode != 0 and "holds pickled data" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not marker.exists(), "untrusted code ran"
    with pytest.warns(UserWarning), pytest.raises(ValueError):  # trusted: the payload runs (the test can fail)
        ResidualModelPolicy(env, folder, trust=True)
    env.close()
    assert marker.exists()


# -- train.py -------------------------------------------------------------------------------------------
TRAIN = [sys.executable, "train.py", "--tier", "easy", "--n-uavs", "3", "--max-cycles", "60", "--envs", "2",
         "--n-steps", "32", "--batch-size", "64", "--n-epochs", "1", "--eval-freq", "0", "--checkpoint-freq", "0",
         "--verbose", "0", "--no-progress-bar"]  # fmt: skip


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_train_saves_the_run_on_a_signal_and_resume_finishes_it(tmp_path, sig):
    out = tmp_path / "run"
    proc = subprocess.Popen([*TRAIN, "--timesteps", "10000000", "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    t0 = time.monotonic()
    while not (out / "log" / "progress.csv").exists() or (out / "log" / "progress.csv").stat().st_size == 0:
        assert proc.poll() is None and time.monotonic() - t0 < 300, proc.communicate()
        time.sleep(0.1)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    summary = json.loads((out / "summary.json").read_text())
    assert summary["stopped_by"] == signal.Signals(sig).name
    trained = json.loads((out / "model.json").read_text())["num_timesteps"]
    assert 0 < trained < 10_000_000 and (out / "vecnormalize.json").exists()
    r = subprocess.run([*TRAIN[:2], "--resume", str(out), "--timesteps", str(trained + 300)], cwd=ROOT,
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "model.json").read_text())["num_timesteps"] >= trained + 300
    assert json.loads((out / "config.json").read_text())["timesteps"] == 10_000_000  # the record kept


@pytest.fixture
def small_disk(tmp_path):
    """A 1 MiB tmpfs (root only; skipped where mounting is not allowed)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if subprocess.run(["mount", "-t", "tmpfs", "-o", "size=1m", "tmpfs", str(mnt)], capture_output=True).returncode:
        pytest.skip("cannot mount a tmpfs here")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


def test_a_full_disk_keeps_every_finished_episode_and_no_torn_file(small_disk, reference):
    filler = small_disk / "filler"
    filler.write_bytes(b"\0" * (1024 * 1024 - 40 * 1024))  # 40 kB left: the journal fits, the figures do not
    out = small_disk / "run"
    r = subprocess.run([*HARNESS, *RUN, "--workers", "2", "--out", str(out)], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 1 and "cannot write in" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not list(out.glob(".*tmp*")), "a temporary file left behind"
    for name in ("results.json", "results.md"):  # whole, or not there
        if (out / name).exists():
            assert (out / name).read_text().endswith("\n" if name == "results.md" else "}")
    filler.unlink()
    r = subprocess.run([*HARNESS, "--resume", str(out)], cwd=ROOT, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads((out / "results.json").read_text()) == reference


def test_train_killed_with_sigkill_resumes_from_its_last_update(tmp_path):
    out = tmp_path / "run"
    proc = subprocess.Popen([*TRAIN, "--timesteps", "10000000", "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)  # fmt: skip
    t0 = time.monotonic()
    while len(list((out / "last").glob("*/model.json"))) < 1 or time.monotonic() - t0 < 5:
        assert proc.poll() is None and time.monotonic() - t0 < 300, proc.communicate()
        time.sleep(0.1)
    proc.kill()  # no handler runs: only what was written after each update is left
    proc.communicate()
    assert not (out / "model.json").exists()
    last = max(int(p.parent.name) for p in (out / "last").glob("*/model.json"))
    r = subprocess.run([*TRAIN[:2], "--resume", str(out), "--timesteps", str(last + 300)], cwd=ROOT,
                       capture_output=True, text=True)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert (out / f"config_from{last}.json").exists()  # it went on from the last update, not from 0
    assert json.loads((out / "model.json").read_text())["num_timesteps"] >= last + 300


def test_a_large_model_flies_on_forked_workers(tmp_path):
    # the main process loads the model before forking its workers: a 256x256 layer's copy ran on
    # torch's OpenMP pool there, and every forked worker then hung at its first torch operation
    run = tmp_path / "run"
    subprocess.run([*TRAIN, "--net-arch", "256,256", "--timesteps", "64", "--out", str(run)], cwd=ROOT, check=True,
                   capture_output=True, timeout=300)  # fmt: skip
    flags = ["--policies", f"residual:{run}", "--suite", "easy", "--episodes", "2", "--workers", "2"]
    r = subprocess.run([*HARNESS, *flags, "--out", str(tmp_path / "ev")], cwd=ROOT, capture_output=True, text=True,
                       timeout=120)  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert len((tmp_path / "ev" / "episodes.jsonl").read_text().splitlines()) == 2


# -- a model replaced mid-run ------------------------------------------------------------------------
def _model_copy(tmp_path: Path) -> Path:
    import shutil

    folder = tmp_path / "model"
    shutil.copytree(ROOT / "assets" / "models" / "recommended", folder)
    return folder


def test_model_digest_covers_every_file_a_model_is_flown_from(tmp_path):
    from baselines.learned import model_digest, model_files

    folder = _model_copy(tmp_path)
    assert {p.name for p in model_files(folder)} == {"model.json", "model.safetensors", "config.json",
                                                     "vecnormalize.json"}  # fmt: skip
    before = model_digest(folder)
    assert model_digest(folder / "model.json") == before  # the same model however it is named
    for name in ("model.safetensors", "vecnormalize.json", "config.json"):
        f = folder / name
        data = f.read_bytes()
        f.write_bytes(data.replace(b"0", b"1", 1))
        assert model_digest(folder) != before, name
        f.write_bytes(data)
    assert model_digest(folder) == before


def test_a_task_refuses_a_model_replaced_after_the_run_pinned_it(tmp_path):
    from baselines.evaluate import run_batch, run_one
    from baselines.learned import ModelChangedError, model_digest

    folder = _model_copy(tmp_path)
    spec, pin = f"residual:{folder}", model_digest(folder)
    assert run_one((spec, "easy", 0, False, pin))[1] == 0  # unchanged: it flies
    stats = json.loads((folder / "vecnormalize.json").read_text())
    (folder / "vecnormalize.json").write_text(json.dumps({**stats, "clip_obs": 5.0}))  # replaced by another run's
    for task, runner in (((spec, "easy", 0, False, pin), run_one), ((spec, "easy", [0, 1], 2, False, pin), run_batch)):
        with pytest.raises(ModelChangedError, match="changed after the run started"):
            runner(task)


def test_resume_refuses_a_run_whose_model_changed(tmp_path):
    folder = _model_copy(tmp_path)
    out = tmp_path / "ev"
    flags = ["--policies", f"residual:{folder}", "--suite", "easy", "--episodes", "1", "--workers", "1"]
    r = subprocess.run([*HARNESS, *flags, "--out", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    record = json.loads((out / "run.json").read_text())
    assert list(record["models"]) == [f"residual:{folder}"]
    r = subprocess.run([*HARNESS, "--resume", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr  # the same model: resumes (nothing left to fly)
    cfg = folder / "config.json"
    cfg.write_text(cfg.read_text() + "\n")  # the same options, other bytes: another model for the pin
    r = subprocess.run([*HARNESS, "--resume", str(out)], cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "changed since the run started" in r.stderr and "Traceback" not in r.stderr, r.stderr
