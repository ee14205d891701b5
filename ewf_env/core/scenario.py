"""Scenarios are data: one validated record of everything an episode needs, in typed parts.

The parts (``PARTS``): ``layout`` (``FieldLayout``, the field itself: start, formation, goal,
obstacles; the only part the fields of one batch may differ in), ``physics``, ``guidance``,
``sensors``, ``interface`` (actions, observations, the goal radius) and ``reward`` (weights).
Every field name is unique across the parts, so a field is also read, set and overridden flat.

A scenario comes from a name shipped in ``assets/scenarios/`` (package data ``ewf_env.assets``,
read with ``importlib.resources``; ``"paper"`` is the paper's Table 1), a JSON file path, a plain
dict or a ``Scenario``, each flat or by part; keyword overrides replace single fields. Every field
is checked, and a bad value raises ``ScenarioError`` naming the field and the allowed range.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..guidance.avoidance import SIDE_RULES
from ..guidance.formation import FORMATION_SHAPES
from .assets import assets_dir
from .parts import flat_fields, set_parts
from .rewards import REWARD_PROFILES
from .sensing import THREAT_ESTIMATES

SCENARIO_DIR = assets_dir() / "scenarios"  # a folder, installed or not (core.assets)
ANCHORS = ("reference", "centroid")
SENSING_MODES = ("rays", "exact")
ACTION_MODES = ("residual", "absolute")
RESIDUAL_GATES = ("none", "threat")
OBSERVATION_FRAMES = ("inertial", "body")
MAX_RAYS_PER_CALL = 16384  # pybullet's rayTestBatch limit
# Physical ranges (every shipped scenario and suite tier lies well inside): MIN_* bound what observations
# and rewards divide by; MAX_UAV_RADIUS keeps flying UAVs clear of parked ones (z = -1e4 m).
MAX_COORDINATE, MAX_LENGTH, MIN_LENGTH, MAX_UAV_RADIUS, MAX_ALTITUDE = 1.0e6, 1.0e5, 1.0e-6, 1.0e3, 1.0e4  # m
MAX_SPEED, MIN_SPEED, MIN_DT, MAX_TIME_CONSTANT = 1.0e3, 1.0e-6, 1.0e-6, 1.0e3  # m/s, m/s, s, s
MAX_HEADING, MAX_CYCLES, MAX_WEIGHT, MAX_SLOTS = 4.0 * math.pi, 10**7, 1.0e6, 64  # rad (two turns), steps, w_*, k_*
MAX_OBSTACLES, MAX_FILE_BYTES = 1000, 16 * 2**20  # per field (a reset builds a body each), scenario file size


class ScenarioError(ValueError):
    """A scenario field is missing, unknown or outside its allowed range."""


# -- a scenario's parts: every field belongs to exactly one ------------------------------------------
@dataclass
class FieldLayout:
    """The field itself, the one part the fields of a batch may differ in (``core.batch``)."""

    name: str = "custom"
    max_cycles: int = 4000
    start_positions: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    start_headings: np.ndarray | float = 0.0
    start_speeds: np.ndarray | float = 16.0
    start_jitter: float = 0.0  # uniform +- jitter (m) on start positions, drawn from the env's seed
    heading_jitter: float = 0.0  # uniform +- jitter (rad) on start headings
    formation_shape: str = "v"
    formation_spacing: float = 12.0
    v_half_angle: float = math.pi / 6
    formation_offsets: np.ndarray | None = None  # explicit (N, 2) offsets override the shape
    goal: np.ndarray = field(default_factory=lambda: np.array([900.0, 0.0]))
    obstacles: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # rows of (x, y, radius)
    ray_length: float | None = None  # None: d_sense_obstacle + the largest obstacle radius
    k_neighbours: int | None = None  # None: min(N - 1, 6); slots no UAV fills are masked


@dataclass
class Physics:
    """The UAVs as bodies: Eq. (33)'s step, limits and lags (Table 1), and their spheres."""

    dt: float = 0.02
    v_min: float = 12.0
    v_max: float = 20.0
    tau_speed: float = 0.2
    tau_heading: float = 0.2
    uav_radius: float = 1.0  # contact sphere
    altitude: float = 10.0


@dataclass
class Guidance:
    """The EWF law's constants (Sec. 2-4, Table 1)."""

    v_ref: float = 16.0
    look_ahead: float = 20.0  # K (docs/paper_readings.md)
    case22_angle: float = 0.2  # e (docs/paper_readings.md)
    e_g: float = 0.5
    anchor: str = "reference"
    side_rule: str = "relative"
    d_safe_uav: float = 5.0
    d_sense_uav: float = 12.0
    d_safe_obstacle: float = 30.0
    d_sense_obstacle: float = 80.0


@dataclass
class Sensors:
    """What a UAV hears and sees: the communication link and the rays."""

    comm_range: float | None = None  # None: every UAV hears every other
    sensing: str = "rays"
    n_rays: int = 32
    threat_estimate: str = "fit"  # how ray hits become a threat point, see ewf_env.core.sensing
    k_obstacles: int = 4


@dataclass
class Interface:
    """What a learner does and sees, and when a field is reached."""

    action_mode: str = "residual"
    residual_heading_scale: float = math.pi / 4
    residual_speed_scale: float = 2.0
    residual_gate: str = "none"  # "threat": the residual is multiplied by (1 - E_uav)
    observation_frame: str = "inertial"  # "body": egocentric, O(1)-scaled, with closest approach
    goal_radius: float = 10.0


@dataclass
class RewardWeights:
    """The reward terms' weights: a profile gives every weight left at None its default
    (``ewf_env.core.rewards``)."""

    reward_profile: str = "default"
    w_formation: float | None = None
    w_uav_safety: float | None = None
    w_obstacle_safety: float | None = None
    w_intrusion: float | None = None
    w_entry: float | None = None
    w_closest_approach: float | None = None
    w_collision: float | None = None
    w_progress: float | None = None
    w_action: float | None = None
    w_goal: float | None = None


PARTS = {
    "layout": FieldLayout,
    "physics": Physics,
    "guidance": Guidance,
    "sensors": Sensors,
    "interface": Interface,
    "reward": RewardWeights,
}
PART_OF = {f.name: part for part, cls in PARTS.items() for f in dataclasses.fields(cls)}  # flat name -> part
FIELD_NAMES = tuple(PART_OF)
LAYOUT_FIELDS = frozenset(f.name for f in dataclasses.fields(FieldLayout))


@dataclass(init=False)
class Scenario:
    """Every parameter of an episode, in six typed parts. Distances in m, speeds in m/s, angles in
    rad, times in s.

    Each field is read and set flat too (``sc.d_safe_uav`` is ``sc.guidance.d_safe_uav``), and
    ``Scenario(...)``, ``load_scenario`` and scenario files take flat fields (or a part as a dict:
    ``{"guidance": {"look_ahead": 25}}``). Obstacle ranges are measured from the UAV centre to the
    obstacle *surface*; UAV ranges are centre to centre. The ``paper`` scenario picks obstacle radii
    and ranges so that the paper's centre-distance ranges (50 m / 100 m) hold: radius 20 m, safety
    30 m, sensing 80 m.
    """

    layout: FieldLayout
    physics: Physics
    guidance: Guidance
    sensors: Sensors
    interface: Interface
    reward: RewardWeights

    def __init__(self, **fields: Any) -> None:
        set_parts(self, PARTS, fields, ScenarioError, "scenario field")

    def __copy__(self) -> Scenario:  # a copy's fields are its own, as they were when Scenario was flat
        out = Scenario(**{part: copy.copy(getattr(self, part)) for part in PARTS})
        out.__dict__.update({k: copy.copy(v) for k, v in self.__dict__.items() if k not in PARTS})
        return out

    @property
    def n_uavs(self) -> int:
        return int(self.start_positions.shape[0])

    @property
    def n_obstacles(self) -> int:
        return int(self.obstacles.shape[0])

    @property
    def rays_reach(self) -> float:
        """Ray length. Sensing range plus the largest radius, so that an obstacle whose surface
        just enters the sensing range is hit by more than its one head-on ray."""
        if self.ray_length is not None:
            return self.ray_length
        return self.d_sense_obstacle + float(self.obstacles[:, 2].max(initial=0.0))

    @property
    def neighbours(self) -> int:
        if self.k_neighbours is None:
            return min(self.n_uavs - 1, 6)
        return self.k_neighbours

    @property
    def profile_weights(self) -> set[str]:
        """The ``w_*`` fields that took their value from ``reward_profile`` (not set explicitly)."""
        if "_profile_weights" not in self.__dict__:
            self.__dict__["_profile_weights"] = set()
        return self.__dict__["_profile_weights"]

    def to_dict(self) -> dict[str, Any]:
        """Every field, flat; weights that come from the profile as None, so that a changed
        ``reward_profile`` applies to them when the dict is loaded again."""
        out = {}
        for name in FIELD_NAMES:
            v = getattr(self, name)
            out[name] = v.tolist() if isinstance(v, np.ndarray) else v
        for name in self.profile_weights:
            out[name] = None
        return out


flat_fields(Scenario, PART_OF)


def _fail(name: str, allowed: str, value: Any) -> None:
    try:
        text = repr(value)
    except ValueError:  # an int of more than sys.get_int_max_str_digits() digits
        text = f"<a {type(value).__name__} too large to print>"
    raise ScenarioError(f"scenario field {name!r} must be {allowed}, got {text[:200]}{'...' * (len(text) > 200)}")


def _numeric(value: Any) -> bool:
    """True for a real number (not a bool) or a (nested) list, tuple or array of them."""
    todo = [value]
    while todo:
        v = todo.pop()
        if isinstance(v, (list, tuple)) or isinstance(v, np.ndarray) and v.dtype.kind not in "iuf":
            todo.extend(v.ravel().tolist() if isinstance(v, np.ndarray) else v)
        elif isinstance(v, (bool, np.bool_)) or not isinstance(v, (int, float, np.integer, np.floating, np.ndarray)):
            return False  # (a numeric array passes)
    return True


def _array(
    name: str, value: Any, shape: tuple[int | None, ...] | None, lo: Any = None, hi: Any = None, what: str = ""
) -> np.ndarray:
    """``value`` as a finite float array of ``shape`` (None: any), with entries in [lo, hi] (scalars,
    or one per column) when given: ``what`` (and scalar bounds) word that range in the message."""
    kind = "a numeric array" + ("" if shape is None else f" of shape {shape}")
    allowed = f"{what} in [{lo:g}, {hi:g}]" if np.ndim(lo) == 0 and lo is not None else what
    if not _numeric(value):
        _fail(name, kind, value)
    try:
        arr = np.asarray(value, dtype=float)
    except OverflowError:  # an integer beyond float range
        _fail(name, allowed or "finite", value)
    except (TypeError, ValueError):  # ragged
        _fail(name, kind, value)
    if shape is not None and arr.ndim == 1 and len(shape) == 2 and arr.size == 0:
        arr = arr.reshape(0, shape[1])
    if shape is not None and not (arr.ndim == len(shape) and all(s in (None, a) for s, a in zip(shape, arr.shape))):
        _fail(name, f"an array of shape {shape} (None = any)", arr.shape)
    if not np.all(np.isfinite(arr)):
        _fail(name, "finite (no NaN or inf)", value)
    if lo is not None and (bad := (arr < lo) | (arr > hi)).any():  # show the rows (or entries) outside
        _fail(name, allowed, arr[bad.any(axis=-1)].tolist() if arr.ndim == 2 else arr[bad].tolist())
    return arr


def _number(
    sc: Scenario,
    name: str,
    lo: float | None = None,
    hi: float | None = None,
    lo_open: bool = False,
    hi_open: bool = False,
    integer: bool = False,
) -> None:
    v = getattr(sc, name)
    if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
        _fail(name, "a number", v)
    lo_txt = "(-inf" if lo is None else ("(" if lo_open else "[") + f"{lo:g}"
    hi_txt = "inf)" if hi is None else f"{hi:g}" + (")" if hi_open else "]")
    allowed = ("an integer " if integer else "") + f"in {lo_txt}, {hi_txt}"
    fv = float(v) if abs(v) <= 1e308 else math.inf  # NaN, inf or an integer beyond float range: inf
    if integer and math.isfinite(fv) and int(v) != v:
        _fail(name, "an integer", v)
    bad = not math.isfinite(fv)
    bad |= lo is not None and (v <= lo if lo_open else v < lo)
    bad |= hi is not None and (v >= hi if hi_open else v > hi)
    if bad:
        _fail(name, allowed, v)
    setattr(sc, name, int(v) if integer else fv)


def _choice(sc: Scenario, name: str, options: tuple[str, ...]) -> None:
    v = getattr(sc, name)
    if not isinstance(v, str) or v not in options:
        _fail(name, f"one of {options}", v)


def validate(sc: Scenario) -> Scenario:
    """Check every field in place (coercing lists to arrays) and return the scenario. Numbers must lie
    in the physical ranges above: anything else raises ``ScenarioError`` naming the field and its range."""
    if not isinstance(sc.name, str):
        _fail("name", "a string", sc.name)
    _number(sc, "dt", MIN_DT, 1.0)
    _number(sc, "max_cycles", 1, MAX_CYCLES, integer=True)
    xy = (-MAX_COORDINATE, MAX_COORDINATE, "coordinates (m)")
    sc.start_positions = _array("start_positions", sc.start_positions, (None, 2), *xy)
    n = sc.n_uavs
    if n < 1:
        _fail("start_positions", "at least one UAV position", sc.start_positions.tolist())
    _number(sc, "start_jitter", 0.0, MAX_LENGTH)
    _number(sc, "heading_jitter", 0.0, math.pi)
    _number(sc, "v_min", MIN_SPEED, MAX_SPEED)
    _number(sc, "v_max", MIN_SPEED, MAX_SPEED)
    if sc.v_min > sc.v_max:
        _fail("v_min", f"<= v_max ({sc.v_max:g})", sc.v_min)
    _number(sc, "v_ref", sc.v_min, sc.v_max)
    for name, lo, hi, what in (
        ("start_headings", -MAX_HEADING, MAX_HEADING, "angles (rad)"),
        ("start_speeds", 0.0, sc.v_max, "speeds (m/s, up to v_max)"),
    ):
        arr = np.atleast_1d(_array(name, getattr(sc, name), None, lo, hi, what))
        if arr.ndim != 1 or arr.size not in (1, n):
            _fail(name, f"a scalar or {n} values (one per UAV)", getattr(sc, name))
        setattr(sc, name, np.broadcast_to(arr, (n,)).astype(float))
    _number(sc, "tau_speed", 0.0, MAX_TIME_CONSTANT, lo_open=True)
    _number(sc, "tau_heading", 0.0, MAX_TIME_CONSTANT, lo_open=True)
    if sc.dt > min(sc.tau_speed, sc.tau_heading):
        _fail(
            "dt",
            f"<= min(tau_speed, tau_heading) = {min(sc.tau_speed, sc.tau_heading):g} "
            "(the Euler step of Eq. 33 overshoots otherwise)",
            sc.dt,
        )
    _number(sc, "uav_radius", 0.0, MAX_UAV_RADIUS, lo_open=True)
    _number(sc, "altitude", 0.0, MAX_ALTITUDE, lo_open=True)
    _choice(sc, "formation_shape", FORMATION_SHAPES)
    _number(sc, "formation_spacing", MIN_LENGTH, MAX_LENGTH)
    _number(sc, "v_half_angle", 0.0, math.pi / 2, lo_open=True, hi_open=True)
    if sc.formation_offsets is not None:
        sc.formation_offsets = _array(
            "formation_offsets", sc.formation_offsets, (n, 2), -MAX_LENGTH, MAX_LENGTH, "offsets (m)"
        )
    _number(sc, "look_ahead", MIN_LENGTH, MAX_LENGTH)
    _number(sc, "case22_angle", 0.0, math.pi / 4, lo_open=True)
    _number(sc, "e_g", 0.0, 1.0)
    _choice(sc, "anchor", ANCHORS)
    sc.goal = _array("goal", sc.goal, (2,), *xy)
    for name in ("goal_radius", "d_safe_uav", "d_sense_uav", "d_safe_obstacle", "d_sense_obstacle") + (
        () if sc.comm_range is None else ("comm_range",)
    ):
        _number(sc, name, MIN_LENGTH, MAX_LENGTH)
    if sc.d_safe_uav >= sc.d_sense_uav:
        _fail("d_safe_uav", f"< d_sense_uav ({sc.d_sense_uav:g})", sc.d_safe_uav)
    if sc.d_safe_obstacle >= sc.d_sense_obstacle:
        _fail("d_safe_obstacle", f"< d_sense_obstacle ({sc.d_sense_obstacle:g})", sc.d_safe_obstacle)
    c, r = (-MAX_COORDINATE, MAX_COORDINATE), (MIN_LENGTH, MAX_LENGTH)
    if isinstance(sc.obstacles, (list, tuple, np.ndarray)) and len(sc.obstacles) > MAX_OBSTACLES:  # before reading them
        _fail(
            "obstacles", f"at most {MAX_OBSTACLES} rows (MAX_OBSTACLES: a reset builds a body each)", len(sc.obstacles)
        )
    sc.obstacles = _array(
        "obstacles",
        sc.obstacles,
        (None, 3),
        (c[0], c[0], r[0]),
        (c[1], c[1], r[1]),
        f"rows (x, y, radius) with x, y in [{c[0]:g}, {c[1]:g}] m, radius in [{r[0]:g}, {r[1]:g}] m",
    )
    _choice(sc, "sensing", SENSING_MODES)
    _choice(sc, "threat_estimate", THREAT_ESTIMATES)
    if sc.ray_length is not None:  # the default, d_sense_obstacle + the largest radius, is <= 2 MAX_LENGTH
        _number(sc, "ray_length", sc.d_sense_obstacle, 2.0 * MAX_LENGTH)
    _number(sc, "n_rays", 3, MAX_RAYS_PER_CALL // n, integer=True)
    if sc.k_neighbours is not None:  # slots beyond N - 1 are masked padding
        _number(sc, "k_neighbours", 0, MAX_SLOTS, integer=True)
    _number(sc, "k_obstacles", 0, MAX_SLOTS, integer=True)
    _choice(sc, "side_rule", SIDE_RULES)
    _choice(sc, "action_mode", ACTION_MODES)
    if sc.action_mode == "absolute" and sc.v_min == sc.v_max:  # actions map onto [v_min, v_max]
        _fail("v_max", f"> v_min ({sc.v_min:g}) with action_mode 'absolute'", sc.v_max)
    _number(sc, "residual_heading_scale", 0.0, math.pi)
    _number(sc, "residual_speed_scale", 0.0, MAX_SPEED)
    _choice(sc, "residual_gate", RESIDUAL_GATES)
    _choice(sc, "observation_frame", OBSERVATION_FRAMES)
    _choice(sc, "reward_profile", tuple(REWARD_PROFILES))
    for name in FIELD_NAMES:
        if name.startswith("w_"):
            if getattr(sc, name) is None:
                setattr(sc, name, REWARD_PROFILES[sc.reward_profile][name])
                sc.profile_weights.add(name)
            _number(sc, name, 0.0, MAX_WEIGHT)
    return sc


REWARD_WEIGHTS = tuple(name for name in FIELD_NAMES if name.startswith("w_"))


def parse_reward_weights(value: str | dict[str, Any] | None) -> dict[str, float]:
    """Reward weights from ``"w_a=1,w_b=2"`` (or a dict, e.g. from a config file) ->
    ``{"w_a": 1.0, "w_b": 2.0}``; names must be scenario ``w_*`` fields, values finite and >= 0.
    Raises ``ValueError`` naming the offending item."""
    if isinstance(value, dict):
        pairs = list(value.items())
    else:
        pairs = []
        for item in (v.strip() for v in str(value or "").split(",")):
            if not item:
                continue
            if "=" not in item:
                raise ValueError(f"{item!r} is not NAME=VALUE")
            name, num = item.split("=", 1)
            pairs.append((name.strip(), num))
    out = {}
    for name, num in pairs:
        if name not in REWARD_WEIGHTS:
            raise ValueError(f"unknown reward weight {name!r}; allowed: {sorted(REWARD_WEIGHTS)}")
        w = float(num)
        if not np.isfinite(w) or w < 0:
            raise ValueError(f"{name} must be a finite number >= 0, got {num!r}")
        out[name] = w
    return out


def scenario_names() -> list[str]:
    """Names of the scenarios shipped in ``assets/scenarios/``."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.json"))


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    if len(keys := [k for k, _ in pairs]) != len(set(keys)):
        raise ValueError(f"key {next(k for k in keys if keys.count(k) > 1)!r} given twice")
    return dict(pairs)


def _read(source: str | Path) -> dict[str, Any]:
    """A shipped scenario's dict (``source`` one of ``scenario_names()``) or a JSON file's: a
    regular file of at most ``MAX_FILE_BYTES``, one object, no key twice."""
    if str(source) in scenario_names():
        path = SCENARIO_DIR / f"{source}.json"
    else:
        path = Path(source)
        if not path.exists():
            if not path.suffix and os.sep not in str(source):
                raise ScenarioError(
                    f"unknown scenario {str(source)!r}: use one of {scenario_names()}, a path to a JSON file, or a dict"
                )
            raise ScenarioError(f"scenario file {str(path)!r} does not exist")
        if path.is_dir():
            raise ScenarioError(f"scenario path {str(path)!r} is a directory, not a JSON file")
        if not path.is_file():  # a FIFO would block, a device read without end
            raise ScenarioError(f"scenario path {str(path)!r} is not a regular file")
        if (size := path.stat().st_size) > MAX_FILE_BYTES:
            raise ScenarioError(
                f"scenario file {str(path)!r} has {size:,} bytes, more than MAX_FILE_BYTES {MAX_FILE_BYTES:,}"
            )
    try:
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh, object_pairs_hook=_unique_keys)
    except FileNotFoundError:
        raise ScenarioError(f"scenario file {str(path)!r} does not exist") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ScenarioError(f"scenario file {str(path)!r} is not valid JSON: {err}") from None
    except ValueError as err:  # a key twice
        raise ScenarioError(f"scenario file {str(path)!r}: {err} (JSON would keep the last silently)") from None
    except RecursionError:
        raise ScenarioError(f"scenario file {str(path)!r} is nested too deeply to be a scenario") from None
    except OSError as err:
        raise ScenarioError(f"scenario file {str(path)!r} cannot be read: {err}") from None
    if not isinstance(data, dict):
        raise ScenarioError(
            f"scenario file {str(path)!r} holds a JSON {type(data).__name__}, not an object of scenario fields"
        )
    return data


def _flatten(data: dict[str, Any]) -> dict[str, Any]:
    """Flat fields of ``data``, whose entries are flat fields or parts given as dicts."""
    out: dict[str, Any] = {}
    for key, value in data.items():
        if key in PARTS and isinstance(value, dict):
            known = {f.name for f in dataclasses.fields(PARTS[key])}
            if unknown := sorted(set(value) - known):
                raise ScenarioError(f"unknown field(s) {unknown} in scenario part {key!r}; its fields: {sorted(known)}")
            items = value.items()
        elif key in FIELD_NAMES:
            items = [(key, value)]
        else:
            raise ScenarioError(
                f"unknown scenario field(s) {[key]}; known fields: {list(FIELD_NAMES)}, or a part {list(PARTS)}"
            )
        for name, v in items:
            if name in out:
                raise ScenarioError(f"scenario field {name!r} is given twice (flat and in its part {PART_OF[name]!r})")
            out[name] = v
    return out


def load_scenario(source: str | Path | dict | Scenario = "paper", **overrides: Any) -> Scenario:
    """Build and validate a scenario from a name, a JSON path, a dict or a Scenario, plus overrides."""
    if isinstance(source, Scenario):
        data = source.to_dict()
    elif isinstance(source, dict):
        data = dict(source)
    elif isinstance(source, (str, Path)):
        data = _read(source)
    else:
        raise ScenarioError(f"scenario must be a name, a path, a dict or a Scenario, got {type(source)}")
    data.pop("description", None)
    data = {**_flatten(data), **_flatten(overrides)}  # field by field: a later value wins
    if "start_positions" not in data:
        raise ScenarioError("scenario field 'start_positions' is required: (N, 2) start positions")
    return validate(Scenario(**data))


def residual_scales(scale: float | None, heading: float | None = None) -> dict[str, float]:
    """The scenario fields that multiply the default residual scales (pi/4 rad, 2 m/s) by
    ``scale`` (0: the learner's residual is ignored and the expert flies); {} for None.
    ``heading``, if given, multiplies the heading scale instead of ``scale`` (a bounded heading
    residual beside the full speed residual)."""
    if scale is None:
        return {}
    for name, value in (("residual_scale", scale), ("heading_residual_scale", heading)):
        if value is None and name == "heading_residual_scale":
            continue
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not 0.0 <= value <= 4.0:
            raise ScenarioError(f"{name} must be a number in [0, 4] (4: a heading residual of up to pi), got {value!r}")
    heading = scale if heading is None else heading
    return {
        "residual_heading_scale": Interface.residual_heading_scale * heading,
        "residual_speed_scale": Interface.residual_speed_scale * scale,
    }
