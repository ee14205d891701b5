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
overriding the ``action_repeat`` it was trained with). The harness (``baselines.learned``) and
training on a shielded base (``ewf_env.training.on_base``) both read it here;
``python -m baselines.shield SRC DST`` writes such a copy of a model.
"""

from __future__ import annotations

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


def flight_rate(cfg: dict[str, Any], flight: dict[str, Any]) -> int:
    """How often a model with config ``cfg`` and checked ``flight`` decides, in steps: the flight's
    ``action_repeat``, else the one it was trained with, else every step."""
    return int(flight.get("action_repeat", cfg.get("action_repeat", 1)))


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
