"""Ragaglia et al. swept-volume occupancy (section 3.3, Algorithms 1-2, eq. 41, Table 2).

Predictors:

- ``"ragaglia"`` (:class:`RagagliaPredictor`): joint intervals by Algorithm 1 from the estimated
  joint positions *and velocities* (acceleration bounds, velocity saturation, clipped to
  eqs. 34-35, eq. 40), the walking base by the sound displacement polygon of
  :mod:`safe_traj.human.reachability.walking`, then Algorithm 2 for the six limbs HD, THX, URA,
  LRA, ULA, LLA (parts ``head, thorax, r_upper_arm, r_forearm, l_upper_arm, l_forearm``);
- ``"ragaglia_pos"``: the positions-only variant of their ref. [26] (joint intervals from the
  maximum velocities only; Fig. 17 comparison): ``RagagliaPredictor(RagagliaParams(velocity_only=True))``.

Limb chains (innermost DOF first; the base last)::

    head   (neck, head)                     : rho, theta, base
    thorax (hip, neck, both shoulders)      : rho, theta, base
    upper arm (shoulder, elbow)             : alpha2, alpha1, rho, theta, base
    forearm (elbow, wrist)                  : alpha4, alpha3, alpha2, alpha1, rho, theta, base

(alpha3 rotates about the upper-arm axis, which contains both upper-arm endpoints: its sweep is
the identity there and is skipped.) Each volume is ``conv(vertices) (+) B(r)`` with ``r`` = the
Table 2 radius + the sweep slack (sagitta balls, base capsule radius, hull precision) + the
estimate's Cartesian position error bound of the part's points + (``ragaglia`` only) its velocity
error bound times ``t_b`` (first order: exact while the Jacobian is constant over the horizon).
``ragaglia_pos`` has no velocity term: its intervals use every velocity within the limits
(ref. [26]), so an error in the estimated velocity cannot make it miss the person.

Implementation (what makes it fast, each step exact or a proven enlargement):

- every revolute sweep is a stack of linear maps about a point of its axis
  (:func:`~.sweep.rotation_levels`: arc points, tangent-triangle apexes, or chords + sagitta
  ball), so a chain of sweeps is a product of small matrices applied to a handful of skeleton
  vectors -- no intermediate point clouds or hulls (product of exponentials with the current
  world axes, see :mod:`.sweep`). The arm chains (alpha4, alpha3, then alpha2, alpha1 on elbow
  and wrist together) are shared by upper arm and forearm; the tail (rho, theta about axes
  through the hip) is one ``(levels, 3, 3)`` product applied to all limbs at once;
- structure removes points exactly: the shoulder is on the alpha1-3 axes, the elbow on the
  alpha3-4 axes, the hip on the rho/theta axes (tested), and the neck (the shoulders' midpoint;
  every level map is affine) is dropped from the thorax core;
- the walking polygon is replaced by a centred capsule (2 offsets, ball <= ``base_capsule_tol``)
  or else by its enclosing rectangle on the principal axes (4 offsets, no ball): the tail
  multiplies every limb by the number of offsets;
- one Qhull call per volume with more than ``output_hull_threshold`` points, on a jittered copy
  without facet merging (:func:`~.sweep.hull_vertices`, proven slack < 1 nm).

Backends (``RagagliaPredictor(params, backend=...)``, default ``"compiled"`` when
``safe_traj._core`` is built): the C++ kernel ``src/human/ragaglia.hpp`` runs the same steps in
the same order (FK, Algorithm 1, walking polygon, level maps, arm chains, tail, base offsets,
radii incl. both error terms) in one call into buffers it owns, and builds the six
:class:`SweptVolume` in C++ (one read-only vertex array, views; coincident vertices merged by the
constructor's rule). Its hull is an exact Quickhull of the same jittered copy
:func:`~safe_traj.geometry.sweep.hull_vertices` hands to Qhull, deciding every orientation
against a bound on its own rounding error; when a point is within that bound of a face plane
it calls Qhull's C library with the same options ("Qt Q0", then "Qt"), and when Qhull refuses
too the Python reference runs (its SVD path for flat sets). Returned slacks are the reference's
constants, so the radii agree within 1e-12 m and the vertex sets are identical (tested on
random and recorded estimates, ``tests/human/test_ragaglia_compiled.py``). Input the kernel does
not take (bad interval, non-finite state, other error-bound shapes, ``base_capsule_tol = 0``) goes
to the reference, which raises the package's errors.

Measured cost (``safe-traj bench occupancy --json F``, key ``ragaglia_single_ms``, [0, 0.377] s,
100 Kalman-filtered frames of the HRC Vicon data, thread CPU time, shared 2-core machine at load
7-16): compiled median 0.08-0.09 ms, p99 0.54-0.69 ms; reference 1.4-1.9 ms, p99 3.3-4.0 ms
(under ``reference`` in the same JSON). The p99 comes from frames whose sweeps reach ~2,400
points before the output hull. The numpy path: Qhull ~1/3, building the six
:class:`SweptVolume` ~1/8, arm chains ~1/5, Algorithm 1 with the coupled shoulder clip ~1/12.

Conservative if (each assumption is the caller's to guarantee): every DOF's velocity and
acceleration stay within its own bounds independently (Alg. 1), the walking speeds/rates within
the body-frame ``x``/``y`` bounds (no backward walking with the Table 1 preset), the estimated
joint state is exact up to the estimate's Cartesian error bounds (position error: exact;
velocity error: to first order), and the human's body lies within the Table 2 radii of its skeleton segments.
Arc triangles are exact-or-larger because every sub-arc is < pi (``max_arc``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
import math
from functools import lru_cache

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import (
    BODY_PART_POINT_INDICES, BODY_PARTS, L1, L2, L3, L4, R1, R2, R3, R4, RHO, THETA, X, Y, HumanDimensions, HumanModel,
    PointIndex,
)
from safe_traj.human.occupancy.base import check_interval, group_name, resolve_backend
from safe_traj.geometry.sweep import (
    DEFAULT_MAX_ARC, hull_vertices, rotation_levels,
)
from safe_traj.human.reachability.joint import acceleration_bounded_intervals, velocity_bounded_intervals
from safe_traj.human.reachability.walking import base_displacement_polygon
from safe_traj.human.state import HumanEstimate
from safe_traj.geometry import sweep as _sweep


try:  # the compiled extension is optional at import time (a source tree without a build)
    from safe_traj._core import RagagliaCore as _RagagliaCore
except ImportError:  # pragma: no cover - depends on the build
    _RagagliaCore = None

#: whether the compiled backend is importable (``safe_traj._core`` built with the Ragaglia kernel)
COMPILED_AVAILABLE: bool = _RagagliaCore is not None
#: the compiled kernel's hull: its own exact incremental hull of the jittered copy (falls back to
#: Qhull "Qt Q0" when a test is within its floating-point error bound), else Qhull only
OWN_HULL: bool = True
#: SweptVolume objects can be filled in without re-running the validating constructor
_FAST = not hasattr(SweptVolume, "__slots__")


def default_backend() -> str:
    """``"compiled"`` when ``safe_traj._core`` is built, else ``"reference"``."""
    return resolve_backend(None, COMPILED_AVAILABLE, "Ragaglia occupancy")


def _resolve_backend(backend: str | None) -> str:
    return resolve_backend(backend, COMPILED_AVAILABLE, "Ragaglia occupancy")

#: DOFs swept for each limb, innermost first (the base translation follows).
LIMB_CHAINS: dict[str, tuple[int, ...]] = {
    "head": (RHO, THETA),
    "thorax": (RHO, THETA),
    "r_upper_arm": (R2, R1, RHO, THETA),
    "r_forearm": (R4, R3, R2, R1, RHO, THETA),
    "l_upper_arm": (L2, L1, RHO, THETA),
    "l_forearm": (L4, L3, L2, L1, RHO, THETA),
}


@dataclass(frozen=True)
class RagagliaParams:
    """Parameters of the Ragaglia predictors (validated).

    ``limits``: joint bounds (default Table 1); ``head_radius, thorax_radius, upper_arm_radius,
    forearm_radius`` (m): Table 2; ``max_arc`` (rad, < pi): largest arc per enclosing triangle;
    ``velocity_only``: positions-only variant of ref. [26]; ``hull_threshold``: recompute the
    hull after a limb-specific sweep only when more vertices than this, and before the shared
    rho/theta/base tail when more than ``tail_hull_threshold``, and the output volume when more
    than ``output_hull_threshold`` (speed/vertex-count trade-off; interior points are harmless);
    ``sagitta_tol`` (m): an arc may be enclosed by chords plus a
    ball of its sagitta up to this size instead of tangent triangles (fewer vertices; 0 = the
    paper's triangles only); ``base_capsule_tol`` (m): the base displacement polygon is replaced
    by an enclosing segment + ball when that ball is at most this, else by its enclosing
    rectangle (0 = exact polygon). ``positions_only_alternative_m`` (m): when the velocity
    term (velocity error bound x t_b) of some part exceeds this, ``ragaglia`` also returns the
    ``ragaglia_pos`` volumes as *alternatives* (same groups; the controller keeps, per robot link,
    the less restrictive one, each being sound): a track whose velocity is still uncertain (a
    person who just entered) is enclosed by the positions-only sweep instead of a ball of
    radius velocity-bound x t_b (``inf`` = never).
    """

    limits: HumanLimits = field(default_factory=HumanLimits.ragaglia2018)
    head_radius: float = 0.12
    thorax_radius: float = 0.15
    upper_arm_radius: float = 0.07
    forearm_radius: float = 0.07
    max_arc: float = DEFAULT_MAX_ARC
    velocity_only: bool = False
    hull_threshold: int = 400
    tail_hull_threshold: int = 48
    sagitta_tol: float = 0.005
    base_capsule_tol: float = 0.02
    output_hull_threshold: int = 24
    positions_only_alternative_m: float = 0.5

    def __post_init__(self) -> None:
        if not isinstance(self.limits, HumanLimits):
            raise ConfigurationError("RagagliaParams.limits must be HumanLimits")
        for n in ("head_radius", "thorax_radius", "upper_arm_radius", "forearm_radius"):
            v = float(getattr(self, n))
            if not np.isfinite(v) or v < 0:
                raise ConfigurationError(f"RagagliaParams.{n} must be >= 0 m, got {getattr(self, n)!r}")
            object.__setattr__(self, n, v)
        if not 0.0 < float(self.max_arc) < np.pi:
            raise ConfigurationError(f"RagagliaParams.max_arc must be in (0, pi) rad, got {self.max_arc!r}")
        for n in ("sagitta_tol", "base_capsule_tol"):
            v = float(getattr(self, n))
            if not np.isfinite(v) or v < 0 or v > 0.1:
                raise ConfigurationError(f"RagagliaParams.{n} must be within 0..0.1 m, got {getattr(self, n)!r}")
        v = float(self.positions_only_alternative_m)
        if math.isnan(v) or v < 0:
            raise ConfigurationError(f"RagagliaParams.positions_only_alternative_m must be >= 0 m (inf = never), got {v!r}")
        if int(self.tail_hull_threshold) < 4:
            raise ConfigurationError(f"RagagliaParams.tail_hull_threshold must be >= 4, got {self.tail_hull_threshold!r}")
        for n in ("hull_threshold", "output_hull_threshold"):
            if int(getattr(self, n)) < 4:
                raise ConfigurationError(f"RagagliaParams.{n} must be >= 4, got {getattr(self, n)!r}")

    @classmethod
    def ragaglia2018(cls, velocity_only: bool = False) -> "RagagliaParams":
        """Table 1 limits and Table 2 radii."""
        return cls(limits=HumanLimits.ragaglia2018(), velocity_only=velocity_only)

    def radius(self, part: str) -> float:
        if part == "head":
            return self.head_radius
        if part == "thorax":
            return self.thorax_radius
        return self.upper_arm_radius if part.endswith("upper_arm") else self.forearm_radius


@lru_cache(maxsize=64)
def _model_for(dims: HumanDimensions) -> HumanModel:
    return HumanModel(dims)


class RagagliaPredictor:
    """Ragaglia et al. Algorithm 2 swept volumes over ``[t_a, t_b]`` (see the module docstring).

    ``predict`` returns six :class:`SweptVolume` (one per body part), ``model = name``.

    ``backend``: ``"compiled"`` (the C++ kernel of ``safe_traj._core``, ``src/human/ragaglia.hpp``:
    the same operations in the same order, Qhull's C library with the same options and jitter as
    :func:`~safe_traj.geometry.sweep.hull_vertices`), ``"reference"`` (this module's numpy code, the
    oracle), or None (compiled when built). The compiled kernel hands any input it does not take
    (bad interval, non-finite state, an error bound of another shape, ``base_capsule_tol = 0``, a
    set Qhull refuses) to the reference, which validates, raises or uses its flat-set path: same
    results, same errors (``tests/human/test_ragaglia_compiled.py``).
    """

    def __init__(self, params: RagagliaParams | None = None, backend: str | None = None) -> None:
        self.params = params if params is not None else RagagliaParams.ragaglia2018()
        self.name = "ragaglia_pos" if self.params.velocity_only else "ragaglia"
        self.backend = _resolve_backend(backend)
        self._positions_only = None
        if not self.params.velocity_only and math.isfinite(self.params.positions_only_alternative_m):
            from dataclasses import replace

            self._positions_only = RagagliaPredictor(replace(self.params, velocity_only=True), backend=self.backend)
        self._group_cache: dict[int, list[str]] = {}
        self._core = self._make_core() if self.backend == "compiled" else None

    def __getstate__(self) -> dict:
        """Pickle without the compiled kernel (rebuilt from the parameters on unpickling)."""
        state = self.__dict__.copy()
        state.pop("_core", None)
        state["_group_cache"] = {}
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self.backend == "compiled" and not COMPILED_AVAILABLE:  # pragma: no cover - unbuilt receiver
            self.backend = "reference"
        self._core = self._make_core() if self.backend == "compiled" else None

    def _make_core(self, own_hull: bool | None = None):
        """The compiled kernel for these parameters (the same limits, radii and hull constants);
        ``own_hull``: see :data:`OWN_HULL` (default)."""
        prm = self.params
        a = prm.limits.arrays()
        lim = np.concatenate([a[k] for k in ("pos_min", "pos_max", "vel_min", "vel_max", "acc_min", "acc_max")])
        return _RagagliaCore(
            lim.tolist(), [int(b) for b in a["periodic"]], bool(prm.limits.coupled_shoulder),
            [prm.radius(part) for part in BODY_PARTS], float(prm.max_arc), bool(prm.velocity_only),
            int(prm.hull_threshold), int(prm.tail_hull_threshold), int(prm.output_hull_threshold),
            float(prm.sagitta_tol), float(prm.base_capsule_tol), _sweep.QHULL_SLACK_M,
            _sweep.QHULL_SLACK_M + _sweep.JITTER_SLACK_M, _sweep.jitter_offsets(),
            OWN_HULL if own_hull is None else bool(own_hull))

    def _groups(self, human_id: int) -> list[str]:
        g = self._group_cache.get(human_id)
        if g is None:
            g = self._group_cache[human_id] = [group_name(human_id, part) for part in BODY_PARTS]
        return g

    def joint_intervals(self, estimate: HumanEstimate, t_a: float, t_b: float) -> tuple[np.ndarray, np.ndarray]:
        """Algorithm 1 (+ eq. 40) or the ref. [26] intervals, ``(lo, hi)`` of shape ``(12,)``."""
        lim = self.params.limits
        if self.params.velocity_only:
            return velocity_bounded_intervals(estimate.p, lim, t_a, t_b)
        return acceleration_bounded_intervals(estimate.p, estimate.pdot, lim, t_a, t_b)

    def base_polygon(self, estimate: HumanEstimate, t_a: float, t_b: float, hull: bool = True) -> np.ndarray:
        """Vertices of the base displacement polygon (m, z = 0); ``hull=False``: its generating points."""
        p, pd = estimate.p, estimate.pdot
        return base_displacement_polygon(p[THETA], pd[X], pd[Y], pd[THETA], self.params.limits, t_a, t_b,
                                         self.params.max_arc, velocity_only=self.params.velocity_only, hull=hull)

    def _levels(self, axis: np.ndarray, lo: float, hi: float, r_max: float) -> tuple[np.ndarray, float]:
        return rotation_levels(axis, lo, hi, r_max, self.params.max_arc, self.params.sagitta_tol)

    def _base_offsets(self, base: np.ndarray) -> tuple[np.ndarray, float]:
        """Translations (z = 0) whose hull, plus a ball of the returned radius (m), contains the
        base displacement polygon ``conv(base)``:

        - a segment along the polygon's principal axis, centred in the extent across it, plus a
          ball of half that extent, when that ball is ``<= base_capsule_tol`` (2 offsets; every
          point is within the half extent of the segment);
        - otherwise, if ``base_capsule_tol > 0``, the rectangle spanned by the extreme projections
          on the polygon's principal axis and its in-plane normal (4 offsets, contains every
          point, no ball): the tail multiplies every limb's count by the number of offsets, and a
          polygon has 5-10;
        - ``base_capsule_tol = 0``: the exact polygon (its 2-D hull).
        """
        tol = self.params.base_capsule_tol
        if tol <= 0.0:
            return hull_vertices(base)  # planar: 2-D hull (slack > 0 only if nearly collinear)
        # principal axis of the (z = 0) points in closed form (2x2 covariance); any axis would be
        # sound, the principal one keeps the capsule thin
        xy = base[:, :2]
        X = xy - xy.mean(axis=0)
        sxx, syy, sxy = float(X[:, 0] @ X[:, 0]), float(X[:, 1] @ X[:, 1]), float(X[:, 0] @ X[:, 1])
        ang = 0.5 * math.atan2(2.0 * sxy, sxx - syy)
        e = np.array([math.cos(ang), math.sin(ang), 0.0])
        n = np.array([-e[1], e[0], 0.0])
        s, t = base @ e, base @ n
        s0, s1, t0, t1 = float(s.min()), float(s.max()), float(t.min()), float(t.max())
        rb = 0.5 * (t1 - t0)
        if rb <= tol:  # segment along e through the middle of the extent across it
            tm = 0.5 * (t0 + t1)
            if s1 - s0 <= 1e-12:  # a point (e.g. t_b = 0): one offset, no duplicated vertices
                return (0.5 * (s0 + s1) * e + tm * n)[None, :], rb + 0.5 * (s1 - s0)
            return np.array([s0 * e + tm * n, s1 * e + tm * n]), rb
        return np.array([s0 * e + t0 * n, s1 * e + t0 * n, s1 * e + t1 * n, s0 * e + t1 * n]), 0.0

    def _arm(self, sh: np.ndarray, el: np.ndarray, wr: np.ndarray, axes: np.ndarray, dlo: np.ndarray,
             dhi: np.ndarray) -> tuple[np.ndarray, np.ndarray, float, float]:
        prm = self.params
        return arm_chain(sh, el, wr, axes, dlo, dhi, prm.max_arc, prm.sagitta_tol, prm.hull_threshold)

    def predict(self, estimate: HumanEstimate, t_a: float, t_b: float) -> list[SweptVolume]:
        """Six volumes (``BODY_PARTS`` order) over ``[t_a, t_b]`` (s after the estimate), plus the
        positions-only alternatives when the velocity term exceeds ``positions_only_alternative_m``."""
        core = self._core
        if core is not None and _FAST:
            d = _model_for(estimate.dimensions)._d
            if core.predict(estimate, d, t_a, t_b) == 0:
                hid = int(estimate.human_id)
                out = core.volumes(SweptVolume, _PARTS, self.name, self._groups(hid))
                if self._positions_only is not None:
                    vb = estimate.velocity_error_bound
                    vmax = vb if type(vb) is float else float(np.max(vb))
                    if vmax * float(t_b) > self.params.positions_only_alternative_m:
                        out += self._positions_only.predict(estimate, t_a, t_b)
                return out
        return self._predict_reference(estimate, t_a, t_b)

    def _predict_reference(self, estimate: HumanEstimate, t_a: float, t_b: float) -> list[SweptVolume]:
        """:meth:`predict` in numpy (the reference oracle)."""
        t_a, t_b = check_interval(t_a, t_b)
        prm = self.params
        p = estimate.p
        lo, hi = self.joint_intervals(estimate, t_a, t_b)
        dlo, dhi = lo - p, hi - p
        base = self.base_polygon(estimate, t_a, t_b, hull=False)
        fr = _model_for(estimate.dimensions).frames_single(p)
        pts, axes, origins = fr.points[0], fr.axes[0], fr.origins[0]
        err = estimate.position_error()
        verr = estimate.velocity_error()
        hip = pts[PointIndex.HIP]
        slack = np.zeros(len(BODY_PARTS))
        # limb point sets relative to the hip (the rho and theta axes pass through it). The thorax
        # core conv(hip, neck, shoulders) = conv(hip, shoulders): the neck is the shoulders'
        # midpoint and every level map is affine. The hip is on both tail axes: base only.
        sets: list[np.ndarray] = [pts[[PointIndex.NECK, PointIndex.HEAD]] - hip,
                                  pts[[PointIndex.R_SHOULDER, PointIndex.L_SHOULDER]] - hip]
        for k, (sh_i, el_i, wr_i, dofs) in enumerate(_ARM_POINTS):
            sh = pts[sh_i]
            E, W, s_up, s_wr = self._arm(sh, pts[el_i], pts[wr_i], axes[list(dofs)], dlo[list(dofs)],
                                         dhi[list(dofs)])
            s_fore = max(s_up, s_wr)
            off = sh - hip
            sets.append(np.concatenate([off[None, :], E + off]))
            sets.append(np.concatenate([E + off, W + off]))
            slack[2 + 2 * k] = s_up
            slack[3 + 2 * k] = s_fore
        for k, s in enumerate(sets):  # the tail multiplies the count by >= 4 x the base offsets
            if len(s) > prm.tail_hull_threshold:
                sets[k], hs = hull_vertices(s, jitter=True)
                slack[k] += hs
        counts = np.array([len(s) for s in sets])
        starts = np.r_[0, np.cumsum(counts)[:-1]]
        P = np.concatenate(sets)
        # shared tail: rho then theta about axes through the hip, all limbs in one pass
        T = None
        for j in (RHO, THETA):
            u = axes[j]
            Q = P if T is None else np.einsum("lij,nj->lni", T, P).reshape(-1, len(P), 3)
            pr = Q - (Q @ u)[..., None] * u
            rr = np.einsum("...i,...i->...", pr, pr).reshape(-1, len(P)).max(axis=0)
            r_limb = np.sqrt(np.maximum.reduceat(rr, starts))
            A, f = self._levels(u, dlo[j], dhi[j], float(r_limb.max()))
            slack += r_limb * f
            T = A if T is None else (A[:, None] @ T[None]).reshape(-1, 3, 3)
        X = np.einsum("lij,nj->lni", T, P)  # (levels, n, 3) relative to the hip
        offsets, bs = self._base_offsets(base)
        slack += bs
        offsets = offsets + hip
        out = []
        for k, part in enumerate(BODY_PARTS):
            Xk = X[:, starts[k]:starts[k] + counts[k]]
            V = (offsets[:, None, None, :] + Xk[None]).reshape(-1, 3)
            if part == "thorax":
                V = np.concatenate([offsets, V])
            hs = 0.0
            if len(V) > prm.output_hull_threshold:
                V, hs = hull_vertices(V, jitter=True)
            idx = list(BODY_PART_POINT_INDICES[part])
            r = prm.radius(part) + slack[k] + hs + float(err[idx].max())
            if not prm.velocity_only:  # ref. [26] uses no velocity: every rate within the limits is swept
                r += float(verr[idx].max()) * t_b
            out.append(SweptVolume(V, r, part=part, model=self.name, group=group_name(estimate.human_id, part)))
        if self._positions_only is not None and float(verr.max()) * t_b > prm.positions_only_alternative_m:
            out += self._positions_only._predict_reference(estimate, t_a, t_b)
        return out


_PARTS: list[str] = list(BODY_PARTS)

#: per arm: shoulder, elbow, wrist point indices and the DOFs alpha1..alpha4
_ARM_POINTS = (
    (PointIndex.R_SHOULDER, PointIndex.R_ELBOW, PointIndex.R_WRIST, (R1, R2, R3, R4)),
    (PointIndex.L_SHOULDER, PointIndex.L_ELBOW, PointIndex.L_WRIST, (L1, L2, L3, L4)),
)


def arm_chain(sh: np.ndarray, el: np.ndarray, wr: np.ndarray, axes: np.ndarray, dlo: np.ndarray, dhi: np.ndarray,
              max_arc: float = DEFAULT_MAX_ARC, sagitta_tol: float = 0.0, hull_threshold: int = 400,
              wrist: bool = True) -> tuple[np.ndarray, np.ndarray, float, float]:
    """Sweep of one arm through alpha4, alpha3, alpha2, alpha1 (Alg. 2, innermost first).

    ``sh, el, wr``: shoulder, elbow, wrist (m); ``axes (4, 3)``: the world axes of alpha1..alpha4
    at the current configuration, ``dlo, dhi (4,)``: the joint box relative to the current values
    (rad). Returns ``(E, W, s_el, s_wr)``: elbow and wrist vertex sets relative to the shoulder,
    and slack radii (m) such that every reachable elbow lies in ``conv(E) (+) B(s_el)`` and every
    reachable wrist in ``conv(W) (+) B(s_wr)`` (relative to the shoulder), so a segment between
    them lies in ``conv(E u W) (+) B(max(s_el, s_wr))``. The shoulder is on the alpha1..alpha3
    axes and the elbow on the alpha3 (upper-arm line) and alpha4 axes, so they are not swept by
    those. Each sweep is a stack of level maps (:func:`~.sweep.rotation_levels`).
    ``wrist=False``: the elbow only (``W`` empty, ``s_wr = 0``; levels chosen for the elbow).
    """
    if not wrist:
        Y = (el - sh)[None, :]
        s_el = 0.0
        for k in (1, 0):
            u = axes[k]
            re = math.sqrt(max(float((np.einsum("ij,ij->i", Y, Y) - (Y @ u) ** 2).max()), 0.0))
            A, f = rotation_levels(u, dlo[k], dhi[k], re, max_arc, sagitta_tol)
            s_el += re * f
            Y = (Y @ A.transpose(0, 2, 1)).reshape(-1, 3)
        return Y, np.empty((0, 3)), s_el, 0.0
    w0 = wr - el
    u = axes[3]
    d = float(w0 @ u)
    r = math.sqrt(max(float(w0 @ w0) - d * d, 0.0))
    A, f = rotation_levels(u, dlo[3], dhi[3], r, max_arc, sagitta_tol)
    s_wr = r * f
    W = A @ w0  # alpha4 about the elbow, (L4, 3)
    u = axes[2]  # alpha3: about the upper-arm line, which contains the elbow
    d = W @ u
    r = math.sqrt(max(float((np.einsum("ij,ij->i", W, W) - d * d).max()), 0.0))
    A, f = rotation_levels(u, dlo[2], dhi[2], r, max_arc, sagitta_tol)
    s_wr += r * f
    W = (W @ A.transpose(0, 2, 1)).reshape(-1, 3)
    if len(W) > hull_threshold:
        W, hs = hull_vertices(W, jitter=True)
        s_wr += hs
    # alpha2, alpha1 about the shoulder: elbow rows [:ne] and wrist rows in one array
    Y = np.concatenate([(el - sh)[None, :], (el - sh) + W])
    ne = 1
    s_el = 0.0
    for k in (1, 0):
        u = axes[k]
        d = Y @ u
        rr = np.einsum("ij,ij->i", Y, Y) - d * d
        re = math.sqrt(max(float(rr[:ne].max()), 0.0))
        rw = math.sqrt(max(float(rr[ne:].max()), 0.0))
        A, f = rotation_levels(u, dlo[k], dhi[k], max(re, rw), max_arc, sagitta_tol)
        s_el += re * f
        s_wr += rw * f
        Z = Y @ A.transpose(0, 2, 1)  # (L, n, 3)
        Y = np.concatenate([Z[:, :ne].reshape(-1, 3), Z[:, ne:].reshape(-1, 3)])
        ne *= len(A)
        if len(Y) - ne > hull_threshold:
            Wr, hs = hull_vertices(Y[ne:], jitter=True)
            s_wr += hs
            Y = np.concatenate([Y[:ne], Wr])
    return Y[:ne], Y[ne:], s_el, s_wr


def ragaglia_predictor(velocity_only: bool = False, backend: str | None = None) -> RagagliaPredictor:
    """``"ragaglia"`` (default) or ``"ragaglia_pos"`` with the ``ragaglia2018`` preset."""
    return RagagliaPredictor(RagagliaParams.ragaglia2018(velocity_only=velocity_only), backend=backend)
