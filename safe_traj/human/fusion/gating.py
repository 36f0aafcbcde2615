"""Outlier gate on the skeleton points, derived from the filter's innovation covariance.

Ragaglia et al. section 4.1.2: "evident outliers can be identified by comparing the acquired
skeletal points with the output of the human forward kinematics applied to the KF state
estimate". We make that a chi-square test. For a frame captured at t_c, the prediction of the
state at t_c (a Taylor step of the track's state, the same h(a) as the filter) gives the
predicted joint values p_c with marginal variances v_c = h P h^T per DOF, and the predicted
points y_c = FK(p_c). The residual of point j, r_j = y_meas_j - y_c_j (3,), has, to first
order, the covariance

    Sigma_j = J_j diag(v_c) J_j^T + (sigma_pt^2 + e_model^2 + sum(var(pi))) I_3

with J_j the (3, 12) point Jacobian (the covariance is block-diagonal across DOFs, see
:mod:`safe_traj.human.fusion.kalman`), sigma_pt the sensor's point noise, e_model the
model-error allowance and the last term a conservative bound of the segment-length
uncertainty (each length moves a point at most one-for-one). A point is an outlier when
r_j^T Sigma_j^{-1} r_j exceeds the chi-square quantile with 3 degrees of freedom at
``FusionParams.gate_probability`` (0.9999 -> 21.1, i.e. ~4.6 sigma). With a real tracker's
single-frame glitch (a hand jumping by 10-30 cm within 10 ms) the distance is far outside the
gate, so the point never enters the estimate; its channels are invalid for that frame.

Static model mismatch. A real person (and a real tracker's joint definitions) is not the
12-DOF model: FK(IK(points)) misses the measured points by a few cm (shoulders) up to ~20 cm
(a Vicon head marker vs the model's head on the spine axis). That offset is nearly constant over
seconds, so the tracker keeps, per sensor, a running estimate b_j of it (initialised with the
IK-fit residual points - FK(IK(points)) of the sensor's first complete frame, then an exponential
average of the residuals of accepted points with time constant
``FusionParams.mismatch_time_constant_s``) and gates r_j - b_j. A single-frame glitch moves b_j
by at most dt/tau of its size, and never when it is gated.

Temporal test. The FK gate must allow for the unmodelled part of the mismatch (``model_error_m``),
which lets glitches of a few centimetres through. Each point is therefore also tested on its
displacement since the same sensor's previous accepted measurement of it (at most
``temporal_gate_max_gap_s`` earlier) against the displacement the filter predicts,
:func:`temporal_mahalanobis`; the mismatch cancels in the difference, so at 100 Hz an 8 cm
single-frame jump is far outside that gate. A point is an outlier if it fails either test.

The gate is *per point*: a gated point invalidates only the channels whose inverse kinematics
reads it (``FusionModel.dependency``, computed here by :func:`ik_dependency`).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.stats import chi2

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.human import kinematics_compiled as _kc
from safe_traj.human.model import ALPHA1_CHART_LO, N_DOF, N_POINTS, HumanModel, inverse_kinematics

#: what :func:`run_ik` raises on a skeleton it cannot invert: InputError for degenerate points
#: (coincident shoulders, hip = neck, a zero-length segment, non-finite values),
#: ConfigurationError when the fitted segment lengths are not a valid HumanDimensions (<= 0 or
#: > 3 m).  Callers catch exactly these; anything else is a bug and propagates.
IK_ERRORS: tuple[type[Exception], ...] = (InputError, ConfigurationError)


def run_ik(model: HumanModel, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed-form IK of the human model (:func:`safe_traj.human.model.inverse_kinematics`):
    ``(p (12,), lengths (6,))``.  Raises one of :data:`IK_ERRORS` on a skeleton it cannot invert.
    ``model`` is not read: the IK fits the segment lengths from the points themselves.

    On the compiled kinematics the kernel's output is returned directly when the lengths pass
    ``HumanDimensions``' own test (finite, > 0, <= 3 m): the same values the reference path
    gives, without building the dimensions object; anything else takes the reference path, which
    raises its error."""
    if _kc.AVAILABLE and (_kc._DEFAULT[0] is None or _kc.use_compiled(None)):  # use_compiled(None), cheaply
        out = _kc.inverse_kinematics(points, ALPHA1_CHART_LO)
        if out is not None:
            q, d = out
            if d.min() > 0.0 and d.max() <= 3.0:  # HumanDimensions' test (NaN fails it)
                return q, d
    p, dims = inverse_kinematics(points)
    return np.asarray(p, dtype=float), np.asarray(dims.as_vector(), dtype=float)


#: step (m) of the forward differences of :func:`ik_noise_covariance`
IK_NOISE_STEP_M = 1e-5


def ik_noise_covariance(points: np.ndarray, sigma: float, eps: float = IK_NOISE_STEP_M) -> np.ndarray:
    """(18, 18) covariance of the IK outputs (12 joint values, 6 lengths) when every coordinate
    of every point carries independent noise of standard deviation ``sigma`` (m): to first order
    ``sigma^2 J J^T`` with J = d IK / d points (18, 27), by forward differences at ``points``
    (angle differences wrapped). This is the per-channel noise *and* its correlation across the
    channels: all channels of a frame are read from the same points (e.g. alpha1 and alpha3 of a
    raised arm nearly share an axis, so their noises are large and opposite while the arm's
    points barely move). Raises one of :data:`IK_ERRORS` where the IK does.

    Computed in one call of the compiled kernel (``human_ik_noise_covariance`` of
    src/human/human_model.hpp: the same 28 IK evaluations and operations, ~30x faster) when it is
    built and the human-model backend is the compiled one; otherwise, and wherever the kernel
    reports a failure (so that the error raised is the reference's), by
    :func:`ik_noise_covariance_reference`."""
    from safe_traj.human import kinematics_compiled as kc

    if kc.IK_NOISE_AVAILABLE and kc.use_compiled(None):
        C = kc.ik_noise_covariance(points, ALPHA1_CHART_LO, eps, sigma)
        if C is not None:
            return C
    return ik_noise_covariance_reference(points, sigma, eps)


def ik_noise_jacobian_reference(points: np.ndarray, eps: float = IK_NOISE_STEP_M) -> np.ndarray:
    """(18, 27) forward-difference Jacobian of the IK outputs (12 joint values then the 6 lengths
    in ``HumanDimensions.as_vector`` order) w.r.t. the 27 point coordinates (column 3 j + a:
    coordinate a of point j), differences of the angles (DOFs 2..11) wrapped to [-pi, pi): the
    numpy reference of the compiled kernel. Raises one of :data:`IK_ERRORS` where the IK does,
    InputError on a non-finite derivative."""
    P = np.asarray(points, dtype=float)
    q0, d0 = _ik_fast(P)
    out0 = np.concatenate([q0, d0])
    J = np.empty((N_DOF + 6, N_POINTS * 3))
    for j in range(N_POINTS):
        for a in range(3):
            pp = P.copy()
            pp[j, a] += eps
            q1, d1 = _ik_fast(pp)
            diff = np.concatenate([q1, d1]) - out0
            diff[2:N_DOF] = (diff[2:N_DOF] + np.pi) % (2 * np.pi) - np.pi
            J[:, 3 * j + a] = diff / eps
    if not np.all(np.isfinite(J)):
        raise InputError("IK noise covariance: non-finite IK derivative (singular skeleton)")
    return J


def ik_noise_covariance_reference(points: np.ndarray, sigma: float, eps: float = IK_NOISE_STEP_M) -> np.ndarray:
    """:func:`ik_noise_covariance` in numpy: ``sigma^2 J J^T`` with J of
    :func:`ik_noise_jacobian_reference` (28 calls of the IK)."""
    J = ik_noise_jacobian_reference(points, eps)
    return (sigma * sigma) * (J @ J.T)


def _ik_fast(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """:func:`run_ik` on the compiled kinematics when built (the same closed form, ~10x faster)."""
    from safe_traj.human import kinematics_compiled as kc

    p, dims = inverse_kinematics(points, backend="compiled" if kc.AVAILABLE else None)
    return np.asarray(p, dtype=float), np.asarray(dims.as_vector(), dtype=float)


def _probe_configurations(model: HumanModel) -> list[np.ndarray]:
    """A few generic admissible configurations (arms bent, away from shoulder singularities)."""
    base = np.zeros(N_DOF)
    base[2] = 0.3  # theta
    base[3] = 0.2  # rho
    confs = []
    for a in ((0.6, 0.5, 0.4, 1.2), (1.0, 0.3, -0.2, 0.9), (0.4, 0.8, 0.2, 1.6)):
        p = base.copy()
        p[4:8] = a
        p[8:12] = a[0] * 0.8, a[1] * 1.1, a[2] * 0.5, a[3] * 0.9
        confs.append(p)
    return confs


def ik_dependency(model: HumanModel, eps: float = 1e-4) -> np.ndarray:
    """(18, 9) bool: channel c (12 DOFs then 6 lengths) of the IK reads skeleton point j.

    Found by perturbing every coordinate of every point by eps (m) at a few generic
    configurations and recording which outputs move; the union over configurations is kept
    (a superset of the true dependency is the conservative side: more channels invalidated).
    """
    dep = np.zeros((N_DOF + 6, N_POINTS), dtype=bool)
    for p in _probe_configurations(model):
        pts = np.asarray(model.points(p), dtype=float)
        q0, d0 = run_ik(model, pts)
        out0 = np.concatenate([q0, d0])
        for j in range(N_POINTS):
            for a in range(3):
                pp = pts.copy()
                pp[j, a] += eps
                q1, d1 = run_ik(model, pp)
                diff = np.concatenate([q1, d1]) - out0
                diff[2:N_DOF] = (diff[2:N_DOF] + np.pi) % (2 * np.pi) - np.pi
                dep[:, j] |= np.abs(diff) > 1e-9
    return dep


@lru_cache(maxsize=16)
def gate_threshold(probability: float, dof: int = 3) -> float:
    """Chi-square quantile used as the squared-Mahalanobis gate."""
    return float(chi2.ppf(probability, dof))


def taylor_row(dt: float) -> np.ndarray:
    """[1, dt, dt^2/2, dt^3/6]: position after dt from (p, p', p'', p''')."""
    return np.array([1.0, dt, 0.5 * dt * dt, dt**3 / 6.0])


def point_mahalanobis(
    measured: np.ndarray,
    predicted: np.ndarray,
    jacobians: np.ndarray,
    joint_var: np.ndarray,
    isotropic_var: float | np.ndarray,
) -> np.ndarray:
    """(9,) squared Mahalanobis distances of measured vs predicted points.

    Args:
        measured, predicted: (9, 3) m.
        jacobians: (9, 3, 12) point Jacobians at the prediction.
        joint_var: (12,) marginal variances of the predicted joint values.
        isotropic_var: m^2 added on the diagonal (sensor noise + model error + lengths), scalar or (9,).
    """
    r = np.asarray(measured, dtype=float) - np.asarray(predicted, dtype=float)
    J = np.asarray(jacobians, dtype=float)
    sig = np.einsum("kaj,j,kbj->kab", J, joint_var, J)
    sig[:, [0, 1, 2], [0, 1, 2]] += np.reshape(isotropic_var, (-1, 1))
    sol = np.linalg.solve(sig, r[:, :, None])[:, :, 0]
    d2 = np.einsum("ka,ka->k", r, sol)
    return d2


def temporal_mahalanobis(
    measured: np.ndarray,
    previous: np.ndarray,
    gap_s: np.ndarray,
    predicted_velocity: np.ndarray,
    jacobians: np.ndarray,
    joint_vel_var: np.ndarray,
    noise_var: float,
    acc_max: float,
) -> np.ndarray:
    """(9,) squared Mahalanobis distances of each point's displacement since the same sensor's
    previous *accepted* measurement of it, against the displacement the filter predicts.

    v_j = (y_j - y_prev_j) - ydot_j * gap_j, covariance
    C_j = (2 sigma_pt^2 + (acc_max gap_j^2 / 2)^2) I + gap_j^2 J_j diag(var(p')) J_j^T.
    Differences of two measurements of one sensor cancel the static model mismatch, so this test
    stays tight where the FK gate must allow for the model error. Points without a recent previous
    measurement (gap_j = inf or nan) get 0 (not tested).
    """
    gap = np.asarray(gap_s, dtype=float)
    ok = np.isfinite(gap)
    g = np.where(ok, gap, 0.0)
    v = np.asarray(measured) - np.asarray(previous) - np.asarray(predicted_velocity) * g[:, None]
    J = np.asarray(jacobians, dtype=float)
    C = np.einsum("kaj,j,kbj->kab", J, joint_vel_var, J) * (g * g)[:, None, None]
    C[:, [0, 1, 2], [0, 1, 2]] += (2.0 * noise_var + (0.5 * acc_max * g * g) ** 2)[:, None]
    v = np.where(ok[:, None], v, 0.0)
    sol = np.linalg.solve(C, v[:, :, None])[:, :, 0]
    return np.einsum("ka,ka->k", v, sol)


def isotropic_gate_variance(point_noise_m: float, model_error_m: float, length_var_sum: float) -> float:
    """sigma_pt^2 + e_model^2 + sum(var(pi)) (m^2), the isotropic part of Sigma_j."""
    return point_noise_m**2 + model_error_m**2 + max(0.0, length_var_sum)


def gate_points(d2: np.ndarray, probability: float) -> np.ndarray:
    """(9,) bool: points inside the gate (NaN distances are outside)."""
    thr = gate_threshold(float(probability))
    d2 = np.asarray(d2, dtype=float)
    return np.isfinite(d2) & (d2 <= thr)


__all__ = [
    "gate_points",
    "gate_threshold",
    "ik_dependency",
    "ik_noise_covariance",
    "ik_noise_covariance_reference",
    "ik_noise_jacobian_reference",
    "isotropic_gate_variance",
    "point_mahalanobis",
    "temporal_mahalanobis",
    "run_ik",
    "taylor_row",
]

