"""Another robot: the UR5 of example-robot-data, with link capsules, under the same controller.

Any URDF loads with :meth:`RobotModel.from_urdf` given the link capsules (segments between two
frames, with a radius that encloses the link, tool and payload). The UR5's URDF ships with the
``example-robot-data`` wheel under ``cmeel.prefix/share/example-robot-data/robots/``.

    python examples/ur5_capsules.py [--ticks N]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from safe_traj import RobotModel, SafeTrajectoryController, SweptVolume, TaskReference
from safe_traj.robot.model import CapsuleEndpoint as E, LinkCapsule


def example_robot_data_dir() -> Path:
    """``.../cmeel.prefix/share/example-robot-data/robots`` of the installed wheel."""
    for base in sys.path:
        p = Path(base) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if p.is_dir():
            return p
    raise SystemExit("example-robot-data is not installed (pip install example-robot-data)")


def ur5() -> RobotModel:
    root = example_robot_data_dir()
    capsules = [  # name, from frame, to frame (with an offset in that frame, m), radius (m)
        LinkCapsule("shoulder", E("shoulder_link"), E("upper_arm_link"), 0.08),
        LinkCapsule("upper_arm", E("upper_arm_link"), E("forearm_link"), 0.07),
        LinkCapsule("forearm", E("forearm_link"), E("wrist_1_link"), 0.06),
        LinkCapsule("wrist", E("wrist_1_link"), E("wrist_3_link"), 0.05),
        LinkCapsule("tool", E("wrist_3_link"), E("tool0", (0.0, 0.0, 0.1)), 0.05),
    ]
    return RobotModel.from_urdf(root / "ur_description" / "urdf" / "ur5_robot.urdf", capsules, "tool0",
                                package_dirs=[root], braking_time=0.3)


def main(ticks: int = 250) -> dict[str, float]:
    robot = ur5()
    data = robot.create_data()
    q = np.array([0.0, -1.2, 1.5, -1.9, -1.57, 0.0])
    qdot = np.zeros(robot.nq)
    robot.forward(data, q, qdot)
    print(f"{robot.name}: {robot.nq} joints, capsules {list(robot.capsule_names)}")
    for name, a, b, r in zip(robot.capsule_names, data.r_a, data.r_b, robot.capsule_radii):
        print(f"  {name:10s} {np.round(a, 3)} -> {np.round(b, 3)}  r = {r:.2f} m")
    controller = SafeTrajectoryController(robot)
    dt = controller.params.dt
    start = data.tcp_position.copy()
    R = data.tcp_rotation.copy()
    ball = SweptVolume(np.array([[start[0], start[1] + 0.45, start[2]]]), 0.1, part="ball")  # a static obstacle
    closest = np.inf
    for k in range(ticks):  # move the TCP 0.3 m sideways toward the ball at 0.25 m/s
        s = min(0.25 * k * dt, 0.3)
        target = start + np.array([0.0, s, 0.0])
        vel = np.array([0.0, 0.25 if s < 0.3 else 0.0, 0.0])
        ref = TaskReference(target, vel, R, np.zeros(3))
        res = controller.step(q, qdot, [ball], ref)
        q, qdot = res.q_next, res.qdot_next
        robot.forward(data, q, qdot)
        closest = min(closest, res.diagnostics.min_distance)
    moved = float(np.linalg.norm(data.tcp_position - start))
    print(f"{ticks} ticks: TCP moved {moved:.3f} m, closest capsule-ball distance {closest:.3f} m")
    return {"ticks": ticks, "tcp_moved_m": moved, "min_distance_m": closest}


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=250)
    main(ap.parse_args().ticks)
