"""Actions: validation of an action dict and the action -> (heading, speed) command maps (numpy).

An action is ``a = (a_heading, a_speed)`` in [-1, 1]^2 (see ``EWFFormationEnv``):

- residual mode: theta_c = theta_expert + gate a_heading residual_heading_scale and
  V_c = clip(V_expert + gate a_speed residual_speed_scale, V_min, V_max), ``gate`` the
  ``residual_gate`` factor (1 without a gate); a zero residual is the expert bit for bit;
- absolute mode: theta_c = pi a_heading, V_c = V_min + (a_speed + 1) / 2 (V_max - V_min).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ..guidance.dynamics import wrap_angle

_REAL_KINDS = frozenset("fiu")  # numpy dtype kinds of real numbers (not bool, complex, str, bytes, object)


def _describe(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 80 else text[:77] + "..."


def _not_real(act: Any) -> bool:
    """True for an action numpy would coerce to floats silently: a bool, complex, str or bytes
    array, or such an element in a list (stacking the actions upcasts them)."""
    if type(act) is np.ndarray:
        return act.dtype.kind not in _REAL_KINDS
    return isinstance(act, (list, tuple)) and any(isinstance(x, (bool, np.bool_, str, bytes, complex)) for x in act)


def check_action(agent: str, act: Any) -> None:
    """Raise the ValueError that names what is wrong with one agent's action (none: it is 2 finite
    real numbers in [-1, 1])."""
    if isinstance(act, (str, bytes, bool, np.bool_)) or _not_real(act):
        raise ValueError(f"action of {agent} must be 2 real numbers (heading, speed) in [-1, 1], got {_describe(act)}")
    try:
        arr = np.asarray(act)
    except (TypeError, ValueError):
        arr = None
    if arr is None or arr.dtype.kind not in _REAL_KINDS:
        raise ValueError(f"action of {agent} must be 2 real numbers (heading, speed) in [-1, 1], got {_describe(act)}")
    if arr.shape != (2,):
        raise ValueError(f"action of {agent} must have shape (2,) (heading, speed), got shape {arr.shape}")
    arr = arr.astype(float)
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"action of {agent} must be finite, got {arr.tolist()}")
    if np.any(np.abs(arr) > 1.0 + 1e-6):
        raise ValueError(f"action of {agent} must lie in [-1, 1] (the action space), got {arr.tolist()}")


def validate_actions(actions: Any, agents: Sequence[str], index: Mapping[str, int], n: int) -> np.ndarray:
    """(n, 2) float actions of the live ``agents`` (rows of the others 0) from an action dict.

    Raises ``TypeError`` if ``actions`` is not a dict and ``ValueError`` naming the agent for a
    missing live agent, an unknown name, or an action that is not 2 finite real numbers in
    [-1, 1] (bools, complex numbers, strings and bytes are rejected). Actions for agents of
    ``index`` that already left (``index`` minus ``agents``) are ignored: multi-agent libraries
    that keep a fixed group (TorchRL's ``PettingZooWrapper``) send one for every agent.
    Nothing is modified, so a rejected step leaves the env as it was.
    """
    if not isinstance(actions, dict):
        raise TypeError(f"actions must be a dict {{agent: action}}, got {type(actions).__name__}")
    # fast path: the dict lists the live agents in order (what every loop here builds)
    if list(actions) != agents:
        unknown = [a for a in actions if a not in index]
        if unknown:
            raise ValueError(f"actions for unknown agent(s) {unknown}; agents are {list(index)}")
        missing = [a for a in agents if a not in actions]
        if missing:
            raise ValueError(f"missing actions for live agent(s) {missing}")
    rows = [actions[a] for a in agents]
    try:
        arr = np.array(rows)
    except (TypeError, ValueError):
        arr = None
    # one test for everything: NaN fails every comparison, inf fails the bound
    if (
        arr is None
        or arr.dtype.kind not in _REAL_KINDS
        or arr.shape != (len(agents), 2)
        or not (np.abs(arr) <= 1.0 + 1e-6).all()
        or any(map(_not_real, rows))
    ):
        for a, act in zip(agents, rows):  # slow path: name the offending agent
            check_action(a, act)
    arr = arr.astype(float)
    np.minimum(arr, 1.0, out=arr)  # the 1e-6 tolerance above, clipped away
    np.maximum(arr, -1.0, out=arr)
    if len(agents) == n:  # agents stay in possible_agents order
        return arr
    out = np.zeros((n, 2))
    out[[index[a] for a in agents]] = arr
    return out


def residual_commands(
    residual: np.ndarray,
    expert_heading: np.ndarray,
    expert_speed: np.ndarray,
    heading_scale: float,
    speed_scale: float,
    v_min: float,
    v_max: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Residual mode: (gated) residuals (N, 2) + the expert's commands -> (heading, speed) commands.
    A UAV whose heading residual is exactly 0 gets the expert's heading bit for bit (``wrap_angle``
    of ``theta + 0`` is not always ``theta`` in floating point)."""
    heading = expert_heading
    if heading_scale > 0 and residual[:, 0].any():
        heading = np.where(
            residual[:, 0] == 0.0, expert_heading, wrap_angle(expert_heading + heading_scale * residual[:, 0])
        )
    speed = np.minimum(np.maximum(expert_speed + speed_scale * residual[:, 1], v_min), v_max)
    return heading, speed


def residual_actions(
    heading: np.ndarray,
    speed: np.ndarray,
    expert_heading: np.ndarray,
    expert_speed: np.ndarray,
    heading_scale: float,
    speed_scale: float,
) -> np.ndarray:
    """Residual mode: (heading, speed) commands -> residuals (N, 2) float32 in [-1, 1] around the
    expert's commands, the inverse of ``residual_commands`` within its authority (a zero scale
    gives a zero residual)."""
    change = (wrap_angle(heading - expert_heading), speed - expert_speed)
    a = np.stack([d / s if s > 0 else np.zeros_like(d) for d, s in zip(change, (heading_scale, speed_scale))], axis=1)
    return np.clip(a, -1.0, 1.0).astype(np.float32)


def absolute_commands(action: np.ndarray, v_min: float, v_max: float) -> tuple[np.ndarray, np.ndarray]:
    """Absolute mode: normalised actions (N, 2) -> (heading, speed) commands."""
    return np.pi * action[:, 0], v_min + 0.5 * (action[:, 1] + 1.0) * (v_max - v_min)


def absolute_actions(heading: np.ndarray, speed: np.ndarray, v_min: float, v_max: float) -> np.ndarray:
    """Absolute mode: (heading, speed) commands -> normalised actions (N, 2), the inverse."""
    return np.stack([wrap_angle(heading) / np.pi, 2.0 * (speed - v_min) / (v_max - v_min) - 1.0], axis=1)


def action_deviation(action: np.ndarray, expert_action: np.ndarray | None) -> np.ndarray:
    """What the ``action`` reward term squares: the residual itself (``expert_action`` None), or
    the absolute action minus the expert's (headings +-pi apart are the same heading)."""
    if expert_action is None:
        return action
    dev = action - expert_action
    dev[:, 0] = wrap_angle(np.pi * dev[:, 0]) / np.pi
    return dev
