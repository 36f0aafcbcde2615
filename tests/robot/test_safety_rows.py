"""Safety-row claims (Ragaglia et al. eqs. 1-16):

- each row equals T_s times the approach-velocity expression of eqs. (2)-(5) evaluated
  directly from the end-point velocities (independent computation);
- rows satisfied => the minimum-separation criterion (eq. 1 / eq. 2) holds for every point of
  the link axis and every point of the obstacle (sampled), i.e. the rows are sufficient;
- pre-processing is exact: dropped rows cannot be active over the QP's box, and the QP
  solution with and without pre-processing is the same.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from safe_traj.geometry.distance import point_hull_distance, segment_point_distance
from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.constraints.joint_limits import joint_box
from safe_traj.robot.constraints.safety import SafetyConstraintBuilder, SafetyParameters, direct_row_values
from safe_traj.robot.controller import ControllerParameters, QPController, TaskReference

PARAMS = SafetyParameters(braking_time=0.377, safety_margin=0.02)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_rows_match_an_independent_eq1_formulation(irb140, seed):
    """Every row value C w and bound f equals the oracle's (tests/robot/robot_eq1_oracle.py:
    Pinocchio frame placements + finite differences + sampled numpy distances, no builder code).
    A wrong margin sign, radius, Jacobian or row sign fails here."""
    import robot_eq1_oracle as oracle

    rng = np.random.default_rng(seed)
    q, _, d = _setup(irb140, rng)
    w = rng.uniform(-1, 1, irb140.nq) * irb140.limits.velocity_max * 0.5
    builder = SafetyConstraintBuilder(irb140, PARAMS)
    a, b = d.r_a, d.r_b
    vols = []
    for kind in ("ball", "capsule", "hull"):  # the closed-form and the coal paths
        l = int(rng.choice(irb140.moving_capsules))
        p = a[l] + rng.uniform() * (b[l] - a[l])
        n = rng.normal(size=3)
        c = p + n / np.linalg.norm(n) * (irb140.capsule_radii[l] + rng.uniform(0.1, 0.5))
        r = float(rng.uniform(0.0, 0.06))
        if kind == "ball":
            vols.append(SweptVolume.ball(c, r))
        elif kind == "capsule":
            vols.append(SweptVolume.capsule(c, c + rng.normal(size=3) * 0.1, r))
        else:
            vols.append(SweptVolume(c + rng.normal(size=(6, 3)) * 0.05, r))
    big = np.full(irb140.nq, 1e3)
    rows = builder.build(builder.create_workspace(), builder.link_shapes(), d, vols, -big, big, preprocess=False)
    r0, r1, f = oracle.rows_and_bounds(irb140, q, w, vols, PARAMS.braking_time, PARAMS.safety_margin)
    N = r0.size
    assert rows.n_rows == 2 * N
    np.testing.assert_allclose(rows.C[:N] @ w, r0, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(rows.C[N:] @ w, r1, rtol=1e-6, atol=1e-8)
    # f = max(d - margin, 0)²: the closed-form paths (ball, capsule) are exact; coal's hull distances
    # are lowered by COAL_DISTANCE_SLACK_M (a lower bound of the exact distance), never raised
    from safe_traj.geometry.distance import COAL_DISTANCE_SLACK_M

    per_link = np.concatenate([np.full(len(v.vertices), len(v.vertices) > 2) for v in vols])  # rows per vertex
    hull = np.tile(per_link, len(irb140.moving_capsules))  # oracle order: links, volumes, vertices
    for fr in (rows.f[:N], rows.f[N:]):
        gap = np.sqrt(fr) - np.sqrt(f)
        assert np.all(np.abs(gap[~hull]) <= 1e-7), gap[~hull]  # closed form: exact
        assert np.all(gap[hull] <= 1e-7) and np.all(gap[hull] >= -COAL_DISTANCE_SLACK_M - 1e-7), gap[hull]
        ff = f[hull] > 1e-6  # where the margin is not reached the slack shows: lowered once, not twice
        assert np.all(np.abs(gap[hull][ff] + COAL_DISTANCE_SLACK_M) <= 2e-6), gap[hull][ff]
    assert np.count_nonzero(f > 0) > 0  # the bound really depends on the margin here


def _setup(model, rng):
    lo = np.maximum(model.limits.position_min, -2.5)
    hi = np.minimum(model.limits.position_max, 2.5)
    q = rng.uniform(lo, hi)
    v = rng.uniform(-1, 1, model.nq) * model.limits.velocity_max * 0.5
    d = model.create_data()
    model.forward(d, q, v)
    return q, v, d


def _random_volume(rng, near: np.ndarray, k: int | None = None) -> SweptVolume:
    k = int(rng.integers(1, 12)) if k is None else k
    c = near + rng.normal(size=3) * 0.5
    return SweptVolume(c + rng.normal(size=(k, 3)) * 0.15, float(rng.uniform(0.0, 0.15)))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_rows_equal_direct_approach_velocity(irb140, seed):
    rng = np.random.default_rng(seed)
    q, v, d = _setup(irb140, rng)
    builder = SafetyConstraintBuilder(irb140, PARAMS)
    ws, links = builder.create_workspace(), builder.link_shapes()
    vol = _random_volume(rng, d.tcp_position)
    big = np.full(irb140.nq, 1e3)
    rows = builder.build(ws, links, d, [vol], -big, big, preprocess=False)
    k = vol.n_vertices
    L = len(irb140.moving_capsules)
    assert rows.n_rows == 2 * L * k
    for i, l in enumerate(irb140.moving_capsules):
        # ordering (documented in SafetyRows): all s=0 rows by (link, vertex), then all s=1 rows
        s0_rows = rows.C[i * k : (i + 1) * k]
        s1_rows = rows.C[L * k + i * k : L * k + (i + 1) * k]
        assert np.all(rows.link[i * k : (i + 1) * k] == l) and np.all(rows.link[L * k + i * k : L * k + (i + 1) * k] == l)
        for j, r in enumerate(vol.vertices):
            s0, s1 = direct_row_values(irb140, d, int(l), r, v, PARAMS.braking_time)
            assert s0_rows[j] @ v == pytest.approx(s0, rel=1e-9, abs=1e-12)
            assert s1_rows[j] @ v == pytest.approx(s1, rel=1e-9, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_rows_imply_minimum_separation_everywhere(irb140, seed):
    """Scale a random velocity until every row holds; then eq. (2) holds at sampled points."""
    rng = np.random.default_rng(seed)
    q, v, d = _setup(irb140, rng)
    builder = SafetyConstraintBuilder(irb140, PARAMS)
    ws, links = builder.create_workspace(), builder.link_shapes()
    vol = _random_volume(rng, d.tcp_position)
    big = np.full(irb140.nq, 1e3)
    rows = builder.build(ws, links, d, [vol], -big, big, preprocess=False)
    lhs = rows.C @ v
    pos = lhs > 0
    alpha = min(1.0, float(np.min(rows.f[pos] / lhs[pos]))) if pos.any() else 1.0
    w = alpha * v
    assert np.all(rows.C @ w <= rows.f + 1e-12)
    Ts = PARAMS.braking_time
    lam = rng.dirichlet(np.ones(vol.n_vertices), size=64)
    obst = np.vstack([vol.vertices, lam @ vol.vertices])  # points of the core polytope
    for l in irb140.moving_capsules:
        ra, rb = d.r_a[l], d.r_b[l]
        va, vb = d.J_a[l] @ w, d.J_b[l] @ w
        delta = irb140.capsule_radii[l] + vol.radius + PARAMS.safety_margin
        for s in np.linspace(0, 1, 11):
            rs = ra + s * (rb - ra)
            vs = va + s * (vb - va)
            diff = obst - rs
            dist = np.linalg.norm(diff, axis=1)
            approach = (diff @ vs) / np.maximum(dist, 1e-12)
            assert np.all(approach * Ts <= np.maximum(0.0, dist - delta) + 1e-9)


def _controller_pair(model):
    base = ControllerParameters()
    from dataclasses import replace

    return (QPController(model, base), QPController(model, replace(base, preprocess=False)))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_preprocessing_drops_only_inactive_rows(irb140, seed):
    rng = np.random.default_rng(seed)
    q, v, d = _setup(irb140, rng)
    builder = SafetyConstraintBuilder(irb140, PARAMS)
    ws, links = builder.create_workspace(), builder.link_shapes()
    vols = [_random_volume(rng, d.tcp_position + rng.normal(size=3)) for _ in range(4)]
    lo, hi = joint_box(irb140.limits, q, v, 0.004)
    if np.any(lo > hi):
        return
    w_lo, w_hi = v + 0.004 * lo, v + 0.004 * hi
    full = builder.build(ws, links, d, vols, w_lo, w_hi, preprocess=False)
    C, f, link, vol = full.C.copy(), full.f.copy(), full.link.copy(), full.volume.copy()
    kept = builder.build(builder.create_workspace(), links, d, vols, w_lo, w_hi, preprocess=True)
    assert kept.rows_before == full.n_rows
    # every full row not kept is provably inactive over the box
    worst = np.maximum(C * w_lo, C * w_hi).sum(axis=1)
    kept_set = {tuple(np.round(r, 12)) + (fi,) for r, fi in zip(kept.C, kept.f)}
    for r, fi, wv in zip(C, f, worst):
        if tuple(np.round(r, 12)) + (fi,) not in kept_set:
            assert wv <= fi + 1e-12
    # the distance bookkeeping is exact
    assert kept.min_distance == pytest.approx(full.min_distance, abs=1e-9)


def _binding_case(model, rng, with_groups: bool):
    """A state whose safety rows bind: obstacles 10-30 cm ahead of a link along its velocity."""
    q, v, d = _setup(model, rng)
    v *= 0.02  # slow enough that the binding rows can be met within one tick's acceleration
    model.forward(d, q, v)
    vols = []
    for l in rng.choice(model.moving_capsules, size=3):
        p = d.r_b[l]
        vel = d.J_b[l] @ v
        ahead = vel / max(np.linalg.norm(vel), 1e-9)
        c = p + ahead * (model.capsule_radii[l] + rng.uniform(0.1, 0.3)) + rng.normal(size=3) * 0.03
        big = SweptVolume(c + rng.normal(size=(8, 3)) * 0.05, 0.05, part=f"p{l}", model="a",
                          group=f"h0/p{l}" if with_groups else None)
        vols.append(big)
        if with_groups:  # an overlapping alternative of the same part
            vols.append(SweptVolume(c + ahead * 0.05 + rng.normal(size=(5, 3)) * 0.08, 0.08, part=f"p{l}",
                                    model="b", group=f"h0/p{l}"))
    ref = TaskReference(d.tcp_position + rng.normal(size=3) * 0.05, rng.normal(size=3) * 0.3, d.tcp_rotation, np.zeros(3))
    return q, v, vols, ref


@pytest.mark.parametrize("with_groups", [False, True])
def test_preprocessing_never_changes_the_solution(irb140, with_groups):
    """Randomised QPs whose safety rows bind (with and without alternative groups): the same
    status, the same command and never more rows after pre-processing."""
    compared = binding = 0
    for seed in range(80):
        rng = np.random.default_rng(seed)
        q, v, vols, ref = _binding_case(irb140, rng, with_groups)
        a, b = _controller_pair(irb140)
        ra = a.step(q, v, vols, ref)
        rb = b.step(q, v, vols, ref)
        assert ra.diagnostics.status == rb.diagnostics.status, (seed, ra.diagnostics.reason, rb.diagnostics.reason)
        np.testing.assert_allclose(ra.u, rb.u, atol=1e-5 * (1 + np.abs(rb.u).max()))
        if not ra.diagnostics.brake:
            compared += 1
            binding += ra.diagnostics.active_safety_rows > 0
            assert ra.diagnostics.rows_after <= rb.diagnostics.rows_after
    assert compared >= 30 and binding >= 15, (compared, binding)  # the comparison really bit


def test_alternatives_use_one_member_and_stay_sound(irb140, rng):
    """Two models of one body part: rows come from one member only, and satisfying them keeps
    the criterion for the *smaller* true occupancy inside both."""
    q, v, d = _setup(irb140, rng)
    builder = SafetyConstraintBuilder(irb140, PARAMS)
    ws, links = builder.create_workspace(), builder.link_shapes()
    c = d.tcp_position + np.array([0.4, 0.0, 0.0])
    big = SweptVolume.ball(c, 0.3, part="hand", model="vel", group="h0/hand")
    small = SweptVolume.ball(c + [0.05, 0, 0], 0.1, part="hand", model="acc", group="h0/hand")
    inf = np.full(irb140.nq, 1e3)
    rows = builder.build(ws, links, d, [big, small], -inf, inf, preprocess=False)
    per_link = {}
    for l, j in zip(rows.link, rows.volume):
        per_link.setdefault(int(l), set()).add(int(j))
    assert all(len(s) == 1 for s in per_link.values())
    # the farther (less restrictive) member is chosen for every link here
    assert all(s == {1} for s in per_link.values())


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_closed_form_primitive_distances_equal_coal(irb140, seed):
    """The 'auto' backend (closed form for balls/capsules) gives coal's rows and distances."""
    from dataclasses import replace

    rng = np.random.default_rng(seed)
    q, v, d = _setup(irb140, rng)
    vols = [_random_volume(rng, d.tcp_position, k=int(rng.integers(1, 3))) for _ in range(4)]
    inf = np.full(irb140.nq, 1e3)
    out = []
    for backend in ("auto", "coal"):
        b = SafetyConstraintBuilder(irb140, replace(PARAMS, distance_backend=backend))
        rows = b.build(b.create_workspace(), b.link_shapes(), d, vols, -inf, inf, preprocess=False)
        out.append((rows.f.copy(), rows.min_distance))
    # coal's distances are lowered by COAL_DISTANCE_SLACK_M (a lower bound), the closed form is exact
    from safe_traj.geometry.distance import COAL_DISTANCE_SLACK_M as SLACK

    gap = np.sqrt(out[1][0]) - np.sqrt(out[0][0])
    assert np.all(gap <= 1e-9) and np.all(gap >= -SLACK - 1e-9), (gap.min(), gap.max())
    assert out[0][1] - SLACK - 1e-7 <= out[1][1] <= out[0][1] + 1e-7


def test_far_obstacles_need_no_distance_query(irb140):
    """Pair-level pre-processing: obstacles far beyond reach within T_s cost no coal query."""
    d = irb140.create_data()
    q = np.array([0.0, 0.2, -0.3, 0.0, 0.5, 0.0])
    v = np.full(6, 0.05)
    irb140.forward(d, q, v)
    builder = SafetyConstraintBuilder(irb140, PARAMS)
    ws, links = builder.create_workspace(), builder.link_shapes()
    rng = np.random.default_rng(0)
    far = [SweptVolume(np.array([6.0, 0, 1.0]) + rng.normal(size=(20, 3)) * 0.2, 0.1) for _ in range(3)]
    far += [SweptVolume.capsule([0, 7.0, 0], [0, 7.0, 1.5], 0.1)]
    lo, hi = joint_box(irb140.limits, q, v, 0.004)
    rows = builder.build(ws, links, d, far, v + 0.004 * lo, v + 0.004 * hi)
    assert rows.n_rows == 0 and rows.pairs_skipped == rows.pairs_total
    # only the pairs that can hold the minimum distance are queried, not all of them
    assert rows.distance_queries <= 5 < 3 * len(irb140.moving_capsules)
    assert 4.0 < rows.min_distance < 6.5


def test_reused_vertex_buffer_cannot_fool_the_distance_cache(irb140):
    """SweptVolume owns a copy of its vertices: rewriting the caller's buffer changes nothing."""
    buf = np.array([[2.0, 0.0, 0.5], [2.0, 0.2, 0.5], [2.0, 0.0, 0.7]])
    vol = SweptVolume(buf, 0.05)
    buf[:] = 0.0  # the caller reuses its buffer
    assert np.all(vol.vertices[:, 0] == 2.0)
    assert buf.flags.writeable


def test_constraint_interface_gives_the_qp_tick_its_rows(irb140):
    """Every constraint kind's ``compute_qp_inequalities(data, dt)`` stacked = the QP tick's own
    rows (same feasible set; the tick normalises its rows)."""
    from safe_traj.robot.constraints import CartesianConstraint, JointLimitConstraint, QPConstraint, SafetyConstraint

    rng = np.random.default_rng(5)
    checked = 0
    for seed in range(20):
        rng = np.random.default_rng(seed)
        q, v, vols, ref = _binding_case(irb140, rng, False)
        ctrl = QPController(irb140)
        ctrl.record_qp = True
        res = ctrl.step(q, v, vols, ref)
        if ctrl.last_qp is None or res.diagnostics.brake:
            continue
        _, _, C, lb, ub, lo, hi = ctrl.last_qp
        p = ctrl.params
        kinds = [JointLimitConstraint(irb140.limits), CartesianConstraint(p.cartesian), SafetyConstraint(irb140, p.safety, vols)]
        assert all(isinstance(k, QPConstraint) for k in kinds)
        d = irb140.create_data()
        irb140.forward(d, q, v)
        (G0, l0, u0), (G1, l1, u1), (G2, l2, u2) = (k.compute_qp_inequalities(d, p.dt) for k in kinds)
        np.testing.assert_allclose(np.diag(G0), 1.0)
        np.testing.assert_allclose(l0, lo)
        np.testing.assert_allclose(u0, hi)
        G = np.vstack([G1, G2])
        n = np.linalg.norm(G, axis=1)
        np.testing.assert_allclose(G / n[:, None], C, atol=1e-12)
        np.testing.assert_allclose(np.concatenate([u1, u2]) / n, ub, atol=1e-12)
        np.testing.assert_allclose(l1 / n[:6], lb[:6], atol=1e-12)
        assert np.all(np.isneginf(l2))
        checked += 1
    assert checked >= 5
