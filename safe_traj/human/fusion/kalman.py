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
sensor's latest frame is held and *re-used* until a newer one arrives. With
``reuse="sawtooth"`` (the paper's rule) the observation variance of a held frame is reset to
sigma_z^2 when the frame is fresh and grows by sigma_z^2 at every re-use, a saw tooth; with
``reuse="once"`` a frame is used once only (statistically cleaner, offered for comparison).
Re-using one noisy frame n times counts its noise n times, so the saw-tooth filter's covariance
is optimistic by up to ~H_n = 1 + 1/2 + ... + 1/n. The error bounds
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
    process_sigma_linear / process_sigma_angular: (sigma_p, sigma_v, sigma_a, sigma_j) of eq. (44)
        for x, y and for the angles; sigma_j (the jerk random walk, m/s^3/sqrt(s) or rad/...)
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
    bound_sigma: k of the k-sigma error bounds; covariance_inflation: factor on the covariance
        in the bounds (compensates the saw-tooth double counting).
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
    reuse: str = "sawtooth"
    max_measurement_age_s: float = 0.25
    gate_probability: float = 0.9999
    model_error_m: float = 0.02
    head_model_error_m: float = 0.08
    velocity_model_error_mps: float = 0.05
    bound_sigma: float = 3.0
    covariance_inflation: float = 1.5
    reacquire_after_s: float = 0.5
    mismatch_time_constant_s: float = 0.5
    point_acceleration_max_mps2: float = 50.0
    temporal_gate_max_gap_s: float = 0.1
    coast_after_s: float = 0.1
    occlusion_reset_s: float = 0.2
    coast_time_constant_s: float = 0.2
    saturate: bool = True
    validity: ValidityParams = field(default_factory=ValidityParams)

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
        from safe_traj.human.fusion.gating import ik_dependency  # local: gating imports this module

        dep = ik_dependency(self.human_model)
        object.__setattr__(self, "sigma_z2", _readonly(sz * sz))
        object.__setattr__(self, "angular", _readonly(angular))
        object.__setattr__(self, "P0", _readonly(p0))
        object.__setattr__(self, "F4", _readonly(taylor_transition(prm.dt)))
        object.__setattr__(self, "G4_linear", _readonly(process_noise_diag(prm.process_sigma_linear, prm.dt)))
        object.__setattr__(self, "G4_angular", _readonly(process_noise_diag(prm.process_sigma_angular, prm.dt)))
        object.__setattr__(self, "dependency", _readonly(dep))
        object.__setattr__(self, "FT4", _readonly(self.F4.T.copy()))
        object.__setattr__(self, "FFT", _readonly(np.kron(self.F4, self.F4).T.copy()))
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

    def _g_flat(self, dt: float) -> np.ndarray:
        """(18, 16) G of eq. (44) as flattened 4x4 diagonal blocks per channel."""
        g = self.process_noise(dt)
        out = np.zeros((N_CHANNELS, N_DERIVATIVES, N_DERIVATIVES))
        for d in range(N_DERIVATIVES):
            out[:, d, d] = g[:, d]
        return out.reshape(N_CHANNELS, N_DERIVATIVES * N_DERIVATIVES)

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

    Allocated once per track; the hot path (:func:`predict`, :func:`update`) works in place.
    Sensor slot i holds the latest accepted frame of sensor i converted to joint space:
    ``z[i]`` (18,) = [p (12), lengths (6)], ``z_valid[i]`` (18,) bool, ``z_t[i]`` capture time,
    ``z_reuse[i]`` how many ticks it has been used.
    """

    def __init__(self, model: FusionModel) -> None:
        n = model.n_sensors
        self.model = model
        self.S = np.zeros((N_CHANNELS, N_DERIVATIVES))
        self.P = np.zeros((N_CHANNELS, N_DERIVATIVES, N_DERIVATIVES))
        self.t = -math.inf
        self.initialised = False
        self.z = np.zeros((n, N_CHANNELS))
        self.z_valid = np.zeros((n, N_CHANNELS), dtype=bool)
        self.z_t = np.full(n, -math.inf)
        self.z_reuse = np.zeros(n, dtype=np.int64)
        self._P_flat = self.P.reshape(N_CHANNELS, N_DERIVATIVES * N_DERIVATIVES)  # a view
        self._h = np.ones(N_DERIVATIVES)
        self.channel_last_valid = np.full(N_CHANNELS, -math.inf)  # last time a valid measurement entered
        self.oldest_valid = -math.inf  # <= channel_last_valid.min() (lets predict skip the coasting test)
        # counters (diagnostics)
        self.n_ticks = 0
        self.n_measurement_updates = 0
        self.last_update_t = -math.inf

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


def initialise(model: FusionModel, data: TrackData, p: np.ndarray, dimensions: np.ndarray, t: float) -> None:
    """Start (or restart) a track at joint values p (12,) and lengths (6,) at time t, at rest,
    with the prior covariance ``model.P0``; held frames are kept."""
    data.S[:] = 0.0
    data.S[:N_DOF, 0] = p
    data.S[N_DOF:, 0] = dimensions
    data.P[:] = model.P0
    data.t = float(t)
    data.channel_last_valid[:] = t
    data.oldest_valid = float(t)
    data.initialised = True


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
            data.S[coasting, 1:] *= math.exp(-dt / model.params.coast_time_constant_s)
    Pf = data._P_flat
    Pf[...] = Pf @ FFT
    Pf += G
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
        data.channel_last_valid[valid] = t
        used += nv
    if used:
        data.n_measurement_updates += 1
        data.last_update_t = t
        data.oldest_valid = float(data.channel_last_valid.min())
    data.n_ticks += 1
    return used


def current_dimensions(data: TrackData) -> np.ndarray:
    """(6,) estimated segment lengths (m), ``DIMENSION_NAMES`` order."""
    return data.S[N_DOF:, 0].copy()


def make_dimensions(vector: np.ndarray) -> HumanDimensions:
    """HumanDimensions from a length vector (thin wrapper, one place to adapt the contract)."""
    return HumanDimensions.from_vector(np.asarray(vector, dtype=float))
