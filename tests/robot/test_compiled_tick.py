"""The compiled tick (safe_traj._core) against the numpy reference, its independent oracle.

Claim: for the same inputs the compiled controller keeps exactly the reference's safety rows
(same rows in the same order, same link and volume of each, values within 1e-12), reaches the
same status with the same brake reason, and commands within 1e-9 rad/s² — on random ticks
(random states incl. joint-limit and high-speed cases, random balls/capsules/hulls/alternatives
groups, random references), on a moving obstacle field, and on ticks recorded from a closed-loop
simulation with the real occupancy predictor. Bad input gets the reference's statuses; a NaN
written into a volume after construction (which the reference ignores) brakes with a reason.
"""

from __future__ import annotations

import numpy as np
import pytest

from safe_traj.demo import initial_configuration
from safe_traj.sim.path import ProgressClock, irb140_demo_path
from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.controller import ControllerParameters, TaskReference, brake_command

compiled = pytest.importorskip("safe_traj.robot.controller.compiled")
try:
    compiled.load_core()
except compiled.ConfigurationError as exc:  # pragma: no cover - the build failed
    pytest.skip(str(exc), allow_module_level=True)

CompiledController = compiled.CompiledController
VolumeArrays = compiled.VolumeArrays

U_TOL = 1e-9


def _have_daqp() -> bool:
    try:
        import daqp  # noqa: F401
    except ImportError:
        return False
    return True


def _same_float(a: float, b: float, tol: float = 1e-12) -> bool:
    if np.isnan(a) or np.isnan(b):
        return bool(np.isnan(a) and np.isnan(b))
    if np.isinf(a) or np.isinf(b):
        return a == b
    return abs(a - b) <= tol * (1.0 + abs(b))


def compare(cc, rc, q, v, vols, ref, where=""):
    """One tick through both backends; assert equality; return the reference's result."""
    a = cc.step(q, v, vols, ref)
    b = rc.step(q, v, vols, ref)
    da, db = a.diagnostics, b.diagnostics
    assert (da.status, da.reason) == (db.status, db.reason), where
    assert da.brake == db.brake and a.command_valid == b.command_valid, where
    np.testing.assert_allclose(a.u, b.u, rtol=0, atol=U_TOL, err_msg=where)
    np.testing.assert_allclose(a.q_next, b.q_next, rtol=0, atol=U_TOL, err_msg=where)
    np.testing.assert_allclose(a.qdot_next, b.qdot_next, rtol=0, atol=U_TOL, err_msg=where)
    assert (da.rows_before, da.rows_after, da.pairs_total, da.pairs_skipped) == \
        (db.rows_before, db.rows_after, db.pairs_total, db.pairs_skipped), where
    assert _same_float(da.min_distance, db.min_distance), (where, da.min_distance, db.min_distance)
    assert set(da.stages_ms) == set(db.stages_ms), where
    if db.status not in ("brake_invalid_input", "brake_no_state") and rc.last_rows is not None and "kinematics" in db.stages_ms \
            and "constraints" in db.stages_ms:
        ra, rb = cc.last_rows, rc.last_rows
        assert ra.n_rows == rb.n_rows, where
        np.testing.assert_array_equal(ra.link, rb.link, err_msg=where)
        np.testing.assert_array_equal(ra.volume, rb.volume, err_msg=where)
        if rb.n_rows:
            np.testing.assert_allclose(ra.C, rb.C, rtol=1e-12, atol=1e-15, err_msg=where)
            np.testing.assert_allclose(ra.f, rb.f, rtol=1e-12, atol=1e-15, err_msg=where)
    return b


@pytest.fixture
def pair(irb140):
    return CompiledController(irb140), CompiledController(irb140, backend="reference")


def _random_volumes(rng, data, model):
    vols = []
    groups = ["g0", "g1"]
    for i in range(int(rng.integers(0, 9))):
        # centred near the robot (sometimes touching a link) or out in the cell
        if rng.random() < 0.3:
            li = int(rng.integers(len(model.capsules)))
            c = data.r_b[li] + rng.normal(size=3) * 0.15
        else:
            c = np.array([rng.uniform(0.2, 1.3), rng.uniform(-0.9, 0.9), rng.uniform(0.0, 1.1)])
        kind = rng.choice(["ball", "capsule", "hull"])
        r = float(rng.choice([0.0, rng.uniform(0.01, 0.15)]))
        group = str(rng.choice(groups)) if rng.random() < 0.35 else None
        if kind == "ball":
            vols.append(SweptVolume.ball(c, r, group=group))
        elif kind == "capsule":
            vols.append(SweptVolume.capsule(c, c + rng.normal(size=3) * 0.3, r, group=group))
        else:
            k = int(rng.integers(3, 33))
            vols.append(SweptVolume(c + rng.normal(size=(k, 3)) * rng.uniform(0.02, 0.2), r, group=group))
    return vols


def _random_state(rng, model):
    lim = model.limits
    lo = np.maximum(lim.position_min, -2.5)
    hi = np.minimum(lim.position_max, 2.5)
    q = rng.uniform(lo, hi)
    if rng.random() < 0.15:  # at a joint limit, moving towards it (box may empty)
        i = int(rng.integers(model.nq))
        q[i] = lim.position_max[i] if rng.random() < 0.5 else lim.position_min[i]
    v = rng.uniform(-1, 1, model.nq) * lim.velocity_max * rng.choice([0.05, 0.3, 1.0])
    return q, v


def _random_ticks(irb140, cc, rc, n, seed):
    rng = np.random.default_rng(seed)
    data = irb140.create_data()
    statuses = set()
    for k in range(n):
        q, v = _random_state(rng, irb140)
        irb140.forward(data, q, v)
        R = np.linalg.qr(rng.normal(size=(3, 3)))[0]
        R *= np.sign(np.linalg.det(R))
        ref = TaskReference(data.tcp_position + rng.normal(size=3) * 0.01, rng.normal(size=3) * 0.2,
                            R if rng.random() < 0.3 else data.tcp_rotation.copy(), rng.normal(size=3) * 0.1)
        vols = _random_volumes(rng, data, irb140)
        b = compare(cc, rc, q, v, vols, ref, where=f"random tick {k}")
        statuses.add(b.diagnostics.status)
    # the campaign exercised solved ticks and brakes (joint box and QP)
    assert "solved" in statuses and "brake_infeasible" in statuses, statuses


def test_random_ticks_match_the_reference(irb140, pair):
    _random_ticks(irb140, *pair, n=500, seed=7)


@pytest.mark.slow
def test_thousands_of_random_ticks_match_the_reference(irb140, pair):
    _random_ticks(irb140, *pair, n=4000, seed=8)


def test_obstacle_field_stream_matches_the_reference(irb140, pair):
    """The bench's moving field (6 hulls x 30 vertices + 8 capsules), closed loop, 1,200 ticks."""
    from safe_traj.bench.tick import _ObstacleField

    cc, rc = pair
    field = _ObstacleField(np.random.default_rng(0))
    path = irb140_demo_path(cycles=3)
    q = initial_configuration(irb140, path)
    v = np.zeros(6)
    data = irb140.create_data()
    irb140.forward(data, q, v)
    clock = ProgressClock(path)
    rows = daqp_direct = 0
    for k in range(1200):
        ref = clock.reference(0.004, data.tcp_position)
        b = compare(cc, rc, q, v, field.volumes(k * 0.004), ref, where=f"field tick {k}")
        d = b.diagnostics
        rows += d.rows_after
        if d.qp_status == "PROXQP_NOT_RUN" and d.status == "solved":
            assert d.solver_fallback and d.qp_iterations == 0 and d.max_violation <= 1e-6
            daqp_direct += 1
        q, v = b.q_next, b.qdot_next
        irb140.forward(data, q, v)
    assert rows > 0
    if _have_daqp():  # ticks of >= 256 rows: no ProxQP under the default budget, DAQP solved them in both
        assert daqp_direct > 0


def test_recorded_simulation_ticks_match_the_reference(irb140, monkeypatch):
    """Ticks recorded from the closed-loop simulation (default scenario, ragaglia occupancy):
    the QP tick inside the default verified controller sees exactly these inputs."""
    from safe_traj.geometry.occupancy import TimedOccupancy
    from safe_traj.robot.controller import compiled as compiled_module
    from safe_traj.sim.loop import run_simulation
    from safe_traj.sim.scenario import default_scenario

    recorded = []
    base = compiled_module.CompiledController

    class Recording(base):  # type: ignore[misc, valid-type]
        def step(self, q, qdot, occupancy, reference):
            vols = occupancy.volumes if isinstance(occupancy, TimedOccupancy) else occupancy
            recorded.append((np.array(q), np.array(qdot), list(vols), reference))
            return super().step(q, qdot, occupancy, reference)

    monkeypatch.setattr(compiled_module, "CompiledController", Recording)
    run_simulation(default_scenario(), seed=0, max_duration_s=1.2)
    monkeypatch.undo()
    assert len(recorded) > 200
    cc = CompiledController(irb140)
    rc = CompiledController(irb140, backend="reference")
    for k, (q, v, vols, ref) in enumerate(recorded):
        compare(cc, rc, q, v, vols, ref, where=f"recorded tick {k}")


def test_kinematics_equal_the_python_model(irb140):
    cc = CompiledController(irb140)
    rng = np.random.default_rng(3)
    d = irb140.create_data()
    ref = TaskReference.hold(np.zeros(3), np.eye(3))
    for _ in range(50):
        q, v = _random_state(rng, irb140)
        cc.step(q, v, [], ref)
        irb140.forward(d, q, v)
        P, J, tp, tr, TJ, tv, td = cc._core.kinematics()
        np.testing.assert_allclose(P, d.points, atol=1e-13)
        np.testing.assert_allclose(np.asarray(J).reshape(d.point_jacobians.shape), d.point_jacobians, atol=1e-13)
        np.testing.assert_allclose(tp, d.tcp_position, atol=1e-13)
        np.testing.assert_allclose(tr, d.tcp_rotation, atol=1e-13)
        np.testing.assert_allclose(TJ, d.tcp_jacobian, atol=1e-13)
        np.testing.assert_allclose(td, d.tcp_drift, atol=1e-11)


@pytest.mark.parametrize("preprocess", [True, False])
@pytest.mark.parametrize("distance_backend", ["auto", "coal"])
def test_parameter_variants_match(irb140, preprocess, distance_backend):
    from dataclasses import replace

    p = ControllerParameters()
    p = replace(p, preprocess=preprocess, safety=replace(p.safety, distance_backend=distance_backend))
    cc, rc = CompiledController(irb140, p), CompiledController(irb140, p, backend="reference")
    rng = np.random.default_rng(11)
    data = irb140.create_data()
    for k in range(60):
        q, v = _random_state(rng, irb140)
        irb140.forward(data, q, v)
        ref = TaskReference.hold(data.tcp_position + rng.normal(size=3) * 0.01, data.tcp_rotation.copy())
        compare(cc, rc, q, v, _random_volumes(rng, data, irb140), ref, where=f"variant tick {k}")


@pytest.mark.parametrize("weight", [0.0, 1e-3, 0.3])
def test_joint_damping_matches_and_acts(irb140, weight):
    """Both backends put the same W_q ‖q̇_{k+1}‖² term in the cost (same commands); a larger W_q
    gives a smaller next joint velocity on the same tick (the term is there in the core too)."""
    from dataclasses import replace

    p = replace(ControllerParameters(), weight_joint_velocity=weight)
    cc, rc = CompiledController(irb140, p), CompiledController(irb140, p, backend="reference")
    lo = CompiledController(irb140, replace(p, weight_joint_velocity=0.0))
    rng = np.random.default_rng(21)
    data = irb140.create_data()
    for k in range(40):
        q, v = _random_state(rng, irb140)
        irb140.forward(data, q, v)
        ref = TaskReference.hold(data.tcp_position + rng.normal(size=3) * 0.01, data.tcp_rotation.copy())
        b = compare(cc, rc, q, v, [], ref, where=f"damping tick {k}")
        a0 = lo.step(q, v, [], ref)
        if weight >= 0.3 and b.diagnostics.status == "solved" and a0.diagnostics.status == "solved":
            assert np.linalg.norm(b.qdot_next) <= np.linalg.norm(a0.qdot_next) + 1e-9, k


@pytest.mark.parametrize(
    "case",
    ["nan_q", "nan_v", "inf_v", "short_q", "long_v", "list_q", "q_out_of_limits", "nan_reference", "bad_reference_shape",
     "not_a_rotation", "not_a_reference", "not_a_volume", "not_a_sequence", "no_state"],
)
def test_bad_input_gets_the_reference_status_and_reason(irb140, case):
    path = irb140_demo_path()
    q = initial_configuration(irb140, path)
    v = np.full(6, 0.2)
    ref = path.sample(0.1)
    vols: object = [SweptVolume.ball([0.8, 0, 0.4], 0.1)]
    cc, rc = CompiledController(irb140), CompiledController(irb140, backend="reference")
    if case != "no_state":
        compare(cc, rc, q, v, vols, ref, where="good tick")
    if case == "nan_q":
        q = q.copy(); q[2] = np.nan
    elif case == "nan_v":
        v = v.copy(); v[0] = np.nan
    elif case == "inf_v":
        v = v.copy(); v[1] = np.inf
    elif case == "short_q":
        q = q[:5]
    elif case == "long_v":
        v = np.zeros(7)
    elif case == "list_q":
        q = [float(x) for x in q]
    elif case == "q_out_of_limits":
        q = q.copy(); q[1] = 2.5
    elif case == "nan_reference":
        ref = TaskReference(np.array([np.nan, 0, 0]), ref.velocity, ref.rotation, ref.angular_velocity)
    elif case == "bad_reference_shape":
        ref = TaskReference(np.zeros(2), ref.velocity, ref.rotation, ref.angular_velocity)
    elif case == "not_a_rotation":
        ref = TaskReference(ref.position, ref.velocity, 2.0 * ref.rotation, ref.angular_velocity)
    elif case == "not_a_reference":
        ref = "up"
    elif case == "not_a_volume":
        vols = [np.zeros((3, 3))]
    elif case == "not_a_sequence":
        vols = 42
    elif case == "no_state":
        q = np.full(6, np.nan)
    b = compare(cc, rc, q, v, vols, ref, where=case)
    expected = "brake_no_state" if case == "no_state" else ("solved" if case == "list_q" else "brake_invalid_input")
    assert b.diagnostics.status == expected


def test_nan_written_into_a_volume_brakes_with_a_reason(irb140):
    """The reference ignores it (its row builder drops NaN rows); the compiled tick brakes."""
    path = irb140_demo_path()
    q = initial_configuration(irb140, path)
    v = np.full(6, 0.2)
    cc = CompiledController(irb140)
    vol = SweptVolume(np.array([[0.8, 0.0, 0.4], [0.8, 0.1, 0.4], [0.9, 0.0, 0.5]]), 0.05, part="hand", model="acc")
    ok = cc.step(q, v, [SweptVolume.ball([1.2, 0, 0.4], 0.1), vol], path.sample(0.1))
    assert not ok.diagnostics.brake
    vol.vertices.setflags(write=True)
    vol.vertices[1, 2] = np.nan
    res = cc.step(q, v, [SweptVolume.ball([1.2, 0, 0.4], 0.1), vol], path.sample(0.1))
    d = res.diagnostics
    assert d.brake and d.status == "brake_invalid_input"
    assert "obstacle 1 (acc/hand)" in d.reason and "non-finite" in d.reason
    np.testing.assert_allclose(res.u, brake_command(v, irb140.limits.accel_max, 0.004))


def test_bad_volume_arrays_brake(irb140):
    path = irb140_demo_path()
    q = initial_configuration(irb140, path)
    v = np.zeros(6)
    cc = CompiledController(irb140)
    ref = path.sample(0.1)
    empty = VolumeArrays(np.zeros((0, 3)), np.array([0], dtype=np.int64), np.array([0.1]), np.array([-1], dtype=np.int64))
    res = cc.step(q, v, empty, ref)
    assert res.diagnostics.status == "brake_invalid_input" and "empty vertex set" in res.diagnostics.reason
    bad_r = VolumeArrays(np.zeros((1, 3)) + 2.0, np.array([1], dtype=np.int64), np.array([-0.1]), np.array([-1], dtype=np.int64))
    res = cc.step(q, v, bad_r, ref)
    assert res.diagnostics.status == "brake_invalid_input" and "radius" in res.diagnostics.reason
    mismatch = VolumeArrays(np.zeros((3, 3)) + 2.0, np.array([2], dtype=np.int64), np.array([0.1]), np.array([-1], dtype=np.int64))
    res = cc.step(q, v, mismatch, ref)
    assert res.diagnostics.status == "brake_invalid_input" and "disagree" in res.diagnostics.reason
    # the arrays path gives the same result as the objects path
    vols = [SweptVolume.ball([0.8, 0, 0.4], 0.1), SweptVolume.capsule([0.9, 0.2, 0.1], [0.9, 0.2, 0.7], 0.05, group="a"),
            SweptVolume.ball([0.9, 0.2, 0.4], 0.3, group="a")]
    a = CompiledController(irb140).step(q, v, VolumeArrays.from_volumes(vols), ref)
    b = CompiledController(irb140, backend="reference").step(q, v, vols, ref)
    np.testing.assert_allclose(a.u, b.u, atol=U_TOL)


def test_solver_failure_and_infeasibility_match(irb140):
    """ProxQP capped at 2 outer iterations fails on a feasible tick; both backends then solve the
    same QP with DAQP (the fallback) and agree; an obstacle on a fast arm is infeasible
    (certified by DAQP in both)."""
    from dataclasses import replace

    pytest.importorskip("daqp")
    path = irb140_demo_path()
    q = initial_configuration(irb140, path)
    v = np.array([0.5, -0.5, 0.5, 0.0, 0.3, 0.0])
    ref = path.sample(0.5)
    p = replace(ControllerParameters(), qp_max_iter=1, qp_max_iter_in=1, qp_eps_abs=1e-14)
    cc, rc = CompiledController(irb140, p), CompiledController(irb140, p, backend="reference")
    a = cc.step(q, v, [SweptVolume.ball([0.9, 0.0, 0.4], 0.1)], ref)
    b = compare(cc, rc, q, v, [SweptVolume.ball([0.9, 0.0, 0.4], 0.1)], ref, where="capped ProxQP")
    assert b.diagnostics.status == "solved" and b.diagnostics.solver_fallback, b.diagnostics
    assert a.diagnostics.solver_fallback
    # the fallback's command is the QP's optimum: ProxQP run to convergence finds the same
    full = CompiledController(irb140, replace(ControllerParameters(), qp_max_iter=10_000, qp_max_iter_in=1500,
                                              qp_work_budget=1e12))
    c = full.step(q, v, [SweptVolume.ball([0.9, 0.0, 0.4], 0.1)], ref)
    assert c.diagnostics.status == "solved" and not c.diagnostics.solver_fallback
    np.testing.assert_allclose(b.u, c.u, atol=1e-6)
    data = irb140.create_data()
    irb140.forward(data, q, v)
    # not exactly on a link end point: there a row is exactly zero in one backend and 1e-17 in the
    # other (rounding of the forward kinematics), a tie the exact pre-processing may break either way
    touching = SweptVolume.ball(data.r_b[3] + np.array([2e-3, -1e-3, 1.5e-3]), 0.05)
    cc, rc = CompiledController(irb140), CompiledController(irb140, backend="reference")
    b = compare(cc, rc, q, v * 3, [touching], ref, where="infeasible")
    assert b.diagnostics.status == "brake_infeasible" and "certificate" in b.diagnostics.reason


def test_large_volumes_match_and_huge_ones_fall_back_to_the_reference(irb140):
    """33-255 vertices: the core's complete-neighbour convex (exact support) equals the reference's
    qhull hull on random ticks; > 255 vertices: that tick runs the reference."""
    path = irb140_demo_path()
    q0 = initial_configuration(irb140, path)
    rng = np.random.default_rng(4)
    cc, rc = CompiledController(irb140), CompiledController(irb140, backend="reference")
    data = irb140.create_data()
    for k in range(40):
        q = q0 + rng.normal(size=6) * 0.2
        v = rng.normal(size=6) * 0.3
        irb140.forward(data, q, v)
        vols = []
        for _ in range(3):
            li = int(rng.integers(len(irb140.capsules)))
            c = data.r_b[li] + rng.normal(size=3) * 0.25
            nv = int(rng.integers(33, 120))
            vols.append(SweptVolume(c + rng.normal(size=(nv, 3)) * rng.uniform(0.03, 0.15), float(rng.uniform(0, 0.05))))
        compare(cc, rc, q, v, vols, path.sample(0.004), where=f"large hull tick {k}")
    assert cc.fallback_ticks == 0
    big = SweptVolume(rng.normal(size=(300, 3)) * 0.1 + [0.9, 0.1, 0.4], 0.05)
    compare(cc, rc, q0, np.full(6, 0.1), [big], path.sample(0.004), where="huge hull")
    assert cc.fallback_ticks == 1


def test_unknown_backend_is_a_configuration_error(irb140):
    with pytest.raises(compiled.ConfigurationError, match="backend"):
        CompiledController(irb140, backend="numba")


def test_iteration_caps_and_solver_choice_equal_the_reference():
    """Both backends size ProxQP's caps per tier and skip it (DAQP solves) by the same formula."""
    from safe_traj.robot.controller.qp import iteration_caps, proxqp_runs

    core = compiled.load_core()
    for budget in (500.0, 4000.0, 1e5):
        for inner in (1, 2, 10):
            for max_iter in (3, 100):
                p = core.Params()
                p.qp_work_budget, p.qp_max_iter_in, p.qp_max_iter = budget, inner, max_iter
                for cap in (16, 32, 64, 128, 256, 512, 1024, 2048, 4096):
                    assert tuple(core.qp_iteration_caps(p, cap)) == (*iteration_caps(cap, max_iter, inner, budget),
                                                                      proxqp_runs(cap, inner, budget)), (budget, inner, cap)
    assert proxqp_runs(128, 2, 4000.0) and not proxqp_runs(256, 2, 4000.0)
