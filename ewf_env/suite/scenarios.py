"""Suite fields from (tier, seed): the one place a tier's ranges are drawn."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .generate import generate, open_field
from .tiers import SPLITS, SWARM_STREAM, TIER_INDEX, VARIANTS, tier_base, tier_spec


def suite_scenario(tier: str, seed: int) -> dict[str, Any]:
    """The scenario of ``tier`` (a tier or a variant) for ``seed``: a plain dict, reproducible from
    (tier, seed) alone."""
    spec = tier_spec(tier)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    sc = _drawn(tier, spec, int(seed))
    fly = VARIANTS[tier]["fly"] if tier in VARIANTS else {}
    if fly:
        changed = ", ".join(f"{k} {v:g} (the base's {sc[k]:g})" for k, v in fly.items())
        sc.update(fly)
        sc["description"] += f" Variant {tier}: {changed}."
    return sc


def _drawn(tier: str, spec: dict[str, Any], seed: int) -> dict[str, Any]:
    base = tier_base(tier)
    rng = np.random.default_rng(np.random.SeedSequence([TIER_INDEX[base], seed]))
    n = int(rng.integers(spec["n_uavs"][0], spec["n_uavs"][1] + 1))
    if base == "open":
        count = int(rng.integers(spec["n_obstacles"][0], spec["n_obstacles"][1] + 1))
        return open_field(rng, n, count, float(rng.uniform(-math.pi, math.pi)), name=f"{tier}_{seed}")
    shape = spec["shapes"][int(rng.integers(len(spec["shapes"])))]
    spacing = float(rng.uniform(*spec["spacing"]))
    length = float(rng.uniform(*spec["path_length"]))
    density = float(rng.uniform(*spec["density"]))
    count = min(int(round(density * length * spec["field_width"] / 1e6)), spec["max_obstacles"])
    gates = int(rng.integers(spec["gates"][0], spec["gates"][1] + 1))
    angle = float(rng.uniform(-math.pi, math.pi))
    return generate(
        rng,
        n,
        shape,
        spacing,
        length,
        spec["field_width"],
        count,
        spec["radius"],
        near_path=spec["near_path"],
        gates=gates,
        gate_gap=spec["gate_gap"],
        angle=angle,
        name=f"{tier}_{seed}",
        d_sense_obstacle=spec["d_sense_obstacle"],
    )


def suite_seeds(tier: str, split: str, episodes: int, offset: int = 0) -> list[int]:
    """``episodes`` seeds of ``split`` for ``tier``, starting ``offset`` seeds into the split."""
    tier_spec(tier)
    if split not in SPLITS:
        raise ValueError(f"split must be one of {list(SPLITS)}, got {split!r}")
    seeds = SPLITS[split]
    if episodes < 0 or offset < 0 or offset + episodes > len(seeds):
        raise ValueError(
            f"split {split!r} has {len(seeds)} seeds ({seeds.start}..{seeds.stop - 1}); "
            f"asked for {episodes} from offset {offset}"
        )
    return list(seeds[offset : offset + episodes])


def swarm_scenario(seed: int = 0) -> dict[str, Any]:
    """``assets/scenarios/swarm50.json``: 50 UAVs in a box past a modest obstacle field, +x."""
    rng = np.random.default_rng(np.random.SeedSequence([SWARM_STREAM, seed]))
    sc = generate(
        rng,
        50,
        "box",
        12.0,
        1200.0,
        600.0,
        12,
        (10.0, 20.0),
        near_path=0.25,
        name="swarm50",
        d_sense_obstacle=50.0,
        k_neighbours=6,
    )
    sc["description"] = "Scale: " + sc["description"]
    return sc
