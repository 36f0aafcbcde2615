"""One interface for every constraint kind on the tick's decision variable u (rad/s²).

In the style of mink's ``limit.compute_qp_inequalities(configuration, dt)``: a constraint looks
at the robot state already evaluated in a :class:`~safe_traj.robot.model.RobotData` (after
:meth:`RobotModel.forward`) and returns ``(G, lower, upper)`` with

    lower <= G u <= upper         (G: (m, n); lower/upper: (m,), ±inf where unbounded)

Implemented by :class:`~.joint_limits.JointLimitConstraint` (eqs. 66d-f),
:class:`~.cartesian.CartesianConstraint` (eqs. 66g-h) and
:class:`~.safety.SafetyConstraint` (eq. 66i). The QP tick
(:class:`~safe_traj.robot.controller.controller.QPController`) calls the same underlying
functions directly with preallocated buffers (its numerics are fixed, a C++ port follows it);
stacking these three gives the same feasible set (tested), for users who assemble their own QP.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from safe_traj.robot.model import RobotData


@runtime_checkable
class QPConstraint(Protocol):
    def compute_qp_inequalities(self, data: RobotData, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(G, lower, upper)``: ``lower <= G u <= upper`` at the state in ``data``, tick ``dt`` (s)."""
        ...
