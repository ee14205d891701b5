"""The benchmark script's set-up (not its timings: speed targets live in benchmarks/, measured)."""

from __future__ import annotations

import importlib.util
import sys
import types
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent


def _bench():
    spec = importlib.util.spec_from_file_location("bench_step", ROOT / "benchmarks" / "bench_step.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.mark.parametrize(
    "names, expected",
    [
        (("simple_spread_v4",), "simple_spread_v4"),
        (("simple_spread_v3",), "simple_spread_v3"),
        (("simple_spread_v3", "simple_spread_v4"), "simple_spread_v4"),
    ],
)
def test_mpe_simple_spread_takes_v4_or_v3(monkeypatch, names, expected):
    # mpe2 1.2.0 renamed simple_spread_v3 to _v4: the benchmark takes whichever the installed mpe2 has
    fake = types.ModuleType("mpe2")
    fake.__path__ = []
    monkeypatch.setitem(sys.modules, "mpe2", fake)
    for name in ("simple_spread_v3", "simple_spread_v4"):
        monkeypatch.delitem(sys.modules, f"mpe2.{name}", raising=False)
    for name in names:
        sub = types.ModuleType(f"mpe2.{name}")
        sub.parallel_env = lambda **kw: None
        monkeypatch.setitem(sys.modules, f"mpe2.{name}", sub)
    assert _bench().mpe_simple_spread()[0] == expected


def test_mpe_missing_or_without_simple_spread_says_so(monkeypatch):
    bench = _bench()
    monkeypatch.setitem(sys.modules, "mpe2", None)
    with pytest.raises(SystemExit, match=r"pip install 'ewf-env\[peers\]'"):
        bench.mpe_simple_spread()
    fake = types.ModuleType("mpe2")
    fake.__path__ = []
    fake.__version__ = "9.9"
    monkeypatch.setitem(sys.modules, "mpe2", fake)
    for name in ("simple_spread_v3", "simple_spread_v4"):
        monkeypatch.setitem(sys.modules, f"mpe2.{name}", None)
    with pytest.raises(SystemExit, match="neither simple_spread_v4 nor _v3"):
        bench.mpe_simple_spread()


def test_bench_field_is_solvable_and_seeded():
    from ewf_env.suite import is_solvable

    bench = _bench()
    a, b = bench.bench_field(5, 5, seed=0), bench.bench_field(5, 5, seed=0)
    assert a == b and is_solvable(a) and len(a["obstacles"]) == 5
    assert np.asarray(a["start_positions"]).shape == (5, 2)
