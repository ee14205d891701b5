"""The PettingZoo ParallelEnv: point-mass UAVs flying a virtual-structure formation past unknown
cylinder obstacles, with the EWF guidance law as the built-in expert."""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from .actions import absolute_actions, absolute_commands, validate_actions
from .batch import FieldBatch
from .episodes import AgentInfo, contact_names, field_success
from .scenario import Scenario, load_scenario
from .state import FieldView

__all__ = ["EWFFormationEnv", "contact_names"]

# ewf-env 0.3's attributes of the env: the field's state is env.field's now, the rest env.core's
FIELD_NAMES = frozenset(
    "t goal_reached position heading speed alive offsets destinations structure_heading reference "
    "anchor perception expert true_uav_distances true_obstacle_distances ray_angles ray_distances ray_hits".split()
)
CORE_NAMES = {"world": "world", "_world": "world", "guidance": "guidance", "ray_length": "geometry.ray_length[0]"}


class EWFFormationEnv(ParallelEnv):
    """Formation flight with collision avoidance (Kang, Choi and Kim), as a PettingZoo ParallelEnv.

    **Agents**: ``uav_0`` ... ``uav_{N-1}``, in the scenario's start order (the paper's UAV1..UAV5).

    **Dynamics**: Eq. (33): x' = V cos(theta), y' = V sin(theta), first-order lags on speed and
    heading, explicit Euler with the scenario's ``dt`` (0.02 s). UAVs fly at one altitude.

    **Action** ``Box(-1, 1, (2,), float32)`` per agent, ``a = (a_heading, a_speed)``:

    - ``action_mode="residual"`` (default): theta_c = theta_expert + a_heading * residual_heading_scale,
      V_c = clip(V_expert + a_speed * residual_speed_scale, V_min, V_max). A zero action flies the
      EWF expert exactly. With ``residual_gate="threat"`` the residual is first multiplied by
      (1 - E_uav), the expert's EWF of this step: it acts only where a threat is sensed.
    - ``action_mode="absolute"``: theta_c = pi * a_heading, V_c = V_min + (a_speed + 1)/2 (V_max - V_min).

    Every live agent needs an action: 2 finite real numbers inside [-1, 1] (bools, complex numbers,
    strings and bytes are refused); actions for agents that already left are ignored, unknown names
    are not. A bad action dict raises ``ValueError`` (``TypeError`` if it is not a dict) naming the
    agent and leaves the env unchanged.

    **Observation** (``observation_frame="inertial"``, the default; ``"body"`` is the egocentric,
    O(1)-scaled layout with closest-approach features of ``ewf_env.core.observation.BodyObservationLayout``,
    size 13 + 8k + 6m + R): float32 ``Box`` per agent of size 17 + 5k + 3m + R (k neighbour slots,
    m obstacle slots, R rays; 81 for the paper scenario), inertial frame, metres and m/s, in order
    (slices by name: ``env.layout.slices``; finite bounds per layout, ``observation_bounds``: tight
    for cos/sin, speeds, masks, rays and E, loose for positions):

    ==============  =====  ==============================================================
    position        2      own x, y
    speed           1      own V
    heading         2      cos(theta), sin(theta)
    to_formation    2      P_form - P
    direction       2      dP_form/dt / V_ref (unit direction of the structure; 0 once parked)
    to_look_ahead   2      P_form + K dP_form/dt / V_ref - P (Eq. 9, constant K)
    to_destination  2      own final destination (goal + own slot) - P
    neighbours      5 k    per slot dx, dy, dvx, dvy relative to self, mask; nearest first, only
                           UAVs within ``comm_range``; k = ``k_neighbours`` (default min(N-1, 6))
    obstacles       3 m    per slot dx, dy to the sensed point of one obstacle, mask; nearest first;
                           m = ``k_obstacles`` (default 4)
    rays            R      hit distance / ray length; ray r points at inertial angle 2 pi r / R
    expert          4      the EWF expert's cos(theta_c), sin(theta_c), V_c, E_uav
    ==============  =====  ==============================================================

    Obstacles are unknown: nothing but the rays (or, with ``sensing="exact"``, the exact nearest
    surface point of obstacles within sensing range) tells a UAV about them. The expert (Eqs. 29-31)
    blends over the threats in these slots, so slots must cover every threat within sensing range
    (they do in the paper scenario; raise ``k_neighbours`` / ``k_obstacles`` for dense swarms).
    ``state()`` returns the global state (every UAV's x, y, V, cos, sin, alive flag, then the
    structure anchor and t / max_cycles).

    **Reward**: ``ewf_env.core.rewards`` (terms, the ``reward_profile`` that sets their default
    weights: ``"default"`` or ``"safety"``); in short, the sum of weighted terms, each reported per agent in
    ``infos[agent]["reward_terms"]``: ``formation`` = -w |P_form - P|; ``uav_safety`` =
    -w sum_j max(0, d_safe_uav - d_ij); ``obstacle_safety`` = -w sum_k max(0, d_safe_obstacle - d_ik)
    (surface distance); ``collision`` = -w if the UAV touched anything (pybullet contact);
    ``progress`` = w (decrease of the distance to its destination); ``action`` = -w |a|^2 in
    residual mode (the residual's size) and -w |a - a_expert|^2 in absolute mode (how far the
    command is from the expert's, in the same normalised units); ``goal`` = +w on the step the goal
    is reached.

    **Start**: the scenario's start positions, headings and speeds, plus uniform jitter drawn from
    the env's generator when the scenario asks for it.

    **Episode end**: a UAV that touches an obstacle or another UAV terminates (and leaves
    ``agents`` in that step); every UAV terminates when the formation's centre, as the live UAVs
    place it (mean of P_i - offset_i; P_GC while all fly), is within ``goal_radius`` of the goal;
    every UAV is truncated after ``max_cycles`` steps.

    **Success** (``uav_success()``, ``ewf_env.core.outcome``, the harness's definition): a UAV
    succeeds when the goal is reached and it never touched anything, never entered a safety range
    and is within 0.5 m of its formation position at the goal step; an episode when all do.

    **Version** ``metadata["name"]`` ``ewf_formation_v1`` (``pettingzoo.make("parallel",
    "ewf/Formation-v1")``); what changed between versions: CHANGELOG.md.

    **Infos** (after each step): ``reward_terms``, ``expert_heading``, ``expert_speed``,
    ``ewf`` (E_uav), ``speed_case`` (1, 21, 22), ``heading_cmd``, ``speed_cmd`` (what was flown),
    ``formation_error`` (m), ``collided_with`` (names). ``reset`` returns the same keys (reward
    terms 0, the expert's commands, no contact). With ``numeric_infos=True`` every value is a
    number (``reward_<term>`` for each term, ``collided`` 0/1 for ``collided_with``), which clients
    that turn infos into tensors need: TorchRL's ``PettingZooWrapper``, for example.

    **Agents that leave** (a contact, the goal, ``max_cycles``) are gone from ``agents``; an action
    dict may still hold actions for them (libraries with a fixed agent group send one for every
    agent): those are ignored, while unknown names are rejected.
    """

    metadata = {
        "render_modes": ["rgb_array", "human"],
        "name": "ewf_formation_v1",
        "render_fps": 50,  # one frame per 0.02 s step: recorded videos play in real time
        "is_parallelizable": True,
    }

    def __init__(
        self,
        scenario: str | dict | Scenario = "paper",
        render_mode: str | None = None,
        max_cycles: int | None = None,
        numeric_infos: bool = False,
        **overrides: Any,
    ) -> None:
        self.numeric_infos = bool(numeric_infos)
        if max_cycles is not None:
            overrides["max_cycles"] = max_cycles
        sc = load_scenario(scenario, **overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        self.render_mode = render_mode
        self.core = FieldBatch([sc])  # this env is the E = 1 view of the batched core
        self.n = n = sc.n_uavs
        self.possible_agents = [f"uav_{i}" for i in range(n)]
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self.agents: list[str] = []
        obs_space = self.layout.space()
        act_space = spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)
        self.observation_spaces = {a: obs_space for a in self.possible_agents}
        self.action_spaces = {a: act_space for a in self.possible_agents}
        self.state_space = spaces.Box(-np.inf, np.inf, shape=(6 * n + 3,), dtype=np.float32)
        self._closed = False
        self._frame_figure = None
        self._started = False

    # -- PettingZoo API -------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        return self.action_spaces[self._check_agent(agent)]

    def _check_agent(self, agent: str) -> str:
        if not isinstance(agent, str) or agent not in self._index:  # unhashable names too (a list)
            raise KeyError(f"unknown agent {agent!r}; agents are {self.possible_agents}")
        return agent

    def reset(self, seed: int | None = None, options: dict | None = None):
        if self._closed:
            raise RuntimeError("reset() after close(): create a new env")
        core = self.core
        core.reset_fields([0], [seed])
        self._started = True
        self.agents = list(self.possible_agents)
        obs = core.observe()
        infos = self._infos(self.agents, AgentInfo.at_reset(core))
        return {a: obs[self._index[a]] for a in self.agents}, infos

    def step(self, actions: dict[str, Any]):
        if self._closed:
            raise RuntimeError("step() after close(): create a new env")
        if not self.agents:
            raise RuntimeError("step() with no live agents: call reset() first (or after the episode ended)")
        action = validate_actions(actions, self.agents, self._index, self.n)
        out = self.core.step(action[None])
        obs = out.obs[0]
        goal_reached, truncated = bool(self.core.outcome.goal_reached[0]), bool(out.truncated[0, 0])

        observations, rewards, terminations, truncations = {}, {}, {}, {}
        reward_l, collided_l = out.reward[0].tolist(), out.collided[0].tolist()
        for a in self.agents:
            i = self._index[a]
            observations[a] = obs[i]
            rewards[a] = reward_l[i]
            terminations[a] = collided_l[i] or goal_reached
            truncations[a] = truncated
        infos = self._infos(self.agents, AgentInfo.of_step(out))
        self.agents = [a for a in self.agents if not (terminations[a] or truncations[a])]
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _infos(self, agents: list[str], info: AgentInfo) -> dict[str, dict[str, Any]]:
        """Per-agent infos (the class docstring's **Infos**) of ``agents``."""
        cells = [(0, self._index[a]) for a in agents]
        return dict(zip(agents, info.dicts(cells, numeric=self.numeric_infos)))

    def state(self) -> np.ndarray:
        if not self._started:
            raise RuntimeError("state() before reset(): call reset() first")
        f = self.field
        per_uav = np.stack(
            [f.position[:, 0], f.position[:, 1], f.speed, np.cos(f.heading), np.sin(f.heading), f.alive.astype(float)],
            axis=1,
        )
        return np.concatenate([per_uav.ravel(), f.anchor, [f.t / f.max_cycles]]).astype(np.float32)

    def uav_success(self) -> np.ndarray:
        """(N,) bool: which UAVs have succeeded so far in this episode (``ewf_env.core.outcome``: goal
        reached, no contact, never inside a safety range, recovered at the goal step); all False
        until the goal is reached."""
        return field_success(self.core, [0])[0, : self.n]

    # -- the configuration and the field's state ------------------------------------------------
    scenario = property(lambda self: self.core.scenarios[0], doc="the Scenario this env flies")
    layout = property(lambda self: self.core.layout, doc="the observation layout (core.observation)")

    @property
    def field(self) -> FieldView:
        """The field's state, typed (``core.state.FieldView``): ``env.field.position``, ``.t``,
        ``.alive``, ``.goal_reached``, ``.perception``, ...; read again after a step. The batch
        underneath is ``env.core`` (``core.batch.FieldBatch``, its pybullet world ``env.core.world``)."""
        if not self._started:
            raise RuntimeError("field before reset(): call reset() first")
        return FieldView(self.core, 0)

    @property
    def max_cycles(self) -> int:
        """Steps after which every UAV is truncated: a setting (SB3's ``set_attr`` changes it)."""
        return int(self.core.clock.max_cycles[0])

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        self.core.clock.max_cycles[0] = value

    def __getattr__(self, name: str):
        # reached only for a name the env does not have: say where ewf-env 0.3's went
        if name in FIELD_NAMES:
            raise AttributeError(
                f"EWFFormationEnv.{name} was removed in ewf-env 0.4: read env.field.{name} (the field's "
                "state, typed: core.state.FieldView)"
            )
        if name in CORE_NAMES:
            raise AttributeError(f"EWFFormationEnv.{name} was removed in ewf-env 0.4: use env.core.{CORE_NAMES[name]}")
        raise AttributeError(f"{type(self).__name__!r} object has no attribute {name!r}")

    # -- the two action modes (ewf_env.core.actions) --------------------------------------------
    def absolute_commands(self, action: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Absolute mode: normalised actions (N, 2) -> (heading, speed) commands."""
        return absolute_commands(action, self.scenario.v_min, self.scenario.v_max)

    def absolute_actions(self, heading: np.ndarray, speed: np.ndarray) -> np.ndarray:
        """Absolute mode: (heading, speed) commands -> normalised actions (N, 2), the inverse."""
        return absolute_actions(heading, speed, self.scenario.v_min, self.scenario.v_max)

    def render(self):
        if self._closed:  # never reopen a pybullet client on a closed env
            raise RuntimeError("render() after close(): create a new env")
        if self.render_mode is None:
            return None
        if not self._started:
            raise RuntimeError("render() before reset(): call reset() first")
        from .render import render_frame, show_frame

        self.core.ensure_world()
        frame = render_frame(self.core, 0)
        if self.render_mode == "rgb_array":
            return frame
        self._frame_figure = show_frame(frame, self._frame_figure)
        return None

    def close(self) -> None:
        self.core.close()
        self._closed = True
        if self._frame_figure is not None:
            from .render import close_figure

            close_figure(self._frame_figure)
            self._frame_figure = None

    # -- internals ------------------------------------------------------------------------------
    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state["core"] = copy.copy(self.core)  # never share a world (or its client) with a copy
        state["_frame_figure"] = None
        return state
