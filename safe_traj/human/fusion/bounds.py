"""The fusion output: a :class:`~safe_traj.human.state.HumanEstimate` with error bounds.

Cartesian skeleton points, velocities and accelerations come from the model's forward
kinematics at the (saturated) joint estimate with the estimated segment lengths.

Error bounds delta_y (m) and delta_y' (m/s) per skeleton point, used by the occupancy
predictors as the measurement-error enlargements of Ragaglia / Pereira & Althoff:

    delta_y_j  = k * sqrt(c * tr(J_j P_pp J_j^T) + c * sum var(pi)) + e_model
    delta_y'_j = k * sqrt(c * tr(J_j P_vv J_j^T)) + omega_j * delta_y_j + e_model_v

- P_pp, P_vv: the filter's marginal position / velocity covariances (diagonal across DOFs by the
  block structure of :mod:`safe_traj.human.fusion.kalman`), J_j the (3, 12) point Jacobian;
  sqrt(trace) >= the largest standard deviation of the point in any direction, so the ball of
  radius k*sqrt(tr) contains the k-sigma ellipsoid;
- J_j may be the Jacobian at the latest frame's predicted configuration (at most one sensor
  period old), with its square enlarged by ``JACOBIAN_MARGIN2``;
- c = ``covariance_inflation`` compensates the optimism of the saw-tooth re-use of frames;
- the length term bounds the effect of the segment-length uncertainty (a length moves a point
  at most one-for-one);
- omega_j * delta_y_j, with omega_j = sum of |estimated rates| of the revolute DOFs that move point
  j (non-zero Jacobian columns), bounds the first-order velocity error caused by a position error
  delta_y on a rotating chain (v = omega x r; the chain's angular velocity has magnitude <= the
  sum of its joint rates);
- e_model, e_model_v (``model_error_m`` / ``head_model_error_m``, ``velocity_model_error_mps``) cover the unmodelled,
  varying mismatch between the person and the 12-DOF model; the *static* part, learnt per sensor
  and point by the tracker (see :mod:`safe_traj.human.fusion.gating`), is added to delta_y_j as
  ``mismatch`` (the output points are the model's forward kinematics).

This is a *bound under assumptions, not a guarantee*: it holds with probability ~ the k-sigma
level when the filter is consistent (linear-Gaussian model with noise levels not
underestimated, sensor timestamps on the filter clock, no undetected outlier in the current
measurements) and the person differs from the model by at most the model-error terms. Motion
that violates the joint limits used by the saturation step, long occlusions of all sensors
(the covariance grows and so does the bound, but the prior motion model may be wrong), and
systematic sensor bias are outside these assumptions.
"""

from __future__ import annotations

import numpy as np

from safe_traj.human.fusion.kalman import N_DOF, FusionModel, TrackData, make_dimensions
from safe_traj.human.model import HumanModel
from safe_traj.human.state import HumanEstimate

#: DOFs that are angles (their rates contribute to omega_j)
_ANGULAR = np.arange(2, N_DOF)


#: factor on the squared Jacobian when it is taken from a cached configuration (<= one sensor
#: period old): covers a 20 % change of any Jacobian entry between two frames.
JACOBIAN_MARGIN2 = 1.2**2


def squared_jacobian(jacobians: np.ndarray) -> np.ndarray:
    """(9, 12) sum over x, y, z of the squared point Jacobians (9, 3, 12)."""
    return np.square(np.asarray(jacobians)).sum(axis=1)


def error_bounds(model: FusionModel, data: TrackData, J2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(9,) position bounds (m) and (9,) velocity bounds (m/s) of the skeleton points
    (formulas in the module docstring); ``J2`` from :func:`squared_jacobian`, possibly cached
    and then already multiplied by ``JACOBIAN_MARGIN2``."""
    prm = model.params
    c = prm.covariance_inflation
    k = prm.bound_sigma
    P = data.P
    var_p = J2 @ P[:N_DOF, 0, 0] + float(P[N_DOF:, 0, 0].sum())
    var_v = J2 @ P[:N_DOF, 1, 1]
    dy = k * np.sqrt(c * np.maximum(var_p, 0.0)) + model.model_error
    # angular speed bound of the chain carrying each point: the rates of the revolute DOFs that move it
    omega = (J2[:, _ANGULAR] > 0.0) @ np.abs(data.S[_ANGULAR, 1])  # (9,)
    dv = k * np.sqrt(c * np.maximum(var_v, 0.0)) + omega * dy + prm.velocity_model_error_mps
    return dy, dv


def make_estimate(
    model: FusionModel,
    data: TrackData,
    human_model: HumanModel,
    t: float,
    human_id: int,
    J2_cached: np.ndarray | None = None,
    mismatch: np.ndarray | None = None,
) -> HumanEstimate:
    """Build the tick's :class:`HumanEstimate` from the track's (saturated) state.

    ``J2_cached``: squared Jacobians computed by the outlier gate at the latest frame's
    predicted configuration; used (times ``JACOBIAN_MARGIN2``) instead of a fresh Jacobian to
    save one forward-kinematics pass per tick. None computes it at the current estimate.
    ``mismatch`` (9,) m: the learnt static model mismatch per point (the tracker's
    ``Track.mismatch()``), added to the position bound: the output points are the model's FK,
    and the person's real points are that far from it."""
    S = data.S
    p = S[:N_DOF, 0].copy()
    v = S[:N_DOF, 1].copy()
    a = S[:N_DOF, 2].copy()
    pos, vel, acc = human_model.point_kinematics(p, v, a)
    if J2_cached is None:
        J2 = squared_jacobian(human_model.point_jacobians(p))
    else:
        J2 = J2_cached * JACOBIAN_MARGIN2
    dy, dv = error_bounds(model, data, J2)
    if mismatch is not None:
        dy = dy + mismatch
    return HumanEstimate(
        t=float(t),
        human_id=int(human_id),
        p=p,
        pdot=v,
        pddot=a,
        dimensions=human_model.dimensions,
        points=np.asarray(pos),
        point_velocities=np.asarray(vel),
        point_accelerations=np.asarray(acc),
        position_error_bound=dy,
        velocity_error_bound=dv,
        p_cov=np.diag(data.P[:N_DOF, 0, 0]),
    )


class ModelCache:
    """Rebuilds the HumanModel only when the estimated lengths moved by more than ``tol_m``."""

    def __init__(self, base: HumanModel, tol_m: float = 1e-3) -> None:
        self.tol = tol_m
        self.vector = np.asarray(base.dimensions.as_vector(), dtype=float)
        self.model = base

    def get(self, lengths: np.ndarray) -> HumanModel:
        lengths = np.asarray(lengths, dtype=float)
        if np.all(np.isfinite(lengths)) and np.max(np.abs(lengths - self.vector)) > self.tol:
            try:
                self.model = HumanModel(make_dimensions(lengths))
                self.vector = lengths.copy()
            except Exception:  # invalid lengths: keep the last good model (conservative: no crash)
                pass
        return self.model

