"""The compiled fusion tick (src/human/fusion.hpp via safe_traj.human.fusion.fusion_compiled)
against the numpy reference (kalman.predict / update with the "limits" error bound, the tracker's
saturation with its zonotope shift, bounds.make_estimate): states, error-bound state (Pn, Nf,
zonotope), estimates and their bounds within 1e-12, identical counts, on random property-based
states and frames (off-nominal steps, coasting, stale rows, wrapped innovations, invalid
channels, zonotope merging, states outside the limits) and tick by tick on the frames of fusion
runs (from the reference's state at every tick). A mutant of the reference (the lag-bias
generator of the stale row dropped) must fail the comparison."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_traj.errors import ConfigurationError
from safe_traj.human.fusion import fusion_compiled as fc
from safe_traj.human.fusion import kalman
from safe_traj.human.fusion.bounds import _DIRS, make_estimate, zonotope_norm_bound
from safe_traj.human.fusion.kalman import N_CHANNELS, N_DOF, FusionModel, FusionParams, TrackData
from safe_traj.human.fusion.saturation import SaturationBounds, saturate
from safe_traj.human.fusion.tracker import HumanTracker
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import HumanModel

pytestmark = pytest.mark.skipif(not fc.AVAILABLE, reason="safe_traj._core is not built")

TOL = dict(rtol=1e-12, atol=1e-12)
_ARRAYS = ("S", "P", "Pn", "Nf", "Zc", "ZG", "z", "z_valid", "z_t", "z_reuse", "z_R", "channel_last_valid",
           "input_scale", "bound_p", "bound_v", "_sc")


def _model(ns: int = 2, m: int = 512, coast: float = 0.1) -> FusionModel:
    prm = FusionParams(dt=0.004, zonotope_generators=m, coast_after_s=coast)
    return FusionModel(HumanModel(backend="reference"), HumanLimits.ragaglia2018(), prm, n_sensors=ns)


def copy_data(fm: FusionModel, src: TrackData) -> TrackData:
    """A new TrackData with ``src``'s state (arrays copied in place, counters copied)."""
    d = TrackData(fm)
    for name in _ARRAYS:
        np.copyto(getattr(d, name), getattr(src, name))
    d.initialised = src.initialised
    d.n_ticks, d.n_measurement_updates, d.last_update_t = src.n_ticks, src.n_measurement_updates, src.last_update_t
    return d


def assert_same_data(a: TrackData, b: TrackData) -> None:
    assert a.nz == b.nz
    for name in _ARRAYS:
        x, y = getattr(a, name), getattr(b, name)
        if name == "ZG":
            x, y = x[:, :, :a.nz], y[:, :, :a.nz]
        if x.dtype.kind in "bi":
            assert np.array_equal(x, y), name
        else:
            np.testing.assert_allclose(x, y, err_msg=name, **TOL)
    assert (a.n_ticks, a.n_measurement_updates, a.last_update_t) == (b.n_ticks, b.n_measurement_updates, b.last_update_t)


#: the point accelerations J p'' + A p' use A = (J(p + h p') - J(p)) / h, h = 1e-4 s: a 1e-16
#: rounding difference of the state (BLAS vs loops) is amplified by 1 / h there
TOL_ACC = dict(rtol=1e-10, atol=1e-10)


def assert_same_estimate(e, o: dict) -> None:
    for name in ("p", "pdot", "pddot", "points", "point_velocities"):
        np.testing.assert_allclose(getattr(e, name), o[name], err_msg=name, **TOL)
    np.testing.assert_allclose(e.point_accelerations, o["point_accelerations"], err_msg="acc", **TOL_ACC)
    np.testing.assert_allclose(e.position_error(), o["position_error_bound"], err_msg="dy", **TOL)
    np.testing.assert_allclose(e.velocity_error(), o["velocity_error_bound"], err_msg="dv", **TOL)
    np.testing.assert_allclose(e.p_cov, o["p_cov"], err_msg="p_cov", **TOL)


def _spd(rng: np.random.Generator, n: int, scale: float) -> np.ndarray:
    A = rng.normal(size=(n, n)) * scale
    return A @ A.T


def _random_track(rng: np.random.Generator, fm: FusionModel) -> TrackData:
    d = TrackData(fm)
    p0 = rng.uniform(-0.8, 0.8, N_DOF)
    p0[4:12] = rng.uniform(0.0, 0.9, 8)
    kalman.initialise(fm, d, p0, fm.default_dimensions * rng.uniform(0.95, 1.05, 6), 0.0,
                      age=float(rng.uniform(0, 0.05)), R=_spd(rng, N_CHANNELS, 0.01))
    d.S[:N_DOF, 1] = rng.normal(scale=0.3, size=N_DOF)
    return d


def _new_frame(rng: np.random.Generator, fm: FusionModel, d: TrackData, i: int, t: float) -> None:
    z = np.concatenate([d.S[:N_DOF, 0] + rng.normal(scale=0.05, size=N_DOF), d.S[N_DOF:, 0] + rng.normal(scale=0.01, size=6)])
    if rng.random() < 0.1:
        z[rng.integers(2, N_DOF)] += rng.choice([-1, 1]) * 2 * np.pi + 0.1  # wrapped innovation
    d.z[i] = z
    d.z_valid[i] = rng.random(N_CHANNELS) < rng.choice([0.0, 0.5, 1.0, 1.0])
    d.z_t[i] = t - float(rng.choice([0.0, rng.uniform(0, 0.06), 1.0, -0.01]))
    d.z_reuse[i] = 0
    d.z_R[i] = _spd(rng, N_CHANNELS, 0.01)


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 3), st.sampled_from([16, 40, 512]))
def test_filter_and_bound_sequence_equal_reference(seed, ns, m):
    """predict / update (with the error bound) / saturation / output, op by op, from equal states."""
    rng = np.random.default_rng(seed)
    fm = _model(ns, m, coast=float(rng.choice([0.02, 0.1])))
    tracker = HumanTracker(fm, backend="reference")  # its bounds and _saturate (with the zonotope shift)
    ref = _random_track(rng, fm)
    cmp_ = copy_data(fm, ref)
    bias = np.ascontiguousarray(rng.normal(scale=0.03, size=(ns, 9, 3)))
    core = fc.track_core(fm, tracker.bounds, cmp_, bias)
    out = core.out_buffer()
    # the reference output on the compiled kinematics (their own equality with numpy's is
    # tests/human/test_compiled_model.py): A = dJ/dt is a forward difference with h = 1e-4, which
    # would amplify the kinematics' 1e-16 rounding differences to ~1e-12 x |bound|
    hm = HumanModel(kalman.make_dimensions(ref.S[N_DOF:, 0]), backend="compiled")
    d6 = np.ascontiguousarray(hm.dimensions.as_vector())
    t = 0.0
    for _ in range(60):
        for i in range(ns):
            if rng.random() < 0.35:
                _new_frame(rng, fm, ref, i, t)
                for name in ("z", "z_valid", "z_t", "z_reuse", "z_R"):
                    getattr(cmp_, name)[i] = getattr(ref, name)[i]
        t += 0.004 if rng.random() < 0.75 else float(rng.choice([0.0, rng.uniform(0.001, 0.15)]))
        kalman.predict(fm, ref, t)
        assert core.predict(t) == 0
        assert_same_data(ref, cmp_)
        used = kalman.update(fm, ref, t)
        used_c = core.update(t)
        fc.tick_counters(cmp_, used_c, t)
        assert used == used_c
        assert_same_data(ref, cmp_)
        if rng.random() < 0.3:  # push the state outside the limits: every saturation level
            k = rng.integers(0, N_DOF)
            delta = rng.normal(scale=float(rng.choice([0.05, 1.0, 5.0])), size=3)
            ref.S[k, :3] += delta
            cmp_.S[k, :3] += delta
        # from bit-equal states (a state saturated onto a limit sits within an ulp of it, so the
        # count of changed values is only comparable from equal inputs)
        np.copyto(cmp_.S, ref.S)
        np.copyto(cmp_.Zc, ref.Zc)
        assert tracker._saturate(ref) == core.saturate()
        assert_same_data(ref, cmp_)
        mis = np.linalg.norm(bias, axis=2).max(axis=0)
        e = make_estimate(fm, ref, hm, t, 0, None, mis)
        assert core.estimate(t, d6, mis) == 0
        assert_same_estimate(e, fc.unpack(out.copy()))
        assert_same_data(ref, cmp_)
    assert ref.nz > 4


def test_predict_backwards_is_refused():
    fm = _model()
    tracker = HumanTracker(fm, backend="reference")
    d = _random_track(np.random.default_rng(1), fm)
    core = fc.track_core(fm, tracker.bounds, d, np.zeros((2, 9, 3)))
    d.t = 1.0
    assert core.predict(0.5) == 1 and d.t == 1.0


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 30))
def test_zonotope_norm_bound_equals_reference(seed, n):
    rng = np.random.default_rng(seed)
    G = rng.normal(size=(n, 3)) * rng.uniform(0, 2, size=(n, 1))
    G[rng.random(n) < 0.2] = 0.0
    fm = _model()
    core = fc.track_core(fm, HumanTracker(fm, backend="reference").bounds, TrackData(fm), np.zeros((2, 9, 3)))
    ref = float(zonotope_norm_bound(G[None])[0])
    np.testing.assert_allclose(core.zonotope_norm_bound(np.ascontiguousarray(G)), ref, **TOL)
    # and it is an upper bound of the largest norm (the vertices' norms, sampled)
    s = rng.choice([-1.0, 1.0], size=(200, n))
    assert np.linalg.norm(s @ G, axis=1).max() <= ref * (1 + 1e-12)
    assert _DIRS.shape[1] == 3


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.0, 6.0))
def test_saturation_equals_reference(seed, spread):
    rng = np.random.default_rng(seed)
    fm = _model()
    b = SaturationBounds.from_limits(fm.limits, fm.default_dimensions)
    core = fc.track_core(fm, b, TrackData(fm), np.zeros((2, 9, 3)))
    S = np.zeros((N_CHANNELS, 4))
    S[:N_DOF, :3] = rng.normal(scale=spread, size=(N_DOF, 3)) * rng.uniform(0, 1, size=(N_DOF, 1))
    S[N_DOF:, 0] = fm.default_dimensions * rng.uniform(0.3, 1.7, 6)
    S[:, 3] = rng.normal(size=N_CHANNELS)
    S2 = S.copy()
    n = saturate(b, S, fm.params.dt)
    assert core.saturate_state(S2) == n
    np.testing.assert_allclose(S2, S, **TOL)


def _run_frames(motion_name: str, seconds: float, seed: int = 0):
    from safe_traj.sim import motion as motions
    from safe_traj.sim.sensors import SensorRig, default_two_sensor_rig

    hm = HumanModel()
    base = default_two_sensor_rig(seed)
    rig = SensorRig([dataclasses.replace(s, dropout_prob=0.05, outlier_prob=0.02) for s in base.specs], seed=seed)
    motion = getattr(motions, motion_name)(hm)
    return [rig.poll(k * 0.004, motion) for k in range(int(seconds / 0.004))]


@pytest.mark.parametrize("motion_name", ["reach_and_turn", "arm_waving"])
def test_tick_equals_reference_on_fusion_run(motion_name):
    """Every tick of a reference fusion run (4 s: zonotope merging included), from the reference's
    state before the tick: the compiled tick gives the same state, counts and estimate."""
    frames = _run_frames(motion_name, 4.0)
    fm = FusionModel(HumanModel(), HumanLimits.ragaglia2018(), FusionParams(dt=0.004), n_sensors=2)
    ref = HumanTracker(fm, backend="reference")
    n_checked, merged, nz_prev = 0, False, 0
    for k, frs in enumerate(frames):
        t = k * 0.004
        for fr in frs:
            ref.push(fr)
        tr = ref.tracks[0] if ref.tracks and ref.tracks[0].data.initialised else None
        if tr is not None:
            before = copy_data(fm, tr.data)
            bias = tr.bias.copy()
            mask = tr.ready_mask()
            sat_before = ref.diagnostics.saturated_values
        est = ref.step(t)
        if tr is None or not est:
            continue
        core = fc.track_core(fm, ref.bounds, before, bias)
        if k % 2:  # the tracker's one-call tick (the reference's model cache after its step: same lengths)
            used, nsat, tu, status = core.tick(t, True, tr.models.vector, tr.models.tol, tr.models.d, mask)
            assert status == 0
        else:
            used, nsat, tu = core.advance(t, True)
            assert core.output(t, tr.models.d, mask) == 0
        fc.tick_counters(before, used, tu)
        # the values are compared below; the count may differ by the entries within an ulp of a limit
        assert abs(nsat - (ref.diagnostics.saturated_values - sat_before)) <= 2
        assert_same_data(tr.data, before)
        assert_same_estimate(est[0], fc.unpack(core.out_buffer().copy()))
        q, bp, sd = tr.hist[-1][1:]
        o = fc.unpack(core.out_buffer().copy())
        np.testing.assert_allclose(o["hist_bp"], bp, **TOL)
        np.testing.assert_allclose(o["hist_sd"], sd, **TOL)
        n_checked += 1
        merged |= tr.data.nz < nz_prev
        nz_prev = tr.data.nz
    assert n_checked > 900
    assert merged  # the ring of 512 generators was merged at least once


def _occlude(frames, seconds=(0.6, 1.3)):
    """The left elbow and wrist untrusted in every frame within ``seconds`` (an occlusion, then the
    re-acquisition after occlusion_reset_s)."""
    from safe_traj.human.fusion.measurement import SkeletonFrame

    out = []
    for frs in frames:
        row = []
        for fr in frs:
            if seconds[0] <= fr.timestamp <= seconds[1]:
                c = np.array(fr.confidences)
                c[[7, 8]] = 0.0
                fr = SkeletonFrame(fr.sensor_id, fr.timestamp, fr.points, c)
            row.append(fr)
        out.append(row)
    return out


@pytest.mark.parametrize("occluded", [False, True])
def test_whole_runs_agree(occluded):
    """The product path on both backends over the same frames (with an occlusion and its
    re-acquisition, or without): the estimates agree to far below a micrometre (rounding
    differences may flip a threshold now and then, so not to 1e-12), the diagnostics are equal."""
    frames = _run_frames("reach_and_turn", 2.0, seed=3)
    if occluded:
        frames = _occlude(frames)
    fm = FusionModel(HumanModel(), HumanLimits.ragaglia2018(), FusionParams(dt=0.004), n_sensors=2)
    a, b = HumanTracker(fm, backend="compiled"), HumanTracker(fm, backend="reference")
    worst = 0.0
    for k, frs in enumerate(frames):
        for fr in frs:
            a.push(fr)
            b.push(fr)
        ea, eb = a.step(k * 0.004), b.step(k * 0.004)
        assert len(ea) == len(eb)
        for x, y in zip(ea, eb):
            worst = max(worst, float(np.abs(x.points - y.points).max()), float(np.abs(x.position_error() - y.position_error()).max()),
                        float(np.abs(x.velocity_error() - y.velocity_error()).max()))
            assert not x.points.flags.writeable and not x.position_error_bound.flags.writeable
    assert worst < 1e-6
    assert a.diagnostics == b.diagnostics
    if occluded:
        assert a.diagnostics.reinitialisations > 0  # the re-acquisition path ran


def test_comparison_detects_dropped_lag_bias(monkeypatch):
    """A mutant (the reference without the stale row's lag-bias generator, -k a age²/2) fails the
    comparison: the tests above see that term."""
    orig = kalman._add_generators

    def mutant_bound_update(model, data, k, h, r, age):
        monkeypatch.setattr(kalman, "_add_generators", lambda data, cols: None)
        try:
            _orig_bound_update(model, data, k, h, r, age)
        finally:
            monkeypatch.setattr(kalman, "_add_generators", orig)

    _orig_bound_update = kalman._bound_update
    monkeypatch.setattr(kalman, "_bound_update", mutant_bound_update)
    with pytest.raises(AssertionError):
        test_tick_equals_reference_on_fusion_run("reach_and_turn")


def test_backend_switch():
    fm = _model()
    assert HumanTracker(fm).backend == "compiled"
    assert HumanTracker(fm, backend="reference").backend == "reference"
    with pytest.raises(ConfigurationError, match="bogus"):
        HumanTracker(fm, backend="bogus")
    taylor = FusionModel(HumanModel(), HumanLimits.ragaglia2018(), FusionParams(process_model="taylor"))
    assert HumanTracker(taylor).backend == "reference"
    with pytest.raises(ConfigurationError, match="taylor"):
        HumanTracker(taylor, backend="compiled")


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_gate_equals_reference(seed):
    """The frame's prediction (saturated Taylor row, FK, Jacobians) and both chi-square gates:
    predicted points within 1e-12, verdicts identical, on random states and frames with outliers
    near and far from the gates' thresholds, tested and untested points."""
    from safe_traj.human.fusion.bounds import squared_jacobian
    from safe_traj.human.fusion.gating import gate_points, gate_threshold, point_mahalanobis, taylor_row, temporal_mahalanobis
    from safe_traj.human.fusion.saturation import saturate_positions

    rng = np.random.default_rng(seed)
    fm = _model()
    tracker = HumanTracker(fm, backend="reference")
    d = _random_track(rng, fm)
    d.P[:N_DOF] += np.einsum("cij->cij", np.stack([_spd(rng, 4, 0.05) for _ in range(N_DOF)]))
    bias = np.ascontiguousarray(rng.normal(scale=0.03, size=(2, 9, 3)))
    core = fc.track_core(fm, tracker.bounds, d, bias)
    hm = HumanModel(kalman.make_dimensions(d.S[N_DOF:, 0]))
    d6 = np.ascontiguousarray(hm.dimensions.as_vector())
    prm = fm.params
    dtc = float(rng.choice([0.0, -0.02, rng.uniform(-0.1, 0.05)]))
    row = taylor_row(dtc)
    p_sat = d.S[:N_DOF] @ row
    saturate_positions(tracker.bounds, p_sat)
    pred = np.asarray(hm.points(p_sat))
    J = np.asarray(hm.point_jacobians(p_sat))
    var_c = np.einsum("cij,i,j->c", d.P[:N_DOF], row, row)
    sid = int(rng.integers(0, 2))
    iso = prm.point_noise_m**2 + fm.model_error**2 + float(d.P[N_DOF:, 0, 0].sum())
    scale = rng.choice([0.01, 0.05, 0.2, 1.0], size=(9, 1))
    meas = pred + bias[sid] + rng.normal(size=(9, 3)) * scale
    prev = meas - rng.normal(scale=0.05, size=(9, 3))
    gap = np.where(rng.random(9) < 0.6, rng.uniform(0.005, 0.1, 9), np.nan)
    d2 = point_mahalanobis(meas - bias[sid], pred, J, var_c, iso)
    inside = gate_points(d2, prm.gate_probability)
    v_c = d.S[:N_DOF] @ np.array([0.0, 1.0, row[1], row[2]])
    d2t = temporal_mahalanobis(meas, prev, gap, J @ v_c, J, d.P[:N_DOF, 1, 1], prm.point_noise_m**2,
                               prm.point_acceleration_max_mps2)
    if np.isfinite(gap).any():
        inside &= gate_points(d2t, prm.gate_probability)
    thr = gate_threshold(prm.gate_probability)
    near = np.abs(np.concatenate([d2, d2t]) - thr) < 1e-9 * thr
    assert core.gate(dtc, d6, np.ascontiguousarray(meas), sid, iso, np.ascontiguousarray(prev), gap,
                     prm.point_noise_m**2, prm.point_acceleration_max_mps2, thr) == 0
    g = core.gate_buffer()
    np.testing.assert_allclose(g[:27].reshape(9, 3), pred, **TOL)
    np.testing.assert_allclose(g[27:135].reshape(9, 12), squared_jacobian(J), **TOL)
    if not near.any():  # a verdict within rounding of the threshold may flip (never seen)
        assert np.array_equal(g[135:] > 0.5, inside)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(0.0, 0.02), min_size=1, max_size=120), st.floats(-0.5, 2.0))
def test_nearest_history_entry_is_min(steps, tc):
    """tracker._nearest (a walk back over the time-ordered history) == min by |t - tc|."""
    from collections import deque

    from safe_traj.human.fusion.tracker import _nearest

    times = np.cumsum(np.round(np.asarray(steps), 3))  # repeats included (zero steps)
    hist = deque(((float(t), i) for i, t in enumerate(times)), maxlen=100)
    assert _nearest(hist, tc) is min(hist, key=lambda h: abs(h[0] - tc))
