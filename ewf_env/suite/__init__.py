"""The scenario suite: seeded obstacle fields in four tiers (easy, medium, hard; open: the paper's
regime), with train/test seed ranges.

    from ewf_env.suite import suite_scenario, suite_seeds
    sc = suite_scenario("hard", 100_000)            # a plain dict, loadable by load_scenario
    for seed in suite_seeds("hard", "test", 100):   # the first 100 test fields of the tier
        env = parallel_env(suite_scenario("hard", seed))

    python -m ewf_env.suite --tier hard --seed 3 --out hard3.json   # write one, print a summary
    python -m ewf_env.suite --write-assets       # regenerate assets/scenarios/*_example.json, swarm50
    python -m ewf_env.suite --fly --tier hard --split test --episodes 20   # expert success rate

**Layout.** In the path frame (x from the start toward the goal) the formation starts in its slots
around the origin, flying +x at V_ref, and its geometric centre must reach the goal at
(path_length, 0). Obstacles (vertical cylinders, rows x, y, radius) lie in the field
[0, path_length] x [-field_width / 2, field_width / 2]. The whole layout is then rotated by a
per-seed angle drawn uniformly in [-pi, pi), so that the goal direction varies and a policy cannot
learn "fly +x".

**Obstacles**, placed in this order, each by rejection sampling against :func:`is_solvable`'s rule:

1. ``gates``: pairs of obstacles straddling the path, leaving a surface gap
   g = g_min + u (W_f - g_min), u drawn from ``gate_gap`` (u < 1: a gap narrower than the
   formation's width W_f; u >= 1: wider), centred within +-W_f / 4 of the path;
2. ``near_path`` (a fraction of the remaining count): obstacles whose centre lies within
   r + W_lat / 2 of the path line, i.e. that the rigid formation would hit if it flew straight;
3. the rest uniformly in the field.

The count is ``round(density * path_length * field_width)`` (density per km^2), capped by
``max_obstacles``. A candidate that breaks the rule is redrawn up to ``TRIES`` times; after that the
obstacle is dropped, so a crowded field gets fewer obstacles instead of an endless loop (the
description string records the count placed).

**Widths.** W_lat is the formation's lateral extent (the spread of its slots across the direction of
travel). W_f = W_lat + 2 (d_safe_obstacle + uav_radius) is the narrowest gap the rigid formation
fits through without any UAV entering an obstacle's safety range; g_min = 2 (d_safe_obstacle +
uav_radius) is the narrowest gap the solvability rule allows.

**Seeds.** ``suite_scenario(tier, seed)`` uses only
``numpy.random.default_rng(numpy.random.SeedSequence([TIER_INDEX[tier], seed]))``, so a field is
reproducible from (tier, seed) alone and the same seed in two tiers gives unrelated fields. Every
tier has the same disjoint ``SPLITS``: train seeds 0..99,999 and test seeds 100,000..100,999.

**Variants.** ``VARIANTS`` are fields for a generalisation row, never trained on: ``open_large``
(open's fields with 11-16 UAVs, six more than the same seed of open) and ``medium_short_sense``
(medium's fields, sensed from 25 m instead of 50 m). Each draws from its base tier's seed stream;
``suite_scenario``, ``SuiteFieldSampler`` and the harness's ``--suite`` take them like tiers.

Modules: ``tiers`` (the tiers as data, splits), ``generate`` (fields from concrete choices),
``scenarios`` (fields from (tier, seed)), ``solvability`` (the rule), ``sampling`` (fixed-N field
streams for training), ``cli`` (``python -m ewf_env.suite``). Numpy only, except ``cli --fly``.
"""

from __future__ import annotations

from .cli import fly_expert, to_json
from .generate import generate, open_field
from .sampling import SuiteFieldSampler, suite_field_seeds, suite_fields, suite_n_uavs
from .scenarios import suite_scenario, suite_seeds, swarm_scenario
from .solvability import formation_width, is_solvable, min_gap, solvability_violations, surface_gaps
from .tiers import (
    COMMON,
    OPEN_TIER,
    SPLITS,
    SUITE_NAMES,
    SUITE_TIERS,
    TIER_INDEX,
    TIERS,
    VARIANTS,
    tier_base,
    tier_n_uavs,
    tier_spec,
)

__all__ = [
    "COMMON",
    "OPEN_TIER",
    "SPLITS",
    "SUITE_NAMES",
    "SUITE_TIERS",
    "TIERS",
    "TIER_INDEX",
    "VARIANTS",
    "SuiteFieldSampler",
    "fly_expert",
    "formation_width",
    "generate",
    "is_solvable",
    "min_gap",
    "open_field",
    "solvability_violations",
    "suite_field_seeds",
    "suite_fields",
    "suite_n_uavs",
    "suite_scenario",
    "suite_seeds",
    "surface_gaps",
    "swarm_scenario",
    "tier_base",
    "tier_n_uavs",
    "tier_spec",
    "to_json",
]
