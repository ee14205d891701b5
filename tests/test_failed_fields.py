"""``train.py --failed-fields F --failed-share P``: training fields a policy failed, flown again in a
share P of the training episodes (``SuiteFieldSampler``'s pool, ``training.envs.failed_seeds``)."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from ewf_env.suite import SuiteFieldSampler, suite_n_uavs
from ewf_env.training.envs import failed_seeds


def test_the_pool_is_drawn_in_its_share_with_the_streams_uav_count():
    pool = [s for s in range(400) if suite_n_uavs("open", s) in (5, 6)][:12]
    sampler = SuiteFieldSampler("open", "train", n_uavs=5, stop=90_000, pool=pool, pool_share=0.5)
    assert sampler.pool == [s for s in pool if suite_n_uavs("open", s) == 5]  # the others never fit a 5-UAV slot
    drawn = [sampler.field_seed(e) for e in range(2000)]
    from_pool = np.mean([s in sampler.pool for s in drawn])
    assert 0.45 < from_pool < 0.6  # half drawn from the pool, a few more by chance from the stream
    assert all(suite_n_uavs("open", s) == 5 for s in drawn)
    assert drawn == [sampler.field_seed(e) for e in range(2000)]  # reproducible from the episode seeds
    plain = SuiteFieldSampler("open", "train", n_uavs=5, stop=90_000)
    empty = SuiteFieldSampler("open", "train", n_uavs=5, stop=90_000, pool=[], pool_share=0.5)
    assert [plain.field_seed(e) for e in range(50)] == [empty.field_seed(e) for e in range(50)]  # no pool: as before
    with pytest.raises(ValueError, match="outside the seed window"):
        SuiteFieldSampler("open", "train", n_uavs=5, stop=90_000, pool=[95_100])
    with pytest.raises(ValueError, match=r"pool_share must be in \[0, 1\]"):
        SuiteFieldSampler("open", "train", n_uavs=5, stop=90_000, pool=pool, pool_share=1.5)


def _results(folder, rows, suite="open", split="train"):
    folder.mkdir()
    (folder / "run.json").write_text(json.dumps({"suite": suite, "split": split}))
    with open(folder / "episodes.csv", "w", newline="") as f:
        w = csv.DictWriter(f, ["success", "policy", "seed"])
        w.writeheader()
        w.writerows({"success": ok, "policy": p, "seed": s} for ok, p, s in rows)
    return folder


def test_failed_seeds_reads_one_policys_failed_training_fields(tmp_path):
    good = _results(tmp_path / "good", [("True", "cbf", 3), ("False", "cbf", 7), ("False", "cbf", 1)])
    assert failed_seeds(good, "open", 90_000) == [1, 7]
    for folder, words in (
        (tmp_path / "missing", "no run.json"),
        (_results(tmp_path / "test", [("False", "cbf", 1)], split="test"), "flown on open/test"),
        (_results(tmp_path / "two", [("False", "cbf", 1), ("False", "ewf", 2)]), "holds 2 policies"),
        (_results(tmp_path / "late", [("False", "cbf", 95_100)]), "at or above --val-start 90000"),
        (_results(tmp_path / "none", [("True", "cbf", 1)]), "failed no field"),
    ):
        with pytest.raises(ValueError, match=words):
            failed_seeds(folder, "open", 90_000)
    with pytest.raises(ValueError, match="this run trains on medium/train"):
        failed_seeds(good, "medium", 90_000)


def test_a_bad_folder_is_a_usage_error(tmp_path, capsys):
    pytest.importorskip("stable_baselines3")
    from ewf_env.training.cli import main

    rc = main(["--tier", "open", "--failed-fields", str(tmp_path / "nowhere"), "--out", str(tmp_path / "run")])
    assert rc == 2 and "--failed-fields" in capsys.readouterr().err
