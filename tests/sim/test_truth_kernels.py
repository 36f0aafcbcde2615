"""The simulator's compiled checks (safe_traj/sim/truth.py, src/sim_check.cpp) against independent formulations.

- ground truth: the C++ separation equals the numpy reference (``metrics.true_separation`` on
  ``agents.body_volumes``) on random robot states and skeletons, contacts included;
- segment-hull distance (the row re-check's GJK) equals the exact distance to the hull's facets;
- row re-check: equals a formulation written here from Ragaglia et al. eqs. (12)-(16) per link and
  vertex with exact hull distances (groups/alternatives included), and the numpy/coal
  ``RowChecker`` within coal's GJK accuracy. A wrong margin/sign in the C++ fails these.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial import ConvexHull, QhullError

from safe_traj.geometry.exact import segment_triangle_distance, segments_flat_hull_distance
from safe_traj.geometry.volume import SweptVolume
from safe_traj.sim import metrics as M
from safe_traj.sim.agents import body_volumes
from safe_traj.sim.truth import CompiledRowChecker, TruthSeparation, body_arrays, default_backend, pack_volumes

pytestmark = pytest.mark.skipif(default_backend() != "compiled", reason="safe_traj._core without the simulator checks")

SEEDS = st.integers(0, 2**32 - 1)


def _robot(rng: np.random.Generator, L: int = 5):
    ra = rng.normal(size=(L, 3)) * 0.5
    rb = ra + rng.normal(size=(L, 3)) * 0.3
    if L > 2:
        rb[2] = ra[2]  # a zero-length capsule (a ball)
    rr = rng.uniform(0.0, 0.12, size=L)
    return ra, rb, rr


def _skeleton(rng: np.random.Generator, near: np.ndarray) -> np.ndarray:
    P = near + rng.normal(size=(9, 3)) * rng.uniform(0.05, 0.6)
    if rng.random() < 0.2:
        P[3] = P[2]  # coincident points (merged by SweptVolume, kept by the arrays)
    return P


@settings(max_examples=150, deadline=None)
@given(SEEDS)
def test_true_separation_equals_reference(seed):
    rng = np.random.default_rng(seed)
    ra, rb, rr = _robot(rng)
    P = _skeleton(rng, ra[rng.integers(0, 5)])
    ts = TruthSeparation(rr)
    got = ts.separation(ra, rb, P)
    ref = M.true_separation(ra, rb, rr, body_volumes(P))
    assert got == pytest.approx(ref, abs=1e-12)


def test_true_separation_contact_and_backends_agree():
    rng = np.random.default_rng(3)
    ra, rb, rr = _robot(rng)
    P = _skeleton(rng, 0.5 * (ra[0] + rb[0]))
    P[:] = 0.5 * (ra[0] + rb[0]) + 0.01 * rng.normal(size=(9, 3))  # the whole body on link 0's axis
    c, r = TruthSeparation(rr, backend="compiled"), TruthSeparation(rr, backend="reference")
    assert c.separation(ra, rb, P) < 0
    assert c.separation(ra, rb, P) == pytest.approx(r.separation(ra, rb, P), abs=1e-12)
    V, counts, radii = body_arrays(P)
    assert V.shape == (int(counts.sum()), 3) and radii.shape == counts.shape


@settings(max_examples=150, deadline=None)
@given(SEEDS, st.integers(1, 4))
def test_segment_flat_part_distance_equals_numpy(seed, k):
    from safe_traj import _core

    rng = np.random.default_rng(seed)
    p, q = rng.normal(size=3), rng.normal(size=3)
    V = rng.normal(size=(k, 3))
    if k == 4:  # a planar quad (the thorax)
        V[3] = V[0] + (V[1] - V[0]) * rng.random() + (V[2] - V[0]) * rng.random()
    if rng.random() < 0.3:  # through the part
        q = 2 * V.mean(axis=0) - p
    ref = float(segments_flat_hull_distance(p[None], q[None], V)[0])
    assert _core.sim_segment_part_distance(p, q, V) == pytest.approx(ref, abs=1e-12)


def _exact_hull_distance(p: np.ndarray, q: np.ndarray, V: np.ndarray) -> float:
    """Segment to conv(V), exact: 0 if an end point is inside or the segment crosses a facet, else
    the least segment-facet distance (the closest hull point lies on a facet)."""
    if V.shape[0] <= 3:
        return float(segments_flat_hull_distance(p[None], q[None], V if V.shape[0] <= 2 else V)[0])
    try:
        h = ConvexHull(V)
    except QhullError:
        pytest.skip("degenerate random hull")
    for x in (p, q):
        if np.all(h.equations[:, :3] @ x + h.equations[:, 3] <= 0):
            return 0.0
    return float(min(segment_triangle_distance(p[None], q[None], *V[s])[0] for s in h.simplices))


@settings(max_examples=150, deadline=None)
@given(SEEDS, st.integers(1, 40))
def test_segment_hull_distance_is_exact(seed, k):
    from safe_traj import _core

    rng = np.random.default_rng(seed)
    p, q = rng.normal(size=3) * 0.5, rng.normal(size=3) * 0.5
    V = rng.normal(size=(k, 3)) * rng.uniform(0.05, 0.8) + rng.normal(size=3)
    got = _core.sim_segment_hull_distance(p, q, V)
    assert got == pytest.approx(_exact_hull_distance(p, q, V), abs=1e-9)


# ---------------------------------------------------------------------------------------- row check
def _volumes(rng: np.random.Generator, ra: np.ndarray, n_vol: int) -> list[SweptVolume]:
    vols = []
    for j in range(n_vol):
        k = int(rng.choice([1, 2, 3, 5, 8, 20]))
        c = ra[rng.integers(0, ra.shape[0])] + rng.normal(size=3) * 0.6
        V = c + rng.normal(size=(k, 3)) * 0.15
        group = [None, None, "h0/head", "h0/thorax"][rng.integers(0, 4)]
        vols.append(SweptVolume(V, float(rng.uniform(0.0, 0.15)), part=f"p{j}", model="m", group=group))
    return vols


def _independent_max_violation(ra, rb, Ja, Jb, w, moving, rr, Ts, margin, vols) -> float:
    """Ragaglia et al. eqs. (12)-(16) per link and vertex, written out; exact hull distances."""
    worst = -math.inf
    for l in moving:
        a, b = ra[l], rb[l]
        va, vb = Ja[l] @ w, Jb[l] @ w
        exc = []
        for vol in vols:
            e = -math.inf
            rows = []
            for v in vol.vertices:
                ca = Ts * (v - a) @ Ja[l]  # eq. (12): T_s (v - a)^T J_a
                cb = Ts * ((v - a) @ Jb[l] - (b - a) @ Ja[l])  # eqs. (15)-(16)
                rows += [(ca, Ts * (v - a) @ va), (cb, Ts * ((v - a) @ vb - (b - a) @ va))]
            if max(lhs for _, lhs in rows) > 0.0:
                d = _exact_hull_distance(a, b, vol.vertices) - rr[l] - vol.radius
                f = max(d - margin, 0.0) ** 2
                e = max((lhs - f) / max(np.linalg.norm(c), 1e-12) for c, lhs in rows)
            exc.append(e)
        groups: dict[str, list[float]] = {}
        for vol, e in zip(vols, exc):
            if vol.group:
                groups.setdefault(vol.group, []).append(e)
            else:
                worst = max(worst, e)
        for es in groups.values():
            worst = max(worst, min(es))
    return worst


def _state(seed: int, n_vol: int):
    rng = np.random.default_rng(seed)
    L, n = 5, 6
    ra, rb, rr = _robot(rng, L)
    Ja, Jb = rng.normal(size=(L, 3, n)), rng.normal(size=(L, 3, n))
    w = rng.normal(size=n) * rng.choice([1e-3, 0.1, 1.0])
    moving = np.array(sorted(rng.choice(L, size=int(rng.integers(1, L + 1)), replace=False)))
    return rng, ra, rb, rr, Ja, Jb, w, moving, _volumes(rng, ra, n_vol)


@settings(max_examples=80, deadline=None)
@given(SEEDS, st.integers(1, 7))
def test_row_check_equals_independent_formulation(seed, n_vol):
    rng, ra, rb, rr, Ja, Jb, w, moving, vols = _state(seed, n_vol)
    Ts, margin = 0.38, float(rng.choice([0.0, 0.05, 0.2]))
    lengths = np.linalg.norm(rb - ra, axis=1)
    chk = CompiledRowChecker(rr, lengths, moving, Ts, margin)
    got = chk.max_violation(ra, rb, Ja, Jb, w, tuple(vols))
    ref = _independent_max_violation(ra, rb, Ja, Jb, w, moving, rr, Ts, margin, vols)
    assert got == pytest.approx(ref, abs=1e-9, rel=1e-9)
    # the numpy/coal reference agrees within coal's GJK accuracy (~1e-6 m on the distance)
    coal = chk.reference.max_violation(ra, rb, Ja, Jb, w, vols)
    if math.isfinite(ref) or math.isfinite(coal):
        assert got == pytest.approx(coal, abs=1e-4)
    else:
        assert got == coal


def test_row_check_flags_a_violated_row_and_respects_groups():
    """A hand-built case: one link moving toward one ball at distance d; the row of eq. (12) is
    T_s (v - a)·v_a <= max(d - margin, 0)^2, violated just above and held just below."""
    ra, rb = np.array([[0.0, 0.0, 0.0]]), np.array([[0.0, 0.0, 0.3]])
    rr = np.array([0.05])
    Ja = np.zeros((1, 3, 3))
    Ja[0] = np.eye(3)  # v_a = w
    Jb = Ja.copy()
    v = np.array([1.0, 0.0, 0.0])
    ball = SweptVolume(v, 0.1)
    d = 1.0 - 0.05 - 0.1
    Ts, margin = 0.4, 0.05
    f = (d - margin) ** 2
    chk = CompiledRowChecker(rr, np.array([0.3]), np.array([0]), Ts, margin)
    for speed, sign in ((f / Ts * 1.01, 1), (f / Ts * 0.99, -1)):
        w = np.array([speed, 0.0, 0.0])
        ex = chk.max_violation(ra, rb, Ja, Jb, w, (ball,))
        assert np.sign(ex) == sign
        x = Ts * speed - f  # both rows have this left side; eq. (15)'s row is T_s (v - b) (norm T_s |v - b|)
        assert ex == pytest.approx(max(x / Ts, x / (Ts * math.sqrt(1.0 + 0.3**2))), rel=1e-12)
    # an alternatives group counts with its best member: a far alternative satisfies the group
    w = np.array([f / Ts * 1.5, 0.0, 0.0])
    g1 = SweptVolume(v, 0.1, group="h0/head")
    g2 = SweptVolume(v * 3.0, 0.1, group="h0/head")
    assert chk.max_violation(ra, rb, Ja, Jb, w, (g1,)) > 0
    assert chk.max_violation(ra, rb, Ja, Jb, w, (g1, g2)) <= 0


def test_pack_volumes_groups_in_order_of_first_appearance():
    vols = [SweptVolume(np.zeros(3), 0.1, group="b"), SweptVolume(np.ones(3), 0.1),
            SweptVolume(np.ones((2, 3)) * [[1], [2]], 0.2, group="a"), SweptVolume(np.ones(3) * 2, 0.1, group="b")]
    V, counts, radii, groups = pack_volumes(vols)
    assert counts.tolist() == [1, 1, 2, 1] and groups.tolist() == [0, -1, 1, 0] and V.shape == (5, 3)


# ---------------------------------------------------------------------------------------- adversaries
@settings(max_examples=60, deadline=None)
@given(SEEDS)
def test_adversary_kernels_equal_numpy_to_the_bit(seed):
    """The compiled _accept and points_to_capsules make the numpy reference's choices (bit-equal
    distances, equal verdicts), so an adversary's trajectory does not depend on the backend."""
    from safe_traj.human.limits import HumanLimits
    from safe_traj.sim.motion import bounded as B
    from safe_traj.sim.motion.keyframe import neutral_pose

    rng = np.random.default_rng(seed)
    dyn = B.BoundedHumanDynamics(HumanLimits.ragaglia2018(backward_speed=float(rng.choice([0.0, 0.5]))), 0.004,
                                 neutral_pose(1.0, 0.0, float(rng.uniform(-3, 3))))
    P = dyn.p + rng.normal(size=(24, 12)) * rng.choice([0.01, 0.1, 0.5, 1.5])
    V = rng.normal(size=(24, 12)) * rng.choice([0.01, 0.3, 1.0, 3.0])
    V[::3, :3] = 0.0
    np.testing.assert_array_equal(dyn._accept(P, V), dyn._accept_reference(P, V))
    S = rng.normal(size=(24, 14, 3))
    sa = rng.normal(size=(7, 3))
    sb = sa + rng.normal(size=(7, 3)) * 0.3
    sb[2] = sa[2]
    r = rng.uniform(0.0, 0.1, 7)
    np.testing.assert_array_equal(B.points_to_capsules(S, sa, sb, r), B.points_to_capsules_reference(S, sa, sb, r))
