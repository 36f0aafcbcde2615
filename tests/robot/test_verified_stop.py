"""Verified-stop claims (issue 8; Pereira & Althoff section I failsafe verification):

- the robot is at rest before any contact, for any admissible obstacle motion, including ticks
  where the QP is infeasible: closed loops with ideal tracking, obstacles moving at their speed
  bound toward the robot, obstacles appearing mid-run outside the stop in force's reach; the
  occupancy is built in the test from the speed bound (time slices), contact is checked with
  exact numpy distances at 5 sub-steps per tick (no coal, no code under test); the same loops
  with speed scaling behind VerifiedStop (the claim is the wrapper's, whatever proposes);
- issue 8's counterexample: the plain QP penetrates a static obstacle it knew about all along,
  the verified controller does not;
- time slicing is tighter than the union, and a stop longer than the horizon is never verified;
- the stopping manoeuvres respect the limits, stop together (synchronised) and are memoryless;
- a braking_time that contradicts the acceleration limits is rejected at construction.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from safe_traj.errors import ConfigurationError
from safe_traj.geometry.distance import segment_point_distance
from safe_traj.geometry.occupancy import TimedOccupancy
from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.constraints.safety import SafetyParameters
from safe_traj.robot.controller import (
    Controller,
    ControllerParameters,
    QPController,
    SafeTrajectoryController,
    Status,
    StopVerifier,
    TaskReference,
    VerifiedStop,
    eq67_stop,
    synchronised_stop,
)
from safe_traj.robot.controller.scaling import ScalingController

DT = 0.004


@pytest.fixture(autouse=True, params=["compiled", "reference"])
def verifier_backend(request, monkeypatch):
    """Every claim of this module holds for both stop verifiers: the compiled core
    (src/verify.cpp, the default) and the Python oracle (verification.py)."""
    import safe_traj.robot.controller.verified as verified_module

    if request.param == "compiled":
        cv = pytest.importorskip("safe_traj.robot.controller.compiled_verification")
        from safe_traj.robot.controller import compiled

        try:
            compiled.load_core()
        except compiled.ConfigurationError as exc:  # pragma: no cover - the build failed
            pytest.skip(str(exc))
        monkeypatch.setitem(globals(), "StopVerifier", cv.CompiledStopVerifier)
    init = verified_module.VerifiedStop.__init__

    def forced(self, inner, stop_params=None, verifier_backend=request.param):
        init(self, inner, stop_params, request.param)

    monkeypatch.setattr(verified_module.VerifiedStop, "__init__", forced)
    return request.param


# ------------------------------------------------------------------ independent geometry
def _clearance_to_balls(model, data, q, centres, radii) -> float:
    """Smallest exact separation (m) between the moving link capsules at q and balls."""
    a, b = model.capsule_endpoints(data, q)
    best = np.inf
    for l in model.moving_capsules:
        d = segment_point_distance(a[l], b[l], np.atleast_2d(centres)) - model.capsule_radii[l] - np.asarray(radii)
        best = min(best, float(d.min()))
    return best


def _reference(model, data, q, v):
    model.forward(data, q, v)
    return TaskReference(data.tcp_position + DT * data.tcp_velocity[:3], data.tcp_velocity[:3].copy(),
                         data.tcp_rotation.copy(), data.tcp_velocity[3:].copy())


# ------------------------------------------------------------------ issue 8's counterexample
# Found by a search over random IRB 140 states with joint 4 at 66-92 % of its speed: a static
# point obstacle 2.8 cm from the forearm/wrist capsules (7.6-11 mm beyond the 2 cm margin) that the
# arm passes tangentially; tick 0 solves; at tick 1 a second volume appears in front of the
# gripper and the QP is infeasible; the eq. (67) brake curves into the static obstacle.
Q0 = np.array([-0.878651, -1.400315, -1.709957, -2.037057, -1.025341, -2.283472])
V0 = np.array([-0.428439, 0.572069, 0.884599, 5.76841, -0.642847, -1.736185])
OBSTACLE = np.array([-0.365985, 0.643805, 0.380746])


def _counterexample_run(model, ctrl, gap: float):
    """Closed loop (ideal tracking); returns (worst clearance to the static point while moving,
    statuses, at rest at the end)."""
    data = model.create_data()
    static = SweptVolume.ball(OBSTACLE, 0.0, part="static", model="test")
    q, v = Q0.copy(), V0.copy()
    second = None
    worst = np.inf
    statuses = []
    for k in range(300):
        vols = [static] if second is None else [static, second]
        res = ctrl.step(q, v, vols, _reference(model, data, q, v))
        statuses.append(str(res.diagnostics.status))
        qn, vn = res.q_next, res.qdot_next
        for s in np.linspace(0.0, 1.0, 5):  # sub-steps of the tick, robot moving
            qs = q + s * DT * v + 0.5 * (s * DT) ** 2 * res.u
            if np.any(v + s * DT * res.u != 0.0):
                worst = min(worst, _clearance_to_balls(model, data, qs, OBSTACLE, 0.0))
        q, v = qn, vn
        if k == 0:  # a second volume appears in front of the gripper
            model.forward(data, q, v)
            vt = data.J_b[5] @ v
            second = SweptVolume.ball(data.r_b[5] + vt / np.linalg.norm(vt) * (model.capsule_radii[5] + gap), 0.0,
                                      part="new", model="test")
        if k > 2 and np.all(v == 0.0):
            break
    return worst, statuses, bool(np.all(v == 0.0))


def test_issue8_counterexample_plain_qp_penetrates_verified_does_not(irb140):
    worst_qp, st_qp, _ = _counterexample_run(irb140, QPController(irb140), gap=0.01)
    assert st_qp[0] == "solved" and st_qp[1] == "brake_infeasible"
    assert worst_qp < -0.02, worst_qp  # the unverified brake ends deep inside the known obstacle

    ctrl = SafeTrajectoryController(irb140)
    worst, st_v, at_rest = _counterexample_run(irb140, ctrl, gap=0.01)
    assert st_v[0] == "solved"
    assert worst > 0.0, worst  # never touches the static obstacle while moving
    assert at_rest
    # the second volume appeared touching the moving gripper: no stop can be proved clear of it,
    # so the stop in force continues and is counted as unverified (honest, not silent)
    assert ctrl.unverified_stops > 0 and st_v[1] == Status.STOP_UNVERIFIED
    # ... while the stop in force keeps the proof it got at tick 0 (against the static obstacle)
    assert ctrl.unproved_stops == 0


def test_counterexample_with_an_admissible_second_volume_stays_verified(irb140):
    """The second volume appears far enough: every stop is verified, no unverified stop."""
    ctrl = SafeTrajectoryController(irb140)
    worst, statuses, at_rest = _counterexample_run(irb140, ctrl, gap=0.6)
    assert worst > 0.0
    assert ctrl.unverified_stops == 0 and ctrl.unproved_stops == 0
    assert "stop_unverified" not in statuses


def test_synchronised_stop_is_what_saves_the_counterexample(irb140):
    """With eq. (67) as the only manoeuvre the tick-0 command cannot be verified (its brake
    penetrates), so the robot stops at once instead; the synchronised stop verifies it."""
    from safe_traj.geometry.occupancy import TimedOccupancy as TO

    ver = StopVerifier(irb140, DT)
    occ = TO.single([SweptVolume.ball(OBSTACLE, 0.0)])
    q1, v1 = Q0 + DT * V0, V0
    assert not ver.verify(Q0, V0, np.zeros(6), eq67_stop(q1, v1, irb140.limits.accel_max, DT), occ).verified
    assert ver.verify(Q0, V0, np.zeros(6), synchronised_stop(q1, v1, irb140.limits.accel_max, DT), occ).verified


# ------------------------------------------------------------------ the claim, closed loop
HUMAN_SPEED = 1.6  # m/s (ISO 13855 walking speed), the obstacles' speed bound
RADIUS = 0.08
EDGES = np.linspace(0.0, 0.42, 22)  # s from now (20 ms slices); horizon > T_s + 2 dt


def _occupancy(centres: np.ndarray) -> TimedOccupancy:
    """Sound from the speed bound alone: over [t_i, t_{i+1}] each ball is within
    ρ + v_max t_{i+1} of where it is now, whatever it does."""
    slices = tuple(tuple(SweptVolume.ball(c, RADIUS + HUMAN_SPEED * t1, part=f"o{j}", model="test")
                         for j, c in enumerate(centres)) for t1 in EDGES[1:])
    return TimedOccupancy(slices[-1], EDGES, slices)


class _LinePath:
    """A straight TCP line at constant speed with a fixed tool orientation: the pre-programmed
    path a :class:`ScalingController` scales (the ``TimedPath`` protocol)."""

    def __init__(self, start: np.ndarray, end: np.ndarray, rotation: np.ndarray, speed: float = 0.5) -> None:
        self.start, self.end, self.rotation = start.copy(), end.copy(), rotation.copy()
        self._T = max(float(np.linalg.norm(end - start)) / speed, 1e-3)

    @property
    def duration(self) -> float:
        return self._T

    def position_velocity(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        s = min(max(t / self._T, 0.0), 1.0)
        vel = (self.end - self.start) / self._T if 0.0 <= t < self._T else np.zeros(3)
        return self.start + s * (self.end - self.start), vel


def closed_loop(model, seed: int, ticks: int = 120, factory=SafeTrajectoryController, path_factory=None) -> dict:
    """One closed loop of ``factory(model)`` against adversarial balls (module docstring).

    ``path_factory(model, path)``, when given, builds a path-scaling controller instead: the path
    is a straight TCP line from the start pose to the loop's target (the same target the QP's
    reference pulls toward)."""
    rng = np.random.default_rng(seed)
    data = model.create_data()
    lim = model.limits
    q = rng.uniform(np.maximum(lim.position_min, -2.0), np.minimum(lim.position_max, 2.0))
    v = np.zeros(6)
    # spin up: start moving fast (joint 4 fast, others random) without obstacles
    v = rng.uniform(-0.5, 0.5, 6) * lim.velocity_max
    v[3] = rng.choice([-1, 1]) * rng.uniform(0.5, 0.9) * lim.velocity_max[3]
    # obstacles placed near a moving link, outside the stop's reach at start
    a, b = model.capsule_endpoints(data, q)
    centres = []
    for _ in range(int(rng.integers(1, 3))):
        l = int(rng.choice(model.moving_capsules[2:]))
        p = a[l] + rng.uniform() * (b[l] - a[l])
        d = rng.normal(size=3)
        centres.append(p + d / np.linalg.norm(d) * rng.uniform(0.6, 1.2))
    centres = np.array(centres)
    # base case of the claim: the run starts with a verified stop (push the obstacles away until
    # the synchronised stop from the start state verifies against their occupancy)
    ver = StopVerifier(model, DT)
    start_stop = synchronised_stop(q, v, lim.accel_max, DT)
    out = np.any((start_stop.Q > lim.position_max) | (start_stop.Q < lim.position_min), axis=0)
    v[out] = -v[out]  # start moving away from a joint limit the stop would cross
    start_stop = synchronised_stop(q, v, lim.accel_max, DT)
    base = model.capsule_endpoints(data, q)[0][1].copy()
    for _ in range(30):
        if ver.verify(q, v, None, start_stop, _occupancy(centres)).verified:
            break
        away = centres - base
        centres = centres + 0.1 * away / np.linalg.norm(away, axis=1, keepdims=True)
    else:
        v = np.zeros(6)
    appear_at = int(rng.integers(10, 60)) if rng.uniform() < 0.6 else None
    target = model.capsule_endpoints(data, q)[1][5] + rng.normal(size=3) * 0.3
    if path_factory is None:
        ctrl = factory(model)
    else:
        model.forward(data, q, np.zeros(6))
        ctrl = path_factory(model, _LinePath(data.tcp_position, target, data.tcp_rotation))
    stats = dict(ticks=0, moving_contacts=0, infeasible=0, overrides=0, unverified=0, min_clear_moving=np.inf)
    visible = np.ones(len(centres), dtype=bool)
    pending = None
    if appear_at is not None:
        pending = rng.normal(size=3)
    for k in range(ticks):
        # a new obstacle appears out of view: admissible only if it cannot reach the stop in force
        # before it ends (it was "behind a wall" until now); otherwise it stays hidden
        if pending is not None and k >= appear_at:
            plan = ctrl.stop_in_force
            cand = data.tcp_position + pending / np.linalg.norm(pending) * rng.uniform(0.5, 0.9)
            states = plan.Q if plan is not None and plan.ticks else np.atleast_2d(q)
            dur = plan.duration if plan is not None else 0.0
            clear = min(_clearance_to_balls(model, data, s, cand, RADIUS) for s in states[:: max(1, len(states) // 12)])
            if clear > HUMAN_SPEED * (dur + 2 * DT) + 0.15:
                centres = np.vstack([centres, cand])
                visible = np.append(visible, True)
                pending = None
        occ = _occupancy(centres[visible])
        model.forward(data, q, v)
        e = target - data.tcp_position
        ref = TaskReference(data.tcp_position + np.clip(e, -0.004, 0.004), np.clip(3 * e, -1.0, 1.0),
                            data.tcp_rotation.copy(), np.zeros(3))
        res = ctrl.step(q, v, occ, ref)
        dg = res.diagnostics
        stats["ticks"] += 1
        stats["infeasible"] += dg.proposal_status == "brake_infeasible"
        stats["overrides"] += dg.override
        # the obstacles move at their bound, straight at the robot's closest moving link point
        a, b = model.capsule_endpoints(data, q)
        vel = np.zeros_like(centres)
        for j, c in enumerate(centres):
            best, tgt = np.inf, c
            for l in model.moving_capsules:
                ab = b[l] - a[l]
                t = np.clip((c - a[l]) @ ab / max(ab @ ab, 1e-12), 0, 1)
                pt = a[l] + t * ab
                if np.linalg.norm(pt - c) < best:
                    best, tgt = np.linalg.norm(pt - c), pt
            dvec = tgt - c
            vel[j] = HUMAN_SPEED * dvec / max(np.linalg.norm(dvec), 1e-12)
        # exact contact check at sub-steps, only while the robot moves
        for s in np.linspace(0.0, 1.0, 5):
            t = s * DT
            vs = v + t * res.u
            if np.any(np.abs(vs) > 1e-12) and visible.any():
                qs = q + t * v + 0.5 * t * t * res.u
                cl = _clearance_to_balls(model, data, qs, (centres + t * vel)[visible], RADIUS)
                stats["min_clear_moving"] = min(stats["min_clear_moving"], cl)
                stats["moving_contacts"] += cl <= 0.0
        centres = centres + DT * vel
        q, v = res.q_next, res.qdot_next
    stats["unverified"] = ctrl.unverified_stops
    stats["unproved"] = getattr(ctrl, "unproved_stops", 0)
    return stats


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_robot_at_rest_before_any_contact(irb140, seed):
    s = closed_loop(irb140, seed, ticks=100)
    assert s["moving_contacts"] == 0, s
    assert s["unproved"] == 0, s  # the induction's invariant: every executed stop has a proof


@pytest.mark.slow
@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_robot_at_rest_before_any_contact_long(irb140, seed):
    s = closed_loop(irb140, seed, ticks=150)
    assert s["moving_contacts"] == 0, s
    assert s["unproved"] == 0, s


def _verified_scaling(model, path):
    return VerifiedStop(ScalingController(model, path))


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_verified_speed_scaling_is_at_rest_before_any_contact(irb140, seed):
    """The claim is the wrapper's, not the QP's: speed scaling behind VerifiedStop, in the same
    closed loops (adversarial balls at their speed bound, late appearances), never moves in contact."""
    s = closed_loop(irb140, seed, ticks=100, path_factory=_verified_scaling)
    assert s["moving_contacts"] == 0, s
    assert s["unproved"] == 0, s


class _BareScaling(ScalingController):
    """Unverified speed scaling with the two attributes the harness reads."""

    unverified_stops = 0
    stop_in_force = None


def test_verified_scaling_loops_bite_and_bare_scaling_fails_them(irb140):
    """The scaling loops really exercise the wrapper (proposals overridden, obstacles close while
    moving), and bare speed scaling (eq. 67 brake, rows only) does touch an obstacle while moving
    in the same loops, so the property above can fail."""
    over, closest = 0, np.inf
    for seed in range(4):
        s = closed_loop(irb140, seed, ticks=100, path_factory=_verified_scaling)
        assert s["moving_contacts"] == 0, (seed, s)
        over += s["overrides"]
        closest = min(closest, s["min_clear_moving"])
    assert over > 0 and closest < 0.3, (over, closest)
    # seeds 10 and 18 (of 0-39, the only two) are loops where bare scaling moves into a ball
    for seed in (10, 18):
        assert closed_loop(irb140, seed, ticks=100, path_factory=_BareScaling)["moving_contacts"] > 0, seed
        s = closed_loop(irb140, seed, ticks=100, path_factory=_verified_scaling)
        assert s["moving_contacts"] == 0 and s["unproved"] == 0, (seed, s)


def test_closed_loop_exercises_infeasible_ticks_and_overrides(irb140):
    """The property above really bites: across fixed seeds the QP is infeasible on some ticks,
    proposals get overridden, obstacles get close, and still no contact while moving."""
    tot = dict(infeasible=0, overrides=0, contacts=0)
    closest = np.inf
    for seed in range(6):
        s = closed_loop(irb140, seed, ticks=100)
        tot["infeasible"] += s["infeasible"]
        tot["overrides"] += s["overrides"]
        tot["contacts"] += s["moving_contacts"]
        closest = min(closest, s["min_clear_moving"])
    assert tot["contacts"] == 0, tot
    assert tot["infeasible"] > 0 and tot["overrides"] > 0, tot
    assert closest < 0.3, closest


class _BareQP(QPController):
    """The unverified QP with the two attributes the harness reads."""

    unverified_stops = 0
    stop_in_force = None


def test_plain_qp_fails_the_same_closed_loop_check(irb140):
    """Sanity of the test harness: the bare QP in the same closed loops does touch obstacles
    while moving, so the harness can fail."""
    contacts = sum(closed_loop(irb140, seed, ticks=100, factory=_BareQP)["moving_contacts"] for seed in (2, 3))
    assert contacts > 0


# ------------------------------------------------------------------ time slicing
def test_time_slices_give_a_tighter_verdict_than_the_union(irb140):
    """An obstacle that arrives late: its union over the horizon touches the stop, its slices
    do not (it is far while the robot moves); the slices verify, the union does not."""
    ver = StopVerifier(irb140, DT)
    q = np.array([0.0, 0.3, 0.0, 0.0, 1.2, 0.0])
    v = 0.3 * irb140.limits.velocity_max
    plan = synchronised_stop(q, v, irb140.limits.accel_max, DT)
    data = irb140.create_data()
    a, b = irb140.capsule_endpoints(data, plan.Q[-1])
    p = b[5] + np.array([0.0, 0.0, 0.05])  # right where the gripper comes to rest
    far = SweptVolume.ball(p + np.array([2.0, 0, 0]), 0.05)
    near = SweptVolume.ball(p, 0.05)
    edges = np.array([0.0, plan.duration + DT, 2.0])
    sliced = TimedOccupancy((far, near), edges, ((far,), (near,)))
    union = TimedOccupancy.single((far, near), 2.0)
    assert ver.verify(q, v, None, plan, sliced).verified
    assert not ver.verify(q, v, None, plan, union).verified


def test_stop_longer_than_the_horizon_is_not_verified(irb140):
    ver = StopVerifier(irb140, DT)
    q = np.array([0.0, 0.3, 0.0, 0.0, 1.2, 0.0])
    v = 0.5 * irb140.limits.velocity_max
    plan = eq67_stop(q, v, irb140.limits.accel_max, DT)
    empty_long = TimedOccupancy.single((), plan.duration + 0.01)
    empty_short = TimedOccupancy.single((), plan.duration - 0.01)
    assert ver.verify(q, v, None, plan, empty_long).verified
    r = ver.verify(q, v, None, plan, empty_short)
    assert not r.verified and "horizon" in r.reason
    # through the controller: an occupancy too short for any stop never lets the robot move faster
    ctrl = SafeTrajectoryController(irb140)
    res = ctrl.step(q, v, TimedOccupancy.single((), 0.02), _reference(irb140, data := irb140.create_data(), q, v))
    assert res.diagnostics.override and not res.diagnostics.stop_verified
    assert ctrl.unproved_stops == 1  # moving with no stop in force and none verifiable: counted


def test_verification_is_conservative_against_a_dense_independent_check(irb140):
    """'verified' implies: dense sampling (5 sub-steps per tick, 41 points per link) finds every
    link clear of a ball obstacle, exact numpy distances."""
    rng = np.random.default_rng(7)
    ver = StopVerifier(irb140, DT)
    data = irb140.create_data()
    lim = irb140.limits
    checked = 0
    for _ in range(40):
        q = rng.uniform(0.5 * lim.position_min, 0.5 * lim.position_max)
        v = rng.uniform(-0.8, 0.8, 6) * lim.velocity_max
        u = rng.uniform(-1, 1, 6) * lim.accel_max
        q1, v1 = q + DT * v + 0.5 * DT * DT * u, v + DT * u
        for make in (synchronised_stop, eq67_stop):
            plan = make(q1, v1, lim.accel_max, DT)
            a, b = irb140.capsule_endpoints(data, plan.Q[len(plan.Q) // 2])
            c = a[4] + rng.normal(0, 0.15, 3)
            r = float(rng.uniform(0.02, 0.1))
            if not ver.verify(q, v, u, plan, TimedOccupancy.single([SweptVolume.ball(c, r)])).verified:
                continue
            checked += 1
            states = [q + s * DT * v + 0.5 * (s * DT) ** 2 * u for s in np.linspace(0, 1, 5)]
            for k in range(plan.ticks):
                states += [plan.Q[k] + t * plan.V[k] + 0.5 * t * t * plan.U[k] for t in np.linspace(0, DT, 5)]
            assert min(_clearance_to_balls(irb140, data, s, c, r) for s in states) > 0.0
    assert checked > 10


# ------------------------------------------------------------------ stops and interface
def test_stop_manoeuvres_respect_limits_stop_together_and_are_memoryless(irb140, rng):
    lim = irb140.limits
    for _ in range(30):
        q = rng.uniform(-1, 1, 6)
        v = rng.uniform(-1, 1, 6) * lim.velocity_max
        s = synchronised_stop(q, v, lim.accel_max, DT)
        e = eq67_stop(q, v, lim.accel_max, DT)
        for p in (s, e):
            assert np.all(np.abs(p.U) <= lim.accel_max * (1 + 1e-12))
            assert np.all(p.V[-1] == 0.0)
            assert p.duration <= 0.377 + DT + 1e-9
            np.testing.assert_allclose(p.Q[1:], p.Q[:-1] + DT * p.V[:-1] + 0.5 * DT * DT * p.U, atol=1e-12)
            np.testing.assert_allclose(p.V[1:], p.V[:-1] + DT * p.U, atol=1e-12)
        assert s.ticks == e.ticks
        # synchronised: the joint path stays on the current tangent q + λ v
        lam = (s.Q - q) @ v / (v @ v)
        np.testing.assert_allclose(s.Q, q + lam[:, None] * v, atol=1e-12)
        # memoryless: recomputed from tick k it is its own remainder
        k = s.ticks // 3
        for make, p in ((synchronised_stop, s), (eq67_stop, e)):
            again = make(p.Q[k], p.V[k], lim.accel_max, DT)
            assert again.ticks == p.ticks - k
            np.testing.assert_allclose(again.U, p.U[k:], atol=1e-9)


def test_robot_at_rest_stays_at_rest_and_every_controller_has_one_interface(irb140):
    from safe_traj.sim.path import irb140_demo_path

    q = np.array([0.0, 0.3, 0.0, 0.0, 1.2, 0.0])
    data = irb140.create_data()
    irb140.forward(data, q, np.zeros(6))
    touching = SweptVolume.ball(data.tcp_position, 0.2)
    ctrl = SafeTrajectoryController(irb140)
    ref = TaskReference(data.tcp_position + 0.01, np.array([0.5, 0, 0]), data.tcp_rotation.copy(), np.zeros(3))
    res = ctrl.step(q, np.zeros(6), [touching], ref)
    assert np.all(res.u == 0.0) and np.all(res.q_next == q) and np.all(res.qdot_next == 0.0)
    assert res.diagnostics.override and ctrl.unverified_stops == 0
    res = ctrl.step(q, np.zeros(6), [], ref)  # clear: it moves again, verified
    assert res.diagnostics.status == "solved" and res.diagnostics.stop_verified
    assert "verify" in res.diagnostics.stages_ms
    path = irb140_demo_path()
    for c in (QPController(irb140), ctrl, ScalingController(irb140, path),
              VerifiedStop(ScalingController(irb140, path))):
        assert isinstance(c, Controller)
        c.reset()
        r = c.step(q, np.zeros(6), TimedOccupancy.single([touching]), ref)
        assert np.all(np.isfinite(r.u))


def test_statuses_are_their_strings():
    assert Status.SOLVED == "solved" and str(Status.BRAKE_INFEASIBLE) == "brake_infeasible"
    assert f"{Status.STOP_CONTINUED}" == "stop_continued"


def test_braking_time_contradicting_the_acceleration_limits_is_rejected(irb140):
    bad = ControllerParameters(safety=SafetyParameters(braking_time=0.05))
    with pytest.raises(ConfigurationError, match=r"0\.05.*0\.377"):
        QPController(irb140, bad)
    with pytest.raises(ConfigurationError, match=r"0\.05"):
        SafeTrajectoryController(irb140, bad)
    QPController(irb140, replace(bad, safety=SafetyParameters(braking_time=0.5)))  # longer is only conservative


def test_chunk_inflation_covers_the_path_between_chunk_ends(irb140):
    """The robot's path bulges out of the hull of its chunk-end capsules: a point obstacle placed
    on the true link at mid-chunk, just outside conv(chunk ends) + radius, must fail verification
    (without the ε = τ²/8 max‖p̈‖ inflation it would pass)."""
    from safe_traj.geometry.distance import point_hull_distance
    from safe_traj.robot.controller import VerificationParameters

    rng = np.random.default_rng(11)
    lim = irb140.limits
    data = irb140.create_data()
    ver = StopVerifier(irb140, DT, VerificationParameters(chunk_ticks=16))
    hits = 0
    for _ in range(200):
        q = rng.uniform(0.5 * lim.position_min, 0.5 * lim.position_max)
        v = rng.choice([-1, 1], 6) * rng.uniform(0.7, 1.0, 6) * lim.velocity_max
        plan = eq67_stop(q, v, lim.accel_max, DT)
        if plan.ticks < 16:
            continue
        a0, b0 = (x.copy() for x in irb140.capsule_endpoints(data, plan.Q[0]))
        a1, b1 = (x.copy() for x in irb140.capsule_endpoints(data, plan.Q[16]))
        am, bm = (x.copy() for x in irb140.capsule_endpoints(data, plan.Q[8]))
        l = 5
        hull = np.vstack([a0[l], b0[l], a1[l], b1[l]])
        dev = float(point_hull_distance(bm[l][None], hull)[0])  # tip at mid-chunk, outside the chord hull
        if dev < 1e-3:
            continue
        # outward direction: from the tip's nearest hull point (dense sampling of the hull) to the tip
        lam = rng.dirichlet(np.ones(4), size=4000)
        pts = lam @ hull
        n = bm[l] - pts[np.argmin(np.linalg.norm(pts - bm[l], axis=1))]
        n /= np.linalg.norm(n)
        obstacle = bm[l] + n * (irb140.capsule_radii[l] - 0.2 * dev)  # inside the true capsule at mid-chunk
        assert _clearance_to_balls(irb140, data, plan.Q[8], obstacle, 0.0) < 0.0  # real contact
        occ = TimedOccupancy.single([SweptVolume.ball(obstacle, 0.0)])
        assert not ver.verify(q, v, None, plan, occ).verified
        hits += 1
        if hits >= 5:
            break
    assert hits >= 3, hits


def test_a_stop_crossing_a_joint_limit_is_not_verified(irb140):
    lim = irb140.limits
    q = lim.position_max - 0.05
    v = np.zeros(6)
    v[0] = 0.9 * lim.velocity_max[0]  # joint 1 runs into its limit while braking
    v[3] = 0.3 * lim.velocity_max[3]
    ver = StopVerifier(irb140, DT)
    r = ver.verify(q, v, None, eq67_stop(q, v, lim.accel_max, DT), TimedOccupancy.single(()))
    assert not r.verified and "limit" in r.reason
