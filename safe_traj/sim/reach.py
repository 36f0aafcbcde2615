"""Fit the pick-and-place task to the robot's reach (before a run, never inside the tick).

:func:`fit_task_to_robot` checks that the robot can follow the scenario's TCP path with the tool
pointing down: inverse kinematics at the first waypoint (multi-start over the base joint around
the preset's seed), then along the path sampled every ``step_m`` metres, each solve seeded by
the previous one and required to stay on the same IK branch (no joint jumps by more than
``max_joint_step`` rad between samples). When the *default* cell is out of reach, the cell's
rack, box and pieces are moved toward the robot (horizontal positions scaled about the base,
heights shifted) until the path is reachable; a cell the user wrote is never changed: the error
names the robot and the first unreachable point.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pinocchio as pin

from safe_traj.errors import ConfigurationError
from safe_traj.robot.inverse_kinematics import IKError, solve_ik
from safe_traj.robot.model import RobotModel
from safe_traj.robot.presets import LoadedRobot
from safe_traj.sim.scenario import BoxGeometry, CellConfig, Scenario, default_scenario

#: horizontal scale factors and height shifts (m) tried for the default cell, in this order
CELL_SCALES = (1.0, 0.9, 0.8, 0.7, 0.6)
CELL_SHIFTS = (0.0, 0.1, 0.2, -0.1)


class Unreachable(ConfigurationError):
    """The path leaves the robot's reach: ``where`` names the waypoint/sample."""

    def __init__(self, msg: str, where: str) -> None:
        super().__init__(msg)
        self.where = where


def path_configurations(model: RobotModel, scenario: Scenario, seed: np.ndarray, step_m: float = 0.02,
                        max_joint_step: float = 0.5) -> np.ndarray:
    """IK solution at the first waypoint (the run's initial q), after checking the whole path."""
    path = scenario.task_path()
    R = path.rotation
    w = path.waypoints
    q0 = _first_solution(model, R, w[0], seed)
    q = q0
    for i in range(len(w) - 1):
        L = float(np.linalg.norm(w[i + 1] - w[i]))
        n = max(1, int(np.ceil(L / step_m)))
        for k in range(1, n + 1):
            x = w[i] + (w[i + 1] - w[i]) * (k / n)
            label = path.labels[i] if i < len(path.labels) else f"segment {i}"
            try:
                qn = solve_ik(model, pin.SE3(R, x), q, tol=1e-7, max_iter=200)
            except IKError as exc:
                raise Unreachable(f"{model.name} cannot reach {np.round(x, 3).tolist()} on '{label}' (waypoint "
                                  f"{i + 1} = {np.round(w[i + 1], 3).tolist()}) with the tool down: {exc}",
                                  f"waypoint {i + 1}") from exc
            if float(np.max(np.abs(qn - q))) > max_joint_step:
                raise Unreachable(f"{model.name}: following '{label}' toward waypoint {i + 1} = "
                                  f"{np.round(w[i + 1], 3).tolist()} needs a jump of the IK branch at "
                                  f"{np.round(x, 3).tolist()} (a joint limit or singularity)", f"waypoint {i + 1}")
            q = qn
    return q0


def _first_solution(model: RobotModel, R: np.ndarray, x: np.ndarray, seed: np.ndarray) -> np.ndarray:
    target = pin.SE3(R, np.asarray(x, float))
    err: IKError | None = None
    base = np.asarray(seed, float)
    for d in (0.0, 0.3, -0.3, 0.6, -0.6, 1.0, -1.0, 1.57, -1.57, 3.14):
        s = base.copy()
        s[0] += d
        try:
            return solve_ik(model, target, s)
        except IKError as exc:
            err = exc
    raise Unreachable(f"{model.name} cannot reach the first waypoint {np.round(x, 3).tolist()} with the tool down "
                      f"(multi-start from the seed {np.round(base, 2).tolist()}): {err}", "waypoint 0")


def moved_cell(cell: CellConfig, scale: float, dz: float) -> CellConfig:
    """The cell with rack, box and pieces at ``scale`` x their horizontal distance, ``dz`` m higher
    (sizes and the table unchanged)."""
    def mv(p: tuple[float, float, float]) -> tuple[float, float, float]:
        return (p[0] * scale, p[1] * scale, p[2] + dz)

    def box(b: BoxGeometry) -> BoxGeometry:
        return replace(b, center=mv(b.center))

    return replace(cell, rack=box(cell.rack), box=box(cell.box), pieces=tuple(mv(p) for p in cell.pieces))


def fit_task_to_robot(scenario: Scenario, robot: LoadedRobot) -> tuple[Scenario, np.ndarray, str]:
    """``(scenario, q0, note)``: the scenario (its default cell moved if needed), the initial
    configuration, and what was changed ("" if nothing). ConfigurationError when unreachable."""
    model = robot.model
    try:
        return scenario, path_configurations(model, scenario, robot.seed), ""
    except Unreachable as first:
        if scenario.cell != default_scenario().cell:
            raise ConfigurationError(f"[cell] is out of reach of the robot {model.name!r}: {first}") from None
        for s in CELL_SCALES:
            for dz in CELL_SHIFTS:
                if s == 1.0 and dz == 0.0:
                    continue
                sc = replace(scenario, cell=moved_cell(scenario.cell, s, dz))
                try:
                    q0 = path_configurations(model, sc, robot.seed)
                except Unreachable:
                    continue
                return sc, q0, (f"the default cell is out of reach of {model.name} ({first.where}); rack, box and "
                                f"pieces moved to {s:g} x their horizontal distance, {dz:+.2f} m in height")
        raise ConfigurationError(f"the default cell is out of reach of the robot {model.name!r} even moved toward "
                                 f"it: {first}") from None
