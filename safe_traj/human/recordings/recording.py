"""A recorded human motion mapped onto the model's skeleton points, with its data-quality report.

Real motion capture has two defects (see ``../shared/data/hrc-mocap/README.md``): frames where a
segment was not tracked (occlusion: empty cells) and tracking glitches (a segment jumps for one
or a few frames and comes back, implying 10-36 m/s). Both are *detected and reported*, never
silently used: :attr:`Recording.valid` is False for missing and glitched samples, and
:class:`GlitchReport` lists them. Consumers (conformance checking, fitting) only use valid
samples and restart their filters after gaps.

Glitch test (:func:`detect_glitches`), per point: a run of ``L <= max_glitch_frames`` valid
frames is a glitch when every frame of the run lies farther than ``a_spike (L + 1)² dt² / 8``
from the straight line between the valid frames just before and after the run. Smooth motion
with acceleration ``a`` deviates from that chord by at most ``a (L + 1)² dt² / 8``, so with
``a_spike`` (default 500 m/s²) well above human limb accelerations no real motion is flagged,
while the recorded glitches (centimetres to decimetres in one frame) are. A run is a glitch when
it comes back (its deviation exceeds the chord); a jump that stays is a *discontinuity* (the
tracker re-fitted the segment elsewhere), as is any jump faster than ``max_speed`` (default
10 m/s) across a gap. Glitched samples and the sample after a discontinuity are invalid, and
:func:`segment_ids` tells estimators where continuous tracking restarts.

Steps inconsistent with the neighbours (skeleton points only). A tracker that re-fits one
segment by a few centimetres (seen: steps of 43-72 mm; those below the 5 cm second difference
that ``a_spike`` implies at 100 Hz, or lasting longer than a glitch run, passed the tests above)
leaves its skeleton neighbours where they were. Skeleton neighbours are joined by a bone of
length ``L`` (at most about 0.5 m): their relative acceleration is that of a rigid segment,
``|a_p - a_q| = |α × r + ω × (ω × r)| <= L (|α| + |ω|²)``, at most ``a_relative`` (200 m/s²,
e.g. L = 0.3 m at ω = 20 rad/s and α = 267 rad/s²). A second difference ``Δ²x_p(k)`` is
therefore a *step* when, for EVERY skeleton neighbour ``q``, ``|Δ²(x_p - x_q)(k)| > a_relative
dt²`` and ``|Δ²x_p(k)| > |Δ²x_q(k)|`` (the point, not its neighbour, is the one that jumped).
It is then handled as a step above (the sample after the larger of its two steps is invalid
and tracking restarts), reported in :attr:`GlitchReport.steps` rather than ``glitch``. On the development recordings no wrist sample meets the test while
elbows, shoulders, hip and head steps of 20-49 mm (neighbours' second differences below 5 mm)
do.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.human.model import N_POINTS, POINTS

__all__ = ["GlitchParameters", "GlitchReport", "Recording", "RigidTransform", "detect_glitches", "make_recording",
           "segment_ids"]


@dataclass(frozen=True)
class GlitchParameters:
    """Thresholds of :func:`detect_glitches`.

    ``a_spike``: acceleration (m/s²) a run must imply to count as a glitch; ``max_glitch_frames``:
    longest run treated as a glitch; ``max_speed``: frame-to-frame speed (m/s) above which a jump
    that is not a glitch is reported as a discontinuity; ``a_relative``: relative acceleration
    (m/s²) of a point with respect to every skeleton neighbour above which a step is not
    rigid-body motion (module docstring; 0 disables the neighbour test).
    """

    a_spike: float = 500.0
    max_glitch_frames: int = 5
    max_speed: float = 10.0
    a_relative: float = 200.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.a_spike) and self.a_spike > 0):
            raise ConfigurationError(f"GlitchParameters.a_spike must be > 0 m/s^2, got {self.a_spike!r}")
        if int(self.max_glitch_frames) < 1:
            raise ConfigurationError(f"GlitchParameters.max_glitch_frames must be >= 1, got {self.max_glitch_frames!r}")
        if not (np.isfinite(self.max_speed) and self.max_speed > 0):
            raise ConfigurationError(f"GlitchParameters.max_speed must be > 0 m/s, got {self.max_speed!r}")
        if not (np.isfinite(self.a_relative) and self.a_relative >= 0):
            raise ConfigurationError(f"GlitchParameters.a_relative must be >= 0 m/s^2, got {self.a_relative!r}")


@dataclass(frozen=True, eq=False)
class GlitchReport:
    """What was wrong with a recording, per frame and skeleton point.

    ``missing (N, 9)``: not tracked (NaN). ``glitch (N, 9)``: detected tracking glitch.
    ``discontinuities``: ``(frame, point, implied speed m/s)`` jumps that are not glitches.
    ``glitch_speeds``: ``(frame, point, implied speed m/s)`` of the jump into each glitch run.
    ``steps (N, 9)``: the sample after a step inconsistent with the skeleton neighbours (module
    docstring; also listed in ``discontinuities``), kept apart from ``glitch`` (spikes and fast
    jumps) because at centimetres it is below what a sensor-level gate can tell from noise.
    Invalid like a glitch.
    """

    missing: np.ndarray
    glitch: np.ndarray
    discontinuities: tuple[tuple[int, str, float], ...] = ()
    glitch_speeds: tuple[tuple[int, str, float], ...] = ()
    steps: np.ndarray | None = None

    def __post_init__(self) -> None:
        if self.steps is None:
            object.__setattr__(self, "steps", np.zeros_like(np.asarray(self.missing, dtype=bool)))

    @property
    def invalid(self) -> np.ndarray:
        """``(N, 9)``: missing, glitched or after a neighbour-inconsistent step."""
        return self.missing | self.glitch | self.steps

    @property
    def n_step_frames(self) -> int:
        """Frames where at least one point is after a neighbour-inconsistent step."""
        return int(self.steps.any(axis=1).sum())

    @property
    def n_missing_frames(self) -> int:
        """Frames where at least one point is missing."""
        return int(self.missing.any(axis=1).sum())

    @property
    def n_glitch_frames(self) -> int:
        """Frames where at least one point is glitched."""
        return int(self.glitch.any(axis=1).sum())

    def per_point(self) -> dict[str, dict[str, int]]:
        return {p: {"missing": int(self.missing[:, i].sum()), "glitch": int(self.glitch[:, i].sum()),
                    "step": int(self.steps[:, i].sum())} for i, p in enumerate(POINTS)}

    def summary(self) -> str:
        n = self.missing.shape[0]
        worst = max((s for *_, s in self.glitch_speeds), default=0.0)
        return (f"{n} frames: {self.n_missing_frames} with missing points, {self.n_glitch_frames} with glitches"
                f" ({len(self.glitch_speeds)} glitch runs, fastest implied jump {worst:.1f} m/s),"
                f" {self.n_step_frames} after neighbour-inconsistent steps,"
                f" {len(self.discontinuities)} discontinuities")


@dataclass(frozen=True)
class RigidTransform:
    """``x -> rotation @ x + translation`` (rotation orthonormal with det +1; translation m)."""

    rotation: np.ndarray = field(default_factory=lambda: np.eye(3))
    translation: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        R = np.asarray(self.rotation, dtype=np.float64)
        t = np.asarray(self.translation, dtype=np.float64).reshape(-1)
        if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) <= 0:
            raise ConfigurationError("RigidTransform.rotation must be a proper rotation matrix (3, 3)")
        if t.shape != (3,) or not np.all(np.isfinite(t)):
            raise ConfigurationError(f"RigidTransform.translation must be finite (3,), got {self.translation!r}")
        object.__setattr__(self, "rotation", R)
        object.__setattr__(self, "translation", t)

    @classmethod
    def from_yaw(cls, yaw: float = 0.0, translation: Any = (0.0, 0.0, 0.0)) -> "RigidTransform":
        """Rotation by ``yaw`` (rad) about z, then ``translation`` (m)."""
        c, s = np.cos(yaw), np.sin(yaw)
        return cls(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.asarray(translation, float))

    def apply(self, x: np.ndarray) -> np.ndarray:
        return np.asarray(x, dtype=np.float64) @ self.rotation.T + self.translation


@dataclass(frozen=True, eq=False)
class Recording:
    """One recorded motion on the model's skeleton points.

    ``times (N,)`` s from the first frame; ``points (N, 9, 3)`` m in ``POINTS`` order, NaN where
    missing (glitched samples keep their raw value -- use :attr:`valid`); ``valid (N, 9)`` True
    for samples that are neither missing nor glitched; ``frame_rate`` Hz; ``source`` file and
    mapping description; ``report`` the data-quality report.
    """

    times: np.ndarray
    points: np.ndarray
    valid: np.ndarray
    frame_rate: float
    source: str
    report: GlitchReport

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=np.float64)
        p = np.asarray(self.points, dtype=np.float64)
        v = np.asarray(self.valid, dtype=bool)
        if p.ndim != 3 or p.shape[1:] != (N_POINTS, 3) or t.shape != (p.shape[0],) or v.shape != p.shape[:2]:
            raise InputError(f"Recording: times (N,), points (N, 9, 3), valid (N, 9) expected, got "
                             f"{t.shape}, {p.shape}, {v.shape}")
        if not (np.isfinite(self.frame_rate) and self.frame_rate > 0):
            raise InputError(f"Recording.frame_rate must be > 0 Hz, got {self.frame_rate!r}")
        if np.any(v & ~np.isfinite(p).all(axis=2)):
            raise InputError("Recording: a sample marked valid is not finite")
        for a in (t, p, v):
            a.setflags(write=False)
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "points", p)
        object.__setattr__(self, "valid", v)
        object.__setattr__(self, "frame_rate", float(self.frame_rate))

    @property
    def n_frames(self) -> int:
        return int(self.times.shape[0])

    @property
    def dt(self) -> float:
        return 1.0 / self.frame_rate

    def clean_points(self) -> np.ndarray:
        """``(N, 9, 3)`` with NaN wherever the sample is not valid (missing or glitched)."""
        out = np.array(self.points)
        out[~self.valid] = np.nan
        return out

    def frame_valid(self) -> np.ndarray:
        """``(N,)``: every point of the frame is valid."""
        return self.valid.all(axis=1)

    def transformed(self, transform: RigidTransform) -> "Recording":
        """The same motion after a rigid placement (e.g. into the robot cell)."""
        return Recording(self.times, transform.apply(self.points), self.valid, self.frame_rate,
                         f"{self.source} @ placed", self.report)


def _chord_deviation(x: np.ndarray, k: np.ndarray, L: int) -> tuple[np.ndarray, np.ndarray]:
    """Min over the run k..k+L-1 of the distance to the chord from k-1 to k+L, and the chord
    length, both ``(len(k), P)``."""
    a, b = x[k - 1], x[k + L]
    dev = np.full(a.shape[:2], np.inf)
    for j in range(L):
        s = (j + 1) / (L + 1)
        dev = np.minimum(dev, np.linalg.norm(x[k + j] - (a + s * (b - a)), axis=-1))
    return dev, np.linalg.norm(b - a, axis=-1)


#: skeleton neighbours (points joined by a bone) used by the step test
NEIGHBOURS: dict[str, tuple[str, ...]] = {
    "head": ("neck",), "neck": ("head", "hip", "r_shoulder", "l_shoulder"), "hip": ("neck",),
    "r_shoulder": ("neck", "r_elbow"), "r_elbow": ("r_shoulder", "r_wrist"), "r_wrist": ("r_elbow",),
    "l_shoulder": ("neck", "l_elbow"), "l_elbow": ("l_shoulder", "l_wrist"), "l_wrist": ("l_elbow",),
}


def _neighbour_steps(x: np.ndarray, good: np.ndarray, thr: float) -> np.ndarray:
    """``(N, 9)``: the second difference of point p at frame k is larger than every neighbour's
    and exceeds ``thr`` (m) relative to every neighbour (module docstring); all samples of the
    triples valid."""
    N = x.shape[0]
    out = np.zeros(good.shape, dtype=bool)
    if N < 3:
        return out
    sd = x[2:] - 2.0 * x[1:-1] + x[:-2]  # (N-2, 9, 3)
    sdn = np.sqrt((sd * sd).sum(axis=2))
    g3 = good[2:] & good[1:-1] & good[:-2]
    idx = {p: i for i, p in enumerate(POINTS)}
    for p, nbrs in NEIGHBOURS.items():
        i = idx[p]
        hit = g3[:, i] & (sdn[:, i] > thr)
        for q in nbrs:
            j = idx[q]
            rel = sd[:, i] - sd[:, j]
            hit &= g3[:, j] & (np.sqrt((rel * rel).sum(axis=1)) > thr) & (sdn[:, i] > sdn[:, j])
        out[1:-1, i] = hit
    return out


def detect_glitches(points: np.ndarray, frame_rate: float,
                    params: GlitchParameters | None = None) -> GlitchReport:
    """Missing samples, glitch runs and discontinuities of ``points (N, 9, 3)`` (module docstring).

    A run deviating from its chord by more than the smooth-motion bound is a *glitch* when it
    comes back (deviation larger than the chord: a spike out and back) and a *discontinuity*
    otherwise (a step: tracking re-fitted the segment elsewhere and stays there). Jumps across
    a gap of missing samples faster than ``max_speed`` are discontinuities too. Glitched
    samples and the first sample after a discontinuity are invalid.
    """
    prm = params or GlitchParameters()
    x = np.asarray(points, dtype=np.float64)
    N, P = x.shape[:2]
    names = list(POINTS) if P == len(POINTS) else [str(i) for i in range(P)]
    dt = 1.0 / float(frame_rate)
    missing = ~np.isfinite(x).all(axis=2)
    xf = np.where(missing[..., None], 0.0, x)
    glitch = np.zeros((N, P), dtype=bool)
    speeds: list[tuple[int, str, float]] = []
    for L in range(1, int(prm.max_glitch_frames) + 1):
        if N < L + 2:
            break
        k = np.arange(1, N - L)
        ok = ~missing[k - 1] & ~missing[k + L] & ~glitch[k - 1] & ~glitch[k + L]
        for j in range(L):
            ok &= ~missing[k + j] & ~glitch[k + j]
        if not ok.any():
            continue
        dev, chord = _chord_deviation(xf, k, L)
        hit = ok & (dev > prm.a_spike * (L + 1) ** 2 * dt * dt / 8.0) & (dev > chord)
        for kk, pp in zip(*np.nonzero(hit)):
            f = int(k[kk])
            if glitch[f - 1:f + L + 1, pp].any():
                continue  # overlaps a run already found
            glitch[f:f + L, pp] = True
            speeds.append((f, names[pp], float(np.linalg.norm(x[f, pp] - x[f - 1, pp]) / dt)))
    disc: list[tuple[int, str, float]] = []
    steps = np.zeros((N, P), dtype=bool)
    nbr_step = _neighbour_steps(xf, ~missing & ~glitch, prm.a_relative * dt * dt) if P == len(POINTS) \
        and prm.a_relative > 0 else np.zeros((N, P), dtype=bool)
    # steps: an implausible second difference that is not a spike (the segment stays there)
    for pp in range(P):
        use = np.flatnonzero(~missing[:, pp] & ~glitch[:, pp])
        if use.size < 2:
            continue
        q = xf[use, pp]
        gap = np.diff(use) * dt  # time between consecutive usable samples
        step = np.linalg.norm(np.diff(q, axis=0), axis=1)
        jump = step / gap > prm.max_speed
        nbr_jump = np.zeros_like(jump)
        if use.size >= 3:
            # consecutive triples without gaps: |x_{k+1} - 2 x_k + x_{k-1}| / dt^2 > a_spike
            tight = (np.diff(use)[:-1] == 1) & (np.diff(use)[1:] == 1)
            acc = np.linalg.norm(q[2:] - 2 * q[1:-1] + q[:-2], axis=1) / (dt * dt)
            spike = tight & (acc > prm.a_spike)
            for sel, target in ((spike, jump), (tight & ~spike & nbr_step[use[1:-1], pp], nbr_jump)):
                bad = np.flatnonzero(sel)
                # the jump is the larger of the two steps around the middle sample
                first = step[bad] >= step[bad + 1]
                target[bad[first]] = True
                target[bad[~first] + 1] = True
        for mask, flag in ((jump, glitch), (nbr_jump & ~jump, steps)):
            for i in np.flatnonzero(mask):
                f = int(use[i + 1])
                if not (glitch[f, pp] or steps[f, pp]):
                    flag[f, pp] = True  # the sample after an implausible jump is not trusted
                    disc.append((f, names[pp], float(step[i] / gap[i])))
    speeds.sort()
    disc.sort()
    return GlitchReport(missing, glitch, tuple(disc), tuple(speeds), steps)


def segment_ids(report: GlitchReport) -> np.ndarray:
    """``(N, 9)`` continuity id per point: increases after every invalid sample and at every
    discontinuity, so that two frames with equal ids (and valid samples) are connected by
    continuously tracked, glitch-free data. Estimators restart when the id changes."""
    invalid = report.invalid
    starts = np.zeros_like(invalid)
    starts[1:] = invalid[:-1] & ~invalid[1:]
    for f, name, _ in report.discontinuities:
        p = list(POINTS).index(name) if name in POINTS else int(name)
        if f + 1 < starts.shape[0]:
            starts[f + 1, p] = True
    return np.cumsum(starts | invalid, axis=0)


def make_recording(points: np.ndarray, frame_rate: float, source: str,
                   params: GlitchParameters | None = None, t0: float = 0.0) -> Recording:
    """Build a :class:`Recording` from raw ``(N, 9, 3)`` points (m, NaN = missing)."""
    x = np.asarray(points, dtype=np.float64)
    report = detect_glitches(x, frame_rate, params)
    valid = ~report.invalid
    times = t0 + np.arange(x.shape[0]) / float(frame_rate)
    return Recording(times, x, valid, frame_rate, source, report)
