"""Recorded human motion replayed as ground truth (linear interpolation in time).

:class:`ReplayMotion`: recorded skeleton points (times (T,), points (T, 9, 3), NaN where not
tracked) replayed with linear interpolation; it has no joint state. Recorded glitches are kept
on purpose (they are the real outliers a fusion filter must reject).
:func:`replay_from_recording` is the hook to the recording readers of
``safe_traj.human.recordings``: it takes a ``Recording`` (``times``, ``points``; the raw points
are replayed, glitched samples included, missing ones as NaN), any object with ``times``/``t``
and ``points`` attributes, or a ``(times, points)`` tuple. :func:`replay_motion` builds the
scenario's ``replay`` behaviour (a recording placed rigidly in the cell, glitched samples NaN).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.human.model import N_POINTS
from safe_traj.human.recordings import Recording, read_bvh, read_recording, read_vicon_csv
from safe_traj.sim.scenario import HumanConfig


@dataclass(frozen=True, eq=False)
class ReplayMotion:
    """Recorded skeleton points replayed by linear interpolation in time.

    times (T,) s strictly increasing; points (T, 9, 3) m, NaN where a point was not tracked
    (an interpolation touching a NaN sample gives NaN: the sensor then reports the point as lost).
    ``offset`` (3,) m is added to every point (place the person in the cell); the clock is shifted
    so that the first sample plays at ``t0`` (s; default 0: ``points(0)`` is the first sample).
    Before the first / after the last sample the first / last sample is held.
    """

    times: np.ndarray
    samples: np.ndarray
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    t0: float = 0.0

    def __post_init__(self) -> None:
        t = np.array(self.times, dtype=float).reshape(-1)
        x = np.array(self.samples, dtype=float)
        if x.shape != (t.size, N_POINTS, 3) or t.size < 2:
            raise InputError(f"ReplayMotion needs times (T,) and points (T, 9, 3) with T >= 2, got {t.shape}, {x.shape}")
        if not np.all(np.diff(t) > 0):
            raise InputError("ReplayMotion times must be strictly increasing")
        off = np.array(self.offset, dtype=float).reshape(3)
        t = t - t[0]
        if self.t0 != 0.0:
            t = t + float(self.t0)
        for a in (t, x, off):
            a.setflags(write=False)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "samples", x)
        object.__setattr__(self, "offset", off)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def points(self, t: float) -> np.ndarray:
        t = min(max(float(t), float(self.times[0])), self.duration)
        k = int(np.searchsorted(self.times, t, side="right")) - 1
        k = min(max(k, 0), self.times.size - 2)
        t0, t1 = self.times[k], self.times[k + 1]
        w = (t - t0) / (t1 - t0)
        if w <= 1e-12:
            return self.samples[k] + self.offset
        if w >= 1 - 1e-12:
            return self.samples[k + 1] + self.offset
        return (1 - w) * self.samples[k] + w * self.samples[k + 1] + self.offset


def replay_from_recording(recording: Recording | tuple[np.ndarray, np.ndarray],
                          offset: np.ndarray | None = None) -> ReplayMotion:
    """Hook for ``safe_traj.human.recordings``: adapt a :class:`~safe_traj.human.recordings.Recording`
    (its ``times`` (T,) s and ``points`` (T, 9, 3) m in ``POINTS`` order) or a ``(times, points)``
    tuple. The raw points are replayed (glitches kept: they are what a fusion filter must reject)."""
    if isinstance(recording, Recording):
        times, pts = recording.times, recording.points
    elif isinstance(recording, tuple) and len(recording) == 2:
        times, pts = recording
    else:
        raise InputError("replay_from_recording needs a Recording or a (times, points) tuple, got "
                         f"{type(recording).__name__}")
    return ReplayMotion(np.asarray(times), np.asarray(pts), np.zeros(3) if offset is None else np.asarray(offset))


#: ``[[human]].format`` -> reader of :mod:`safe_traj.human.recordings` (``auto``: by file suffix).
RECORDING_READERS = {"auto": read_recording, "vicon_csv": read_vicon_csv, "bvh": read_bvh}


def replay_motion(h: HumanConfig, where: str) -> ReplayMotion:
    """Load a recording with the readers of ``safe_traj.human.recordings`` and place it rigidly:
    points ``R_z(yaw) x + translation``, the first sample at ``-time_offset_s``; glitched or
    missing samples become NaN (the agent holds the last valid value)."""
    if not h.file:
        raise ConfigurationError(f"{where}.file: required for behaviour = \"replay\"")
    path = Path(h.file)
    if not path.is_file():
        raise ConfigurationError(f"{where}.file: recording not found: {str(path)!r}")
    try:
        rec = RECORDING_READERS[h.format](path)
    except (InputError, OSError) as exc:  # malformed or unreadable (readers raise ConfigurationError themselves)
        raise ConfigurationError(f"{where}.file: cannot read {str(path)!r}: {exc}") from exc
    times = np.asarray(rec.times, float).reshape(-1)
    pts = np.array(rec.points, dtype=float)
    pts[~np.asarray(rec.valid, bool)] = np.nan  # glitched samples are not the truth: held at the last valid value
    if pts.shape[0] != times.size or times.size < 2:
        raise ConfigurationError(f"{where}.file: recording has points {pts.shape}, expected (T, 9, 3) with T >= 2")
    yaw = math.radians(h.yaw_deg)
    R = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    placed = pts @ R.T + np.asarray(h.translation)
    keep = np.concatenate([[True], np.diff(times) > 0])
    # the first sample plays at -time_offset_s (a recording can start before the run)
    try:
        return ReplayMotion(times[keep], placed[keep], t0=-h.time_offset_s)
    except InputError as exc:
        raise ConfigurationError(f"{where}.file: {exc}") from exc
