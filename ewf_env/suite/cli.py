"""``python -m ewf_env.suite``: write a field, regenerate the shipped examples, fly the expert."""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from .scenarios import suite_scenario, suite_seeds, swarm_scenario
from .tiers import SPLITS, TIERS


def summary(sc: dict[str, Any]) -> str:
    """One line about a scenario dict."""
    return sc.get("description", sc.get("name", "scenario"))


# -- the expert check (imports the env lazily: generation needs no pybullet) -----------------------
def fly_expert(scenario: Any, seed: int = 0) -> dict[str, Any]:
    """Fly the built-in expert (zero residual) to the episode end; what happened."""
    from ..core.make import parallel_env

    env = parallel_env(scenario)
    env.reset(seed=seed)
    zero = np.zeros(2, dtype=np.float32)
    contacts = 0
    min_obst = min_uav = math.inf
    while env.agents:
        _, _, _, _, infos = env.step({a: zero for a in env.agents})
        contacts += sum(bool(i["collided_with"]) for i in infos.values())
        min_obst = min(min_obst, float(env.field.true_obstacle_distances.min(initial=math.inf)))
        min_uav = min(min_uav, float(env.field.true_uav_distances.min(initial=math.inf)))
    out = {
        "goal": bool(env.field.goal_reached),
        "contacts": contacts,
        "steps": env.field.t,
        "max_cycles": env.field.max_cycles,
        "n_uavs": env.n,
        "n_obstacles": env.scenario.n_obstacles,
        "min_obstacle_surface": min_obst,
        "min_uav_distance": min_uav,
        "success": bool(env.field.goal_reached) and contacts == 0,
    }
    env.close()
    return out


def _fly_one(args: tuple[str, int]) -> dict[str, Any]:
    tier, seed = args
    return {"tier": tier, "seed": seed, **fly_expert(suite_scenario(tier, seed))}


def _write_assets(directory: Path) -> list[Path]:
    out = []
    for tier in TIERS:
        sc = suite_scenario(tier, SPLITS["test"][0])
        sc["name"] = f"{tier}_example"
        sc["description"] = f"suite_scenario({tier!r}, {SPLITS['test'][0]}), the first test seed: " + sc["description"]
        out.append(_dump(sc, directory / f"{tier}_example.json"))
    out.append(_dump(swarm_scenario(), directory / "swarm50.json"))
    return out


def _dump(sc: dict[str, Any], path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(to_json(sc))
    return path


def to_json(sc: dict[str, Any]) -> str:
    """JSON text of a scenario dict: one field a line, one row a line for (rows, columns) arrays."""
    lines = []
    for key, value in sc.items():
        if isinstance(value, list) and value and all(isinstance(v, list) for v in value):
            rows = ",\n".join("    " + json.dumps(v) for v in value)
            text = "[\n" + rows + "\n  ]"
        else:
            text = json.dumps(value)
        lines.append(f"  {json.dumps(key)}: {text}")
    return "{\n" + ",\n".join(lines) + "\n}\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m ewf_env.suite", description=__doc__)
    parser.add_argument("--tier", choices=TIERS, default="hard")
    parser.add_argument("--seed", type=int, default=None, help="one seed >= 0 (default: the first test seed)")
    parser.add_argument("--out", type=Path, help="write the scenario JSON here")
    parser.add_argument(
        "--write-assets",
        action="store_true",
        help=f"regenerate assets/scenarios/{{{','.join(TIERS)}}}_example.json (every tier's first test "
        "seed) and swarm50.json",
    )
    parser.add_argument("--fly", action="store_true", help="fly the expert on --episodes seeds of --split")
    parser.add_argument("--split", choices=list(SPLITS), default="test")
    parser.add_argument("--episodes", type=int, default=20, help="seeds to fly, >= 1 (default 20)")
    parser.add_argument("--offset", type=int, default=0, help="first seed's index into --split, >= 0 (default 0)")
    parser.add_argument("--workers", type=int, default=1, help="processes, >= 1 (default 1)")
    args = parser.parse_args(argv)
    _check_arguments(parser, args)

    if args.write_assets:
        from ..core.scenario import SCENARIO_DIR

        for p in _write_assets(SCENARIO_DIR):
            print(p)
        return 0
    if args.fly:
        return _fly_main(args)
    seed = SPLITS["test"][0] if args.seed is None else args.seed
    sc = suite_scenario(args.tier, seed)
    if args.out is not None:
        _dump(sc, args.out)
    print(summary(sc) + (f" -> {args.out}" if args.out else ""))
    return 0


def _check_arguments(parser: argparse.ArgumentParser, args: argparse.Namespace) -> None:
    """``parser.error`` (exit 2) naming the flag, before anything is generated, written or flown."""
    if args.seed is not None and args.seed < 0:
        parser.error(f"--seed must be >= 0, got {args.seed}")
    if args.workers < 1:
        parser.error(f"--workers must be >= 1, got {args.workers}")
    seeds = SPLITS[args.split]
    split = f"split {args.split!r} has {len(seeds)} seeds ({seeds.start}..{seeds.stop - 1})"
    if not 1 <= args.episodes <= len(seeds):
        parser.error(f"--episodes must be in 1..{len(seeds)}, got {args.episodes}: {split}")
    if not 0 <= args.offset <= len(seeds) - args.episodes:
        parser.error(
            f"--offset must be in 0..{len(seeds) - args.episodes} for --episodes {args.episodes}, "
            f"got {args.offset}: {split}"
        )
    if args.out is not None:
        if args.out.is_dir():
            parser.error(f"--out {args.out} is a folder; give a .json file path")
        folder = next(p for p in args.out.parents if p.exists())  # the one that exists; the rest is made
        try:  # a file made and removed in it: it is a folder, and it takes files
            with tempfile.NamedTemporaryFile(dir=folder):
                pass
        except OSError as exc:
            parser.error(f"--out {args.out}: {folder} cannot be written ({exc.strerror or exc})")


def _fly_main(args) -> int:
    import time

    seeds = suite_seeds(args.tier, args.split, args.episodes, args.offset)
    jobs = [(args.tier, s) for s in seeds]
    t0 = time.perf_counter()
    if args.workers > 1:
        from multiprocessing import get_context

        with get_context("fork" if sys.platform.startswith("linux") else "spawn").Pool(args.workers) as pool:
            rows = pool.map(_fly_one, jobs, chunksize=1)
    else:
        rows = [_fly_one(j) for j in jobs]
    wall = time.perf_counter() - t0
    for r in rows:
        print(json.dumps(r), flush=True)
    ok = sum(r["success"] for r in rows)
    goal = sum(r["goal"] for r in rows)
    clean = sum(r["contacts"] == 0 for r in rows)
    print(
        f"{args.tier} {args.split} seeds {seeds[0]}..{seeds[-1]} ({len(rows)}): expert success "
        f"{ok}/{len(rows)} = {ok / max(len(rows), 1):.0%} (goal {goal}, no contact {clean}), "
        f"wall {wall:.1f} s with {args.workers} worker(s)",
        file=sys.stderr,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
