"""Reachset conformance checking on recorded motion (Pereira & Althoff section V, Tables I-II).

For every recording: read it (missing samples, glitches and steps detected, never used),
estimate the point states at every frame with the causal per-point Kalman filter
(:mod:`safe_traj.human.estimation_offline`), predict each model's occupancy for each interval
``[t_a, t_b]`` (absolute times after the frame) and check the *recorded* skeleton points at
the interval's check times against it.

Check times (independent of the frame rate). The interval's two edges ``t_a`` and ``t_b``
themselves and every recorded frame strictly inside. An edge that is not a frame time is
checked at the position linearly interpolated between the two frames around it (both must be
usable). Between two frames ``dt`` apart a motion with acceleration at most ``a`` deviates from
that chord by at most ``a dt² / 8`` (0.6 mm at 100 Hz for 50 m/s², below the 2 mm measurement
floor δy of the predictions), so the interpolated point is the recorded motion at that time up
to the data's own error. At 120 Hz the [25, 33.3] ms interval, which holds no frame time
strictly inside, is checked at its two (interpolated) edges instead of printing "n/a"; at
100 Hz Pereira's ``t_f = t_b`` is checked exactly as the paper does, interpolated when ``t_b``
is not a whole number of frames.

A frame is *checked* for an interval when it and every frame its check times use are usable
and no point lost tracking or jumped in between; otherwise it is *excluded* and counted with
the first reason that applies (tables "Exclusions"): ``untracked`` (a point missing at the
frame), ``glitch`` (a point glitched, after a fast jump or after a neighbour-inconsistent step), ``warm-up`` (the filter
restarted less than ``warmup`` frames ago), ``later untracked`` / ``later glitch`` (at a frame
of the check times), ``restart`` (tracking restarted between the frame and a check time),
``end`` (the interval reaches past the recording), for the joint-space models ``stride`` (not
in the evaluated subsample), ``ik`` (the closed-form IK failed, e.g. the hip below the world
origin: ``hip_height`` must be > 0) and ``error`` (the predictor raised).

Three containment checks, per frame (contained when all its points at all check times are):

- **own set (strict, the main result)**: every skeleton point inside the volume of EACH body
  part whose skeleton it belongs to (``CARTESIAN_PART_POINT_NAMES`` and the thorax's hip, neck and
  shoulders),
  shrunk by that part's body thickness. A sound part volume is its skeleton's reachable set
  inflated by the thickness, so shrunk it must contain the part's skeleton points themselves;
  a point is not credited for lying in some other part's volume. (For the Cartesian ``hand``
  ball this is the wrist's own reachable ball.)
- **union, strict (extra)**: every point inside the union of all parts' shrunk volumes.
- **paper-style**: every point inside the union of the (inflated) body volumes, as Pereira &
  Althoff check their markers. This check is *vacuous at the paper's horizons*: a point lies
  inside it whenever it moved less than its part's thickness (0.1 m arm, 0.205 m hand, 0.12 m
  head, 0.15 m thorax) plus the error bounds, whatever the motion model predicts; a hand moving
  0.205 m in 66.7 ms is 3 m/s. The ``still`` baseline (Γ_VEL with v_max = a_max = 0: the
  current body, nothing predicted) is reported next to it to show how much of the paper-style
  score needs no prediction at all.

Models: ``acc``, ``vel``, ``pos`` (Cartesian, batched), ``iso`` (ISO 13855), ``still``
(baseline above), ``ragaglia``, ``ragaglia_pos`` and ``js`` (joint state from the closed-form
IK of the filtered points and ``pdot = J⁺ ẋ`` as in Pereira's appendix, with one rigid model
per recording (median IK dimensions) whose FK residual is added to the estimate's error
bounds; those bounds start from the preset's floors δy, δẏ, as the Cartesian models' do).
Cartesian models are checked on every usable frame; the joint-space models on every
``expensive_stride``-th usable frame (and every volume frame); the tables say which.
``cs`` is reported when acc, vel and pos are all run: Pereira's CS approach, contained only
when every one of the three contains the points.

Table II: mean union volume (m³) per interval and model over every ``volume_stride``-th usable
frame (for the joint-space models: of those with a prediction), Monte Carlo with a Hoeffding
bound, for both arms (as the paper) and for the whole body. Cartesian volumes are estimated
in batches of frames with exact vectorised point-in-capsule and point-in-(tetrahedron ⊕ ball)
tests.
"""

from __future__ import annotations

import json
import math
import sys
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from safe_traj.atomic_file import atomic_path, write_text_atomic

from safe_traj.errors import ConfigurationError, SafeTrajError
from safe_traj.geometry.distance import point_hull_distance
from safe_traj.geometry.exact import points_segments_distance as _seg_dist
from safe_traj.human.estimation_offline import KalmanParameters, PointTrack, filter_recording
from safe_traj.human.model import N_DOF, N_POINTS, POINTS, HumanDimensions, HumanModel, inverse_kinematics
from safe_traj.human.occupancy.cartesian import (
    CARTESIAN_PART_POINT_NAMES, PARTS, THORAX_POINTS, CartesianParameters, CartesianPredictor,
)
from safe_traj.human.occupancy.iso13855 import Iso13855Predictor
from safe_traj.human.occupancy.measure import hoeffding_half_width, points_in_volume
from safe_traj.human.recordings import Recording, find_recordings, read_recording
from safe_traj.human.state import HumanEstimate

__all__ = [
    "PAPER_INTERVALS_MS", "T_S", "ConformanceConfig", "ConformanceResult", "run_conformance",
    "write_outputs", "available_models", "check_times", "OWNERS", "EXCLUSION_REASONS",
    "make_expensive_predictor", "median_dimensions", "truncate_report",
]

#: Pereira & Althoff Tables I/II prediction intervals, ms
PAPER_INTERVALS_MS: tuple[tuple[float, float], ...] = ((8.3, 16.7), (25.0, 33.3), (41.7, 50.0), (58.3, 66.7))
#: the controller's stopping horizon T_s (s) for the extra interval [0, T_s]
T_S = 0.377
CARTESIAN = ("acc", "vel", "pos", "iso", "still")
EXPENSIVE = ("ragaglia", "ragaglia_pos", "js")
ARM_PARTS = tuple(p for p in PARTS if p not in ("head", "thorax"))
#: skeleton point -> the body parts whose skeleton contains it (the own-set check)
OWNERS: dict[str, tuple[str, ...]] = {
    q: tuple(p for p in PARTS if q in CARTESIAN_PART_POINT_NAMES[p] or (p == "thorax" and q in THORAX_POINTS))
    for q in POINTS
}
#: why a frame was not checked, in the order they are tested
EXCLUSION_REASONS = ("untracked", "glitch", "warm-up", "later untracked", "later glitch", "restart", "end",
                     "stride", "ik", "error")
_R = {r: i for i, r in enumerate(EXCLUSION_REASONS)}


@dataclass(frozen=True)
class ConformanceConfig:
    """What to check. ``intervals`` in s (absolute, after the estimate); strides in usable
    frames; ``ragaglia`` / ``joint_space``: predictor parameters (None: the predictors'
    defaults, Table 1 / :meth:`JointSpaceParams.default`); ``baseline``: also run ``still``."""

    models: tuple[str, ...] = ("acc", "vel", "pos", "iso")
    intervals: tuple[tuple[float, float], ...] = tuple((a / 1000, b / 1000) for a, b in PAPER_INTERVALS_MS) + ((0.0, T_S),)
    cartesian: CartesianParameters = field(default_factory=CartesianParameters.pereira2017)
    ragaglia: Any = None
    joint_space: Any = None
    kalman: KalmanParameters = field(default_factory=KalmanParameters)
    expensive_stride: int = 10
    volume_stride: int = 100
    volume_samples: int = 5_000
    volume_confidence: float = 0.99
    max_frames: int | None = None
    seed: int = 0
    baseline: bool = True
    preset_name: str = "pereira2017"
    bvh_scale: float | None = None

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


def make_expensive_predictor(name: str, cfg: "ConformanceConfig | None" = None) -> Any:
    """The joint-space predictor named ``name`` in :data:`EXPENSIVE` (``ragaglia``, ``ragaglia_pos``:
    Ragaglia et al.; ``js``: Pereira & Althoff), with ``cfg``'s parameters when given."""
    if name in ("ragaglia", "ragaglia_pos"):
        from safe_traj.human.occupancy.ragaglia import RagagliaPredictor, ragaglia_predictor

        if cfg is not None and cfg.ragaglia is not None:
            return RagagliaPredictor(replace(cfg.ragaglia, velocity_only=name == "ragaglia_pos"))
        return ragaglia_predictor(velocity_only=name == "ragaglia_pos")
    from safe_traj.human.occupancy.joint_space import JointSpacePredictor

    return JointSpacePredictor(cfg.joint_space if cfg is not None else None)


def _make_cartesian(name: str, cfg: ConformanceConfig) -> CartesianPredictor:
    if name == "iso":
        return Iso13855Predictor()
    if name == "still":
        still = cfg.cartesian._replace(**{p: type(cfg.cartesian.hip)(0.0, 0.0) for p in POINTS},
                                       source="still (v_max = a_max = 0)")
        return CartesianPredictor(still, models=("vel",), name="still", labels={"vel": "still"})
    return CartesianPredictor(cfg.cartesian, models=(name,), name=name)


# ---------------------------------------------------------------------------- check times


def check_times(rate: float, t_a: float, t_b: float) -> list[tuple[int, int, float]]:
    """Check times of ``[t_a, t_b]`` as ``(j0, j1, w)``: the recorded position
    ``(1 - w) x[k + j0] + w x[k + j1]`` after frame ``k`` (module docstring): both edges, exact
    or interpolated, and every frame strictly inside."""
    out: list[tuple[int, int, float]] = []

    def edge(x: float) -> None:
        j0 = math.floor(x + 1e-6)
        w = x - j0
        out.append((j0, j0, 0.0) if w < 1e-6 else (j0, j0 + 1, w))

    lo, hi = t_a * rate, t_b * rate
    edge(lo)
    first = math.floor(lo + 1e-6) + 1
    last = math.ceil(hi - 1e-6) - 1
    out += [(j, j, 0.0) for j in range(first, last + 1)]
    if hi - lo > 1e-6:
        edge(hi)
    return list(dict.fromkeys(out))  # an edge on a frame equals that frame's entry


def _availability(rec: Recording, track: PointTrack, times: list[tuple[int, int, float]]) -> np.ndarray:
    """``(N,)`` reason code per frame (``len(EXCLUSION_REASONS)`` = checkable) for one interval."""
    N = rec.n_frames
    miss = rec.report.missing.any(axis=1)
    gl = ((rec.report.glitch | rec.report.steps) & ~rec.report.missing).any(axis=1)
    code = np.full(N, len(EXCLUSION_REASONS))
    code[~track.frame_usable()] = _R["warm-up"]
    code[gl] = _R["glitch"]
    code[miss] = _R["untracked"]
    base = code == len(EXCLUSION_REASONS)
    js = sorted({j for j0, j1, _ in times for j in (j0, j1)})
    k = np.arange(N)
    for j in js:  # first failing check time wins, in time order
        f = k + j
        inr = f < N
        fc = np.where(inr, f, k)
        c = np.full(N, len(EXCLUSION_REASONS))
        c[~(track.segment[fc] == track.segment[k]).all(axis=1)] = _R["restart"]
        c[gl[fc]] = _R["later glitch"]
        c[miss[fc]] = _R["later untracked"]
        c[~inr] = _R["end"]
        upd = base & (code == len(EXCLUSION_REASONS)) & (c < len(EXCLUSION_REASONS))
        code[upd] = c[upd]
    return code


def _points_at(real: np.ndarray, frames: np.ndarray, times: list[tuple[int, int, float]]) -> np.ndarray:
    """``(len(frames), T, 9, 3)`` recorded points at the check times after each frame."""
    out = np.empty((frames.size, len(times), N_POINTS, 3))
    for i, (j0, j1, w) in enumerate(times):
        out[:, i] = real[frames + j0] if w == 0.0 else (1.0 - w) * real[frames + j0] + w * real[frames + j1]
    return out


# ---------------------------------------------------------------------------- geometry

_TH = PARTS.index("thorax")
_CAPS = [k for k in range(len(PARTS)) if k != _TH]
_EDGES = [(i, j) for i in range(4) for j in range(i + 1, 4)]
_FACES = [(0, 1, 2), (0, 1, 3), (0, 2, 3), (1, 2, 3)]
_OWN = np.zeros((N_POINTS, len(PARTS)), dtype=bool)
for _q, _parts in OWNERS.items():
    for _p in _parts:
        _OWN[POINTS.index(_q), PARTS.index(_p)] = True


def _tetra_dist(p: np.ndarray, V: np.ndarray) -> np.ndarray:
    """Exact distance from points ``p (F, Q, 3)`` to ``conv(V[f])``, ``V (F, 4, 3)`` (any
    degeneracy): 0 inside; otherwise the closest point lies inside a face (the projection onto
    that face's plane falls inside the triangle: distance to the plane) or on an edge."""
    d = np.min(np.stack([_seg_dist(p, V[:, None, i], V[:, None, j]) for i, j in _EDGES]), axis=0)
    for i0, i1, i2 in _FACES:
        a = V[:, None, i0]
        e0 = V[:, None, i1] - a
        e1 = V[:, None, i2] - a
        n = np.cross(e0, e1)
        nn = np.sqrt((n * n).sum(-1))
        ap = p - a
        d00, d01, d11 = (e0 * e0).sum(-1), (e0 * e1).sum(-1), (e1 * e1).sum(-1)
        den = d00 * d11 - d01 * d01
        d20, d21 = (ap * e0).sum(-1), (ap * e1).sum(-1)
        ok = (den > 1e-18) & (nn > 1e-12)
        with np.errstate(divide="ignore", invalid="ignore"):
            bv = (d11 * d20 - d01 * d21) / den
            bw = (d00 * d21 - d01 * d20) / den
            s = np.abs((ap * n).sum(-1)) / nn
            inside = ok & (bv >= 0) & (bw >= 0) & (bv + bw <= 1)
        d = np.where(inside, np.minimum(d, s), d)
    # inside the tetrahedron: barycentric coordinates of p - V0 in the edge basis
    M = np.stack([V[:, 1] - V[:, 0], V[:, 2] - V[:, 0], V[:, 3] - V[:, 0]], axis=2)  # (F, 3, 3)
    det = np.linalg.det(M)
    good = np.abs(det) > 1e-15
    if good.any():
        Mi = np.zeros_like(M)
        Mi[good] = np.linalg.inv(M[good])
        lam = np.einsum("fij,fqj->fqi", Mi, p - V[:, None, 0])
        inside = good[:, None] & (lam >= -1e-12).all(-1) & (lam.sum(-1) <= 1 + 1e-12)
        d = np.where(inside, 0.0, d)
    return d


#: owners per point as two part slots (a point with one owner repeats it)
_OWN2 = np.array([[PARTS.index(OWNERS[q][0]), PARTS.index(OWNERS[q][-1])] for q in POINTS])


def _part_distances(verts: np.ndarray, pts: np.ndarray, parts: np.ndarray) -> np.ndarray:
    """Distance from ``pts (F, Q, 3)`` to the core of part ``parts (Q,)`` (one part per point
    column) of each frame's Cartesian arrays ``verts (F, 8, 4, 3)`` -> ``(F, Q)``."""
    out = np.empty(pts.shape[:2])
    th = parts == _TH
    if (~th).any():
        c = np.flatnonzero(~th)
        out[:, c] = _seg_dist(pts[:, c], verts[:, parts[c], 0], verts[:, parts[c], 1])
    if th.any():
        c = np.flatnonzero(th)
        out[:, c] = _tetra_dist(pts[:, c], verts[:, _TH])
    return out


def _thorax_distance_or_bound(verts: np.ndarray, pts: np.ndarray, rs: np.ndarray) -> np.ndarray:
    """Distance from ``pts (F, Q, 3)`` to each frame's thorax core where it exceeds ``rs (F, 1)``
    (the shrunk radius), else an upper bound <= ``rs`` (the nearest vertex): every containment
    decision and every reported excess is exact, the cheap bound settling the points inside."""
    tv = verts[:, _TH]  # (F, 4, 3)
    ub = np.sqrt(((pts[:, :, None, :] - tv[:, None]) ** 2).sum(-1)).min(axis=2)
    f, q = np.nonzero(ub > rs)
    if f.size:
        ub[f, q] = _tetra_dist(pts[f, q][:, None], tv[f])[:, 0]
    return ub


def cartesian_excesses(verts: np.ndarray, radii: np.ndarray, thick: np.ndarray, pts: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Excess (m, > 0 outside) of every point ``pts (F, T, 9, 3)`` for the paper-style check
    (union of inflated parts), the strict union and the own-set check (module docstring), for
    the Cartesian arrays ``verts (F, 8, 4, 3)``, ``radii (F, 8)``, thickness ``(8,)``; each
    ``(F, T, 9)``. The owning parts are tested first; the other parts only for the points
    outside their own (the union checks need them), exactly."""
    F, T = pts.shape[:2]
    P = pts.reshape(F, T * N_POINTS, 3)
    Rs_all = np.maximum(radii - thick, 0.0)
    own_s = np.full((F, T * N_POINTS), -np.inf)
    paper = np.full((F, T * N_POINTS), np.inf)
    union_s = np.full((F, T * N_POINTS), np.inf)
    for slot in range(2):
        parts = np.tile(_OWN2[:, slot], T)
        th = parts == _TH
        D = _part_distances(verts, P, np.where(th, _CAPS[0], parts))
        if th.any():
            c = np.flatnonzero(th)
            D[:, c] = _thorax_distance_or_bound(verts, P[:, c], Rs_all[:, _TH, None])
        R = radii[:, parts]
        Rs = Rs_all[:, parts]
        own_s = np.maximum(own_s, D - Rs)
        paper = np.minimum(paper, D - R)
        union_s = np.minimum(union_s, D - Rs)
    # the union checks: other parts for the points outside their own parts
    f, q = np.nonzero((paper > 0) | (union_s > 0))
    if f.size:
        for k in range(len(PARTS)):
            pk = np.full(f.size, k)
            if k == _TH:
                d = _tetra_dist(P[f, q][:, None], verts[f, _TH])[:, 0]
            else:
                d = _seg_dist(P[f, q], verts[f, pk, 0], verts[f, pk, 1])
            paper[f, q] = np.minimum(paper[f, q], d - radii[f, pk])
            union_s[f, q] = np.minimum(union_s[f, q], d - Rs_all[f, pk])
    shape = (F, T, N_POINTS)
    return paper.reshape(shape), union_s.reshape(shape), own_s.reshape(shape)


# ---------------------------------------------------------------------------- volumes


def cartesian_union_volumes(verts: np.ndarray, radii: np.ndarray, n: int, rng: np.random.Generator,
                            subset: Sequence[int]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Monte Carlo volumes (m³) of the union of each frame's parts and of ``subset`` of them,
    ``verts (F, 8, 4, 3)``, ``radii (F, 8)`` -> ``(all (F,), subset (F,), box (F,))``: ``n``
    uniform samples in each frame's bounding box, exact membership tests (capsules, and
    ``conv(thorax) ⊕ B(r)`` for the samples in its bounding box not inside a capsule), so
    ``|V̂ - V| <= ε box`` with Hoeffding's ε
    (:func:`safe_traj.human.occupancy.measure.hoeffding_half_width`)."""
    F = verts.shape[0]
    sub = np.zeros(len(PARTS), dtype=bool)
    sub[list(subset)] = True
    caps = np.array(_CAPS)
    csub = sub[caps]
    lo = (verts.min(axis=2) - radii[..., None]).min(axis=1)
    hi = (verts.max(axis=2) + radii[..., None]).max(axis=1)
    box = np.prod(hi - lo, axis=1)
    v_all = np.empty(F)
    v_sub = np.empty(F)
    for f in range(F):
        u = lo[f] + rng.random((n, 3)) * (hi[f] - lo[f])
        d = _seg_dist(u[:, None, :], verts[f, caps, 0], verts[f, caps, 1]) <= radii[f, caps]  # (n, 7)
        hit_sub = d[:, csub].any(axis=1)
        hit = hit_sub | d[:, ~csub].any(axis=1)
        tv, r = verts[f, _TH], radii[f, _TH]
        cand = np.flatnonzero(~hit & ((u >= tv.min(axis=0) - r) & (u <= tv.max(axis=0) + r)).all(axis=1))
        if cand.size:
            ins = _tetra_dist(u[cand][None], tv[None])[0] <= r
            hit[cand[ins]] = True
            if sub[_TH]:
                hit_sub[cand[ins]] = True
        if sub[_TH]:  # thorax samples already inside a non-subset capsule
            c2 = np.flatnonzero(hit & ~hit_sub)
            if c2.size:
                hit_sub[c2] = _tetra_dist(u[c2][None], tv[None])[0] <= r
        v_all[f] = hit.mean() * box[f]
        v_sub[f] = hit_sub.mean() * box[f]
    return v_all, v_sub, box


class _Hull:
    """One swept volume's core ``conv(vertices)`` prepared once for many membership tests of
    ``conv ⊕ B(r)`` at several radii (inflated and shrunk)."""

    def __init__(self, vertices: np.ndarray) -> None:
        v = np.asarray(vertices, dtype=np.float64)
        self.v = v
        self.lo = v.min(axis=0)
        self.hi = v.max(axis=0)
        first, last = v[0], v[-1]
        self.segment = bool(np.all(np.all(np.abs(v - first) <= 1e-12, axis=1) | np.all(np.abs(v - last) <= 1e-12, axis=1)))
        self.v2 = (v * v).sum(axis=1)
        self._eq: np.ndarray | None = None
        self._flat = False

    def _hull(self) -> np.ndarray | None:
        """Facet planes (computed on first need; None when flat or degenerate)."""
        if self._eq is None and not self._flat:
            from scipy.spatial import ConvexHull, QhullError

            try:
                self._eq = ConvexHull(self.v).equations
            except QhullError:  # flat or degenerate: exact distances (points_in_volume handles it)
                self._flat = True
        return self._eq

    def inside(self, pts: np.ndarray, r: float) -> np.ndarray:
        """Exact ``dist(p, conv) <= r``: inside the facet planes, or within ``r`` of a hull
        vertex (both sufficient), else far outside a facet plane (sufficient for outside),
        else the exact test of :func:`points_in_volume`."""
        # outside the core's bounding box grown by r: outside (sufficient), no further test
        box = np.flatnonzero(((pts >= self.lo - r) & (pts <= self.hi + r)).all(axis=1))
        res = np.zeros(pts.shape[0], dtype=bool)
        if box.size:
            res[box] = self._inside(pts[box], r)
        return res

    def _inside(self, pts: np.ndarray, r: float) -> np.ndarray:
        if self.segment:
            return _seg_dist(pts, self.v[0], self.v[-1]) <= r
        # within r of a vertex: inside (sufficient); the hull only for the others
        d2 = (pts * pts).sum(axis=1) + (self.v2[None, :] - 2.0 * (pts @ self.v.T)).min(axis=1)
        out = d2 <= r * r * (1.0 - 1e-9)  # rounding of the expanded square errs towards outside
        rest = np.flatnonzero(~out)
        if rest.size == 0:
            return out
        eq = self._hull()
        if eq is None:
            out[rest] = points_in_volume(pts[rest], self.v, r)
            return out
        p = pts[rest]
        s = (p @ eq[:, :3].T + eq[:, 3]).max(axis=1)
        ok = s <= 0.0
        amb = np.flatnonzero((s > 0.0) & (s <= r))
        if amb.size:
            ok[amb] = points_in_volume(p[amb], self.v, r)
        out[rest] = ok
        return out

    def distance(self, pts: np.ndarray) -> np.ndarray:
        return point_hull_distance(pts, self.v)


def union_volume_fast(vols: Sequence[Any], n: int, confidence: float, rng: np.random.Generator,
                      subset: Sequence[int]) -> tuple[float, float, float]:
    """Monte Carlo volume (m³) of the union of ``vols`` and of ``subset`` of them, and the
    Hoeffding half-width (m³): as :func:`safe_traj.human.occupancy.measure.union_volume` (same
    box, same exact membership) with each hull prepared once and cheap sufficient tests first."""
    lo = np.min([v.vertices.min(axis=0) - v.radius for v in vols], axis=0)
    hi = np.max([v.vertices.max(axis=0) + v.radius for v in vols], axis=0)
    box = float(np.prod(hi - lo))
    u = lo + rng.random((n, 3)) * (hi - lo)
    sub = set(int(i) for i in subset)
    order = [i for i in range(len(vols)) if i in sub] + [i for i in range(len(vols)) if i not in sub]
    inside = np.zeros(n, dtype=bool)
    n_sub = 0
    for pos, i in enumerate(order):
        if pos == len(sub):
            n_sub = int(inside.sum())
        rest = np.flatnonzero(~inside)
        if rest.size == 0:
            break
        inside[rest] = _Hull(vols[i].vertices).inside(u[rest], vols[i].radius)
    if len(sub) == len(vols):
        n_sub = int(inside.sum())
    eps = hoeffding_half_width(n, confidence)
    return inside.mean() * box, n_sub / n * box, eps * box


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


def _volume_excesses(vols: Sequence[Any], pred: Any, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Paper-style, strict-union and own-set excess (m, > 0 outside; <= 0 inside) of
    ``pts (T, 9, 3)`` for a list of part volumes (several volumes of one part form a union).
    Exact distances are computed only where they decide or report something: for a point
    outside an owning part, and for a point outside the whole union."""
    T = pts.shape[0]
    flat = pts.reshape(-1, 3)
    n = flat.shape[0]
    parts = [p for p in PARTS if any(v.part == p for v in vols)]
    own = _OWN[:, [PARTS.index(p) for p in parts]]
    own[~own.any(axis=1), :] = True  # a point no part of this model owns: any part will do
    own_flat = np.tile(own, (T, 1))  # (n, parts)
    prep = []
    for part in parts:
        pv = [v for v in vols if v.part == part]
        th = _part_thickness(pred, part)
        prep.append(([_Hull(v.vertices) for v in pv], [v.radius for v in pv], [max(v.radius - th, 0.0) for v in pv]))

    def inside(i: int, idx: np.ndarray, shrunk: bool) -> np.ndarray:
        hulls, rin, rsh = prep[i]
        res = np.zeros(idx.size, dtype=bool)
        for h, r in zip(hulls, rsh if shrunk else rin):
            rest = np.flatnonzero(~res)
            if rest.size == 0:
                break
            res[rest] = h.inside(flat[idx[rest]], r)
        return res

    def excess(i: int, idx: np.ndarray, shrunk: bool) -> np.ndarray:
        hulls, rin, rsh = prep[i]
        return np.min([h.distance(flat[idx]) - r for h, r in zip(hulls, rsh if shrunk else rin)], axis=0)

    own_s = np.full(n, -np.inf)
    in_paper = np.zeros(n, dtype=bool)
    in_union = np.zeros(n, dtype=bool)
    for i in range(len(parts)):
        idx = np.flatnonzero(own_flat[:, i])
        ins = inside(i, idx, True)
        in_union[idx[ins]] = True
        in_paper[idx[ins]] = True
        e = np.zeros(idx.size)
        o = np.flatnonzero(~ins)
        if o.size:
            e[o] = excess(i, idx[o], True)
        own_s[idx] = np.maximum(own_s[idx], e)
    for shrunk, flag in ((True, in_union), (False, in_paper)):
        for i in range(len(parts)):
            idx = np.flatnonzero(~flag)
            if idx.size == 0:
                break
            flag[idx] = inside(i, idx, shrunk)
    paper = np.zeros(n)
    union_s = np.zeros(n)
    for shrunk, flag, out in ((True, in_union, union_s), (False, in_paper, paper)):
        idx = np.flatnonzero(~flag)
        if idx.size:
            out[idx] = np.min([excess(i, idx, shrunk) for i in range(len(parts))], axis=0)
    shape = (T, N_POINTS)
    return paper.reshape(shape), union_s.reshape(shape), own_s.reshape(shape)


# ---------------------------------------------------------------------------- joint state


def joint_estimate(track: PointTrack, k: int, model: HumanModel, human_id: int = 0,
                   position_floor: float = 0.0, velocity_floor: float = 0.0) -> HumanEstimate:
    """Joint state at frame ``k`` for the joint-space predictors: closed-form IK of the filtered
    points, ``pdot = J⁺ ẋ`` (Pereira appendix, least squares over all nine points). Error bounds:
    ``max(floor, σ × filter std)`` plus the rigid model's residual, with the floors of the
    preset's measurement error (δy, δẏ: Pereira & Althoff section IV, what the Cartesian models
    use), so every model is checked under the same assumption about the recorded samples."""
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
        position_error_bound=np.maximum(position_floor, track.sigma * track.position_std[k]) + residual,
        velocity_error_bound=np.maximum(velocity_floor, track.sigma * track.velocity_std[k]) + vres)


def median_dimensions(track: PointTrack, usable: np.ndarray) -> HumanDimensions:
    """The person's segment lengths: the median of the IK's lengths over up to ~200 of the
    ``usable`` frames (frames the IK rejects are skipped; the default adult when none is left)."""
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
    """Counts for one (model, interval) on one recording. ``excluded``: frames not checked per
    reason (:data:`EXCLUSION_REASONS`); ``frames_checked + sum(excluded) = frames``."""

    frames: int = 0
    frames_checked: int = 0
    frames_contained: int = 0
    points_checked: int = 0
    points_outside: int = 0
    worst_excess: float = 0.0
    frames_contained_strict: int = 0
    points_outside_strict: int = 0
    worst_excess_strict: float = 0.0
    frames_contained_union: int = 0
    worst_excess_union: float = 0.0
    volume_sum_arms: float = 0.0
    volume_sum_body: float = 0.0
    volume_frames: int = 0
    volume_half_width: float = 0.0
    volume_box_sq: float = 0.0
    check_times: int = 0
    stride: int = 1
    excluded: dict[str, int] = field(default_factory=dict)

    @property
    def errors(self) -> int:
        return self.excluded.get("error", 0) + self.excluded.get("ik", 0)

    def exclude(self, codes: np.ndarray) -> None:
        for i, r in enumerate(EXCLUSION_REASONS):
            n = int((codes == i).sum())
            if n:
                self.excluded[r] = self.excluded.get(r, 0) + n

    def add(self, paper: np.ndarray, union_s: np.ndarray, own_s: np.ndarray) -> None:
        """Excess arrays ``(F, T, 9)`` of ``F`` checked frames."""
        tol = 1e-12
        F = paper.shape[0]
        self.frames_checked += F
        if F == 0:
            return
        self.frames_contained += int((paper <= tol).all(axis=(1, 2)).sum())
        self.frames_contained_strict += int((own_s <= tol).all(axis=(1, 2)).sum())
        self.frames_contained_union += int((union_s <= tol).all(axis=(1, 2)).sum())
        self.points_checked += paper.size
        self.points_outside += int((paper > tol).sum())
        self.points_outside_strict += int((own_s > tol).sum())
        self.worst_excess = max(self.worst_excess, float(paper.max()))
        self.worst_excess_strict = max(self.worst_excess_strict, float(own_s.max()))
        self.worst_excess_union = max(self.worst_excess_union, float(union_s.max()))


@dataclass
class RecordingResult:
    source: str
    n_frames: int
    n_usable: int
    data_quality: str
    tallies: dict[tuple[str, int], Tally]
    frame_rate: float = 100.0
    seconds: float = 0.0


def _truncated(rec: Recording, n: int) -> Recording:
    return Recording(rec.times[:n], rec.points[:n], rec.valid[:n], rec.frame_rate, rec.source,
                     truncate_report(rec, n))


def check_recording(rec: Recording, cfg: ConformanceConfig, index: int = 0,
                    progress: Callable[[float], None] | None = None) -> RecordingResult:
    """All models and intervals on one recording (module docstring). ``index`` seeds the
    recording's Monte Carlo stream (results do not depend on the order or the workers)."""
    t0 = time.perf_counter()
    if cfg.max_frames is not None and rec.n_frames > cfg.max_frames:
        rec = _truncated(rec, cfg.max_frames)
    track = filter_recording(rec, cfg.kalman)
    usable = track.frame_usable()
    N = rec.n_frames
    real = rec.points  # recorded (unfiltered) points are the ground truth being checked
    rng = np.random.default_rng([cfg.seed, index])
    tallies: dict[tuple[str, int], Tally] = {}
    models = list(cfg.models)
    cart = [m for m in models if m in CARTESIAN]
    if cfg.baseline and cart and "still" not in cart:
        cart.append("still")
    preds = {m: _make_cartesian(m, cfg) for m in cart}
    exp = [m for m in models if m in EXPENSIVE]
    exp_preds = {m: make_expensive_predictor(m, cfg) for m in exp}
    jmodel = HumanModel(median_dimensions(track, usable)) if exp else None
    est_cache: dict[int, HumanEstimate | str] = {}
    # position of each frame among the usable frames: strides are over usable frames
    upos = np.cumsum(usable) - 1
    vol_mask = usable & (upos % cfg.volume_stride == 0)
    exp_mask = usable & ((upos % cfg.expensive_stride == 0) | vol_mask)
    arm_idx = [PARTS.index(p) for p in ARM_PARTS]
    eps = hoeffding_half_width(cfg.volume_samples, cfg.volume_confidence)
    n_steps = len(cfg.intervals) * (len(cart) + 4 * len(exp))
    do_cs = {"acc", "vel", "pos"} <= set(cart)
    for ii, (t_a, t_b) in enumerate(cfg.intervals):
        times = check_times(rec.frame_rate, t_a, t_b)
        code = _availability(rec, track, times)
        ok = code == len(EXCLUSION_REASONS)
        frames = np.flatnonzero(ok)
        pts = _points_at(real, frames, times)  # (F, T, 9, 3)
        F, T = frames.size, len(times)
        cs_paper = cs_own = cs_union = None
        vsel = np.flatnonzero(vol_mask[frames])
        for m in cart:
            tl = tallies.setdefault((m, ii), Tally(frames=N, check_times=T))
            tl.exclude(code)
            if F:
                out = preds[m].predict_arrays(track.positions[frames], track.velocities[frames], t_a, t_b,
                                              track.sigma * track.position_std[frames],
                                              track.sigma * track.velocity_std[frames])
                verts, radii = next(iter(out.values()))
                verts = np.ascontiguousarray(verts)
                radii = np.ascontiguousarray(radii)
                thick = preds[m].part_thickness
                paper, union_s, own_s = cartesian_excesses(verts, radii, thick, pts)
                paper = np.maximum(paper, 0.0)
                tl.add(paper, union_s, own_s)
                if m in ("acc", "vel", "pos"):
                    fp = (paper <= 1e-12).all(axis=(1, 2))
                    fo = (own_s <= 1e-12).all(axis=(1, 2))
                    fu = (union_s <= 1e-12).all(axis=(1, 2))
                    cs_paper = fp if cs_paper is None else cs_paper & fp
                    cs_own = fo if cs_own is None else cs_own & fo
                    cs_union = fu if cs_union is None else cs_union & fu
                if vsel.size:
                    vb, va, box = cartesian_union_volumes(verts[vsel], radii[vsel], cfg.volume_samples, rng, arm_idx)
                    tl.volume_sum_arms += float(va.sum())
                    tl.volume_sum_body += float(vb.sum())
                    tl.volume_half_width = max(tl.volume_half_width, float(eps * box.max()))
                    tl.volume_box_sq += float((box * box).sum())
                    tl.volume_frames += int(vsel.size)
            if progress:
                progress(1.0 / n_steps)
        if do_cs:
            tl = tallies.setdefault(("cs", ii), Tally(frames=N, check_times=T))
            tl.exclude(code)
            tl.frames_checked = F
            if F:
                tl.frames_contained = int(cs_paper.sum())
                tl.frames_contained_strict = int(cs_own.sum())
                tl.frames_contained_union = int(cs_union.sum())
        sub = np.flatnonzero(ok & exp_mask)
        for m in exp:
            tl = tallies.setdefault((m, ii), Tally(frames=N, check_times=T, stride=cfg.expensive_stride))
            c2 = code.copy()
            c2[ok & ~exp_mask] = _R["stride"]
            pred = exp_preds[m]
            P, U, O = [], [], []
            for k in sub:
                k = int(k)
                est = est_cache.get(k)
                if est is None:
                    try:
                        est = joint_estimate(track, k, jmodel, position_floor=cfg.cartesian.position_error_bound,
                                             velocity_floor=cfg.cartesian.velocity_error_bound)
                    except (SafeTrajError, np.linalg.LinAlgError, ValueError) as exc:
                        est = "ik"
                        _ = exc
                    est_cache[k] = est
                if isinstance(est, str):
                    c2[k] = _R["ik"]
                    continue
                try:
                    vols = pred.predict(est, t_a, t_b)
                except (SafeTrajError, ValueError, np.linalg.LinAlgError):
                    c2[k] = _R["error"]
                    continue
                fi = int(np.searchsorted(frames, k))
                pe, ue, oe = _volume_excesses(vols, pred, pts[fi])
                P.append(pe)
                U.append(ue)
                O.append(oe)
                if vol_mask[k]:  # Table II subsample
                    arms = [i for i, v in enumerate(vols) if v.part in ARM_PARTS]
                    vb, va, hw = union_volume_fast(vols, cfg.volume_samples, cfg.volume_confidence, rng, arms)
                    tl.volume_sum_arms += va
                    tl.volume_sum_body += vb
                    tl.volume_half_width = max(tl.volume_half_width, hw)
                    tl.volume_box_sq += (hw / eps) ** 2
                    tl.volume_frames += 1
            tl.exclude(c2)
            if P:
                tl.add(np.maximum(np.stack(P), 0.0), np.stack(U), np.stack(O))
            if progress:
                progress(4.0 / n_steps)
    return RecordingResult(rec.source, N, int(usable.sum()), rec.report.summary(), tallies, rec.frame_rate,
                           time.perf_counter() - t0)


def truncate_report(rec: Recording, n: int):
    """``rec``'s glitch report restricted to its first ``n`` frames."""
    from safe_traj.human.recordings.recording import GlitchReport

    r = rec.report
    return GlitchReport(r.missing[:n], r.glitch[:n], tuple(d for d in r.discontinuities if d[0] < n),
                        tuple(g for g in r.glitch_speeds if g[0] < n), r.steps[:n])


# ---------------------------------------------------------------------------- all recordings


@dataclass
class ConformanceResult:
    config: ConformanceConfig
    recordings: list[RecordingResult]
    unavailable: dict[str, str]
    failed: dict[str, str]
    wall_seconds: float = 0.0
    workers: int = 1

    def models(self) -> list[str]:
        seen: list[str] = []
        for r in self.recordings:
            for m, _ in r.tallies:
                if m not in seen:
                    seen.append(m)
        return [m for m in (*self.config.models, "cs", "still") if m in seen]

    def _tallies(self, m: str, ii: int) -> list[Tally]:
        return [r.tallies[(m, ii)] for r in self.recordings if (m, ii) in r.tallies]

    def frames_note(self, m: str) -> str:
        """Which frames a model was checked on."""
        if m in EXPENSIVE and self.config.expensive_stride > 1:
            return (f"every {self.config.expensive_stride}th usable frame and every volume frame "
                    f"(every {self.config.volume_stride}th)")
        return "every usable frame"

    def table1(self) -> list[dict[str, Any]]:
        rows = []
        for m in self.models():
            for ii, (t_a, t_b) in enumerate(self.config.intervals):
                ts = self._tallies(m, ii)
                with_frames = [t for t in ts if t.frames_checked > 0]
                fc = sum(t.frames_checked for t in ts)
                fk = sum(t.frames_contained for t in ts)
                fs = sum(t.frames_contained_strict for t in ts)
                fu = sum(t.frames_contained_union for t in ts)
                excl = {r: sum(t.excluded.get(r, 0) for t in ts) for r in EXCLUSION_REASONS}
                rows.append({
                    "model": m, "t_a_ms": round(t_a * 1000, 1), "t_b_ms": round(t_b * 1000, 1),
                    "check_times": max((t.check_times for t in ts), default=0),
                    "frames": sum(t.frames for t in ts),
                    "recordings": len(with_frames),
                    "frames_checked": fc,
                    "recordings_accounted_strict": sum(t.frames_contained_strict == t.frames_checked for t in with_frames),
                    "fraction_contained_strict": (fs / fc) if fc else float("nan"),
                    "points_outside_strict": sum(t.points_outside_strict for t in ts),
                    "worst_excess_strict_m": max((t.worst_excess_strict for t in ts), default=0.0),
                    "recordings_accounted_union": sum(t.frames_contained_union == t.frames_checked for t in with_frames),
                    "fraction_contained_union": (fu / fc) if fc else float("nan"),
                    "worst_excess_union_m": max((t.worst_excess_union for t in ts), default=0.0),
                    "recordings_accounted": sum(t.frames_contained == t.frames_checked for t in with_frames),
                    "frames_contained": fk,
                    "fraction_contained": (fk / fc) if fc else float("nan"),
                    "points_outside": sum(t.points_outside for t in ts),
                    "worst_excess_m": max((t.worst_excess for t in ts), default=0.0),
                    "errors": excl["ik"] + excl["error"],
                    **{f"excluded_{r.replace(' ', '_').replace('-', '_')}": n for r, n in excl.items()},
                })
        return rows

    def table2(self) -> list[dict[str, Any]]:
        rows = []
        for m in self.models():
            if m == "cs":
                continue
            for ii, (t_a, t_b) in enumerate(self.config.intervals):
                ts = self._tallies(m, ii)
                n = sum(t.volume_frames for t in ts)
                # Hoeffding on all n * samples independent draws of the mean: each draw of frame f
                # contributes [0, box_f / (samples n)], so the mean is within
                # sqrt(ln(2/δ) Σ_f box_f² / (2 samples n²)) with probability 1 - δ
                c = self.config
                mean_hw = math.sqrt(math.log(2.0 / (1.0 - c.volume_confidence)) * sum(t.volume_box_sq for t in ts)
                                    / (2.0 * c.volume_samples)) / n if n else float("nan")
                rows.append({
                    "model": m, "t_a_ms": round(t_a * 1000, 1), "t_b_ms": round(t_b * 1000, 1),
                    "frames": n,
                    "mean_volume_arms_m3": sum(t.volume_sum_arms for t in ts) / n if n else float("nan"),
                    "mean_volume_body_m3": sum(t.volume_sum_body for t in ts) / n if n else float("nan"),
                    "max_mc_half_width_m3": max((t.volume_half_width for t in ts), default=0.0),
                    "mean_half_width_m3": mean_hw,
                })
        return rows


class Progress:
    """Progress on stderr: a bar on a terminal, a line per ``every`` (fraction) when piped."""

    def __init__(self, total: float, label: str = "conformance", every: float = 0.02, stream: Any = None) -> None:
        self.total = max(float(total), 1e-12)
        self.done = 0.0
        self.label = label
        self.every = every
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.t0 = time.perf_counter()
        self._last = -1.0

    def update(self, amount: float, note: str = "") -> None:
        self.done = min(self.total, self.done + amount)
        frac = self.done / self.total
        if not self.tty and frac - self._last < self.every and frac < 1.0:
            return
        self._last = frac
        el = time.perf_counter() - self.t0
        eta = el / frac * (1.0 - frac) if frac > 0 else float("nan")
        msg = f"{self.label}: {100 * frac:5.1f} % | {el:6.0f} s elapsed, ~{eta:4.0f} s left {note}"
        if self.tty:
            self.stream.write("\r" + msg[:120].ljust(120))
            if frac >= 1.0:
                self.stream.write("\n")
        else:
            self.stream.write(msg + "\n")
        self.stream.flush()


def single_thread_blas() -> bool:
    """Limit numpy's OpenBLAS to one thread (the kernels here are many small products, for
    which BLAS threads only contend with the worker processes for the cores); True if done."""
    import ctypes

    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            libs = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.lower() and ln.split()[-1].startswith("/")})
    except OSError:
        return False
    for path in libs:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads", "openblas_set_num_threads"):
            fn = getattr(lib, name, None)
            if fn is not None:
                fn(1)
                return True
    return False


def _worker(job: tuple[int, str, ConformanceConfig]) -> tuple[int, str, RecordingResult | str]:
    index, path, cfg = job
    single_thread_blas()
    try:
        rec = read_recording(path, bvh_scale=cfg.bvh_scale)
    except ConfigurationError as exc:
        return index, path, str(exc)
    return index, path, check_recording(rec, cfg, index)


def run_conformance(paths: Sequence[str | Path], cfg: ConformanceConfig, show_progress: bool = True,
                    workers: int = 1) -> ConformanceResult:
    """Read, filter, predict and check every recording (module docstring); ``workers`` > 1
    checks recordings in that many processes (results identical: each recording has its own
    random stream)."""
    t0 = time.perf_counter()
    avail = available_models()
    unknown = [m for m in cfg.models if m not in avail]
    if unknown:
        raise ConfigurationError(f"unknown models {unknown} (known: {sorted(avail)})")
    if int(workers) < 1:
        raise ConfigurationError(f"workers must be >= 1, got {workers!r}")
    unavailable = {m: str(avail[m]) for m in cfg.models if avail[m] is not None}
    models = tuple(m for m in cfg.models if avail[m] is None)
    if not models:
        raise ConfigurationError(f"none of the selected models is available: {unavailable}")
    run_cfg = replace(cfg, models=models)
    files = find_recordings(paths)
    sizes = [max(f.stat().st_size, 1) for f in files]
    bar = Progress(sum(sizes)) if show_progress else None
    results: dict[int, RecordingResult] = {}
    failed: dict[str, str] = {}
    jobs = [(i, str(f), run_cfg) for i, f in enumerate(files)]

    def take(index: int, path: str, out: RecordingResult | str) -> None:
        if isinstance(out, str):
            failed[path] = out
        else:
            results[index] = out
        if bar is not None:
            p = Path(path)
            bar.update(sizes[index], f"{p.parent.name}/{p.name}")

    if workers == 1 or len(jobs) == 1:
        for job in jobs:
            take(*_worker(job))
    else:
        from concurrent.futures import ProcessPoolExecutor, as_completed
        import multiprocessing as mp

        # biggest first so that the last job is short
        order = sorted(jobs, key=lambda j: -sizes[j[0]])
        with ProcessPoolExecutor(max_workers=int(workers), mp_context=mp.get_context("fork")) as pool:
            futs = [pool.submit(_worker, j) for j in order]
            for fut in as_completed(futs):
                take(*fut.result())
    recs = [results[i] for i in sorted(results)]
    return ConformanceResult(run_cfg, recs, unavailable, failed, time.perf_counter() - t0, int(workers))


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


def _grid(res: ConformanceResult, rows: list[dict[str, Any]], models: list[str],
          cell: Callable[[dict[str, Any]], str]) -> list[str]:
    ivs = [(round(a * 1000, 1), round(b * 1000, 1)) for a, b in res.config.intervals]
    out = ["| model | frames checked | " + " | ".join(f"{_intervals_label(a, b)} ms" for a, b in ivs) + " |",
           "|---|---|" + "---|" * len(ivs)]
    for m in models:
        cells = []
        for a, b in ivs:
            r = next(x for x in rows if x["model"] == m and (x["t_a_ms"], x["t_b_ms"]) == (a, b))
            cells.append(cell(r) if r["frames_checked"] else "no frames")
        out.append(f"| {m} | {res.frames_note(m) if m != 'cs' else 'every usable frame'} | " + " | ".join(cells) + " |")
    return out


def table1_markdown(res: ConformanceResult) -> str:
    rows = res.table1()
    models = [m for m in res.models() if m != "still"]
    cfg = res.config

    def own(r: dict[str, Any]) -> str:
        return (f"{r['recordings_accounted_strict']}/{r['recordings']} rec, {100 * r['fraction_contained_strict']:.3f} %"
                f" of {r['frames_checked']}"
                + (f", worst {1000 * r['worst_excess_strict_m']:.0f} mm" if r["points_outside_strict"] else ""))

    def union(r: dict[str, Any]) -> str:
        return (f"{r['recordings_accounted_union']}/{r['recordings']} rec, {100 * r['fraction_contained_union']:.3f} %"
                + (f", worst {1000 * r['worst_excess_union_m']:.0f} mm" if r["fraction_contained_union"] < 1 else ""))

    def paper(r: dict[str, Any]) -> str:
        return (f"{r['recordings_accounted']}/{r['recordings']} rec, {100 * r['fraction_contained']:.3f} %"
                + (f", worst {1000 * r['worst_excess_m']:.0f} mm" if r["points_outside"] else ""))

    times = ", ".join(f"{_intervals_label(1000 * a, 1000 * b)} ms: "
                      f"{max((x['check_times'] for x in rows if x['t_a_ms'] == round(1000 * a, 1) and x['t_b_ms'] == round(1000 * b, 1)), default=0)}"
                      for a, b in cfg.intervals)
    out = ["# Table I: conformance (recordings fully accounted for; fraction of checked frames contained)", "",
           f"Preset: {cfg.preset_name} (Cartesian: {cfg.cartesian.source}). Check times per frame "
           f"(both interval edges, interpolated when not a frame time, and every frame inside): {times}.", "",
           "## Own set (strict): every skeleton point inside the volume of each body part it belongs to, "
           "shrunk by that part's thickness", ""]
    out += _grid(res, rows, models, own)
    out += ["", "## Union of the shrunk volumes (extra: a point may lie in any part's set)", ""]
    out += _grid(res, rows, models, union)
    out += ["", "## Paper-style: points inside the union of the inflated body volumes (Pereira & Althoff)", "",
            "Vacuous at the paper's horizons: `still` predicts no motion at all (v_max = a_max = 0, the current "
            "body inflated by the error bounds) and scores the fraction in its row; a point passes whenever it "
            "moved less than its part's thickness (arm 0.1 m, hand 0.205 m).", ""]
    out += _grid(res, rows, res.models(), paper)
    out += ["", "## Frames not checked, per reason (summed over recordings; frames = checked + excluded)", "",
            "| model | interval (ms) | frames | checked | " + " | ".join(EXCLUSION_REASONS) + " |",
            "|---|---|---|---|" + "---|" * len(EXCLUSION_REASONS)]
    for r in rows:
        if r["model"] in ("cs", "still"):
            continue
        ex = [str(r[f"excluded_{k.replace(' ', '_').replace('-', '_')}"]) for k in EXCLUSION_REASONS]
        out.append(f"| {r['model']} | {_intervals_label(r['t_a_ms'], r['t_b_ms'])} | {r['frames']} | "
                   f"{r['frames_checked']} | " + " | ".join(ex) + " |")
    if res.unavailable:
        out += ["", "Unavailable models: " + "; ".join(f"{k}: {v}" for k, v in res.unavailable.items())]
    if res.failed:
        out += ["", "Recordings that could not be read: " + "; ".join(f"{k}: {v}" for k, v in res.failed.items())]
    out += ["", f"Wall time {res.wall_seconds:.0f} s with {res.workers} worker(s); {len(res.recordings)} recordings.",
            "", "Data quality per recording:", ""]
    out += [f"- `{r.source}`: {r.data_quality}; {r.n_usable} usable frames; {r.seconds:.0f} s" for r in res.recordings]
    return "\n".join(out) + "\n"


def table2_markdown(res: ConformanceResult) -> str:
    rows = res.table2()
    models = [m for m in res.models() if m != "cs"]
    hw = max((r["max_mc_half_width_m3"] for r in rows), default=0.0)
    mhw = max((r["mean_half_width_m3"] for r in rows if r["frames"]), default=0.0)
    out = ["# Table II: mean occupancy volume (m³), both arms / whole body", "",
           f"Every {res.config.volume_stride}th usable frame (joint-space models: of those with a prediction); "
           f"Monte Carlo, {res.config.volume_samples} samples per frame; each frame's estimate is within "
           f"{100 * hoeffding_half_width(res.config.volume_samples, res.config.volume_confidence):.2f} % of its "
           f"bounding box (at most {hw:.4f} m³) with probability {res.config.volume_confidence} (Hoeffding); "
           f"each mean, from all its frames' independent samples, within {mhw:.4f} m³ (worst table entry; "
           "`mean_half_width_m3` per entry in table2.csv).", "",
           "| interval (ms) | " + " | ".join(models) + " |", "|---|" + "---|" * len(models)]
    for a, b in res.config.intervals:
        a, b = round(a * 1000, 1), round(b * 1000, 1)
        cells = []
        for m in models:
            r = next(x for x in rows if x["model"] == m and (x["t_a_ms"], x["t_b_ms"]) == (a, b))
            cells.append(f"{r['mean_volume_arms_m3']:.3f} / {r['mean_volume_body_m3']:.3f}" if r["frames"] else "n/a")
        out.append(f"| {_intervals_label(a, b)} | " + " | ".join(cells) + " |")
    out += ["", "Frames per mean: " + ", ".join(
        f"{m} {max((r['frames'] for r in rows if r['model'] == m), default=0)}" for m in models)]
    return "\n".join(out) + "\n"


def plot(res: ConformanceResult, path: Path) -> None:
    """Containment and volume against the horizon ``t_b`` per model (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t1, t2 = res.table1(), res.table2()
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4))
    for m in res.models():
        pts = sorted((r["t_b_ms"], r["fraction_contained_strict"]) for r in t1 if r["model"] == m and r["frames_checked"])
        if pts:
            ax1.plot(*zip(*pts), marker="o", label=m)
        vs = sorted((r["t_b_ms"], r["mean_volume_arms_m3"]) for r in t2 if r["model"] == m and r["frames"])
        if vs:
            ax2.plot(*zip(*vs), marker="o", label=m)
    ax1.set_xlabel("t_b (ms)")
    ax1.set_ylabel("fraction of frames contained (own set, strict)")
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


def _json_safe(x: Any) -> Any:
    """NaN/inf -> None (``null``: strict JSON), numpy scalars -> Python numbers."""
    if isinstance(x, dict):
        return {str(k): _json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_safe(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return float(x) if math.isfinite(float(x)) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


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
        "check_times": {f"{a}:{b}": check_times(r.frame_rate, a, b) for a, b in res.config.intervals
                        for r in res.recordings[:1]},
        "frames_checked": {m: res.frames_note(m) for m in res.models()},
        "volume_stride": res.config.volume_stride, "expensive_stride": res.config.expensive_stride,
        "wall_seconds": res.wall_seconds, "workers": res.workers,
        "preset": res.config.preset_name, "cartesian_preset": res.config.cartesian.source, "unavailable": res.unavailable, "failed": res.failed,
        "recordings": [{"source": r.source, "frames": r.n_frames, "usable": r.n_usable, "quality": r.data_quality}
                       for r in res.recordings],
        "table1": res.table1(), "table2": res.table2(),
        "volume_error": {"samples": res.config.volume_samples, "confidence": res.config.volume_confidence,
                         "relative_half_width_of_box": hoeffding_half_width(res.config.volume_samples,
                                                                            res.config.volume_confidence)},
    }
    _atomic_write(files["summary"], json.dumps(_json_safe(summary), indent=2, allow_nan=False) + "\n")
    if make_plot:
        files["plot"] = out_dir / "conformance.png"
        plot(res, files["plot"])
    return files
