"""safe_traj: industrial robots next to people, without ever hitting them.

Data flows one way, one sub-package per stage::

    sensors -> human.fusion -> human.occupancy -> robot.constraints -> robot.controller -> command

Implements Ragaglia, Zanchettin, Rocco (Mechatronics 2018) and Pereira, Althoff (IROS 2017).

The public API, importable from here (each name is loaded on first use, so ``import safe_traj``
stays cheap):

- robot: :class:`RobotModel`, :class:`RobotData`, :class:`SafeTrajectoryController`,
  :class:`ControllerParameters`, :class:`SafetyParameters`, :class:`TaskReference`,
  :class:`StepResult`, :func:`solve_ik`;
- the hand-off between the two sides: :class:`SweptVolume`, :class:`TimedOccupancy`;
- human: :class:`HumanModel`, :class:`HumanLimits`, :class:`HumanEstimate`, :class:`HumanTracker`,
  the predictors :class:`RagagliaPredictor` (with :class:`RagagliaParams`), :class:`CartesianPredictor`,
  :class:`JointSpacePredictor`, :class:`Iso13855Predictor`, :class:`CombinedPredictor`, and
  :func:`make_predictors` (by the names of ``safe-traj run --predictor``);
- the closed loop: :class:`Scenario`, :func:`load_scenario`, :func:`parse_scenario`,
  :func:`default_scenario`, :func:`run_simulation`, :class:`RunResult`;
- analysis: :func:`load_campaign`, :func:`make_specs`, :func:`run_campaign`;
- errors: :class:`SafeTrajError` and its subclasses.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from safe_traj.errors import ConfigurationError, InputError, ModelError, SafeTrajError

__version__ = "0.1.0"

#: public name -> defining module
_EXPORTS: dict[str, str] = {
    "RobotModel": "safe_traj.robot.model",
    "RobotData": "safe_traj.robot.model",
    "solve_ik": "safe_traj.robot.inverse_kinematics",
    "SafeTrajectoryController": "safe_traj.robot.controller",
    "ControllerParameters": "safe_traj.robot.controller",
    "StepResult": "safe_traj.robot.controller",
    "SafetyParameters": "safe_traj.robot.constraints.safety",
    "TaskReference": "safe_traj.robot.controller.reference",
    "SweptVolume": "safe_traj.geometry.volume",
    "TimedOccupancy": "safe_traj.geometry.occupancy",
    "HumanModel": "safe_traj.human.model",
    "HumanLimits": "safe_traj.human.limits",
    "HumanEstimate": "safe_traj.human.state",
    "HumanTracker": "safe_traj.human.fusion.tracker",
    "RagagliaPredictor": "safe_traj.human.occupancy.ragaglia",
    "RagagliaParams": "safe_traj.human.occupancy.ragaglia",
    "CartesianPredictor": "safe_traj.human.occupancy.cartesian",
    "JointSpacePredictor": "safe_traj.human.occupancy.joint_space",
    "Iso13855Predictor": "safe_traj.human.occupancy.iso13855",
    "CombinedPredictor": "safe_traj.human.occupancy.combination",
    "make_predictors": "safe_traj.sim.occupancy",
    "Scenario": "safe_traj.sim.scenario",
    "load_scenario": "safe_traj.sim.scenario",
    "parse_scenario": "safe_traj.sim.scenario",
    "default_scenario": "safe_traj.sim.scenario",
    "run_simulation": "safe_traj.sim.loop",
    "RunResult": "safe_traj.sim.loop",
    "load_campaign": "safe_traj.analysis.campaign",
    "make_specs": "safe_traj.analysis.campaign",
    "run_campaign": "safe_traj.analysis.campaign",
}

__all__ = ["SafeTrajError", "ConfigurationError", "InputError", "ModelError", "__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'safe_traj' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)


if TYPE_CHECKING:  # static type checkers see the eager imports
    from safe_traj.analysis.campaign import load_campaign, make_specs, run_campaign
    from safe_traj.geometry.occupancy import TimedOccupancy
    from safe_traj.geometry.volume import SweptVolume
    from safe_traj.human.fusion.tracker import HumanTracker
    from safe_traj.human.limits import HumanLimits
    from safe_traj.human.model import HumanModel
    from safe_traj.human.occupancy.cartesian import CartesianPredictor
    from safe_traj.human.occupancy.combination import CombinedPredictor
    from safe_traj.human.occupancy.iso13855 import Iso13855Predictor
    from safe_traj.human.occupancy.joint_space import JointSpacePredictor
    from safe_traj.human.occupancy.ragaglia import RagagliaParams, RagagliaPredictor
    from safe_traj.human.state import HumanEstimate
    from safe_traj.robot.constraints.safety import SafetyParameters
    from safe_traj.robot.controller import ControllerParameters, SafeTrajectoryController, StepResult
    from safe_traj.robot.controller.reference import TaskReference
    from safe_traj.robot.inverse_kinematics import solve_ik
    from safe_traj.robot.model import RobotData, RobotModel
    from safe_traj.sim.loop import RunResult, run_simulation
    from safe_traj.sim.occupancy import make_predictors
    from safe_traj.sim.scenario import Scenario, default_scenario, load_scenario, parse_scenario
