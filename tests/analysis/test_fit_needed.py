"""The needed-bound fit (safe_traj.analysis.fit): recovers known limits on synthetic motion, is not
inflated by sample noise as a derivative estimate is, counts every exclusion, and the calibrated
``ragaglia`` preset contains its training frames.

Independent formulation: the synthetic motions are built from their accelerations (bang-bang
profiles with a known |a| and |v|), so the truth is the construction, not the fit's arithmetic.
"""

from __future__ import annotations

import numpy as np
import pytest

from safe_traj.analysis.fit import FitConfig, cartesian_needs, fit_recordings, joint_needs
from safe_traj.human.estimation_offline import filter_recording
from safe_traj.human.model import POINTS, R4, X, HumanDimensions, HumanModel
from safe_traj.human.recordings import make_recording
from tests.human.occupancy_helpers import nominal_points
from tests.human.test_recordings import write_vicon

W = POINTS.index("r_wrist")
RATE = 100.0


def _bang_bang(n: int = 1200, A: float = 10.0, noise: float = 0.0, seed: int = 0) -> tuple[np.ndarray, float, float]:
    """The right wrist moving along (1, 0.3, 0) with |acceleration| exactly A·|(1, 0.3)| in
    0.15 / 0.3 / 0.15 s stretches (period 0.6 s), everything else still; Gaussian sample noise
    ``noise`` m per coordinate. Returns (points, true |a|, true max |v|)."""
    dt = 1.0 / RATE
    t = np.arange(n) * dt
    ph = t % 0.6
    a = np.where((ph < 0.15) | (ph >= 0.45), A, -A)
    v = np.cumsum(a) * dt
    x = np.cumsum(v) * dt
    pts = np.repeat(nominal_points()[None], n, axis=0)
    s = np.hypot(1.0, 0.3)
    pts[:, W, 0] += x - x.mean()
    pts[:, W, 1] += 0.3 * (x - x.mean())
    pts += np.random.default_rng(seed).normal(0.0, noise, pts.shape)
    return pts, A * s, float(np.abs(v).max()) * s


def _needs(pts: np.ndarray):
    rec = make_recording(pts, RATE, "synthetic")
    tr = filter_recording(rec)
    return rec, tr, cartesian_needs(rec, tr, 0.377, 0.002, 0.02)


@pytest.mark.parametrize("noise", [0.0, 0.0003])
def test_needed_acceleration_and_speed_recover_the_truth(noise):
    """With Vicon-like noise (0.3 mm) the needed bounds stay within 15 % of the construction's
    |a| and |v|, while the filtered acceleration's quantile (the derivative estimate the fit
    replaced) is inflated by the same noise: the data discriminate the two methods."""
    pts, A, V = _bang_bang(noise=noise)
    rec, tr, (a, v, ok, _) = _needs(pts)
    a_fit = float(a[ok[:, W], W].max())
    v_fit = float(v[ok[:, W], W].max())
    assert 0.85 * A <= a_fit <= 1.15 * A, (a_fit, A)
    assert 0.85 * V <= v_fit <= 1.05 * V, (v_fit, V)
    # still points need (almost) nothing
    h = POINTS.index("head")
    assert a[ok[:, h], h].max() < 0.2 * A and v[ok[:, h], h].max() < 0.1
    if noise:
        derivative = np.quantile(np.linalg.norm(tr.accelerations[tr.usable[:, W], W], axis=1), 0.999)
        assert derivative > 1.4 * A  # what the derivative fit gave here, 40 % too large at least
        assert a_fit < 0.8 * derivative


def test_needed_acceleration_contains_the_recorded_future_in_eq1():
    """Independent check of the definition: with a_max = the frame's need, eq. (1)'s ball
    ``B(ŷ + ŷ' t; δy + δẏ t + a t²/2)`` contains every recorded sample of the horizon, and with
    0.9 × the need it misses at least one (the need is the smallest such bound)."""
    pts, _, _ = _bang_bang(n=400)
    rec, tr, (a, _, ok, _) = _needs(pts)
    dy = np.maximum(0.002, tr.sigma * np.nan_to_num(tr.position_std[:, W]))
    dv = np.maximum(0.02, tr.sigma * np.nan_to_num(tr.velocity_std[:, W]))
    checked = 0
    for k in np.flatnonzero(ok[:, W])[::7]:
        if k + 38 >= rec.n_frames or a[k, W] < 1.0:
            continue
        t = np.arange(1, 39) / RATE
        d = np.linalg.norm(rec.points[k + 1:k + 39, W] - tr.positions[k, W] - tr.velocities[k, W] * t[:, None], axis=1)
        for frac, inside in ((1.0, True), (0.9, False)):
            r = dy[k] + dv[k] * t + 0.5 * frac * a[k, W] * t * t
            assert bool(np.all(d <= r + 1e-12)) == inside, (k, frac)
        checked += 1
    assert checked >= 10


def test_glitches_and_gaps_are_excluded_and_counted(tmp_path):
    """Single-frame 30 cm jumps (glitches) and a 5-frame gap: never used (the fit equals the
    clean one within 5 %), and every excluded sample is counted by reason."""
    clean, A, _ = _bang_bang(n=800)
    dirty = clean.copy()
    for k in (150, 350, 550):
        dirty[k, W] += [0.0, 0.3, 0.0]
    dirty[600:605, W] = np.nan
    write_vicon(tmp_path / "c.csv", clean)
    write_vicon(tmp_path / "d.csv", dirty)
    cfg = FitConfig(quantile=1.0, margin=1.0, joint=False)
    c = fit_recordings([tmp_path / "c.csv"], cfg)
    d = fit_recordings([tmp_path / "d.csv"], cfg)
    assert d.params.r_wrist.a_max == pytest.approx(c.params.r_wrist.a_max, rel=0.05)
    assert d.params.r_wrist.v_max == pytest.approx(c.params.r_wrist.v_max, rel=0.05)
    assert c.glitch_samples == 0 and c.excluded["horizon"]["glitch"] == 0 and c.excluded["horizon"]["untracked"] == 0
    assert d.glitch_samples >= 3
    assert d.excluded["horizon"]["glitch"] >= 3 * 30  # each glitch is inside ~38 frames' horizons
    assert d.excluded["horizon"]["untracked"] >= 5 * 30
    assert d.excluded["frames"]["untracked"] == 5 and d.excluded["frames"]["glitch"] >= 3
    assert d.excluded["horizon"]["restart"] > 0  # the filter restarts after the gap
    text = (tmp_path / "p.toml")
    from safe_traj.analysis.fit import write_preset

    write_preset(d, text)
    import tomllib

    data = tomllib.loads(text.read_text())
    assert data["fit"]["excluded"]["horizon"]["glitch"] == d.excluded["horizon"]["glitch"]
    assert data["fit"]["glitch_samples_in_recordings"] == d.glitch_samples


def _elbow_bang_bang(n: int = 700, B: float = 6.0) -> np.ndarray:
    """The right elbow angle alpha4 with |alpha4''| = B rad/s² in 0.2 / 0.4 / 0.2 s stretches,
    the person walking forward at 0.4 m/s (heading 0.7 rad): skeleton points of the model."""
    dt = 1.0 / RATE
    t = np.arange(n) * dt
    ph = t % 0.8
    acc = np.where((ph < 0.2) | (ph >= 0.6), B, -B)
    a4 = 1.4 + np.cumsum(np.cumsum(acc) * dt) * dt
    model = HumanModel(HumanDimensions.default())
    p = np.zeros((n, 12))
    p[:, 4:8] = [0.3, 0.2, 0.1, 1.2]
    p[:, 8:12] = [0.3, 0.2, 0.1, 1.2]
    p[:, 2] = 0.7
    p[:, X] = 0.4 * np.cos(0.7) * t
    p[:, 1] = 0.4 * np.sin(0.7) * t
    p[:, R4] = a4 - a4.mean() + 1.4
    return np.stack([model.points(q) for q in p])


def test_joint_shape_recovers_a_known_joint_acceleration():
    """Stage 1 on a known alpha4 bang-bang of 6 rad/s²: the needed acceleration's 5 % / 95 %
    quantiles are within -10 % / +15 % of 6 (the filter's lag errs large); the extremes exceed it (by the filter's velocity lag after a switch,
    which the joint-wise need does not subtract: it errs large) but by less than 50 %; no walking
    acceleration is needed (constant walking speed)."""
    rec = make_recording(_elbow_bang_bang(), RATE, "synthetic")
    tr = filter_recording(rec)
    V, up, dn, ex = joint_needs(rec, tr, 3, 0.1, 0.377)
    assert V.shape[0] > 100 and ex["ik"] == 0
    assert 0.9 * 6.0 <= np.quantile(up[:, R4], 0.95) <= 1.15 * 6.0
    assert -1.15 * 6.0 <= np.quantile(dn[:, R4], 0.05) <= -0.9 * 6.0
    assert 6.0 <= up[:, R4].max() <= 1.5 * 6.0 and -1.5 * 6.0 <= dn[:, R4].min() <= -6.0
    assert np.abs(up[:, X]).max() < 0.3 and np.abs(dn[:, X]).max() < 0.3
    assert np.quantile(V[:, X], 0.5) == pytest.approx(0.4, abs=0.05)  # forward, body frame


@pytest.mark.slow
def test_calibrated_ragaglia_contains_its_training_frames(tmp_path):
    """Stage 2: the calibrated preset's ragaglia predictor contains at least the target
    fraction of the training frames at every calibration interval, and a preset with the
    factor divided by 8 contains fewer (the calibration is not vacuous)."""
    from dataclasses import replace

    from safe_traj.analysis.conformance import ConformanceConfig, run_conformance
    from safe_traj.analysis.fit import _ragaglia_params, load_preset, write_preset

    write_vicon(tmp_path / "j.csv", _elbow_bang_bang(400, B=20.0))
    cfg = FitConfig(quantile=0.99, margin=1.0, joint=True, joint_stride=4, calibration_stride=8,
                    calibration_intervals=((0.0, 0.377),))
    res = fit_recordings([tmp_path / "j.csv"], cfg)
    cal = res.calibration
    assert cal is not None and cal["reached"] and cal["fraction"] >= 0.99
    pre = load_preset(write_preset(res, tmp_path / "p.toml"))
    assert pre.ragaglia.limits.r4.acc_max == pytest.approx(cal["scale"] * res.dofs["r4"]["acc_shape_max"])

    def strict(prm):
        c = ConformanceConfig(models=("ragaglia",), intervals=((0.0, 0.377),), ragaglia=prm, expensive_stride=8,
                              volume_stride=10**9, volume_samples=16, baseline=False)
        row = run_conformance([tmp_path / "j.csv"], c, show_progress=False).table1()[0]
        return row["fraction_contained_strict"]

    assert strict(pre.ragaglia) >= 0.99
    small = _ragaglia_params(res.dofs, cal["scale"] / 8.0, 1.0)
    assert strict(replace(small)) < strict(pre.ragaglia)


def test_position_floor_absorbs_marker_jitter(tmp_path):
    """A still elbow whose marker jitters by up to 4 mm (below the glitch detector) on one frame in
    ten: without the fitted floor (mutant ``fit_position_floor=False``) Γ_ACC would need a_max of
    tens of m/s² for it (2 e / t² at 10 ms), with it the floor covers the jitter and the elbow
    needs almost nothing; the wrist's real acceleration is still recovered."""
    pts, A, _ = _bang_bang(n=800)
    e = POINTS.index("r_elbow")
    rng = np.random.default_rng(3)
    idx = np.arange(5, 800, 10)
    pts[idx, e] += rng.uniform(-1.0, 1.0, (idx.size, 3)) * 0.004 / np.sqrt(3)
    write_vicon(tmp_path / "j.csv", pts)
    on = fit_recordings([tmp_path / "j.csv"], FitConfig(quantile=0.999, margin=1.5, joint=False))
    off = fit_recordings([tmp_path / "j.csv"], FitConfig(quantile=0.999, margin=1.5, joint=False,
                                                          fit_position_floor=False))
    assert on.excluded["horizon"]["glitch"] == 0  # the detector did not flag the jitter
    assert off.params.position_error_bound == 0.002 and off.params.r_elbow.a_max > 10.0
    assert 0.003 < on.params.position_error_bound <= 1.5 * 0.0045
    assert on.params.r_elbow.a_max < 0.2 * off.params.r_elbow.a_max
    assert 0.85 * 1.5 * A <= on.params.r_wrist.a_max <= 1.15 * 1.5 * A
