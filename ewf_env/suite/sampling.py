"""Streams of suite fields with a fixed number of UAVs (for training, where a VecEnv's slot count
cannot change): seeds are skipped, fields never altered."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

from .scenarios import suite_scenario
from .tiers import SPLITS, TIER_INDEX, tier_base, tier_n_uavs


def suite_n_uavs(tier: str, seed: int) -> int:
    """The number of UAVs of ``suite_scenario(tier, seed)``, without generating the field.

    ``suite_scenario`` draws N first from ``default_rng(SeedSequence([TIER_INDEX[tier_base(tier)],
    seed]))`` (a variant draws from its base's stream); this repeats that one draw (a test checks
    it against ``suite_scenario``)."""
    lo, hi = tier_n_uavs(tier)
    rng = np.random.default_rng(np.random.SeedSequence([TIER_INDEX[tier_base(tier)], int(seed)]))
    return int(rng.integers(lo, hi + 1))


def _window(split: str, start: int, stop: int | None) -> range:
    seeds = SPLITS[split]
    stop = seeds.stop if stop is None else stop
    if not (seeds.start <= start < stop <= seeds.stop):
        raise ValueError(
            f"seed window {start}..{stop - 1} is not inside split {split!r} ({seeds.start}..{seeds.stop - 1})"
        )
    return range(start, stop)


def _as_counts(n_uavs: int | Iterable[int] | None) -> frozenset[int] | None:
    if n_uavs is None:
        return None
    return frozenset([int(n_uavs)] if isinstance(n_uavs, (int, np.integer)) else (int(n) for n in n_uavs))


def suite_field_seeds(
    tier: str,
    split: str,
    n_uavs: int | Iterable[int] | None = None,
    n: int | None = None,
    start: int | None = None,
    stop: int | None = None,
) -> list[int]:
    """Seeds of ``split`` in ``[start, stop)`` (default: the whole split), in order, whose suite
    field has ``n_uavs`` UAVs (an int or a set; None: any), at most ``n`` of them."""
    counts = _as_counts(n_uavs)
    window = _window(split, SPLITS[split].start if start is None else start, stop)
    out: list[int] = []
    for seed in window:
        if counts is None or suite_n_uavs(tier, seed) in counts:
            out.append(seed)
            if n is not None and len(out) >= n:
                break
    if n is not None and len(out) < n:
        raise ValueError(
            f"only {len(out)} fields of {tier}/{split} in {window.start}..{window.stop - 1} "
            f"have {sorted(counts or [])} UAVs; asked for {n}"
        )
    return out


def suite_fields(
    tier: str,
    split: str,
    n_uavs: int | Iterable[int] | None = None,
    n: int = 1,
    start: int | None = None,
    stop: int | None = None,
) -> list[dict[str, Any]]:
    """The first ``n`` suite scenarios (dicts) of ``split`` in ``[start, stop)`` with ``n_uavs`` UAVs.

    The UAV count is "forced" by skipping seeds, not by changing the generator: ``suite_scenario``
    draws N first and the rest of the field from the same stream, so overriding N would give a
    field that is not in the suite. Each returned field is exactly ``suite_scenario(tier, seed)``
    (its ``name`` is ``"{tier}_{seed}"``); with N uniform over the tier's range, about one seed in
    ``hi - lo + 1`` qualifies (1 in 13 for the hard tier: ~7,700 of the 100,000 train seeds)."""
    return [suite_scenario(tier, s) for s in suite_field_seeds(tier, split, n_uavs, n, start, stop)]


class SuiteFieldSampler:
    """``scenario_fn(episode_seed) -> scenario dict``: a random suite field of a fixed-N stream.

    Draws seeds uniformly from ``split[start:stop]`` with ``default_rng(episode_seed)`` and keeps
    the first whose field has ``n_uavs`` UAVs (an int, a set of ints, or None for any), so the
    field stream is reproducible from the episode seeds and never leaves the window. With a
    ``pool`` of seeds (inside the window), a share ``pool_share`` of the episodes flies one of
    those with the stream's UAV count instead (``train.py --failed-fields``: the fields a base
    failed, drawn again). ``overrides`` (e.g. ``max_cycles``) are applied to every field.
    Picklable (for ``SubprocAgentVecEnv``)."""

    def __init__(
        self,
        tier: str,
        split: str = "train",
        n_uavs: int | Iterable[int] | None = None,
        start: int | None = None,
        stop: int | None = None,
        pool: Iterable[int] = (),
        pool_share: float = 0.0,
        **overrides: Any,
    ) -> None:
        tier_base(tier)  # raises naming the tiers and variants
        self.tier, self.split = tier, split
        self.counts = _as_counts(n_uavs)
        self.window = _window(split, SPLITS[split].start if start is None else start, stop)
        self.overrides = overrides
        lo, hi = tier_n_uavs(tier)
        if self.counts is not None and not self.counts & set(range(lo, hi + 1)):
            raise ValueError(f"tier {tier!r} draws {lo}..{hi} UAVs; n_uavs={sorted(self.counts)} never occurs")
        pool = sorted({int(s) for s in pool})
        outside = [s for s in pool if s not in self.window]
        if outside:
            raise ValueError(
                f"pool seeds {outside[:3]} are outside the seed window {self.window.start}..{self.window.stop - 1}"
            )
        if not 0.0 <= pool_share <= 1.0:
            raise ValueError(f"pool_share must be in [0, 1], got {pool_share!r}")
        self.pool = [s for s in pool if self.counts is None or suite_n_uavs(tier, s) in self.counts]
        self.pool_share = float(pool_share)
        self.last_seed: int | None = None

    def field_seed(self, episode_seed: int) -> int:
        rng = np.random.default_rng(int(episode_seed))
        if self.pool and rng.random() < self.pool_share:
            return self.pool[int(rng.integers(len(self.pool)))]
        for _ in range(100_000):
            seed = int(rng.integers(self.window.start, self.window.stop))
            if self.counts is None or suite_n_uavs(self.tier, seed) in self.counts:
                return seed
        raise RuntimeError(f"no field with {sorted(self.counts)} UAVs found in {self.window}")

    def __call__(self, episode_seed: int) -> dict[str, Any]:
        self.last_seed = self.field_seed(episode_seed)
        sc = suite_scenario(self.tier, self.last_seed)
        sc.update(self.overrides)
        return sc

    def __repr__(self) -> str:
        n = "any" if self.counts is None else sorted(self.counts)
        return (
            f"SuiteFieldSampler({self.tier!r}, {self.split!r}, n_uavs={n}, seeds "
            f"{self.window.start}..{self.window.stop - 1})"
        )
