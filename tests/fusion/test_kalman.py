"""Kalman fusion (Ragaglia et al. section 4.1): exactness of the block-structured filter,
convergence and tracking on synthetic motion, two sensors vs one, velocity quality, bounds."""

from __future__ import annotations

import numpy as np
import pytest

from fusion_sim_helpers import make_tracker, run
from safe_traj.errors import ConfigurationError, InputError
from safe_traj.sim.motion import arm_waving, walk_past
from safe_traj.sim.sensors import SensorRig, default_two_sensor_rig
from safe_traj.human.fusion.kalman import (
    N_CHANNELS,
    FusionModel,
    FusionParams,
    TrackData,
    initialise,
    predict,
    process_noise_diag,
    taylor_transition,
    update,
)
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import N_DOF, HumanModel

#: stated tracking accuracy on the synthetic scenes (2 sensors, 30 Hz, 2 cm point noise), after 3 s
MEAN_POS_ERR_M = 0.03
P99_POS_ERR_M = 0.08
MEAN_VEL_ERR_MPS = 0.2


def _dense_matrices(fm: FusionModel, dt: float):
    """F (43), G (44), H (46) for n sensors, as full matrices in the paper's state order."""
    n = 4 * N_DOF + 6
    F4 = taylor_transition(dt)
    F = np.zeros((n, n))
    F[: 4 * N_DOF, : 4 * N_DOF] = np.kron(F4, np.eye(N_DOF))
    F[4 * N_DOF :, 4 * N_DOF :] = np.eye(6)
    g = fm.process_noise(dt)
    G = np.zeros((n, n))
    for d in range(4):
        G[d * N_DOF : (d + 1) * N_DOF, d * N_DOF : (d + 1) * N_DOF] = np.diag(g[:N_DOF, d])
    G[4 * N_DOF :, 4 * N_DOF :] = np.diag(g[N_DOF:, 0])
    return F, G


def _dense_H(age: float) -> np.ndarray:
    """One sensor's rows: joint values then lengths, with the stale row h(age)."""
    h = np.array([1.0, -age, 0.5 * age**2, -(age**3) / 6.0])
    H = np.zeros((N_CHANNELS, 4 * N_DOF + 6))
    H[:N_DOF, : 4 * N_DOF] = np.kron(h[None, :], np.eye(N_DOF))
    H[N_DOF:, 4 * N_DOF :] = np.eye(6)
    return H


def test_block_filter_equals_dense_54_state_filter():
    """The per-DOF implementation is exactly the stacked LKF of eqs. (42)-(58) (same s, same P)."""
    fm = FusionModel(HumanModel(), HumanLimits.ragaglia2018(), FusionParams(), n_sensors=2)
    data = TrackData(fm)
    rng = np.random.default_rng(3)
    p0 = rng.normal(0, 0.3, N_DOF)
    initialise(fm, data, p0, fm.default_dimensions, 0.0)
    s = data.state_vector().copy()
    P = data.covariance_matrix().copy()
    dt = fm.params.dt
    F, G = _dense_matrices(fm, dt)
    t = 0.0
    for k in range(60):
        t += dt
        predict(fm, data, t)
        s = F @ s
        P = F @ P @ F.T + G
        Hs, zs, Rs = [], [], []
        for i in range(2):
            z = np.concatenate([p0 + rng.normal(0, 0.05, N_DOF) * 0.1, fm.default_dimensions + rng.normal(0, 0.01, 6)])
            valid = rng.random(N_CHANNELS) > 0.3
            age = 0.01 * i + 0.002 * (k % 3)
            reuse = k % 4
            data.z[i], data.z_valid[i], data.z_t[i], data.z_reuse[i] = z, valid, t - age, reuse
            H = _dense_H(age)[valid]
            Hs.append(H)
            zs.append(z[valid])
            Rs.append(fm.sigma_z2[valid] * (1 + reuse))
        update(fm, data, t)
        # dense sequential-by-sensor == joint update since R is diagonal; do the joint one (eqs. 52-55)
        H = np.vstack(Hs)
        z = np.concatenate(zs)
        R = np.diag(np.concatenate(Rs))
        y = z - H @ s
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        s = s + K @ y
        P = (np.eye(len(s)) - K @ H) @ P
        np.testing.assert_allclose(data.state_vector(), s, rtol=1e-7, atol=1e-9)
        np.testing.assert_allclose(data.covariance_matrix(), P, rtol=1e-6, atol=1e-12)


def test_no_valid_measurement_gives_a_priori_estimate():
    """Eqs. (48)-(51): with every channel invalid the update leaves state and covariance untouched."""
    fm = FusionModel(HumanModel(), HumanLimits.ragaglia2018(), FusionParams(), n_sensors=2)
    data = TrackData(fm)
    initialise(fm, data, np.zeros(N_DOF), fm.default_dimensions, 0.0)
    predict(fm, data, 0.004)
    S, P = data.S.copy(), data.P.copy()
    data.z[:] = 123.0
    data.z_t[:] = 0.004
    data.z_valid[:] = False
    assert update(fm, data, 0.004) == 0
    np.testing.assert_array_equal(data.S, S)
    np.testing.assert_array_equal(data.P, P)


def test_process_model_matches_taylor_and_noise_is_cauchy_remainder():
    dt = 0.004
    F4 = taylor_transition(dt)
    x = np.array([0.3, 1.0, -2.0, 5.0])
    t = dt
    expect = [x[0] + x[1] * t + x[2] * t**2 / 2 + x[3] * t**3 / 6, x[1] + x[2] * t + x[3] * t**2 / 2, x[2] + x[3] * t, x[3]]
    np.testing.assert_allclose(F4 @ x, expect)
    g = process_noise_diag((1.0, 2.0, 3.0, 4.0), dt)
    np.testing.assert_allclose(g, [dt**4 / 24, 4 * dt**3 / 6, 9 * dt**2 / 2, 16 * dt])


def test_latency_aware_row_removes_lag():
    """A ramp measured with a constant 50 ms delay is tracked without lag thanks to h(age)."""
    fm = FusionModel(HumanModel(), HumanLimits.ragaglia2018(), FusionParams(saturate=False), n_sensors=1)
    data = TrackData(fm)
    initialise(fm, data, np.zeros(N_DOF), fm.default_dimensions, 0.0)
    rate = 0.2  # rad/s on every angle, m/s on x, y
    t = 0.0
    for k in range(1, 2000):
        t = k * 0.004
        predict(fm, data, t)
        if k % 8 == 0:
            tc = t - 0.05
            data.z[0, :N_DOF] = rate * tc
            data.z[0, N_DOF:] = fm.default_dimensions
            data.z_valid[0] = True
            data.z_t[0] = tc
            data.z_reuse[0] = 0
        update(fm, data, t)
    np.testing.assert_allclose(data.S[:N_DOF, 0], rate * t, atol=2e-3)
    np.testing.assert_allclose(data.S[:N_DOF, 1], rate, atol=2e-3)


def test_params_validation():
    with pytest.raises(ConfigurationError, match="reuse"):
        FusionParams(reuse="twice")
    with pytest.raises(ConfigurationError, match="dt"):
        FusionParams(dt=0.0)
    with pytest.raises(ConfigurationError, match="process_sigma_angular"):
        FusionParams(process_sigma_angular=(1.0, 2.0))
    with pytest.raises(ConfigurationError, match="n_sensors"):
        FusionModel(HumanModel(), HumanLimits.ragaglia2018(), n_sensors=0)


def test_predict_rejects_time_going_backwards():
    fm = FusionModel(HumanModel(), HumanLimits.ragaglia2018(), n_sensors=1)
    data = TrackData(fm)
    initialise(fm, data, np.zeros(N_DOF), fm.default_dimensions, 1.0)
    with pytest.raises(InputError):
        predict(fm, data, 0.5)


# ----------------------------------------------------------------------------- closed loop
@pytest.fixture(scope="module")
def two_sensor_log():
    return run(make_tracker(2), default_two_sensor_rig(seed=11), arm_waving(), 12.0)


@pytest.fixture(scope="module")
def one_sensor_log():
    rig = default_two_sensor_rig(seed=11)
    return run(make_tracker(1), SensorRig([rig.specs[0]], seed=11), arm_waving(), 12.0)


def test_converges_and_tracks_within_stated_error(two_sensor_log):
    log = two_sensor_log
    m = log.after(3.0)
    err = log.pos_err()[m]
    assert np.all(np.isfinite(err))
    assert err.mean() < MEAN_POS_ERR_M
    assert np.percentile(err, 99) < P99_POS_ERR_M
    # joint space too (theta compared modulo 2 pi)
    dp = log.est_p[m] - log.true_p[m]
    dp[:, 2:] = (dp[:, 2:] + np.pi) % (2 * np.pi) - np.pi
    assert np.sqrt(np.mean(dp[:, :2] ** 2)) < 0.02  # base position, m
    assert np.sqrt(np.mean(dp[:, 2:] ** 2)) < 0.1  # angles, rad


def test_two_sensors_beat_one(two_sensor_log, one_sensor_log):
    m2, m1 = two_sensor_log.after(3.0), one_sensor_log.after(3.0)
    e2 = two_sensor_log.pos_err()[m2].mean()
    e1 = one_sensor_log.pos_err()[m1].mean()
    v2 = two_sensor_log.vel_err()[m2].mean()
    v1 = one_sensor_log.vel_err()[m1].mean()
    assert e2 < 0.9 * e1
    assert v2 < 0.9 * v1


def test_velocities_much_less_noisy_than_finite_differences(two_sensor_log):
    """Finite differences of one sensor's raw points at 30 Hz vs the filter's point velocities."""
    rig = default_two_sensor_rig(seed=5)
    motion = arm_waving()
    frames = [f for f in rig.poll(6.0, motion) if f.sensor_id == 0]
    fd_err = []
    for a, b in zip(frames[:-1], frames[1:]):
        v_fd = (b.points - a.points) / (b.timestamp - a.timestamp)
        tm = 0.5 * (a.timestamp + b.timestamp)
        p, v, acc = motion.state(tm)
        _, V, _ = HumanModel().point_kinematics(p, v, acc)
        fd_err.append(np.linalg.norm(v_fd - V, axis=1))
    fd = np.mean(fd_err)
    log = two_sensor_log
    kf = log.vel_err()[log.after(3.0)].mean()
    assert kf < MEAN_VEL_ERR_MPS
    assert kf < 0.2 * fd, (kf, fd)


def test_truth_inside_stated_bounds(two_sensor_log):
    log = two_sensor_log
    m = log.after(3.0)
    inside_p = log.pos_err()[m] <= log.pos_bound[m]
    inside_v = log.vel_err()[m] <= log.vel_bound[m]
    assert inside_p.mean() >= 0.995
    assert inside_v.mean() >= 0.995
    # and the bounds are informative (not absurdly loose)
    assert np.median(log.pos_bound[m]) < 0.25
    assert np.median(log.vel_bound[m]) < 2.0


def test_walking_scene_tracks():
    log = run(make_tracker(2), default_two_sensor_rig(seed=2), walk_past(), 8.0)
    m = log.after(3.0)
    assert log.pos_err()[m].mean() < MEAN_POS_ERR_M
    assert (log.pos_err()[m] <= log.pos_bound[m]).mean() >= 0.995
