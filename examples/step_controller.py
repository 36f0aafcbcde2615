"""Step the safe controller past a moving obstacle, tick by tick, with the public API only.

The IRB 140 follows a pick-and-place path while a box (an obstacle moving at 0.5 m/s toward the
arm, stopping 0.78 m from the base) enters its workspace. Every 4 ms the box's occupancy over the
braking time is handed to the controller, which returns the next joint references (ideal tracking:
the next state is the command's). The controller slows or brakes; the links never touch the box.

    python examples/step_controller.py [--ticks N]
"""

from __future__ import annotations

import argparse

import numpy as np
import pinocchio as pin

from safe_traj import RobotModel, SafeTrajectoryController, SweptVolume, solve_ik
from safe_traj.sim.path import ProgressClock, irb140_demo_path


def box_occupancy(centre: np.ndarray, velocity: np.ndarray, horizon: float) -> SweptVolume:
    """A 0.24 x 0.4 x 0.7 m box swept along its velocity for ``horizon`` s, plus 5 cm."""
    half = np.array([0.12, 0.2, 0.35])
    corners = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)]) * half
    return SweptVolume(np.vstack([centre + corners, centre + velocity * horizon + corners]), 0.05, part="box")


def main(ticks: int = 500) -> dict[str, float]:
    robot = RobotModel.irb140()
    controller = SafeTrajectoryController(robot)  # default parameters: dt = 4 ms, T_s = 0.377 s
    dt, Ts = controller.params.dt, controller.params.safety.braking_time
    path = irb140_demo_path()
    clock = ProgressClock(path)  # the reference advances only as fast as the robot follows it
    q = solve_ik(robot, pin.SE3(path.rotation, path.waypoints[0]), np.array([-0.6, 0.3, 0.0, 0.0, 1.2, 0.0]))
    qdot = np.zeros(robot.nq)
    data = robot.create_data()
    robot.forward(data, q, qdot)
    brakes, closest = 0, np.inf
    for k in range(ticks):
        t = k * dt
        x = max(1.3 - 0.5 * max(t - 0.8, 0.0), 0.78)  # at 0.5 m/s from t = 0.8 s, then waits
        speed = 0.5 if 0.78 < x < 1.3 else 0.0
        obstacle = box_occupancy(np.array([x, 0.0, 0.45]), np.array([-speed, 0.0, 0.0]), Ts)
        result = controller.step(q, qdot, [obstacle], clock.reference(dt, data.tcp_position))
        q, qdot = result.q_next, result.qdot_next
        robot.forward(data, q, qdot)
        brakes += result.diagnostics.brake
        closest = min(closest, result.diagnostics.min_distance)
    print(f"{ticks} ticks ({ticks * dt:.1f} s): path time {clock.t:.2f} of {path.duration:.2f} s, "
          f"{brakes} brake ticks, closest link-obstacle distance {closest:.3f} m")
    return {"ticks": ticks, "brake_ticks": brakes, "min_distance_m": closest, "path_time_s": clock.t}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=500)
    main(ap.parse_args().ticks)
