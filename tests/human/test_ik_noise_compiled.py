"""Issue 11: the fusion's IK noise covariance in one compiled call (src/human/human_model.hpp
human_ik_noise_covariance) against the numpy reference of safe_traj.human.fusion.gating (the
28-call forward-difference loop): equal within 1e-9 (relative) on >= 200 random admissible
skeletons, on and off the model, including headings at the +-pi branch cut where only the angle
wrap keeps the derivative finite (a no-wrap mutant, written out here, differs there by ~1e5).
Independent of both: the IK Jacobian inverts the model's analytic point Jacobian
(d IK / d points . d points / d q = [I_12; 0])."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent))

from test_model import random_admissible  # noqa: E402

from safe_traj.errors import ConfigurationError, InputError  # noqa: E402
from safe_traj.human import kinematics_compiled as kc  # noqa: E402
from safe_traj.human.fusion import gating  # noqa: E402
from safe_traj.human.model import ALPHA1_CHART_LO, N_DOF, THETA, HumanDimensions, HumanModel  # noqa: E402

pytestmark = pytest.mark.skipif(not kc.IK_NOISE_AVAILABLE, reason="safe_traj._core (with the IK noise kernel) is not built")

EPS = gating.IK_NOISE_STEP_M
SIGMA = 0.02
REL = 1e-9


def _skeleton(rng: np.random.Generator, off_model: bool, theta: float | None = None) -> np.ndarray:
    model = HumanModel(HumanDimensions.from_stature(float(rng.uniform(1.4, 2.0))))
    p = random_admissible(rng, margin=0.05)
    if theta is not None:
        p[THETA] = theta
    pts = np.asarray(model.points(p))
    if off_model:  # a sensor frame: the points are not exactly on the model
        pts = pts + rng.normal(0.0, 0.01, pts.shape)
    return pts


def _compiled(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    out = kc.ik_noise_covariance(pts, ALPHA1_CHART_LO, EPS, SIGMA, with_jacobian=True)
    assert out is not None
    return out


def _assert_rel(a: np.ndarray, b: np.ndarray) -> None:
    scale = np.max(np.abs(b))
    assert np.max(np.abs(a - b)) <= REL * scale, np.max(np.abs(a - b)) / scale


def _jacobian_no_wrap(pts: np.ndarray) -> np.ndarray:
    """The mutant: the reference loop without the angle wrap."""
    hm = HumanModel()
    q0, d0 = gating.run_ik(hm, pts)
    out0 = np.concatenate([q0, d0])
    J = np.empty((18, 27))
    for c in range(27):
        pp = pts.copy().reshape(-1)
        pp[c] += EPS
        q1, d1 = gating.run_ik(hm, pp.reshape(9, 3))
        J[:, c] = (np.concatenate([q1, d1]) - out0) / EPS
    return J


def test_compiled_equals_reference_on_random_skeletons():
    rng = np.random.default_rng(20261215)
    for k in range(240):
        pts = _skeleton(rng, off_model=k % 2 == 1)
        C, J = _compiled(pts)
        _assert_rel(J, gating.ik_noise_jacobian_reference(pts, EPS))
        _assert_rel(C, gating.ik_noise_covariance_reference(pts, SIGMA, EPS))
        np.testing.assert_array_equal(C, C.T)
        # the public entry point takes the compiled path and returns the same
        _assert_rel(gating.ik_noise_covariance(pts, SIGMA), gating.ik_noise_covariance_reference(pts, SIGMA))


@pytest.mark.parametrize("theta", [np.pi - 2e-6, -np.pi + 2e-6, np.pi - 1e-7])
def test_angle_wrap_at_the_heading_branch_cut(theta):
    rng = np.random.default_rng(7)
    for _ in range(5):
        pts = _skeleton(rng, off_model=False, theta=theta)
        C, J = _compiled(pts)
        J_ref = gating.ik_noise_jacobian_reference(pts, EPS)
        _assert_rel(J, J_ref)
        _assert_rel(C, gating.ik_noise_covariance_reference(pts, SIGMA, EPS))
        # these skeletons exercise the wrap: without it the heading's derivative is ~2 pi / eps
        assert np.max(np.abs(_jacobian_no_wrap(pts) - J_ref)) > 1e4
        assert np.max(np.abs(J[THETA])) < 100.0


def test_ik_jacobian_inverts_the_point_jacobian():
    """Independent of both codes: IK(FK(q, dims)) = (q, dims), so d IK / d points times the
    model's analytic d points / d q is [I_12; 0_(6, 12)] up to the forward-difference error."""
    rng = np.random.default_rng(3)
    for _ in range(30):
        dims = HumanDimensions.from_stature(float(rng.uniform(1.4, 2.0)))
        model = HumanModel(dims, backend="reference")
        p = random_admissible(rng, margin=0.3)
        _, J = _compiled(np.asarray(model.points(p)))
        Jfk = np.asarray(model.point_jacobians(p)).reshape(27, N_DOF)
        target = np.vstack([np.eye(N_DOF), np.zeros((6, N_DOF))])
        # forward differences: O(eps) truncation, up to ~4e-3 here; a wrong scale or row order is O(1)
        assert np.max(np.abs(J @ Jfk - target)) < 1e-2


def test_failures_raise_the_references_errors():
    hm = HumanModel()
    p = np.zeros(N_DOF)
    p[[4, 8]] = 0.4
    p[[7, 11]] = 1.0
    good = np.asarray(hm.points(p))
    cases = []
    bad = good.copy()
    bad[6] = bad[3]  # coincident shoulders
    cases.append((bad, InputError))
    bad = good.copy()
    bad[0, 1] = np.nan
    cases.append((bad, InputError))
    cases.append((good[:8], InputError))
    bad = good - np.array([0.0, 0.0, 2.0])  # hip below the floor: not a valid HumanDimensions
    cases.append((bad, ConfigurationError))
    for pts, err in cases:
        assert kc.ik_noise_covariance(pts, ALPHA1_CHART_LO, EPS, SIGMA) is None
        with pytest.raises(err):
            gating.ik_noise_covariance_reference(pts, SIGMA)
        with pytest.raises(err):
            gating.ik_noise_covariance(pts, SIGMA)
    # only a perturbed skeleton fails (hip height 3 m - eps/2 is valid, its +z step is > 3 m): the
    # kernel reports it and the reference's error is raised
    edge = good.copy()
    edge[:, 2] += 3.0 - 0.5 * EPS - good[2, 2]
    gating.run_ik(hm, edge)  # the base skeleton is valid
    assert kc.ik_noise_covariance(edge, ALPHA1_CHART_LO, EPS, SIGMA) is None
    with pytest.raises(ConfigurationError):
        gating.ik_noise_covariance(edge, SIGMA)
