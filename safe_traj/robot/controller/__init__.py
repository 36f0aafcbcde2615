"""The QP trajectory generator (Ragaglia et al. eq. 66), its brake (eq. 67) and reference."""

from safe_traj.robot.controller.brake import brake_command
from safe_traj.robot.controller.controller import (
    ControllerParameters,
    SafeTrajectoryController,
    StepResult,
    TickDiagnostics,
)
from safe_traj.robot.controller.reference import TaskReference

__all__ = ["brake_command", "ControllerParameters", "SafeTrajectoryController", "StepResult", "TickDiagnostics", "TaskReference"]
