"""Multi-sensor, multi-human tracker: Ragaglia et al. Algorithm 3 per person, at the control rate.

Usage per control tick::

    tracker = HumanTracker(FusionModel(HumanModel(dims), HumanLimits.ragaglia2018(), n_sensors=2))
    for frame in frames_arrived_since_last_tick:   # SkeletonFrame, any sensor, any order of sensors
        tracker.push(frame)
    estimates = tracker.step(t)                     # list[HumanEstimate], one per tracked person

``push`` converts a frame into a joint-space measurement of one track: per-sensor timestamp
check, association, frozen-frame check (a frame bit-identical to the sensor's previous one is a
frozen tracker, ignored), validity from confidences (:mod:`.validity`), outlier gates against the
prediction (:mod:`.gating`: chi-square on the FK residual minus the learnt per-sensor model
mismatch, and on the displacement since the previous accepted measurement), closed-form IK with
untrusted points replaced by the prediction, and stores it in the track's slot for that sensor
(the slot is *held* and re-used at every tick, section 4.1.1). ``step`` runs, for each track, the
a-priori step, the update with all held frames (:mod:`.kalman`), the saturation fed back into
the filter (:mod:`.saturation`) and builds the output with error bounds (:mod:`.bounds`).

Backends (``HumanTracker(backend=...)``): ``"compiled"`` (default when ``safe_traj._core`` is built
and the process model is ``"limits"``) runs each track's tick -- predict, update, error bound,
saturation, output with its bounds -- in one call of :mod:`.fusion_compiled` and the frames'
outlier gates in C++ (``FusionTrackCore.gate``); ``"reference"`` runs the numpy modules, the
oracle the compiled code is tested against (tests/human/test_fusion_compiled.py). Both share one
state layout (:class:`~.kalman.TrackData`, in place).

Several people: one filter per tracked person. **Association is by nearest track**: a frame goes
to the track whose predicted skeleton (at the frame's capture time) is nearest in mean distance
over the frame's trusted points, if that distance is below ``association_radius_m``; otherwise a
new track is started (when room is left and all nine points are trusted). With
``max_tracks == 1`` every frame goes to the single track. This is adequate when people stay more
than ~one association radius apart; it is not a multi-hypothesis tracker (crossing people can
swap identities).

Behaviour on bad input: see :mod:`.measurement`. A frame whose timestamp is older than the
previous frame of the same sensor is ignored and counted (``diagnostics.out_of_order``); equal
timestamps are accepted (one sensor frame may contain several people). A sensor id outside
``range(n_sensors)`` raises :class:`~safe_traj.errors.InputError`; so does a ``step`` time older
than the previous one. Nothing else raises in the loop.

Recovery (extensions of the paper, so that the gate cannot lock the filter out):

- a point that has been gated for longer than ``FusionParams.reacquire_after_s`` while confident
  has its mismatch re-learnt from the frame's IK-fit residual, and the channels reading it restart
  from the frame's IK (``diagnostics.reinitialisations``); the same for channels confidently
  measured but rejected for that long;
- a point reappearing after an occlusion longer than ``FusionParams.occlusion_reset_s`` has its
  mismatch re-learnt, and the channels no sensor measured meanwhile restart from the frame;
- channels without measurements coast with decaying derivatives (``FusionParams.coast_after_s``).

Every associated frame (frozen, stale and out-of-order ones excepted) is also recorded, BEFORE
gating, as a :class:`FrameObservation` (its points, which are trusted, the IK joint values with
their first-order noise, and the joint residual against the estimate nearest its capture time
minus that estimate's lag-bias bound): :meth:`HumanTracker.take_observations` hands them on, the
measurement-side evidence of the out-of-bounds monitor (data flows one way: this module knows no
consumer). When a point of the frame was gated, the IK of the trusted points is computed once more
for it (its failures count in ``diagnostics.ik_failures``).

A track with no accepted measurement for ``track_timeout_s`` is dropped. Known limitation: the
joint-level observation (eqs. 45-46) needs complete point sets for the IK, so while e.g. one
shoulder is occluded the heading, the torso and, through them, the arms are not measured by that
sensor even though most of their points are visible.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.human.fusion import fusion_compiled
from safe_traj.human.fusion.bounds import ModelCache, make_estimate, squared_jacobian
from safe_traj.human.fusion.gating import (
    IK_ERRORS,
    gate_points,
    gate_threshold,
    ik_noise_covariance,
    isotropic_gate_variance,
    point_mahalanobis,
    run_ik,
    temporal_mahalanobis,
    taylor_row,
)
from safe_traj.human.fusion.kalman import (
    N_CHANNELS,
    N_DOF,
    FusionModel,
    TrackData,
    deterministic_bounds,
    initialise,
    noise_std,
    predict,
    prior_share,
    reset_error_bound,
    shift_estimate,
    update,
)
from safe_traj.human.fusion.measurement import SkeletonFrame
from safe_traj.human.fusion.saturation import SaturationBounds, saturate, saturate_positions
from safe_traj.human.fusion.validity import channel_score_ok, channel_validity, restrict_to_trusted, trusted_points
from safe_traj.human.fusion.kalman import make_dimensions
from safe_traj.human.model import N_POINTS, HumanModel
from safe_traj.human.state import HumanEstimate


@dataclass
class TrackerDiagnostics:
    """Counters over the tracker's life (all frames, all tracks)."""

    frames_received: int = 0
    frames_used: int = 0  # frames stored as a measurement (some channels may still be invalid)
    out_of_order: int = 0  # timestamp older than the sensor's previous frame: ignored
    frozen_frames: int = 0  # bit-identical to the sensor's previous frame: ignored
    stale_frames: int = 0  # older than max_measurement_age_s at arrival: ignored
    gated_points: int = 0  # confident points rejected by the outlier gate
    glitch_frames: int = 0  # frames with at least one gated point
    ik_failures: int = 0  # IK raised or returned non-finite values
    nonfinite_points: int = 0  # NaN/inf coordinates in received frames
    reinitialisations: int = 0  # channels re-initialised after a long lock-out
    tracks_created: int = 0
    tracks_dropped: int = 0
    unassociated_frames: int = 0
    saturated_values: int = 0  # state entries changed by the saturation step
    per_sensor_gated: dict[int, int] = field(default_factory=dict)


class FrameObservation(NamedTuple):
    """One sensor frame as the tracker associated it, BEFORE gating and saturation: the person
    (``human_id``, the track's), the sensor, the capture time ``t`` (s), the measured points
    ``points`` ((9, 3), m, the sensor's frame as received) and which of them the validity test
    trusts (``trusted``, (9,) bool). It is the measurement side of the out-of-bounds evidence
    (:mod:`safe_traj.human.occupancy.monitor`, check 5): a trusted point farther from the
    estimate than the stated noise + the estimate's error bound + the motion possible in between
    proves an assumption violated. Read-only arrays."""

    human_id: int
    sensor_id: int
    t: float
    points: np.ndarray
    trusted: np.ndarray
    #: (12,) per joint channel ``|z_c - q̂_c(t_e)| - b_c(t_e) - v̄_c |t - t_e|`` (NaN where the
    #: frame does not measure the channel from trusted points): ``z`` the closed-form IK of the
    #: frame's trusted points, ``q̂(t_e)``, ``b(t_e)`` the state and the deterministic (lag-bias)
    #: bound of the estimate nearest in time, ``v̄`` the fusion's Table-1 joint speed (rad/s, m/s)
    joint_residual: np.ndarray | None = None
    #: (12,) ``sqrt(R_cc) + sqrt(c) sd_c``: the IK noise std of the frame plus the estimate's
    #: noise-part std (``c`` the covariance inflation); residual > k times it proves an
    #: assumption violated (:mod:`safe_traj.human.occupancy.monitor`, check 5)
    joint_noise_sd: np.ndarray | None = None
    #: (12,) the frame's IK joint values ``z`` and their first-order noise std ``sqrt(R_cc)`` (NaN
    #: where not measured from trusted points): two frames of one sensor bound the true joint
    #: rate from below (check 5c of the monitor), with no filter bound involved
    joint_z: np.ndarray | None = None
    joint_meas_sd: np.ndarray | None = None


#: steps of estimate history kept per track to pair a frame with the estimate nearest its capture
#: time (0.4 s at the 4 ms control rate; older frames use the oldest, with the speed term)
HISTORY_STEPS = 100

#: frames kept for :meth:`HumanTracker.take_observations` when nobody drains them (a bounded buffer)
MAX_OBSERVATIONS = 256


def _nearest(hist: deque, tc: float) -> tuple:
    """``min(hist, key=lambda h: abs(h[0] - tc))`` for entries in non-decreasing time order (the
    tracker appends one per step, and step times never go backwards): |t - tc| is then
    non-increasing up to the nearest entry and non-decreasing after it, so a walk back from the
    newest entry stops at the first larger distance; ``<=`` keeps the earliest of equal ones, as
    ``min`` does."""
    best = None
    bd = math.inf
    for h in reversed(hist):
        d = abs(h[0] - tc)
        if d <= bd:
            best, bd = h, d
        else:
            break
    return best


class Track:
    """One tracked person: filter data, model cache, per-sensor bookkeeping."""

    def __init__(self, model: FusionModel, human_id: int, bounds: SaturationBounds | None = None) -> None:
        """``bounds``: with the saturation bounds given, the track gets the compiled tick
        (:mod:`.fusion_compiled`) bound to its arrays (``core``; None on the reference backend)."""
        self.human_id = human_id
        self.data = TrackData(model)
        self.models = ModelCache(model.human_model)
        self.last_raw: list[tuple[np.ndarray, np.ndarray] | None] = [None] * model.n_sensors
        self.last_accept = np.full(N_CHANNELS, -math.inf)  # per channel, capture time
        self.estimate: HumanEstimate | None = None
        self.points_ref: np.ndarray | None = None  # (9, 3) for association
        self.J2: np.ndarray | None = None  # (9, 12) squared Jacobian at the latest gate
        # per-sensor static model mismatch of each point (measured - FK), see gating docs
        self.bias = np.zeros((model.n_sensors, N_POINTS, 3))
        self.bias_ready = [False] * model.n_sensors
        self.last_frame_t = [-math.inf] * model.n_sensors
        self.point_last_ok = np.full((model.n_sensors, N_POINTS), -math.inf)  # capture time
        self.point_last_trusted = np.full((model.n_sensors, N_POINTS), -math.inf)
        self.prev_points = np.zeros((model.n_sensors, N_POINTS, 3))  # last accepted measurement per point
        #: recent (t, joint state (12,), deterministic bound (12,), noise std (12,)) per step (FrameObservation)
        self.hist: deque[tuple[float, np.ndarray, np.ndarray, np.ndarray]] = deque(maxlen=HISTORY_STEPS)
        self.core = None if bounds is None else fusion_compiled.track_core(model, bounds, self.data, self.bias)
        self.core_out = None if self.core is None else self.core.out_buffer()
        self.core_gate = None if self.core is None else self.core.gate_buffer()
        self.mask = 0  # :meth:`ready_mask`, kept up to date by HumanTracker._init_bias

    def ready_mask(self) -> int:
        """Bit i set: sensor i's mismatch is learnt (the sensors :meth:`mismatch` takes)."""
        m = 0
        for i, r in enumerate(self.bias_ready):
            if r:
                m |= 1 << i
        return m

    def mismatch(self) -> np.ndarray:
        """(9,) largest learnt model mismatch |measured - FK| per point over the sensors (m)."""
        ready = [i for i, r in enumerate(self.bias_ready) if r]
        if not ready:
            return np.zeros(N_POINTS)
        return np.linalg.norm(self.bias[ready], axis=2).max(axis=0)


class HumanTracker:
    """Kalman fusion of several depth sensors for up to ``max_tracks`` people (module docstring)."""

    def __init__(
        self,
        model: FusionModel,
        max_tracks: int = 1,
        association_radius_m: float = 0.8,
        track_timeout_s: float = 2.0,
        backend: str | None = None,
    ) -> None:
        """``backend``: ``"compiled"`` (the tick of :mod:`.fusion_compiled`), ``"reference"`` (the
        numpy modules) or None (compiled when built and the process model is ``"limits"``)."""
        if not isinstance(max_tracks, int) or max_tracks < 1:
            raise ConfigurationError(f"max_tracks must be a positive int, got {max_tracks!r}")
        if not (association_radius_m > 0 and math.isfinite(association_radius_m)):
            raise ConfigurationError(f"association_radius_m must be positive, got {association_radius_m!r}")
        if not (track_timeout_s > 0):
            raise ConfigurationError(f"track_timeout_s must be positive, got {track_timeout_s!r}")
        self.model = model
        self.backend = fusion_compiled.resolve_backend(backend, model)
        self.max_tracks = max_tracks
        self.association_radius_m = float(association_radius_m)
        self.track_timeout_s = float(track_timeout_s)
        self.bounds = SaturationBounds.from_limits(model.limits, model.default_dimensions)
        self.tracks: list[Track] = []
        self.diagnostics = TrackerDiagnostics()
        self._last_stamp = np.full(model.n_sensors, -math.inf)
        self._next_id = 0
        self._t = -math.inf
        self._iso_base = model.params.point_noise_m**2 + model.model_error**2  # (9,)
        self._obs: deque[FrameObservation] = deque(maxlen=MAX_OBSERVATIONS)
        lim = model.limits.arrays()
        vj = np.maximum(np.abs(lim["vel_min"]), np.abs(lim["vel_max"]))
        vj[:2] = math.hypot(vj[0], vj[1])  # world-frame walking rates: a rotation of the body-frame ones
        self._joint_speed = vj  # (12,) Table-1 speed per joint channel

    def take_observations(self) -> list[FrameObservation]:
        """The frames associated to a track since the last call (oldest first; at most
        :data:`MAX_OBSERVATIONS`), as :class:`FrameObservation`: the measurement-side evidence for
        the out-of-bounds monitor. Frozen, out-of-order and stale frames are not included."""
        out = list(self._obs)
        self._obs.clear()
        return out

    # ------------------------------------------------------------------ frames
    def push(self, frame: SkeletonFrame) -> None:
        """Feed one sensor frame (any time between ticks). See the module docstring."""
        if not isinstance(frame, SkeletonFrame):
            raise InputError(f"push() expects a SkeletonFrame, got {type(frame).__name__}")
        sid = frame.sensor_id
        if sid >= self.model.n_sensors:
            raise InputError(f"sensor_id {sid} out of range: the FusionModel has {self.model.n_sensors} sensors")
        dg = self.diagnostics
        dg.frames_received += 1
        dg.nonfinite_points += frame.n_nonfinite
        if frame.timestamp < self._last_stamp[sid]:
            dg.out_of_order += 1
            return
        self._last_stamp[sid] = frame.timestamp
        if math.isfinite(self._t) and self._t - frame.timestamp > self.model.params.max_measurement_age_s:
            dg.stale_frames += 1
            return
        vp = self.model.params.validity
        trusted = trusted_points(frame.confidences, vp)
        track = self._associate(frame, trusted)
        if track is None:
            return
        self._ingest(track, frame, trusted)

    def _associate(self, frame: SkeletonFrame, trusted: np.ndarray) -> Track | None:
        dg = self.diagnostics
        if self.max_tracks == 1 and self.tracks:
            return self.tracks[0]
        best, best_d = None, math.inf
        if trusted.any():
            for tr in self.tracks:
                if tr.points_ref is None:
                    continue
                d = float(np.linalg.norm(frame.points[trusted] - tr.points_ref[trusted], axis=1).mean())
                if d < best_d:
                    best, best_d = tr, d
        if best is not None and best_d <= self.association_radius_m:
            return best
        if len(self.tracks) < self.max_tracks and trusted.all():
            tr = self._new_track(self._next_id)
            self._next_id += 1
            self.tracks.append(tr)
            dg.tracks_created += 1
            return tr
        dg.unassociated_frames += 1
        return None

    def _new_track(self, human_id: int) -> Track:
        return Track(self.model, human_id, self.bounds if self.backend == "compiled" else None)

    def _ingest(self, track: Track, frame: SkeletonFrame, trusted: np.ndarray) -> None:
        model, dg, data = self.model, self.diagnostics, track.data
        prm = model.params
        sid, tc = frame.sensor_id, frame.timestamp
        last = track.last_raw[sid]
        # np.array_equal on two finite arrays of the frame's fixed shapes (SkeletonFrame zeroes non-finite points)
        if last is not None and bool((last[0] == frame.points).all()) and bool((last[1] == frame.confidences).all()):
            dg.frozen_frames += 1
            return
        track.last_raw[sid] = (frame.points, frame.confidences)
        if not track.bias_ready[sid] and trusted.all():
            self._init_bias(track, frame)
        dt_frame = tc - track.last_frame_t[sid]
        track.last_frame_t[sid] = tc
        if not data.initialised:
            if not trusted.all():
                return
            try:
                q, lengths = run_ik(model.human_model, frame.points)
            except IK_ERRORS:  # degenerate or out-of-range skeleton: counted, the frame is skipped
                dg.ik_failures += 1
                return
            if not (np.all(np.isfinite(q)) and np.all(np.isfinite(lengths))):
                dg.ik_failures += 1
                return
            R = self._ik_noise(frame.points)
            if R is None:
                return
            t0 = tc if not math.isfinite(self._t) else max(self._t, tc)
            initialise(model, data, q, lengths, t0, age=t0 - tc, R=R)
            self._saturate(data)
            track.points_ref = np.array(frame.points)
            track.last_accept[:] = tc
            track.point_last_ok[:] = tc
            track.point_last_trusted[sid] = tc
            track.prev_points[sid] = frame.points
            self._store(data, sid, np.concatenate([data.S[:N_DOF, 0], data.S[N_DOF:, 0]]), np.ones(N_CHANNELS, bool), tc, R)
            if prm.process_model == "limits":  # the state IS this frame: its noise must enter once
                data.z_reuse[sid] = 1
            dg.frames_used += 1
            return
        mc = track.models
        hm = mc.model if track.core is not None and not track.core.lengths_moved(mc.vector, mc.tol) else mc.get(data.S[N_DOF:, 0])
        bias = track.bias[sid]
        gap = tc - track.point_last_ok[sid]
        gap = np.where((gap > 0.0) & (gap <= prm.temporal_gate_max_gap_s), gap, np.nan)
        gated_c = self._gate_compiled(track, frame, gap) if track.core is not None else None
        if gated_c is not None:
            pred, inside = gated_c
        else:
            # prediction at the capture time (the same Taylor row as the filter)
            row = taylor_row(tc - data.t)
            p_c = data.S[:N_DOF] @ row
            var_c = np.einsum("cij,i,j->c", data.P[:N_DOF], row, row)
            p_sat = p_c.copy()
            saturate_positions(self.bounds, p_sat)  # FK of an admissible configuration
            pred = np.asarray(hm.points(p_sat))
            J = np.asarray(hm.point_jacobians(p_sat))
            track.J2 = squared_jacobian(J)
        # points reappearing after an occlusion: re-learn their mismatch, restart the channels that
        # nothing measured meanwhile (their coasted prediction is stale), then gate as usual
        reappear = trusted & (tc - track.point_last_trusted[sid] > prm.occlusion_reset_s)
        track.point_last_trusted[sid, trusted] = tc
        restarted = np.zeros(N_CHANNELS, dtype=bool)  # channels restarted from this frame
        if reappear.any() and track.bias_ready[sid]:
            if self._reacquire(track, frame, trusted, reappear, pred, bias, restarted) and gated_c is None:
                p_c = data.S[:N_DOF] @ row
                var_c = np.einsum("cij,i,j->c", data.P[:N_DOF], row, row)
                p_sat = p_c.copy()
                saturate_positions(self.bounds, p_sat)
                pred = np.asarray(hm.points(p_sat))
                J = np.asarray(hm.point_jacobians(p_sat))
                track.J2 = squared_jacobian(J)
            if gated_c is not None:  # the bias (always) and the state (on a restart) may have moved
                gated_c = self._gate_compiled(track, frame, gap)
                if gated_c is None:  # pragma: no cover - the reference below raises
                    raise InputError("outlier gate: singular covariance")
                pred, inside = gated_c
        if gated_c is None:
            iso = self._iso_base + float(data.P[N_DOF:, 0, 0].sum())  # (9,)
            d2 = point_mahalanobis(frame.points - bias, pred, J, var_c, iso)
            inside = gate_points(d2, prm.gate_probability)
            if np.isfinite(gap).any():
                v_c = data.S[:N_DOF] @ np.array([0.0, 1.0, row[1], row[2]])  # predicted joint velocity at t_c
                d2t = temporal_mahalanobis(
                    frame.points, track.prev_points[sid], gap, J @ v_c, J, data.P[:N_DOF, 1, 1],
                    prm.point_noise_m**2, prm.point_acceleration_max_mps2,
                )
                inside &= gate_points(d2t, prm.gate_probability)
        gated = trusted & ~inside
        n_gated = int(gated.sum())
        if n_gated:
            dg.gated_points += n_gated
            dg.glitch_frames += 1
            dg.per_sensor_gated[sid] = dg.per_sensor_gated.get(sid, 0) + n_gated
        ok_pts = trusted & inside
        if track.bias_ready[sid] and ok_pts.any():  # slow EMA of the static mismatch
            alpha = min(1.0, max(dt_frame, 0.0) / prm.mismatch_time_constant_s)
            bias[ok_pts] += alpha * (frame.points[ok_pts] - pred[ok_pts] - bias[ok_pts])
        # untrusted points replaced by the prediction so the IK stays finite; their channels are invalid anyway
        pts = np.where(ok_pts[:, None], frame.points, pred + bias)
        score_ok, dep_eff = channel_score_ok(frame.confidences, model.dependency, model.params.validity)
        valid = restrict_to_trusted(score_ok, dep_eff, ok_pts)  # channel_validity(..., ok_pts)
        valid &= ~restarted  # their state is this frame already (its noise enters once)
        z = np.zeros(N_CHANNELS)
        R = None
        if valid.any():
            try:
                q, lengths = run_ik(hm, pts)
                z[:N_DOF] = q
                z[N_DOF:] = lengths
            except IK_ERRORS:
                dg.ik_failures += 1
                valid[:] = False
            finite = np.isfinite(z)
            if not finite.all():
                dg.ik_failures += 1
                valid &= finite
                z[~finite] = 0.0
            if valid.any():
                R = self._ik_noise(pts)
                if R is None:  # IK not differentiable here: the frame is not used
                    valid[:] = False
        self._store(data, sid, z, valid, tc, R)
        dg.frames_used += 1
        self._observe(track, frame, trusted, pred, bias, z if n_gated == 0 else None, valid if n_gated == 0 else None, R)
        track.last_accept[valid] = np.maximum(track.last_accept[valid], tc)
        # lock-out recovery: points gated (and channels rejected) for too long although confident
        track.point_last_ok[sid, ok_pts] = tc
        track.prev_points[sid, ok_pts] = frame.points[ok_pts]
        locked_pts = gated & (tc - track.point_last_ok[sid] > prm.reacquire_after_s)
        confident = restrict_to_trusted(score_ok, dep_eff, trusted)  # channel_validity(..., trusted)
        locked = confident & ~valid & (tc - track.last_accept > prm.reacquire_after_s)
        if locked_pts.any():
            locked |= confident & model.dependency[:, locked_pts].any(axis=1)
        if locked.any():
            raw = np.where(trusted[:, None], frame.points, pred + bias)
            try:
                q_raw, l_raw = run_ik(hm, raw)
                fk_raw = np.asarray(HumanModel(make_dimensions(l_raw)).points(q_raw)) if locked_pts.any() else None
            except IK_ERRORS:
                return
            z_raw = np.concatenate([q_raw, l_raw])
            locked &= np.isfinite(z_raw)
            if locked_pts.any() and fk_raw is not None:
                # re-learn the static mismatch of these points from this frame's IK-fit residual
                bias[locked_pts] = (frame.points - fk_raw)[locked_pts]
                track.point_last_ok[sid, locked_pts] = tc
                track.prev_points[sid, locked_pts] = frame.points[locked_pts]
            R_raw = self._ik_noise(raw) if locked.any() else None
            if locked.any() and R_raw is not None:
                idx = np.flatnonzero(locked)
                data.S[idx] = 0.0
                data.S[idx, 0] = z_raw[idx]
                data.P[idx] = model.P0[idx]
                reset_error_bound(model, data, idx, max(data.t - tc, 0.0), R_raw)
                track.last_accept[idx] = tc
                dg.reinitialisations += int(idx.size)
                # the state of these channels IS this frame: it must not enter them again
                data.z_valid[sid, idx] = False

    def _gate_compiled(self, track: Track, frame: SkeletonFrame, gap: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """The prediction at the frame's capture time and both outlier gates on the compiled
        kernel (``FusionTrackCore.gate``: the same operations as the reference lines of
        :meth:`_ingest`): ``(pred (9, 3), inside (9,) bool)``, ``track.J2`` set; None when a gate's
        covariance is singular (the reference then runs and raises as before)."""
        data, prm, sid = track.data, self.model.params, frame.sensor_id
        iso = self._iso_base + float(data.P[N_DOF:, 0, 0].sum())  # (9,)
        st = track.core.gate(frame.timestamp - data.t, track.models.d, frame.points, sid, iso, track.prev_points[sid],
                             gap, prm.point_noise_m**2, prm.point_acceleration_max_mps2,
                             gate_threshold(prm.gate_probability))
        if st:
            return None
        g = track.core_gate
        track.J2 = g[27:135].reshape(N_POINTS, N_DOF).copy()
        return g[:27].reshape(N_POINTS, 3).copy(), g[135:] > 0.5

    def _observe(self, track: Track, frame: SkeletonFrame, trusted: np.ndarray, pred: np.ndarray, bias: np.ndarray,
                 z: np.ndarray | None, valid: np.ndarray | None, R: np.ndarray | None) -> None:
        """Record the frame as a :class:`FrameObservation` with its joint-space evidence against the
        estimate nearest its capture time (no gating: the evidence is what the gate may reject).
        ``z``/``valid``/``R``: the frame's IK as stored when no point was gated (re-used), else None
        (the IK of the trusted points is computed here, untrusted ones from the prediction)."""
        model, tc = self.model, frame.timestamp
        res, sd, zj, sdm = np.full((4, N_DOF), np.nan)  # four rows, made read-only below
        if track.hist:
            te, q_e, bp_e, sd_e = _nearest(track.hist, tc)
            if z is None or R is None or valid is None:
                raw = np.where(trusted[:, None], frame.points, pred + bias)
                try:
                    q_raw, _ = run_ik(track.models.model, raw)
                except IK_ERRORS:
                    q_raw = None
                R = self._ik_noise(raw) if q_raw is not None and np.all(np.isfinite(q_raw)) else None
                valid = channel_validity(frame.confidences, model.dependency, model.params.validity, trusted)
                z = np.concatenate([q_raw, np.zeros(N_CHANNELS - N_DOF)]) if R is not None else None
            if z is not None and R is not None:
                d = z[:N_DOF] - q_e
                d[2] = (d[2] + math.pi) % (2.0 * math.pi) - math.pi  # the heading is an angle
                ok = valid[:N_DOF] & np.isfinite(d)
                r = np.abs(d) - bp_e - self._joint_speed * abs(tc - te)
                res[ok] = r[ok]
                sr = np.sqrt(np.maximum(np.diagonal(R)[:N_DOF], 0.0))
                sd[ok] = (sr + sd_e)[ok]
                zj[ok] = z[:N_DOF][ok]
                sdm[ok] = sr[ok]
        pts_ro = frame.points  # already a read-only float64 copy (SkeletonFrame)
        tr_ro = np.array(trusted, dtype=bool)
        for a in (tr_ro, res, sd, zj, sdm):
            a.setflags(write=False)
        self._obs.append(FrameObservation(track.human_id, frame.sensor_id, float(tc), pts_ro, tr_ro, res, sd, zj, sdm))

    def _reacquire(
        self, track: Track, frame: SkeletonFrame, trusted: np.ndarray, reappear: np.ndarray, pred: np.ndarray, bias: np.ndarray,
        restarted: np.ndarray,
    ) -> bool:
        """Re-acquisition after an occlusion (see :meth:`_ingest`). Returns True if channels were
        reset (marked in ``restarted``, (18,) bool)."""
        model, data, tc = self.model, track.data, frame.timestamp
        raw = np.where(trusted[:, None], frame.points, pred + bias)
        try:
            q_raw, l_raw = run_ik(track.models.model, raw)
            fk_raw = np.asarray(HumanModel(make_dimensions(l_raw)).points(q_raw))
        except IK_ERRORS:
            return False
        z_raw = np.concatenate([q_raw, l_raw])
        if not (np.all(np.isfinite(z_raw)) and np.all(np.isfinite(fk_raw))):
            return False
        bias[reappear] = (frame.points - fk_raw)[reappear]
        confident = channel_validity(frame.confidences, model.dependency, model.params.validity, trusted)
        chans = confident & model.dependency[:, reappear].any(axis=1)
        chans &= (tc - data.channel_last_valid) > model.params.occlusion_reset_s
        if not chans.any():
            return False
        R_raw = self._ik_noise(raw)
        if R_raw is None:
            return False
        idx = np.flatnonzero(chans)
        restarted[idx] = True
        data.S[idx] = 0.0
        data.S[idx, 0] = z_raw[idx]
        data.P[idx] = model.P0[idx]
        reset_error_bound(model, data, idx, max(data.t - tc, 0.0), R_raw)
        data.channel_last_valid[idx] = tc
        track.last_accept[idx] = tc
        self.diagnostics.reinitialisations += int(idx.size)
        return True

    @staticmethod
    def _init_bias(track: Track, frame: SkeletonFrame) -> None:
        """Static mismatch of this sensor's skeleton vs the model: the IK-fit residual
        points - FK(IK(points)) of its first complete frame (gating module docstring)."""
        try:
            q, lengths = run_ik(track.models.model, frame.points)
            fk = np.asarray(HumanModel(make_dimensions(lengths)).points(q))
        except IK_ERRORS:
            return
        r = frame.points - fk
        if np.all(np.isfinite(r)):
            track.bias[frame.sensor_id] = r
            track.bias_ready[frame.sensor_id] = True
            track.mask = track.ready_mask()

    def _ik_noise(self, points: np.ndarray) -> np.ndarray | None:
        """(18, 18) noise covariance of the IK of ``points`` (:func:`~.gating.ik_noise_covariance`
        with the sensors' point noise), or None where the IK cannot be differentiated (counted
        as an IK failure)."""
        try:
            return ik_noise_covariance(points, self.model.params.point_noise_m)
        except IK_ERRORS:
            self.diagnostics.ik_failures += 1
            return None

    @staticmethod
    def _store(data: TrackData, sid: int, z: np.ndarray, valid: np.ndarray, tc: float, R: np.ndarray | None = None) -> None:
        data.z[sid] = z
        data.z_valid[sid] = valid
        data.z_t[sid] = tc
        data.z_reuse[sid] = 0
        if R is not None:
            data.z_R[sid] = R

    # ------------------------------------------------------------------ ticks
    def step(self, t: float) -> list[HumanEstimate]:
        """One control tick at time t (s): Algorithm 3 for every track; returns their estimates."""
        t = float(t)
        if not math.isfinite(t):
            raise InputError(f"step() time must be finite, got {t}")
        if t < self._t:
            raise InputError(f"step() time went backwards: {t} < {self._t}")
        self._t = t
        out: list[HumanEstimate] = []
        keep: list[Track] = []
        prm = self.model.params
        for tr in self.tracks:
            data = tr.data
            if not data.initialised:
                keep.append(tr)
                continue
            if t - float(tr.last_accept.max()) > self.track_timeout_s:
                self.diagnostics.tracks_dropped += 1
                continue
            if tr.core is not None:
                est = self._step_compiled(tr, t)
                tr.estimate = est
                tr.points_ref = est.points
                out.append(est)
                keep.append(tr)
                continue
            if t > data.t:
                predict(self.model, data, t)
            update(self.model, data, max(t, data.t))
            if prm.saturate:
                self.diagnostics.saturated_values += self._saturate(data)
            hm = tr.models.get(data.S[N_DOF:, 0])
            est = make_estimate(self.model, data, hm, t, tr.human_id, tr.J2, tr.mismatch())
            tr.estimate = est
            bp, _ = deterministic_bounds(self.model, data)
            sdp, _ = noise_std(data)
            tr.hist.append((t, data.S[:N_DOF, 0].copy(), bp[:N_DOF].copy(),
                            math.sqrt(prm.covariance_inflation) * sdp[:N_DOF]))
            tr.points_ref = est.points
            out.append(est)
            keep.append(tr)
        self.tracks = keep
        return out

    def _step_compiled(self, tr: Track, t: float) -> HumanEstimate:
        """The body of :meth:`step` for one track on the compiled tick: the same predict, update,
        saturation, output and history entry as the reference body (:mod:`.fusion_compiled`), in
        one call while the estimated lengths keep the track's human model (``ModelCache``)."""
        data, mc = tr.data, tr.models
        used, nsat, tu, status = tr.core.tick(t, self.model.params.saturate, mc.vector, mc.tol, mc.d, tr.mask)
        if used:  # kalman.update's counters
            data.n_measurement_updates += 1
            data.last_update_t = tu
        data.n_ticks += 1
        self.diagnostics.saturated_values += nsat
        if status == 3:  # the lengths moved: a new human model first (ModelCache.get)
            hm = mc.get(data.S[N_DOF:, 0])
            status = tr.core.output(t, mc.d, tr.mask)
        else:
            hm = mc.model
        return self._estimate_from_buffer(tr, t, hm, status)

    def _output_compiled(self, tr: Track, t: float) -> HumanEstimate:
        """The output part of :meth:`_step_compiled` alone (the estimate and the history entry)."""
        mc = tr.models
        hm = mc.get(tr.data.S[N_DOF:, 0]) if tr.core.lengths_moved(mc.vector, mc.tol) else mc.model  # ModelCache.get's test
        return self._estimate_from_buffer(tr, t, hm, tr.core.output(t, mc.d, tr.mask))

    @staticmethod
    def _estimate_from_buffer(tr: Track, t: float, hm: HumanModel, status: int) -> HumanEstimate:
        buf = tr.core_out.copy()
        buf.setflags(write=False)
        p, v, a, pos, vel, acc, dy, dv, hbp, hsd, p_cov = fusion_compiled.views(buf)
        if status == 0:
            est = HumanEstimate._from_checked(t, tr.human_id, p, v, a, hm.dimensions, pos, vel, acc, dy, dv, p_cov)
        else:  # a non-finite value: the validating constructor raises the reference's InputError
            est = HumanEstimate(t, tr.human_id, p, v, a, hm.dimensions, pos, vel, acc, dy, dv, p_cov)
        tr.hist.append((t, p, hbp, hsd))
        return est

    def _saturate(self, data: TrackData) -> int:
        """Eqs. (59)-(65) on the state; the known shift enters the error bound's zonotope centre
        (``kalman.shift_estimate``); a heading wrap by 2 pi is a change of representation, not of
        the estimate, and is left out."""
        before = data.S[:, :3].copy()
        n = saturate(self.bounds, data.S, self.model.params.dt)
        if n:
            delta = data.S[:, :3] - before
            delta[2, 0] = 0.0 if abs(delta[2, 0]) > math.pi else delta[2, 0]
            shift_estimate(data, np.arange(N_CHANNELS), 0, delta)
        return n

    def converged(self) -> bool:
        """Every track's error bound is dominated by the steady sensing, not by its start: the
        track-start prior is at most ``FusionParams.convergence_ratio`` of every joint's velocity
        bound (``kalman.prior_share``). False while no track exists."""
        live = [tr for tr in self.tracks if tr.data.initialised]
        if not live or self.model.params.process_model != "limits":
            return bool(live)
        return all(prior_share(self.model, tr.data) <= self.model.params.convergence_ratio for tr in live)

    def estimate(self, human_id: int = 0) -> HumanEstimate | None:
        """The latest estimate of one person (None before the first step with a track)."""
        for tr in self.tracks:
            if tr.human_id == human_id:
                return tr.estimate
        return None


__all__ = ["FrameObservation", "HumanTracker", "Track", "TrackerDiagnostics", "N_POINTS"]
