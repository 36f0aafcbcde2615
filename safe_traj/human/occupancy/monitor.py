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

5. measurement-side (``innovation``, when ``innovation_sigma`` is given): with a Kalman fusion the
   estimate cannot show motion beyond Table 1 (the bounded-input filter saturates the joint
   rates to Table 1, eqs. 59-65, and its lag-bias bound assumes Table-1 motion), but the
   measurements do. Three tests per frame captured at ``t_c`` (a
   :class:`~safe_traj.human.fusion.tracker.FrameObservation`: the sensor's points before
   gating and saturation, their IK). (5a) with the person's estimate ``e`` nearest in time,
   every trusted point ``m_i`` with ``||m_i - ŷ_i(e)|| > k σ + δp_i(e) + v_max_i |t_c - t_e|`` proves an assumption
   violated. By the triangle inequality ``||m_i - ŷ_i|| <= ||m_i - y_i(t_c)|| + ||y_i(t_c) -
   y_i(t_e)|| + ||y_i(t_e) - ŷ_i||``: the first term is the sensor's noise, at most ``k σ``
   (``σ = innovation_sigma`` the stated per-coordinate noise std, ``k = innovation_k``: for 3-D Gaussian noise
   ``P(||n|| > k σ) = P(χ²₃ > k²)``, 1.3e-10 per point at the default 7); the second at most
   ``v_max_i |t_c - t_e|`` while the speed bound holds; the third at most ``δp_i`` while the
   fusion's bound holds, which it claims for all Table-1 motion (its noise part and its
   lag-bias part, :mod:`safe_traj.human.fusion.bounds`). So the excess proves the point faster
   than ``v_max_i``, or the fusion's bound (i.e. its Table-1 motion assumption) broken, or the
   noise beyond ``k σ``: with the noise within its stated bound, a person within Table 1 and
   ``v_max`` is never flagged. (5b) the same in joint space on the torso and elbow channels
   (:data:`JOINT_EVIDENCE_CHANNELS`): ``|z_c - q̂_c| > k (σ_IK,c + σ_est,c) + b_c + v̄_c |t_c - t_e|``
   with the frame's first-order IK noise ``σ_IK``, the estimate's noise-part std and lag-bias
   bound ``b_c`` (:func:`~safe_traj.human.fusion.kalman.deterministic_bounds`) and the Table-1
   rate ``v̄_c``: the filter's per-channel error bound, whose sum through the kinematics is
   ``δp`` (the union of the two ``k``-sigma events). (5c) rates, with no filter bound at all:
   two frames of the SAME sensor at ``t' < t`` within :data:`RATE_WINDOW_S` with
   ``|z_c(t) - z_c(t')| > k sqrt(σ_c(t)² + σ_c(t')²) + v̄_c (t - t')`` prove the true rate beyond
   ``v̄_c`` in ``[t', t]`` (mean-value theorem), or a noise beyond ``k σ``, or a systematic sensor
   error that changed within the window (one sensor: a static offset cancels).
   **Power** (measured): the bounded-input filter's positions follow a throw (the measurements
   correct them; only the rates saturate), so 5a/5b see only what exceeds the fusion's error
   bound, and 5c only a rate excess above the frames' noise: with the paper rig's 2 cm noise
   (elbow IK noise ~0.17 rad per frame) a 3x throw is never proven (not flagged: the fusion's
   bounds still contain the person in the loop); with a motion-capture rig (0.5 mm, 120 Hz)
   it is, ~0.1 s after its true onset (``tests/sim/test_oob_fusion.py``).
   Gross single-frame errors (the sensors' outliers, a failure mode
   outside the noise model) would flag once: ``innovation_confirm = n`` requires the same point
   inconsistent in ``n`` successive frames of that person (any sensors; a consistent frame of the
   point or channel resets its count), set to 2 when the rig has outliers (an outlier is one frame's one
   point). The latency is the sensing latency plus ``n - 1`` frames: the check fires on the tick
   the (``n``-th) inconsistent frame arrives.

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

This module reads estimates, the fusion's frames (check 5, duck-typed: no import of the fusion)
and parameters, never the simulator.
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
    ``tol``: numerical tolerance added to every threshold. ``innovation_sigma`` (m, per
    coordinate; None skips check 5): the sensors' stated point-noise std, ``innovation_k`` its
    multiple taken as the noise bound, ``innovation_confirm`` (>= 1) successive inconsistent frames
    of a point needed (check 5 also needs ``point_v_max``).
    """

    point_v_max: np.ndarray | None = None
    point_a_max: np.ndarray | None = None
    limits: HumanLimits | None = None
    joint_rate_error: float | None = None
    joint_acc_error: float = 0.0
    tol: float = 1e-6
    innovation_sigma: float | None = None
    innovation_k: float = 7.0
    innovation_confirm: int = 1
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "point_v_max", _points9("point_v_max", self.point_v_max))
        object.__setattr__(self, "point_a_max", _points9("point_a_max", self.point_a_max))
        for name in ("joint_acc_error", "tol"):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v < 0:
                raise ConfigurationError(f"MonitorParams.{name} must be >= 0, got {getattr(self, name)!r}")
            object.__setattr__(self, name, v)
        if self.innovation_sigma is not None:
            v = float(self.innovation_sigma)
            if not math.isfinite(v) or v < 0:
                raise ConfigurationError(f"MonitorParams.innovation_sigma must be >= 0 or None, got {self.innovation_sigma!r}")
            object.__setattr__(self, "innovation_sigma", v)
            if self.point_v_max is None:
                raise ConfigurationError("MonitorParams.innovation_sigma needs point_v_max (the speed between frame and estimate)")
        k = float(self.innovation_k)
        if not math.isfinite(k) or k <= 0:
            raise ConfigurationError(f"MonitorParams.innovation_k must be finite and > 0, got {self.innovation_k!r}")
        object.__setattr__(self, "innovation_k", k)
        if isinstance(self.innovation_confirm, bool) or not isinstance(self.innovation_confirm, int) or self.innovation_confirm < 1:
            raise ConfigurationError(f"MonitorParams.innovation_confirm must be an int >= 1, got {self.innovation_confirm!r}")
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
    person's point speeds as observed plus their error bound, ``||v̂_i|| + δv_i`` (m/s, (9,)).
    ``t_frame``: for check 5 (``innovation``) the capture time (s) of the frame that fired it
    (NaN otherwise); ``excess``: by how much its worst point exceeded the allowance (m, 0 otherwise)."""

    human_id: int
    t_est: float
    reasons: tuple[str, ...]
    speed_upper: np.ndarray
    t_frame: float = math.nan
    excess: float = 0.0


#: joint channels whose frame IK noise is close enough to its first-order Gaussian model for check 5b:
#: the torso flexion and the elbows. NOT the shoulders (DOFs 4-6, 8-10): near the reach (flexion
#: ~1.1 rad) the closed-form IK's noise is far from first order (Monte Carlo of 2 cm point noise:
#: std 0.56 rad vs 0.21 first-order for alpha1, deviations up to 2.7 rad, and 1.07 rad = 10 sigma
#: for the flexion), so a shoulder residual proves nothing; nor the walking DOFs (their evidence
#: is the points'). The points' check 5a covers every point.
JOINT_EVIDENCE_CHANNELS: tuple[int, ...] = (3, 7, 11)

#: how far back (s) check 5c pairs a frame with earlier frames of the same sensor
RATE_WINDOW_S = 0.25

#: estimates kept per person to pair a frame with the estimate nearest its capture time (s)
HISTORY_S = 0.25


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
        self._hist: dict[int, list[HumanEstimate]] = {}  # person -> recent estimates (check 5)
        self._streak: dict[int, np.ndarray] = {}  # person -> (21,) successive inconsistent frames per point/channel
        self._frames: dict[tuple[int, int], list[tuple[float, np.ndarray, np.ndarray]]] = {}  # (person, sensor) -> frames (5c)
        #: frames checked by check 5 and frames found inconsistent (before confirmation)
        self.frames_checked = 0
        self.frames_inconsistent = 0

    def reset(self) -> None:
        self._prev.clear()
        self._hist.clear()
        self._streak.clear()
        self._frames.clear()

    def innovation_excess(self, points: np.ndarray, trusted: np.ndarray, t_frame: float,
                          e: HumanEstimate) -> np.ndarray:
        """(9,) ``||m_i - ŷ_i(e)|| - (k σ + δp_i(e) + v_max_i |t_frame - t_e|)`` for the trusted,
        finite points (-inf for the others): > tol proves an assumption violated (check 5)."""
        pr = self.params
        assert pr.innovation_sigma is not None and pr.point_v_max is not None
        ok = np.asarray(trusted, dtype=bool) & np.all(np.isfinite(points), axis=1)
        d = np.linalg.norm(np.where(ok[:, None], points, 0.0) - e.points, axis=1)
        allow = pr.innovation_k * pr.innovation_sigma + e.position_error() + pr.point_v_max * abs(t_frame - e.t)
        return np.where(ok, d - allow, -np.inf)

    def joint_excess(self, ob: object) -> np.ndarray:
        """(12,) ``joint_residual - k joint_noise_sd`` of a frame (check 5b; -inf where the frame
        carries no joint evidence): > tol proves an assumption violated."""
        r = getattr(ob, "joint_residual", None)
        sd = getattr(ob, "joint_noise_sd", None)
        if r is None or sd is None:
            return np.full(12, -np.inf)
        ex = np.asarray(r, dtype=np.float64) - self.params.innovation_k * np.asarray(sd, dtype=np.float64)
        ex = np.where(np.isfinite(ex), ex, -np.inf)
        keep = np.zeros(ex.size, dtype=bool)
        keep[list(JOINT_EVIDENCE_CHANNELS)] = True
        return np.where(keep, ex, -np.inf)

    def rate_excess(self, ob: object) -> np.ndarray:
        """(12,) check 5c: the largest, over the earlier frames of the same person and sensor
        within :data:`RATE_WINDOW_S`, of ``|z_c(t) - z_c(t')| - k sqrt(σ_c(t)² + σ_c(t')²) -
        v_max_c (t - t')`` (-inf where not measured, or without ``limits``). > tol proves the true
        rate beyond ``v_max_c`` somewhere in ``[t', t]`` (mean-value theorem) or a frame's noise
        beyond ``k σ`` (the two frames' noises are independent Gaussians, first order of the IK,
        trusted only on :data:`JOINT_EVIDENCE_CHANNELS`) or the sensor's systematic error not static
        over the window (frames of one sensor only: a constant offset cancels). No filter bound
        enters. The frame is then stored for the next ones."""
        out = np.full(12, -np.inf)
        z = getattr(ob, "joint_z", None)
        sd = getattr(ob, "joint_meas_sd", None)
        jl = self._jl
        if z is None or sd is None:
            return out
        t = float(ob.t)  # type: ignore[attr-defined]
        key = (int(ob.human_id), int(ob.sensor_id))  # type: ignore[attr-defined]
        hist = self._frames.setdefault(key, [])
        while hist and hist[0][0] < t - RATE_WINDOW_S:
            hist.pop(0)
        if jl is not None:
            vmax = np.maximum(np.abs(jl["vel_min"]), np.abs(jl["vel_max"]))
            idx = list(JOINT_EVIDENCE_CHANNELS)
            for t0, z0, sd0 in hist:
                if t - t0 <= 0:
                    continue
                ex = (np.abs(z[idx] - z0[idx]) - self.params.innovation_k * np.sqrt(sd[idx] ** 2 + sd0[idx] ** 2)
                      - vmax[idx] * (t - t0))
                ex = np.where(np.isfinite(ex), ex, -np.inf)
                out[idx] = np.maximum(out[idx], ex)
        hist.append((t, np.asarray(z, dtype=np.float64), np.asarray(sd, dtype=np.float64)))
        return out

    def _nearest(self, human_id: int, t: float) -> HumanEstimate | None:
        hist = self._hist.get(human_id)
        if not hist:
            return None
        return min(hist, key=lambda e: abs(e.t - t))

    def check_frames(self, observations: Sequence[object]) -> list[Detection]:
        """Check 5 on frames (objects with ``human_id``, ``t``, ``points``, ``trusted``:
        :class:`~safe_traj.human.fusion.tracker.FrameObservation`), in their order, against the
        estimates seen by :meth:`update`; one detection per person at most (its worst frame)."""
        pr = self.params
        if pr.innovation_sigma is None:
            return []
        best: dict[int, Detection] = {}
        for ob in observations:
            hid = int(ob.human_id)  # type: ignore[attr-defined]
            e = self._nearest(hid, float(ob.t))  # type: ignore[attr-defined]
            if e is None:
                continue
            ex = self.innovation_excess(ob.points, ob.trusted, float(ob.t), e)  # type: ignore[attr-defined]
            ex = np.concatenate([ex, np.maximum(self.joint_excess(ob), self.rate_excess(ob))])
            self.frames_checked += 1
            bad = ex > pr.tol
            checked = np.isfinite(ex)
            st = self._streak.setdefault(hid, np.zeros(ex.size, dtype=np.int64))
            st[checked & ~bad] = 0
            st[bad] += 1
            if not bad.any():
                continue
            self.frames_inconsistent += 1
            if np.any(st >= pr.innovation_confirm):
                worst = float(ex[st >= pr.innovation_confirm].max())
                if hid not in best or worst > best[hid].excess:
                    best[hid] = Detection(hid, e.t, ("innovation",),
                                          np.linalg.norm(e.point_velocities, axis=1) + e.velocity_error(),
                                          float(ob.t), worst)  # type: ignore[attr-defined]
        return list(best.values())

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

    def update(self, estimates: Sequence[HumanEstimate], observations: Sequence[object] = ()) -> list[Detection]:
        """Check every estimate not seen before against the bounds and the person's previous one,
        then the frames ``observations`` that arrived since the last call (check 5) against the
        estimates kept (the ones just given included). One detection per person and call (the
        reasons of both merged; ``t_frame`` from check 5)."""
        found: dict[int, Detection] = {}
        for e in estimates:
            prev = self._prev.get(e.human_id)
            if prev is not None and e.t <= prev.t:
                continue  # no new estimate of this person
            reasons = self.check(e, prev)
            self._prev[e.human_id] = e
            if self.params.innovation_sigma is not None:
                h = self._hist.setdefault(e.human_id, [])
                h.append(e)
                while h and h[0].t < e.t - HISTORY_S:
                    h.pop(0)
            if reasons:
                found[e.human_id] = Detection(e.human_id, e.t, reasons,
                                              np.linalg.norm(e.point_velocities, axis=1) + e.velocity_error())
        for d in self.check_frames(observations):
            old = found.get(d.human_id)
            found[d.human_id] = d if old is None else d._replace(reasons=old.reasons + d.reasons,
                                                                  speed_upper=np.maximum(old.speed_upper, d.speed_upper))
        return list(found.values())
