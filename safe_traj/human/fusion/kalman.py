"""Linear Kalman filter fusing several depth sensors in joint space (Ragaglia et al. section 4.1).

State (Ragaglia et al. eq. 43): s = [p, p', p'', p''', pi] with the 12 joint values p of
``safe_traj.human.model`` (order of eq. 37), their first three derivatives, and the 6 segment
lengths pi (``DIMENSION_NAMES``), 54 numbers.

Block structure used for speed. F (eq. 43) is ``kron(F4, I_12)`` on the joint part (F4 the
4x4 third-order Taylor matrix) and the identity on pi; G (eq. 44) is diagonal; every sensor's
observation (eqs. 45-46) reads each joint value and each segment length *directly*, and R
(eq. 47) is diagonal. Hence, starting from a block-diagonal P0, the covariance stays
block-diagonal: the filter is exactly 12 independent 4-state filters (one per DOF) plus 6
scalar filters (one per length), and stacking the sensors (eq. 46) is exactly a sequence of
scalar updates, one per sensor. We store the state as an (18, 4) array ``S`` (channel x
derivative; the length channels only use column 0) and the covariance as (18, 4, 4) ``P``;
one update is a handful of vectorised numpy operations on these. :meth:`TrackData.state_vector`
and :meth:`TrackData.covariance_matrix` rebuild the paper's 54-vector and 54x54 matrix.

Unsynchronised sensors (section 4.1.1). The filter runs at the controller rate while each
sensor's latest frame is held until a newer one arrives. With ``reuse="once"`` (default) a frame
enters the filter once, at the first tick after its arrival; with ``reuse="sawtooth"`` (the
paper's rule, for the ``"taylor"`` model) the observation variance of a held frame is reset to
sigma_z^2 when the frame is fresh and grows by sigma_z^2 at every re-use, a saw tooth; with
``reuse="once"`` a frame is used once only (statistically cleaner, offered for comparison).
Re-using one noisy frame n times counts its noise n times, so the saw-tooth filter's covariance
is optimistic by up to ~H_n = 1 + 1/2 + ... + 1/n. With the ``"taylor"`` model the error bounds
(:func:`safe_traj.human.fusion.bounds.error_bounds`) inflate the covariance by
``FusionParams.covariance_inflation`` (1.5) and use k = 3: on the synthetic scenes of
``tests/fusion`` the point position errors of the saw-tooth filter reach 2.1-2.4 sqrt(trace)
at the 99.9 % level (1.4-1.6 with ``reuse="once"``, whose covariance trace is ~3x larger), below the
Gaussian worst case 3.29 (see :mod:`safe_traj.human.fusion.bounds`): the joint-space filter
ignores the correlation of the IK errors of channels read from the same points, which makes
its Cartesian covariance conservative; the stated bounds hold on >= 99.5 % of point-ticks.

Latency (an extension of the paper). A frame captured at t_c and used at filter time t has
age a = t - t_c. Instead of treating it as a measurement of p(t) (which lags by a * p'), the
observation row is the backward Taylor expansion h(a) = [1, -a, a^2/2, -a^3/6], i.e. the
measurement is modelled as p(t - a). This costs nothing extra (h is the same for all channels;
the length channels have zero derivatives) and removes the lag of a late sensor, provided the
sensor timestamps are on the filter's clock.

Bounded-acceleration model and a sound error bound (``process_model = "limits"``, default; an
extension of the paper, issue 12). The human model bounds every DOF's acceleration (Ragaglia
Table 1) and nothing above it: jerks are unbounded (a person may switch from +a_max to -a_max
at once). So the filter is a *constant-velocity* filter per DOF (acceleration and jerk states kept
at 0: zero prior, zero noise, zero gain) and the true motion is p'' = u(t), |u| <= a_max -- an
unknown, bounded input, not noise. By linearity the estimation error e = s_true - s of every
channel splits exactly into

- a noise part n, the filter's response to the sensor noise alone: zero-mean with covariance
  ``Nf`` over all channels jointly (each frame's IK noise covariance R = sigma^2 J_IK J_IK^T
  correlates the channels read from the same points), propagated for the gains actually used
  (``Nf <- F Nf F^T`` without process noise, Joseph form ``A Nf A^T + K R K^T`` at updates,
  A = I - k h^T per channel; :func:`_noise_update`). ``Pn`` is the same per channel under the
  older independent sigma_z model, kept as the diagnostic it was. Exact for any gains, hence the
  design process noise (:meth:`FusionModel.process_noise_blocks`, scaled by a_max) is a tuning
  of the *gains* only and no safety assumption. Frames are used once (``reuse = "once"``), so
  the noise of successive updates is independent (the saw-tooth re-use of one frame would make
  it correlated and Pn optimistic);
- a motion part m, the response to the input u, enclosed by a zonotope ``Zc + ZG xi``,
  |xi| <= 1 (:func:`deterministic_bounds`): between updates the input over a span T adds the
  two generators of :func:`flush_input` (exact enclosure of the double integrator's reach set,
  (int (T-s) u, int u) for |u| <= a); the stale row h(a) adds its residual
  |p(t-a) - p(t) + a p'(t)| <= a_max a^2/2 times -k (:func:`_bound_update`); the zonotope maps
  through F and A exactly like the error; known shifts of the estimate (saturation, coasting)
  shift its centre exactly (:func:`shift_estimate`); old generators are merged into an
  interval hull (a superset); a track or channel (re)start sets |position error| <= v_max * age
  and |velocity error| <= v_max (the rate prior is the limits, not a Gaussian).

The per-channel bounds are then k sqrt(diag Nf) (probabilistic, sensor noise only) plus the zonotope's
interval hull (worst case over every admissible motion, including bang-bang at the limits), mapped
to the skeleton points in :mod:`safe_traj.human.fusion.bounds`. Assumptions: accelerations within
the limits (x, y: the body-frame bound plus the turning term theta' x v, see
:func:`input_bound`), sensor timestamps on the filter clock, per-channel IK noise no larger than
sigma_z (see the bounds module for how the Cartesian bound absorbs the channels' correlation).

Invalid measurements (section 4.1.2, eq. 58): the innovation *and the gain* of every invalid
channel are zeroed, i.e. its row of H_k is removed, so neither state nor covariance change;
with no valid measurement the filter outputs the a-priori estimate (eqs. 48-51).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.human.fusion.validity import ValidityParams
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import N_DOF, HumanDimensions, HumanModel

N_DIMENSIONS = 6
#: filter channels: 12 joint values + 6 segment lengths
N_CHANNELS = N_DOF + N_DIMENSIONS
#: derivative orders per channel (position, velocity, acceleration, jerk)
N_DERIVATIVES = 4
#: DOF indices measured in metres (x, y); all other DOFs are angles (wrapped innovations)
LINEAR_DOFS = (0, 1)

_REUSE = ("sawtooth", "once")
_PROCESS_MODELS = ("limits", "taylor")
#: generator columns of the deterministic-error zonotope: [0, 2) the track-start prior (position,
#: velocity), [2, 4) the interval-hull block of reduced generators, [4, M) recent ones
_Z_PRIOR = 2
_Z_BOX = 4
#: error rows tracked by the zonotope: position, velocity (the constant-velocity model has no others)
_Z_ROWS = 2


def length_dependency(model: HumanModel, eps: float = 1e-4) -> np.ndarray:
    """(9, 6) bool: skeleton point j moves when segment length l changes (forward kinematics with
    each length perturbed by ``eps`` m at two generic configurations; the union is kept, a superset
    of the true dependency is the conservative side). A length moves a point at most one-for-one,
    so point j's length error is at most the sum of its lengths' errors (bounds module)."""
    vec = np.asarray(model.dimensions.as_vector(), dtype=float)
    dep = np.zeros((9, N_DIMENSIONS), dtype=bool)
    for a in ((0.6, 0.5, 0.4, 1.2), (1.0, 0.3, -0.2, 0.9)):
        p = np.zeros(N_DOF)
        p[2], p[3] = 0.3, 0.2
        p[4:8] = a
        p[8:12] = a[0] * 0.8, a[1] * 1.1, a[2] * 0.5, a[3] * 0.9
        base = np.asarray(model.points(p), dtype=float)
        for i in range(N_DIMENSIONS):
            v = vec.copy()
            v[i] += eps
            moved = np.asarray(HumanModel(HumanDimensions.from_vector(v)).points(p), dtype=float)
            dep[:, i] |= np.linalg.norm(moved - base, axis=1) > 1e-9
    return dep


def taylor_transition(dt: float) -> np.ndarray:
    """F4 of Ragaglia et al. eq. (43): third-order Taylor transition for one DOF over dt (s)."""
    return np.array(
        [
            [1.0, dt, dt * dt / 2.0, dt**3 / 6.0],
            [0.0, 1.0, dt, dt * dt / 2.0],
            [0.0, 0.0, 1.0, dt],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def process_noise_diag(sigmas: tuple[float, float, float, float], dt: float) -> np.ndarray:
    """Diagonal of G for one DOF, Ragaglia et al. eq. (44): the Cauchy remainders
    sigma_p^2 dt^4/24, sigma_v^2 dt^3/6, sigma_a^2 dt^2/2, sigma_j^2 dt."""
    sp, sv, sa, sj = sigmas
    dt = abs(dt)
    return np.array([sp * sp * dt**4 / 24.0, sv * sv * dt**3 / 6.0, sa * sa * dt * dt / 2.0, sj * sj * dt])


def _check_positive(name: str, value: float, allow_zero: bool = False) -> None:
    ok = value >= 0.0 if allow_zero else value > 0.0
    if not (isinstance(value, (int, float)) and math.isfinite(value) and ok):
        raise ConfigurationError(f"FusionParams.{name} must be a finite {'non-negative' if allow_zero else 'positive'} number, got {value!r}")


@dataclass(frozen=True)
class FusionParams:
    """Tuning of the fusion filter (all SI: s, m, rad).

    dt: nominal filter period (s), the controller tick (4 ms).
    point_noise_m: standard deviation of one coordinate of a sensor skeleton point (m);
        used by the outlier gate and, unless given explicitly, to derive sigma_z.
    sigma_z_linear / sigma_z_angular / sigma_z_dimension: sigma_z of eq. (47) for the x, y
        channels (m), the angle channels (rad) and the segment lengths (m); ``None`` derives them
        from ``point_noise_m`` (angles: sqrt(2) * point noise / 0.25 m, a short segment).
    process_model: ``"limits"`` (default: constant-velocity filter, design noise scaled by the
        limits' accelerations, sound bound with the deterministic motion term, module docstring)
        or ``"taylor"`` (the paper's third-order model with eq. 44 and the statistical bound).
    process_time_s: ``"limits"``: the design white-acceleration intensity is a_max^2 times this
        (s); 0.3 s minimises the wrist's position + 0.4 s x velocity bound on the test scenes
        (0.1-0.8 s change it by < 7 %); it shapes the gains only.
    zonotope_generators: columns of the motion-error zonotope per channel (older ones are merged
        into an interval hull; 512 keeps ~3 s of history, so merging happens to negligible ones).
    position_bound_shrink_mps, velocity_bound_shrink_mps2, bound_shrink_time_s: the output bounds
        drop at most by rate * dt + bound * dt / time per tick (``bounds.smooth_bounds``).
    convergence_ratio: a track has converged when its start prior is at most this share of
        every joint's velocity bound (``HumanTracker.converged``, the warm-up).
    process_sigma_linear / process_sigma_angular: ``"taylor"`` only: (sigma_p, sigma_v, sigma_a,
        sigma_j) of eq. (44) for x, y and for the angles; sigma_j (the jerk random walk, m/s^3/sqrt(s) or rad/...)
        dominates. The defaults (2 m/s^3/sqrt(s), 3 rad/s^3/sqrt(s)) suit motion within the
        default limits (Ragaglia Table 1: |p''| <= 0.1 m/s^2, <= 0.79 rad/s^2): the random walk
        lets the acceleration wander by 3 rad/s^2 in one second, ~4x that limit. They were
        5 and 10 before; the smaller values cut the velocity bound by ~1/3 while the
        truth stays inside the stated bounds in every ``tests/fusion`` scenario. Faster, real
        motion needs larger values (the mocap replay test uses 200 rad/s^3/sqrt(s)).
    process_sigma_dimension: random walk of the segment lengths (m/sqrt(s)), small.
    initial_sigma_linear / initial_sigma_angular: prior std of (position, velocity, acceleration,
        jerk) at track start; position ``None`` = sigma_z. The velocity (and, for the angles, the
        acceleration) prior is further capped by the limits' largest |rate| (``FusionModel``).
    reuse: ``"sawtooth"`` (Ragaglia section 4.1.1) or ``"once"``.
    max_measurement_age_s: a held frame older than this is not used any more (a sensor that
        stopped delivering stops influencing the estimate).
    gate_probability: the outlier gate keeps a point when its Mahalanobis distance is below the
        chi-square(3) quantile of this probability (see :mod:`safe_traj.human.fusion.gating`).
    model_error_m: how far the real skeleton points may be from the model's forward kinematics
        (m), added to the gate covariance and to the position bound.
    head_model_error_m: the same for the head point (m): the model's head is fixed on the spine
        axis, a real head nods and turns (~0.15 m lever), so its mismatch varies most.
    velocity_model_error_mps: the same for point velocities (m/s), added to the velocity bound.
    bound_sigma: k of the k-sigma error bounds (noise part); covariance_inflation: factor on the
        covariance in the bounds (1 with frames used once; >1 compensates the saw-tooth double
        counting of the ``"taylor"``/``"sawtooth"`` configuration).
    reacquire_after_s: a track whose confident measurements have all been gated for this long
        is re-initialised from the latest frame (the gate must not lock the filter out forever).
    mismatch_time_constant_s: time constant (s) of the running estimate of each sensor's static
        point mismatch with the model (see :mod:`safe_traj.human.fusion.gating`).
    point_acceleration_max_mps2, temporal_gate_max_gap_s: the temporal outlier test (see
        :mod:`safe_traj.human.fusion.gating`): largest point acceleration not in the filter's
        velocity (m/s^2) and largest gap to the previous accepted measurement that is tested (s).
    coast_after_s, coast_time_constant_s: a channel without any valid measurement for longer than
        coast_after_s (occluded) has its velocity, acceleration and jerk *means* decayed with this
        time constant, so an occluded arm is not extrapolated by a third-order Taylor model for
        seconds; the covariance keeps growing as in eq. (49) (the error bounds stay those of
        the undamped model, the conservative side). An extension of the paper.
    occlusion_reset_s: a point untrusted in a sensor for longer than this is *re-acquired* when
        it reappears: its mismatch is re-learnt from the frame's IK-fit residual and the channels that
        no sensor measured meanwhile restart from this frame (see ``HumanTracker._reacquire``).
    saturate: apply the bounded-estimate step (eqs. 59-65) and feed it back.
    validity: :class:`ValidityParams`.
    """

    dt: float = 0.004
    point_noise_m: float = 0.02
    sigma_z_linear: float | None = None
    sigma_z_angular: float | None = None
    sigma_z_dimension: float | None = None
    process_sigma_linear: tuple[float, float, float, float] = (0.5, 0.5, 1.0, 2.0)
    process_sigma_angular: tuple[float, float, float, float] = (0.5, 0.5, 2.0, 3.0)
    process_sigma_dimension: float = 1e-3
    initial_sigma_linear: tuple[float | None, float, float, float] = (None, 1.0, 1.0, 2.0)
    initial_sigma_angular: tuple[float | None, float, float, float] = (None, 2.0, 5.0, 20.0)
    reuse: str = "once"
    max_measurement_age_s: float = 0.25
    gate_probability: float = 0.9999
    model_error_m: float = 0.02
    head_model_error_m: float = 0.08
    velocity_model_error_mps: float = 0.05
    bound_sigma: float = 3.0
    covariance_inflation: float = 1.0
    reacquire_after_s: float = 0.5
    mismatch_time_constant_s: float = 0.5
    point_acceleration_max_mps2: float = 50.0
    temporal_gate_max_gap_s: float = 0.1
    coast_after_s: float = 0.1
    occlusion_reset_s: float = 0.2
    coast_time_constant_s: float = 0.2
    saturate: bool = True
    validity: ValidityParams = field(default_factory=ValidityParams)
    process_model: str = "limits"
    process_time_s: float = 0.3
    zonotope_generators: int = 512
    position_bound_shrink_mps: float = 0.05
    velocity_bound_shrink_mps2: float = 0.5
    bound_shrink_time_s: float = 1.0
    convergence_ratio: float = 0.1

    def __post_init__(self) -> None:
        _check_positive("dt", self.dt)
        _check_positive("point_noise_m", self.point_noise_m)
        for name in ("sigma_z_linear", "sigma_z_angular", "sigma_z_dimension"):
            v = getattr(self, name)
            if v is not None:
                _check_positive(name, v)
        for name in ("process_sigma_linear", "process_sigma_angular"):
            v = tuple(getattr(self, name))
            if len(v) != 4:
                raise ConfigurationError(f"FusionParams.{name} must have 4 entries, got {v!r}")
            for x in v:
                _check_positive(name, float(x), allow_zero=True)
            object.__setattr__(self, name, tuple(float(x) for x in v))
        for name in ("initial_sigma_linear", "initial_sigma_angular"):
            v = tuple(getattr(self, name))
            if len(v) != 4:
                raise ConfigurationError(f"FusionParams.{name} must have 4 entries, got {v!r}")
            for x in v[1:] + ((v[0],) if v[0] is not None else ()):
                _check_positive(name, float(x))
        _check_positive("process_sigma_dimension", self.process_sigma_dimension, allow_zero=True)
        if self.reuse not in _REUSE:
            raise ConfigurationError(f"FusionParams.reuse must be one of {_REUSE}, got {self.reuse!r}")
        _check_positive("max_measurement_age_s", self.max_measurement_age_s)
        if not (0.0 < self.gate_probability < 1.0):
            raise ConfigurationError(f"FusionParams.gate_probability must be in (0, 1), got {self.gate_probability!r}")
        _check_positive("model_error_m", self.model_error_m, allow_zero=True)
        _check_positive("head_model_error_m", self.head_model_error_m, allow_zero=True)
        _check_positive("velocity_model_error_mps", self.velocity_model_error_mps, allow_zero=True)
        _check_positive("bound_sigma", self.bound_sigma)
        if not (math.isfinite(self.covariance_inflation) and self.covariance_inflation >= 1.0):
            raise ConfigurationError(
                f"FusionParams.covariance_inflation must be >= 1, got {self.covariance_inflation!r}"
            )
        _check_positive("reacquire_after_s", self.reacquire_after_s)
        _check_positive("mismatch_time_constant_s", self.mismatch_time_constant_s)
        _check_positive("coast_after_s", self.coast_after_s)
        _check_positive("point_acceleration_max_mps2", self.point_acceleration_max_mps2)
        _check_positive("temporal_gate_max_gap_s", self.temporal_gate_max_gap_s)
        _check_positive("occlusion_reset_s", self.occlusion_reset_s)
        _check_positive("coast_time_constant_s", self.coast_time_constant_s)
        if self.process_model not in _PROCESS_MODELS:
            raise ConfigurationError(f"FusionParams.process_model must be one of {_PROCESS_MODELS}, got {self.process_model!r}")
        _check_positive("process_time_s", self.process_time_s)
        if not (isinstance(self.zonotope_generators, int) and self.zonotope_generators >= 16):
            raise ConfigurationError(f"FusionParams.zonotope_generators must be an int >= 16, got {self.zonotope_generators!r}")
        _check_positive("position_bound_shrink_mps", self.position_bound_shrink_mps, allow_zero=True)
        _check_positive("velocity_bound_shrink_mps2", self.velocity_bound_shrink_mps2, allow_zero=True)
        _check_positive("bound_shrink_time_s", self.bound_shrink_time_s)
        if not (0.0 < self.convergence_ratio <= 1.0):
            raise ConfigurationError(f"FusionParams.convergence_ratio must be in (0, 1], got {self.convergence_ratio!r}")
        if not isinstance(self.validity, ValidityParams):
            raise ConfigurationError("FusionParams.validity must be a ValidityParams")


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class FusionModel:
    """Immutable description of the fusion problem: human model, limits, tuning, sensor count.

    Derived (read-only) arrays, computed once:
        ``sigma_z2`` (18,) base observation variances of eq. (47);
        ``F4`` (4, 4) and ``G4_linear``/``G4_angular`` (4,) at the nominal dt;
        ``angular`` (18,) bool channels whose innovation is wrapped to (-pi, pi];
        ``dependency`` (18, 9) bool, which skeleton points the closed-form inverse kinematics of
        each channel reads, found numerically once by perturbing each point (robust to the IK's
        implementation details); ``P0`` (18, 4, 4) initial covariance.
    """

    human_model: HumanModel
    limits: HumanLimits
    params: FusionParams = field(default_factory=FusionParams)
    n_sensors: int = 2

    def __post_init__(self) -> None:
        if not isinstance(self.n_sensors, int) or self.n_sensors < 1:
            raise ConfigurationError(f"FusionModel.n_sensors must be a positive int, got {self.n_sensors!r}")
        prm = self.params
        dims = self.human_model.dimensions
        dvec = np.asarray(dims.as_vector(), dtype=float)
        sz_lin = prm.sigma_z_linear if prm.sigma_z_linear is not None else prm.point_noise_m
        sz_ang = prm.sigma_z_angular if prm.sigma_z_angular is not None else math.sqrt(2.0) * prm.point_noise_m / 0.25
        sz_dim = prm.sigma_z_dimension if prm.sigma_z_dimension is not None else math.sqrt(2.0) * prm.point_noise_m
        sz = np.full(N_CHANNELS, sz_ang)
        sz[list(LINEAR_DOFS)] = sz_lin
        sz[N_DOF:] = sz_dim
        angular = np.ones(N_CHANNELS, dtype=bool)
        angular[list(LINEAR_DOFS)] = False
        angular[N_DOF:] = False
        p0 = np.zeros((N_CHANNELS, N_DERIVATIVES, N_DERIVATIVES))
        for c in range(N_CHANNELS):
            if c >= N_DOF:
                p0[c, 0, 0] = sz[c] ** 2
                continue
            init = prm.initial_sigma_linear if c in LINEAR_DOFS else prm.initial_sigma_angular
            s0 = init[0] if init[0] is not None else sz[c]
            p0[c] = np.diag([s0 * s0, init[1] ** 2, init[2] ** 2, init[3] ** 2])
        # Prior rates no wider than the model limits (the saturation step's assumption: the
        # person moves within them): a Gaussian prior whose sigma is the largest admissible
        # |rate| is over-dispersed w.r.t. any distribution on the admissible box, so the
        # posterior stays conservative while the track-start transient of the bounds shrinks.
        lim = self.limits.arrays()
        vabs = np.maximum(np.abs(lim["vel_min"]), np.abs(lim["vel_max"]))
        aabs = np.maximum(np.abs(lim["acc_min"]), np.abs(lim["acc_max"]))
        # x, y limits are body-frame (forward / lateral) speeds: a world-frame rate is at most
        # their norm; their accelerations add the turning terms, so x, y keep the configured prior
        vabs[list(LINEAR_DOFS)] = math.hypot(vabs[LINEAR_DOFS[0]], vabs[LINEAR_DOFS[1]])
        aabs[list(LINEAR_DOFS)] = math.inf
        p0[:N_DOF, 1, 1] = np.minimum(p0[:N_DOF, 1, 1], np.square(vabs))
        p0[:N_DOF, 2, 2] = np.minimum(p0[:N_DOF, 2, 2], np.square(aabs))
        # bounded-acceleration model (process_model "limits"): per channel the largest |rate| and
        # |acceleration| of the limits; world-frame x, y: the norm of the body-frame bounds (the
        # turning term theta' x v is added at run time from the estimate, see ``input_bound``)
        vb = np.zeros(N_CHANNELS)
        ab = np.zeros(N_CHANNELS)
        vb[:N_DOF] = vabs
        ab[:N_DOF] = np.maximum(np.abs(lim["acc_min"]), np.abs(lim["acc_max"]))
        vfx = max(abs(float(lim["vel_min"][0])), abs(float(lim["vel_max"][0])))
        vb[list(LINEAR_DOFS)] = math.hypot(vfx, max(abs(float(lim["vel_min"][1])), abs(float(lim["vel_max"][1]))))
        ab[list(LINEAR_DOFS)] = math.hypot(float(np.abs([lim["acc_min"][0], lim["acc_max"][0]]).max()),
                                           float(np.abs([lim["acc_min"][1], lim["acc_max"][1]]).max()))
        if prm.process_model == "limits":
            p0[:N_DOF, 2:, :] = 0.0  # constant-velocity filter: no acceleration / jerk states
            p0[:N_DOF, :, 2:] = 0.0
        from safe_traj.human.fusion.gating import ik_dependency  # local: gating imports this module

        dep = ik_dependency(self.human_model)
        object.__setattr__(self, "length_dependency", _readonly(length_dependency(self.human_model)))
        object.__setattr__(self, "sigma_z2", _readonly(sz * sz))
        object.__setattr__(self, "angular", _readonly(angular))
        object.__setattr__(self, "P0", _readonly(p0))
        object.__setattr__(self, "F4", _readonly(taylor_transition(prm.dt)))
        object.__setattr__(self, "G4_linear", _readonly(process_noise_diag(prm.process_sigma_linear, prm.dt)))
        object.__setattr__(self, "G4_angular", _readonly(process_noise_diag(prm.process_sigma_angular, prm.dt)))
        object.__setattr__(self, "dependency", _readonly(dep))
        object.__setattr__(self, "FT4", _readonly(self.F4.T.copy()))
        object.__setattr__(self, "FFT", _readonly(np.kron(self.F4, self.F4).T.copy()))
        object.__setattr__(self, "vel_bound", _readonly(vb))
        object.__setattr__(self, "acc_bound", _readonly(ab))
        object.__setattr__(self, "theta_rate_bound", float(vabs[2]))
        object.__setattr__(self, "G_flat", _readonly(self._g_flat(prm.dt)))
        object.__setattr__(self, "angular_f", _readonly(angular.astype(float)))
        me = np.full(9, prm.model_error_m)
        me[0] = max(prm.head_model_error_m, prm.model_error_m)  # POINTS[0] == "head"
        object.__setattr__(self, "model_error", _readonly(me))
        object.__setattr__(self, "default_dimensions", _readonly(dvec))

    # typed attributes set in __post_init__ (declared for type checkers)
    sigma_z2: np.ndarray = field(init=False, repr=False)
    angular: np.ndarray = field(init=False, repr=False)
    P0: np.ndarray = field(init=False, repr=False)
    F4: np.ndarray = field(init=False, repr=False)
    G4_linear: np.ndarray = field(init=False, repr=False)
    G4_angular: np.ndarray = field(init=False, repr=False)
    dependency: np.ndarray = field(init=False, repr=False)
    default_dimensions: np.ndarray = field(init=False, repr=False)
    FT4: np.ndarray = field(init=False, repr=False)
    FFT: np.ndarray = field(init=False, repr=False)
    G_flat: np.ndarray = field(init=False, repr=False)
    angular_f: np.ndarray = field(init=False, repr=False)
    model_error: np.ndarray = field(init=False, repr=False)  # (9,) m per skeleton point
    vel_bound: np.ndarray = field(init=False, repr=False)  # (18,) largest |rate| per channel
    acc_bound: np.ndarray = field(init=False, repr=False)  # (18,) largest |acceleration| (x, y: body part)
    theta_rate_bound: float = field(init=False, repr=False)
    length_dependency: np.ndarray = field(init=False, repr=False)  # (9, 6) bool: point j moves with length l

    def _g_flat(self, dt: float) -> np.ndarray:
        """(18, 16) process-noise blocks per channel, flattened (:meth:`process_noise_blocks`)."""
        return self.process_noise_blocks(dt).reshape(N_CHANNELS, N_DERIVATIVES * N_DERIVATIVES)

    def design_acceleration(self) -> np.ndarray:
        """(18,) acceleration scale a_d (m/s^2, rad/s^2) of the *design* process noise of the
        ``"limits"`` model: the Table 1 bound per DOF; x, y twice the body-frame norm (a typical
        turning allowance; the deterministic bound uses the exact run-time bound instead)."""
        a = np.array(self.acc_bound, dtype=float)
        a[list(LINEAR_DOFS)] *= 2.0
        return a

    def process_noise_blocks(self, dt: float) -> np.ndarray:
        """(18, 4, 4) process-noise covariance per channel for a step dt (s).

        ``"taylor"``: the diagonal G of Ragaglia et al. eq. (44). ``"limits"``: the discrete
        white-acceleration noise of a constant-velocity model, q [[dt^3/3, dt^2/2], [dt^2/2, dt]]
        with the intensity q_d = a_d^2 * ``process_time_s`` set by the DOF's acceleration bound
        a_d (:meth:`design_acceleration`, Table 1): the noise is scaled by the model's limits. It
        only shapes the gains; the bound on the motion-induced error is deterministic
        (:func:`deterministic_bounds`), so no value of it is a safety assumption.
        """
        out = np.zeros((N_CHANNELS, N_DERIVATIVES, N_DERIVATIVES))
        dt = abs(dt)
        if self.params.process_model == "taylor":
            g = self.process_noise(dt)
            for d in range(N_DERIVATIVES):
                out[:, d, d] = g[:, d]
            return out
        q = np.square(self.design_acceleration()[:N_DOF]) * self.params.process_time_s
        out[:N_DOF, 0, 0] = q * dt**3 / 3.0
        out[:N_DOF, 0, 1] = out[:N_DOF, 1, 0] = q * dt * dt / 2.0
        out[:N_DOF, 1, 1] = q * dt
        out[N_DOF:, 0, 0] = self.params.process_sigma_dimension**2 * dt
        return out

    def process_noise(self, dt: float) -> np.ndarray:
        """(18, 4) diagonal of G (eq. 44) per channel for a step dt (s)."""
        if dt == self.params.dt:
            gl, ga = self.G4_linear, self.G4_angular
        else:
            gl = process_noise_diag(self.params.process_sigma_linear, dt)
            ga = process_noise_diag(self.params.process_sigma_angular, dt)
        g = np.empty((N_CHANNELS, N_DERIVATIVES))
        g[:N_DOF] = ga
        g[list(LINEAR_DOFS)] = gl
        g[N_DOF:] = 0.0
        g[N_DOF:, 0] = self.params.process_sigma_dimension**2 * abs(dt)
        return g


class TrackData:
    """Mutable per-track data: state, covariance, held sensor frames, counters, scratch buffers.

    Allocated once per track; the hot path (:func:`predict`, :func:`update`) works in place. The
    arrays are only ever modified in place, never rebound: the compiled tick
    (:mod:`safe_traj.human.fusion.fusion_compiled`) holds references to them.
    Sensor slot i holds the latest accepted frame of sensor i converted to joint space:
    ``z[i]`` (18,) = [p (12), lengths (6)], ``z_valid[i]`` (18,) bool, ``z_t[i]`` capture time,
    ``z_reuse[i]`` how many ticks it has been used.
    """

    def __init__(self, model: FusionModel) -> None:
        n = model.n_sensors
        self.model = model
        # the scalar state (t, nz, t_flush, bound_t, oldest_valid) in one array, so that the compiled
        # tick (:mod:`safe_traj.human.fusion.fusion_compiled`) shares it in place; properties below
        self._sc = np.array([-math.inf, float(_Z_BOX), -math.inf, -math.inf, -math.inf])
        self.S = np.zeros((N_CHANNELS, N_DERIVATIVES))
        self.P = np.zeros((N_CHANNELS, N_DERIVATIVES, N_DERIVATIVES))
        self.t = -math.inf
        self.initialised = False
        self.z = np.zeros((n, N_CHANNELS))
        self.z_valid = np.zeros((n, N_CHANNELS), dtype=bool)
        self.z_t = np.full(n, -math.inf)
        self.z_reuse = np.zeros(n, dtype=np.int64)
        # per sensor slot: covariance (18, 18) of the held frame's IK output noise (gating.ik_noise_covariance)
        self.z_R = np.zeros((n, N_CHANNELS, N_CHANNELS))
        self._P_flat = self.P.reshape(N_CHANNELS, N_DERIVATIVES * N_DERIVATIVES)  # a view
        self._h = np.ones(N_DERIVATIVES)
        self.channel_last_valid = np.full(N_CHANNELS, -math.inf)  # last time a valid measurement entered
        self.oldest_valid = -math.inf  # <= channel_last_valid.min() (lets predict skip the coasting test)
        # sound error bound (process_model "limits"; module docstring "Error bound"): the noise-only
        # covariance Pn of the actual filter, and the zonotope c + G xi (|xi_i| <= 1) of the
        # deterministic, motion-induced error s_true - s
        m = model.params.zonotope_generators
        self.Pn = np.zeros((N_CHANNELS, N_DERIVATIVES, N_DERIVATIVES))
        self._Pn_flat = self.Pn.reshape(N_CHANNELS, N_DERIVATIVES * N_DERIVATIVES)
        # the same noise error with the channels' correlations (:func:`_noise_update`): covariance of
        # e = [position errors (18), velocity errors (18)] of the actual filter's response to the
        # frames' noise, each frame's noise the IK's response to the point noise (all channels of
        # one frame read the same points, so their noise is correlated)
        self.Nf = np.zeros((2 * N_CHANNELS, 2 * N_CHANNELS))
        self._A = np.eye(2 * N_CHANNELS)  # scratch of _noise_update
        self.Zc = np.zeros((N_CHANNELS, _Z_ROWS))
        self.ZG = np.zeros((N_CHANNELS, _Z_ROWS, m))
        self.nz = _Z_BOX  # next free generator column
        self.t_flush = -math.inf  # the input enclosure covers up to this time; later input is pending
        self.input_scale = np.array(model.acc_bound, dtype=float)  # (18,) current |accel| bound
        self.bound_p = np.zeros(9)  # last output bounds (smoothing, bounds.make_estimate)
        self.bound_v = np.zeros(9)
        self.bound_t = -math.inf
        # counters (diagnostics)
        self.n_ticks = 0
        self.n_measurement_updates = 0
        self.last_update_t = -math.inf

    @property
    def t(self) -> float:
        """Filter time (s)."""
        return float(self._sc[0])

    @t.setter
    def t(self, value: float) -> None:
        self._sc[0] = value

    @property
    def nz(self) -> int:
        """Next free generator column of the zonotope ``ZG``."""
        return int(self._sc[1])

    @nz.setter
    def nz(self, value: int) -> None:
        self._sc[1] = value

    @property
    def t_flush(self) -> float:
        """The input enclosure covers up to this time (s); later input is pending."""
        return float(self._sc[2])

    @t_flush.setter
    def t_flush(self, value: float) -> None:
        self._sc[2] = value

    @property
    def bound_t(self) -> float:
        """Time of the last output bounds ``bound_p``, ``bound_v`` (s)."""
        return float(self._sc[3])

    @bound_t.setter
    def bound_t(self, value: float) -> None:
        self._sc[3] = value

    @property
    def oldest_valid(self) -> float:
        """<= ``channel_last_valid.min()`` (lets predict skip the coasting test)."""
        return float(self._sc[4])

    @oldest_valid.setter
    def oldest_valid(self, value: float) -> None:
        self._sc[4] = value

    def state_vector(self) -> np.ndarray:
        """The paper's s = [p, p', p'', p''', pi] (54,) (eq. 43)."""
        return np.concatenate([self.S[:N_DOF, 0], self.S[:N_DOF, 1], self.S[:N_DOF, 2], self.S[:N_DOF, 3], self.S[N_DOF:, 0]])

    def covariance_matrix(self) -> np.ndarray:
        """The full (54, 54) covariance in the order of :meth:`state_vector`."""
        full = np.zeros((N_DERIVATIVES * N_DOF + N_DIMENSIONS,) * 2)
        for d1 in range(N_DERIVATIVES):
            for d2 in range(N_DERIVATIVES):
                idx1 = d1 * N_DOF + np.arange(N_DOF)
                idx2 = d2 * N_DOF + np.arange(N_DOF)
                full[idx1, idx2] = self.P[:N_DOF, d1, d2]
        k = 4 * N_DOF + np.arange(N_DIMENSIONS)
        full[k, k] = self.P[N_DOF:, 0, 0]
        return full


def initialise(model: FusionModel, data: TrackData, p: np.ndarray, dimensions: np.ndarray, t: float,
               age: float = 0.0, R: np.ndarray | None = None) -> None:
    """Start (or restart) a track at joint values p (12,) and lengths (6,) at time t, at rest,
    with the prior covariance ``model.P0``; held frames are kept. ``age`` (s): how old the frame
    that gave p is at t (its motion since then enters the deterministic bound); ``R`` (18, 18)
    the noise covariance of that frame's IK (None: the per-channel sigma_z^2)."""
    data.S[:] = 0.0
    data.S[:N_DOF, 0] = p
    data.S[N_DOF:, 0] = dimensions
    data.P[:] = model.P0
    data.t = float(t)
    data.channel_last_valid[:] = t
    data.oldest_valid = float(t)
    data.initialised = True
    data.ZG[:] = 0.0
    data.Zc[:] = 0.0
    data.nz = _Z_BOX
    data.t_flush = float(t)
    data.bound_t = -math.inf
    data.Nf[:] = 0.0
    reset_error_bound(model, data, np.arange(N_CHANNELS), age, R)


def reset_error_bound(model: FusionModel, data: TrackData, idx: np.ndarray, age: float = 0.0,
                      R: np.ndarray | None = None) -> None:
    """Error bound of channels ``idx`` restarted from one frame's IK (track start, re-acquisition):
    noise covariance sigma_z^2 on the position, none on the rates (the rates are *not* random:
    the filter starts them at 0 and the truth is within the limits, |v| <= v_max, a deterministic
    prior in the zonotope's prior columns); position also off by the motion since the frame,
    <= v_max * age. Every other generator entry of these channels is cleared. Correlated noise
    ``data.Nf``: the restarted channels' errors are the frame's IK noise, covariance ``R[idx, idx]``
    (``R`` (18, 18); None: diagonal sigma_z^2), uncorrelated with the other channels' errors (those
    come from earlier frames; the caller keeps this frame from entering these channels again)."""
    idx = np.asarray(idx)
    data.Pn[idx] = 0.0
    data.Pn[idx, 0, 0] = model.sigma_z2[idx]
    rows = np.concatenate([idx, N_CHANNELS + idx])
    data.Nf[rows, :] = 0.0
    data.Nf[:, rows] = 0.0
    data.Nf[np.ix_(idx, idx)] = np.diag(model.sigma_z2[idx]) if R is None else np.asarray(R)[np.ix_(idx, idx)]
    data.ZG[idx] = 0.0
    data.Zc[idx] = 0.0
    vb = model.vel_bound[idx]
    data.ZG[idx, 0, 0] = vb * max(float(age), 0.0) + 0.5 * model.acc_bound[idx] * age * age
    data.ZG[idx, 1, 1] = vb


def predict(model: FusionModel, data: TrackData, t: float) -> None:
    """A-priori step to time t (eqs. 48-49): s <- F s, P <- F P F^T + G, per channel block.

    The same 4x4 Taylor F applies to every channel (a length channel has zero derivative
    entries, which F keeps zero), so the step is one (18, 4) x (4, 4) product for the state and,
    with vec(F P F^T) = (F kron F) vec(P), one (18, 16) x (16, 16) product for the covariance."""
    dt = float(t) - data.t
    if dt < 0.0:
        raise InputError(f"filter time must not go backwards: {t} < {data.t}")
    if dt == 0.0:
        return
    if abs(dt - model.params.dt) <= 1e-9:  # nominal tick (t = k * dt is not exact in floating point)
        FT, FFT, G = model.FT4, model.FFT, model.G_flat
    else:
        F = taylor_transition(dt)
        FT, FFT, G = F.T, np.kron(F, F).T, model._g_flat(dt)
    data.S[...] = data.S @ FT
    if data.t - data.oldest_valid > model.params.coast_after_s:  # cheap test first (scalar)
        coasting = (data.t - data.channel_last_valid) > model.params.coast_after_s
        if coasting.any():  # occluded channels: decay the derivative means (not the covariance)
            before = data.S[coasting, 1:].copy()
            data.S[coasting, 1:] *= math.exp(-dt / model.params.coast_time_constant_s)
            shift_estimate(data, coasting, 1, data.S[coasting, 1:] - before)
    Pf = data._P_flat
    Pf[...] = Pf @ FFT
    Pf += G
    if model.params.process_model == "limits":
        # error bound: the same transition, no process noise (the motion's deviation from the
        # constant-velocity model is the bounded input of the zonotope, flushed at updates)
        data._Pn_flat[...] = data._Pn_flat @ FFT
        _noise_predict(data, dt)
        data.Zc[:, 0] += dt * data.Zc[:, 1]  # F restricted to (position, velocity)
        data.ZG[:, 0, :data.nz] += dt * data.ZG[:, 1, :data.nz]
    data.t = float(t)


_TWO_PI = 2.0 * math.pi
_INV_TWO_PI = 1.0 / _TWO_PI


def update(model: FusionModel, data: TrackData, t: float | None = None) -> int:
    """A-posteriori step with every held, fresh-enough sensor frame (eqs. 52-58).

    Uses the stale-measurement row h(a) (module docstring), the saw-tooth R_k of section
    4.1.1, wrapped angle innovations, and eq. (58) with the gain of invalid channels zeroed.
    Returns the number of (sensor, channel) measurements that entered.
    """
    t = data.t if t is None else float(t)
    prm = model.params
    S, P = data.S, data.P
    h = data._h
    once = prm.reuse == "once"
    max_age = prm.max_measurement_age_s
    bounded = prm.process_model == "limits"
    used = 0
    for i in range(model.n_sensors):
        age = t - float(data.z_t[i])
        if not (0.0 <= age <= max_age):
            continue
        reuse = int(data.z_reuse[i])
        if once and reuse > 0:
            continue
        data.z_reuse[i] = reuse + 1
        valid = data.z_valid[i]
        nv = int(np.count_nonzero(valid))
        if nv == 0:
            continue
        h[1] = -age
        h[2] = 0.5 * age * age
        h[3] = -age * age * age / 6.0
        if bounded and used == 0:
            flush_input(model, data, t)
        y = data.z[i] - S @ h
        if np.abs(y).max() > math.pi:  # rare: wrap the angle innovations to (-pi, pi]
            y -= _TWO_PI * np.round(y * _INV_TWO_PI) * model.angular_f
        PH = P @ h  # (18, 4) = P H^T per channel
        s_inn = PH @ h
        s_inn += model.sigma_z2 * (1.0 + reuse)  # saw-tooth R_k (section 4.1.1)
        w = valid / s_inn  # eq. (53); invalid rows removed (eq. 58)
        k = PH * w[:, None]
        S += k * y[:, None]  # eq. (54)
        P -= k[:, :, None] * PH[:, None, :]  # eq. (55): P - K (H P)
        if bounded:
            _bound_update(model, data, k, h, model.sigma_z2 * (1.0 + reuse), age)
            _noise_update(data, k, h, data.z_R[i] * (1.0 + reuse))
        data.channel_last_valid[valid] = t
        used += nv
    if used:
        data.n_measurement_updates += 1
        data.last_update_t = t
        data.oldest_valid = float(data.channel_last_valid.min())
    data.n_ticks += 1
    return used


def shift_estimate(data: TrackData, rows: np.ndarray, col0: int, delta: np.ndarray) -> None:
    """The estimate of ``rows`` (channels), columns ``col0:``, was moved by the known ``delta``
    (saturation, coasting): the error s_true - s moves by -delta, an exact shift of the
    zonotope's centre (a Kalman-side non-linearity that keeps the bound exact)."""
    n = min(delta.shape[-1], _Z_ROWS - col0)
    if n > 0:
        data.Zc[rows, col0:col0 + n] -= delta[..., :n]


def _add_generators(data: TrackData, cols: np.ndarray) -> None:
    """Append generator columns (18, 4, n); when the ring is full, its older half is replaced by
    its interval hull merged into the box block (Girard-style order reduction: a superset)."""
    n = cols.shape[2]
    m = data.ZG.shape[2]
    if data.nz + n > m:
        half = max((m - _Z_BOX) // 2, n)
        old = data.ZG[:, :, _Z_PRIOR:_Z_BOX + half]
        box = np.abs(old).sum(axis=2)  # (18, 2) interval hull of box block + older half
        data.ZG[:, :, _Z_PRIOR:_Z_BOX] = 0.0
        for d in range(_Z_ROWS):
            data.ZG[:, d, _Z_PRIOR + d] = box[:, d]
        rest = data.ZG[:, :, _Z_BOX + half:data.nz].copy()
        data.ZG[:, :, _Z_BOX:] = 0.0
        data.ZG[:, :, _Z_BOX:_Z_BOX + rest.shape[2]] = rest
        data.nz = _Z_BOX + rest.shape[2]
    data.ZG[:, :, data.nz:data.nz + n] = cols
    data.nz += n


def input_bound(model: FusionModel, data: TrackData) -> np.ndarray:
    """(18,) bound on |acceleration| per channel for the input enclosure (m/s^2, rad/s^2).

    Angles: Table 1 (|p''| <= a_max, the human model's assumption). World-frame x, y (eq. 31):
    d/dt [R(theta) v_b] = R(theta) a_b + theta' R'(theta) v_b, so |a_w| <= |a_b| + |theta'| |v_b|,
    with |theta'| and |v_b| bounded by the estimate plus its current deterministic + k-sigma
    bound, capped by the limits' worst case (inductively sound: the bounds held so far)."""
    a = np.array(model.acc_bound, dtype=float)
    bp, bv = deterministic_bounds(model, data)
    k = model.params.bound_sigma
    sd_v = noise_std(data)[1]
    th_rate = min(abs(float(data.S[2, 1])) + bv[2] + k * sd_v[2], model.theta_rate_bound)
    speed = min(float(np.hypot(data.S[0, 1], data.S[1, 1])) + float(np.hypot(bv[0] + k * sd_v[0], bv[1] + k * sd_v[1])),
                float(model.vel_bound[0]))
    a[list(LINEAR_DOFS)] += th_rate * speed
    return a


def flush_input(model: FusionModel, data: TrackData, t: float) -> None:
    """Enclose the unmodelled input (the true acceleration, |u| <= a) since ``data.t_flush`` into
    two generators: over a span T the error of a constant-velocity prediction is
    (int (T - s) u ds, int u ds) = lambda a [T^2/2, T] + mu a [T^2/4, 0] with |lambda|, |mu| <= 1
    (write int (T - s) u = (T/2) int u + int (T/2 - s) u, the last term <= a T^2/4)."""
    T = float(t) - data.t_flush
    if T <= 0.0:
        return
    a = input_bound(model, data)
    cols = np.zeros((N_CHANNELS, _Z_ROWS, 2))
    cols[:, 0, 0] = a * T * T / 2.0
    cols[:, 1, 0] = a * T
    cols[:, 0, 1] = a * T * T / 4.0
    data.input_scale[:] = a  # in place: the compiled tick holds this array
    _add_generators(data, cols)
    data.t_flush = float(t)


def _bound_update(model: FusionModel, data: TrackData, k: np.ndarray, h: np.ndarray, r: np.ndarray, age: float) -> None:
    """The error-bound side of one scalar update per channel with gain k (18, 4) and row h (4,):
    e <- (I - k h^T) e - k (residual + noise). Noise: Joseph form Pn <- A Pn A^T + k r k^T (exact
    for the actual gain, whatever its optimality). Deterministic: the zonotope maps through A; the
    residual of the stale row, p(t - a) - (p(t) - a p'(t)) = int_{t-a}^t (s - t + a) u(s) ds, is
    at most input_scale * a^2 / 2 (one more generator, -k times it)."""
    nz = data.nz
    hG = h[0] * data.ZG[:, 0, :nz] + h[1] * data.ZG[:, 1, :nz]
    data.ZG[:, 0, :nz] -= k[:, 0:1] * hG
    data.ZG[:, 1, :nz] -= k[:, 1:2] * hG
    data.Zc -= k[:, :_Z_ROWS] * (data.Zc @ h[:_Z_ROWS])[:, None]
    Pn = data.Pn
    Ph = Pn @ h  # (18, 4)
    hPh = Ph @ h
    # A Pn A^T = Pn - k (Pn h)^T - (Pn h) k^T + (h^T Pn h) k k^T
    Pn -= k[:, :, None] * Ph[:, None, :] + Ph[:, :, None] * k[:, None, :]
    Pn += (hPh + r)[:, None, None] * (k[:, :, None] * k[:, None, :])
    if age > 0.0:
        col = -(k[:, :_Z_ROWS] * (data.input_scale * age * age / 2.0)[:, None])[:, :, None]
        _add_generators(data, col)


def _noise_predict(data: TrackData, dt: float) -> None:
    """Nf <- F Nf F^T with F = [[I, dt I], [0, I]] (constant velocity, no process noise: the
    motion's deviation is the zonotope's bounded input)."""
    n = N_CHANNELS
    N = data.Nf
    N[:n, :] += dt * N[n:, :]
    N[:, :n] += dt * N[:, n:]


def _noise_update(data: TrackData, k: np.ndarray, h: np.ndarray, R: np.ndarray) -> None:
    """The correlated noise error through one sensor's update: e <- A e - K n with, per channel c,
    A_c = I - k_c h^T on (position, velocity) and K = the gains' (position, velocity) rows
    (zero for invalid channels), n the frame's IK noise, covariance ``R`` (18, 18); exact for the
    gains used (Joseph form, Nf <- A Nf A^T + K R K^T), the frames' noises independent."""
    n = N_CHANNELS
    k0, k1 = k[:, 0], k[:, 1]
    A = data._A
    ar = np.arange(n)
    A[ar, ar] = 1.0 - k0 * h[0]
    A[ar, n + ar] = -k0 * h[1]
    A[n + ar, ar] = -k1 * h[0]
    A[n + ar, n + ar] = 1.0 - k1 * h[1]
    N = A @ data.Nf @ A.T
    N[:n, :n] += np.outer(k0, k0) * R
    N[:n, n:] += np.outer(k0, k1) * R
    N[n:, :n] += np.outer(k1, k0) * R
    N[n:, n:] += np.outer(k1, k1) * R
    data.Nf[...] = 0.5 * (N + N.T)


def noise_std(data: TrackData) -> tuple[np.ndarray, np.ndarray]:
    """(18,) standard deviations of the position and velocity noise errors per channel (the
    diagonal of the correlated ``Nf``)."""
    d = np.sqrt(np.maximum(np.diagonal(data.Nf), 0.0))
    return d[:N_CHANNELS], d[N_CHANNELS:]


def deterministic_bounds(model: FusionModel, data: TrackData, t: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(18,) bounds on |position error| and |velocity error| per channel from the motion alone
    (zonotope |c| + sum |G|, plus the pending input since the last flush: a T^2/2 and a T)."""
    nz = data.nz
    det = np.abs(data.Zc[:, :2]) + np.abs(data.ZG[:, :2, :nz]).sum(axis=2)
    T = max((data.t if t is None else float(t)) - data.t_flush, 0.0)
    a = data.input_scale
    return det[:, 0] + a * T * T / 2.0, det[:, 1] + a * T


def prior_share(model: FusionModel, data: TrackData) -> float:
    """Largest share (over the joint channels) of the track-start prior in the velocity bound:
    the convergence measure (``FusionParams.convergence_ratio``)."""
    bp, bv = deterministic_bounds(model, data)
    prior = np.abs(data.ZG[:N_DOF, 1, :_Z_PRIOR]).sum(axis=1)
    tot = bv[:N_DOF] + model.params.bound_sigma * noise_std(data)[1][:N_DOF]
    return float(np.max(prior / np.maximum(tot, 1e-12)))


def current_dimensions(data: TrackData) -> np.ndarray:
    """(6,) estimated segment lengths (m), ``DIMENSION_NAMES`` order."""
    return data.S[N_DOF:, 0].copy()


def make_dimensions(vector: np.ndarray) -> HumanDimensions:
    """HumanDimensions from a length vector (thin wrapper, one place to adapt the contract)."""
    return HumanDimensions.from_vector(np.asarray(vector, dtype=float))
