"""Out-of-bounds monitor: detects, from successive estimates, a person moving beyond the model's bounds.

Every occupancy model is sound only while the person stays within its bounds (Ragaglia et al.
Table 1 joint rates for ``ragaglia``/``js``, the Cartesian ``v_max``/``a_max`` of Pereira &
Althoff eqs. (1), (4) for ``acc``/``vel``). :class:`OutOfBoundsMonitor` looks at every NEW
estimate of a person (a new ``HumanEstimate.t``) and flags the person when the estimate proves
that the TRUE motion is beyond those bounds, with the estimator's stated error bounds taken
against the detection. The checks, for point ``i`` with stated errors ``δp_i`` (m) and
``δv_i`` (m/s), and joint rates with a stated error ``ε_v`` (per DOF):

1. speed: ``||v̂_i|| - δv_i > v_max_i``. Since ``||v_i|| >= ||v̂_i|| - ||v̂_i - v_i|| >= ||v̂_i|| - δv_i``
   the true speed exceeds ``v_max_i``;
2. displacement between two estimates ``t_0 < t_1``: ``||ŷ_i(t_1) - ŷ_i(t_0)|| - δp_i(t_0) - δp_i(t_1)
   > v_max_i (t_1 - t_0)``: the true point moved farther than any motion with speed ``<= v_max_i``
   can (the true displacement is at least the estimated one minus both errors);
3. acceleration (when ``a_max`` is given): ``||v̂_i(t_1) - v̂_i(t_0)|| - δv_i(t_0) - δv_i(t_1) >
   a_max_i (t_1 - t_0)``: the true velocity changed by more than ``a_max`` allows (mean-value bound);
4. joint rates (when ``limits`` are given and ``joint_rate_error`` is not None): the estimate's
   rates in the body frame (eq. 33 for the walking DOFs) outside ``[vel_min - ε, vel_max + ε]``
   (``ε·√2`` for the two rotated walking rates), and likewise the accelerations with
   ``joint_acc_error``. Sound against noise only if the estimate's joint-rate error is at most ε:
   :class:`~safe_traj.human.state.HumanEstimate` states no joint-rate bound, so the caller must
   know it (the loop enables it in truth sensing, where the joint rates are the delayed truth,
   ε = 0, and disables it with the Kalman fusion).

**No false alarm by noise alone.** Each check's left side is a lower bound of the TRUE quantity
whenever the estimate's errors are within its stated bounds, so a person within the bounds is
never flagged (unless the estimator's bounds are violated, which the loop's ``estimate_error_vs_bound``
metric measures). The converse does not hold: motion beyond the bounds by less than the
error is not seen; the fallback's margin (``safe_traj.sim.occupancy``) covers what the
monitor observes, not the unobservable part.

**Latency.** Checks 1 and 4 fire on the first estimate whose state is beyond the bound by more
than the error: with exact joint rates (truth sensing), on the first estimate that shows the
excess (0 ticks after the estimate updates); checks 2 and 3 need two estimates (1 update).

Table-1 point-speed bound: :func:`table1_point_speed_bound` bounds every point's speed under the
Table 1 rates by the triangle inequality over the kinematic chain (the walking speed plus, for
every rotation, its rate times the chain length from the rotation's centre to the point), so
check 1 with it never flags a Table-1 person. It is loose (the wrist bound is ~4 m/s): with
truth sensing the joint check 4 is the sharp one.

This module is estimate-side only: it reads estimates and parameters, never the simulator.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import NamedTuple, Sequence

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import N_POINTS, POINTS, HumanModel
from safe_traj.human.state import HumanEstimate

#: points of the trunk (head, neck, hip, shoulders): what the Γ_POS fallback's speed bound covers
TRUNK_POINTS: tuple[int, ...] = tuple(POINTS.index(n) for n in ("head", "neck", "hip", "r_shoulder", "l_shoulder"))


def _points9(name: str, v: float | Sequence[float] | np.ndarray | None) -> np.ndarray | None:
    if v is None:
        return None
    a = np.broadcast_to(np.asarray(v, dtype=np.float64), (N_POINTS,)).copy()
    if not np.all(np.isfinite(a)) or np.any(a <= 0.0):
        raise ConfigurationError(f"MonitorParams.{name} must be finite and > 0 per point, got {v!r}")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class MonitorParams:
    """What the monitor checks (module docstring).

    ``point_v_max`` / ``point_a_max``: per-point (9,) or scalar bounds (m/s, m/s²; None skips the
    check). ``limits``: the joint bounds (Table 1) for check 4, with ``joint_rate_error`` (rad/s,
    m/s for the walking DOFs) and ``joint_acc_error`` (rad/s², m/s²) bounding the estimate's
    joint-rate / acceleration errors; ``joint_rate_error = None`` skips check 4.
    ``tol``: numerical tolerance added to every threshold.
    """

    point_v_max: np.ndarray | None = None
    point_a_max: np.ndarray | None = None
    limits: HumanLimits | None = None
    joint_rate_error: float | None = None
    joint_acc_error: float = 0.0
    tol: float = 1e-6
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "point_v_max", _points9("point_v_max", self.point_v_max))
        object.__setattr__(self, "point_a_max", _points9("point_a_max", self.point_a_max))
        for name in ("joint_acc_error", "tol"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v < 0:
                raise ConfigurationError(f"MonitorParams.{name} must be >= 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        if self.joint_rate_error is not None:
            v = float(self.joint_rate_error)
            if not math.isfinite(v) or v < 0:
                raise ConfigurationError(f"MonitorParams.joint_rate_error must be >= 0 or None, got {self.joint_rate_error!r}")
            object.__setattr__(self, "joint_rate_error", v)
            if self.limits is None:
                raise ConfigurationError("MonitorParams.joint_rate_error needs limits (the joint bounds)")


def table1_point_speed_bound(limits: HumanLimits, model: HumanModel | None = None) -> np.ndarray:
    """(9,) upper bound (m/s) of every point's speed for any pose and any rates within ``limits``.

    ``v_point = v_base + Σ_j ω_j × (y - c_j)``: the base (hip) moves at most
    ``sqrt(max(vx)² + max(vy)²)`` (world frame, eq. 33 is a rotation); theta and the torso flexion
    rotate about axes through the hip; the shoulder's three rotations about the shoulder; the
    elbow about the elbow. Each term is at most ``|rate|_max`` times the chain length from the
    rotation's centre to the point (rigid segments), so the sum bounds the speed. Conservative
    for every admissible pose; the segment lengths are ``model``'s (default dimensions: pass the
    person's model for another stature; the lengths scale with it).
    """
    m = model if model is not None else HumanModel()
    a = limits.arrays()
    vmax = np.maximum(np.abs(a["vel_min"]), np.abs(a["vel_max"]))
    P, _, _ = m.point_kinematics(np.zeros(12), np.zeros(12), np.zeros(12))
    idx = {n: i for i, n in enumerate(POINTS)}

    def d(a_: str, b_: str) -> float:
        return float(np.linalg.norm(P[idx[a_]] - P[idx[b_]]))

    v_base = math.hypot(vmax[0], vmax[1])
    out = np.zeros(N_POINTS)
    for name in POINTS:
        side = name[0] if name[:2] in ("r_", "l_") else None
        if side is None or name.endswith("shoulder"):
            r_hip = d(name, "hip")
            arm = 0.0
        else:
            sh, el = f"{side}_shoulder", f"{side}_elbow"
            upper = d(sh, el)
            fore = d(el, f"{side}_wrist") if name.endswith("wrist") else 0.0
            r_hip = d(sh, "hip") + upper + fore
            j0 = 4 if side == "r" else 8
            arm = float(vmax[j0:j0 + 3].sum()) * (upper + fore) + float(vmax[j0 + 3]) * fore
        out[idx[name]] = v_base + (vmax[2] + vmax[3]) * r_hip + arm
    return out


class Detection(NamedTuple):
    """One flagged estimate: the person, the estimate's time (s), the checks that fired, and the
    person's point speeds as observed plus their error bound, ``||v̂_i|| + δv_i`` (m/s, (9,))."""

    human_id: int
    t_est: float
    reasons: tuple[str, ...]
    speed_upper: np.ndarray


class OutOfBoundsMonitor:
    """Flags a person whose new estimate proves motion beyond the bounds (module docstring).

    :meth:`update` takes the latest estimate of every person (called every tick; an estimate
    seen before is skipped) and returns the detections of this call. Nothing raises in it.
    """

    def __init__(self, params: MonitorParams) -> None:
        self.params = params
        self._prev: dict[int, HumanEstimate] = {}
        arr = params.limits.arrays() if params.limits is not None else None
        self._jl = arr

    def reset(self) -> None:
        self._prev.clear()

    def check(self, e: HumanEstimate, prev: HumanEstimate | None = None) -> tuple[str, ...]:
        """The checks of the module docstring that ``e`` (and ``prev``, an earlier estimate of the
        same person) fail: names among ``speed``, ``displacement``, ``acceleration``,
        ``joint_rate``, ``joint_acc``."""
        pr, out = self.params, []
        dv, dp = e.velocity_error(), e.position_error()
        if pr.point_v_max is not None:
            if np.any(np.linalg.norm(e.point_velocities, axis=1) - dv > pr.point_v_max + pr.tol):
                out.append("speed")
        if prev is not None and e.t > prev.t:
            h = e.t - prev.t
            if pr.point_v_max is not None:
                disp = np.linalg.norm(e.points - prev.points, axis=1) - dp - prev.position_error()
                if np.any(disp > pr.point_v_max * h + pr.tol):
                    out.append("displacement")
            if pr.point_a_max is not None:
                dvel = np.linalg.norm(e.point_velocities - prev.point_velocities, axis=1) - dv - prev.velocity_error()
                if np.any(dvel > pr.point_a_max * h + pr.tol):
                    out.append("acceleration")
        jl = self._jl
        if jl is not None and pr.joint_rate_error is not None:
            c, s = math.cos(e.p[2]), math.sin(e.p[2])
            for name, X, err, lo, hi in (("joint_rate", e.pdot, pr.joint_rate_error, jl["vel_min"], jl["vel_max"]),
                                         ("joint_acc", e.pddot, pr.joint_acc_error, jl["acc_min"], jl["acc_max"])):
                Y = np.concatenate([[c * X[0] + s * X[1], -s * X[0] + c * X[1]], X[2:]])
                tol = np.full(Y.size, err + pr.tol)
                tol[:2] = math.sqrt(2.0) * err + pr.tol
                if np.any(Y < lo - tol) or np.any(Y > hi + tol):
                    out.append(name)
        return tuple(out)

    def update(self, estimates: Sequence[HumanEstimate]) -> list[Detection]:
        """Check every estimate not seen before against the bounds and the person's previous one."""
        found: list[Detection] = []
        for e in estimates:
            prev = self._prev.get(e.human_id)
            if prev is not None and e.t <= prev.t:
                continue  # no new estimate of this person
            reasons = self.check(e, prev)
            self._prev[e.human_id] = e
            if reasons:
                found.append(Detection(e.human_id, e.t, reasons,
                                       np.linalg.norm(e.point_velocities, axis=1) + e.velocity_error()))
        return found
