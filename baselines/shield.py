"""A barrier shield behind a learned residual: the command a model decides, filtered at every step
by one of the named barrier filters (``ewf_env.guidance.barrier.BARRIERS``) before the env flies it.
The shield acts on the model's observations only, like every baseline; a barrier needs no absolute
position, so body-frame models are shielded in each UAV's own frame
(``BodyObservationLayout.surroundings``).

A learned actor is a safety layer's natural client (Cheng, Orosz, Murray and Burdick, "End-to-end
safe reinforcement learning through barrier functions for safety-critical continuous control
tasks", AAAI 2019; Alshiekh et al., "Safe reinforcement learning via shielding", AAAI 2018): the
fit of a barrier teacher errs most where its teacher's barriers bind, and a barrier on its command
puts them back. Why this project ships one, and what it costs: docs/training.md, ninth look.

A model is flown shielded when its ``config.json`` says so, under ``"flight"``:
``{"shield": "cbf_gate", "action_repeat": 1}`` (the shield's barriers; how often the model decides,
overriding the ``action_repeat`` it was trained with). ``python -m baselines.shield SRC DST``
writes such a copy of a model; the harness flies it as ``residual:DST``.
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ewf_env.core.actions import residual_actions
from ewf_env.guidance.barrier import BARRIERS, barrier_command, named_barrier

FLIGHT_KEY = "flight"  # config.json: how a model is flown (not how it was trained)
FLIGHT_OPTIONS = ("shield", "action_repeat")


def flight_options(cfg: dict[str, Any], source: str | Path) -> dict[str, Any]:
    """``cfg[FLIGHT_KEY]`` checked: a dict of ``shield`` (a name of ``BARRIERS``) and
    ``action_repeat`` (an int >= 1); ``ValueError`` naming ``source`` and the field otherwise."""
    flight = cfg.get(FLIGHT_KEY, {})
    if not isinstance(flight, dict):
        raise ValueError(f"{source}: {FLIGHT_KEY!r} must be a JSON object of {', '.join(FLIGHT_OPTIONS)}")
    unknown = sorted(set(flight) - set(FLIGHT_OPTIONS))
    if unknown:
        raise ValueError(f"{source}: unknown {FLIGHT_KEY} option(s) {unknown}; allowed: {', '.join(FLIGHT_OPTIONS)}")
    shield = flight.get("shield")
    if shield is not None and shield not in BARRIERS:
        raise ValueError(f"{source}: {FLIGHT_KEY}.shield must be one of {', '.join(BARRIERS)} or null, got {shield!r}")
    repeat = flight.get("action_repeat")
    if repeat is not None and (isinstance(repeat, bool) or not isinstance(repeat, int) or not 1 <= repeat <= 10**6):
        raise ValueError(f"{source}: {FLIGHT_KEY}.action_repeat must be an integer in [1, 1000000], got {repeat!r}")
    return flight


class BarrierShield:
    """``shield(layout, obs, actions) -> actions``: residual actions (N, 2) in [-1, 1] whose command
    (the expert's in ``obs`` plus the residual) is filtered by the barriers of ``BARRIERS[name]`` on
    ``scenario``, within the residual's authority of the model's command, and clipped to [-1, 1]
    (the env's authority around its expert). The env must fly residuals ungated: a gate would
    scale the shield's correction."""

    def __init__(self, name: str, scenario) -> None:
        if scenario.residual_gate != "none":
            raise ValueError(
                f"a {name} shield needs residual_gate='none' (a gate scales what the shield flies), "
                f"got residual_gate={scenario.residual_gate!r}"
            )
        self.name = name
        self.barrier = named_barrier(name, scenario)
        self.heading_scale = float(scenario.residual_heading_scale)
        self.speed_scale = float(scenario.residual_speed_scale)
        self.v_min, self.v_max = float(scenario.v_min), float(scenario.v_max)

    def __call__(self, layout, obs: np.ndarray, actions: np.ndarray) -> np.ndarray:
        around, heading, speed = layout.surroundings(obs)
        a = np.asarray(actions, dtype=float)
        h, v = barrier_command(
            around,
            heading + self.heading_scale * a[:, 0],
            np.clip(speed + self.speed_scale * a[:, 1], self.v_min, self.v_max),
            self.barrier,
        )
        return residual_actions(h, v, heading, speed, self.heading_scale, self.speed_scale)

    def __repr__(self) -> str:
        return f"BarrierShield({self.name!r})"


def write_shielded(
    src: str | Path, dst: str | Path, shield: str | None = "cbf_gate", action_repeat: int | None = 1
) -> Path:
    """Copy the model folder of ``src`` (a ``residual:`` path) to ``dst`` with its ``config.json``
    flown with ``shield`` and ``action_repeat`` (None leaves either as trained); returns ``dst``."""
    from .learned import CONFIG_FILE, _model_file, _train_config

    folder = _model_file(Path(src)).parent
    cfg = _train_config(folder)
    if cfg.get("base") is not None:
        raise ValueError(f"{folder}: a model trained on a --base needs its run's base/; copy the run instead")
    dst = Path(dst)
    if dst.exists():
        raise FileExistsError(f"{dst} exists: choose a new folder for the shielded model")
    flight = {k: v for k, v in (("shield", shield), ("action_repeat", action_repeat)) if v is not None}
    flight_options({FLIGHT_KEY: flight}, "the shield's options")
    shutil.copytree(folder, dst)
    (dst / CONFIG_FILE).write_text(json.dumps({**cfg, FLIGHT_KEY: flight}, indent=2) + "\n", encoding="utf-8")
    return dst


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m baselines.shield", description=write_shielded.__doc__)
    ap.add_argument("src", help="a model (X.json + X.safetensors, its folder, or a shipped model's name)")
    ap.add_argument("dst", help="the new model folder")
    ap.add_argument("--shield", default="cbf_gate", choices=list(BARRIERS), help="the barriers (default cbf_gate)")
    ap.add_argument("--action-repeat", type=int, default=1, help="decide every k-th step (default 1: every step)")
    args = ap.parse_args(argv)
    if args.action_repeat < 1:
        ap.error(f"--action-repeat must be >= 1, got {args.action_repeat}")
    try:
        print(write_shielded(args.src, args.dst, args.shield, args.action_repeat))
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
