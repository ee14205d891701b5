"""The control-barrier-function filter (ewf_env.guidance.barrier), its QP (half_planes) and the
``cbf`` baseline."""

from __future__ import annotations

import numpy as np
import pytest
from test_safety_filter import two_uavs

from baselines import BarrierFilterPolicy, make_policy
from ewf_env.core.formation_env import EWFFormationEnv
from ewf_env.guidance.barrier import BarrierParams, barrier_command, barrier_constraints
from ewf_env.guidance.half_planes import closest_in_half_planes


def _grid_optimum(u0, a, b):
    g = np.stack(np.meshgrid(np.linspace(-4, 4, 801), np.linspace(-4, 4, 801)), -1).reshape(-1, 2)
    ok = np.all(g @ a.T >= b - 1e-9, axis=1) if len(b) else np.ones(len(g), bool)
    return None if not ok.any() else g[ok][np.argmin(((g[ok] - u0) ** 2).sum(1))]


def test_half_plane_qp_is_the_exact_optimum():
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(200):
        k = int(rng.integers(0, 6))
        a, b = rng.normal(size=(1, k, 2)), rng.normal(size=(1, k)) * 0.5
        mask = rng.random((1, k)) < 0.8
        u0 = rng.normal(size=(1, 2))
        u, feasible = closest_in_half_planes(u0, a, b, mask)
        best = _grid_optimum(u0[0], a[0][mask[0]], b[0][mask[0]])
        if best is None:
            continue
        checked += 1
        assert feasible[0] and np.all(a[0][mask[0]] @ u[0] >= b[0][mask[0]] - 1e-7)
        assert np.sum((u[0] - u0[0]) ** 2) <= np.sum((best - u0[0]) ** 2) + 1e-4  # the grid's 0.01 m cells
    assert checked > 150
    two_sides = (np.array([[[1.0, 0.0], [-1.0, 0.0]]]), np.array([[1.0, 1.0]]))  # x >= 1 and x <= -1
    u, feasible = closest_in_half_planes(np.zeros((1, 2)), *two_sides, np.ones((1, 2), bool))
    assert not feasible[0] and np.isfinite(u).all()


def test_barrier_leaves_a_safe_command_alone_and_bends_a_closing_one():
    bp = BarrierParams(d_uav=7.0, gamma=1.0, d_sense=30.0)
    far = two_uavs([0.0, 10.0], [16.0, 0.0])  # side by side at 10 m, the same velocity: dh/dt = 0
    heading, speed = barrier_command(far, np.array([0.0]), np.array([16.0]), bp)
    assert heading[0] == 0.0 and speed[0] == 16.0  # bit for bit: u_ref was feasible
    near = two_uavs([8.0, 0.5], [-16.0, 0.0])  # head-on, 8 m apart
    heading, speed = barrier_command(near, np.array([0.0]), np.array([16.0]), bp)
    assert abs(heading[0]) > 0.05 or speed[0] < 16.0
    a, b, mask = barrier_constraints(near, bp)
    u = np.array([np.cos(heading[0]), np.sin(heading[0])]) * speed[0]
    unconstrained, _ = closest_in_half_planes(np.array([[16.0, 0.0]]), a, b, mask)
    if abs(heading[0]) < bp.max_turn - 1e-9 and bp.v_min < speed[0] < bp.v_max:  # inside the authority
        assert np.allclose(u, unconstrained[0])
    with pytest.raises(ValueError, match="gamma"):
        BarrierParams(gamma=0.0)
    with pytest.raises(ValueError, match="max_turn"):
        BarrierParams(max_turn=4.0)


def test_cbf_baseline_flies_the_paper_scenario_within_the_residual_authority():
    env = EWFFormationEnv("paper", action_mode="absolute")
    policy = make_policy("cbf", env)
    assert isinstance(policy, BarrierFilterPolicy) and policy.barrier.d_uav == env.scenario.d_safe_uav + 2.0
    obs, _ = env.reset(seed=0)
    from ewf_env.guidance.expert import expert_command

    for _ in range(400):
        if not env.agents:
            break
        batch = np.stack([obs[a] for a in env.agents])
        p = policy.perceive(batch)
        ref = expert_command(p, policy.params)
        heading, speed = policy.command(p)
        turn = np.abs(np.remainder(heading - ref.heading + np.pi, 2 * np.pi) - np.pi)
        assert np.all(turn <= env.scenario.residual_heading_scale + 1e-9)
        assert np.all(np.abs(speed - ref.speed) <= env.scenario.residual_speed_scale + 1e-9)
        obs, *_ = env.step(policy.act(obs))
    env.close()


@pytest.mark.parametrize(
    "teacher, tier, seed", [("cbf", "open", 95_105), ("cbf_tight", "medium", 95_101), ("cbf_gate", "hard", 95_102)]
)
def test_cbf_teacher_residuals_fly_their_baselines_command_on_the_env_expert(teacher, tier, seed):
    from ewf_env.core.batch import FieldBatch
    from ewf_env.core.scenario import load_scenario
    from ewf_env.guidance.barrier import tight_barrier_command
    from ewf_env.suite import suite_scenario
    from ewf_env.training.imitation import teacher_residual

    core = FieldBatch([load_scenario(dict(suite_scenario(tier, seed), residual_gate="none"))])
    core.reset_fields([0], [0])
    env = EWFFormationEnv(suite_scenario(tier, seed), action_mode="absolute")
    bp = make_policy(teacher, env).barrier  # the baseline's own constants: the teacher must fly them
    env.close()
    changed = 0
    for _ in range(1500):
        a = teacher_residual(core, teacher=teacher)
        assert a.dtype == np.float32 and np.all(np.abs(a) <= 1.0)
        e = core.expert
        if teacher == "cbf":
            want_heading, want_speed = barrier_command(core.perception, e.heading, e.speed, bp)
        else:
            want_heading, want_speed = tight_barrier_command(core.perception, core.guidance, bp, e.heading, e.speed)
        heading, speed = core.commands(a.astype(float))
        live = core.kin.alive.reshape(-1)
        assert np.allclose(np.angle(np.exp(1j * (heading - want_heading)))[live], 0.0, atol=1e-5)
        assert np.allclose(speed[live], want_speed[live], atol=1e-4)
        changed += int(np.count_nonzero(np.abs(a[live]).sum(axis=1) > 1e-6))
        core.step(a.reshape(core.E, core.N, 2).astype(float))
        if not core.kin.alive.any():
            break
    assert changed > 0  # the field has encounters: the teacher acted


def test_orca_leaves_a_free_command_alone_and_a_head_on_pair_passes_clear():
    from ewf_env.guidance.dynamics import closest_approach
    from ewf_env.guidance.orca import OrcaParams, orca_command

    op = OrcaParams(d_uav=7.0, tau=2.0, d_sense=60.0, max_turn=np.pi, max_speed_change=20.0, v_min=0.0, v_max=40.0)
    free = two_uavs([0.0, 10.0], [16.0, 0.0])  # side by side, the same velocity: never closer
    heading, speed = orca_command(free, np.array([0.0]), np.array([16.0]), op)
    assert heading[0] == 0.0 and speed[0] == 16.0
    # a head-on pair, each filtering its own command, slightly offset: after both take half of the
    # change, their relative velocity leaves the velocity obstacle (no approach within R before tau)
    a = two_uavs([20.0, 1.0], [-16.0, 0.0])
    b = two_uavs([-20.0, -1.0], [16.0, 0.0], heading=np.pi)
    ha, sa = orca_command(a, np.array([0.0]), np.array([16.0]), op)
    hb, sb = orca_command(b, np.array([np.pi]), np.array([16.0]), op)
    va = np.array([np.cos(ha[0]), np.sin(ha[0])]) * sa[0]
    vb = np.array([np.cos(hb[0]), np.sin(hb[0])]) * sb[0]
    _, d = closest_approach(np.array([20.0, 1.0]), vb - va, op.tau)
    assert d >= op.d_uav - 1e-6, d
    _, d0 = closest_approach(np.array([20.0, 1.0]), np.array([-32.0, 0.0]), op.tau)
    assert d0 < op.d_uav  # without ORCA they would have met
    with pytest.raises(ValueError, match="tau"):
        OrcaParams(tau=0.0)


def test_cbf_tight_turns_harder_toward_the_slot_within_the_authority_of_the_paper_law():
    from ewf_env.guidance.barrier import TIGHT_LOOK_AHEAD
    from ewf_env.guidance.dynamics import wrap_angle
    from ewf_env.guidance.expert import expert_command
    from ewf_env.suite import suite_scenario

    env = EWFFormationEnv(suite_scenario("medium", 95_100), action_mode="absolute")
    tight, plain = make_policy("cbf_tight", env), make_policy("cbf", env)
    assert 0.0 < TIGHT_LOOK_AHEAD < 1.0
    obs, _ = env.reset(seed=0)
    sc, harder, both = env.scenario, 0, 0
    for _ in range(1500):
        if not env.agents:
            break
        p = tight.perceive(np.stack([obs[a] for a in env.agents]))
        ref = expert_command(p, tight.params)
        heading, speed = tight.command(p)
        assert np.all(np.abs(wrap_angle(heading - ref.heading)) <= sc.residual_heading_scale + 1e-9)
        assert np.all(np.abs(speed - ref.speed) <= sc.residual_speed_scale + 1e-9)
        # where nothing is sensed and the UAV is off its track, the shorter look-ahead aims nearer the slot
        cross = np.abs(p.to_formation[:, 0] * p.direction[:, 1] - p.to_formation[:, 1] * p.direction[:, 0])
        free = (ref.e_uav == 1.0) & (cross > 1.0)
        slot = np.arctan2(p.to_formation[:, 1], p.to_formation[:, 0])
        h_plain, _ = plain.command(p)
        closer = np.abs(wrap_angle(heading - slot)) < np.abs(wrap_angle(h_plain - slot)) - 1e-6
        harder += int(np.count_nonzero(closer & free))
        both += int(np.count_nonzero(free))
        obs, *_ = env.step(tight.act(obs))
    env.close()
    assert both > 0 and harder > 0.9 * both, (harder, both)


def test_cbf_gate_keeps_the_narrowest_gate_of_the_suite_open_where_cbf_closes_it():
    from ewf_env.guidance.barrier import GATE_GAMMA, tight_barrier_command
    from ewf_env.suite import suite_scenario
    from ewf_env.suite.solvability import min_gap

    env = EWFFormationEnv(suite_scenario("hard", 95_100), action_mode="absolute")
    sc = env.scenario
    gap = min_gap(sc.d_safe_obstacle, sc.uav_radius)  # the narrowest surface gap a gate may have
    # a UAV on the centre line of that gate, flying through it: the nearest surface points either side
    p = two_uavs([0.0, 40.0], [16.0, 0.0])
    p.neighbour_mask[:] = False
    p.obstacle_rel = np.array([[[0.0, gap / 2], [0.0, -gap / 2]]])
    p.obstacle_mask = np.ones((1, 2), dtype=bool)
    gate, plain = make_policy("cbf_gate", env), make_policy("cbf", env)
    assert gate.barrier.gamma == GATE_GAMMA and gate.barrier.d_obstacle < gap / 2 < plain.barrier.d_obstacle
    feasible = {}
    for name, bp in (("cbf", plain.barrier), ("cbf_gate", gate.barrier)):
        a, b, mask = barrier_constraints(p, bp)
        _, ok = closest_in_half_planes(np.array([[16.0, 0.0]]), a, b, mask)
        feasible[name] = bool(ok[0])
    assert feasible == {"cbf": False, "cbf_gate": True}
    # and through it cbf_gate flies straight on (the centre line keeps both barriers)
    heading, speed = tight_barrier_command(p, gate.params, gate.barrier, np.array([0.0]), np.array([16.0]))
    assert abs(heading[0]) < 1e-9 and speed[0] == 16.0
    env.close()
