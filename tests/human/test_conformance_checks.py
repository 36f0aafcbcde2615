"""The conformance check's parts against independent formulations: own-set / union / paper-style
excesses, check times, vectorised volumes, vacuity of the paper-style check, workers, progress."""

from __future__ import annotations

import io
import math
from pathlib import Path

import numpy as np
import pytest

from safe_traj.analysis import conformance as C
from safe_traj.geometry.distance import point_hull_distance
from safe_traj.human.model import POINTS
from safe_traj.human.occupancy.cartesian import PARTS, CartesianParameters, CartesianPredictor
from safe_traj.human.occupancy.measure import union_volume_arrays
from tests.human.occupancy_helpers import nominal_points
from tests.human.test_recordings import IDX, smooth_motion, write_vicon

FAST = dict(volume_samples=1000, volume_stride=40)


def _brute(verts, radii, thick, pts):
    """Per frame, point and part: exact distance to conv(part vertices) minus the radius."""
    F, T = pts.shape[:2]
    D = np.empty((F, T, len(POINTS), len(PARTS)))
    for f in range(F):
        for k in range(len(PARTS)):
            D[f, :, :, k] = point_hull_distance(pts[f].reshape(-1, 3), verts[f, k]).reshape(T, len(POINTS))
    R = radii[:, None, None, :]
    Rs = np.maximum(R - thick, 0.0)
    own = np.zeros((len(POINTS), len(PARTS)), dtype=bool)
    for q, parts in C.OWNERS.items():
        for p in parts:
            own[POINTS.index(q), PARTS.index(p)] = True
    return (D - R).min(-1), (D - Rs).min(-1), np.where(own, D - Rs, -np.inf).max(-1)


def test_owners_are_the_parts_whose_skeleton_holds_the_point():
    assert C.OWNERS["r_wrist"] == ("r_forearm", "r_hand")
    assert C.OWNERS["r_elbow"] == ("r_upper_arm", "r_forearm")
    assert set(C.OWNERS["r_shoulder"]) == {"thorax", "r_upper_arm"}
    assert set(C.OWNERS["neck"]) == {"head", "thorax"} and C.OWNERS["hip"] == ("thorax",)


@pytest.mark.parametrize("seed", range(4))
def test_tetra_distance_is_the_hull_distance(seed):
    rng = np.random.default_rng(seed)
    V = rng.normal(size=(6, 4, 3)) * 0.2
    V[1, 3] = V[1, 0] + 0.3 * (V[1, 1] - V[1, 0]) + 0.5 * (V[1, 2] - V[1, 0])  # flat (coplanar)
    V[2, 3] = V[2, 2]  # a repeated vertex: a triangle
    V[3, 1:] = V[3, 0]  # a point
    p = rng.normal(size=(6, 50, 3)) * 0.3
    got = C._tetra_dist(p, V)
    for f in range(6):
        np.testing.assert_allclose(got[f], point_hull_distance(p[f], V[f]), atol=1e-9)


@pytest.mark.parametrize("model", ["acc", "vel", "pos"])
def test_cartesian_excesses_match_a_brute_force_check(model):
    rng = np.random.default_rng(7)
    F = 6
    y = nominal_points()[None] + rng.normal(scale=0.02, size=(F, 9, 3))
    v = rng.normal(scale=1.0, size=(F, 9, 3))
    pred = CartesianPredictor(CartesianParameters.pereira2017(), models=(model,), name=model)
    verts, radii = pred.predict_arrays(y, v, 0.0083, 0.0167)[model]
    verts, radii = np.ascontiguousarray(verts), np.ascontiguousarray(radii)
    pts = y[:, None] + rng.normal(scale=0.25, size=(F, 5, 9, 3))
    paper, union, own = C.cartesian_excesses(verts, radii, pred.part_thickness, pts)
    bp, bu, bo = _brute(verts, radii, pred.part_thickness, pts)
    for got, want in ((own, bo), (paper, bp), (union, bu)):
        assert np.array_equal(got > 1e-12, want > 1e-12)
        np.testing.assert_allclose(got[want > 0], want[want > 0], atol=1e-9)  # exact outside
        assert (got[want <= 1e-12] <= 1e-12).all()
    assert (own > 1e-12).sum() > (union > 1e-12).sum() > 0  # the checks differ on these samples


def test_a_point_in_another_parts_volume_is_outside_its_own_set():
    """The right wrist recorded where the left hand is: inside the union of the parts (the
    old strict check counted it), outside its own forearm and hand sets."""
    y = nominal_points()[None]
    pred = CartesianPredictor(CartesianParameters.pereira2017(), models=("vel",), name="vel")
    verts, radii = pred.predict_arrays(y, np.zeros_like(y), 0.0, 0.0167)["vel"]
    pts = y[:, None].copy()
    pts[0, 0, IDX["r_wrist"]] = y[0, IDX["l_wrist"]]
    paper, union, own = C.cartesian_excesses(np.ascontiguousarray(verts), np.ascontiguousarray(radii),
                                             pred.part_thickness, pts)
    assert paper[0, 0, IDX["r_wrist"]] <= 0 and union[0, 0, IDX["r_wrist"]] <= 0
    d = np.linalg.norm(y[0, IDX["l_wrist"]] - y[0, IDX["r_wrist"]])
    assert own[0, 0, IDX["r_wrist"]] > 0.5 * d  # outside by most of the distance between the hands
    others = np.delete(own[0, 0], IDX["r_wrist"])
    assert (others <= 0).all()


def test_check_times_do_not_depend_on_rounding_the_frame_rate():
    for rate in (100.0, 120.0, 60.0, 250.0):
        for a, b in C.PAPER_INTERVALS_MS + ((0.0, 377.0),):
            ta, tb = a / 1000, b / 1000
            times = C.check_times(rate, ta, tb)
            t = [(j0 + w) / rate for j0, _, w in times]
            assert math.isclose(t[0], ta, abs_tol=1e-9) and math.isclose(t[-1], tb, abs_tol=1e-9)
            assert all(ta - 1e-9 <= x <= tb + 1e-9 for x in t) and t == sorted(t)
            # every frame time strictly inside is checked
            inner = {j0 for j0, j1, w in times if w == 0.0}
            for j in range(int(ta * rate) - 1, int(tb * rate) + 2):
                if ta + 1e-9 < j / rate < tb - 1e-9:
                    assert j in inner
            for j0, j1, w in times:
                assert (w == 0.0 and j1 == j0) or (0 < w < 1 and j1 == j0 + 1)
    assert C.check_times(120.0, 0.025, 0.0333)[0] == (3, 3, 0.0)  # 3 frames at 120 Hz = 25 ms exactly
    assert len(C.check_times(120.0, 0.025, 0.0333)) == 2  # no frame inside: both edges


def test_interpolated_check_points_are_the_motion_at_that_time():
    real = np.cumsum(np.ones((10, 9, 3)), axis=0) * 0.01  # linear motion 1 m/s per axis at 100 Hz
    frames = np.array([0, 2])
    times = C.check_times(100.0, 0.0083, 0.0167)
    got = C._points_at(real, frames, times)
    for i, (j0, _, w) in enumerate(times):
        t = (j0 + w) / 100.0
        np.testing.assert_allclose(got[:, i], real[frames] + t * 1.0, atol=1e-12)


def test_120_hz_intervals_without_an_inner_frame_are_checked(tmp_path):
    f = tmp_path / "r120.csv"
    write_vicon(f, smooth_motion(240, 120.0, seed=2), rate=120.0)
    cfg = C.ConformanceConfig(models=("vel",), intervals=((0.025, 0.0333),), **FAST)
    r = C.run_conformance([f], cfg, show_progress=False).table1()[0]
    assert r["check_times"] == 2 and r["frames_checked"] > 200 and r["fraction_contained_strict"] == 1.0


@pytest.fixture()
def recording(tmp_path: Path) -> Path:
    f = tmp_path / "rec" / "0.csv"
    f.parent.mkdir()
    write_vicon(f, smooth_motion(300, 100.0, seed=4))
    return f


def test_paper_style_check_is_vacuous_and_the_own_set_check_is_not(recording):
    """A preset far too small (0.05 m/s, 0.5 m/s² against hands at ~4 m/s) still scores 100 %
    paper-style at the paper's first three horizons, as does `still` (no prediction at all); the own-set
    check FAILS it (Γ_VEL and `still` at every interval, Γ_ACC at every interval but the first,
    where the extrapolated velocity and its error bound carry the prediction and a_max enters
    only as a_max t²/2 = 0.07 mm), and passes bounds above the motion's."""
    tiny = CartesianParameters.uniform(0.05, 0.5)
    cfg = C.ConformanceConfig(models=("acc", "vel"), cartesian=tiny, **FAST)
    rows = C.run_conformance([recording], cfg, show_progress=False).table1()
    for r in rows:
        if r["model"] in ("acc", "vel", "still"):
            if r["t_b_ms"] <= 50:  # (these synthetic hands reach 4 m/s: 0.205 m in 51 ms)
                assert r["fraction_contained"] == 1.0, r  # vacuous
            if r["model"] != "acc" or r["t_b_ms"] > 20:
                assert r["fraction_contained_strict"] < 0.5, r  # the kept check fails the tiny preset
                assert r["recordings_accounted_strict"] == 0
    big = CartesianParameters.uniform(6.0, 100.0)  # above the motion's 4 m/s and 60 m/s²
    ok = C.run_conformance([recording], C.ConformanceConfig(models=("acc", "vel"), cartesian=big, **FAST),
                           show_progress=False)
    for r in ok.table1():
        if r["model"] in ("acc", "vel"):
            assert r["fraction_contained_strict"] == 1.0, r


def test_vectorised_cartesian_volumes_agree_with_the_reference_estimator():
    rng = np.random.default_rng(3)
    y = nominal_points()[None] + rng.normal(scale=0.02, size=(3, 9, 3))
    v = rng.normal(scale=1.0, size=(3, 9, 3))
    pred = CartesianPredictor(CartesianParameters.pereira2017(), models=("acc",), name="acc")
    verts, radii = pred.predict_arrays(y, v, 0.0417, 0.05)["acc"]
    verts, radii = np.ascontiguousarray(verts), np.ascontiguousarray(radii)
    arms = [PARTS.index(p) for p in C.ARM_PARTS]
    n = 40_000
    va, vs, box = C.cartesian_union_volumes(verts, radii, n, np.random.default_rng(1), arms)
    eps = C.hoeffding_half_width(n, 0.999)
    for f in range(3):
        full, sub = union_volume_arrays(verts[f], radii[f], n, 0.999, np.random.default_rng(2), subset=arms)
        assert abs(va[f] - full.volume) <= eps * box[f] + full.half_width
        assert abs(vs[f] - sub.volume) <= eps * box[f] + sub.half_width
        assert vs[f] <= va[f]


def test_workers_give_the_same_tables(tmp_path):
    for i in range(3):
        write_vicon(tmp_path / f"{i}.csv", smooth_motion(150, 100.0, seed=10 + i))
    cfg = C.ConformanceConfig(models=("acc", "vel"), intervals=((0.0083, 0.0167), (0.0, 0.1)), **FAST)
    one = C.run_conformance([tmp_path], cfg, show_progress=False, workers=1)
    two = C.run_conformance([tmp_path], cfg, show_progress=False, workers=2)
    assert one.table1() == two.table1()
    assert one.table2() == two.table2()


def test_progress_prints_lines_when_piped():
    out = io.StringIO()
    bar = C.Progress(100, every=0.05, stream=out)
    for _ in range(100):
        bar.update(1)
    lines = out.getvalue().splitlines()
    assert 18 <= len(lines) <= 21 and "100.0 %" in lines[-1]


def test_summary_is_strict_json_with_nulls(tmp_path):
    import json

    f = tmp_path / "short.csv"
    write_vicon(f, smooth_motion(30, 100.0, seed=5))  # too short for [0, 377] ms: no frames there
    res = C.run_conformance([f], C.ConformanceConfig(models=("vel",), **FAST), show_progress=False)
    files = C.write_outputs(res, tmp_path / "o", make_plot=False)
    data = json.loads(files["summary"].read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    long = [r for r in data["table1"] if r["t_b_ms"] == 377.0 and r["model"] == "vel"][0]
    assert long["frames_checked"] == 0 and long["fraction_contained_strict"] is None
    assert long["excluded_end"] > 0
