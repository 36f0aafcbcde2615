"""The safety-aware trajectory generator of Ragaglia et al. section 5, one 4 ms tick per call.

:class:`QPController` is the bare QP tick (the unshielded ``qp`` controller; a C++ port follows
exactly this tick). The library default, :class:`~safe_traj.robot.controller.verified.SafeTrajectoryController`,
runs it behind a verified stop (:mod:`.verified`).

Each :meth:`QPController.step` takes the robot state, the occupancy (the predicted human
occupancy; the safety rows use its union ``volumes``) and the TCP reference at k+1, and returns
the joint acceleration command u_k with the integrated references of eqs. (68)-(69) and full
diagnostics. Stages:

1. kinematics: one forward pass (:meth:`RobotModel.forward`);
2. joint box (66d-f) and the next-velocity box it implies;
3. distances (coal) and safety rows (66i) with exact pre-processing;
4. the QP (66): tracking cost + TCP limits (66g-h) + safety rows, solved by ProxQP (warm,
   one cold retry);
5. verification of the solution against every kept constraint; on failure, on an infeasible
   problem, on any non-finite input or output, or on any exception: the brake of eq. (67).

Nothing inside a tick raises: every failure becomes a brake with the reason in the
diagnostics.

**Cost (eq. 66a, extended).** In acceleration units (the paper's cost divided by Δt²):

- TCP linear velocity tracking, weight Q_v, of ``ẋ_ref + K_p (x_ref - x_{k+1})``. The paper's
  cost tracks ``ẋ_ref`` and puts Q_p = 0.1 on the position error, which with Δt = 4 ms acts
  like a position gain of Δt·Q_p/(2 Q_v) = 2e-4 s⁻¹ (a 5000 s time constant): after a deviation
  the robot would never return to the path. The feedback gain ``position_gain`` K_p (1/s) fixes
  that; ``position_gain = 0`` recovers the paper's cost exactly (the Q_p term is kept as is);
- TCP orientation: angular velocity tracking of ``ω_ref + K_o log(R_ref Rᵀ)``, weight Q_o
  (a pick-and-place tool must keep pointing down; the paper tracks position only);
- ``regularisation ‖u‖²`` so the Hessian stays positive definite near singularities;
- joint damping ``W_q ‖q̇_{k+1}‖²`` (``weight_joint_velocity``), with q̇_{k+1} = q̇_k + Δt u: the
  tracking terms see only the TCP, so on a redundant arm (the Panda, 7 joints for a 6-D task)
  the null-space velocity is otherwise free and drifts (only the tiny λ‖u‖² resists changing
  it, not keeping it). In acceleration units the term is ``½ W_q ‖u + q̇_k/Δt‖²``:
  ``H += W_q I``, ``g += W_q q̇_k/Δt``. It only changes which admissible command is chosen
  (cost, not constraints), so every safety argument is unchanged.

**Solver budget and fallback.** ProxQP's work per tick is capped (:func:`.qp.iteration_caps`);
a tick it does not solve within that is solved by DAQP (exact dual active set, the
``daqp`` package; the compiled core vendors the same solver), whose solution is verified like
ProxQP's. DAQP's infeasibility verdict is a certificate (brake ``infeasible``); if DAQP is not
installed or undecided, the SciPy LP decides the label, as before.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
import numpy as np
import pinocchio as pin

from safe_traj.errors import ConfigurationError
from safe_traj.robot.constraints.cartesian import CartesianLimits, tcp_rows
from safe_traj.robot.constraints.joint_limits import joint_box
from safe_traj.robot.constraints.safety import SafetyConstraintBuilder, SafetyParameters, SafetyRows
from safe_traj.robot.controller.base import Occupancy, Status, StepResult, TickDiagnostics, union_volumes, volumes_problem
from safe_traj.robot.controller.brake import brake_command
from safe_traj.robot.controller.qp import DenseQP
from safe_traj.robot.controller.reference import TaskReference
from safe_traj.robot.controller.stop import check_braking_time
from safe_traj.robot.model import RobotModel

#: statuses of :class:`TickDiagnostics` (members of :class:`~.base.Status`, equal to their strings)
SOLVED = Status.SOLVED
BRAKE_INVALID_INPUT = Status.BRAKE_INVALID_INPUT
BRAKE_INFEASIBLE = Status.BRAKE_INFEASIBLE
BRAKE_SOLVER_FAILURE = Status.BRAKE_SOLVER_FAILURE
BRAKE_VERIFICATION = Status.BRAKE_VERIFICATION
BRAKE_NONFINITE = Status.BRAKE_NONFINITE
BRAKE_EXCEPTION = Status.BRAKE_EXCEPTION
BRAKE_NO_STATE = Status.BRAKE_NO_STATE

__all__ = ["QPController", "ControllerParameters", "StepResult", "TickDiagnostics", "Status"]


@dataclass(frozen=True)
class ControllerParameters:
    """Parameters of the QP controller (validated; SI units).

    Attributes
    ----------
    dt: control period Δt, s (4 ms in the paper).
    safety: braking time T_s (s) and safety margin (m) of the safety rows.
    cartesian: TCP velocity (m/s) and acceleration (m/s²) limits, per axis (66g-h).
    weight_velocity: Q_v (eq. 72), on the TCP velocity residual (m/s).
    weight_position: Q_p (eq. 71), on the TCP position residual (m).
    weight_orientation: Q_o, on the TCP angular-velocity residual (rad/s).
    position_gain: K_p, 1/s, feedback toward the reference position (0 = paper's cost).
    orientation_gain: K_o, 1/s, feedback toward the reference orientation.
    regularisation: λ on ‖u‖², (m/s²)² per (rad/s²)².
    position_lookahead: strengthen (66d) so the robot can always brake before a joint limit.
    preprocess: drop provably inactive safety rows (exact; False only for tests/benchmarks).
    weight_joint_velocity: W_q, on the joint-velocity residual q̇_{k+1} (rad/s), in the cost units of
        Q_v per (m/s)² (so m²/rad²); damps the redundant joints' null-space drift (default 1e-3:
        a 1 rad/s null-space velocity costs as much as a 3 cm/s TCP velocity error).
    qp_eps_abs: ProxQP absolute tolerance; qp_max_iter: cap on ProxQP's outer iterations;
    qp_max_iter_in: cap on its inner iterations per outer one; qp_work_budget: ProxQP work per
        attempt in iterations × (row capacity + 36) (:func:`.qp.iteration_caps`).
    verify_tolerance: largest constraint violation accepted from the solver (constraint units).
    max_safety_rows: a tick with more safety rows (after pre-processing) brakes instead of solving.
    """

    dt: float = 0.004
    safety: SafetyParameters = field(default_factory=SafetyParameters)
    cartesian: CartesianLimits = field(default_factory=CartesianLimits)
    weight_velocity: float = 1.0
    weight_position: float = 0.1
    weight_orientation: float = 0.3
    position_gain: float = 8.0
    orientation_gain: float = 8.0
    regularisation: float = 1e-4
    weight_joint_velocity: float = 1e-3
    position_lookahead: bool = True
    preprocess: bool = True
    qp_eps_abs: float = 1e-9
    qp_max_iter: int = 100
    qp_max_iter_in: int = 2
    qp_work_budget: float = 4000.0
    verify_tolerance: float = 1e-6
    max_safety_rows: int = 2048

    def __post_init__(self) -> None:
        positive = ("dt", "regularisation", "qp_eps_abs", "verify_tolerance", "qp_work_budget")
        nonneg = ("weight_velocity", "weight_position", "weight_orientation", "position_gain", "orientation_gain",
                  "weight_joint_velocity")
        for name in positive:
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigurationError(f"ControllerParameters.{name} must be finite and > 0, got {v!r}")
        for name in nonneg:
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise ConfigurationError(f"ControllerParameters.{name} must be finite and >= 0, got {v!r}")
        if not (isinstance(self.max_safety_rows, int) and self.max_safety_rows >= 1):
            raise ConfigurationError(f"ControllerParameters.max_safety_rows must be an int >= 1, got {self.max_safety_rows!r}")
        for name in ("qp_max_iter", "qp_max_iter_in"):
            v = getattr(self, name)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise ConfigurationError(f"ControllerParameters.{name} must be an int >= 1, got {v!r}")


class QPController:
    """The QP of eq. (66) with the brake of eq. (67); create once, call :meth:`step` every Δt.

    Its brakes are NOT verified against the occupancy (eq. 1 at the current state does not make
    the eq. (67) brake collision-free); use
    :class:`~safe_traj.robot.controller.verified.SafeTrajectoryController` for that.

    Raises :class:`~safe_traj.errors.ConfigurationError` if ``params.safety.braking_time`` is
    shorter than the robot's acceleration limits allow a stop from full speed
    (:func:`~.stop.check_braking_time`).
    """

    def __init__(self, model: RobotModel, params: ControllerParameters | None = None) -> None:
        self.model = model
        self.params = params or ControllerParameters()
        check_braking_time(model.limits, self.params.safety.braking_time, "ControllerParameters.safety.braking_time")
        n = model.nq
        self.builder = SafetyConstraintBuilder(model, self.params.safety)
        self.data = model.create_data()
        self._ws = self.builder.create_workspace()
        self._links = self.builder.link_shapes()
        self._qp = self._new_qp(128)
        self._lo = np.empty(n)
        self._hi = np.empty(n)
        self._H = np.empty((n, n))
        self._g = np.empty(n)
        self._tcpC = np.empty((6, n))
        self._tcpl = np.empty(6)
        self._tcpu = np.empty(6)
        self._u = np.zeros(n)
        self._A_ls = np.empty((9, n))
        self._b_ls = np.empty(9)
        self._sqrt_w = tuple(float(np.sqrt(w)) for w in (self.params.weight_velocity, self.params.weight_position,
                                                          self.params.weight_orientation))
        self._last_q: np.ndarray | None = None
        self._last_v: np.ndarray | None = None
        self._trusted_rotation: np.ndarray | None = None
        #: the last tick's safety rows (for tests, shields and metrics)
        self.last_rows: SafetyRows | None = None
        #: set True to keep a copy of each tick's QP (H, g, C, l, u, lo, hi) in ``last_qp``
        self.record_qp = False
        self.last_qp: tuple[np.ndarray, ...] | None = None

    # ------------------------------------------------------------------ public API
    @property
    def dt(self) -> float:
        """Control period Δt (s)."""
        return self.params.dt

    def reset(self) -> None:
        """Forget the warm start and the last commanded state."""
        self._qp = self._new_qp(self._qp.capacity)
        self._last_q = self._last_v = None

    def step(self, q: np.ndarray, qdot: np.ndarray, occupancy: Occupancy,
             reference: TaskReference) -> StepResult:
        """One control tick. Never raises; on any problem it brakes and says why.

        ``occupancy``: a TimedOccupancy (its union ``volumes`` gives the rows) or a sequence of
        SweptVolume (:mod:`.base`).
        """
        t0 = time.perf_counter()
        diag = TickDiagnostics()
        try:
            result = self._step(q, qdot, union_volumes(occupancy), reference, diag)
        # The tick boundary of QPController: the one place a failure inside its tick (a bug
        # included) becomes the brake of eq. (67) with the reason, instead of an exception in the
        # 4 ms loop.  Everything below catches the package's own exceptions by name.
        except Exception as exc:  # noqa: BLE001 - the tick must never raise
            result = self._brake(q, qdot, diag, BRAKE_EXCEPTION, f"{type(exc).__name__}: {exc}")
        diag.total_ms = (time.perf_counter() - t0) * 1e3
        return result

    # ------------------------------------------------------------------ internals
    def _new_qp(self, capacity: int) -> DenseQP:
        p = self.params
        return DenseQP(self.model.nq, capacity=capacity, eps_abs=p.qp_eps_abs, max_iter=p.qp_max_iter,
                       max_iter_in=p.qp_max_iter_in, work_budget=p.qp_work_budget)

    def _step(self, q, qdot, volumes, reference: TaskReference, diag: TickDiagnostics) -> StepResult:
        p = self.params
        model = self.model
        dt = p.dt
        problem = model.check_state(q, qdot)
        if problem is None:
            problem = (reference.problem(self._trusted_rotation) if isinstance(reference, TaskReference)
                       else "reference is not a TaskReference")
            if problem is None:
                self._trusted_rotation = reference.rotation
        if problem is None:
            problem = _volumes_problem(volumes)
        if problem is not None:
            return self._brake(q, qdot, diag, BRAKE_INVALID_INPUT, problem)
        q = np.asarray(q, dtype=float)
        qdot = np.asarray(qdot, dtype=float)

        # 1. kinematics
        t = time.perf_counter()
        d = self.data
        model.forward(d, q, qdot)
        t_kin = time.perf_counter()

        # 2. joint box (66d-f) and the next-velocity range it implies
        lo, hi = joint_box(model.limits, q, qdot, dt, p.position_lookahead, out=(self._lo, self._hi))
        if np.any(lo > hi):
            i = int(np.flatnonzero(lo > hi)[0])
            diag.stages_ms["kinematics"] = (t_kin - t) * 1e3
            return self._brake(q, qdot, diag, BRAKE_INFEASIBLE,
                               f"joint limits infeasible on {model.limits.names[i]}: u in [{lo[i]:.4g}, {hi[i]:.4g}]")
        w_lo = qdot + dt * lo
        w_hi = qdot + dt * hi

        # 3. distances + safety rows (timed inside as one stage; distances dominate)
        rows = self.builder.build(self._ws, self._links, d, volumes, w_lo, w_hi, preprocess=p.preprocess)
        self.last_rows = rows
        t_rows = time.perf_counter()
        diag.rows_before = rows.rows_before
        diag.rows_after = rows.n_rows
        diag.pairs_total, diag.pairs_skipped = rows.pairs_total, rows.pairs_skipped
        diag.distance_queries = rows.distance_queries
        diag.min_distance = rows.min_distance

        if rows.n_rows > p.max_safety_rows:
            # occupancy engulfing the robot: a dense QP this size does not fit the tick (and
            # ProxQP aborts the process on ~30k rows); stopping is the safe answer
            diag.stages_ms.update(kinematics=(t_kin - t) * 1e3, distances=rows.distance_ms,
                                  constraints=(t_rows - t_kin) * 1e3 - rows.distance_ms)
            return self._brake(q, qdot, diag, BRAKE_INFEASIBLE,
                               f"{rows.n_rows} safety rows after pre-processing exceed max_safety_rows={p.max_safety_rows}")

        # 4. QP assembly
        self._assemble_cost(reference, qdot)
        J = d.tcp_jacobian
        tcp_rows(J[:3], d.tcp_drift[:3], d.tcp_velocity[:3], dt, p.cartesian, self._tcpC, self._tcpl, self._tcpu)
        m = rows.n_rows
        C = np.empty((6 + m, model.nq))
        C[:6] = self._tcpC
        C[6:] = dt * rows.C  # rows act on w = qdot + dt u
        ub = np.empty(6 + m)
        lb = np.empty(6 + m)
        ub[:6] = self._tcpu
        lb[:6] = self._tcpl
        ub[6:] = rows.f - rows.C @ qdot
        lb[6:] = -1e20
        # Unit-norm rows: the safety rows are ~1e-4 in size and ProxQP 0.8 reports false primal
        # infeasibility on such badly scaled rows (DAQP/quadprog solve them); normalising is exact.
        norms = np.sqrt(np.einsum("ij,ij->i", C, C))
        norms[norms == 0.0] = 1.0
        C /= norms[:, None]
        ub /= norms
        lb[:6] /= norms[:6]
        t_asm = time.perf_counter()
        if self.record_qp:
            self.last_qp = (self._H.copy(), self._g.copy(), C.copy(), lb.copy(), ub.copy(), lo.copy(), hi.copy())
        outcome = self._qp.solve(self._H, self._g, C, lb, ub, lo, hi)
        t_solve = time.perf_counter()
        diag.stages_ms.update(kinematics=(t_kin - t) * 1e3, distances=rows.distance_ms,
                              constraints=(t_rows - t_kin) * 1e3 - rows.distance_ms,
                              assembly=(t_asm - t_rows) * 1e3, solve=(t_solve - t_asm) * 1e3)
        diag.retried = outcome.retried
        diag.qp_status = outcome.status
        diag.qp_iterations = outcome.iterations
        solution = self._qp.x
        if not outcome.solved:
            # ProxQP did not finish within its budget: the same QP by DAQP (exact dual active set)
            flag, x = _daqp_solve(self._H, self._g, C, lb, ub, lo, hi)
            if flag >= 1:
                diag.solver_fallback = True
                solution = x
            else:
                if flag == _DAQP_INFEASIBLE:
                    feasible, what = False, "infeasible problem (DAQP certificate)"
                else:
                    # ProxQP cannot certify infeasibility of these (often degenerate) row sets
                    # quickly, so the label comes from an exact LP feasibility check (failed ticks only)
                    feasible = _feasible(C, lb, ub, lo, hi)
                    what = "feasible problem" if feasible else "infeasible problem (LP certificate)"
                kind = BRAKE_SOLVER_FAILURE if feasible else BRAKE_INFEASIBLE
                return self._brake(q, qdot, diag, kind,
                                   f"QP {outcome.status} after {'cold retry' if outcome.retried else 'first solve'}: {what}")
        u = self._u
        u[:] = solution
        if not np.all(np.isfinite(u)):
            return self._brake(q, qdot, diag, BRAKE_NONFINITE, "QP returned a non-finite command")
        # 5. verification against every constraint the QP was given (the box is enforced exactly)
        np.clip(u, lo, hi, out=u)
        Cu = C @ u
        viol = float(max(np.max(Cu - ub, initial=0.0), np.max(lb - Cu, initial=0.0)))
        diag.max_violation = viol
        if viol > p.verify_tolerance:
            return self._brake(q, qdot, diag, BRAKE_VERIFICATION, f"solution violates a constraint by {viol:.3g}")
        slack = ub[6:] - Cu[6:]
        diag.active_safety_rows = int(np.count_nonzero(slack <= 1e-7 * np.maximum(1.0, np.abs(ub[6:]))))
        return self._finish(q, qdot, u.copy(), diag)

    def _assemble_cost(self, ref: TaskReference, qdot: np.ndarray) -> None:
        """H, g of ½uᵀHu + gᵀu for the tracking cost and the joint damping (module docstring),
        in acceleration units."""
        p, d, dt = self.params, self.data, self.params.dt
        J = d.tcp_jacobian
        Jl, Ja = J[:3], J[3:]
        c_l, c_a = d.tcp_drift[:3], d.tcp_drift[3:]
        v_l, v_a = d.tcp_velocity[:3], d.tcp_velocity[3:]
        x = d.tcp_position
        x_pred = x + dt * v_l + 0.5 * dt * dt * c_l  # x_{k+1} without the u term
        kp, ko = p.position_gain, p.orientation_gain
        # linear velocity toward ẋ_ref + K_p (x_ref - x_{k+1})
        A_v = (1.0 + 0.5 * kp * dt) * Jl
        b_v = -(v_l + dt * c_l - ref.velocity - kp * (ref.position - x_pred)) / dt
        # paper's position term Q_p ‖x_{k+1} - x_ref‖² (divided by Δt²)
        A_p = 0.5 * dt * Jl
        b_p = -(x_pred - ref.position) / dt
        # orientation: angular velocity toward ω_ref + K_o log(R_ref Rᵀ)
        e_R = pin.log3(ref.rotation @ d.tcp_rotation.T)
        A_o = Ja
        b_o = -(v_a + dt * c_a - ref.angular_velocity - ko * e_R) / dt
        # one stacked least-squares system: H = AᵀA + λI, g = -Aᵀb
        Aall, ball = self._A_ls, self._b_ls
        sv, sp, so = self._sqrt_w
        np.multiply(A_v, sv, out=Aall[0:3])
        np.multiply(A_p, sp, out=Aall[3:6])
        np.multiply(A_o, so, out=Aall[6:9])
        np.multiply(b_v, sv, out=ball[0:3])
        np.multiply(b_p, sp, out=ball[3:6])
        np.multiply(b_o, so, out=ball[6:9])
        np.matmul(Aall.T, Aall, out=self._H)
        self._H.flat[:: self._H.shape[0] + 1] += p.regularisation
        np.matmul(Aall.T, ball, out=self._g)
        self._g *= -1.0
        wq = p.weight_joint_velocity
        if wq > 0.0:  # ½ W_q ‖u + q̇/Δt‖²
            self._H.flat[:: self._H.shape[0] + 1] += wq
            self._g += wq * qdot / dt

    def _finish(self, q: np.ndarray, qdot: np.ndarray, u: np.ndarray, diag: TickDiagnostics) -> StepResult:
        dt = self.params.dt
        # eqs. (68)-(69): references for the axis controller (ideal tracking: the next state)
        qdot_next = qdot + dt * u
        q_next = q + dt * qdot + 0.5 * dt * dt * u
        self._last_q, self._last_v = q_next, qdot_next
        return StepResult(u, q_next, qdot_next, diag)

    def _brake(self, q, qdot, diag: TickDiagnostics, status: str, reason: str) -> StepResult:
        """Eq. (67) from the measured state, or from the last commanded state if it is unusable.

        Never invents a position: with no usable state and no history the command holds what is
        known (q if finite, velocity reference 0) and is flagged ``command_valid=False``.
        """
        diag.status, diag.brake, diag.reason = status, True, reason
        if diag.min_distance == float("inf") and not diag.stages_ms.get("constraints"):
            diag.min_distance = float("nan")  # not evaluated this tick (not "no obstacle")
        n = self.model.nq
        amax = self.model.limits.accel_max
        qa = _as_vector(q, n)
        va = _as_vector(qdot, n)
        if qa is None or va is None:
            if self._last_q is not None and self._last_v is not None:
                # the measured state is unusable: brake from what we commanded last (ideal tracking)
                qa, va = self._last_q, self._last_v
                diag.reason += "; braking from the last commanded state"
            else:
                diag.status = BRAKE_NO_STATE
                diag.reason += "; no valid state known: hold, command flagged invalid (trip the drive stop)"
                z = np.zeros(n)
                hold = qa.copy() if qa is not None else np.zeros(n)
                return StepResult(z, hold, z.copy(), diag, command_valid=False)
        u = brake_command(va, amax, self.params.dt)
        return self._finish(qa, va, u, diag)


def _as_vector(x, n: int) -> np.ndarray | None:
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError):
        return None
    if a.shape != (n,) or not np.all(np.isfinite(a)):
        return None
    return a


#: kept for importers of the old private name; the public one is :func:`.base.volumes_problem`
_volumes_problem = volumes_problem


_DAQP_INFEASIBLE = -1  # DAQP's exit flag for a certified infeasible problem
_DAQP_MISSING = -100


def _daqp_solve(H, g, C, lb, ub, lo, hi) -> tuple[int, np.ndarray | None]:
    """DAQP on the tick's QP (box first, then the rows): (exit flag, x); flag >= 1 solved,
    -1 infeasible (certified); ``_DAQP_MISSING`` when the ``daqp`` package is not installed."""
    try:
        import daqp
    except ImportError:
        return _DAQP_MISSING, None
    n = H.shape[0]
    bu = np.concatenate([hi, ub])
    bl = np.concatenate([lo, np.where(lb > -1e19, lb, -1e30)])
    x, _fval, flag, _info = daqp.solve(np.ascontiguousarray(H, dtype=float), np.ascontiguousarray(g, dtype=float),
                                        np.ascontiguousarray(C, dtype=float), bu, bl, np.zeros(n + C.shape[0], dtype=np.intc))
    flag = int(flag)
    return flag, (np.asarray(x, dtype=float).copy() if flag >= 1 else None)


def _feasible(C: np.ndarray, lb: np.ndarray, ub: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> bool:
    """Whether ``lb <= C u <= ub, lo <= u <= hi`` has a solution (HiGHS LP; failed ticks only)."""
    from scipy.optimize import linprog

    fin = lb > -1e19
    A = np.vstack([C, -C[fin]])
    b = np.concatenate([ub, -lb[fin]])
    res = linprog(np.zeros(C.shape[1]), A_ub=A, b_ub=b, bounds=list(zip(lo, hi)), method="highs")
    return bool(res.status == 0)
