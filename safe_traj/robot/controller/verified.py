"""Every executed command keeps a verified stop: the library's default controller.

:class:`VerifiedStop` sits behind any :class:`~.base.Controller` (the QP of eq. 66, the speed
scaling baseline, ...). Each tick (Pereira & Althoff section I, Fig. 1, applied to every tick):

1. the inner controller proposes a command u (or brakes, e.g. on an infeasible QP);
2. if it proposed a command, the stop that would follow it (one Δt of u, then a stopping
   manoeuvre to rest, :mod:`.stop`) is verified against the occupancy valid over the time each
   part of it takes (:mod:`.verification`), one candidate manoeuvre after the other
   (``manoeuvres``, default ``("synchronised", "eq67")``); the first that verifies becomes the
   *stop in force* and u is executed;
3. otherwise (no candidate verified, or the inner controller braked) the proposal is NOT
   executed: the stop in force continues, tick by tick, exactly as it was verified. It is
   re-checked against the current occupancy; if it no longer verifies, fresh manoeuvres from
   the current state are tried and the first that verifies replaces it. If none verifies (new
   information contradicts the old proof, e.g. a person appeared inside its gap), the stop in
   force is executed anyway: ``stop_verified = False``, status ``stop_unverified``, counted
   in :attr:`VerifiedStop.unverified_stops` (only while moving: a robot at rest stays at rest,
   verified when its capsules are clear of the occupancy).

What ``unverified_stops`` counts: moving ticks whose executed stop is not verified against the
*current* occupancy. That includes real contradictions (new information inside an old proof's
gap) but also conservative re-check failures: the current occupancy's slices are not nested in
the old ones (slice edges move with "now") and the remainder is re-chunked, so a stop verified
tightly at tick j can fail its re-check at tick j+1 although its proof still holds under (A1).
The counter is therefore an upper bound on assumption violations (measured: 0-35 per 100
adversarial ticks with 20 ms slices, with 0 contacts while moving).

``unproved_stops`` is the crisp count: moving ticks whose executed stop has no proof at all (no
stop in force while moving, e.g. after :meth:`~VerifiedStop.reset` at speed; the state left the
plan and the recomputed stop does not verify; unusable input with no stop in force). Under the
assumptions, from a verified start, it is 0 (the invariant of the induction below);
``diag.stop_proved`` says the same per tick.

Continuing "exactly": the stop in force is stored as its tick-by-tick plan and its next
acceleration is executed while the measured state equals the plan's (ideal tracking). If the
state left the plan (tracking error), the same manoeuvre is recomputed from the measured state;
both manoeuvres are memoryless (:mod:`.stop`), so under ideal tracking this is the same command,
and for the eq. (67) brake "continue the verified stop" and "brake from here" coincide.

**Soundness.** Assume (A1) every person moves within the human model's bounds and the estimate
is within its bounds, so every occupancy handed to :meth:`VerifiedStop.step` encloses the
humans over each of its slices (:mod:`safe_traj.geometry.occupancy`); (A2) ideal tracking of
the commanded piecewise-constant accelerations; (A3) the link capsules enclose the robot.
Claim: the robot is at rest before any contact, for every admissible human motion, including
ticks where the QP is infeasible. Induction over ticks on the invariant "the stop in force was
verified at some tick j against occupancy O_j and its remainder is what the robot executes if no
new command is accepted": at tick k either a new command is executed together with a stop
verified against O_k (the new stop in force), or the stop in force continues (verified against
O_j, j < k, still enclosing the humans over the remaining interval by A1, which O_j covered since
the stop's whole duration lay within its horizon) or is replaced by one verified against O_k.
In every case the motion from now to rest is one whose swept volumes (sound by A2, A3,
:mod:`.verification`) are disjoint from a sound occupancy over the same times: no contact while
moving. The base case is a robot at rest (a verified stop of zero length). Ticks with an
infeasible or failed QP are case 2 (the inner brake is never executed unverified: that was
issue 8's defect). Outside the assumptions (a person appears inside an old proof's gap) the
robot still executes the stop in force, and says so (``stop_verified = False``).

The wrapper never raises inside a tick.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from safe_traj.errors import ConfigurationError, ModelError
from safe_traj.geometry.occupancy import TimedOccupancy
from safe_traj.robot.controller.base import Controller, Occupancy, Status, StepResult, TickDiagnostics, as_timed
from safe_traj.robot.controller.controller import ControllerParameters, QPController
from safe_traj.robot.controller.stop import MANOEUVRES, StopPlan
from safe_traj.robot.controller.verification import StopVerifier, Verification, VerificationParameters
from safe_traj.robot.model import RobotModel


@dataclass(frozen=True)
class VerifiedStopParameters:
    """``verification``: chunking and margin of the check; ``manoeuvres``: candidate stops in the
    order tried (names of :data:`.stop.MANOEUVRES`); ``state_tolerance``: how far (rad, rad/s)
    the measured state may be from the plan's and still count as on it."""

    verification: VerificationParameters = field(default_factory=VerificationParameters)
    manoeuvres: tuple[str, ...] = ("synchronised", "eq67")
    state_tolerance: float = 1e-9

    def __post_init__(self) -> None:
        m = tuple(self.manoeuvres)
        if not m or any(k not in MANOEUVRES for k in m) or len(set(m)) != len(m):
            raise ConfigurationError(f"VerifiedStopParameters.manoeuvres must be distinct names among "
                                     f"{sorted(MANOEUVRES)}, got {self.manoeuvres!r}")
        object.__setattr__(self, "manoeuvres", m)
        if not (np.isfinite(self.state_tolerance) and self.state_tolerance >= 0):
            raise ConfigurationError(f"VerifiedStopParameters.state_tolerance must be finite and >= 0, got {self.state_tolerance!r}")


#: stop verifiers: the compiled core (default) or the Python oracle (:class:`~.verification.StopVerifier`)
VERIFIER_BACKENDS = ("compiled", "reference")


class VerifiedStop:
    """Any controller behind a verified stop (module docstring).

    Counters (since construction or :meth:`reset`): :attr:`ticks`, :attr:`overrides` (proposals
    not executed), :attr:`unverified_stops` (moving ticks whose stop does not verify against the
    current occupancy), :attr:`unproved_stops` (moving ticks whose stop was never verified against
    any occupancy: the induction's invariant broken; 0 under the assumptions from a verified start).
    :attr:`last_verification` is the check that decided the last tick.
    """

    def __init__(self, inner: Controller, stop_params: VerifiedStopParameters | None = None,
                 verifier_backend: str = "compiled") -> None:
        if verifier_backend not in VERIFIER_BACKENDS:
            raise ConfigurationError(f"VerifiedStop verifier_backend must be one of {VERIFIER_BACKENDS}, "
                                     f"got {verifier_backend!r}")
        self.inner = inner
        self.model: RobotModel = inner.model
        self.stop_params = stop_params or VerifiedStopParameters()
        #: why the reference verifier runs although the compiled one was asked for ("" if it does not)
        self.verifier_note = ""
        verifier: StopVerifier | None = None
        if verifier_backend == "compiled":
            try:
                from safe_traj.robot.controller.compiled_verification import CompiledStopVerifier

                verifier = CompiledStopVerifier(self.model, inner.dt, self.stop_params.verification)
            except (ConfigurationError, ModelError) as exc:
                # no compiled core, or a model edited in memory after loading its URDF: the Python
                # verifier, identical by test
                self.verifier_note = str(exc)
        self.verifier = verifier or StopVerifier(self.model, inner.dt, self.stop_params.verification)
        #: which verifier checks the stops: "compiled" (safe_traj._core) or "reference" (Python)
        self.verifier_backend = "reference" if type(self.verifier) is StopVerifier else "compiled"
        self._amax = self.model.limits.accel_max
        self._plan: StopPlan | None = None
        self._k = 0
        self._proved = False
        self.ticks = self.overrides = self.unverified_stops = self.unproved_stops = 0
        self.last_verification: Verification | None = None

    @property
    def dt(self) -> float:
        return self.inner.dt

    @property
    def params(self) -> Any:
        """The inner controller's parameters."""
        return self.inner.params

    @property
    def stop_in_force(self) -> StopPlan | None:
        """The verified stop the robot executes if no new command is accepted (from now)."""
        return None if self._plan is None else self._plan.remainder(self._k)

    def reset(self) -> None:
        """Reset the inner controller, forget the stop in force and zero the counters."""
        self.inner.reset()
        self._plan = None
        self._k = 0
        self._proved = False
        self.ticks = self.overrides = self.unverified_stops = self.unproved_stops = 0
        self.last_verification = None

    # ------------------------------------------------------------------ the tick
    def step(self, q: np.ndarray, qdot: np.ndarray, occupancy: Occupancy, reference: Any) -> StepResult:
        """One tick: the inner proposal if its stop verifies, else the stop in force. Never raises."""
        t0 = time.perf_counter()
        res = self.inner.step(q, qdot, occupancy, reference)
        diag = res.diagnostics
        diag.proposal_status = str(diag.status)
        self.ticks += 1
        tv, cv = time.perf_counter(), time.thread_time()
        try:
            out = self._decide(q, qdot, occupancy, res, diag)
        # The tick boundary of the verification (the inner controller's step has its own and
        # never raises): a failure while verifying continues the stop already in force.
        except Exception as exc:  # noqa: BLE001 - the tick must never raise: continue the stop in force
            out = self._continue_unchecked(q, qdot, res, diag, f"verification error {type(exc).__name__}: {exc}")
        diag.stages_ms["verify"] = (time.perf_counter() - tv) * 1e3
        diag.stages_ms["verify_cpu"] = (time.thread_time() - cv) * 1e3  # this thread's CPU time
        diag.total_ms = (time.perf_counter() - t0) * 1e3
        return out

    def _decide(self, q, qdot, occupancy: Occupancy, res: StepResult, diag: TickDiagnostics) -> StepResult:
        self.verifier.begin_tick()
        self.last_verification = None
        # geometry needs a finite state only: a q outside its joint limit (the QP's concern) is checked too
        problem = self.model.check_state(q, qdot, position_tolerance=math.inf)
        occ = as_timed(occupancy)
        if isinstance(occ, TimedOccupancy):
            problem = problem or _occupancy_problem(occ)
        else:
            problem = problem or occ
        if problem is not None:
            return self._continue_unchecked(q, qdot, res, diag, f"no check possible: {problem}")
        q = np.asarray(q, float)
        qdot = np.asarray(qdot, float)
        dt = self.dt
        proposal_reason = ""
        if not diag.brake and res.command_valid:
            q1, v1 = res.q_next, res.qdot_next
            for kind in self.stop_params.manoeuvres:
                plan = MANOEUVRES[kind](q1, v1, self._amax, dt)
                ver = self.verifier.verify(q, qdot, res.u, plan, occ)
                if ver.verified:
                    self._plan, self._k, self._proved = plan, 0, True
                    self.last_verification = ver
                    diag.stop_proved = True
                    diag.stop_verified, diag.stop_kind, diag.min_stop_separation = True, kind, ver.min_separation
                    return res
                proposal_reason = proposal_reason or ver.reason
                diag.min_stop_separation = _nanmin(diag.min_stop_separation, ver.min_separation)
        else:
            proposal_reason = f"inner controller: {diag.status}: {diag.reason}"
        return self._override(q, qdot, occ, res, diag, proposal_reason)

    def _override(self, q, qdot, occ: TimedOccupancy, res: StepResult, diag: TickDiagnostics, why: str) -> StepResult:
        """The proposal is rejected: continue the stop in force (re-checked), or a fresh verified one."""
        self.overrides += 1
        cont, on_plan = self._continuation(q, qdot)
        candidates: list[StopPlan] = [cont] if cont is not None else []
        for kind in self.stop_params.manoeuvres:
            if cont is not None and kind == cont.kind:
                continue  # on the plan, or recomputed from here: the same stop as the continuation
            candidates.append(MANOEUVRES[kind](q, qdot, self._amax, self.dt))
        chosen, ver = None, None
        for plan in candidates:
            v = self.verifier.verify(q, qdot, None, plan, occ)
            diag.min_stop_separation = _nanmin(diag.min_stop_separation, v.min_separation)
            if v.verified:
                chosen, ver = plan, v
                break
            ver = ver or v
        verified = chosen is not None
        if chosen is None:
            chosen = candidates[0]
        # proved: verified now, or the on-plan remainder of a stop verified earlier (its proof holds under A1)
        proved = verified or (chosen is cont and on_plan and self._proved)
        self.last_verification = ver
        moving = chosen.ticks > 0
        if verified:
            status = Status.STOP_CONTINUED
        elif moving:
            status = Status.STOP_UNVERIFIED
            self.unverified_stops += 1
        else:
            status = Status.STOP_CONTINUED  # at rest: stays at rest (contact at rest is allowed)
        diag.stop_reason = why if verified else f"{why}; no stop verifies: {ver.reason if ver else ''}"
        return self._execute(chosen, res, diag, status, verified, proved)

    def _continuation(self, q: np.ndarray, qdot: np.ndarray) -> tuple[StopPlan | None, bool]:
        """The stop in force from now and whether the state is on it: its remainder if so, else
        the same manoeuvre recomputed from the measured state (memoryless, :mod:`.stop`)."""
        if self._plan is None:
            return None, False
        rest = self._plan.remainder(self._k)
        tol = self.stop_params.state_tolerance
        if np.allclose(rest.Q[0], q, rtol=0.0, atol=tol) and np.allclose(rest.V[0], qdot, rtol=0.0, atol=tol):
            return rest, True
        return MANOEUVRES[rest.kind](q, qdot, self._amax, self.dt), False

    def _execute(self, plan: StopPlan, res: StepResult, diag: TickDiagnostics, status: Status,
                 verified: bool, proved: bool) -> StepResult:
        """Execute the first tick of ``plan`` (from its own first state) and keep it in force."""
        self._plan, self._k, self._proved = plan, 1, proved
        diag.stop_proved = proved
        if plan.ticks and not proved:
            self.unproved_stops += 1
        diag.status, diag.brake, diag.override = status, True, True
        diag.stop_verified, diag.stop_kind = verified, plan.kind if plan.ticks else "rest"
        diag.reason = f"{diag.stop_reason}" if not diag.reason else f"{diag.reason}; {diag.stop_reason}"
        if plan.ticks:
            u, qn, vn = plan.U[0].copy(), plan.Q[1].copy(), plan.V[1].copy()
        else:
            u, qn, vn = np.zeros(plan.Q.shape[1]), plan.Q[0].copy(), np.zeros(plan.Q.shape[1])
        return StepResult(u, qn, vn, diag, command_valid=True)

    def _continue_unchecked(self, q, qdot, res: StepResult, diag: TickDiagnostics, why: str) -> StepResult:
        """No check is possible (unusable state or occupancy, or an error): continue the stop in
        force from the plan's own state (what was commanded last); with none, stop unverified
        (the inner brake if it braked, else the first manoeuvre from the measured state)."""
        self.overrides += 1
        diag.stop_reason = why
        proved = False
        if self._plan is not None:
            plan = self._plan.remainder(self._k)
            proved = self._proved  # what was commanded last: on it under ideal tracking
        elif not diag.brake:  # an unchecked proposal is never executed (the inner accepted the state)
            plan = MANOEUVRES[self.stop_params.manoeuvres[0]](np.asarray(q, float), np.asarray(qdot, float),
                                                               self._amax, self.dt)
        else:  # the inner brake (eq. 67 from the best state known), unverified
            diag.stop_verified = False
            if np.any(res.qdot_next != 0.0):
                self.unverified_stops += 1
                self.unproved_stops += 1
            diag.reason = f"{diag.reason}; {why}" if diag.reason else why
            return res
        moving = plan.ticks > 0
        if moving:
            self.unverified_stops += 1
        return self._execute(plan, res, diag, Status.STOP_UNVERIFIED if moving else Status.STOP_CONTINUED, False, proved)


class SafeTrajectoryController(VerifiedStop):
    """The library default: the QP of Ragaglia et al. eq. (66) behind a verified stop.

    ``SafeTrajectoryController(RobotModel.irb140())`` verifies every executed command's stop
    (:mod:`.verified`); the unshielded QP is :class:`~.controller.QPController`.
    ``params`` are the QP's, ``stop_params`` the verification's; ``backend`` selects the QP tick
    and ``verifier_backend`` the stop verifier (``"compiled"`` default, ``"reference"`` the Python
    oracle).
    """

    def __init__(self, model: RobotModel, params: ControllerParameters | None = None,
                 stop_params: VerifiedStopParameters | None = None, backend: str = "compiled",
                 verifier_backend: str = "compiled") -> None:
        # the QP tick: compiled (safe_traj._core, the default) or the numpy reference oracle
        if backend not in ("compiled", "reference"):
            raise ConfigurationError(f"SafeTrajectoryController backend must be 'compiled' or 'reference', got {backend!r}")
        inner: Controller | None = None
        #: why the reference tick runs although the compiled one was asked for ("" if it does not)
        self.backend_note = ""
        if backend == "compiled":
            from safe_traj.robot.controller.compiled import CompiledController

            try:
                inner = CompiledController(model, params)
            except ModelError as exc:
                # the core loads the robot from its URDF file; a model edited in memory (a TCP frame
                # added, joints locked) cannot be rebuilt there: the numpy tick, identical by test
                self.backend_note = str(exc)
        if inner is None:
            inner = QPController(model, params)
        self.backend = "reference" if isinstance(inner, QPController) else "compiled"
        super().__init__(inner, stop_params, verifier_backend)

    @property
    def qp(self) -> Controller:
        """The QP tick behind the verified stop (compiled or reference)."""
        return self.inner

    # pass-throughs for tools that inspect the QP (bench, metrics)
    @property
    def last_rows(self):
        return self.inner.last_rows

    @property
    def record_qp(self) -> bool:
        return self.inner.record_qp

    @record_qp.setter
    def record_qp(self, value: bool) -> None:
        self.inner.record_qp = bool(value)

    @property
    def last_qp(self):
        return self.inner.last_qp

    @property
    def builder(self):
        return self.inner.builder


def _occupancy_problem(occ: TimedOccupancy) -> str | None:
    from safe_traj.robot.controller.base import volumes_problem

    p = volumes_problem(occ.volumes)
    if p is None:
        for i, s in enumerate(occ.slices):
            p = volumes_problem(s)
            if p is not None:
                return f"slice {i}: {p}"
    return p


def _nanmin(a: float, b: float) -> float:
    if math.isnan(a):
        return b
    if math.isnan(b):
        return a
    return min(a, b)
