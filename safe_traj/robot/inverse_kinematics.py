"""Numerical inverse kinematics of the TCP (damped least squares on SE(3), Pinocchio).

Used off-line (initial configurations, path checks), never inside the 4 ms tick.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from safe_traj.errors import SafeTrajError
from safe_traj.robot.model import RobotModel


class IKError(SafeTrajError):
    """The pose is not reachable within the joint limits from the given seed."""


def solve_ik(model: RobotModel, target: pin.SE3, q0: np.ndarray, *, tol: float = 1e-9, max_iter: int = 500,
             damping: float = 1e-6, orientation_weight: float = 1.0) -> np.ndarray:
    """Configuration q (rad) with TCP pose ``target``, starting from ``q0``, within joint limits.

    Raises :class:`IKError` if the residual does not fall below ``tol`` (m / rad).
    """
    pm = model.pin_model
    d = pm.createData()
    q = np.clip(np.asarray(q0, float).copy(), model.limits.position_min, model.limits.position_max)
    W = np.diag([1.0, 1.0, 1.0, orientation_weight, orientation_weight, orientation_weight])
    err = np.inf
    for _ in range(max_iter):
        pin.framesForwardKinematics(pm, d, q)
        M = d.oMf[model.tcp_frame_id]
        e = pin.log6(M.actInv(target)).vector  # local-frame error
        err = float(np.linalg.norm(e))
        if err < tol:
            return q
        J = pin.computeFrameJacobian(pm, d, q, model.tcp_frame_id, pin.LOCAL)
        J = pin.Jlog6(M.actInv(target)) @ J
        JW = W @ J
        dq = np.linalg.solve(JW.T @ JW + damping * np.eye(model.nq), JW.T @ (W @ e))
        q = np.clip(q + dq, model.limits.position_min, model.limits.position_max)
    raise IKError(f"IK did not converge: residual {err:.3g} after {max_iter} iterations (target {target.translation})")
