"""One row of ``ticks.csv``: :class:`TickRecord`, whose fields ARE the CSV's fixed columns.

The field order is the column order (:data:`TICK_COLUMNS`); per-human columns
(:func:`human_columns`) follow them. Units: s, rad, rad/s, m, m/s, ms; booleans are written 0/1.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any

from safe_traj.human.model import N_DOF, POINTS


@dataclass(slots=True)
class TickRecord:
    """Everything recorded at one tick, at the tick's state (before the robot moves)."""

    t: float  #: simulated time, s
    path_time: float  #: the controller's progress along the nominal timing law, s
    q0: float  #: joint positions, rad
    q1: float
    q2: float
    q3: float
    q4: float
    q5: float
    qd0: float  #: joint velocities, rad/s
    qd1: float
    qd2: float
    qd3: float
    qd4: float
    qd5: float
    tcp_x: float  #: TCP position, m
    tcp_y: float
    tcp_z: float
    tcp_speed: float  #: m/s
    path_deviation: float  #: distance of the TCP to the nominal path, m
    stopped: bool  #: TCP at rest while the task wants motion (timing law moving, or TCP away from its pose)
    in_dwell: bool  #: the task is dwelling at a pick/place pose with the TCP there
    done: bool  #: the path clock reached the end of the task
    min_volume_distance: float  #: controller's minimum link-occupancy distance, m
    min_true_distance: float  #: ground-truth robot-body separation, m (<= 0: contact)
    contact: bool
    brake: bool  #: the executed command is the eq. (67) brake
    status: str  #: the controller's status for this tick
    qp_retried: bool
    qp_failure: bool
    violation: bool  #: an executed command exceeds a safety row (independent check)
    max_row_violation: float
    shield_override: bool
    scale: float  #: speed scale / progress rate of the path clock
    rows_after: int  #: safety rows after pre-processing
    n_volumes: int
    n_tracks: int
    out_of_bounds: bool  #: some human left the model's bounds
    tick_ms: float  #: controller time, ms (measurement, not an input)
    occupancy_ms: float
    fusion_ms: float

    def values(self) -> list[Any]:
        """The row in column order."""
        return [getattr(self, name) for name in TICK_COLUMNS]


#: fixed per-tick columns of ticks.csv (per-human columns h{i}_... follow).
TICK_COLUMNS: tuple[str, ...] = tuple(f.name for f in fields(TickRecord))

#: columns written as 0/1 and returned as int arrays by :func:`~safe_traj.sim.loop.run_simulation`.
BOOLEAN_COLUMNS: tuple[str, ...] = ("stopped", "in_dwell", "done", "contact", "brake", "qp_retried", "qp_failure",
                                    "violation", "shield_override", "out_of_bounds")


def human_columns(n_humans: int) -> list[str]:
    """Per-human columns: every skeleton point (x, y, z) then the joint positions and velocities."""
    cols: list[str] = []
    for i in range(n_humans):
        cols += [f"h{i}_{pt}_{c}" for pt in POINTS for c in "xyz"]
        cols += [f"h{i}_p{j}" for j in range(N_DOF)] + [f"h{i}_pd{j}" for j in range(N_DOF)]
    return cols


#: joints held by the fixed columns q0..q5 / qd0..qd5 of :class:`TickRecord`
FIXED_JOINTS = 6


def extra_joint_columns(nq: int) -> list[str]:
    """Columns ``q6.. qd6..`` of a robot with more than 6 joints (after the fixed columns); a robot
    with fewer joints writes 0 in the unused fixed ones."""
    return [f"q{j}" for j in range(FIXED_JOINTS, nq)] + [f"qd{j}" for j in range(FIXED_JOINTS, nq)]


def split_joints(x: Any) -> tuple[list[float], list[float]]:
    """``(first 6 padded with 0, the rest)`` of a joint vector, for the fixed and extra columns."""
    vals = [float(v) for v in x]
    head = (vals + [0.0] * FIXED_JOINTS)[:FIXED_JOINTS]
    return head, vals[FIXED_JOINTS:]
