"""Fit every predictor's bounds from recorded motion: the bound the motion NEEDS, not a derivative.

Why not derivatives. Pereira & Althoff section IV take maxima of filtered velocities and
accelerations. Accelerations of noisy samples are dominated by the noise: a second difference
of 0.5 mm Vicon noise at 100 Hz is 10 m/s², and joint accelerations from finite differences of
IK velocities reached 100-300 rad/s² (Table 1: π/4), which made the fitted ``ragaglia`` sweep
10-13× Table 1's volume at [0, 377] ms. A predictor does not need the instantaneous acceleration
anyway: it needs a bound under which its set, built from the *estimate* with the *estimate's
error bounds*, contains the recorded future. So each bound is fitted as the bound needed for
containment, in the predictor's own terms, over the horizons ``t_j = j dt``, ``j = 1 .. H``
(``H dt >= horizon``, default T_s = 0.377 s):

- Γ_ACC (Pereira & Althoff eq. 1), per point and frame ``k``::

      a_need(k) = max_j 2 (|y(k + j) - ŷ_k - ŷ'_k t_j| - δy_k - δẏ_k t_j)⁺ / t_j²

  with ``ŷ, ŷ'`` the causal Kalman estimate (:mod:`safe_traj.human.estimation_offline`), ``y`` the
  recorded samples, ``δy, δẏ = max(floor, σ × filter std)`` exactly as the predictor uses them:
  the smallest ``a_max`` for which ``R_y(t_j)`` of eq. (1) contains every recorded sample of the
  horizon. Then ``a_max = margin × quantile_q(a_need)`` over all frames of all recordings.
  Conservative for the interval sets: ``BE(R(t_a), R(t_b)) ⊇ R(t)`` for every check time.
  When the true ``|ÿ| <= A`` and the estimate is within its error bounds, ``a_need <= A``: the
  fit never needs more than the true bound, and recovers it when the horizon contains a stretch
  of maximal acceleration longer than the error terms ``2 (δy + δẏ t) / t²``.
- Γ_VEL (eq. 4): ``v_need(k) = max_j (|y(k + j) - ŷ_k| - δy_k)⁺ / t_j`` (the smallest v_max whose
  ball ``B(ŷ; δy + v t)`` contains the horizon's samples); ``v_max = margin × quantile_q``.
- Position floor δy (``[cartesian] position_error_bound``, the paper's 2 mm): the recorded samples
  are noisier than the filter's σ bound (marker jitter of 5-40 mm on single points of some
  recordings that the glitch detector lets through), and at ``t = 10 ms`` an excess of ``e`` costs
  ``a_max = 2 e / t² = 20 m/s²`` per mm, then ``a_max t²/2`` at every longer horizon (metres at
  T_s). The floor is fitted where motion cannot contribute: ``δy = max(2 mm, margin ×
  quantile_q(|y(k + 1) - ŷ_k - ŷ'_k dt| - δẏ_k dt))`` over all points (``a dt²/2 = 0.25 mm`` at
  50 m/s²), before the needs above are computed with it. Larger δy only enlarges the sets.
- Left/right pairs (shoulders, elbows, wrists) are fitted together: the task decides which hand
  moves fast, not anatomy (``pool_left_right``).
- ``ragaglia`` (Ragaglia et al. Algorithm 1, Table 1 quantities), in two stages:

  1. *shape*, per DOF: the signed constant acceleration the joint trajectory needs beyond the
     constant-velocity prediction, ``2 (q(k + j) - q̂_k - q̂'_k t_j) / t_j²`` (``q`` from the
     closed-form IK of the recorded samples, ``q̂, q̂'`` as the conformance check estimates them:
     IK of the filtered points and ``q̂' = J⁺ ŷ'``; walking ``x, y`` in the body frame of
     ``θ̂_k``, eq. 33; θ wrapped), over horizons ``t_j >= joint_min_horizon`` (0.1 s): below it
     the residual is the IK's noise (1 mrad gives 2 × 0.001 / t² = 20 rad/s² at 10 ms, 0.2 at
     0.1 s), and the predictor covers it with its Cartesian error radii, not with the rates.
     ``acc_max / acc_min`` = the signed quantiles ``q`` / ``1 - q``, pooled left/right per
     ``alpha_i``; ``vel_*`` = the signed quantiles of ``q̂'`` (estimates: noise only widens them).
     Joint-wise containment ignores the Cartesian slack (the estimate's error radii), so this
     shape alone is larger than needed.
  2. *calibration*: one factor ``s`` on every acceleration bound of the shape, the smallest (by
     bisection in ``log s``) for which the ``ragaglia`` predictor's own-set strict containment
     (:func:`safe_traj.analysis.conformance.check_recording`, with the fitted floor δy above) on
     every ``calibration_stride``-th usable frame of the training recordings is at least ``quantile`` at every calibration
     interval (default [0, T_s] only: at the paper's intervals, <= 66.7 ms, the rates' term
     ``acc t²/2`` is below 2 cm for 10 rad/s² and containment is the error radii's, so they would
     only push ``s`` to the end of its range). Then ``acc = margin × s × shape``.

  Positions and the shoulder coupling (eq. 34) stay Table 1's: they are anatomical, not fitted.
- ``js`` (``[joint_space]``): the stage-1 rates × margin (uncalibrated), ``shoulder_acc_max`` the
  shoulders' fitted ``a_max``, ``frame_angular_acc_max`` margin × quantile of ``|(θ̈, ρ̈)|`` needs.

Exclusions are counted, never silent (``FitResult.excluded``, the preset's ``[fit.excluded]``
and the CLI's output): a frame ``k`` is used for a point only when its estimate is usable; a
horizon sample ``k + j`` only when valid (not ``untracked``, not ``glitch`` -- the detector's
spikes, fast jumps and neighbour-inconsistent steps of :mod:`safe_traj.human.recordings` --
and no ``restart`` of the filter in between, not past the ``end``); joint samples whose IK
fails are counted as ``ik``.

The fitted values describe the recorded tasks only: a bound fitted on slow collaborative tasks
does not cover reflex or sport motion; generalisation is measured by :func:`cross_validate`.
One preset serves every predictor:

- ``[cartesian]``: per-point v_max / a_max (Γ_ACC, Γ_VEL, Γ_POS; :meth:`CartesianParameters.from_toml`);
- ``[ragaglia.<dof>]``: the human model's velocity/acceleration bounds of every DOF for
  ``ragaglia`` / ``ragaglia_pos`` (walking ``x`` forward, signed: backward steps give
  ``vel_min < 0``, ``y`` lateral, body frame; ``theta``, ``rho``, ``r1..r4``, ``l1..l4``);
- ``[joint_space]``: the ``js`` predictor's ``alpha1..alpha4`` bounds, ``shoulder_acc_max``,
  ``frame_angular_acc_max``.

:func:`load_preset` reads any of them (``pereira2017``, ``iso13855`` or a TOML) into the
parameters of every predictor.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from safe_traj.errors import ConfigurationError, SafeTrajError
from safe_traj.human.estimation_offline import KalmanParameters, PointTrack, filter_recording
from safe_traj.human.model import (
    DOF_NAMES, N_DOF, N_POINTS, POINTS, RHO, THETA, X, Y, HumanModel,
)
from safe_traj.human.occupancy.cartesian import CartesianParameters, PointLimits
from safe_traj.human.occupancy.preset import ARM_DOFS, Preset, load_joint_bounds, load_preset
from safe_traj.human.recordings import Recording, find_recordings, read_recording

__all__ = ["FitConfig", "FitResult", "Preset", "fit_recordings", "write_preset", "load_joint_bounds", "load_preset",
           "cartesian_needs", "joint_needs", "FIT_EXCLUSIONS"]

#: the controller's stopping horizon T_s (s), Ragaglia et al. section 6 (the default fit horizon)
T_S = 0.377
#: the calibration intervals: Pereira & Althoff Tables I/II and [0, T_s] (s)
CALIBRATION_INTERVALS: tuple[tuple[float, float], ...] = ((0.0, T_S),)
#: left/right point pairs fitted together (the task decides which hand moves, not anatomy)
PAIRED_POINTS: dict[str, str] = {"r_shoulder": "l_shoulder", "r_elbow": "l_elbow", "r_wrist": "l_wrist"}
#: why a frame or a horizon sample was not used (module docstring)
FIT_EXCLUSIONS = ("untracked", "glitch", "warm-up", "restart", "end", "ik")


@dataclass(frozen=True)
class FitConfig:
    """``quantile`` q in (0.5, 1] of the needed bounds over frames (and the calibration's target
    containment); ``margin`` >= 1 multiplies every fitted bound; ``horizon`` (s): the longest
    prediction horizon the bounds must serve (T_s); ``joint``: also fit the human model's and
    the joint-space model's bounds; ``joint_stride``: every N-th usable frame for the joint
    fit; ``joint_min_horizon`` (s): shortest horizon of the joint shape (module docstring);
    ``calibrate``: stage 2 of the ``ragaglia`` fit, on every ``calibration_stride``-th usable
    frame at ``calibration_intervals`` (s); ``calibration_range``: the factor's search range,
    ``calibration_steps`` bisection steps in it; ``fit_position_floor``: fit δy (else the paper's
    2 mm); ``pool_left_right``: fit each left/right point pair together."""

    quantile: float = 0.999
    margin: float = 1.5
    joint: bool = True
    joint_stride: int = 5
    kalman: KalmanParameters = field(default_factory=KalmanParameters)
    max_frames: int | None = None
    bvh_scale: float | None = None
    horizon: float = T_S
    joint_min_horizon: float = 0.1
    calibrate: bool = True
    calibration_stride: int = 10
    calibration_intervals: tuple[tuple[float, float], ...] = CALIBRATION_INTERVALS
    calibration_range: tuple[float, float] = (1.0 / 64.0, 2.0)
    calibration_steps: int = 6
    fit_position_floor: bool = True
    pool_left_right: bool = True

    def __post_init__(self) -> None:
        if not (0.5 < self.quantile <= 1.0):
            raise ConfigurationError(f"quantile must be in (0.5, 1], got {self.quantile!r}")
        if not (math.isfinite(self.margin) and self.margin >= 1.0):
            raise ConfigurationError(f"margin must be >= 1, got {self.margin!r}")
        if int(self.joint_stride) < 1:
            raise ConfigurationError(f"joint_stride must be >= 1, got {self.joint_stride!r}")
        if int(self.calibration_stride) < 1:
            raise ConfigurationError(f"calibration_stride must be >= 1, got {self.calibration_stride!r}")
        if not (math.isfinite(self.horizon) and self.horizon > 0):
            raise ConfigurationError(f"horizon must be > 0 s, got {self.horizon!r}")
        if not (0.0 <= self.joint_min_horizon <= self.horizon):
            raise ConfigurationError(f"joint_min_horizon must be in [0, horizon], got {self.joint_min_horizon!r}")
        lo, hi = self.calibration_range
        if not (0.0 < lo <= hi and math.isfinite(hi)):
            raise ConfigurationError(f"calibration_range must satisfy 0 < lo <= hi, got {self.calibration_range!r}")
        if self.max_frames is not None and int(self.max_frames) < 2:
            raise ConfigurationError(f"max_frames must be >= 2, got {self.max_frames!r}")


@dataclass
class FitResult:
    """What :func:`fit_recordings` found. Per point (``POINTS`` names): ``speed_quantile`` /
    ``accel_quantile`` the q-quantiles of the needed speed / acceleration (m/s, m/s²), their
    maxima, ``samples`` frames used; ``joint`` / ``dofs`` the joint-rate bounds per alpha_i /
    per DOF (with ``acc_shape_*``: the stage-1 quantiles before calibration and margin);
    ``excluded`` (point-frames and horizon samples not used, per reason), ``glitch_samples``
    (samples the detector flagged in the recordings), ``joint_excluded`` (joint-fit frames not
    used), ``calibration`` (factor, training containment per step)."""

    config: FitConfig
    params: CartesianParameters
    speed_quantile: dict[str, float]
    accel_quantile: dict[str, float]
    speed_max: dict[str, float]
    accel_max: dict[str, float]
    samples: dict[str, int]
    recordings: list[str]
    joint: dict[str, dict[str, float]] | None = None
    joint_samples: int = 0
    dofs: dict[str, dict[str, float]] | None = None
    frame_angular_acc: float | None = None
    excluded: dict[str, dict[str, int]] = field(default_factory=dict)
    glitch_samples: int = 0
    joint_excluded: dict[str, int] = field(default_factory=dict)
    calibration: dict[str, Any] | None = None
    position_floor_quantile: float = 0.0


def _horizon_frames(rate: float, horizon: float) -> int:
    return max(1, int(math.ceil(horizon * rate - 1e-9)))


def cartesian_needs(rec: Recording, tr: PointTrack, horizon: float, dy_floor: float, dv_floor: float
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, dict[str, int]]]:
    """Needed acceleration and speed (module docstring, Γ_ACC and Γ_VEL) per frame and point.

    Returns ``(a_need (N, 9) m/s², v_need (N, 9) m/s, used (N, 9), excluded)``: ``used`` where
    the frame's estimate is usable and at least one horizon sample is valid; ``excluded``:
    ``{"frames": {reason: point-frames}, "horizon": {reason: samples}}``."""
    N = rec.n_frames
    dt = rec.dt
    inv = rec.report.invalid
    miss = rec.report.missing
    seg = tr.segment
    start = tr.usable.copy()
    ex_f = {"untracked": int((~start & miss).sum()), "glitch": int((~start & ~miss & inv).sum()),
            "warm-up": int((~start & ~inv).sum())}
    ex_h = {r: 0 for r in ("untracked", "glitch", "restart", "end")}
    pos = np.where(start[..., None], tr.positions, 0.0)
    vel = np.where(start[..., None], tr.velocities, 0.0)
    dy = np.where(start, np.maximum(dy_floor, tr.sigma * np.nan_to_num(tr.position_std)), 0.0)
    dv = np.where(start, np.maximum(dv_floor, tr.sigma * np.nan_to_num(tr.velocity_std)), 0.0)
    real = np.nan_to_num(rec.points)
    need_a = np.zeros((N, N_POINTS))
    need_v = np.zeros((N, N_POINTS))
    any_ok = np.zeros((N, N_POINTS), dtype=bool)
    k = np.arange(N)
    for j in range(1, _horizon_frames(rec.frame_rate, horizon) + 1):
        f = k + j
        inr = (f < N)[:, None]
        fc = np.minimum(f, N - 1)
        ok = start & inr & ~inv[fc] & (seg[fc] == seg)
        ex_h["end"] += int((start & ~inr).sum())
        ex_h["untracked"] += int((start & inr & miss[fc]).sum())
        ex_h["glitch"] += int((start & inr & ~miss[fc] & inv[fc]).sum())
        ex_h["restart"] += int((start & inr & ~inv[fc] & (seg[fc] != seg)).sum())
        t = j * dt
        d = real[fc] - pos
        ea = np.sqrt(((d - vel * t) ** 2).sum(axis=2)) - dy - dv * t
        ev = np.sqrt((d * d).sum(axis=2)) - dy
        need_a = np.maximum(need_a, np.where(ok, 2.0 * np.maximum(ea, 0.0) / (t * t), 0.0))
        need_v = np.maximum(need_v, np.where(ok, np.maximum(ev, 0.0) / t, 0.0))
        any_ok |= ok
    ex_f["no horizon"] = int((start & ~any_ok).sum())
    return need_a, need_v, any_ok, {"frames": ex_f, "horizon": ex_h}


def one_frame_residuals(rec: Recording, tr: PointTrack, dv_floor: float) -> np.ndarray:
    """``(N, 9)`` distance (m) of each valid next sample from the estimate's one-frame prediction
    beyond the velocity term, ``|y(k + 1) - ŷ_k - ŷ'_k dt| - δẏ_k dt`` (NaN where the frame is not
    usable or the next sample is invalid / after a restart): what the position floor δy must
    cover (module docstring, position floor)."""
    N = rec.n_frames
    out = np.full((N, N_POINTS), np.nan)
    if N < 2:
        return out
    inv = rec.report.invalid
    ok = tr.usable[:-1] & ~inv[1:] & (tr.segment[1:] == tr.segment[:-1])
    dv = np.maximum(dv_floor, tr.sigma * np.nan_to_num(tr.velocity_std[:-1]))
    e = np.linalg.norm(np.nan_to_num(rec.points[1:]) - np.nan_to_num(tr.positions[:-1])
                       - np.nan_to_num(tr.velocities[:-1]) * rec.dt, axis=2) - dv * rec.dt
    out[:-1] = np.where(ok, e, np.nan)
    return out


def _body(v: np.ndarray, theta: float) -> np.ndarray:
    """``v (..., 12)`` with the base entries (x, y) rotated into the body frame of ``theta`` (eq. 33)."""
    out = np.array(v, dtype=np.float64, copy=True)
    c, s_ = math.cos(theta), math.sin(theta)
    x, y = out[..., X].copy(), out[..., Y].copy()
    out[..., X] = c * x + s_ * y
    out[..., Y] = -s_ * x + c * y
    return out


def joint_needs(rec: Recording, tr: PointTrack, stride: int, min_horizon: float, horizon: float
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, dict[str, int]]:
    """Stage 1 of the ``ragaglia`` fit (module docstring) on every ``stride``-th usable frame.

    Returns ``(vel (n, 12), up (n, 12), down (n, 12), excluded)``: the estimated joint rates
    ``q̂'`` (x, y body frame) and per frame the largest / smallest needed constant acceleration
    ``2 (q(k + j) - q̂_k - q̂'_k t_j) / t_j²`` over the valid horizons ``min_horizon <= t_j <=
    horizon``; ``excluded`` counts frames: ``ik`` (the estimate's IK failed), ``no horizon`` (no
    valid horizon sample) and horizon samples per reason."""
    from safe_traj.analysis.conformance import joint_estimate, median_dimensions
    from safe_traj.human.model import inverse_kinematics

    N = rec.n_frames
    dt = rec.dt
    usable = tr.frame_usable()
    model = HumanModel(median_dimensions(tr, usable))
    inv = rec.report.invalid.any(axis=1)
    miss = rec.report.missing.any(axis=1)
    H = _horizon_frames(rec.frame_rate, horizon)
    j0 = max(1, int(math.ceil(min_horizon * rec.frame_rate - 1e-9)))
    js = np.arange(j0, H + 1)
    t = js * dt
    ex = {"ik": 0, "no horizon": 0, "horizon untracked": 0, "horizon glitch": 0, "horizon restart": 0,
          "horizon end": 0, "horizon ik": 0}
    qtrue: dict[int, np.ndarray | None] = {}

    def q_at(f: int) -> np.ndarray | None:
        if f not in qtrue:
            try:
                qtrue[f] = inverse_kinematics(rec.points[f])[0]
            except SafeTrajError:
                qtrue[f] = None
        return qtrue[f]

    V, UP, DN = [], [], []
    for k in np.flatnonzero(usable)[::stride]:
        k = int(k)
        try:
            est = joint_estimate(tr, k, model)
        except (SafeTrajError, np.linalg.LinAlgError, ValueError):
            ex["ik"] += 1
            continue
        q0, v0 = est.p, _body(est.pdot, float(est.p[THETA]))
        rows = []
        for j, tj in zip(js, t):
            f = k + int(j)
            if f >= N:
                ex["horizon end"] += 1
                continue
            if miss[f]:
                ex["horizon untracked"] += 1
                continue
            if inv[f]:
                ex["horizon glitch"] += 1
                continue
            if (tr.segment[f] != tr.segment[k]).any():
                ex["horizon restart"] += 1
                continue
            q = q_at(f)
            if q is None:
                ex["horizon ik"] += 1
                continue
            dq = q - q0
            dq[THETA] = (dq[THETA] + math.pi) % (2.0 * math.pi) - math.pi
            dq = _body(dq, float(q0[THETA]))
            rows.append(2.0 * (dq - v0 * tj) / (tj * tj))
        if not rows:
            ex["no horizon"] += 1
            continue
        r = np.array(rows)
        V.append(v0)
        UP.append(r.max(axis=0))
        DN.append(r.min(axis=0))
    if not V:
        z = np.zeros((0, N_DOF))
        return z, z, z, ex
    return np.array(V), np.array(UP), np.array(DN), ex


def _q(x: np.ndarray, q: float) -> float:
    x = x[np.isfinite(x)]
    return float(np.quantile(x, q)) if x.size else 0.0


def _joint_bounds(V: np.ndarray, UP: np.ndarray, DN: np.ndarray, cols: list[int], q: float, margin: float
                  ) -> dict[str, float]:
    """margin × the signed quantiles of the pooled columns ``cols`` (velocities: ``1 - q`` and
    ``q`` of the estimates; accelerations: ``q`` of the upward needs, ``1 - q`` of the downward
    ones), widened to contain 0; ``acc_shape_*`` without the margin; raw absolute maxima."""
    v, up, dn = V[:, cols].reshape(-1), UP[:, cols].reshape(-1), DN[:, cols].reshape(-1)
    amax, amin = max(_q(up, q), 0.0), min(_q(dn, 1.0 - q), 0.0)
    return {
        "vel_min": margin * min(_q(v, 1.0 - q), 0.0), "vel_max": margin * max(_q(v, q), 0.0),
        "acc_min": margin * amin, "acc_max": margin * amax, "acc_shape_min": amin, "acc_shape_max": amax,
        "vel_abs_max": float(np.abs(v).max()) if v.size else 0.0,
        "acc_abs_max": float(max(np.abs(up).max(), np.abs(dn).max())) if up.size else 0.0,
    }


def _read(f: Path, cfg: FitConfig) -> Recording:
    from safe_traj.analysis.conformance import truncate_report

    rec = read_recording(f, bvh_scale=cfg.bvh_scale)
    if cfg.max_frames is not None and rec.n_frames > cfg.max_frames:
        n = int(cfg.max_frames)
        rec = Recording(rec.times[:n], rec.points[:n], rec.valid[:n], rec.frame_rate, rec.source,
                        truncate_report(rec, n))
    return rec


def fit_recordings(paths: Sequence[str | Path], cfg: FitConfig | None = None) -> FitResult:
    """Fit every predictor's bounds from the recordings found under ``paths`` (module docstring)."""
    cfg = cfg or FitConfig()
    files = find_recordings(paths)
    base = CartesianParameters.pereira2017()
    acc_need: list[list[np.ndarray]] = [[] for _ in POINTS]
    spd_need: list[list[np.ndarray]] = [[] for _ in POINTS]
    excluded: dict[str, dict[str, int]] = {"frames": {}, "horizon": {}}
    jex: dict[str, int] = {}
    jv, jup, jdn = [], [], []
    used: list[str] = []
    recs: list[Recording] = []
    glitches = 0
    tracks: list[PointTrack] = []
    for f in files:
        rec = _read(f, cfg)
        recs.append(rec)
        tracks.append(filter_recording(rec, cfg.kalman))
        glitches += int((rec.report.glitch | rec.report.steps).sum())
        used.append(str(f))
    # position floor: the recordings' own sample-vs-estimate error at one frame (module docstring)
    e1 = np.concatenate([one_frame_residuals(r, t, base.velocity_error_bound).reshape(-1)
                         for r, t in zip(recs, tracks)])
    e1 = e1[np.isfinite(e1)]
    floor_q = float(np.quantile(e1, cfg.quantile)) if e1.size else 0.0
    dy_floor = max(base.position_error_bound, cfg.margin * floor_q) if cfg.fit_position_floor else base.position_error_bound
    for rec, tr in zip(recs, tracks):
        a, v, ok, ex = cartesian_needs(rec, tr, cfg.horizon, dy_floor, base.velocity_error_bound)
        for key in ex:
            for r, n in ex[key].items():
                excluded[key][r] = excluded[key].get(r, 0) + n
        for i in range(N_POINTS):
            acc_need[i].append(a[ok[:, i], i])
            spd_need[i].append(v[ok[:, i], i])
        if cfg.joint:
            V, U, D, e = joint_needs(rec, tr, cfg.joint_stride, cfg.joint_min_horizon, cfg.horizon)
            jv.append(V)
            jup.append(U)
            jdn.append(D)
            for r, n in e.items():
                jex[r] = jex.get(r, 0) + n
    q = cfg.quantile
    sq, aq, smax, amax, ns = {}, {}, {}, {}, {}
    lims = {}
    mate = {**PAIRED_POINTS, **{v: k for k, v in PAIRED_POINTS.items()}}
    for i, p in enumerate(POINTS):
        group = [i] + ([POINTS.index(mate[p])] if p in mate and cfg.pool_left_right else [])
        s = np.concatenate([x for g in group for x in spd_need[g]])
        a = np.concatenate([x for g in group for x in acc_need[g]])
        if s.size == 0:
            raise ConfigurationError(f"no usable samples of point {p!r} in {len(files)} recordings")
        sq[p], aq[p] = float(np.quantile(s, q)), float(np.quantile(a, q))
        smax[p], amax[p] = float(s.max()), float(a.max())
        ns[p] = int(s.size)
        lims[p] = PointLimits(cfg.margin * sq[p], cfg.margin * aq[p])
    params = base._replace(**lims, position_error_bound=dy_floor, source=f"safe-traj fit: needed bounds, q={q}, margin={cfg.margin}, "
                                          f"{len(used)} recordings")
    res = FitResult(cfg, params, sq, aq, smax, amax, ns, used, excluded=excluded, glitch_samples=glitches,
                    joint_excluded=jex, position_floor_quantile=floor_q)
    if cfg.joint and jv:
        V, U, D = np.concatenate(jv), np.concatenate(jup), np.concatenate(jdn)
        res.joint_samples = int(V.shape[0])
        if res.joint_samples:
            res.joint = {name: _joint_bounds(V, U, D, list(d), q, cfg.margin) for name, d in ARM_DOFS.items()}
            dofs = {}
            for i, name in enumerate(DOF_NAMES):
                arm = next((a for a, d in ARM_DOFS.items() if i in d), None)
                dofs[name] = dict(res.joint[arm]) if arm else _joint_bounds(V, U, D, [i], q, cfg.margin)
            res.dofs = dofs
            w = np.hypot(np.maximum(U[:, THETA], -D[:, THETA]), np.maximum(U[:, RHO], -D[:, RHO]))
            res.frame_angular_acc = cfg.margin * _q(w, q)
            if cfg.calibrate:
                res.calibration = _calibrate(recs, res, cfg)
                s = res.calibration["scale"]
                for b in res.dofs.values():
                    b["acc_min"] = cfg.margin * s * b["acc_shape_min"]
                    b["acc_max"] = cfg.margin * s * b["acc_shape_max"]
    return res


def _ragaglia_params(dofs: dict[str, dict[str, float]], scale: float, margin: float) -> Any:
    """:class:`RagagliaParams` with Table 1's positions and coupling, the fitted velocity bounds
    and ``margin × scale ×`` the stage-1 acceleration shape."""
    from safe_traj.human.limits import HumanLimits
    from safe_traj.human.occupancy.ragaglia import RagagliaParams

    lim = HumanLimits.ragaglia2018()
    ch = {n: replace(getattr(lim, n), vel_min=b["vel_min"], vel_max=b["vel_max"],
                     acc_min=margin * scale * b["acc_shape_min"], acc_max=margin * scale * b["acc_shape_max"])
          for n, b in dofs.items()}
    return RagagliaParams(limits=lim.replace(**ch))


def _calibrate(recs: Sequence[Recording], res: FitResult, cfg: FitConfig) -> dict[str, Any]:
    """Stage 2 of the ``ragaglia`` fit (module docstring): the smallest factor ``s`` in
    ``calibration_range`` (bisection in log s, ``calibration_steps`` evaluations after the two
    ends) whose predictor (margin 1, i.e. ``s × shape``) contains at least a fraction ``quantile``
    of the training frames at every calibration interval (own-set strict check)."""
    from safe_traj.analysis.conformance import ConformanceConfig, check_recording

    assert res.dofs is not None
    steps: list[tuple[float, float]] = []

    def frac(s: float) -> float:
        c = ConformanceConfig(models=("ragaglia",), intervals=cfg.calibration_intervals, cartesian=res.params,
                              ragaglia=_ragaglia_params(res.dofs, s, 1.0), kalman=cfg.kalman,
                              expensive_stride=cfg.calibration_stride, volume_stride=10**9, volume_samples=16,
                              baseline=False)
        checked = np.zeros(len(cfg.calibration_intervals))
        inside = np.zeros(len(cfg.calibration_intervals))
        for i, rec in enumerate(recs):
            rr = check_recording(rec, c, i)
            for ii in range(len(cfg.calibration_intervals)):
                tl = rr.tallies[("ragaglia", ii)]
                checked[ii] += tl.frames_checked
                inside[ii] += tl.frames_contained_strict
        f = float(np.min(np.where(checked > 0, inside / np.maximum(checked, 1), 1.0)))
        steps.append((s, f))
        return f

    lo, hi = cfg.calibration_range
    target = cfg.quantile
    if frac(lo) >= target:
        s, reached = lo, True
    elif frac(hi) < target:
        s, reached = hi, False
    else:
        reached = True
        for _ in range(int(cfg.calibration_steps)):
            mid = math.sqrt(lo * hi)
            if frac(mid) >= target:
                hi = mid
            else:
                lo = mid
        s = hi
    fs = dict(steps)
    return {"scale": float(s), "fraction": float(fs.get(s, float("nan"))), "target": target, "reached": reached,
            "stride": int(cfg.calibration_stride), "steps": [list(x) for x in steps]}


def preset_toml(res: FitResult) -> str:
    """The preset TOML: ``[cartesian]`` (loaded by ``CartesianParameters.from_toml``),
    ``[ragaglia.<dof>]``, ``[joint_space]`` and ``[fit]`` (how it was made: quantiles, maxima,
    exclusions per reason, the calibration)."""
    c = res.config
    out = ["# Written by `safe-traj fit`. Bounds = margin x quantile of the bound each frame NEEDS for its",
           f"# predicted set to contain the recorded future up to {c.horizon} s (q = {c.quantile}, margin = {c.margin});",
           "# ragaglia accelerations calibrated on the training frames (see [fit.calibration]). They describe",
           "# the recorded tasks only (not reflex or sport motion).", "", res.params.to_toml()]
    out += ["[fit]", 'method = "needed-for-containment"', f"quantile = {c.quantile!r}", f"margin = {c.margin!r}",
            f"horizon_s = {c.horizon!r}", f"joint_min_horizon_s = {c.joint_min_horizon!r}",
            f"recordings = {json.dumps(res.recordings)}", f"joint_samples = {res.joint_samples}",
            f"glitch_samples_in_recordings = {res.glitch_samples}",
            f"position_floor_quantile_m = {res.position_floor_quantile!r}",
            f"pool_left_right = {str(c.pool_left_right).lower()}", ""]
    out += ["[fit.excluded.frames]  # point-frames whose estimate was not used"]
    out += [f"{json.dumps(k)} = {v}" for k, v in res.excluded.get("frames", {}).items()] + [""]
    out += ["[fit.excluded.horizon]  # horizon samples (frame, point, j) not used"]
    out += [f"{json.dumps(k)} = {v}" for k, v in res.excluded.get("horizon", {}).items()] + [""]
    if res.joint_excluded:
        out += ["[fit.excluded.joint]  # joint-fit frames / horizon samples not used"]
        out += [f"{json.dumps(k)} = {v}" for k, v in res.joint_excluded.items()] + [""]
    if res.calibration:
        cal = res.calibration
        out += ["[fit.calibration]", f"scale = {cal['scale']!r}", f"training_fraction = {cal['fraction']!r}",
                f"target = {cal['target']!r}", f"reached = {str(cal['reached']).lower()}",
                f"stride = {cal['stride']}", f"steps = {json.dumps(cal['steps'])}", ""]
    for p in POINTS:
        out += [f"[fit.points.{p}]", f"samples = {res.samples[p]}",
                f"speed_quantile = {res.speed_quantile[p]!r}", f"speed_max = {res.speed_max[p]!r}",
                f"accel_quantile = {res.accel_quantile[p]!r}", f"accel_max = {res.accel_max[p]!r}", ""]
    if res.dofs:
        out += ["# Ragaglia's human model: velocity/acceleration bounds per DOF (x, y body frame, m/s;",
                "# angles rad/s); positions and the shoulder coupling stay Table 1's."]
        for name, b in res.dofs.items():
            out += [f"[ragaglia.{name}]"] + [f"{k} = {b[k]!r}" for k in ("vel_min", "vel_max", "acc_min", "acc_max")]
            out += [f"# shape (stage 1, before calibration and margin) acc [{b['acc_shape_min']:.4g}, "
                    f"{b['acc_shape_max']:.4g}]; raw |vel| max {b['vel_abs_max']:.4g}, |acc need| max {b['acc_abs_max']:.4g}", ""]
    if res.joint:
        sh = max(res.params.r_shoulder.a_max, res.params.l_shoulder.a_max)
        out += ["[joint_space]", f"shoulder_acc_max = {sh!r}"]
        if res.frame_angular_acc is not None:
            out.append(f"frame_angular_acc_max = {res.frame_angular_acc!r}")
        out.append("")
        for name, b in res.joint.items():
            out += [f"[joint_space.{name}]"] + [f"{k} = {b[k]!r}" for k in ("vel_min", "vel_max", "acc_min", "acc_max")]
            out += [f"# raw |vel| max {b['vel_abs_max']:.4g}, |acc need| max {b['acc_abs_max']:.4g}", ""]
    return "\n".join(out)


def write_preset(res: FitResult, path: str | Path) -> Path:
    """Write :func:`preset_toml` atomically to ``path``."""
    from safe_traj.atomic_file import write_text_atomic

    return write_text_atomic(path, preset_toml(res))


_ = DOF_NAMES  # DOF order documented in safe_traj.human.model


# ---------------------------------------------------------------------------- cross-validation


@dataclass
class CrossValidation:
    """Leave-one-task-category-out results: per left-out category, the conformance results on
    its recordings with the preset fitted on the other categories (``fitted``) and with the
    reference preset (``reference``), and the fitted presets."""

    categories: list[str]
    fitted: dict[str, Any]
    reference: dict[str, Any]
    presets: dict[str, FitResult]
    reference_name: str


def categories_of(files: Sequence[Path]) -> dict[str, list[Path]]:
    """Task category of each recording: its folder name (``CollaborativeLifting/3.csv``)."""
    out: dict[str, list[Path]] = {}
    for f in files:
        out.setdefault(Path(f).parent.name, []).append(Path(f))
    return out


def cross_validate(paths: Sequence[str | Path], conf_cfg: Any, fit_cfg: FitConfig | None = None,
                   workers: int = 1, show_progress: bool = False) -> CrossValidation:
    """For every task category: fit a preset on all other categories (``fit_cfg``), check the
    left-out category with it and with ``conf_cfg``'s own preset (the reference). Needs at
    least two categories."""
    from dataclasses import replace as _replace

    from safe_traj.analysis.conformance import run_conformance

    fit_cfg = fit_cfg or FitConfig()
    cats = categories_of(find_recordings(paths))
    if len(cats) < 2:
        raise ConfigurationError(f"cross-validation needs recordings in >= 2 task folders, got {sorted(cats)}")
    fitted, reference, presets = {}, {}, {}
    for c, files in cats.items():
        train = [f for k, fs in cats.items() if k != c for f in fs]
        res = fit_recordings(train, fit_cfg)
        presets[c] = res
        pre = _preset_from_fit(res, f"fitted without {c}")
        cfg = _replace(conf_cfg, cartesian=pre.cartesian, ragaglia=pre.ragaglia, joint_space=pre.joint_space,
                       preset_name=pre.name)
        fitted[c] = run_conformance(files, cfg, show_progress=show_progress, workers=workers)
        reference[c] = run_conformance(files, conf_cfg, show_progress=show_progress, workers=workers)
    return CrossValidation(sorted(cats), fitted, reference, presets, conf_cfg.preset_name)


def _preset_from_fit(res: FitResult, name: str) -> Preset:
    """The :class:`Preset` a fit result's TOML would load (same code path: through the text)."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "preset.toml"
        p.write_text(preset_toml(res), encoding="utf-8")
        pre = load_preset(p)
    return Preset(pre.cartesian._replace(source=name), pre.ragaglia, pre.joint_space, name)


def cross_validation_markdown(cv: CrossValidation) -> str:
    """Per left-out category and model: own-set (strict) and paper-style containment and the
    mean whole-body volume, fitted preset vs reference, at every interval."""
    out = ["# Cross-validation: leave one task category out", "",
           f"Each category is checked with a preset fitted on the others (q = {next(iter(cv.presets.values())).config.quantile}, "
           f"margin = {next(iter(cv.presets.values())).config.margin}) and with `{cv.reference_name}`. "
           "Cells: own-set strict % / paper-style % / mean volume m³ (both arms, whole body), fitted -> reference.", ""]
    for c in cv.categories:
        fr, rr = cv.fitted[c], cv.reference[c]
        t1f, t1r = fr.table1(), rr.table1()
        t2f, t2r = {(r["model"], r["t_b_ms"]): r for r in fr.table2()}, {(r["model"], r["t_b_ms"]): r for r in rr.table2()}
        ivs = [(round(a * 1000, 1), round(b * 1000, 1)) for a, b in fr.config.intervals]
        out += [f"## left out: {c} ({len(fr.recordings)} recordings)", "",
                "| model | " + " | ".join(f"[{a}, {b}] ms" for a, b in ivs) + " |", "|---|" + "---|" * len(ivs)]
        for m in [m for m in fr.models() if m not in ("cs", "still")]:
            cells = []
            for a, b in ivs:
                f = next(x for x in t1f if x["model"] == m and (x["t_a_ms"], x["t_b_ms"]) == (a, b))
                r = next(x for x in t1r if x["model"] == m and (x["t_a_ms"], x["t_b_ms"]) == (a, b))
                vf, vr = t2f.get((m, b), {}), t2r.get((m, b), {})
                cells.append(f"{100 * f['fraction_contained_strict']:.2f} -> {100 * r['fraction_contained_strict']:.2f} / "
                             f"{100 * f['fraction_contained']:.2f} -> {100 * r['fraction_contained']:.2f} / "
                             f"{vf.get('mean_volume_arms_m3', float('nan')):.3g}, {vf.get('mean_volume_body_m3', float('nan')):.3g}"
                             f" -> {vr.get('mean_volume_arms_m3', float('nan')):.3g}, {vr.get('mean_volume_body_m3', float('nan')):.3g}")
            out.append(f"| {m} | " + " | ".join(cells) + " |")
        out.append("")
    out += ["Fitted bounds per left-out category (wrist v_max m/s, a_max m/s²; position floor δy mm; ragaglia "
            "calibration factor s and r4 acc_max rad/s², Table 1: 0.471): "
            + "; ".join(f"{c}: {p.params.r_wrist.v_max:.2f}, {p.params.r_wrist.a_max:.1f}, "
                        f"{1000 * p.params.position_error_bound:.1f}"
                        + (f", s = {p.calibration['scale']:.3g}" if p.calibration else "")
                        + (f", {p.dofs['r4']['acc_max']:.2f}" if p.dofs else "") for c, p in cv.presets.items())]
    return "\n".join(out) + "\n"
