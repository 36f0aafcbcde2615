"""Issue 12: the fusion's noise part with the channels' correlations.

Independent formulations: (1) the linearised IK noise covariance against a Monte Carlo of the
closed-form IK on noisy points; (2) the point bounds against the exactly integrated truth of
motion at Table 1's limits (tests/fusion/test_bounds_at_limits.py's bang-bang motion), with a
mutant (the frames' noise underestimated) that must leave them."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "fusion"))

from fusion_sim_helpers import make_tracker, run  # noqa: E402
from test_bounds_at_limits import bang_bang_motion  # noqa: E402

from safe_traj.human.fusion import gating  # noqa: E402
from safe_traj.human.fusion.gating import ik_noise_covariance, run_ik  # noqa: E402
from safe_traj.human.model import N_DOF, HumanModel  # noqa: E402
from safe_traj.sim.sensors import default_two_sensor_rig  # noqa: E402

SIGMA = 0.02


def _config(a2: float) -> np.ndarray:
    p = np.zeros(N_DOF)
    p[:4] = 1.5, 0.2, 0.3, 0.2
    p[4:8] = 0.6, a2, 0.4, 1.2
    p[8:12] = 0.5, 0.4, 0.2, 1.1
    return p


def _monte_carlo(points: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    hm = HumanModel()
    q0, d0 = run_ik(hm, points)
    out = []
    for _ in range(n):
        q, d = run_ik(hm, points + rng.normal(0.0, SIGMA, points.shape))
        dq = q - q0
        dq[2:] = (dq[2:] + np.pi) % (2 * np.pi) - np.pi
        out.append(np.concatenate([dq, d - d0]))
    return np.cov(np.array(out).T)


def test_ik_noise_covariance_matches_monte_carlo():
    hm = HumanModel()
    pts = np.asarray(hm.points(_config(0.5)))
    R = ik_noise_covariance(pts, SIGMA)
    C = _monte_carlo(pts, 3000, np.random.default_rng(0))
    sd_lin, sd_mc = np.sqrt(np.diag(R)), np.sqrt(np.diag(C))
    assert np.allclose(sd_lin, sd_mc, rtol=0.15, atol=2e-3), (sd_lin.round(3), sd_mc.round(3))
    # the correlations too (e.g. alpha1/alpha3 of one arm), not only the variances
    corr = lambda M: M / np.sqrt(np.outer(np.diag(M), np.diag(M)))  # noqa: E731
    assert np.max(np.abs(corr(R) - corr(C))) < 0.15


def test_raised_arm_channels_are_noisy_and_anticorrelated():
    """Why the per-channel sigma_z model failed: with the upper arm raised (alpha2 = 68 deg) the
    alpha1 and alpha3 axes nearly align; each channel's noise is several times sigma_z but their
    errors cancel on the points."""
    pts = np.asarray(HumanModel().points(_config(1.19)))
    R = ik_noise_covariance(pts, SIGMA)
    sigma_z = np.sqrt(2.0) * SIGMA / 0.25  # the per-channel model (FusionModel)
    sd = np.sqrt(np.diag(R))
    assert sd[4] > 1.5 * sigma_z and sd[6] > 1.5 * sigma_z, sd.round(3)
    assert R[4, 6] / (sd[4] * sd[6]) < -0.8


def _coverage(log):
    return float((log.pos_err() / log.pos_bound).max()), float((log.vel_err() / log.vel_bound).max())


def test_bang_bang_at_the_limits_covered_and_underestimated_noise_is_not(monkeypatch):
    motion = bang_bang_motion(4, duration=5.0)
    rp, rv = _coverage(run(make_tracker(2), default_two_sensor_rig(14), motion, 5.0))
    assert rp <= 1.0 and rv <= 1.0, (rp, rv)
    # mutant: every frame's noise covariance a tenth of the IK's (the bound then misses the truth)
    orig = gating.ik_noise_covariance
    import safe_traj.human.fusion.tracker as T

    monkeypatch.setattr(T, "ik_noise_covariance", lambda pts, s: 0.01 * orig(pts, s))
    mp, mv = _coverage(run(make_tracker(2), default_two_sensor_rig(14), motion, 5.0))
    assert max(mp, mv) > 1.0, (mp, mv)
