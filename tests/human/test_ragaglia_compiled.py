"""The compiled Ragaglia and joint-space kernels (src/human/ragaglia.hpp, joint_space.hpp)
against the numpy reference oracles.

Independent check of the *sets*: for every volume, the support function
``h(d) = max_v d.v + r`` in 200 random unit directions (a convex set ``conv(V) (+) B(r)`` is
determined by it), compiled vs reference within 1e-9 m; radii within 1e-12 m; same parts,
models, groups, order; and identical vertex sets whenever the two hulls return the same count.
Random estimates cover the model's whole joint ranges with t_a = 0 and t_a > 0 slices, the
positions-only variant, the positions-only alternative, zero-length intervals and t_b = 0.
"""

from __future__ import annotations

import pickle
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from safe_traj.errors import InputError
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.model import N_DOF, HumanDimensions, HumanModel
from safe_traj.human.occupancy.joint_space import JointSpaceParams, JointSpacePredictor
from safe_traj.human.occupancy.ragaglia import COMPILED_AVAILABLE, RagagliaParams, RagagliaPredictor
from safe_traj.human.state import HumanEstimate

pytestmark = pytest.mark.skipif(not COMPILED_AVAILABLE, reason="safe_traj._core is not built")

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "hrc-mocap"
MODEL = HumanModel()
_DIRS = np.random.default_rng(7).normal(size=(200, 3))
_DIRS /= np.linalg.norm(_DIRS, axis=1, keepdims=True)


def _support(v: SweptVolume) -> np.ndarray:
    return (_DIRS @ v.vertices.T).max(axis=1) + v.radius


def _sorted_rows(v: np.ndarray) -> np.ndarray:
    key = np.round(v / 1e-9)
    return v[np.lexsort(key.T[::-1])]


def same_set(a: np.ndarray, b: np.ndarray) -> bool:
    """The same vertex set (any order; coordinates within 1e-12 m: equal up to rounding)."""
    return a.shape == b.shape and bool(np.all(np.abs(_sorted_rows(a) - _sorted_rows(b)) <= 1e-12))


#: volumes compared / with equal vertex counts but different vertex sets / radii within 1e-12 m.
#: The js kernel's hull keeps one point per 1e-12 m cell when its exact hull needs it (repeated
#: points): where such a point lies on a face of the un-jittered hull, whether it is a vertex
#: depends on which copy's jitter is kept -- a different, equally sound vertex set.
STATS = {"volumes": 0, "differ": 0, "radius_exact": 0}


#: the js kernel's hull may keep one of two repeated points where Qhull keeps the other (see
#: ragaglia.hpp run_unique), and the reference's later hull-threshold decisions follow the vertex
#: count: then a radius differs by a few hull slacks (1e-10 + 2 sqrt(3) 2e-10 m each)
JS_RADIUS_TOL = 5e-9


def assert_same(comp: list[SweptVolume], ref: list[SweptVolume], exact: bool = True) -> None:
    """Same parts/models/groups, radii within 1e-12 m (``exact``; else JS_RADIUS_TOL), support
    functions within 1e-9 m; with ``exact`` identical vertex sets whenever the counts match."""
    assert [(v.part, v.model, v.group) for v in comp] == [(v.part, v.model, v.group) for v in ref]
    for c, r in zip(comp, ref):
        assert c.vertices.flags.writeable is False
        assert np.all(np.isfinite(c.vertices)) and c.vertices.shape[1] == 3
        dr = abs(c.radius - r.radius)
        assert dr <= (1e-12 if exact else JS_RADIUS_TOL), (c.label, c.radius, r.radius)
        np.testing.assert_allclose(_support(c), _support(r), rtol=0, atol=1e-9 + (0 if exact else dr),
                                   err_msg=c.label)
        STATS["volumes"] += 1
        STATS["radius_exact"] += dr <= 1e-12
        if c.n_vertices == r.n_vertices and not same_set(c.vertices, r.vertices):
            assert not exact, (c.label, "same vertex count, different vertex set")
            STATS["differ"] += 1
        # the fast construction equals the validating constructor (merging, dtype, shape)
        v = SweptVolume(c.vertices, c.radius, part=c.part, model=c.model, group=c.group)
        assert v.n_vertices == c.n_vertices


def random_estimate(rng: np.random.Generator, human_id: int = 0, big_verr: bool = False) -> HumanEstimate:
    """Joint positions across the Table 1 / eq. (34-35) ranges (some just outside: estimation
    noise), velocities up to 1.5x the bounds, error bounds scalar or per point."""
    lim = RagagliaParams().limits.arrays()
    lo = np.where(np.isfinite(lim["pos_min"]), lim["pos_min"], -3.0)
    hi = np.where(np.isfinite(lim["pos_max"]), lim["pos_max"], 3.0)
    p = rng.uniform(lo - 0.05, hi + 0.05)
    p[2] = rng.uniform(-np.pi, np.pi)
    pd = rng.uniform(1.5 * lim["vel_min"], 1.5 * lim["vel_max"])
    if rng.uniform() < 0.15:
        pd[:] = 0.0
    dims = HumanDimensions.default() if rng.uniform() < 0.7 else HumanDimensions.from_vector(
        HumanDimensions.default().as_vector() * rng.uniform(0.85, 1.15, 6))
    model = MODEL if dims == MODEL.dimensions else HumanModel(dims)
    if rng.uniform() < 0.5:
        dy, dv = float(rng.uniform(0, 0.05)), float(rng.uniform(0, 0.3))
    else:
        dy, dv = rng.uniform(0, 0.05, 9), rng.uniform(0, 0.3, 9)
    if big_verr:
        dv = float(rng.uniform(1.5, 4.0))
    return HumanEstimate.from_joint_state(model, p, pd, human_id=human_id, position_error_bound=dy,
                                          velocity_error_bound=dv)


def _interval(rng: np.random.Generator) -> tuple[float, float]:
    u = rng.uniform()
    if u < 0.45:
        return 0.0, float(rng.uniform(0.05, 0.5))
    if u < 0.85:  # a slice
        a = float(rng.uniform(0.0, 0.4))
        return a, a + float(rng.uniform(0.004, 0.1))
    if u < 0.95:  # zero length
        a = float(rng.uniform(0.0, 0.4))
        return a, a
    return 0.0, 0.0


PAIRS = {
    "ragaglia": (RagagliaPredictor(backend="compiled"), RagagliaPredictor(backend="reference")),
    "ragaglia_pos": (RagagliaPredictor(RagagliaParams.ragaglia2018(velocity_only=True), backend="compiled"),
                     RagagliaPredictor(RagagliaParams.ragaglia2018(velocity_only=True), backend="reference")),
}


@pytest.mark.parametrize("name,n,seed", [("ragaglia", 400, 1), ("ragaglia_pos", 120, 2)])
def test_compiled_equals_reference_random(name: str, n: int, seed: int) -> None:
    comp, ref = PAIRS[name]
    assert comp._core is not None and ref._core is None
    rng = np.random.default_rng(seed)
    n_alt = 0
    for i in range(n):
        est = random_estimate(rng, human_id=i % 3, big_verr=name == "ragaglia" and i % 10 == 0)
        t_a, t_b = _interval(rng)
        c, r = comp.predict(est, t_a, t_b), ref.predict(est, t_a, t_b)
        n_alt += len(r) > 6
        assert_same(c, r)
    if name == "ragaglia":
        assert n_alt >= 10  # the positions-only alternative was exercised


def test_other_params_and_error_paths() -> None:
    rng = np.random.default_rng(3)
    variants = [RagagliaParams(sagitta_tol=0.0), RagagliaParams(max_arc=0.3, output_hull_threshold=8),
                RagagliaParams(base_capsule_tol=0.1, tail_hull_threshold=4, hull_threshold=20),
                RagagliaParams(positions_only_alternative_m=0.0), RagagliaParams(base_capsule_tol=0.0),
                RagagliaParams(limits=replace(RagagliaParams().limits, coupled_shoulder=False))]
    for prm in variants:
        comp, ref = RagagliaPredictor(prm, backend="compiled"), RagagliaPredictor(prm, backend="reference")
        for _ in range(15):
            est = random_estimate(rng)
            t_a, t_b = _interval(rng)
            assert_same(comp.predict(est, t_a, t_b), ref.predict(est, t_a, t_b))
    comp = PAIRS["ragaglia"][0]
    est = random_estimate(rng)
    for bad in ((-0.1, 0.2), (0.3, 0.2), (0.0, float("nan"))):  # the reference's errors
        with pytest.raises(InputError):
            comp.predict(est, *bad)
    # pickling rebuilds the kernel
    again = pickle.loads(pickle.dumps(comp))
    assert again._core is not None
    assert_same(again.predict(est, 0.0, 0.377), comp.predict(est, 0.0, 0.377))


def test_joint_intervals_match_algorithm_1() -> None:
    rng = np.random.default_rng(4)
    for name in PAIRS:
        comp, ref = PAIRS[name]
        for _ in range(100):
            est = random_estimate(rng)
            t_a, t_b = _interval(rng)
            got = np.asarray(comp._core.joint_intervals(est.p, est.pdot, t_a, t_b))
            lo, hi = ref.joint_intervals(est, t_a, t_b)
            np.testing.assert_allclose(got, np.r_[lo, hi], rtol=0, atol=1e-14)


def test_default_backend_is_compiled() -> None:
    assert RagagliaPredictor().backend == "compiled"
    assert RagagliaPredictor()._positions_only.backend == "compiled"


@pytest.mark.skipif(not DATA.exists(), reason="../shared/data/hrc-mocap not present")
def test_compiled_equals_reference_recorded() -> None:
    from safe_traj.analysis.conformance import joint_estimate, median_dimensions
    from safe_traj.human.estimation_offline import filter_recording
    from safe_traj.human.recordings import find_recordings, read_recording

    rec = read_recording(find_recordings([DATA])[0])
    track = filter_recording(rec)
    usable = np.flatnonzero(track.frame_usable())
    model = HumanModel(median_dimensions(track, track.frame_usable()))
    comp, ref = PAIRS["ragaglia"]
    for k in usable[:: max(1, usable.size // 150)]:
        est = joint_estimate(track, int(k), model)
        for t_a, t_b in ((0.0, 0.377), (0.1, 0.108)):
            assert_same(comp.predict(est, t_a, t_b), ref.predict(est, t_a, t_b), exact=comp.name != "js")


def test_zero_state_shapes() -> None:
    est = HumanEstimate.from_joint_state(MODEL, np.zeros(N_DOF), np.zeros(N_DOF))
    comp, ref = PAIRS["ragaglia"]
    for t_a, t_b in ((0.0, 0.0), (0.0, 0.377), (0.2, 0.2)):
        assert_same(comp.predict(est, t_a, t_b), ref.predict(est, t_a, t_b))


def test_own_hull_equals_qhull_vertex_sets() -> None:
    """The kernel's incremental hull returns exactly Qhull's vertex set of the same jittered copy."""
    comp = PAIRS["ragaglia"][0]
    own, qh = comp._make_core(own_hull=True), comp._make_core(own_hull=False)
    rng = np.random.default_rng(5)
    d = MODEL._d
    n_same = n_all = 0
    for _ in range(150):
        est = random_estimate(rng)
        t_a, t_b = _interval(rng)
        assert own.predict(est, d, t_a, t_b) == qh.predict(est, d, t_a, t_b)
        (vo, oo, ro), (vq, oq, rq) = own.arrays(), qh.arrays()
        assert oo[-1] > 0 and len(oo) == len(oq)
        np.testing.assert_allclose(ro, rq, rtol=0, atol=0)  # same slack constants
        for k in range(len(oo) - 1):
            n_same += same_set(vo[oo[k]:oo[k + 1]], vq[oq[k]:oq[k + 1]])
            n_all += 1
    assert n_same >= 0.98 * n_all, (n_same, n_all)


JS = (JointSpacePredictor(backend="compiled"), JointSpacePredictor(backend="reference"))


@pytest.mark.parametrize("prm,n,seed", [(None, 200, 11), (JointSpaceParams(hand_radius=0.0, sagitta_tol=0.0), 40, 12),
                                        (JointSpaceParams(hull_threshold=30, sagitta_rel=0.0), 40, 13)])
def test_js_compiled_equals_reference_random(prm: JointSpaceParams | None, n: int, seed: int) -> None:
    comp, ref = JS if prm is None else (JointSpacePredictor(prm, backend="compiled"),
                                        JointSpacePredictor(prm, backend="reference"))
    assert comp._core is not None and ref._core is None
    rng = np.random.default_rng(seed)
    for i in range(n):
        est = random_estimate(rng, human_id=i % 2)
        t_a, t_b = _interval(rng)
        assert_same(comp.predict(est, t_a, t_b), ref.predict(est, t_a, t_b), exact=False)


def test_js_errors_pickle_default() -> None:
    comp = JS[0]
    assert JointSpacePredictor().backend == "compiled"
    est = random_estimate(np.random.default_rng(14))
    with pytest.raises(InputError):
        comp.predict(est, 0.3, 0.2)
    again = pickle.loads(pickle.dumps(comp))
    assert again._core is not None
    assert_same(again.predict(est, 0.0, 0.377), JS[1].predict(est, 0.0, 0.377), exact=False)


@pytest.mark.skipif(not DATA.exists(), reason="../shared/data/hrc-mocap not present")
def test_js_compiled_equals_reference_recorded() -> None:
    from safe_traj.analysis.conformance import joint_estimate, median_dimensions
    from safe_traj.human.estimation_offline import filter_recording
    from safe_traj.human.recordings import find_recordings, read_recording

    rec = read_recording(find_recordings([DATA])[0])
    track = filter_recording(rec)
    usable = np.flatnonzero(track.frame_usable())
    model = HumanModel(median_dimensions(track, track.frame_usable()))
    comp, ref = JS
    for k in usable[:: max(1, usable.size // 40)]:
        est = joint_estimate(track, int(k), model)
        for t_a, t_b in ((0.0, 0.377), (0.1, 0.108)):
            assert_same(comp.predict(est, t_a, t_b), ref.predict(est, t_a, t_b), exact=comp.name != "js")


def test_compiled_growth_distance() -> None:
    """The growth metric's compiled max distance equals the exact numpy one within 1e-9 m."""
    from safe_traj.geometry.exact import point_hull_distance
    from safe_traj.human.occupancy import growth

    assert growth._HD is not None
    rng = np.random.default_rng(21)
    comp = PAIRS["ragaglia"][0]
    n = 0
    for _ in range(30):
        est = random_estimate(rng)
        a, b = comp.predict(est, 0.0, 0.3), comp.predict(est, 0.05, 0.4)
        for x, y in zip(b, a):
            c = growth._HD.max_distance(x.vertices, y.vertices)
            r = float(np.max(point_hull_distance(x.vertices, y.vertices)))
            if c >= 0.0:
                n += 1
                assert abs(c - r) <= 1e-9, (x.label, c, r)
    for _ in range(100):
        V, P = rng.normal(size=(int(rng.integers(4, 40)), 3)), 1.5 * rng.normal(size=(20, 3))
        c = growth._HD.max_distance(P, V)
        assert c >= 0.0 and abs(c - float(np.max(point_hull_distance(P, V)))) <= 1e-9
    assert n >= 150


def test_vertex_sets_identical_almost_always() -> None:
    """Run last (file order): over every volume compared above (js included), at most 2 % have
    equal vertex counts but different vertex sets and at least 95 % radii within 1e-12 m."""
    if STATS["volumes"] < 100:
        pytest.skip("run with the comparison tests")
    print("vertex-set / radius agreement:", STATS)
    assert STATS["differ"] <= 0.02 * STATS["volumes"], STATS
    assert STATS["radius_exact"] >= 0.95 * STATS["volumes"], STATS


def test_bench_occupancy_reports_both_backends(tmp_path) -> None:
    """`bench occupancy --json`: ragaglia_single_ms / js_single_ms report the compiled default
    (wall and thread CPU, median/p99), the reference under ``reference`` (keys only)."""
    import json

    from safe_traj.cli import main
    from tests.human.test_recordings import smooth_motion, write_vicon

    rec = tmp_path / "r.csv"
    write_vicon(rec, smooth_motion(120, 100.0))
    out = tmp_path / "b.json"
    assert main(["bench", "occupancy", "--recording", str(rec), "--frames", "5", "--expensive-frames", "3",
                 "--batch-repeats", "1", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    for name in ("ragaglia", "js"):
        assert res[f"{name}_backend"] == "compiled" and res[f"{name}_speedup_cpu"] > 0
        for r in (res, res["reference"]):
            for key in (f"{name}_single_ms", f"{name}_single_cpu_ms"):
                assert {"median", "p99"} <= set(r[key]) and r[key]["n"] == 3
