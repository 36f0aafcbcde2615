"""End-to-end short runs of every controller and behaviour, the scaling baseline, the shield."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from safe_traj.sim.loop import run_simulation
from safe_traj.geometry.distance import point_hull_distance
from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.controller import ControllerParameters, SafeTrajectoryController, TaskReference
from safe_traj.robot.controller.shield import FailsafeShield, ShieldedController, ShieldParameters, brake_trajectory

from .helpers import DATA, near_worker

BEHAVIOURS = ["none", "scripted", "adversarial", "replay"]
CONTROLLERS = ["qp", "scaling", "qp+shield"]


def _scenario(controller: str, behaviour: str):
    sc = near_worker()
    if behaviour == "replay":
        f = DATA / "CollaborativeHammering" / "0.csv"
        if not f.is_file():
            pytest.skip("../shared/data/hrc-mocap not available")
        h = replace(sc.humans[0], behaviour="replay", file=str(f), translation=(1.0, 0.9, 0.75), yaw_deg=0.0)
        sc = replace(sc, humans=(h,))
        return sc.with_overrides(controller=controller)
    return sc.with_overrides(controller=controller, behaviour=behaviour)


@pytest.mark.parametrize("behaviour", BEHAVIOURS)
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_short_run_is_safe(controller, behaviour):
    m = run_simulation(_scenario(controller, behaviour), seed=1, max_duration_s=2.0).metrics
    assert m["ticks"] == 500 and not m["partial"]
    assert m["violations"] == 0
    if m["human_out_of_bounds_ticks"] == 0 or behaviour == "adversarial":
        # within the model's bounds (the adversary's rare projected ticks are reported, and it
        # keeps its stand-off itself): no contact, ever
        assert m["contacts"] == 0
    if behaviour != "none":
        assert math.isfinite(m["min_true_distance_m"])
    if controller != "qp+shield":
        assert m["shield_overrides"] == 0


@pytest.mark.slow
def test_scaling_stops_more_than_the_qp_with_a_worker_nearby():
    sc = near_worker()
    runs = {c: run_simulation(sc.with_overrides(controller=c), seed=0, max_duration_s=6.0).metrics for c in ("qp", "scaling")}
    for m in runs.values():
        assert m["contacts"] == 0 and m["violations"] == 0
        assert m["near_ticks"] > 0  # the worker does come within 0.5 m of the robot's occupancy checks
    # the paper's headline (86 % vs 30 %): stopped while the occupancy is within 0.5 m
    assert runs["scaling"]["stopped_within_0p5m_fraction"] > runs["qp"]["stopped_within_0p5m_fraction"] + 0.1
    # scaling keeps the path geometry; the QP deviates instead of stopping
    assert runs["scaling"]["path_deviation_max_m"] < 0.01 < runs["qp"]["path_deviation_max_m"]


# ------------------------------------------------------------------ the shield
def _independent_failsafe_clear(model, q, qdot, u, volumes, dt):
    """Dense, coal-free check: every brake state sampled at every tick and 4 sub-steps, link
    segments sampled at 41 points, exact point-to-hull distances. True if clearly separated."""
    q1 = q + dt * qdot + 0.5 * dt * dt * u
    v1 = qdot + dt * u
    Q, V = brake_trajectory(q1, v1, model.limits.accel_max, dt)
    states = [q + s * (q1 - q) for s in np.linspace(0, 1, 5)]
    for k in range(len(Q) - 1):
        states += [Q[k] + s * (Q[k + 1] - Q[k]) for s in np.linspace(0, 1, 5)]
    d = model.create_data()
    s = np.linspace(0, 1, 41)
    for qq in states:
        model.forward(d, qq, np.zeros(model.nq))
        for l in model.moving_capsules:
            pts = d.r_a[l] + s[:, None] * (d.r_b[l] - d.r_a[l])
            for v in volumes:
                if np.min(point_hull_distance(pts, v.vertices)) - v.radius - model.capsule_radii[l] <= 0.0:
                    return False
    return True


def test_shield_never_executes_an_unverified_command(irb140):
    rng = np.random.default_rng(3)
    dt = 0.004
    ctrl = SafeTrajectoryController(irb140, ControllerParameters(dt=dt))
    shield = ShieldedController(ctrl, ShieldParameters(dt=dt, chunk_ticks=8))
    q = np.array([0.0, 0.3, 0.0, 0.0, 1.2, 0.0])
    v = np.zeros(6)
    d = irb140.create_data()
    executed_unbraked = overrides = 0
    for k in range(120):
        irb140.forward(d, q, v)
        tcp = d.tcp_position
        # a reference running away sideways, and a ball that jumps around the TCP
        ref = TaskReference(tcp + np.array([0.0, 0.05, 0.0]), np.array([0.0, 0.6, 0.0]), np.array(
            [[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]]), np.zeros(3))
        c = tcp + rng.normal(0, 0.25, 3) + np.array([0.0, 0.3, 0.0])
        vols = [SweptVolume.ball(c, 0.08, part="hand", model="test")]
        # volumes sometimes valid only briefly: a moving robot's failsafe then cannot be verified
        res = shield.step(q, v, vols, ref, valid_for=0.03 if k % 7 == 3 else 1.0)
        if shield.last_override:
            overrides += 1
            assert res.diagnostics.brake
        if not res.diagnostics.brake:
            executed_unbraked += 1
            assert shield.last_verification is not None and shield.last_verification.verified
            # the dense independent check agrees that the failsafe after this command is clear
            assert _independent_failsafe_clear(irb140, q, v, res.u, vols, dt)
        q, v = res.q_next, res.qdot_next
    assert executed_unbraked > 0 and overrides > 0  # both branches exercised


def test_shield_rejects_failsafe_longer_than_the_volumes_are_valid(irb140):
    sh = FailsafeShield(irb140, ShieldParameters())
    q = np.array([0.0, 0.3, 0.0, 0.0, 1.2, 0.0])
    v = 0.5 * irb140.limits.velocity_max
    far = [SweptVolume.ball([5.0, 5.0, 5.0], 0.1)]
    assert sh.verify(q, v, np.zeros(6), far, valid_for=1.0).verified
    assert not sh.verify(q, v, np.zeros(6), far, valid_for=0.05).verified


def test_brake_trajectory_is_eq67_stepped():
    v = np.array([1.0, -0.5, 0.0, 0.2, 0.0, 0.0])
    a = np.full(6, 2.0)
    Q, V = brake_trajectory(np.zeros(6), v, a, 0.004)
    assert np.all(V[-1] == 0)
    from safe_traj.robot.controller import brake_command

    vv, qq = v.copy(), np.zeros(6)
    for k in range(len(Q) - 1):
        u = brake_command(vv, a, 0.004)
        qq, vv = qq + 0.004 * vv + 0.5 * 0.004**2 * u, vv + 0.004 * u
        assert np.allclose(qq, Q[k + 1]) and np.allclose(vv, V[k + 1])


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), chunk=st.sampled_from([1, 4, 8, 20]))
def test_shield_verification_is_conservative(irb140, seed, chunk):
    """Whatever the state, command and obstacle: 'verified' implies the dense check finds no contact."""
    rng = np.random.default_rng(seed)
    lim = irb140.limits
    q = rng.uniform(0.5 * lim.position_min, 0.5 * lim.position_max)
    v = rng.uniform(-0.6, 0.6, 6) * lim.velocity_max
    u = rng.uniform(-1, 1, 6) * lim.accel_max
    d = irb140.create_data()
    irb140.forward(d, q, v)
    c = d.r_b[-1] + rng.normal(0, 0.4, 3)
    vols = [SweptVolume.ball(c, float(rng.uniform(0.02, 0.2)))]
    sh = FailsafeShield(irb140, ShieldParameters(chunk_ticks=chunk))
    if sh.verify(q, v, u, vols).verified:
        assert _independent_failsafe_clear(irb140, q, v, u, vols, 0.004)
