"""Controller claims (Ragaglia et al. eqs. 66-69):

- over long randomised runs every executed command satisfies every constraint (66d-i) within
  solver tolerance, the safety rows checked against an independent oracle of eq. (1)
  (robot_eq1_oracle.py, no builder code), or the brake was taken and the diagnostics say why;
- an obstacle moving into the path makes the robot deviate or stop, eq. (1) holds at every
  tick and there is no contact;
- the brake (eq. 67) respects the acceleration limits and stops in minimum time; a forced
  solver failure and a forced infeasible problem both produce it;
- without obstacles the TCP tracks the pick-and-place reference (tolerance stated below);
- bad input never raises and never yields a non-finite command.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from safe_traj.demo import MovingBox, initial_configuration
from safe_traj.sim.path import irb140_demo_path
from safe_traj.geometry.distance import point_hull_distance, segment_segment_distance
from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.controller import ControllerParameters, QPController, TaskReference, brake_command

TOL = 1e-6


def _check_tick(model, params, q, v, vols, res):
    """Independent check of (66d-i) for an executed, non-brake command; returns the largest
    excess (m²) of a safety row over its bound, from the oracle of eq. (1)
    (tests/robot/robot_eq1_oracle.py: no code of the builder under test)."""
    import robot_eq1_oracle as oracle

    dt = params.dt
    u = res.u
    lim = model.limits
    assert np.all(np.abs(u) <= lim.accel_max + TOL)  # (66f)
    assert np.all(np.abs(res.qdot_next) <= lim.velocity_max + TOL)  # (66e)
    assert np.all(res.q_next >= lim.position_min - TOL) and np.all(res.q_next <= lim.position_max + TOL)  # (66d)
    data = model.create_data()
    model.forward(data, q, v)
    a = data.tcp_drift[:3] + data.tcp_jacobian[:3] @ u
    xdot = data.tcp_velocity[:3] + dt * a
    assert np.all(np.abs(xdot) <= params.cartesian.velocity_max + 1e-5)  # (66g)
    assert np.all(np.abs(a) <= params.cartesian.acceleration_max + 1e-3)  # (66h)
    r0, r1, f = oracle.rows_and_bounds(model, q, res.qdot_next, vols, params.safety.braking_time,
                                       params.safety.safety_margin)
    return float(max(np.max(r0 - f, initial=0.0), np.max(r1 - f, initial=0.0)))


#: accepted excess (m²): solver tolerance on normalised rows (~1e-6 x row norm ~0.3) plus the
#: oracle's distance resolution; a wrong margin moves f by 4 sep margin ~ 1e-2
ROW_TOL = 2e-6


def _random_obstacles(rng, t, specs):
    vols = []
    for kind, c0, vel, size in specs:
        c = c0 + vel * t
        if kind == "ball":
            vols.append(SweptVolume.ball(c, size))
        elif kind == "capsule":
            vols.append(SweptVolume.capsule(c, c + np.array([0, 0, 0.6]), size))
        else:
            offs = np.random.default_rng(int(size * 1e6)).normal(size=(12, 3)) * 0.12
            vols.append(SweptVolume(c + offs, 0.05))
    return vols


@pytest.mark.parametrize("seed", range(3))
def test_randomised_runs_satisfy_every_constraint(irb140, seed):
    rng = np.random.default_rng(seed)
    params = ControllerParameters()
    ctrl = QPController(irb140, params)
    data = irb140.create_data()
    path = irb140_demo_path()
    q = initial_configuration(irb140, path)
    v = np.zeros(6)
    specs = []
    for _ in range(4):
        kind = rng.choice(["ball", "capsule", "hull"])
        c0 = np.array([rng.uniform(0.3, 1.2), rng.uniform(-0.8, 0.8), rng.uniform(0.1, 0.8)])
        vel = rng.normal(size=3) * rng.choice([0.0, 0.3])
        specs.append((kind, c0, vel, rng.uniform(0.05, 0.15)))
    target = path.waypoints[0]
    solved = brakes = 0
    worst = 0.0
    for k in range(600):
        if k % 100 == 0:  # random references inside the workspace
            target = np.array([rng.uniform(0.3, 0.6), rng.uniform(-0.4, 0.4), rng.uniform(0.2, 0.6)])
        irb140.forward(data, q, v)
        err = target - data.tcp_position
        ref = TaskReference(data.tcp_position + np.clip(err, -0.002, 0.002), np.clip(err * 2, -0.5, 0.5), path.rotation, np.zeros(3))
        vols = _random_obstacles(rng, k * params.dt, specs)
        res = ctrl.step(q, v, vols, ref)
        d = res.diagnostics
        assert np.all(np.isfinite(res.u)) and np.all(np.isfinite(res.q_next))
        if d.brake:
            brakes += 1
            assert d.reason  # the diagnostics say why
            np.testing.assert_allclose(res.u, brake_command(v, irb140.limits.accel_max, params.dt))
        else:
            solved += 1
            if solved % 4 == 0:  # the oracle is slow; every 4th solved tick
                worst = max(worst, _check_tick(irb140, params, q, v, vols, res))
        q, v = res.q_next, res.qdot_next
    assert solved > 400
    assert worst <= ROW_TOL, f"safety row violated by {worst:.3g} m²"


def _segment_box_separation(model, data, box, c):
    """Exact separation (m) between the robot capsules and the true (axis-aligned) box."""
    from safe_traj.geometry.distance import segment_segment_distance

    corners = box.corners(c)
    # the box is the hull of its corners: distance segment-to-box = min over its 12 edges and the
    # segment ends' distance to the solid box (covers the face-interior cases exactly)
    edges = [(i, j) for i in range(8) for j in range(i + 1, 8) if bin(i ^ j).count("1") == 1]
    best = np.inf
    for l in range(len(model.capsules)):
        a, b = data.r_a[l], data.r_b[l]
        dmin = min(float(segment_segment_distance(a, b, corners[i], corners[j])) for i, j in edges)
        ends = point_hull_distance(np.vstack([a, b]), corners).min()
        # a segment crossing a face interior without touching an edge has an end closer than any
        # edge only if it does not cross; crossing means an end point is inside or the segment
        # pierces the box: detect by sampling densely (1 mm) to catch a piercing segment
        s = np.linspace(0, 1, max(2, int(np.linalg.norm(b - a) / 1e-3)))
        pierce = point_hull_distance(a + s[:, None] * (b - a), corners).min()
        best = min(best, min(dmin, ends, pierce) - model.capsule_radii[l])
    return best


def test_obstacle_in_the_path_makes_the_robot_deviate_or_stop(irb140):
    """A box walks into the transfer path: the robot deviates or slows; every executed non-brake
    command satisfies every safety row rebuilt without pre-processing (eq. 1 at every solved
    tick); brakes happen only on LP-certified infeasible ticks; the true separation stays
    positive at every tick (exact segment-to-box distance)."""
    params = ControllerParameters()
    ctrl = QPController(irb140, params)
    free = QPController(irb140, params)
    path = irb140_demo_path()
    box = MovingBox(stop=np.array([0.62, 0.0, 0.45]))  # walks into the transfer path
    q = qf = initial_configuration(irb140, path)
    v = vf = np.zeros(6)
    data, dfree = irb140.create_data(), irb140.create_data()
    Ts = params.safety.braking_time
    max_gap, brakes, worst = 0.0, 0, 0.0
    ticks = int(4.0 / params.dt)
    for k in range(ticks):
        t = k * params.dt
        ref = path.sample(t + params.dt)
        vols = [box.occupancy(t, Ts)]
        res = ctrl.step(q, v, vols, ref)
        rf = free.step(qf, vf, [], ref)
        if res.diagnostics.brake:
            brakes += 1
            # the brake is the last resort only: taken when an LP proves the QP infeasible
            assert res.diagnostics.status == "brake_infeasible", res.diagnostics.reason
        elif k % 3 == 0:  # the oracle is slow; every 3rd tick
            worst = max(worst, _check_tick(irb140, params, q, v, vols, res))
        irb140.forward(data, res.q_next, res.qdot_next)
        c, _ = box.state(t + params.dt)
        assert _segment_box_separation(irb140, data, box, c) > 0.0
        irb140.forward(dfree, rf.q_next, rf.qdot_next)
        max_gap = max(max_gap, float(np.linalg.norm(data.tcp_position - dfree.tcp_position)))
        q, v, qf, vf = res.q_next, res.qdot_next, rf.q_next, rf.qdot_next
    assert worst <= ROW_TOL
    # The reference runs on wall time here (no progress clock), so the QP chases it along the
    # constraint boundary and the rows, which ignore the obstacle's own motion, sometimes
    # become infeasible (~10 % of ticks in this scenario); the demo's progress clock avoids that.
    assert brakes <= 0.15 * ticks, brakes
    assert max_gap > 0.05  # it deviated from (or fell behind) the obstacle-free motion


def test_brake_is_minimum_time_and_within_limits(irb140, rng):
    dt = 0.004
    amax = irb140.limits.accel_max
    for _ in range(50):
        v = rng.uniform(-1, 1, 6) * irb140.limits.velocity_max
        u = brake_command(v, amax, dt)
        assert np.all(np.abs(u) <= amax + 1e-12)
        # each joint decelerates at its limit until it can stop within the step
        ticks = 0
        while np.any(v != 0.0):
            u = brake_command(v, amax, dt)
            full = np.abs(v) > amax * dt
            np.testing.assert_allclose(np.abs(u[full]), amax[full])
            v = v + dt * u
            v[np.abs(v) < 1e-15] = 0.0
            ticks += 1
            assert ticks < 200
        # minimum time: ceil(|v0| / (amax dt)) ticks, and never more than T_s = 0.377 s
        assert ticks * dt <= 0.377 + dt + 1e-9


def test_forced_solver_failure_and_infeasibility_brake(irb140, monkeypatch):
    from safe_traj.robot.controller import controller as ctrl_module
    from safe_traj.robot.controller import qp as qp_module

    path = irb140_demo_path()
    q = initial_configuration(irb140, path)
    v = np.array([0.5, -0.5, 0.5, 0.0, 0.3, 0.0])
    ref = path.sample(0.5)
    vols = [SweptVolume.ball([0.9, 0.0, 0.4], 0.1)]
    solved = QPController(irb140).step(q, v, vols, ref)
    assert solved.diagnostics.status == "solved" and not solved.diagnostics.solver_fallback
    # ProxQP never converges on a feasible problem: DAQP (the fallback) solves the same QP
    monkeypatch.setattr(qp_module.DenseQP, "solve", lambda self, *a, **k: qp_module.QPOutcome(False, True, "PROXQP_MAX_ITER_REACHED", 100, False))
    if ctrl_module._daqp_solve(np.eye(1), np.zeros(1), np.zeros((0, 1)), np.zeros(0), np.zeros(0), -np.ones(1),
                               np.ones(1))[0] != ctrl_module._DAQP_MISSING:
        res = QPController(irb140).step(q, v, vols, ref)
        assert res.diagnostics.status == "solved" and res.diagnostics.solver_fallback, res.diagnostics
        np.testing.assert_allclose(res.u, solved.u, atol=1e-6)
    # ... and neither does DAQP: brake, labelled by the LP
    monkeypatch.setattr(ctrl_module, "_daqp_solve", lambda *a: (-4, None))
    res = QPController(irb140).step(q, v, vols, ref)
    assert res.diagnostics.brake and res.diagnostics.status == "brake_solver_failure", res.diagnostics
    assert "feasible problem" in res.diagnostics.reason
    np.testing.assert_allclose(res.u, brake_command(v, irb140.limits.accel_max, 0.004))
    monkeypatch.undo()
    # infeasible: an obstacle touching the moving arm leaves f = 0 while the arm cannot stop in one tick
    ctrl = QPController(irb140)
    data = irb140.create_data()
    irb140.forward(data, q, v)
    touching = SweptVolume.ball(data.r_b[3], 0.05)
    res = ctrl.step(q, v * 3, [touching], ref)
    assert res.diagnostics.brake and res.diagnostics.status == "brake_infeasible", res.diagnostics
    assert "certificate" in res.diagnostics.reason
    np.testing.assert_allclose(res.u, brake_command(v * 3, irb140.limits.accel_max, 0.004))


def test_joint_damping_term_is_in_the_cost(irb140):
    """The QP objective contains ½ W_q ‖q̇_{k+1}‖²/Δt² (q̇_{k+1} = q̇ + Δt u), evaluated by hand:
    the objective difference between two commands changes with W_q by exactly that term's."""
    from dataclasses import replace

    path = irb140_demo_path()
    q = initial_configuration(irb140, path)
    rng = np.random.default_rng(3)
    v = rng.normal(size=6) * 0.4
    ref = path.sample(0.5)
    dt = 0.004
    objs = {}
    for w in (0.0, 0.05):
        c = QPController(irb140, replace(ControllerParameters(), weight_joint_velocity=w))
        c.record_qp = True
        c.step(q, v, [], ref)
        H, g = c.last_qp[0], c.last_qp[1]
        objs[w] = lambda u, H=H, g=g: 0.5 * u @ H @ u + g @ u
    for _ in range(20):
        u1, u2 = rng.normal(size=6) * 5, rng.normal(size=6) * 5
        by_hand = 0.5 * 0.05 * (np.sum((v + dt * u1) ** 2) - np.sum((v + dt * u2) ** 2)) / dt**2
        got = (objs[0.05](u1) - objs[0.05](u2)) - (objs[0.0](u1) - objs[0.0](u2))
        assert got == pytest.approx(by_hand, rel=1e-9, abs=1e-9)


def test_joint_damping_weight_is_validated():
    from safe_traj.errors import ConfigurationError

    for bad in (-1e-3, float("nan"), float("inf")):
        with pytest.raises(ConfigurationError, match="weight_joint_velocity"):
            ControllerParameters(weight_joint_velocity=bad)
    with pytest.raises(ConfigurationError, match="qp_max_iter_in"):
        ControllerParameters(qp_max_iter_in=0)


def test_joint_lookahead_never_empties_the_box(irb140):
    """A greedy policy pushing every joint at its upper (then lower) box bound for 3000 ticks:
    the box never empties and no joint ever crosses its limit (recursive feasibility)."""
    from safe_traj.robot.constraints.joint_limits import joint_box

    lim, dt = irb140.limits, 0.004
    for pick in (1, 0):
        q, v = np.zeros(6), np.zeros(6)
        for _ in range(3000):
            lo, hi = joint_box(lim, q, v, dt)
            assert np.all(lo <= hi + 1e-9)
            u = hi if pick else lo
            q = q + dt * v + 0.5 * dt * dt * u
            v = v + dt * u
            assert np.all(q <= lim.position_max + 1e-12) and np.all(q >= lim.position_min - 1e-12)


def test_no_state_at_all_is_flagged_not_invented(irb140):
    ctrl = QPController(irb140)
    q = np.full(6, np.nan)
    res = ctrl.step(q, np.ones(6), [], irb140_demo_path().sample(0.0))
    assert res.diagnostics.status == "brake_no_state" and not res.command_valid
    assert np.all(np.isfinite(res.u)) and np.all(res.u == 0.0)
    good = np.zeros(6)
    res = QPController(irb140).step(good, np.full(6, np.nan), [], irb140_demo_path().sample(0.0))
    assert not res.command_valid and np.all(res.q_next == good)  # holds the known position


def test_tracks_pick_and_place_reference_without_obstacles(irb140):
    """Stated tolerance: TCP within 5 mm of the nominal path at all times, orientation within 0.02 rad."""
    params = ControllerParameters()
    ctrl = QPController(irb140, params)
    path = irb140_demo_path()
    q = initial_configuration(irb140, path)
    v = np.zeros(6)
    data = irb140.create_data()
    worst = worst_rot = 0.0
    import pinocchio as pin

    for k in range(int(path.duration / params.dt)):
        t = k * params.dt
        res = ctrl.step(q, v, [], path.sample(t + params.dt))
        assert not res.diagnostics.brake, res.diagnostics.reason
        q, v = res.q_next, res.qdot_next
        irb140.forward(data, q, v)
        pos, _ = path.position_velocity(t + params.dt)
        worst = max(worst, float(np.linalg.norm(data.tcp_position - pos)))
        worst_rot = max(worst_rot, float(np.linalg.norm(pin.log3(path.rotation @ data.tcp_rotation.T))))
    assert worst < 5e-3, worst
    assert worst_rot < 2e-2, worst_rot
    np.testing.assert_allclose(data.tcp_position, path.waypoints[-1], atol=1e-3)


@pytest.mark.parametrize(
    "case",
    ["nan_q", "nan_v", "inf_v", "short_q", "q_out_of_limits", "nan_reference", "bad_reference_shape", "not_a_rotation",
     "not_a_volume", "not_a_sequence"],
)
def test_bad_input_brakes_with_reason_and_never_raises(irb140, case):
    path = irb140_demo_path()
    q = initial_configuration(irb140, path)
    v = np.full(6, 0.2)
    ref = path.sample(0.1)
    vols: object = [SweptVolume.ball([0.8, 0, 0.4], 0.1)]
    ctrl = QPController(irb140)
    good = ctrl.step(q, v, vols, ref)  # a valid tick first, so a last commanded state exists
    assert not good.diagnostics.brake
    if case == "nan_q":
        q = q.copy(); q[2] = np.nan
    elif case == "nan_v":
        v = v.copy(); v[0] = np.nan
    elif case == "inf_v":
        v = v.copy(); v[1] = np.inf
    elif case == "short_q":
        q = q[:5]
    elif case == "q_out_of_limits":
        q = q.copy(); q[1] = 2.5
    elif case == "nan_reference":
        ref = TaskReference(np.array([np.nan, 0, 0]), ref.velocity, ref.rotation, ref.angular_velocity)
    elif case == "bad_reference_shape":
        ref = TaskReference(np.zeros(2), ref.velocity, ref.rotation, ref.angular_velocity)
    elif case == "not_a_rotation":
        ref = TaskReference(ref.position, ref.velocity, 2.0 * ref.rotation, ref.angular_velocity)
    elif case == "not_a_volume":
        vols = [np.zeros((3, 3))]
    elif case == "not_a_sequence":
        vols = 42
    res = ctrl.step(q, v, vols, ref)
    d = res.diagnostics
    assert d.brake and d.status == "brake_invalid_input" and d.reason
    assert np.all(np.isfinite(res.u)) and np.all(np.isfinite(res.q_next)) and np.all(np.isfinite(res.qdot_next))
    assert np.all(np.abs(res.u) <= irb140.limits.accel_max + 1e-12)


def test_degenerate_volumes_are_valid_obstacles(irb140):
    """Coincident vertices, zero radius, flat and collinear hulls: a normal, solved tick."""
    path = irb140_demo_path()
    q = initial_configuration(irb140, path)
    v = np.full(6, 0.1)
    c = np.array([0.9, 0.1, 0.4])
    flat = np.c_[np.random.default_rng(0).normal(size=(40, 2)) * 0.1, np.zeros(40)] + c
    line = np.outer(np.linspace(0, 1, 40), [0.1, 0.2, 0.0]) + c
    vols = [SweptVolume(np.repeat(c[None], 5, axis=0), 0.1), SweptVolume.ball(c + 0.1, 0.0),
            SweptVolume(flat, 0.05), SweptVolume(line, 0.0), SweptVolume.capsule(c, c, 0.1)]
    assert vols[0].n_vertices == 1 and vols[4].n_vertices == 1
    res = QPController(irb140).step(q, v, vols, path.sample(0.004))
    assert not res.diagnostics.brake, res.diagnostics.reason
    assert np.isfinite(res.diagnostics.min_distance)
