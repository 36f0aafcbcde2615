"""Per-run metrics: ground-truth safety, independent constraint checks, summary and atomic files.

A run folder holds (all written atomically: temp file + ``os.replace``):

- ``metrics.json``: the summary (:data:`METRICS_KEYS` at least). Written with ``partial: true``
  when the run starts and rewritten at the end; a run interrupted by Ctrl-C or a crash
  rewrites it with ``partial: true`` and whatever was measured so far, and a killed process
  leaves the initial ``partial: true`` file: never a half-written file that looks complete.
- ``ticks.csv``: one row per 4 ms tick (:data:`TICK_COLUMNS` + per-human columns), a plain CSV
  with a header that ``pandas.read_csv`` reads without options.
- ``volumes.json``: occupancy snapshots for plots and the viewer; ``config.json``: the scenario.

**True safety** is measured against the ground-truth body, not against any prediction: the
minimum distance between the robot's link capsules and the human's body capsules with the
Ragaglia et al. Table 2 radii (head 0.12 m, thorax 0.15 m, arms 0.07 m; the parts of
:data:`safe_traj.human.model.BODY_PART_POINT_INDICES` built from the true skeleton points), computed
with exact segment-segment / segment-triangle geometry (:func:`true_separation`). A contact is a tick
with true separation <= 0.

**Violations** are re-derived independently of the controller's pre-processing and QP
(:class:`RowChecker`): for every moving link and every volume, the rows of Ragaglia et al.
eqs. (2)-(5) evaluated from the end-point velocities ``v_a = J_a w``, ``v_b = J_b w`` of the
executed next velocity ``w``: ``T_s v_aᵀ(r - r_a) <= f`` and
``T_s [v_bᵀ(r - r_a) - (r_b - r_a)ᵀ v_a] <= f`` with ``f = max(0, d - Δ)²`` (d from coal, Δ = radii
+ margin). A group of alternatives is violated only when every member is (any one suffices).
A tick counts as a violation when some row is exceeded by more than ``tolerance`` (relative to
the row's norm) while the controller was not braking.

The loop runs both checks compiled (:mod:`safe_traj.sim.truth`, ``src/sim_check.cpp``: exact
geometry, the body as arrays, its own GJK for the row check); :func:`true_separation` and
:class:`RowChecker` here are the numpy/coal reference oracles the tests hold them to
(``run_simulation(..., check_backend="reference")`` runs them in the loop).
"""

from __future__ import annotations

import csv
import io
import json
import math
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from safe_traj.atomic_file import write_text_atomic

from safe_traj.geometry.distance import LinkShapes, VolumeCollisionCache, capsule_volume_distance, segment_transform
from safe_traj.geometry.exact import (  # noqa: F401 (segment_triangle_distance re-exported)
    point_triangle_distance, points_segments_distance, segment_triangle_distance, segments_flat_hull_distance,
    segments_points_distance,
)
from safe_traj.geometry.volume import SweptVolume
from safe_traj.sim.records import TICK_COLUMNS  # noqa: F401 (the columns are TickRecord's fields)

#: keys every metrics.json has (the issue's list); more keys may follow.
METRICS_KEYS: tuple[str, ...] = (
    "controller", "predictor", "behaviour", "seed", "pieces_total", "pieces_placed", "completed", "cycle_time_s",
    "simulated_s", "ticks", "stopped_fraction", "stopped_within_0p5m_fraction", "path_deviation_max_m",
    "path_deviation_mean_m", "min_true_distance_m", "min_volume_distance_m", "contacts", "contacts_robot_moving",
    "contacts_robot_at_rest", "contacts_joint_moving", "min_true_distance_moving_m",
    "violations", "brake_ticks", "qp_retries", "qp_failures", "shield_overrides", "human_out_of_bounds_ticks",
    "untracked_human_ticks", "tick_ms", "occupancy_ms", "fusion_ms", "sensing", "partial",
)

#: a robot joint speed below this (rad/s, every joint) counts as at rest (contacts_robot_moving).
STOP_SPEED = 1e-3
#: a contact is *robot-moving* when some robot link point in contact approaches the body faster than
#: this (m/s, its velocity along the separation direction, :func:`robot_approach_speed`); otherwise
#: it is *at rest* (a person walking into a stopped or receding robot). ``contacts_joint_moving``
#: keeps the former criterion (any joint above :data:`STOP_SPEED`).
APPROACH_SPEED = 1e-3
#: "stopped" for the time fractions: TCP slower than this (m/s) while the nominal timing law at the
#: current path time is faster than it (a null velocity where the task wants motion; the slow
#: starts and ends of the quintic segments do not count; a robot crawling at < 1 cm/s does no work).
STOP_TCP_SPEED = 0.01
#: the true body this close (m) to a robot capsule counts as at the arm (stopped-near breakdown)
BODY_AT_ARM_DISTANCE = 0.1
#: the paper's headline distance (m): fraction of time stopped while the occupancy is this close.
NEAR_DISTANCE = 0.5


# ============================================================================ atomic files
def _atomic_write_text(path: Path, text: str) -> None:
    write_text_atomic(path, text)


def jsonable(x: Any) -> Any:
    """``x`` with numpy arrays/scalars as lists/numbers, dict keys as strings and non-finite
    floats as None (JSON has no NaN/inf), for ``json.dumps``."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        v = float(x)
        return v if math.isfinite(v) else None
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.bool_,)):
        return bool(x)
    return x


def write_json_atomic(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as JSON (non-finite floats become null) via a temp file and ``os.replace``."""
    _atomic_write_text(Path(path), json.dumps(jsonable(obj), indent=2, sort_keys=False) + "\n")


def write_csv_atomic(path: str | Path, header: Sequence[str], rows: Iterable[Sequence[Any]]) -> None:
    """Write a header + rows CSV atomically (floats with repr precision, booleans as 0/1)."""
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow(header)
    for r in rows:
        w.writerow([int(v) if isinstance(v, (bool, np.bool_)) else v for v in r])
    write_text_atomic(path, buf.getvalue())


def read_metrics(run_dir: str | Path) -> dict[str, Any]:
    return json.loads((Path(run_dir) / "metrics.json").read_text())


# ============================================================================ true safety
def true_separation(ra: np.ndarray, rb: np.ndarray, rr: np.ndarray, body: Sequence[SweptVolume]) -> float:
    """Minimum separation (m) between robot capsules (segments ``ra``-``rb``, radii ``rr``) and body
    volumes with 1 (ball), 2 (capsule) or 3-4 coplanar (thorax triangle/quad) vertices; <= 0 is contact.

    Exact. Parts are visited in the order of a cheap lower bound (the distance to a bounding sphere
    of the part: centroid, farthest vertex + radius); a part whose bound is not below the best
    separation found so far cannot be the minimum and is skipped (the result is unchanged).
    """
    bounds = []
    for v in body:
        V = v.vertices
        c = V.mean(axis=0)
        R = float(np.max(np.linalg.norm(V - c, axis=1))) + v.radius
        lb = float(np.min(segments_points_distance(ra, rb, np.broadcast_to(c, ra.shape)) - rr)) - R
        bounds.append((lb, v))
    bounds.sort(key=lambda x: x[0])
    best = math.inf
    for lb, v in bounds:
        if lb >= best:
            break
        best = min(best, float(np.min(segments_flat_hull_distance(ra, rb, v.vertices) - rr - v.radius)))
    return best


def _part_distance(P: np.ndarray, W: np.ndarray) -> np.ndarray:
    """Distance (m) from points ``P (n, 3)`` to the flat hull of a body part's vertices ``W (k, 3)``
    (a point, a segment, or the triangles of every 3 coplanar vertices), radius not included."""
    if W.shape[0] <= 2:
        return points_segments_distance(P, W[0], W[-1])
    k = W.shape[0]
    tri = np.array([(i, j, l) for i in range(k) for j in range(i + 1, k) for l in range(j + 1, k)])
    return point_triangle_distance(P, W[tri[:, 0]], W[tri[:, 1]], W[tri[:, 2]]).min(axis=1)


def robot_approach_speed(ra: np.ndarray, rb: np.ndarray, va: np.ndarray, vb: np.ndarray, rr: np.ndarray,
                         body: Sequence[SweptVolume], samples: int = 21, h: float = 1e-6) -> tuple[float, float]:
    """How fast the robot itself moves toward the body where they are in contact (or closest).

    Each capsule axis ``ra``-``rb`` (m) is sampled at ``samples`` points whose velocities are
    interpolated from the end-point velocities ``va = J_a qdot``, ``vb = J_b qdot`` (m/s; exact for
    a rigid link: the capsule end-point Jacobians). For every sample and body part the separation
    direction is the gradient ``n`` of the distance to the part (central differences, step ``h``;
    the unit vector from the part's nearest point to the sample) and the approach speed is
    ``-v . n``. Returns ``(approach, gap)``: the largest approach speed (m/s) over the sample/part
    pairs in contact (surface gap <= 0), or that of the closest pair when no sample is in contact
    (a contact between samples), and that pair's gap (m). Only the robot's velocity enters: a person
    walking into a robot at rest gives 0 (an at-rest contact, which ISO/TS 15066 allows), a robot
    moving away from the body gives < 0.
    """
    s = np.linspace(0.0, 1.0, samples)[:, None, None]
    P = (ra[None] + s * (rb - ra)[None]).reshape(-1, 3)
    V = (va[None] + s * (vb - va)[None]).reshape(-1, 3)
    R = np.broadcast_to(rr[None], (samples, rr.size)).reshape(-1)
    E = np.eye(3) * h
    best_in, best_gap, best_any = -math.inf, math.inf, -math.inf
    for vol in body:
        W = vol.vertices
        d = _part_distance(P, W)
        grad = np.stack([(_part_distance(P + E[i], W) - _part_distance(P - E[i], W)) / (2 * h) for i in range(3)], axis=1)
        appr = -np.einsum("ij,ij->i", V, grad)
        gap = d - R - vol.radius
        if np.any(gap <= 0):
            best_in = max(best_in, float(appr[gap <= 0].max()))
        j = int(np.argmin(gap))
        if gap[j] < best_gap:
            best_gap, best_any = float(gap[j]), float(appr[j])
    return (best_in if math.isfinite(best_in) else best_any), best_gap


# ============================================================================ independent row check
class RowChecker:
    """Independent evaluation of the safety rows for an executed next velocity (module docstring)."""

    def __init__(self, capsule_radii: np.ndarray, capsule_lengths: np.ndarray, moving: np.ndarray,
                 braking_time: float, safety_margin: float, tolerance: float = 1e-6) -> None:
        self.radii = np.asarray(capsule_radii, float)
        self.links = LinkShapes(self.radii, np.asarray(capsule_lengths, float))
        self.moving = np.asarray(moving, int)
        self.Ts = float(braking_time)
        self.margin = float(safety_margin)
        self.tol = float(tolerance)
        self.cache = VolumeCollisionCache()

    def max_violation(self, ra: np.ndarray, rb: np.ndarray, Ja: np.ndarray, Jb: np.ndarray,
                      w: np.ndarray, volumes: Sequence[SweptVolume]) -> float:
        """Largest normalised row excess (m, i.e. (lhs - f) / ‖row‖) over links and volumes,
        with alternatives resolved per link (a group counts with its best member); <= 0: all hold.

        Rows of eqs. (12)-(16) per volume vertex ``v`` and link ``l``:
        ``T_s (v - a)ᵀ J_a w <= f`` and ``T_s ((v - a)ᵀ J_b - (b - a)ᵀ J_a) w <= f`` with
        ``f = max(d - margin, 0)²`` and ``d`` the link-volume distance (coal). All vertices of
        all volumes are evaluated in one product per link; the distance is queried only for
        volumes with a positive left side (f >= 0 holds every other row)."""
        if not volumes:
            return -math.inf
        self.cache.begin_tick()
        counts = np.fromiter((len(v.vertices) for v in volumes), dtype=np.intp, count=len(volumes))
        starts = np.concatenate(([0], np.cumsum(counts)[:-1]))
        V = np.concatenate([v.vertices for v in volumes])
        groups: dict[str, list[int]] = {}
        mandatory = []
        for j, v in enumerate(volumes):
            (groups.setdefault(v.group, []) if v.group else mandatory).append(j)
        worst = -math.inf
        for l in self.moving:
            D = V - ra[l]
            ab = rb[l] - ra[l]
            RA = (D @ Ja[l]) * self.Ts  # (N, nv): first row of every vertex (eq. 12)
            RB = (D @ Jb[l] - ab @ Ja[l]) * self.Ts  # second row (eqs. 15-16)
            la, lb = RA @ w, RB @ w
            top = np.maximum(np.maximum.reduceat(la, starts), np.maximum.reduceat(lb, starts))
            exc = np.full(len(volumes), -math.inf)
            live = np.flatnonzero(top > 0.0)
            if live.size:
                tf = segment_transform(ra[l], rb[l])[0]
                na = np.maximum(np.linalg.norm(RA, axis=1), 1e-12)
                nb = np.maximum(np.linalg.norm(RB, axis=1), 1e-12)
                for j in live:
                    # coal's own distance, not the controller's lowered one: the check is independent of it
                    d = capsule_volume_distance(self.links, int(l), tf, self.cache.get(volumes[j]), lower_bound=False)
                    f = max(d - self.margin, 0.0) ** 2  # d already includes both radii
                    s = slice(starts[j], starts[j] + counts[j])
                    exc[j] = max(float(np.max((la[s] - f) / na[s])), float(np.max((lb[s] - f) / nb[s])))
            if mandatory:
                worst = max(worst, float(exc[mandatory].max()))
            for members in groups.values():
                worst = max(worst, float(exc[members].min()))
        return worst


# ============================================================================ summary
def percentile_summary(values: Sequence[float]) -> dict[str, float | None]:
    a = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if a.size == 0:
        return {"median": None, "p99": None, "max": None}
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max())}


def summarise(cols: dict[str, np.ndarray], *, dt: float) -> dict[str, Any]:
    """Aggregate the per-tick columns into the time-based metrics (fractions over ticks)."""
    n = int(cols["t"].size)
    out: dict[str, Any] = {"ticks": n, "simulated_s": n * dt}
    if n == 0:
        out.update(stopped_fraction=None, stopped_within_0p5m_fraction=None, path_deviation_max_m=None,
                   path_deviation_mean_m=None, min_true_distance_m=None, min_volume_distance_m=None)
        return out
    active = (cols["in_dwell"] == 0) & (cols["done"] == 0)
    stopped = (cols["stopped"] == 1) & active
    out["stopped_fraction"] = float(stopped.sum() / max(active.sum(), 1))
    near = active & (cols["min_volume_distance"] <= NEAR_DISTANCE)
    out["stopped_within_0p5m_fraction"] = float((stopped & near).sum() / near.sum()) if near.any() else None
    # the part of it with the true body within 0.1 m of a robot capsule (a person at or inside the
    # arm, e.g. walking into it): how much of the stopped-near time no controller that must be at
    # rest before any contact could have spent moving, seen from the ground truth
    touching = np.asarray(cols["min_true_distance"], float) <= BODY_AT_ARM_DISTANCE
    out["stopped_within_0p5m_body_at_arm_fraction"] = (float((stopped & near & touching).sum() / near.sum())
                                                       if near.any() else None)
    out["near_ticks"] = int(near.sum())
    dev = cols["path_deviation"]
    out["path_deviation_max_m"] = float(dev.max())
    out["path_deviation_mean_m"] = float(dev.mean())
    td = cols["min_true_distance"]
    out["min_true_distance_m"] = float(np.min(td)) if np.isfinite(td).any() else None
    vd = cols["min_volume_distance"]
    out["min_volume_distance_m"] = float(np.min(vd)) if np.isfinite(vd).any() else None
    return out


def _all_contained(points: np.ndarray, volumes: Sequence[SweptVolume]) -> bool:
    """Whether every point lies in some volume (exact ``SweptVolume.contains``, called only for the
    points not yet found inside, within the volume's bounding sphere and not within its radius of
    one of its vertices)."""
    inside = np.zeros(len(points), dtype=bool)
    for v in volumes:
        c, r = v.bounding_sphere()
        cand = ~inside & (np.linalg.norm(points - c, axis=1) <= r + 1e-9)
        if cand.any():  # quick accept: within the radius of a vertex (the hull's distance is no larger)
            near = np.min(np.linalg.norm(points[:, None, :] - v.vertices[None], axis=2), axis=1) <= v.radius
            inside |= cand & near
            cand &= ~near
        if cand.any():
            inside[cand] |= v.contains(points[cand])
            if inside.all():
                return True
    return bool(inside.all())


class OobDelayLog:
    """Out-of-bounds bookkeeping of a run (issue 14): ground-truth onsets vs the monitor's detections,
    and whether the predicted occupancies contained the person.

    An onset is a tick where a person's ground truth goes from within to beyond the model's bounds
    with no earlier onset still undetected. Its delay is counted (in ticks) to the first
    detection of that person at or after it: ``oob_detection_delay_ticks`` from the true onset
    (includes the sensing latency), ``oob_detection_delay_after_estimate_ticks`` from the first
    tick whose estimate of the person is at least as recent as the onset (the estimate "showing"
    it). ``oob_onsets_undetected`` counts onsets never detected (motion beyond the bounds by less
    than the estimate's error bound is not observable).

    Containment (the claim of :mod:`safe_traj.sim.occupancy`: a prediction made at ``t_p``
    encloses the person over ``[t_p, t_p + H]``): every prediction of the last ``horizon_s`` is
    kept, and while a person is beyond the bounds or within ``horizon_s`` after, the person's true
    skeleton points at this tick are tested against each (any volume of it). :meth:`update`
    returns ``(missed_any, missed_after_detection)``: some kept prediction misses a point; some
    prediction made while a detection episode was active (the fallback's, or in the mutant
    without fallback the regular model's) misses one (counters ``oob_uncontained_ticks`` and
    ``oob_uncontained_after_detection_ticks``). Predictions made before the detection can miss
    by construction: the monitor cannot see the future.
    """

    def __init__(self, n_humans: int, horizon_s: float) -> None:
        self.horizon_s = float(horizon_s)
        self._was = [False] * n_humans
        self._onset: list[tuple[int, float] | None] = [None] * n_humans
        self._est_k: list[int | None] = [None] * n_humans
        self._last_oob_t = [-math.inf] * n_humans
        self._preds: list[tuple[float, Sequence[SweptVolume], bool]] = []
        self.onsets = 0
        self.delays: list[int] = []
        self.delays_after_estimate: list[int] = []

    def update(self, k: int, t: float, oobs: Sequence[bool], last_est: dict[int, Any], detections: Sequence[Any],
               truth_pts: Sequence[np.ndarray], t_pred: float, volumes: Sequence[SweptVolume],
               in_episode: bool) -> tuple[bool, bool]:
        detected = {d.human_id for d in detections}
        if not self._preds or self._preds[-1][0] != t_pred:
            self._preds.append((t_pred, volumes, in_episode))
        self._preds = [p for p in self._preds if p[0] >= t - self.horizon_s - 1e-9]
        missed = missed_after = False
        for i, oob in enumerate(oobs):
            if oob and not self._was[i] and self._onset[i] is None:
                self._onset[i] = (k, t)
                self._est_k[i] = None
                self.onsets += 1
            self._was[i] = bool(oob)
            if oob:
                self._last_oob_t[i] = t
            on = self._onset[i]
            if on is not None:
                e = last_est.get(i)
                if self._est_k[i] is None and e is not None and e.t >= on[1] - 1e-9:
                    self._est_k[i] = k
                if i in detected:
                    self.delays.append(k - on[0])
                    self.delays_after_estimate.append(k - (self._est_k[i] if self._est_k[i] is not None else k))
                    self._onset[i] = None
            if t - self._last_oob_t[i] <= self.horizon_s:
                P = truth_pts[i]
                for _, vols, after in self._preds:
                    if not vols:
                        continue
                    if not _all_contained(P, vols):
                        missed = True
                        missed_after |= after
        return missed, missed_after
    def summary(self) -> dict[str, Any]:
        return {"oob_onsets": self.onsets,
                "oob_onsets_undetected": sum(o is not None for o in self._onset),
                "oob_detection_delay_ticks": list(self.delays),
                "oob_detection_delay_after_estimate_ticks": list(self.delays_after_estimate)}
