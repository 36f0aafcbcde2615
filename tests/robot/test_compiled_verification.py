"""The compiled stop verifier (src/verify.cpp) against the Python oracle (verification.py).

Claim: for the same motion (state, optional command tick, stop plan) and occupancy, the
compiled verifier returns the reference's verdict and reason, its number of chunks, coal queries
and duration, and a separation within 1e-9 m (a penetration depth of a rejected motion: within
coal's EPA tolerance, 1e-6 m), on >= 1,000 random cases: both manoeuvres, with and
without a command tick, at rest, near contact (volumes placed on a link's swept path), several
time slices with shared and distinct volumes, horizons shorter than the stop, joint limits,
volumes of 1, 2 and up to 90 vertices (> 32: coal's hill-climbing support). An ε = 0 mutant (no inflation between chunk ends) fails
the independent inflation check of test_verified_stop.py and differs from the oracle here.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from safe_traj.geometry.occupancy import TimedOccupancy
from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.controller import StopVerifier, VerificationParameters, eq67_stop, synchronised_stop

cv = pytest.importorskip("safe_traj.robot.controller.compiled_verification")
from safe_traj.robot.controller import compiled  # noqa: E402

try:
    compiled.load_core()
except compiled.ConfigurationError as exc:  # pragma: no cover - the build failed
    pytest.skip(str(exc), allow_module_level=True)

DT = 0.004
SEP_TOL = 1e-9
EPA_TOL = 1e-6  # coal's default EPA tolerance, for penetration depths only


def _same(a, b) -> None:
    assert a.verified == b.verified, (a, b)
    assert a.reason == b.reason, (a.reason, b.reason)
    assert (a.chunks, a.queries) == (b.chunks, b.queries), (a, b)
    assert a.duration == pytest.approx(b.duration, abs=1e-15)
    if math.isinf(b.min_separation) or math.isinf(a.min_separation):
        assert a.min_separation == b.min_separation, (a, b)
    elif b.min_separation < 0.0 and not b.verified:
        # a penetration depth (coal's EPA, tolerance 1e-6): the support of a > 32-vertex set comes
        # from a different (equally exact) neighbour graph, so EPA may stop elsewhere within it
        assert abs(a.min_separation - b.min_separation) <= EPA_TOL, (a.min_separation, b.min_separation)
    else:
        assert abs(a.min_separation - b.min_separation) <= SEP_TOL, (a.min_separation, b.min_separation)


def _volume(rng, centre, label):
    kind = rng.choice(["ball", "capsule", "hull"])
    r = float(rng.choice([0.0, rng.uniform(0.005, 0.12)]))
    if kind == "ball":
        return SweptVolume.ball(centre, r, part=label, model="t")
    if kind == "capsule":
        return SweptVolume.capsule(centre, centre + rng.normal(size=3) * 0.2, r, part=label, model="t")
    k = int(rng.integers(3, 33)) if rng.random() < 0.7 else int(rng.integers(33, 90))
    return SweptVolume(centre + rng.normal(size=(k, 3)) * rng.uniform(0.01, 0.15), r, part=label, model="t")


def _random_case(rng, model, data):
    lim = model.limits
    q = rng.uniform(np.maximum(lim.position_min, -2.5), np.minimum(lim.position_max, 2.5))
    if rng.random() < 0.1:  # close to a joint limit: some stops cross it
        i = int(rng.integers(model.nq))
        q[i] = lim.position_max[i] - rng.uniform(0, 0.05)
    scale = rng.choice([0.0, 0.05, 0.3, 1.0]) if rng.random() > 0.05 else 0.0
    v = rng.uniform(-1, 1, model.nq) * lim.velocity_max * scale
    with_u = rng.random() < 0.6
    u = rng.uniform(-1, 1, model.nq) * lim.accel_max if with_u else None
    if with_u:
        q1 = q + DT * v + 0.5 * DT * DT * u
        v1 = v + DT * u
    else:
        q1, v1 = q, v
    plan = (synchronised_stop if rng.random() < 0.5 else eq67_stop)(q1, v1, lim.accel_max, DT)
    # occupancy: S slices; volumes near the links' current and final positions (near contact) or out
    a0, b0 = model.capsule_endpoints(data, plan.Q[0])
    a0, b0 = a0.copy(), b0.copy()
    a1, b1 = (x.copy() for x in model.capsule_endpoints(data, plan.Q[-1]))
    S = int(rng.integers(1, 6))
    horizon = plan.duration + DT * (1 if with_u else 0) + rng.choice([-0.05, 0.02, 0.2, 1.0])
    horizon = max(horizon, 0.01)
    edges = np.concatenate([[0.0], np.sort(rng.uniform(0, horizon, S - 1)), [horizon]])
    edges = np.unique(edges)
    S = edges.size - 1
    shared = []
    for j in range(int(rng.integers(0, 3))):
        l = int(rng.choice(model.moving_capsules))
        c = (a0[l] + b1[l]) / 2 + rng.normal(size=3) * rng.choice([0.02, 0.1, 0.4])
        shared.append(_volume(rng, c, f"shared{j}"))
    slices = []
    for s in range(S):
        vols = [v_ for v_ in shared if rng.random() < 0.7]
        for j in range(int(rng.integers(0, 4))):
            l = int(rng.choice(model.moving_capsules))
            w = rng.uniform()
            base = (a0[l] + w * (b0[l] - a0[l])) if rng.random() < 0.5 else (a1[l] + w * (b1[l] - a1[l]))
            offset = model.capsule_radii[l] + rng.uniform(-0.01, 0.08)
            d = rng.normal(size=3)
            c = base + d / np.linalg.norm(d) * offset if rng.random() < 0.7 else rng.uniform([-1, -1, 0], [1.5, 1, 1.5])
            vols.append(_volume(rng, c, f"s{s}v{j}"))
        slices.append(tuple(vols))
    union = tuple({id(v_): v_ for s in slices for v_ in s}.values())
    return q, v, u, plan, TimedOccupancy(union, edges, tuple(slices))


@pytest.mark.parametrize("chunk_ticks", [8, 3])
def test_thousand_random_motions_match_the_reference(irb140, chunk_ticks):
    p = VerificationParameters(chunk_ticks=chunk_ticks, margin=0.0 if chunk_ticks == 8 else 0.01)
    ref = StopVerifier(irb140, DT, p)
    comp = cv.CompiledStopVerifier(irb140, DT, p)
    rng = np.random.default_rng(5 + chunk_ticks)
    data = irb140.create_data()
    n = 1000 if chunk_ticks == 8 else 300
    seen = {"verified": 0, "contact": 0, "horizon": 0, "limit": 0, "queried": 0}
    for k in range(n):
        q, v, u, plan, occ = _random_case(rng, irb140, data)
        a = comp.verify(q, v, u, plan, occ)
        b = ref.verify(q, v, u, plan, occ)
        try:
            _same(a, b)
        except AssertionError as exc:
            raise AssertionError(f"case {k}: {exc}") from exc
        seen["verified"] += b.verified
        seen["contact"] += "reaches" in b.reason
        seen["horizon"] += "horizon" in b.reason
        seen["limit"] += "limit" in b.reason
        seen["queried"] += b.queries > 0
    assert comp.fallback_checks == 0
    # the campaign exercised every outcome, and coal on many of them (near contact)
    assert all(x >= 10 for x in seen.values()), seen


def test_large_volumes_use_the_reference(irb140):
    comp = cv.CompiledStopVerifier(irb140, DT)
    lim = irb140.limits
    q = np.zeros(6)
    v = 0.3 * lim.velocity_max
    big = SweptVolume(np.random.default_rng(0).normal(size=(300, 3)) * 0.1 + [0.8, 0, 0.6], 0.02)
    plan = eq67_stop(q, v, lim.accel_max, DT)
    occ = TimedOccupancy.single([big])
    _same(comp.verify(q, v, None, plan, occ), StopVerifier(irb140, DT).verify(q, v, None, plan, occ))
    assert comp.fallback_checks == 1


def test_epsilon_zero_mutant_differs_from_the_oracle(irb140):
    """Mutant: per-link reach R_l = 0 (so ε = 0, no inflation between chunk ends). On the same
    random campaign it must disagree with the oracle (verdict or separation) somewhere."""
    p = VerificationParameters(chunk_ticks=16)
    ref = StopVerifier(irb140, DT, p)
    comp = cv.CompiledStopVerifier(irb140, DT, p)
    comp._tick.set_verifier(np.zeros_like(comp._reach, dtype=float), np.ascontiguousarray(comp._support, dtype=float),
                            16, 0.0, 1e-6)
    rng = np.random.default_rng(7)
    data = irb140.create_data()
    differ = 0
    for _ in range(200):
        q, v, u, plan, occ = _random_case(rng, irb140, data)
        a, b = comp.verify(q, v, u, plan, occ), ref.verify(q, v, u, plan, occ)
        try:
            _same(a, b)
        except AssertionError:
            differ += 1
    assert differ > 0


def test_default_controller_verifies_in_the_core_and_backends_are_validated(irb140):
    from safe_traj.errors import ConfigurationError
    from safe_traj.robot.controller import SafeTrajectoryController

    ctrl = SafeTrajectoryController(irb140)
    assert ctrl.verifier_backend == "compiled" and isinstance(ctrl.verifier, cv.CompiledStopVerifier)
    assert SafeTrajectoryController(irb140, verifier_backend="reference").verifier_backend == "reference"
    with pytest.raises(ConfigurationError, match="verifier_backend"):
        SafeTrajectoryController(irb140, verifier_backend="bogus")


def test_aged_occupancies_reuse_the_packed_arrays_and_match(irb140):
    """An occupancy aged tick by tick (TimedOccupancy.aged) is checked on the arrays packed from
    the prediction; every check equals the oracle's on the aged occupancy."""
    rng = np.random.default_rng(9)
    ref = StopVerifier(irb140, DT)
    comp = cv.CompiledStopVerifier(irb140, DT)
    data = irb140.create_data()
    lim = irb140.limits
    for trial in range(20):
        q, v, u, plan, _ = _random_case(rng, irb140, data)
        a0, b0 = irb140.capsule_endpoints(data, plan.Q[0])
        edges = np.linspace(0.0, 0.6, 16)
        slices = tuple(tuple(_volume(rng, a0[l] + rng.normal(size=3) * 0.15, f"t{trial}s{s}l{l}")
                             for l in rng.choice(irb140.moving_capsules, 2)) for s in range(15))
        occ = TimedOccupancy(tuple(x for s in slices for x in s), edges, slices)
        for k in range(0, 60, 7):
            aged = occ.aged(k * DT)
            if aged is None:
                break
            plan = eq67_stop(q, v, lim.accel_max, DT)
            _same(comp.verify(q, v, None, plan, aged), ref.verify(q, v, None, plan, aged))
    assert comp._packed is not None and comp._view is not None


def test_a_robot_whose_tcp_frame_is_added_in_memory_verifies_in_the_core():
    """The UR5 preset's TCP frame is not in its URDF (the compiled tick cannot load it); the
    verifier needs no TCP and runs in the core, equal to the oracle."""
    from safe_traj.robot.presets import load_robot

    ur5 = load_robot("ur5").model
    ref = StopVerifier(ur5, DT)
    comp = cv.CompiledStopVerifier(ur5, DT)
    rng = np.random.default_rng(13)
    data = ur5.create_data()
    for k in range(150):
        q, v, u, plan, occ = _random_case(rng, ur5, data)
        a, b = comp.verify(q, v, u, plan, occ), ref.verify(q, v, u, plan, occ)
        try:
            _same(a, b)
        except AssertionError as exc:
            raise AssertionError(f"ur5 case {k}: {exc}") from exc
