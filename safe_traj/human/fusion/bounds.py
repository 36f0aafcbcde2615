"""The fusion output: a :class:`~safe_traj.human.state.HumanEstimate` with error bounds.

Cartesian skeleton points, velocities and accelerations come from the model's forward
kinematics at the (saturated) joint estimate with the estimated segment lengths
(velocities J p', accelerations J p'' + J' p' with J' the forward difference below).

Error bounds delta_y (m) and delta_y' (m/s) per skeleton point, used by the occupancy
predictors as the measurement-error enlargements of Ragaglia / Pereira & Althoff:

    delta_y_j  = k * sqrt(c * (tr(J_j P_pp J_j^T) + sum var(pi))) + e_model_j + mismatch_j
    delta_y'_j = k * sqrt(c * tr(Sigma_v,j)) + e_model_v,
    Sigma_v,j  = sum_d [J_jd  A_jd] [[P_vv, P_vp], [P_pv, P_pp]]_d [J_jd  A_jd]^T

- P_pp, P_vv, P_vp: the filter's per-DOF position / velocity covariance blocks (the covariance
  is block-diagonal across DOFs, :mod:`safe_traj.human.fusion.kalman`); J_j the (3, 12) point
  Jacobian at the current estimate p (fresh, not a cached one);
- A_j = dJ_j/dt evaluated with the estimated rate pdot (= d(J_j pdot)/dp, the Hessian is
  symmetric), so the point velocity error J(p^) pdot^ - J(p) pdot is, to first order,
  J_j dpdot + A_j dp: the velocity bound propagates the *joint* position/velocity covariance
  (with the cross term P_vp) through the kinematics, instead of adding omega * delta_y. A_j is
  the forward difference (J(p + h pdot) - J(p)) / h with h = ``JDOT_STEP_S`` (one batched
  Jacobian evaluation);
- k-sigma with the trace, statistically: for a Gaussian error e in R^3 with covariance Sigma,
  P(|e| > k sqrt(tr Sigma)) <= P(|z| > k), z ~ N(0, 1), for every Sigma and every k >= 1.24
  (Szekely & Bakirov 2003, "Extremal probabilities for Gaussian quadratic forms", Probab.
  Theory Relat. Fields 126: the tail of a weighted chi-square with weights summing to one is
  largest for a single weight, beyond x = 1.5365). Hence k = 3 is a <= 0.27 % per-point
  exceedance bound, k = 3.29 a 0.1 % one, whatever the shape of the error ellipsoid (the 3-dof
  chi quantile on the largest eigenvalue, 4.03 sqrt(lambda_max), is never smaller here: the
  point covariances are elongated, lambda_max ~ 0.7 tr);
- c = ``covariance_inflation`` compensates the optimism of the saw-tooth re-use of frames;
- the length term bounds the effect of the segment-length uncertainty (a length moves a point
  at most one-for-one);
- e_model, e_model_v (``model_error_m`` / ``head_model_error_m``, ``velocity_model_error_mps``)
  cover the unmodelled, varying mismatch between the person and the 12-DOF model; the
  *static* part, learnt per sensor and point by the tracker (see
  :mod:`safe_traj.human.fusion.gating`), is added to delta_y_j as ``mismatch`` (the output
  points are the model's forward kinematics). These are deterministic offsets of the output
  (FK) from the person, not noise, so they add linearly to the statistical term.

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

from safe_traj.human.fusion.kalman import N_DOF, FusionModel, TrackData, deterministic_bounds, make_dimensions
from safe_traj.human.model import HumanModel
from safe_traj.human.state import HumanEstimate

#: DOFs that are angles
_ANGULAR = np.arange(2, N_DOF)

#: factor on the squared Jacobian when it is taken from a cached configuration (<= one sensor
#: period old): covers a 20 % change of any Jacobian entry between two frames. Kept for callers
#: of :func:`error_bounds` with a cached Jacobian; :func:`make_estimate` uses fresh Jacobians.
JACOBIAN_MARGIN2 = 1.2**2

#: time step (s) of the forward difference giving dJ/dt along the estimated rates
JDOT_STEP_S = 1e-4


def squared_jacobian(jacobians: np.ndarray) -> np.ndarray:
    """(9, 12) sum over x, y, z of the squared point Jacobians (9, 3, 12)."""
    return np.square(np.asarray(jacobians)).sum(axis=1)


def position_bounds(model: FusionModel, data: TrackData, J2: np.ndarray) -> np.ndarray:
    """(9,) position bounds (m), delta_y of the module docstring without the learnt mismatch;
    ``J2`` (9, 12) from :func:`squared_jacobian`."""
    prm = model.params
    P = data.P
    var_p = J2 @ P[:N_DOF, 0, 0] + float(P[N_DOF:, 0, 0].sum())
    return prm.bound_sigma * np.sqrt(prm.covariance_inflation * np.maximum(var_p, 0.0)) + model.model_error


def velocity_variance(data: TrackData, J: np.ndarray, A: np.ndarray) -> np.ndarray:
    """(9,) tr(Sigma_v,j): the point velocity error variance (module docstring) from the point
    Jacobians ``J`` and their time derivatives ``A`` along the estimated rates, (9, 3, 12) each."""
    P = data.P
    jj = np.einsum("pcd,pcd->pd", J, J)
    ja = np.einsum("pcd,pcd->pd", J, A)
    aa = np.einsum("pcd,pcd->pd", A, A)
    var = jj @ P[:N_DOF, 1, 1] + 2.0 * (ja @ P[:N_DOF, 0, 1]) + aa @ P[:N_DOF, 0, 0]
    return np.maximum(var, 0.0)


def error_bounds(model: FusionModel, data: TrackData, J: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(9,) position bounds (m) and (9,) velocity bounds (m/s) of the skeleton points
    (module docstring), from the point Jacobians ``J`` (9, 3, 12) at the estimate and their
    time derivatives ``A`` (9, 3, 12) along the estimated rates (:func:`jacobian_and_rate`).
    The learnt mismatch is added by :func:`make_estimate`.

    ``process_model = "limits"`` (default): the bound of the module docstring's "Sound bound"
    section (noise-only covariance Pn, k-sigma, plus the deterministic motion term);
    ``"taylor"``: the statistical bound on the filter covariance P."""
    prm = model.params
    if prm.process_model != "limits":
        dy = position_bounds(model, data, squared_jacobian(J))
        dv = prm.bound_sigma * np.sqrt(prm.covariance_inflation * velocity_variance(data, J, A))
        return dy, dv + prm.velocity_model_error_mps
    return sound_error_bounds(model, data, J, A)


def sound_error_bounds(model: FusionModel, data: TrackData, J: np.ndarray, A: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Position (m) and velocity (m/s) bounds per point, noise part + deterministic part.

    Per joint channel d the error is e_d = n_d + m_d: n_d the response of the actual filter to
    the sensor noise (zero-mean, covariance Pn_d, exact for the gains used: Joseph form, frames
    used once), m_d the response to the motion's deviation from constant velocity, a bounded
    input (|p''| <= Table 1), enclosed by the zonotope (|m_pd| <= bp_d, |m_vd| <= bv_d,
    :func:`~safe_traj.human.fusion.kalman.deterministic_bounds`). Through the kinematics:

        |dx_j| <= k sqrt(c tr(J_j Pn_pp J_j^T) + sum var(pi)) + sum_d |J_jd| bp_d + e_model_j
        |dv_j| <= k sqrt(c tr Sigma_v,j(Pn))                   + sum_d (|J_jd| bv_d + |A_jd| bp_d) + e_model_v

    (triangle inequality on the deterministic part: every joint may be at its own worst case;
    the noise part as in the module docstring). Holds with the k-sigma probability of the noise
    part alone; the motion part is a worst case, not a probability.
    """
    prm = model.params
    P = data.Pn
    J2 = squared_jacobian(J)
    var_p = J2 @ P[:N_DOF, 0, 0] + float(P[N_DOF:, 0, 0].sum())
    bp, bv = deterministic_bounds(model, data)
    Jn = np.sqrt(J2)  # (9, 12) |J_jd|
    An = np.sqrt(np.square(A).sum(axis=1))
    dy = prm.bound_sigma * np.sqrt(prm.covariance_inflation * np.maximum(var_p, 0.0)) + Jn @ bp[:N_DOF]
    dy += float(bp[N_DOF:].sum()) + model.model_error
    jj = np.einsum("pcd,pcd->pd", J, J)
    ja = np.einsum("pcd,pcd->pd", J, A)
    aa = np.einsum("pcd,pcd->pd", A, A)
    var_v = np.maximum(jj @ P[:N_DOF, 1, 1] + 2.0 * (ja @ P[:N_DOF, 0, 1]) + aa @ P[:N_DOF, 0, 0], 0.0)
    dv = prm.bound_sigma * np.sqrt(prm.covariance_inflation * var_v) + Jn @ bv[:N_DOF] + An @ bp[:N_DOF]
    return dy, dv + prm.velocity_model_error_mps


def smooth_bounds(model: FusionModel, data: TrackData, t: float, dy: np.ndarray, dv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Output bounds that never drop faster than ``position_bound_shrink_mps`` /
    ``velocity_bound_shrink_mps2`` plus the fraction 1 / ``bound_shrink_time_s`` per second:
    b_out(t) = max(b(t), b_out(t_prev) (1 - gap / tau) - rate gap), gap = t - t_prev.

    Sound because b_out >= b at every tick (a larger bound only adds margin). Growth is not
    limited (it cannot be, soundly): the raw bound grows between frames only by what the error
    can grow in one tick (the propagated noise covariance and the input enclosure grow
    continuously); the saw-tooth drops at frame arrivals become gradual ramps, so the occupancy
    changes from tick to tick by at most ~ max(growth, rate * dt) (0.2 mm / 4 ms by default)
    instead of the 1-2 cm jumps of the raw bound.
    """
    prm = model.params
    gap = t - data.bound_t
    if 0.0 < gap <= 0.1:
        f = gap / prm.bound_shrink_time_s
        dy = np.maximum(dy, data.bound_p * (1.0 - f) - prm.position_bound_shrink_mps * gap)
        dv = np.maximum(dv, data.bound_v * (1.0 - f) - prm.velocity_bound_shrink_mps2 * gap)
    data.bound_p[:] = dy
    data.bound_v[:] = dv
    data.bound_t = float(t)
    return dy, dv


def kinematics_for_bounds(human_model: HumanModel, p: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points (9, 3) at p, point Jacobians J(p) (9, 3, 12) and A = dJ/dt along v (9, 3, 12),
    from ONE batched forward-kinematics pass at p and p + h v (forward difference,
    h = ``JDOT_STEP_S``; first-order exact, like the bound). Uses the model's Jacobian of a
    frames batch (``HumanModel._jacobians``, same package) to share the pass with the points."""
    fr = human_model.frames(np.stack([p, p + JDOT_STEP_S * v]))
    Jb = human_model._jacobians(fr)
    return fr.points[0], Jb[0], (Jb[1] - Jb[0]) / JDOT_STEP_S


def jacobian_and_rate(human_model: HumanModel, p: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """J(p) and A = dJ/dt along v (see :func:`kinematics_for_bounds`)."""
    _, J, A = kinematics_for_bounds(human_model, p, v)
    return J, A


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

    The bounds use fresh Jacobians at the estimate and their rate (:func:`jacobian_and_rate`);
    ``J2_cached`` is accepted for compatibility and ignored (a cached Jacobian needed the
    ``JACOBIAN_MARGIN2`` enlargement). ``mismatch`` (9,) m: the learnt static model mismatch per
    point (the tracker's ``Track.mismatch()``), added to the position bound: the output points
    are the model's FK, and the person's real points are that far from it."""
    S = data.S
    p = S[:N_DOF, 0].copy()
    v = S[:N_DOF, 1].copy()
    a = S[:N_DOF, 2].copy()
    pos, J, A = kinematics_for_bounds(human_model, p, v)
    vel = J @ v
    # J p'' + J' p'; J' from the forward difference (error O(h |p'|^2 |r|) ~ 1e-4 m/s^2, far
    # below the acceleration estimate's own error): avoids a third kinematics pass per tick
    acc = J @ a + A @ v
    dy, dv = error_bounds(model, data, J, A)
    if mismatch is not None:
        dy = dy + mismatch
    if model.params.process_model == "limits":
        dy, dv = smooth_bounds(model, data, t, dy, dv)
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

