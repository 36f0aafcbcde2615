"""Reachset conformance checking on recorded motion (Pereira & Althoff section IV, Tables I-II).

For every recording: read it (missing samples and glitches detected, never used), estimate the
point states at every frame with the causal per-point Kalman filter
(:mod:`safe_traj.human.estimation_offline`), predict each model's occupancy for each interval
``[t_a, t_b]`` (absolute times after the frame), and check that the *recorded* skeleton points
of every later frame whose time offset lies in ``[t_a, t_b]`` are inside the union of the
model's volumes (Pereira checks the markers at ``t_f = t_b``; at 100 Hz not every ``t_b`` is a
whole number of frames, so every recorded frame in the interval is checked, which includes
``t_f`` whenever it is one). A frame is *contained* when all its checked points are inside;
a recording is *accounted for* when all its checked frames are. Two checks are reported: the
paper's (points inside the body volumes, which include the body thickness: arm 0.1 m, hand
0.205 m) and a strict one (points inside the volumes shrunk by that thickness, i.e. each
skeleton point inside the motion model's own reachable set). Pairs (frame, later frame) are
only checked when both are usable and no point lost tracking or jumped (a reported
discontinuity) in between.

Models: ``acc``, ``vel``, ``pos`` (Cartesian, batched), ``iso`` (ISO 13855), ``ragaglia``,
``ragaglia_pos`` and ``js`` (joint state from the closed-form IK of the filtered points and
``pdot = J⁺ ẋ`` as in Pereira's appendix, with one rigid model per recording (median IK
dimensions) whose FK residual is added to the estimate's error bounds; evaluated on every
``expensive_stride``-th frame).
``cs`` is reported when acc, vel and pos are all run: Pereira's CS approach, accounted for only
when every one of the three contains the points.

Table II: mean union volume (m³) per interval and model over every ``volume_stride``-th usable
frame, by Monte Carlo with a Hoeffding bound (:mod:`safe_traj.human.occupancy.measure`), for
both arms (as the paper) and for the whole body.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from safe_traj.atomic_file import atomic_path, write_text_atomic

from safe_traj.errors import ConfigurationError, SafeTrajError
from safe_traj.geometry.distance import point_hull_distance
from safe_traj.geometry.exact import points_segments_distance as _seg_dist
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.estimation_offline import KalmanParameters, PointTrack, filter_recording
from safe_traj.human.model import N_DOF, N_POINTS, HumanDimensions, HumanModel, inverse_kinematics
from safe_traj.human.occupancy.cartesian import PARTS, CartesianParameters, CartesianPredictor
from safe_traj.human.occupancy.iso13855 import Iso13855Predictor
from safe_traj.human.occupancy.measure import (
    hoeffding_half_width, points_in_volume, union_volume, union_volume_arrays,
)
from safe_traj.human.recordings import Recording, find_recordings, read_recording
from safe_traj.human.state import HumanEstimate

__all__ = [
    "PAPER_INTERVALS_MS", "T_S", "ConformanceConfig", "ConformanceResult", "run_conformance",
    "write_outputs", "available_models",
]

#: Pereira & Althoff Tables I/II prediction intervals, ms
PAPER_INTERVALS_MS: tuple[tuple[float, float], ...] = ((8.3, 16.7), (25.0, 33.3), (41.7, 50.0), (58.3, 66.7))
#: the controller's stopping horizon T_s (s) for the extra interval [0, T_s]
T_S = 0.377
CARTESIAN = ("acc", "vel", "pos", "iso")
EXPENSIVE = ("ragaglia", "ragaglia_pos", "js")
ARM_PARTS = tuple(p for p in PARTS if p not in ("head", "thorax"))


@dataclass(frozen=True)
class ConformanceConfig:
    """What to check. ``intervals`` in s (absolute, after the estimate); strides in frames."""

    models: tuple[str, ...] = ("acc", "vel", "pos", "iso")
    intervals: tuple[tuple[float, float], ...] = tuple((a / 1000, b / 1000) for a, b in PAPER_INTERVALS_MS) + ((0.0, T_S),)
    cartesian: CartesianParameters = field(default_factory=CartesianParameters.pereira2017)
    kalman: KalmanParameters = field(default_factory=KalmanParameters)
    expensive_stride: int = 10
    volume_stride: int = 50
    volume_samples: int = 20_000
    volume_confidence: float = 0.99
    max_frames: int | None = None
    seed: int = 0

    def __post_init__(self) -> None:
        for a, b in self.intervals:
            if not (0.0 <= a <= b and math.isfinite(b)):
                raise ConfigurationError(f"interval [{a}, {b}] s must satisfy 0 <= t_a <= t_b")
        for n in ("expensive_stride", "volume_stride", "volume_samples"):
            if int(getattr(self, n)) < 1:
                raise ConfigurationError(f"{n} must be >= 1, got {getattr(self, n)!r}")
        if not self.models:
            raise ConfigurationError("no models selected")


def available_models() -> dict[str, str | None]:
    """Model name -> None if available, else the reason it is not."""
    out: dict[str, str | None] = {m: None for m in CARTESIAN}
    for name, mod, attr in (("ragaglia", "ragaglia", "ragaglia_predictor"),
                            ("ragaglia_pos", "ragaglia", "ragaglia_predictor"),
                            ("js", "joint_space", "JointSpacePredictor")):
        try:
            m = __import__(f"safe_traj.human.occupancy.{mod}", fromlist=[attr])
            getattr(m, attr)
            out[name] = None
        except (ImportError, AttributeError) as exc:
            out[name] = f"{type(exc).__name__}: {exc}"
    return out


def _make_expensive(name: str) -> Any:
    if name in ("ragaglia", "ragaglia_pos"):
        from safe_traj.human.occupancy.ragaglia import ragaglia_predictor

        return ragaglia_predictor(velocity_only=name == "ragaglia_pos")
    from safe_traj.human.occupancy.joint_space import JointSpacePredictor

    return JointSpacePredictor()


# ---------------------------------------------------------------------------- containment

_TH = PARTS.index("thorax")
_EDGES = [(i, j) for i in range(4) for j in range(i + 1, 4)]


def contained_arrays(verts: np.ndarray, radii: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Point-in-union for the Cartesian arrays layout.

    ``verts (K, 8, 4, 3)``, ``radii (K, 8)``, ``pts (K, P, 3)`` -> ``(inside (K, P), excess (K, P))``
    where ``excess`` (m) is how far outside the nearest part the point is (<= 0 inside; for the
    thorax measured to its vertex-edge capsules, an upper bound, refined exactly when needed).
    """
    caps = [k for k in range(verts.shape[1]) if k != _TH]
    a = verts[:, caps, 0][:, None]  # (K, 1, C, 3)
    b = verts[:, caps, 1][:, None]
    d = _seg_dist(pts[:, :, None, :], a, b) - radii[:, None, caps]  # (K, P, C)
    ex = d.min(axis=2)
    tv = verts[:, _TH]  # (K, 4, 3)
    de = np.stack([_seg_dist(pts, tv[:, None, i], tv[:, None, j]) for i, j in _EDGES], axis=2).min(axis=2)
    ex = np.minimum(ex, de - radii[:, None, _TH])
    # exact hull test for the few points outside every capsule and thorax edge
    for k, p in zip(*np.nonzero(ex > 1e-12)):
        dh = float(point_hull_distance(pts[k, p][None], tv[k])[0]) - radii[k, _TH]
        ex[k, p] = min(ex[k, p], dh)
    return ex <= 1e-12, ex


def contained_volumes(vols: Sequence[SweptVolume], pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Point-in-union for a list of volumes; ``pts (P, 3)`` -> ``(inside (P,), excess (P,) m)``
    (excess computed exactly only for points outside every volume; <= 0 otherwise)."""
    inside = np.zeros(len(pts), dtype=bool)
    for v in vols:
        rest = np.flatnonzero(~inside)
        if rest.size == 0:
            break
        inside[rest] = points_in_volume(pts[rest], v.vertices, v.radius)
    ex = np.zeros(len(pts))
    out = np.flatnonzero(~inside)
    if out.size:
        ex[out] = np.min([point_hull_distance(pts[out], v.vertices) - v.radius for v in vols], axis=0)
    return inside, ex


def _part_thickness(pred: Any, part: str) -> float:
    """Body thickness (m) a joint-space predictor adds around the skeleton of ``part``."""
    prm = pred.params
    if hasattr(prm, "radius"):  # Ragaglia: Table 2 radii
        return float(prm.radius(part))
    if part == "head":
        return float(prm.head_radius)
    if part == "thorax":
        return float(prm.thorax_radius)
    return float(prm.hand_radius if part.endswith("hand") else prm.arm_radius)


# ---------------------------------------------------------------------------- joint state


def joint_estimate(track: PointTrack, k: int, model: HumanModel, human_id: int = 0) -> HumanEstimate:
    """Joint state at frame ``k`` for the joint-space predictors: closed-form IK of the filtered
    points, ``pdot = J⁺ ẋ`` (Pereira appendix, least squares over all nine points)."""
    pts = track.positions[k]
    p, _ = inverse_kinematics(pts)
    J = model.point_jacobians(p).reshape(3 * N_POINTS, N_DOF)
    pdot = np.linalg.lstsq(J, track.velocities[k].reshape(-1), rcond=None)[0]
    # the rigid model with the recording's median dimensions does not reproduce the recorded
    # skeleton exactly: its residual is part of the position error the predictors must cover
    residual = np.linalg.norm(model.points(p) - pts, axis=1)
    vres = np.linalg.norm((J @ pdot).reshape(N_POINTS, 3) - track.velocities[k], axis=1)
    return HumanEstimate.from_joint_state(
        model, p, pdot, t=float(track.times[k]), human_id=human_id,
        position_error_bound=track.sigma * track.position_std[k] + residual,
        velocity_error_bound=track.sigma * track.velocity_std[k] + vres)


def _median_dimensions(track: PointTrack, usable: np.ndarray) -> HumanDimensions:
    idx = np.flatnonzero(usable)
    if idx.size == 0:
        return HumanDimensions.default()
    sel = idx[:: max(1, idx.size // 200)]
    vecs = []
    for k in sel:
        try:
            vecs.append(inverse_kinematics(track.positions[k])[1].as_vector())
        except SafeTrajError:
            continue
    return HumanDimensions.from_vector(np.median(vecs, axis=0)) if vecs else HumanDimensions.default()


# ---------------------------------------------------------------------------- per recording


@dataclass
class Tally:
    """Counts for one (model, interval) on one recording."""

    frames_checked: int = 0
    frames_contained: int = 0
    points_checked: int = 0
    points_outside: int = 0
    worst_excess: float = 0.0
    frames_contained_strict: int = 0
    points_outside_strict: int = 0
    worst_excess_strict: float = 0.0
    volume_sum_arms: float = 0.0
    volume_sum_body: float = 0.0
    volume_frames: int = 0
    volume_half_width: float = 0.0
    errors: int = 0


@dataclass
class RecordingResult:
    source: str
    n_frames: int
    n_usable: int
    data_quality: str
    tallies: dict[tuple[str, int], Tally]


def _pairs(track: PointTrack, valid: np.ndarray, frames: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """``(len(frames), len(offsets))``: the pair (k, k + j) can be checked -- the later frame
    exists, all its recorded points are valid, and every point's continuity id is unchanged
    (no lost tracking, no discontinuity in between)."""
    N = track.times.shape[0]
    f = frames[:, None] + offsets[None, :]
    inr = f < N
    fc = np.where(inr, f, frames[:, None])
    same = (track.segment[fc] == track.segment[frames][:, None]).all(axis=2)
    return inr & valid[fc].all(axis=2) & same


def _offsets(rate: float, t_a: float, t_b: float) -> np.ndarray:
    lo = math.ceil(t_a * rate - 1e-9)
    hi = math.floor(t_b * rate + 1e-9)
    return np.arange(lo, hi + 1)


def check_recording(rec: Recording, cfg: ConformanceConfig,
                    progress: Callable[[int], None] | None = None) -> RecordingResult:
    """All models and intervals on one recording (module docstring)."""
    if cfg.max_frames is not None and rec.n_frames > cfg.max_frames:
        from safe_traj.human.recordings.recording import Recording as _R

        rec = _R(rec.times[:cfg.max_frames], rec.points[:cfg.max_frames], rec.valid[:cfg.max_frames],
                 rec.frame_rate, rec.source, _truncate_report(rec, cfg.max_frames))
    track = filter_recording(rec, cfg.kalman)
    usable = track.frame_usable()
    frames = np.flatnonzero(usable)
    real = rec.points  # recorded (unfiltered) points are the ground truth being checked
    rng = np.random.default_rng(cfg.seed)
    tallies: dict[tuple[str, int], Tally] = {}
    cart = [m for m in cfg.models if m in CARTESIAN]
    preds: dict[str, CartesianPredictor] = {}
    for m in cart:
        preds[m] = Iso13855Predictor() if m == "iso" else CartesianPredictor(cfg.cartesian, models=(m,), name=m)
    exp = [m for m in cfg.models if m in EXPENSIVE]
    exp_preds = {m: _make_expensive(m) for m in exp}
    jmodel = HumanModel(_median_dimensions(track, usable)) if exp else None
    est_cache: dict[int, HumanEstimate | None] = {}
    for ii, (t_a, t_b) in enumerate(cfg.intervals):
        offs = _offsets(rec.frame_rate, t_a, t_b)
        if offs.size == 0 or frames.size == 0:
            for m in list(cart) + exp + (["cs"] if {"acc", "vel", "pos"} <= set(cart) else []):
                tallies[(m, ii)] = Tally()
            continue
        ok = _pairs(track, rec.valid, frames, offs)  # (F, J)
        has = ok.any(axis=1)
        vol_frames = frames[::cfg.volume_stride]
        cs_contained = cs_strict = None
        for m in cart:
            tl = tallies.setdefault((m, ii), Tally())
            out = preds[m].predict_arrays(track.positions[frames], track.velocities[frames], t_a, t_b,
                                          track.sigma * track.position_std[frames],
                                          track.sigma * track.velocity_std[frames])
            verts, radii = out[m]
            thick = preds[m].part_thickness  # body thickness per part (m)
            frame_ok = np.ones(frames.size, dtype=bool)
            frame_ok_s = np.ones(frames.size, dtype=bool)
            for jj, j in enumerate(offs):
                sel = np.flatnonzero(ok[:, jj])
                if sel.size == 0:
                    continue
                pts = real[frames[sel] + j]
                V = np.ascontiguousarray(verts[sel])
                Rr = np.ascontiguousarray(radii[sel])
                inside, ex = contained_arrays(V, Rr, pts)
                frame_ok[sel] &= inside.all(axis=1)
                tl.points_checked += inside.size
                tl.points_outside += int((~inside).sum())
                tl.worst_excess = max(tl.worst_excess, float(ex.max()))
                inside_s, ex_s = contained_arrays(V, np.maximum(Rr - thick, 0.0), pts)
                frame_ok_s[sel] &= inside_s.all(axis=1)
                tl.points_outside_strict += int((~inside_s).sum())
                tl.worst_excess_strict = max(tl.worst_excess_strict, float(ex_s.max()))
            tl.frames_checked += int(has.sum())
            tl.frames_contained += int((frame_ok & has).sum())
            tl.frames_contained_strict += int((frame_ok_s & has).sum())
            if m in ("acc", "vel", "pos"):
                cs_contained = frame_ok if cs_contained is None else cs_contained & frame_ok
                cs_strict = frame_ok_s if cs_strict is None else cs_strict & frame_ok_s
            # Table II volumes on a subsample
            vsel = np.searchsorted(frames, vol_frames)
            arm_idx = [PARTS.index(p) for p in ARM_PARTS]
            for k in vsel:
                vb, va = union_volume_arrays(verts[k], radii[k], cfg.volume_samples, cfg.volume_confidence, rng,
                                             subset=arm_idx)
                tl.volume_sum_arms += va.volume
                tl.volume_sum_body += vb.volume
                tl.volume_half_width = max(tl.volume_half_width, vb.half_width, va.half_width)
                tl.volume_frames += 1
            if progress:
                progress(1)
        if cs_contained is not None:
            tl = tallies.setdefault(("cs", ii), Tally())
            tl.frames_checked = int(has.sum())
            tl.frames_contained = int((cs_contained & has).sum())
            tl.frames_contained_strict = int((cs_strict & has).sum())
        for m in exp:
            tl = tallies.setdefault((m, ii), Tally())
            pred = exp_preds[m]
            sub = np.arange(0, frames.size, cfg.expensive_stride)
            for fi in sub:
                if not has[fi]:
                    continue
                k = int(frames[fi])
                if k not in est_cache:
                    try:
                        est_cache[k] = joint_estimate(track, k, jmodel)
                    except (SafeTrajError, np.linalg.LinAlgError, ValueError):
                        est_cache[k] = None
                est = est_cache[k]
                if est is None:
                    tl.errors += 1
                    continue
                try:
                    vols = pred.predict(est, t_a, t_b)
                except (SafeTrajError, ValueError, np.linalg.LinAlgError):
                    tl.errors += 1
                    continue
                js = offs[ok[fi]]
                pts = real[k + js].reshape(-1, 3)
                inside, ex = contained_volumes(vols, pts)
                tl.frames_checked += 1
                tl.frames_contained += int(inside.all())
                tl.points_checked += inside.size
                tl.points_outside += int((~inside).sum())
                tl.worst_excess = max(tl.worst_excess, float(ex.max()))
                shrunk = [SweptVolume(v.vertices, max(v.radius - _part_thickness(pred, v.part), 0.0)) for v in vols]
                inside_s, ex_s = contained_volumes(shrunk, pts)
                tl.frames_contained_strict += int(inside_s.all())
                tl.points_outside_strict += int((~inside_s).sum())
                tl.worst_excess_strict = max(tl.worst_excess_strict, float(ex_s.max()))
                if fi % max(cfg.volume_stride, cfg.expensive_stride) == 0:  # Table II subsample
                    arms = [i for i, v in enumerate(vols) if v.part in ARM_PARTS]
                    vb, va = union_volume(vols, cfg.volume_samples, cfg.volume_confidence, rng, subset=arms)
                    tl.volume_sum_arms += va.volume
                    tl.volume_sum_body += vb.volume
                    tl.volume_half_width = max(tl.volume_half_width, va.half_width, vb.half_width)
                    tl.volume_frames += 1
            if progress:
                progress(1)
    return RecordingResult(rec.source, rec.n_frames, int(usable.sum()), rec.report.summary(), tallies)


def _truncate_report(rec: Recording, n: int):
    from safe_traj.human.recordings.recording import GlitchReport

    r = rec.report
    return GlitchReport(r.missing[:n], r.glitch[:n], tuple(d for d in r.discontinuities if d[0] < n),
                        tuple(g for g in r.glitch_speeds if g[0] < n))


# ---------------------------------------------------------------------------- all recordings


@dataclass
class ConformanceResult:
    config: ConformanceConfig
    recordings: list[RecordingResult]
    unavailable: dict[str, str]
    failed: dict[str, str]

    def models(self) -> list[str]:
        seen: list[str] = []
        for r in self.recordings:
            for m, _ in r.tallies:
                if m not in seen:
                    seen.append(m)
        order = [m for m in (*self.config.models, "cs") if m in seen]
        return order

    def table1(self) -> list[dict[str, Any]]:
        rows = []
        for m in self.models():
            for ii, (t_a, t_b) in enumerate(self.config.intervals):
                ts = [r.tallies[(m, ii)] for r in self.recordings if (m, ii) in r.tallies]
                with_frames = [t for t in ts if t.frames_checked > 0]
                fc = sum(t.frames_checked for t in ts)
                fk = sum(t.frames_contained for t in ts)
                fs = sum(t.frames_contained_strict for t in ts)
                rows.append({
                    "model": m, "t_a_ms": round(t_a * 1000, 1), "t_b_ms": round(t_b * 1000, 1),
                    "recordings": len(with_frames),
                    "recordings_accounted": sum(t.frames_contained == t.frames_checked for t in with_frames),
                    "frames_checked": fc, "frames_contained": fk,
                    "fraction_contained": (fk / fc) if fc else float("nan"),
                    "points_outside": sum(t.points_outside for t in ts),
                    "worst_excess_m": max((t.worst_excess for t in ts), default=0.0),
                    "recordings_accounted_strict": sum(t.frames_contained_strict == t.frames_checked for t in with_frames),
                    "fraction_contained_strict": (fs / fc) if fc else float("nan"),
                    "points_outside_strict": sum(t.points_outside_strict for t in ts),
                    "worst_excess_strict_m": max((t.worst_excess_strict for t in ts), default=0.0),
                    "errors": sum(t.errors for t in ts),
                })
        return rows

    def table2(self) -> list[dict[str, Any]]:
        rows = []
        for m in self.models():
            if m == "cs":
                continue
            for ii, (t_a, t_b) in enumerate(self.config.intervals):
                ts = [r.tallies[(m, ii)] for r in self.recordings if (m, ii) in r.tallies]
                n = sum(t.volume_frames for t in ts)
                rows.append({
                    "model": m, "t_a_ms": round(t_a * 1000, 1), "t_b_ms": round(t_b * 1000, 1),
                    "frames": n,
                    "mean_volume_arms_m3": sum(t.volume_sum_arms for t in ts) / n if n else float("nan"),
                    "mean_volume_body_m3": sum(t.volume_sum_body for t in ts) / n if n else float("nan"),
                    "max_mc_half_width_m3": max((t.volume_half_width for t in ts), default=0.0),
                })
        return rows


def run_conformance(paths: Sequence[str | Path], cfg: ConformanceConfig, show_progress: bool = True) -> ConformanceResult:
    """Read, filter, predict and check every recording (module docstring)."""
    avail = available_models()
    unknown = [m for m in cfg.models if m not in avail]
    if unknown:
        raise ConfigurationError(f"unknown models {unknown} (known: {sorted(avail)})")
    unavailable = {m: str(avail[m]) for m in cfg.models if avail[m] is not None}
    models = tuple(m for m in cfg.models if avail[m] is None)
    if not models:
        raise ConfigurationError(f"none of the selected models is available: {unavailable}")
    run_cfg = ConformanceConfig(**{**cfg.__dict__, "models": models})
    files = find_recordings(paths)
    steps = len(files) * len(run_cfg.intervals) * len(models)
    bar = None
    if show_progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=steps, unit="check", desc="conformance")
        except ImportError:  # progress is optional
            bar = None
    results: list[RecordingResult] = []
    failed: dict[str, str] = {}
    for f in files:
        if bar is not None:
            bar.set_postfix_str(f"{f.parent.name}/{f.name}")
        try:
            rec = read_recording(f)
        except ConfigurationError as exc:
            failed[str(f)] = str(exc)
            if bar is not None:
                bar.update(len(run_cfg.intervals) * len(models))
            continue
        results.append(check_recording(rec, run_cfg, bar.update if bar is not None else None))
    if bar is not None:
        bar.close()
    return ConformanceResult(run_cfg, results, unavailable, failed)


# ---------------------------------------------------------------------------- outputs


def _atomic_write(path: Path, text: str) -> None:
    write_text_atomic(path, text)


def _csv(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return ""
    keys = list(rows[0])
    lines = [",".join(keys)]
    for r in rows:
        lines.append(",".join(f"{r[k]:.6g}" if isinstance(r[k], float) else str(r[k]) for k in keys))
    return "\n".join(lines) + "\n"


def _intervals_label(t_a: float, t_b: float) -> str:
    return f"[{t_a:.1f}, {t_b:.1f}]"


def table1_markdown(res: ConformanceResult) -> str:
    rows = res.table1()
    ivs = sorted({(r["t_a_ms"], r["t_b_ms"]) for r in rows})
    out = ["# Table I: conformance (recordings fully accounted for; fraction of frames contained)", "",
           "| model | " + " | ".join(f"{_intervals_label(a, b)} ms" for a, b in ivs) + " |",
           "|---|" + "---|" * len(ivs)]
    for m in res.models():
        cells = []
        for a, b in ivs:
            r = next(x for x in rows if x["model"] == m and (x["t_a_ms"], x["t_b_ms"]) == (a, b))
            frac = r["fraction_contained"]
            cells.append(f"{r['recordings_accounted']}/{r['recordings']} rec, "
                         + (f"{100 * frac:.3f} % of {r['frames_checked']} frames" if r["frames_checked"] else "no frames")
                         + (f", worst {1000 * r['worst_excess_m']:.0f} mm outside" if r["points_outside"] else ""))
        out.append(f"| {m} | " + " | ".join(cells) + " |")
    out += ["", "## Strict: skeleton points inside the volumes shrunk by the body thickness", "",
            "(each point against the motion model's own reachable set; the table above, like Pereira, lets a",
            "point lie anywhere in the inflated body volumes, which hides up to the arm/hand radius of error)", "",
            "| model | " + " | ".join(f"{_intervals_label(a, b)} ms" for a, b in ivs) + " |",
            "|---|" + "---|" * len(ivs)]
    for m in res.models():
        cells = []
        for a, b in ivs:
            r = next(x for x in rows if x["model"] == m and (x["t_a_ms"], x["t_b_ms"]) == (a, b))
            frac = r["fraction_contained_strict"]
            cells.append(f"{r['recordings_accounted_strict']}/{r['recordings']} rec, "
                         + (f"{100 * frac:.3f} %" if r["frames_checked"] else "no frames")
                         + (f", worst {1000 * r['worst_excess_strict_m']:.0f} mm outside"
                            if r["points_outside_strict"] else ""))
        out.append(f"| {m} | " + " | ".join(cells) + " |")
    if res.unavailable:
        out += ["", "Unavailable models: " + "; ".join(f"{k}: {v}" for k, v in res.unavailable.items())]
    if res.failed:
        out += ["", "Recordings that could not be read: " + "; ".join(f"{k}: {v}" for k, v in res.failed.items())]
    out += ["", "Data quality per recording:", ""] + [f"- `{r.source}`: {r.data_quality}; {r.n_usable} usable frames"
                                                     for r in res.recordings]
    return "\n".join(out) + "\n"


def table2_markdown(res: ConformanceResult) -> str:
    rows = res.table2()
    ivs = sorted({(r["t_a_ms"], r["t_b_ms"]) for r in rows})
    models = [m for m in res.models() if m != "cs"]
    hw = max((r["max_mc_half_width_m3"] for r in rows), default=0.0)
    out = ["# Table II: mean occupancy volume (m³), both arms / whole body", "",
           f"Monte Carlo, {res.config.volume_samples} samples per frame; each frame's estimate is within "
           f"{100 * hoeffding_half_width(res.config.volume_samples, res.config.volume_confidence):.2f} % of its "
           f"bounding box (at most {hw:.4f} m³) with probability {res.config.volume_confidence} (Hoeffding); "
           "the means average many such frames.", "",
           "| interval (ms) | " + " | ".join(models) + " |", "|---|" + "---|" * len(models)]
    for a, b in ivs:
        cells = []
        for m in models:
            r = next(x for x in rows if x["model"] == m and (x["t_a_ms"], x["t_b_ms"]) == (a, b))
            cells.append(f"{r['mean_volume_arms_m3']:.3f} / {r['mean_volume_body_m3']:.3f}" if r["frames"] else "n/a")
        out.append(f"| {_intervals_label(a, b)} | " + " | ".join(cells) + " |")
    return "\n".join(out) + "\n"


def plot(res: ConformanceResult, path: Path) -> None:
    """Containment and volume against the horizon ``t_b`` per model (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t1, t2 = res.table1(), res.table2()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for m in res.models():
        pts = sorted((r["t_b_ms"], r["fraction_contained"]) for r in t1 if r["model"] == m and r["frames_checked"])
        if pts:
            ax1.plot(*zip(*pts), marker="o", label=m)
        vs = sorted((r["t_b_ms"], r["mean_volume_arms_m3"]) for r in t2 if r["model"] == m and r["frames"])
        if vs:
            ax2.plot(*zip(*vs), marker="o", label=m)
    ax1.set_xlabel("t_b (ms)")
    ax1.set_ylabel("fraction of frames contained")
    ax1.set_xscale("log")
    ax1.grid(True, alpha=0.3)
    ax1.legend()
    ax2.set_xlabel("t_b (ms)")
    ax2.set_ylabel("mean volume, both arms (m³)")
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.grid(True, alpha=0.3)
    fig.tight_layout()
    try:
        with atomic_path(path, suffix=".png") as tmp:
            fig.savefig(tmp, dpi=120)
    finally:
        plt.close(fig)


def write_outputs(res: ConformanceResult, out_dir: Path, make_plot: bool = True) -> dict[str, Path]:
    """Table I/II as CSV and Markdown, ``summary.json`` and ``conformance.png`` in ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    files = {
        "table1_csv": out_dir / "table1.csv", "table1_md": out_dir / "table1.md",
        "table2_csv": out_dir / "table2.csv", "table2_md": out_dir / "table2.md",
        "summary": out_dir / "summary.json",
    }
    _atomic_write(files["table1_csv"], _csv(res.table1()))
    _atomic_write(files["table2_csv"], _csv(res.table2()))
    _atomic_write(files["table1_md"], table1_markdown(res))
    _atomic_write(files["table2_md"], table2_markdown(res))
    summary = {
        "models": res.models(), "intervals_s": [list(i) for i in res.config.intervals],
        "cartesian_preset": res.config.cartesian.source, "unavailable": res.unavailable, "failed": res.failed,
        "recordings": [{"source": r.source, "frames": r.n_frames, "usable": r.n_usable, "quality": r.data_quality}
                       for r in res.recordings],
        "table1": res.table1(), "table2": res.table2(),
        "volume_error": {"samples": res.config.volume_samples, "confidence": res.config.volume_confidence,
                         "relative_half_width_of_box": hoeffding_half_width(res.config.volume_samples,
                                                                            res.config.volume_confidence)},
    }
    _atomic_write(files["summary"], json.dumps(summary, indent=2, default=float) + "\n")
    if make_plot:
        files["plot"] = out_dir / "conformance.png"
        plot(res, files["plot"])
    return files
