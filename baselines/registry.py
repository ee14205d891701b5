"""Scripted baselines by name, for the evaluation harness and the command line."""

from __future__ import annotations

from typing import Any

from ewf_env.core.expert import EWFExpert

from .barrier import BarrierFilterPolicy, GateBarrierPolicy, TightBarrierPolicy
from .base import ObservationPolicy
from .orca import OrcaPolicy
from .potential_field import PotentialFieldPolicy
from .safety_filter import SafetyFilterPolicy
from .scripted import ConstantWeightPolicy, FormationOnlyPolicy, ModeSwitchPolicy

POLICIES: dict[str, type[ObservationPolicy]] = {
    "ewf": EWFExpert,
    "constant": ConstantWeightPolicy,
    "switch": ModeSwitchPolicy,
    "formation": FormationOnlyPolicy,
    "apf": PotentialFieldPolicy,
    "filter": SafetyFilterPolicy,
    "cbf": BarrierFilterPolicy,
    "cbf_tight": TightBarrierPolicy,
    "cbf_gate": GateBarrierPolicy,
    "orca": OrcaPolicy,
}


def make_policy(name: str, env, **params: Any) -> ObservationPolicy:
    """``POLICIES[name](env, **params)``; an unknown name raises ``KeyError`` listing the valid ones.

    The trained residual policy is not listed (it needs a model path and a residual-mode env):
    build it with ``ResidualModelPolicy(env, path)``.
    """
    try:
        cls = POLICIES[name]
    except (KeyError, TypeError):
        raise KeyError(f"unknown policy {name!r}; valid names are {', '.join(POLICIES)}") from None
    return cls(env, **params)
