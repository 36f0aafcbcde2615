"""Controllers: one interface (:mod:`.base`), the QP of Ragaglia et al. eq. (66) (:mod:`.controller`),
the speed-scaling baseline (:mod:`.scaling`), stopping manoeuvres (:mod:`.stop`), their
verification against the occupancy over time (:mod:`.verification`) and the verified-stop wrapper
(:mod:`.verified`), whose QP instance :class:`SafeTrajectoryController` is the library default.
"""

from safe_traj.robot.controller.base import Controller, Status, StepResult, TickDiagnostics
from safe_traj.robot.controller.brake import brake_command
from safe_traj.robot.controller.controller import ControllerParameters, QPController
from safe_traj.robot.controller.reference import TaskReference
from safe_traj.robot.controller.stop import (
    MANOEUVRES,
    StopPlan,
    check_braking_time,
    eq67_stop,
    required_braking_time,
    synchronised_stop,
)
from safe_traj.robot.controller.verification import StopVerifier, Verification, VerificationParameters
from safe_traj.robot.controller.verified import SafeTrajectoryController, VerifiedStop, VerifiedStopParameters

__all__ = [
    "Controller", "Status", "StepResult", "TickDiagnostics", "brake_command", "ControllerParameters", "QPController",
    "TaskReference", "MANOEUVRES", "StopPlan", "check_braking_time", "eq67_stop", "required_braking_time",
    "synchronised_stop", "StopVerifier", "Verification", "VerificationParameters", "SafeTrajectoryController",
    "VerifiedStop", "VerifiedStopParameters",
]
