"""Pereira & Althoff section III-C joint-space occupancy ``Γ_JS`` (predictor ``"js"``).

1. Joint intervals of each arm's four DOFs (this model's ``alpha1..alpha4``, see
   :mod:`safe_traj.human.model`) over the ABSOLUTE interval ``[t_a, t_b]``: position, velocity
   and acceleration interval models intersected (III-C.3,
   :func:`~safe_traj.human.reachability.joint.pereira_intervals`), with the measurement
   uncertainties ``δq, δq̇`` in the initial sets.
2. Conversion to task space (III-C.4) with the sweep machinery of Ragaglia's Algorithm 2
   (:mod:`.sweep`): the arm segment is swept through ``alpha4, alpha3, alpha2, alpha1`` about
   their current world axes. This takes the place of the method of Pereira's ref. [22].
3. Moving shoulder frame (III-C.5): the result is put at the end of a revolute joint about the
   torso's angular-velocity axis ``b_S`` through the shoulder, range ``[|ω| t_a, |ω| t_b]``, and
   a prismatic joint along the shoulder velocity ``ẋ_S``, range ``[|ẋ_S| t_a, |ẋ_S| t_b]``.
4. Error ball (III-C.5): ``(a_S,max + u_max r_max) t_b² / 2`` for the non-constant frame
   velocities, plus (our addition, same argument) the shoulder position/velocity uncertainty
   ``δy + δẏ t_b``, the torso angle/rate uncertainty ``r_max (δφ + δω t_b)``.

Parts: ``r_upper_arm, r_forearm, l_upper_arm, l_forearm`` (radius ``arm_radius``, Pereira
III-A: 0.1 m), ``r_hand, l_hand`` (the swept wrist with ``hand_radius`` 0.205 m), and ``head``,
``thorax``. Pereira predicts head/torso with the Cartesian acceleration model; here they are the
torso segments (neck frame, no joints) carried by the same moving-frame extension and error ball
with ``r_max`` = their largest distance from the neck, which is sound under the same bounds and
keeps ``js`` self-contained (combine with ``acc`` to reproduce the paper).

Implementation and cost: the arm chain alpha4..alpha1 is :func:`~.ragaglia.arm_chain` (products
of level maps), once for forearm and hand and once for the upper arm's elbow; the moving frame
and the final hull per part use :class:`~.sweep.SweptSet` (merge-free jittered Qhull). The
sagitta tolerance may grow with the part's radius (``sagitta_rel``): on [0, T_s = 0.377 s] the
error ball is metres and a 5 mm sagitta only multiplied vertices. Measured on 40-200 filtered
frames of the HRC Vicon data (shared 2-core machine, interleaved with the previous code, thread
CPU time): [0, 0.377] s 48 -> ~5 ms median, 2901 -> ~640 vertices per human; [0, 16.7 ms]
3.5 -> ~2.5 ms, 189 vertices (unchanged). Command: ``safe-traj bench occupancy --json FILE``
(``js_single_ms``, interval [0, 0.377]).

Backends (``JointSpacePredictor(params, backend=...)``, default ``"compiled"`` when built): the
C++ kernel ``src/human/joint_space.hpp`` (same steps and order, the sweeps and exact hull of the
Ragaglia kernel) measured 0.56-0.75 ms median thread CPU on the same frames and machine
(reference 4.7-4.9 ms). Its hull first keeps one point per 1e-12 m cell (these sweeps repeat
points up to rounding, which no rounding bound can order): a dropped point is within
sqrt(3) 1e-12 m of a kept one, inside the hull slack's 1e-10 m precision budget. Where such a
point lies on a hull face, which copy Qhull would have kept changes the vertex set, and the
reference's later hull-threshold decisions with it: radii then differ by a few hull slacks
(<= 5e-9 m, tested), the sets' support functions within 1e-9 m + that.

Conservative if: each arm joint independently respects its position, velocity and acceleration
bounds; the true initial joint state is within ``δq, δq̇`` of the estimate; the shoulder (neck)
point accelerates at most ``shoulder_acc_max``; the torso frame's angular acceleration is at
most ``frame_angular_acc_max``; the estimated shoulder position/velocity and torso angles/rates
are within their stated uncertainties; the body lies within the radii of its segments.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.limits import DofBounds, HumanLimits
from safe_traj.human.model import (
    L1, L2, L3, L4, R1, R2, R3, R4, RHO, THETA, HumanDimensions, HumanModel, PointIndex,
)
from safe_traj.human.occupancy.base import check_interval, group_name, resolve_backend
from safe_traj.human.occupancy.ragaglia import arm_chain
from safe_traj.geometry.sweep import DEFAULT_MAX_ARC, SweptSet
from safe_traj.human.reachability.joint import pereira_intervals
from safe_traj.human.state import HumanEstimate
from safe_traj.geometry import sweep as _sweep

try:  # the compiled extension is optional at import time (a source tree without a build)
    from safe_traj._core import JointSpaceCore as _JointSpaceCore
except ImportError:  # pragma: no cover - depends on the build
    _JointSpaceCore = None

#: whether the compiled backend is importable
COMPILED_AVAILABLE: bool = _JointSpaceCore is not None
_FAST = not hasattr(SweptVolume, "__slots__")


def default_backend() -> str:
    """``"compiled"`` when ``safe_traj._core`` is built, else ``"reference"``."""
    return resolve_backend(None, COMPILED_AVAILABLE, "joint-space occupancy")


def _resolve_backend(backend: str | None) -> str:
    return resolve_backend(backend, COMPILED_AVAILABLE, "joint-space occupancy")


def _default_joint(i: int) -> DofBounds:
    lim = HumanLimits.ragaglia2018()
    b = lim[R1 + i]
    vel, acc = ((10.0, 200.0), (10.0, 200.0), (10.0, 200.0), (15.0, 300.0))[i]
    return DofBounds(b.pos_min, b.pos_max, -vel, vel, -acc, acc)


@dataclass(frozen=True)
class JointSpaceParams:
    """Parameters of the ``js`` predictor (SI units, validated).

    Joint bounds ``alpha1..alpha4`` (:class:`DofBounds`, rad, rad/s, rad/s^2; the same for both
    arms). Uncertainties (Pereira IV: 0.01 rad, 0.1 rad/s, 0.002 m, 0.02 m/s):
    ``joint_position_uncertainty`` (rad), ``joint_velocity_uncertainty`` (rad/s),
    ``shoulder_position_uncertainty`` (m), ``shoulder_velocity_uncertainty`` (m/s),
    ``frame_angle_uncertainty`` (rad), ``frame_rate_uncertainty`` (rad/s).
    Frame motion bounds: ``shoulder_acc_max`` ``a_S,max`` (m/s^2), ``frame_angular_acc_max``
    ``u_max`` (rad/s^2). Radii (m): ``arm_radius`` 0.1, ``hand_radius`` 0.205 (0 = no hand part),
    ``head_radius`` 0.12, ``thorax_radius`` 0.15. Sweep: ``max_arc`` (rad), ``sagitta_tol`` (m),
    ``sagitta_rel`` (-): each of a part's ``n`` rotational sweeps may enclose its arcs by chords
    plus a sagitta ball of up to ``max(sagitta_tol, sagitta_rel * r0 / n)``, ``r0`` the part's
    radius before the sweeps (segment radius + error ball + position error), so the sagitta
    balls add at most ``max(n sagitta_tol, sagitta_rel r0)`` to the radius: at long horizons
    the error ball is metres, and a 5 mm sagitta there only multiplies vertices (0 = absolute
    ``sagitta_tol`` only); ``hull_threshold``.

    Default (:meth:`default`): positions of eq. (34) (Table 1); velocity/acceleration bounds are
    literature-scale magnitudes of fast reflex-like arm motion (shoulder 10 rad/s, 200 rad/s^2;
    elbow 15 rad/s, 300 rad/s^2; peak elbow speeds of throwing exceed 30 rad/s, so these are not
    worst cases for sport); ``a_S,max = 15 m/s^2``, ``u_max = 50 rad/s^2``. Pereira & Althoff fit
    these from extreme-motion data and do not print them: use a fitted preset where available.
    """

    alpha1: DofBounds = field(default_factory=lambda: _default_joint(0))
    alpha2: DofBounds = field(default_factory=lambda: _default_joint(1))
    alpha3: DofBounds = field(default_factory=lambda: _default_joint(2))
    alpha4: DofBounds = field(default_factory=lambda: _default_joint(3))
    joint_position_uncertainty: float = 0.01
    joint_velocity_uncertainty: float = 0.1
    shoulder_position_uncertainty: float = 0.002
    shoulder_velocity_uncertainty: float = 0.02
    frame_angle_uncertainty: float = 0.01
    frame_rate_uncertainty: float = 0.1
    shoulder_acc_max: float = 15.0
    frame_angular_acc_max: float = 50.0
    arm_radius: float = 0.1
    hand_radius: float = 0.205
    head_radius: float = 0.12
    thorax_radius: float = 0.15
    max_arc: float = DEFAULT_MAX_ARC
    sagitta_tol: float = 0.005
    sagitta_rel: float = 0.05
    hull_threshold: int = 400

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if f.name.startswith("alpha"):
                if not isinstance(v, DofBounds):
                    raise ConfigurationError(f"JointSpaceParams.{f.name} must be DofBounds")
                continue
            if f.name == "hull_threshold":
                if int(v) < 4:
                    raise ConfigurationError(f"JointSpaceParams.hull_threshold must be >= 4, got {v!r}")
                continue
            fv = float(v)
            if not np.isfinite(fv) or fv < 0.0:
                raise ConfigurationError(f"JointSpaceParams.{f.name} must be finite and >= 0, got {v!r}")
            object.__setattr__(self, f.name, fv)
        if not 0.0 < self.max_arc < np.pi:
            raise ConfigurationError(f"JointSpaceParams.max_arc must be in (0, pi), got {self.max_arc!r}")

    @classmethod
    def default(cls) -> "JointSpaceParams":
        return cls()

    def joint_arrays(self) -> dict[str, np.ndarray]:
        js = (self.alpha1, self.alpha2, self.alpha3, self.alpha4)
        return {k: np.array([getattr(b, k) for b in js]) for k in
                ("pos_min", "pos_max", "vel_min", "vel_max", "acc_min", "acc_max")}


_ARMS = (
    ("r", (R1, R2, R3, R4), PointIndex.R_SHOULDER, PointIndex.R_ELBOW, PointIndex.R_WRIST),
    ("l", (L1, L2, L3, L4), PointIndex.L_SHOULDER, PointIndex.L_ELBOW, PointIndex.L_WRIST),
)


class JointSpacePredictor:
    """``Γ_JS`` of Pereira & Althoff III-C over ``[t_a, t_b]`` (module docstring).

    ``backend``: ``"compiled"`` (the C++ kernel of ``safe_traj._core``, ``src/human/joint_space.hpp``:
    the same operations in the same order, the hulls of :mod:`.ragaglia`'s kernel), ``"reference"``
    (this numpy code, the oracle) or None (compiled when built). Input the kernel does not take (bad
    interval, non-finite state, other error-bound shapes, a set no hull accepts) goes to the
    reference, which validates and raises (``tests/human/test_ragaglia_compiled.py``).
    """

    name = "js"

    def __init__(self, params: JointSpaceParams | None = None, backend: str | None = None) -> None:
        self.params = params if params is not None else JointSpaceParams.default()
        self._models: dict[HumanDimensions, HumanModel] = {}
        self.backend = _resolve_backend(backend)
        self._group_cache: dict[int, list[str]] = {}
        self._core = self._make_core() if self.backend == "compiled" else None

    def __getstate__(self) -> dict:
        """Pickle without the compiled kernel (rebuilt on unpickling) and the model cache
        (HumanModel does not pickle; rebuilt on demand)."""
        state = self.__dict__.copy()
        state.pop("_core", None)
        state["_group_cache"] = {}
        state["_models"] = {}
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if self.backend == "compiled" and not COMPILED_AVAILABLE:  # pragma: no cover - unbuilt receiver
            self.backend = "reference"
        self._core = self._make_core() if self.backend == "compiled" else None

    def _make_core(self, own_hull: bool = True):
        prm = self.params
        a = prm.joint_arrays()
        joints = np.concatenate([a[k] for k in ("pos_min", "pos_max", "vel_min", "vel_max", "acc_min", "acc_max")])
        scalars = [prm.joint_position_uncertainty, prm.joint_velocity_uncertainty, prm.shoulder_position_uncertainty,
                   prm.shoulder_velocity_uncertainty, prm.frame_angle_uncertainty, prm.frame_rate_uncertainty,
                   prm.shoulder_acc_max, prm.frame_angular_acc_max, prm.arm_radius, prm.hand_radius,
                   prm.head_radius, prm.thorax_radius, prm.max_arc, prm.sagitta_tol, prm.sagitta_rel]
        return _JointSpaceCore(joints.tolist(), [float(x) for x in scalars], int(prm.hull_threshold),
                               _sweep.QHULL_SLACK_M, _sweep.QHULL_SLACK_M + _sweep.JITTER_SLACK_M,
                               _sweep.jitter_offsets(), bool(own_hull))

    def _parts(self) -> list[str]:
        arms = ["upper_arm", "forearm"] + (["hand"] if self.params.hand_radius > 0.0 else [])
        return ["head", "thorax"] + [f"{s}_{a}" for s in ("r", "l") for a in arms]

    def _groups(self, human_id: int) -> list[str]:
        g = self._group_cache.get(human_id)
        if g is None:
            g = self._group_cache[human_id] = [group_name(human_id, part) for part in self._parts()]
        return g

    def _model(self, dims: HumanDimensions) -> HumanModel:
        m = self._models.get(dims)
        if m is None:
            m = self._models[dims] = HumanModel(dims)
        return m

    def arm_intervals(self, estimate: HumanEstimate, t_a: float, t_b: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Per arm (``"r"``, ``"l"``) the intersected intervals ``(lo, hi)`` of ``alpha1..alpha4``."""
        a = self.params.joint_arrays()
        out = {}
        for side, dofs, *_ in _ARMS:
            lo, hi, _ = pereira_intervals(
                estimate.p[list(dofs)], estimate.pdot[list(dofs)], a["pos_min"], a["pos_max"], a["vel_min"],
                a["vel_max"], a["acc_min"], a["acc_max"], t_a, t_b,
                self.params.joint_position_uncertainty, self.params.joint_velocity_uncertainty)
            out[side] = (lo, hi)
        return out

    def _frame_motion(self, s: SweptSet, origin: np.ndarray, w: np.ndarray, v: np.ndarray, t_a: float, t_b: float,
                      tol: float) -> None:
        prm = self.params
        wn = float(np.linalg.norm(w))
        if wn > 0.0:
            s.rot(w / wn, origin, wn * t_a, wn * t_b, prm.max_arc, tol)
        vn = float(np.linalg.norm(v))
        if vn > 0.0:
            s.lin(v / vn, vn * t_a, vn * t_b)

    def _tol(self, r0: float, n_sweeps: int) -> float:
        """Sagitta tolerance (m) per sweep for a part of radius ``r0`` (m) before ``n_sweeps`` sweeps."""
        if self.params.sagitta_tol <= 0.0:
            return 0.0  # the paper's triangles only
        return max(self.params.sagitta_tol, self.params.sagitta_rel * r0 / n_sweeps)

    def _error_radius(self, r_max: float, t_b: float) -> float:
        prm = self.params
        return (prm.shoulder_position_uncertainty + prm.shoulder_velocity_uncertainty * t_b
                + (prm.shoulder_acc_max + prm.frame_angular_acc_max * r_max) * t_b * t_b / 2.0
                + r_max * (prm.frame_angle_uncertainty + prm.frame_rate_uncertainty * t_b))

    def predict(self, estimate: HumanEstimate, t_a: float, t_b: float) -> list[SweptVolume]:
        """Volumes ``head, thorax`` and per arm ``upper_arm, forearm[, hand]`` over ``[t_a, t_b]``."""
        core = self._core
        if core is not None and _FAST:
            if core.predict(estimate, self._model(estimate.dimensions)._d, t_a, t_b) == 0:
                hid = int(estimate.human_id)
                return core.volumes(SweptVolume, self._parts(), self.name, self._groups(hid))
        return self._predict_reference(estimate, t_a, t_b)

    def _predict_reference(self, estimate: HumanEstimate, t_a: float, t_b: float) -> list[SweptVolume]:
        """:meth:`predict` in numpy (the reference oracle)."""
        t_a, t_b = check_interval(t_a, t_b)
        prm = self.params
        p, pd = estimate.p, estimate.pdot
        model = self._model(estimate.dimensions)
        dims = estimate.dimensions
        fr = model.frames_single(p)
        pts, axes, origins = fr.points[0], fr.axes[0], fr.origins[0]
        vel = estimate.point_velocities
        # torso-frame angular velocity: theta_dot z + rho_dot y_B
        w = pd[THETA] * axes[THETA] + pd[RHO] * axes[RHO]
        err = estimate.position_error()
        ivals = self.arm_intervals(estimate, t_a, t_b)
        out: list[SweptVolume] = []
        hid = estimate.human_id

        def emit(part: str, s: SweptSet, radius: float) -> None:
            v, slack = s.finish()
            out.append(SweptVolume(v, radius + slack, part=part, model=self.name, group=group_name(hid, part)))

        # head and thorax: rigid in the torso frame at the neck
        neck = pts[PointIndex.NECK]
        for part, idx, rad in (("head", [PointIndex.NECK, PointIndex.HEAD], prm.head_radius),
                               ("thorax", [PointIndex.HIP, PointIndex.NECK, PointIndex.R_SHOULDER, PointIndex.L_SHOULDER],
                                prm.thorax_radius)):
            # the thorax core's neck is the shoulders' midpoint (the frame motions are affine)
            s = SweptSet(pts[idx if part == "head" else idx[:1] + idx[2:]], hull_threshold=prm.hull_threshold)
            r_max = float(np.sqrt(((pts[idx] - neck) ** 2).sum(axis=1)).max())
            r0 = rad + self._error_radius(r_max, t_b) + float(err[idx].max())
            self._frame_motion(s, neck, w, vel[PointIndex.NECK], t_a, t_b, self._tol(r0, 1))
            emit(part, s, r0)
        for side, dofs, ish, iel, iwr in _ARMS:
            lo, hi = ivals[side]
            dl = list(dofs)
            sh = pts[ish]
            # (part, points, r_max, radius, sweeps incl. the frame rotation)
            specs = [(f"{side}_upper_arm", [ish, iel], dims.upper_arm_length, prm.arm_radius, 3),
                     (f"{side}_forearm", [iel, iwr], dims.arm_length, prm.arm_radius, 5)]
            if prm.hand_radius > 0.0:
                specs.append((f"{side}_hand", [iwr], dims.arm_length, prm.hand_radius, 5))
            r0s = [rad + self._error_radius(r_max, t_b) + float(err[idx].max()) for _, idx, r_max, rad, _ in specs]
            tols = [self._tol(r0, n) for r0, (*_, n) in zip(r0s, specs)]
            # the arm chain (:func:`arm_chain`) once for forearm and hand, at the smaller of their
            # sagitta tolerances, and for the upper arm's elbow alone at its own
            chain = (sh, pts[iel], pts[iwr], axes[dl], lo - p[dl], hi - p[dl], prm.max_arc)
            E, W, s_el, s_wr = arm_chain(*chain, min(tols[1:]), prm.hull_threshold)
            sets = {"forearm": (np.concatenate([E, W]), max(s_el, s_wr)), "hand": (W, s_wr)}
            E, _, s_el, _ = arm_chain(*chain, tols[0], prm.hull_threshold, wrist=False)
            sets["upper_arm"] = (np.concatenate([np.zeros((1, 3)), E]), s_el)
            for (part, *_), r0, tol in zip(specs, r0s, tols):
                V, sl = sets[part[2:]]
                s = SweptSet(sh + V, slack=sl, hull_threshold=prm.hull_threshold)
                self._frame_motion(s, sh, w, vel[ish], t_a, t_b, tol)
                emit(part, s, r0)
        return out
