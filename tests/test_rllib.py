"""Ray RLlib: training on a real two-node cluster, the harness fanned out over it, and bad input.

The cluster is two Ray nodes on this machine (a head and a second node, separate processes on
the loopback address, one CPU each), started with ``ray start`` in a temporary folder and
stopped (``ray stop --force``) even when a test fails. Needs the ``rllib`` extra.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("ray.rllib")

ROOT = Path(__file__).resolve().parent.parent
PY = sys.executable
RAY = str(Path(PY).with_name("ray"))
# one tiny run: 2 env runners x 1 env, 5- and 6-UAV open fields, 20 decisions per episode
TINY = [
    "--backend", "rllib", "--tier", "open", "--n-uavs", "5,6", "--envs", "1", "--n-steps", "20",
    "--batch-size", "110", "--n-epochs", "1", "--max-cycles", "100", "--action-repeat", "5",
    "--observation-frame", "body", "--k-neighbours", "9", "--reward-profile", "safety",
    "--residual-gate", "threat", "--log-std-init", "-1", "--verbose", "0",
]  # fmt: skip


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _env() -> dict[str, str]:
    # Ray nices its workers by default (on a busy 2-core machine that starves them); a loopback-only
    # test cluster needs no token (a real cluster keeps Ray's token authentication: README)
    return {
        **os.environ,
        "RAY_worker_niceness": "0",
        "RAY_USAGE_STATS_ENABLED": "0",
        "RAY_AUTH_MODE": "disabled",
        "PYTHONPATH": str(ROOT),
    }


@pytest.fixture(scope="module")
def cluster(tmp_path_factory):
    """``HOST:PORT`` of a two-node cluster (head + one worker node, 1 CPU each)."""
    port = _free_port()
    temp = Path("/tmp") / f"rayewf{port}"  # short: Ray's socket paths must fit 107 characters
    address = f"127.0.0.1:{port}"
    common = ["--num-cpus", "1", "--node-ip-address", "127.0.0.1", "--disable-usage-stats"]
    try:
        head = ["--head", "--port", str(port), "--temp-dir", str(temp), "--include-dashboard", "false"]
        subprocess.run([RAY, "start", *head, *common], check=True, capture_output=True, env=_env(), timeout=120)
        subprocess.run(
            [RAY, "start", "--address", address, *common], check=True, capture_output=True, env=_env(), timeout=120
        )
        yield address
    finally:
        subprocess.run([RAY, "stop", "--force"], capture_output=True, env=_env(), timeout=120)
        shutil.rmtree(temp, ignore_errors=True)


def _train(args: list[str], timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [PY, str(ROOT / "train.py"), *args], capture_output=True, text=True, env=_env(), timeout=timeout, cwd=ROOT
    )


def test_training_places_env_runners_on_both_nodes_and_the_harness_flies_it(cluster, tmp_path, monkeypatch):
    for key, value in _env().items():  # the harness connects from this process
        if key.startswith("RAY_"):
            monkeypatch.setenv(key, value)
    out = tmp_path / "run"
    r = _train([*TINY, "--address", cluster, "--env-runners", "2", "--timesteps", "400", "--out", str(out)])
    assert r.returncode == 0, r.stderr[-3000:]
    summary = json.loads((out / "summary.json").read_text())
    assert len(summary["runner_nodes"]) == 2  # one env runner on each node
    assert summary["agent_steps"] >= 400 and summary["iterations"] >= 1
    config = json.loads((out / "config.json").read_text())
    assert config["resolved"]["backend"] == "rllib" and config["observation"]["observation_frame"] == "body"
    assert (out / "checkpoint" / "rllib_checkpoint.json").exists()
    rows = (out / "log" / "progress.csv").read_text().splitlines()
    assert rows[0].startswith("iteration,agent_steps") and len(rows) >= 2
    assert any((out / "tb").rglob("events.out.tfevents.*"))
    assert (out / "learning_curve.png").stat().st_size > 0

    # resume continues from the checkpoint, on the same cluster
    again = _train([*TINY, "--address", cluster, "--env-runners", "2", "--timesteps", "200", "--trust-model",
                    "--resume", str(out / "checkpoint"), "--out", str(tmp_path / "resumed")])  # fmt: skip
    assert again.returncode == 0, again.stderr[-3000:]
    resumed = [line.split(",") for line in (tmp_path / "resumed" / "log" / "progress.csv").read_text().splitlines()[1:]]
    assert int(resumed[0][0]) > int(rows[-1].split(",")[0])  # iterations carry on from the checkpoint

    # the harness: the RLlib policy beside the expert, fanned out over the cluster == flown locally
    from baselines.evaluate import evaluate

    policies = ["ewf", f"rllib:{out}"]
    kw = dict(keep_trajectories=False, progress=False, trust=True)  # an RLlib checkpoint is a pickle
    local = evaluate(policies, "open", "train", 2, 95_100, workers=1, **kw)
    remote = evaluate(policies, "open", "train", 2, 95_100, workers=1, ray_address=cluster, **kw)
    strip = [{k: v for k, v in m.items() if k != "wall_s"} for m in local["episodes"]]
    assert strip == [{k: v for k, v in m.items() if k != "wall_s"} for m in remote["episodes"]]
    assert len(local["episodes"]) == 4


def test_bad_cluster_input_is_a_clear_error_and_leaves_nothing_running(cluster, tmp_path):
    import ray

    r = _train([*TINY, "--address", cluster, "--env-runners", "3", "--timesteps", "100", "--out", str(tmp_path / "a")])
    assert r.returncode != 0 and "needs 3 CPUs" in r.stderr and "has 2" in r.stderr
    port = _free_port()
    r = _train([*TINY, "--address", f"127.0.0.1:{port}", "--timesteps", "100", "--out", str(tmp_path / "b")], 120)
    assert r.returncode != 0 and "no Ray cluster there" in r.stderr
    assert not ray.is_initialized()


def test_resume_and_harness_refuse_a_run_of_another_layout(tmp_path):
    from baselines.evaluate import check_arguments
    from baselines.rllib_policy import RLlibModelPolicy
    from ewf_env.core.formation_env import EWFFormationEnv
    from ewf_env.training.config import TrainConfig
    from ewf_env.training.rllib import check_resume

    run = tmp_path / "run"
    (run / "checkpoint").mkdir(parents=True)
    (run / "checkpoint" / "rllib_checkpoint.json").write_text("{}")
    trained = {"observation_frame": "body", "k_neighbours": 9}
    (run / "config.json").write_text(json.dumps({"observation": trained, "resolved": {"backend": "rllib"}}))
    cfg = TrainConfig(backend="rllib", tier="open", n_uavs=[5], observation_frame="inertial", resume=run / "checkpoint")
    with pytest.raises(ValueError, match="observation_frame='body'"):
        check_resume(cfg)
    with pytest.raises(ValueError, match="was trained with observation_frame='body'"):
        RLlibModelPolicy(EWFFormationEnv("paper", action_mode="residual"), run)
    with pytest.raises(ValueError, match="neither an RLlib checkpoint"):
        check_arguments([f"rllib:{tmp_path}"], "open", "train", 1, 0, 1)
    with pytest.raises(ValueError, match="an RLlib checkpoint holds pickled data.*--trust-model"):
        check_arguments([f"rllib:{run}"], "open", "train", 1, 0, 1)
    good = TrainConfig(backend="rllib", tier="open", n_uavs=[5], observation_frame="body", resume=run / "checkpoint")
    with pytest.raises(ValueError, match="an RLlib checkpoint holds pickled data"):
        check_resume(good)


CONNECTORS = """
import numpy as np, ray, torch
from ray.tune.registry import register_env
from ewf_env.training import rllib as R
from ewf_env.training.config import parse_args
cfg = parse_args("--backend rllib --tier open --n-uavs 5 --envs 2 --n-steps 32 --batch-size 64 "
                 "--observation-frame body --max-cycles 300 --action-repeat 2".split())
ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
register_env(R.ENV_NAME, R.RunnerSlots(cfg.to_dict()))
runs = []
for lean in (True, False):
    conf = R.ppo_config(cfg).env_runners(num_env_runners=0, create_env_on_local_worker=True)
    if not lean:
        conf = conf.env_runners(env_to_module_connector=None, module_to_env_connector=None,
                                add_default_connectors_to_env_to_module_pipeline=True,
                                add_default_connectors_to_module_to_env_pipeline=True)
    algo = conf.build_algo()
    torch.manual_seed(0)
    runs.append([algo.env_runner.sample(num_timesteps=120, explore=e, force_reset=True) for e in (True, False)])
    algo.stop()
n = 0
def same(x, y):
    return len(x) == len(y) and all(np.array_equal(np.asarray(u), np.asarray(v)) for u, v in zip(x, y))
for a, b in zip(sum(runs[0], []), sum(runs[1], [])):
    assert same(a.get_observations(), b.get_observations()) and same(a.get_actions(), b.get_actions())
    for key in ("action_logp", "action_dist_inputs"):
        assert same(a.get_extra_model_outputs(key), b.get_extra_model_outputs(key)), key
    n += len(a)
assert n >= 200, n
print("same", n)
"""


def test_the_slot_connectors_sample_what_rllibs_default_pipelines_sample():
    # the runners' lean connectors (training/rllib_connectors.py) against RLlib's default
    # env-to-module and module-to-env pipelines: the same episodes, bit for bit, exploring or not
    out = subprocess.run([PY, "-c", CONNECTORS], capture_output=True, text=True, env=_env(), timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split()[-2] == "same"
