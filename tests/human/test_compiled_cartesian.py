"""The compiled Cartesian occupancy (safe_traj._core, src/human/cartesian_occupancy.hpp) against
the numpy reference oracle (CartesianPredictor(backend="reference")): the same volumes (count,
labels, groups, vertex sets after merging) with coordinates and radii within 1e-12 m, single
frame, packed arrays and batched, on random states (hypothesis) and recorded Vicon frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.human.model import POINTS
from safe_traj.human.occupancy.cartesian import (
    COMPILED_AVAILABLE, MODELS, PARTS, CartesianParameters, CartesianPredictor, PointLimits,
)
from safe_traj.human.occupancy.iso13855 import Iso13855Predictor
from tests.human.occupancy_helpers import make_estimate, nominal_points

pytestmark = pytest.mark.skipif(not COMPILED_AVAILABLE, reason="safe_traj._core is not built")

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "hrc-mocap"
TOL = 1e-12
MODEL_SETS = [("acc", "vel", "pos"), ("acc",), ("vel",), ("pos",), ("pos", "acc"), ("vel", "pos"), ("pos", "vel", "acc")]


def _params(rng: np.random.Generator) -> CartesianParameters:
    lims = {p: PointLimits(float(rng.uniform(0.0, 4.0)), float(rng.uniform(0.0, 60.0))) for p in POINTS}
    geo = {k: float(rng.uniform(0.0, 0.3)) for k in ("arm_radius", "hand_radius", "head_radius", "thorax_radius")}
    return CartesianParameters(**lims, **geo, position_error_bound=float(rng.uniform(0, 0.01)),
                               velocity_error_bound=float(rng.uniform(0, 0.05)))


def _pair(params: CartesianParameters, models, labels=None) -> tuple[CartesianPredictor, CartesianPredictor]:
    return (CartesianPredictor(params, models=models, labels=labels, backend="compiled"),
            CartesianPredictor(params, models=models, labels=labels, backend="reference"))


def _state(rng: np.random.Generator, n: int | None = None):
    shape = (9, 3) if n is None else (n, 9, 3)
    y = nominal_points() + rng.normal(scale=0.1, size=shape)
    kind = rng.integers(0, 4)
    v = rng.normal(size=shape) * [0.0, 1e-7, 1.0, 3.0][kind]
    if rng.random() < 0.2:  # coincident points: zero-length capsules, a degenerate thorax
        y[..., :, :] = y[..., :1, :]
    return y, v


def _bound(rng: np.random.Generator, scale: float, n: int | None = None):
    k = rng.integers(0, 4)
    if k == 0:
        return 0.0
    if k == 1:
        return float(rng.uniform(0, scale))
    if k == 2 or n is None:
        return rng.uniform(0, scale, size=9)
    return rng.uniform(0, scale, size=(n, 9))


def _interval(rng: np.random.Generator) -> tuple[float, float]:
    t_a = float(rng.choice([0.0, rng.uniform(0.0, 0.3)]))
    return t_a, t_a + float(rng.choice([0.0, rng.uniform(0.0, 0.4)]))


def assert_same_volumes(got, ref) -> None:
    assert len(got) == len(ref)
    for a, b in zip(got, ref):
        assert (a.part, a.model, a.group) == (b.part, b.model, b.group)
        assert a.vertices.shape == b.vertices.shape, (a.label, a.vertices, b.vertices)
        np.testing.assert_allclose(a.vertices, b.vertices, rtol=0, atol=TOL)
        assert abs(a.radius - b.radius) <= TOL
        assert type(a.radius) is float and not a.vertices.flags.writeable


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(MODEL_SETS))
def test_single_frame_equals_reference(seed, models):
    rng = np.random.default_rng(seed)
    params = _params(rng)
    comp, ref = _pair(params, models, labels={"vel": "iso"} if rng.random() < 0.3 else None)
    y, v = _state(rng)
    est = make_estimate(y, v, _bound(rng, 0.01), _bound(rng, 0.05), human_id=int(rng.integers(0, 5)))
    t_a, t_b = _interval(rng)
    got, want = comp.predict(est, t_a, t_b), ref.predict(est, t_a, t_b)
    assert_same_volumes(got, want)
    # the packed hand-off is the same set of volumes, on either backend
    for pred in (comp, ref):
        pk = pred.predict_packed(est, t_a, t_b)
        assert pk.offsets[-1] == pk.vertices.shape[0] and len(pk.radii) == len(want)
        assert np.array_equal(pk.counts, np.diff(pk.offsets))
        # group ids: equal ids exactly for equal groups, numbered in order of first appearance
        names = [v.group for v in want]
        assert pk.group_ids.tolist() == [list(dict.fromkeys(names)).index(g) for g in names]
        for i, vol in enumerate(want):
            np.testing.assert_allclose(pk.vertices[pk.offsets[i]:pk.offsets[i + 1]], vol.vertices, rtol=0, atol=TOL)
            assert abs(pk.radii[i] - vol.radius) <= TOL
            assert PARTS[pk.parts[i]] == vol.part and pk.models[i] == vol.model and pk.groups[i] == vol.group


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(MODEL_SETS), st.integers(1, 40))
def test_batched_equals_reference(seed, models, n):
    rng = np.random.default_rng(seed)
    comp, ref = _pair(_params(rng), models)
    y, v = _state(rng, n)
    dy, dv = _bound(rng, 0.01, n), _bound(rng, 0.05, n)
    t_a, t_b = _interval(rng)
    got = comp.predict_arrays(y, v, t_a, t_b, dy, dv)
    want = ref.predict_arrays(y, v, t_a, t_b, dy, dv, chunk=int(rng.integers(1, 64)))
    assert got.keys() == want.keys()
    for k in want:
        assert got[k][0].shape == want[k][0].shape == (n, len(PARTS), 4, 3)
        np.testing.assert_allclose(got[k][0], want[k][0], rtol=0, atol=TOL)
        np.testing.assert_allclose(got[k][1], want[k][1], rtol=0, atol=TOL)


def test_single_frame_batched_input_and_iso():
    rng = np.random.default_rng(3)
    y, v = _state(rng)
    comp = Iso13855Predictor()  # the default backend
    ref = CartesianPredictor(comp.params, models=("vel",), name="iso", labels={"vel": "iso"}, backend="reference")
    assert comp.backend == "compiled"
    got, want = comp.predict_arrays(y, v, 0.0, 0.1), ref.predict_arrays(y, v, 0.0, 0.1)
    np.testing.assert_allclose(got["iso"][0], want["iso"][0], rtol=0, atol=TOL)
    est = make_estimate(y, v)
    assert_same_volumes(comp.predict(est, 0.0, 0.1), ref.predict(est, 0.0, 0.1))


def test_volumes_own_their_vertices():
    """A later call must not change the volumes (or copied packed arrays) of an earlier one."""
    rng = np.random.default_rng(5)
    comp = CartesianPredictor(backend="compiled")
    e1, e2 = make_estimate(*_state(rng)), make_estimate(*_state(rng))
    first = comp.predict(e1, 0.0, 0.2)
    snap = [v.vertices.copy() for v in first]
    pk = comp.predict_packed(e1, 0.0, 0.2, copy=True)
    pk_snap = pk.vertices.copy()
    view = comp.predict_packed(e1, 0.0, 0.2)
    assert not (view.vertices.flags.writeable or view.radii.flags.writeable or view.offsets.flags.writeable)
    comp.predict(e2, 0.0, 0.3)
    comp.predict_packed(e2, 0.0, 0.3)
    assert all(np.array_equal(a.vertices, b) for a, b in zip(first, snap))
    assert np.array_equal(pk.vertices, pk_snap)


def test_bad_input_raises_like_the_reference():
    comp = CartesianPredictor(backend="compiled")
    est = make_estimate(nominal_points(), np.zeros((9, 3)))
    bad_nan = make_estimate(nominal_points(), np.zeros((9, 3)))
    object.__setattr__(bad_nan, "points", np.full((9, 3), np.nan))
    bad_dy = make_estimate(nominal_points(), np.zeros((9, 3)))
    object.__setattr__(bad_dy, "position_error_bound", -1.0)
    for call in (lambda: comp.predict(est, 0.2, 0.1), lambda: comp.predict(est, -0.1, 0.1),
                 lambda: comp.predict(est, 0.0, float("nan")), lambda: comp.predict(bad_nan, 0.0, 0.1),
                 lambda: comp.predict_packed(bad_nan, 0.0, 0.1), lambda: comp.predict(bad_dy, 0.0, 0.1),
                 lambda: comp.predict_arrays(np.full((2, 9, 3), np.inf), np.zeros((2, 9, 3)), 0.0, 0.1),
                 lambda: comp.predict_arrays(np.zeros((2, 8, 3)), np.zeros((2, 8, 3)), 0.0, 0.1),
                 lambda: comp.predict_arrays(np.zeros((2, 9, 3)), np.zeros((3, 9, 3)), 0.0, 0.1),
                 lambda: comp.predict_arrays(np.zeros((2, 9, 3)), np.zeros((2, 9, 3)), 0.0, 0.1, np.ones(5)),
                 lambda: comp.predict_arrays(np.zeros((2, 9, 3)), np.zeros((2, 9, 3)), 0.0, 0.1, 0.0, -0.1)):
        with pytest.raises(InputError):
            call()
    with pytest.raises(ConfigurationError):
        CartesianPredictor(backend="fortran")


def test_list_inputs_go_through():
    """Inputs the kernel does not take directly (lists, ints) are converted, not refused."""
    rng = np.random.default_rng(9)
    y, v = _state(rng, 3)
    comp, ref = _pair(CartesianParameters.pereira2017(), MODELS)
    got = comp.predict_arrays(y.tolist(), v.astype(np.float32), 0, 1, [0.001] * 9, 0)
    want = ref.predict_arrays(y.tolist(), v.astype(np.float32), 0, 1, [0.001] * 9, 0)
    for k in want:
        np.testing.assert_allclose(got[k][0], want[k][0], rtol=0, atol=TOL)
        np.testing.assert_allclose(got[k][1], want[k][1], rtol=0, atol=TOL)


@pytest.mark.skipif(not DATA.exists(), reason="../shared/data/hrc-mocap not present")
def test_recorded_frames_equal_reference():
    """Kalman-filtered Vicon frames (what the predictors see in conformance and the bench)."""
    from safe_traj.human.estimation_offline import filter_recording
    from safe_traj.human.recordings import find_recordings, read_recording

    rec = read_recording(find_recordings([DATA])[0])
    track = filter_recording(rec)
    usable = np.flatnonzero(track.frame_usable())[:1500]
    P, V = track.positions[usable], track.velocities[usable]
    dy, dv = track.sigma * track.position_std[usable], track.sigma * track.velocity_std[usable]
    comp, ref = _pair(CartesianParameters.pereira2017(), MODELS)
    for t_a, t_b in ((0.0, 0.377), (0.0083, 0.0167)):
        got, want = comp.predict_arrays(P, V, t_a, t_b, dy, dv), ref.predict_arrays(P, V, t_a, t_b, dy, dv)
        for k in want:
            np.testing.assert_allclose(got[k][0], want[k][0], rtol=0, atol=TOL)
            np.testing.assert_allclose(got[k][1], want[k][1], rtol=0, atol=TOL)
        for k in usable[::50]:
            est = track.estimate(int(k))
            assert_same_volumes(comp.predict(est, t_a, t_b), ref.predict(est, t_a, t_b))


def test_pickled_predictor_predicts_the_same():
    import pickle

    rng = np.random.default_rng(11)
    est = make_estimate(*_state(rng), 0.003, 0.03)
    for backend in ("compiled", "reference"):
        pred = CartesianPredictor(models=("pos", "acc"), labels={"acc": "a"}, backend=backend)
        clone = pickle.loads(pickle.dumps(pred))
        assert clone.backend == backend
        assert_same_volumes(clone.predict(est, 0.0, 0.2), pred.predict(est, 0.0, 0.2))


def test_estimate_layouts_fast_and_general_paths():
    """Duck-typed estimates with every accepted layout (float64 C arrays take the kernel's buffer
    fast path; float32, Fortran order, lists, ints, 0-d and (1, 9) bounds the general one) give
    the reference's volumes; bad values raise the reference's InputError on both paths."""
    from types import SimpleNamespace

    rng = np.random.default_rng(21)
    y, v = _state(rng)
    comp, ref = _pair(CartesianParameters.pereira2017(), MODELS)
    bounds = [0.004, 0, np.float64(0.004), np.array(0.004), rng.uniform(0, 0.01, 9), rng.uniform(0, 0.01, (1, 9)),
              [0.003] * 9, rng.uniform(0, 0.01, 9).astype(np.float32)]
    layouts = [(y, v), (np.asfortranarray(y), v), (y.astype(np.float32), v), (y.tolist(), v.tolist()),
               (y[:, ::-1][:, ::-1], np.ascontiguousarray(v))]
    for (py, pv) in layouts:
        for b in bounds:
            est = SimpleNamespace(points=py, point_velocities=pv, position_error_bound=b,
                                  velocity_error_bound=b, human_id=2)
            assert_same_volumes(comp.predict(est, 0.0, 0.2), ref.predict(est, 0.0, 0.2))
    for bad in (-0.1, np.full(9, np.nan), np.ones(8)):
        est = SimpleNamespace(points=y, point_velocities=v, position_error_bound=bad, velocity_error_bound=0.0,
                              human_id=0)
        with pytest.raises(InputError):
            comp.predict(est, 0.0, 0.2)
        with pytest.raises(InputError):
            comp.predict_packed(est, 0.0, 0.2)
    est = SimpleNamespace(points=np.where(np.arange(27).reshape(9, 3) == 4, np.inf, y), point_velocities=v,
                          position_error_bound=0.0, velocity_error_bound=0.0, human_id=0)
    with pytest.raises(InputError):
        comp.predict(est, 0.0, 0.2)
