"""Offline per-point Kalman filter for conformance checking (Pereira & Althoff, section IV).

Every skeleton point coordinate is filtered independently with a constant-acceleration model
(state: position, velocity, acceleration). Section IV: "Error covariance was taken as a diagonal
matrix of 0.0005 m and process covariance ... zeros for the position and velocity parts of the
state and 1000 m s^-2 for the acceleration part". We read this as a measurement noise standard
deviation of ``position_noise_std = 0.0005 m`` and a white-noise acceleration state driven with
spectral density ``acceleration_noise = 1000`` (so ``Q = diag(0, 0, 1000 dt)`` per step).

The filter is *causal* (forward only): the estimate at frame k uses measurements up to k, as an
online system would, so conformance results are not flattered by smoothing. Invalid samples
(missing, glitched, see :mod:`safe_traj.human.recordings`) are never used: the filter predicts
through them; when the continuity id changes (a gap or a discontinuity) the point's filter
restarts. An estimate is usable ``warmup`` frames after a (re)start. This is not the online
multi-sensor fusion (:mod:`safe_traj.human.fusion`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.human.model import N_DOF, N_POINTS, HumanDimensions
from safe_traj.human.recordings.recording import Recording, segment_ids
from safe_traj.human.state import HumanEstimate

__all__ = ["KalmanParameters", "PointTrack", "filter_recording"]


@dataclass(frozen=True)
class KalmanParameters:
    """``position_noise_std`` (m), ``acceleration_noise`` (m²/s⁵ spectral density of the
    acceleration random walk), ``initial_velocity_std`` (m/s) and ``initial_acceleration_std``
    (m/s²) at a (re)start, ``warmup`` frames before an estimate is usable, ``sigma`` multiplier
    for the reported error bounds."""

    position_noise_std: float = 0.0005
    acceleration_noise: float = 1000.0
    initial_velocity_std: float = 2.0
    initial_acceleration_std: float = 20.0
    warmup: int = 5
    sigma: float = 3.0

    def __post_init__(self) -> None:
        for name in ("position_noise_std", "acceleration_noise", "initial_velocity_std",
                     "initial_acceleration_std", "sigma"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigurationError(f"KalmanParameters.{name} must be > 0, got {v!r}")
        if int(self.warmup) < 1:
            raise ConfigurationError(f"KalmanParameters.warmup must be >= 1, got {self.warmup!r}")


@dataclass(frozen=True, eq=False)
class PointTrack:
    """Filtered point states of one recording.

    ``positions, velocities, accelerations``: ``(N, 9, 3)`` m, m/s, m/s²; ``position_std``,
    ``velocity_std``: ``(N, 9)`` per-axis standard deviations (max over axes); ``usable (N, 9)``:
    the filter has run ``warmup`` frames on valid samples since its last (re)start and the
    current sample is valid; ``segment (N, 9)``: the continuity ids used.
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    position_std: np.ndarray
    velocity_std: np.ndarray
    usable: np.ndarray
    segment: np.ndarray
    sigma: float

    def frame_usable(self) -> np.ndarray:
        return self.usable.all(axis=1)

    def estimate(self, k: int, human_id: int = 0, dimensions: HumanDimensions | None = None) -> HumanEstimate:
        """A Cartesian :class:`HumanEstimate` at frame ``k`` (joint fields zero, filled by
        callers that need them), error bounds ``sigma`` x the filter's standard deviations."""
        z = np.zeros(N_DOF)
        return HumanEstimate(float(self.times[k]), human_id, z, z, z, dimensions or HumanDimensions.default(),
                             self.positions[k], self.velocities[k], self.accelerations[k],
                             self.sigma * self.position_std[k], self.sigma * self.velocity_std[k])


def filter_recording(rec: Recording, params: KalmanParameters | None = None) -> PointTrack:
    """Run the causal per-coordinate Kalman filter over a recording (module docstring)."""
    prm = params or KalmanParameters()
    N = rec.n_frames
    dt = rec.dt
    F = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    Q = np.diag([0.0, 0.0, prm.acceleration_noise * dt])
    Rm = prm.position_noise_std**2
    seg = segment_ids(rec.report)
    M = N_POINTS * 3
    z_all = np.nan_to_num(rec.points.reshape(N, M))
    ok_all = np.repeat(rec.valid, 3, axis=1)
    seg_all = np.repeat(seg, 3, axis=1)
    x = np.zeros((M, 3))
    P = np.zeros((M, 3, 3))
    started = np.zeros(M, dtype=bool)
    count = np.zeros(M, dtype=int)
    last_seg = np.full(M, -1)
    out_x = np.full((N, M, 3), np.nan)
    out_p = np.full((N, M, 3), np.nan)
    P0 = np.diag([Rm, prm.initial_velocity_std**2, prm.initial_acceleration_std**2])
    FT = F.T
    for k in range(N):
        ok = ok_all[k]
        # restart where the continuity id changed (gap or discontinuity) and a sample arrives
        restart = ok & (~started | (seg_all[k] != last_seg))
        if restart.any():
            x[restart] = 0.0
            x[restart, 0] = z_all[k, restart]
            P[restart] = P0
            started[restart] = True
            count[restart] = 0
            last_seg[restart] = seg_all[k, restart]
        run = started & ~restart
        if run.any():
            xr = x[run] @ FT
            Pr = F @ P[run] @ FT + Q
            upd = ok[run]
            # measurement update on the position (H = [1, 0, 0])
            S = Pr[:, 0, 0] + Rm
            K = Pr[:, :, 0] / S[:, None]
            innov = np.where(upd, z_all[k, run] - xr[:, 0], 0.0)
            xr = xr + K * innov[:, None] * upd[:, None]
            Pu = Pr - K[:, :, None] * Pr[:, 0, None, :]
            Pr = np.where(upd[:, None, None], Pu, Pr)
            x[run] = xr
            P[run] = Pr
        count[ok & started] += 1
        count[~ok] = 0  # a gap restarts the warm-up count
        out_x[k] = np.where(started[:, None], x, np.nan)
        out_p[k] = np.where(started[:, None], np.sqrt(np.maximum(np.diagonal(P, axis1=1, axis2=2), 0.0)), np.nan)
        if k == 0:
            usable = np.zeros((N, M), dtype=bool)
        usable[k] = ok & (count >= prm.warmup)
    X = out_x.reshape(N, N_POINTS, 3, 3)
    S = out_p.reshape(N, N_POINTS, 3, 3)
    use = usable.reshape(N, N_POINTS, 3).all(axis=2)
    return PointTrack(rec.times, X[..., 0], X[..., 1], X[..., 2], _axis_max(S[..., 0]), _axis_max(S[..., 1]),
                      use, seg, prm.sigma)


def _axis_max(s: np.ndarray) -> np.ndarray:
    """Max over the last axis, NaN where every entry is NaN (a point not yet tracked)."""
    m = np.where(np.isnan(s), -np.inf, s).max(axis=-1)
    return np.where(np.isfinite(m), m, np.nan)
