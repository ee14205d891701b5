"""The batched core's typed results: one step of every field (``StepResult``), one instant of
every field (``Snapshot``), in one (E, N) convention; ``flat_rows`` is the one way to the flat rows."""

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
            position=core.position,
            heading=core.heading,
            speed=core.speed,
            ewf=core.expert.e_uav.reshape(E, N),
            speed_case=core.expert.case.reshape(E, N),
            formation_position=core.position + core.perception.to_formation.reshape(E, N, 2),
            alive=core.alive,
        )

    def field(self, e: int, n: int) -> Snapshot:
        """Field ``e``'s first ``n`` rows, copied."""
        return Snapshot(*(getattr(self, f.name)[e, :n].copy() for f in dataclasses.fields(self)))


def flat_rows(a: np.ndarray) -> np.ndarray:
    """An (E, N, ...) array as the (E N, ...) flat rows the guidance law works on (row e N + i is
    UAV i of field e); a view where numpy can give one. The one place the two conventions meet."""
    return a.reshape(a.shape[0] * a.shape[1], *a.shape[2:])  # not -1: a size-0 trailing axis (no obstacles)
