"""The controllers of the closed loop, chosen by name from a registry, behind one adapter.

Today's controllers have different ``step`` signatures (the QP takes a task reference from a
progress clock, speed scaling keeps its own path clock, the shield also needs how long the
volumes stay valid). :class:`LoopController` is the one adapter the loop talks to:
``step(q, v, occupancy, valid_for, tcp, dt) -> ControlOutput`` and ``path_time``. The
occupancy is a :class:`~safe_traj.geometry.occupancy.TimedOccupancy`; today's controllers get
its ``volumes`` (the union over the horizon). When every controller implements one
``Controller.step(q, qdot, occupancy, reference)``, only the factories below change.

:data:`CONTROLLERS` maps ``[controller].name`` to a factory ``(model, path, scenario) ->
LoopController``; it has one factory for every name in :data:`safe_traj.sim.scenario.CONTROLLERS` (tested).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from safe_traj.errors import ConfigurationError, ModelError
from safe_traj.geometry.occupancy import TimedOccupancy
from safe_traj.robot.constraints.safety import SafetyParameters
from safe_traj.robot.controller import ControllerParameters, QPController, SafeTrajectoryController, StepResult
from safe_traj.robot.controller.scaling import ScalingController, ScalingParameters
from safe_traj.robot.controller.shield import ShieldedController, ShieldParameters
from safe_traj.robot.model import RobotModel
from safe_traj.sim.path import PickAndPlacePath, ProgressClock
from safe_traj.sim.scenario import Scenario


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """One control tick: the controller's result, its speed scale / clock rate, whether a safety
    layer replaced the command."""

    result: StepResult
    scale: float
    override: bool


StepFn = Callable[[np.ndarray, np.ndarray, TimedOccupancy, float, np.ndarray, float], ControlOutput]


class LoopController:
    """Uniform adapter: ``step(q, v, occupancy, valid_for, tcp, dt)`` and the path clock."""

    def __init__(self, name: str, step: StepFn, path_time: Callable[[], float]) -> None:
        self.name = name
        self._step = step
        self._path_time = path_time

    @property
    def path_time(self) -> float:
        """Progress along the nominal timing law, s."""
        return self._path_time()

    def step(self, q: np.ndarray, v: np.ndarray, occupancy: TimedOccupancy, valid_for: float, tcp: np.ndarray,
             dt: float) -> ControlOutput:
        """One tick; ``valid_for`` (s) is how long the occupancy stays valid from now."""
        return self._step(q, v, occupancy, valid_for, tcp, dt)


def _safety(scenario: Scenario) -> SafetyParameters:
    c = scenario.controller
    return SafetyParameters(braking_time=c.braking_time, safety_margin=c.safety_margin)


def _clock(path: PickAndPlacePath, scenario: Scenario) -> ProgressClock:
    """The path clock of the QP controllers: it waits at every grasp / place pose until the TCP is
    within ``[task].reach_tolerance`` of it (the piece is picked / placed before the path goes on)."""
    c = scenario.controller
    gates = tuple(i for pair in scenario.pick_place_indices() for i in pair if i < len(path.segments) - 1)
    return ProgressClock(path, lag_free=c.lag_free_m, lag_stop=c.lag_stop_m, hold_at=gates,
                         hold_tolerance=scenario.task.reach_tolerance)


def _qp(model: RobotModel, path: PickAndPlacePath, scenario: Scenario) -> LoopController:
    qp = SafeTrajectoryController(model, ControllerParameters(dt=scenario.run.dt, safety=_safety(scenario)))
    clock = _clock(path, scenario)

    def step(q, v, occupancy, valid_for, tcp, dt):
        ref = clock.reference(dt, tcp)
        res = qp.step(q, v, occupancy, ref)  # the time slices: the verified stop is checked per slice
        return ControlOutput(res, clock.rate, False)

    return LoopController("qp", step, lambda: clock.t)


def _unverified_qp(model: RobotModel, path: PickAndPlacePath, scenario: Scenario) -> LoopController:
    """The bare QP of eq. (66) (no stop verification): for comparison only.

    The compiled tick (:class:`~safe_traj.robot.controller.compiled.CompiledController`, the same
    tick as the one behind ``qp``'s verified stop; tested equal to :class:`QPController` within
    1e-9), or the numpy :class:`QPController` when the extension cannot load the robot."""
    params = ControllerParameters(dt=scenario.run.dt, safety=_safety(scenario))
    qp: QPController | object
    try:
        from safe_traj.robot.controller.compiled import CompiledController

        qp = CompiledController(model, params)
    except (ConfigurationError, ModelError):  # not built, or a model edited in memory: the numpy tick
        qp = QPController(model, params)
    clock = _clock(path, scenario)
    timed = not isinstance(qp, QPController)  # the compiled tick takes the occupancy (its union, packed once)

    def step(q, v, occupancy, valid_for, tcp, dt):
        ref = clock.reference(dt, tcp)
        return ControlOutput(qp.step(q, v, occupancy if timed else occupancy.volumes, ref), clock.rate, False)

    return LoopController("qp-unverified", step, lambda: clock.t)


def _shielded_qp(model: RobotModel, path: PickAndPlacePath, scenario: Scenario) -> LoopController:
    c = scenario.controller
    dt0 = scenario.run.dt
    qp = SafeTrajectoryController(model, ControllerParameters(dt=dt0, safety=_safety(scenario)))
    clock = _clock(path, scenario)
    shield = ShieldedController(qp, ShieldParameters(dt=dt0, chunk_ticks=c.shield_chunk_ticks))

    def step(q, v, occupancy, valid_for, tcp, dt):
        ref = clock.reference(dt, tcp)
        res = shield.step(q, v, occupancy.volumes, ref, valid_for=valid_for)
        return ControlOutput(res, clock.rate, shield.last_override)

    return LoopController("qp+shield", step, lambda: clock.t)


def _scaling(model: RobotModel, path: PickAndPlacePath, scenario: Scenario) -> LoopController:
    ctrl = ScalingController(model, path, ScalingParameters(dt=scenario.run.dt, safety=_safety(scenario)))

    def step(q, v, occupancy, valid_for, tcp, dt):
        res = ctrl.step(q, v, occupancy.volumes)
        return ControlOutput(res, ctrl.scale, False)

    return LoopController("scaling", step, lambda: ctrl.path_time)


#: ``[controller].name`` -> factory ``(model, path, scenario) -> LoopController``.
CONTROLLERS: dict[str, Callable[[RobotModel, PickAndPlacePath, Scenario], LoopController]] = {
    "qp": _qp,
    "qp-unverified": _unverified_qp,
    "scaling": _scaling,
    "qp+shield": _shielded_qp,
}


def make_controller(name: str, model: RobotModel, path: PickAndPlacePath, scenario: Scenario) -> LoopController:
    """The loop controller registered under ``name`` (ConfigurationError naming the valid ones)."""
    try:
        factory = CONTROLLERS[name]
    except KeyError:
        raise ConfigurationError(f"unknown controller {name!r}; valid: {', '.join(CONTROLLERS)}") from None
    return factory(model, path, scenario)
