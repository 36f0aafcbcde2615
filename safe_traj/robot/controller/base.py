"""What every controller is: one interface, one statuses enum, one result type.

A controller is created once and called every Δt (:class:`Controller`):

    reset() -> None
    step(q, qdot, occupancy, reference) -> StepResult

- ``q``, ``qdot``: measured joint positions (rad) and velocities (rad/s);
- ``occupancy``: the human occupancy, either a
  :class:`~safe_traj.geometry.occupancy.TimedOccupancy` (union ``volumes`` over its horizon for
  the safety rows, time ``slices`` for stop verification) or a plain sequence of
  :class:`~safe_traj.geometry.volume.SweptVolume`. A plain sequence is read as
  ``TimedOccupancy.single(volumes)``: **the volumes are assumed to enclose the humans for all
  future time** (static obstacles, or a caller who already swept them over a horizon at least
  as long as any stop). Pass a TimedOccupancy whenever that is not true;
- ``reference``: the TCP reference at k+1 (:class:`~safe_traj.robot.controller.reference.TaskReference`);
  the speed-scaling baseline follows its own path and ignores it.

The result carries the joint acceleration command u (rad/s²), the references of Ragaglia et al.
eqs. (68)-(69) for the axis controller and a :class:`TickDiagnostics`. Nothing inside ``step``
raises: every problem becomes a stop with its reason.

Statuses (:class:`Status`) are ``str`` values, so ``diag.status == "solved"`` and CSV/JSON
output are unchanged from the string constants they replace.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Protocol, Sequence, Union, runtime_checkable

import numpy as np

from safe_traj.geometry.occupancy import TimedOccupancy
from safe_traj.geometry.volume import SweptVolume


class Status(str, Enum):
    """Outcome of one tick (the value is what CSVs and JSON show)."""

    #: the proposed command was executed (for a verified-stop controller: and its stop verified)
    SOLVED = "solved"
    BRAKE_INVALID_INPUT = "brake_invalid_input"
    BRAKE_INFEASIBLE = "brake_infeasible"
    BRAKE_SOLVER_FAILURE = "brake_solver_failure"
    BRAKE_VERIFICATION = "brake_verification_failed"
    BRAKE_NONFINITE = "brake_nonfinite_output"
    BRAKE_EXCEPTION = "brake_exception"
    BRAKE_NO_STATE = "brake_no_state"
    #: legacy ``qp+shield`` override (:mod:`.shield`)
    BRAKE_SHIELD_OVERRIDE = "brake_shield_override"
    #: verified-stop controller: the proposal was rejected (its stop did not verify, or the inner
    #: controller braked) and a verified stop continues
    STOP_CONTINUED = "stop_continued"
    #: verified-stop controller: no stop could be verified against the current occupancy; the
    #: previously verified stop continues anyway (counted in ``unverified_stops``)
    STOP_UNVERIFIED = "stop_unverified"

    def __str__(self) -> str:  # CSV writers and f-strings show the value, not "Status.SOLVED"
        return str.__str__(self)

    def __format__(self, spec: str) -> str:
        return str.__format__(str.__str__(self), spec)


@dataclass
class TickDiagnostics:
    """What one tick did: path taken, sizes, timings (ms) and the stop reason if any.

    Stop verification (filled by :class:`~safe_traj.robot.controller.verified.VerifiedStop`;
    a bare QP or scaling controller leaves the defaults):

    - ``stop_verified``: the stop that follows the executed command is proved collision-free
      against the occupancy of this tick;
    - ``stop_proved``: that stop was verified against the occupancy of this tick or of an earlier
      one (the on-plan remainder of a stop in force keeps its proof);
    - ``override``: the proposed command was rejected and the previously verified stop continued;
    - ``stop_kind``: the manoeuvre of the stop in force (``"synchronised"``, ``"eq67"``, ``"rest"``);
    - ``stop_reason``: why a proposal was rejected / why no stop verified ("" otherwise);
    - ``min_stop_separation``: smallest separation (m) found between the robot's swept stop
      volumes and the occupancy in the verification (a lower bound; nan if not evaluated);
    - ``proposal_status``: the inner controller's own status for this tick;
    - ``stages_ms["verify"]``: time spent in verification (wall; ``"verify_cpu"``: thread CPU).
    """

    status: str = Status.SOLVED
    brake: bool = False
    retried: bool = False
    #: ProxQP failed within its iteration budget and DAQP's solution of the same QP was used
    solver_fallback: bool = False
    reason: str = ""
    qp_status: str = ""
    qp_iterations: int = 0
    rows_before: int = 0
    rows_after: int = 0
    active_safety_rows: int = 0
    pairs_total: int = 0
    pairs_skipped: int = 0
    distance_queries: int = 0
    min_distance: float = float("inf")
    max_violation: float = 0.0
    stages_ms: dict[str, float] = field(default_factory=dict)
    total_ms: float = 0.0
    stop_verified: bool = False
    stop_proved: bool = False
    override: bool = False
    stop_kind: str = ""
    stop_reason: str = ""
    min_stop_separation: float = float("nan")
    proposal_status: str = ""


@dataclass
class StepResult:
    """Command of one tick: u (rad/s²) and the references of eqs. (68)-(69) for the axis controller."""

    u: np.ndarray
    q_next: np.ndarray
    qdot_next: np.ndarray
    diagnostics: TickDiagnostics
    #: False only when no usable robot state is known at all (status ``brake_no_state``): the
    #: references are then a best-effort hold and the caller must trip the drive stop.
    command_valid: bool = True


#: what ``step`` accepts as the human occupancy
Occupancy = Union[TimedOccupancy, Sequence[SweptVolume]]


@runtime_checkable
class Controller(Protocol):
    """Every controller: create once, :meth:`reset` between runs, :meth:`step` every Δt.

    ``model`` is the :class:`~safe_traj.robot.model.RobotModel` it commands and ``dt`` its
    control period (s).
    """

    model: Any

    @property
    def dt(self) -> float: ...

    def reset(self) -> None: ...

    def step(self, q: np.ndarray, qdot: np.ndarray, occupancy: Occupancy, reference: Any) -> StepResult: ...


def as_timed(occupancy: Occupancy) -> TimedOccupancy | str:
    """The occupancy as a :class:`TimedOccupancy`, or the reason it is unusable (never raises).

    A plain sequence of volumes becomes ``TimedOccupancy.single(volumes)`` (valid forever: see
    the module docstring for that assumption).
    """
    if isinstance(occupancy, TimedOccupancy):
        return occupancy
    problem = volumes_problem(occupancy)
    if problem is not None:
        return problem
    return TimedOccupancy.single(tuple(occupancy), math.inf)


def union_volumes(occupancy: Occupancy) -> Sequence[SweptVolume]:
    """The volumes the safety rows are built from: ``occupancy.volumes`` for a TimedOccupancy,
    the sequence itself otherwise (validated later by :func:`volumes_problem`)."""
    return occupancy.volumes if isinstance(occupancy, TimedOccupancy) else occupancy


def volumes_problem(volumes: object) -> str | None:
    """Reason the obstacle list is unusable, else None. A SweptVolume is finite by construction
    (validated, read-only vertices), so only the types need checking here."""
    try:
        for i, v in enumerate(volumes):  # type: ignore[call-overload]
            if not isinstance(v, SweptVolume):
                return f"obstacle {i} is a {type(v).__name__}, not a SweptVolume"
    except TypeError:
        return "obstacles are not a sequence of SweptVolume"
    return None
