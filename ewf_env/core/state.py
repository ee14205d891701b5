"""The batched core's typed state and results, in one (E, N) convention: the state of a batch in
groups (``Geometry``, ``Kinematics``, ``Structure``, ``Clock``, ``Outcome``, ``Sensed``), one step
of every field (``StepResult``), one instant of every field (``Snapshot``); ``flat_rows`` is the
one way to the flat (E N, ...) rows the guidance law works on."""

from __future__ import annotations

import dataclasses

import numpy as np


@dataclasses.dataclass
class StepResult:
    """One step of every field of a batch: (E, N) per UAV unless said (``FieldBatch.step``).

    Rows of padding UAVs, of UAVs that had left and of held fields are meaningless."""

    obs: np.ndarray  # (E, N, obs_dim) float32, after the step
    reward: np.ndarray  # the sum of ``terms``
    terms: dict[str, np.ndarray]  # term -> (E, N), ``rewards.REWARD_TERMS``
    terminated: np.ndarray  # bool: a contact in this step, or the goal reached
    truncated: np.ndarray  # bool: max_cycles reached
    collided: np.ndarray  # bool: a live UAV touched something in this step
    touch_uu: np.ndarray  # (E, N, N) bool: UAV i touches UAV j
    touch_uo: np.ndarray  # (E, N, M) bool: UAV i touches obstacle m
    heading_cmd: np.ndarray  # what was flown
    speed_cmd: np.ndarray
    formation_error: np.ndarray  # m, after the step
    expert_heading: np.ndarray  # the expert's command the step was flown on
    expert_speed: np.ndarray
    ewf: np.ndarray  # its E_uav
    speed_case: np.ndarray
    alive_before: np.ndarray  # bool: the UAVs live before the step


@dataclasses.dataclass
class Snapshot:
    """What a trajectory keeps of every field at one instant, (E, N, ...) (``FieldBatch.snapshot``)."""

    position: np.ndarray  # (E, N, 2)
    heading: np.ndarray
    speed: np.ndarray
    ewf: np.ndarray  # the expert's E_uav on the current perception
    speed_case: np.ndarray
    formation_position: np.ndarray  # (E, N, 2)
    alive: np.ndarray

    @classmethod
    def of(cls, core) -> Snapshot:
        """Every field of a ``batch.FieldBatch`` now."""
        E, N = core.E, core.N
        return cls(
            position=core.kin.position,
            heading=core.kin.heading,
            speed=core.kin.speed,
            ewf=core.expert.e_uav.reshape(E, N),
            speed_case=core.expert.case.reshape(E, N),
            formation_position=core.kin.position + core.perception.to_formation.reshape(E, N, 2),
            alive=core.kin.alive,
        )

    def field(self, e: int, n: int) -> Snapshot:
        """Field ``e``'s first ``n`` rows, copied."""
        return Snapshot(*(getattr(self, f.name)[e, :n].copy() for f in dataclasses.fields(self)))


def flat_rows(a: np.ndarray) -> np.ndarray:
    """An (E, N, ...) array as the (E N, ...) flat rows the guidance law works on (row e N + i is
    UAV i of field e); a view where numpy can give one. The one place the two conventions meet."""
    return a.reshape(a.shape[0] * a.shape[1], *a.shape[2:])  # not -1: a size-0 trailing axis (no obstacles)


# -- the state of a batch, in groups (every array (E, N, ...) per UAV or (E, ...) per field) ---------
def _zeros(E: int, N: int, *shape: int, dtype=float, fill=0.0) -> np.ndarray:
    return np.full((E, N, *shape), fill, dtype=dtype)


@dataclasses.dataclass
class Geometry:
    """What a field's scenario and its start fix for an episode."""

    n: np.ndarray  # (E,) UAVs of the field (rows n.. are padding)
    valid: np.ndarray  # (E, N) the row is a UAV of the field
    offsets_local: np.ndarray  # (E, N, 2) slot offsets in the structure's frame
    spacing: np.ndarray  # (E,) formation spacing, m
    ray_length: np.ndarray  # (E,) m
    goal: np.ndarray  # (E, 2)
    offsets: np.ndarray  # (E, N, 2) slot offsets, rotated to the structure's heading at the start
    destinations: np.ndarray  # (E, N, 2) goal + offset
    structure_heading: np.ndarray  # (E,) rad

    @classmethod
    def zeros(cls, E: int, N: int) -> Geometry:
        return cls(
            n=np.zeros(E, dtype=np.int64),
            valid=_zeros(E, N, dtype=bool),
            offsets_local=_zeros(E, N, 2),
            spacing=np.zeros(E),
            ray_length=np.zeros(E),
            goal=np.zeros((E, 2)),
            offsets=_zeros(E, N, 2),
            destinations=_zeros(E, N, 2),
            structure_heading=np.zeros(E),
        )


@dataclasses.dataclass
class Kinematics:
    """Where the UAVs are (Eq. 33's state) and which still fly."""

    position: np.ndarray  # (E, N, 2)
    heading: np.ndarray  # (E, N) rad
    speed: np.ndarray  # (E, N) m/s
    alive: np.ndarray  # (E, N) bool

    @classmethod
    def zeros(cls, E: int, N: int) -> Kinematics:
        return cls(_zeros(E, N, 2), _zeros(E, N), _zeros(E, N), _zeros(E, N, dtype=bool))


@dataclasses.dataclass
class Structure:
    """The virtual structure: the reference point and its direction, the anchor the UAVs place."""

    reference: np.ndarray  # (E, 2)
    reference_direction: np.ndarray  # (E, 2)
    anchor: np.ndarray  # (E, 2)

    @classmethod
    def zeros(cls, E: int) -> Structure:
        return cls(np.zeros((E, 2)), np.zeros((E, 2)), np.zeros((E, 2)))


@dataclasses.dataclass
class Clock:
    t: np.ndarray  # (E,) steps since the reset
    max_cycles: np.ndarray  # (E,) steps after which every UAV is truncated

    @classmethod
    def zeros(cls, E: int) -> Clock:
        return cls(np.zeros(E, dtype=np.int64), np.zeros(E, dtype=np.int64))


@dataclasses.dataclass
class Outcome:
    """What decides success (``core.outcome``), accumulated over the episode."""

    goal_reached: np.ndarray  # (E,)
    goal_error: np.ndarray  # (E, N) formation error at the goal step (NaN before)
    goal_error_set: np.ndarray  # (E,)
    contact: np.ndarray  # (E, N) touched something
    inside: np.ndarray  # (E, N) inside a safety range now
    intrusion: np.ndarray  # (E, N) ever inside a safety range
    dest_distance: np.ndarray  # (E, N) to the destination after the last step (the progress term)

    @classmethod
    def zeros(cls, E: int, N: int) -> Outcome:
        return cls(
            goal_reached=np.zeros(E, dtype=bool),
            goal_error=_zeros(E, N, fill=np.nan),
            goal_error_set=np.zeros(E, dtype=bool),
            contact=_zeros(E, N, dtype=bool),
            inside=_zeros(E, N, dtype=bool),
            intrusion=_zeros(E, N, dtype=bool),
            dest_distance=_zeros(E, N),
        )


@dataclasses.dataclass
class Sensed:
    """The true geometry and the rays of the last perception (``FieldBatch.perceive``); the rays and
    the heading vectors are flat rows, what the guidance law reads."""

    true_uav_distances: np.ndarray  # (E, N, N) centre distances, inf for self, padding, departed
    true_obstacle_distances: np.ndarray  # (E, N, M) to the surface, inf likewise
    ray_distances: np.ndarray  # (E N, R)
    ray_hits: np.ndarray  # (E N, R) obstacle index hit, -1 for none
    own_dir: np.ndarray  # (E N, 2) (cos, sin) of each heading


class FieldView:
    """Field ``e`` of a batch under the names a single-field user reads (``EWFFormationEnv.field``,
    the renderer): each attribute is read from the batch's state when asked for, as (n, ...)
    arrays (views: a step replaces the batch's arrays, so read again after a step)."""

    __slots__ = ("_core", "_e", "_n")

    def __init__(self, core, e: int) -> None:
        self._core, self._e, self._n = core, int(e), int(core.geometry.n[e])

    def _rows(self) -> slice:
        start = self._e * self._core.N
        return slice(start, start + self._n)

    def _cut(self, record):
        rows = self._rows()
        return type(record)(**{f.name: getattr(record, f.name)[rows] for f in dataclasses.fields(record)})

    scenario = property(lambda self: self._core.scenarios[self._e], doc="the field's Scenario")
    t = property(lambda self: int(self._core.clock.t[self._e]), doc="steps since the reset")
    max_cycles = property(lambda self: int(self._core.clock.max_cycles[self._e]))
    goal_reached = property(lambda self: bool(self._core.outcome.goal_reached[self._e]))
    position = property(lambda self: self._core.kin.position[self._e, : self._n], doc="(n, 2) m")
    heading = property(lambda self: self._core.kin.heading[self._e, : self._n], doc="(n,) rad")
    speed = property(lambda self: self._core.kin.speed[self._e, : self._n], doc="(n,) m/s")
    alive = property(lambda self: self._core.kin.alive[self._e, : self._n], doc="(n,) still flying")
    offsets = property(lambda self: self._core.geometry.offsets[self._e, : self._n], doc="(n, 2) slot offsets")
    destinations = property(lambda self: self._core.geometry.destinations[self._e, : self._n])
    structure_heading = property(lambda self: float(self._core.geometry.structure_heading[self._e]))
    reference = property(lambda self: self._core.structure.reference[self._e], doc="(2,) reference point")
    anchor = property(lambda self: self._core.structure.anchor[self._e], doc="(2,) the live UAVs' anchor")
    perception = property(lambda self: self._cut(self._core.perception), doc="guidance.expert.Perception")
    expert = property(lambda self: self._cut(self._core.expert), doc="guidance.expert.ExpertCommand")
    true_uav_distances = property(lambda self: self._core.sensed.true_uav_distances[self._e, : self._n, : self._n])
    true_obstacle_distances = property(lambda self: self._core.sensed.true_obstacle_distances[self._e, : self._n])
    ray_angles = property(lambda self: self._core.ray_angles, doc="(R,) rad")
    ray_distances = property(lambda self: self._core.sensed.ray_distances[self._rows()], doc="(n, R) m")
    ray_hits = property(lambda self: self._core.sensed.ray_hits[self._rows()], doc="(n, R) obstacle hit, -1")
