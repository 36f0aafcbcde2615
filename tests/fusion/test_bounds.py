"""Claims of :mod:`safe_traj.human.fusion.bounds`: the Jacobian rate, the propagated velocity
variance, and the k-sigma trace bound for an arbitrary (elongated) 3-D Gaussian."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.stats import norm

from safe_traj.human.fusion.bounds import error_bounds, jacobian_and_rate, velocity_variance
from safe_traj.human.fusion.kalman import N_DOF, FusionModel, FusionParams, TrackData, initialise
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import HumanModel


def _random_state(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    p = rng.uniform(-0.6, 0.6, N_DOF)
    p[:2] = rng.uniform(-1.0, 1.0, 2)
    v = rng.uniform(-1.5, 1.5, N_DOF)
    return p, v


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_jacobian_rate_matches_central_difference(seed):
    """A = dJ/dt along pdot: compare with a central difference of J(p + t pdot)."""
    hm = HumanModel()
    rng = np.random.default_rng(seed)
    p, v = _random_state(rng)
    J, A = jacobian_and_rate(hm, p, v)
    np.testing.assert_allclose(J, hm.point_jacobians(p), atol=1e-12)
    h = 1e-6
    ref = (hm.point_jacobians(p + h * v) - hm.point_jacobians(p - h * v)) / (2 * h)
    np.testing.assert_allclose(A, ref, atol=1e-3 * (1.0 + np.abs(ref).max()))
    # A pdot is the velocity drift J' pdot of the model's exact point accelerations
    _, _, acc = hm.point_kinematics(p, v, np.zeros(N_DOF))
    np.testing.assert_allclose(np.einsum("pcd,d->pc", A, v), acc, atol=1e-3)


def test_velocity_variance_matches_monte_carlo():
    """tr(Sigma_v) = E|J(p + dp)(v + dv) - J(p) v|^2 for small joint errors drawn from the
    per-DOF 2x2 (position, velocity) covariance blocks with a non-zero cross term."""
    hm = HumanModel()
    fm = FusionModel(hm, HumanLimits.ragaglia2018(), FusionParams(), n_sensors=1)
    data = TrackData(fm)
    rng = np.random.default_rng(7)
    p, v = _random_state(rng)
    initialise(fm, data, p, np.asarray(hm.dimensions.as_vector()), 0.0)
    v = 2.0 * v  # fast rotation, position errors then matter for the point velocities
    data.S[:N_DOF, 1] = v
    sp = rng.uniform(0.01, 0.03, N_DOF)  # small: the bound is first order
    sv = rng.uniform(0.01, 0.03, N_DOF)
    rho = rng.uniform(-0.8, 0.8, N_DOF)
    data.P[:N_DOF, 0, 0] = sp**2
    data.P[:N_DOF, 1, 1] = sv**2
    data.P[:N_DOF, 0, 1] = data.P[:N_DOF, 1, 0] = rho * sp * sv
    J, A = jacobian_and_rate(hm, p, v)
    var = velocity_variance(data, J, A)
    n = 4000
    z1, z2 = rng.standard_normal((2, n, N_DOF))
    dp = sp * z1
    dv = sv * (rho * z1 + np.sqrt(1 - rho**2) * z2)
    Jn = hm.point_jacobians(p[None] + dp)
    err = np.einsum("npcd,nd->npc", Jn, v[None] + dv) - np.einsum("pcd,d->pc", J, v)[None]
    mc = np.mean(np.sum(err**2, axis=-1), axis=0)
    np.testing.assert_allclose(var, mc, rtol=0.12)
    # the cross term matters: dropping it changes the variance noticeably for some point
    var0 = velocity_variance(data, J, np.zeros_like(A))
    assert np.max(np.abs(var0 - mc) / mc) > 0.12


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1), st.sampled_from([2.0, 3.0, 3.29]))
def test_trace_bound_tail_at_most_gaussian_tail(seed, k):
    """Szekely & Bakirov: P(|e| > k sqrt(tr Sigma)) <= P(|z| > k) for any 3-D Gaussian e,
    including nearly one-dimensional ones (the worst case) and isotropic ones."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((3, 3)))
    lam = rng.dirichlet(rng.choice([0.05, 1.0, 10.0]) * np.ones(3))
    n = 200_000
    e = (rng.standard_normal((n, 3)) * np.sqrt(lam)) @ Q.T
    tail = np.mean(np.linalg.norm(e, axis=1) > k * math.sqrt(lam.sum()))
    g = 2 * norm.sf(k)
    assert tail <= g + 4 * math.sqrt(g * (1 - g) / n) + 1.0 / n


def test_bounds_are_per_point_and_grow_with_covariance():
    hm = HumanModel()
    fm = FusionModel(hm, HumanLimits.ragaglia2018(), FusionParams(), n_sensors=1)
    data = TrackData(fm)
    p, v = _random_state(np.random.default_rng(3))
    initialise(fm, data, p, np.asarray(hm.dimensions.as_vector()), 0.0)
    data.S[:N_DOF, 1] = v
    J, A = jacobian_and_rate(hm, p, v)
    dy, dv = error_bounds(fm, data, J, A)
    assert dy.shape == dv.shape == (9,)
    assert np.ptp(dy) > 0 and np.ptp(dv) > 0  # per point, not one scalar
    assert np.all(dy >= fm.model_error) and np.all(dv >= fm.params.velocity_model_error_mps)
    # the bound uses the correlated noise-only covariance Nf of the default "limits" model
    n = data.Nf.shape[0] // 2
    data.Nf[n:, n:] += 0.01 * np.eye(n)
    dy, dv = error_bounds(fm, data, J, A)
    data.Nf *= 4.0
    dy2, dv2 = error_bounds(fm, data, J, A)
    assert np.all(dy2 > dy) and np.all(dv2 > dv)
    # and the deterministic (motion) part adds linearly
    data.ZG[:N_DOF, 1, 3] = 0.1  # the box block (always counted)
    dy3, dv3 = error_bounds(fm, data, J, A)
    assert np.all(dy3 == dy2) and np.all(dv3 > dv2)


def test_prior_rates_no_wider_than_the_limits_nor_than_configured():
    lim = HumanLimits.ragaglia2018()
    prm = FusionParams(process_model="taylor")
    cv = FusionModel(HumanModel(), lim, FusionParams(), n_sensors=1)
    assert np.all(cv.P0[:N_DOF, 2:, :] == 0) and np.all(cv.P0[:N_DOF, :, 2:] == 0)  # constant velocity
    fm = FusionModel(HumanModel(), lim, prm, n_sensors=1)
    a = lim.arrays()
    vabs = np.maximum(np.abs(a["vel_min"]), np.abs(a["vel_max"]))
    aabs = np.maximum(np.abs(a["acc_min"]), np.abs(a["acc_max"]))
    sv, sa = np.sqrt(fm.P0[:N_DOF, 1, 1]), np.sqrt(fm.P0[:N_DOF, 2, 2])
    ang = np.arange(2, N_DOF)
    np.testing.assert_allclose(sv[ang], np.minimum(vabs[ang], prm.initial_sigma_angular[1]))
    np.testing.assert_allclose(sa[ang], np.minimum(aabs[ang], prm.initial_sigma_angular[2]))
    # x, y: world-frame speed <= norm of the body-frame forward/lateral limits
    assert np.all(sv[:2] >= min(math.hypot(vabs[0], vabs[1]), prm.initial_sigma_linear[1]) - 1e-12)
    assert np.all(sa[:2] == prm.initial_sigma_linear[2])


@pytest.mark.parametrize("motion", ["arm_waving", "reach_and_turn"])
def test_bounds_hold_from_track_start(motion):
    """The track-start transient (prior from the limits) is honest: the truth, already moving
    when the track starts, is inside the stated bounds on >= 99.5 % of point-ticks of the
    first second."""
    import fusion_sim_helpers as H
    from safe_traj.sim import motion as M
    from safe_traj.sim.sensors import default_two_sensor_rig

    log = H.run(H.make_tracker(2), default_two_sensor_rig(5), getattr(M, motion)(), 1.0)
    assert np.linalg.norm(log.true_vel[0], axis=-1).max() > 0.1  # moving at track start
    assert (log.pos_err() <= log.pos_bound).mean() >= 0.995
    assert (log.vel_err() <= log.vel_bound).mean() >= 0.995


def test_estimate_kinematics_match_the_model():
    """make_estimate's points/velocities are the model's FK exactly; accelerations (with the
    forward-difference J') agree with the exact drift of ``point_kinematics`` to 1e-3 m/s^2."""
    from safe_traj.human.fusion.bounds import make_estimate

    hm = HumanModel()
    fm = FusionModel(hm, HumanLimits.ragaglia2018(), FusionParams(), n_sensors=1)
    data = TrackData(fm)
    rng = np.random.default_rng(11)
    p, v = _random_state(rng)
    initialise(fm, data, p, np.asarray(hm.dimensions.as_vector()), 0.0)
    data.S[:N_DOF, 1] = v
    data.S[:N_DOF, 2] = rng.uniform(-1, 1, N_DOF)
    e = make_estimate(fm, data, hm, 0.0, 0)
    pos, vel, acc = hm.point_kinematics(p, v, data.S[:N_DOF, 2])
    np.testing.assert_allclose(e.points, pos, atol=1e-12)
    np.testing.assert_allclose(e.point_velocities, vel, atol=1e-12)
    np.testing.assert_allclose(e.point_accelerations, acc, atol=1e-3)
