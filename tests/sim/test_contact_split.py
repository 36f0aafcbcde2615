"""Contacts split by who moved: the robot's approach speed against an independent finite difference.

``metrics.robot_approach_speed`` says how fast some robot link point approaches the body (capsule
end-point Jacobians, sampled axes, distance gradient). Independent formulation: move the robot by
``h qdot`` (forward kinematics, body fixed) and difference the exact true separation; at the
closest pair the separation's rate is minus the approach speed (envelope theorem).
"""

from __future__ import annotations

import math

import numpy as np

from safe_traj.human.model import HumanModel
from safe_traj.robot.model import RobotModel
from safe_traj.sim import metrics as M
from safe_traj.sim.agents import body_volumes
from safe_traj.sim.motion.keyframe import neutral_pose


def _scene(rng: np.random.Generator):
    model = RobotModel.irb140()
    data = model.create_data()
    hm = HumanModel()
    while True:
        q = rng.uniform(-1.2, 1.2, 6)
        model.forward(data, q, np.zeros(6))
        ang = rng.uniform(-math.pi, math.pi)
        p = neutral_pose(0.9 * math.cos(ang), 0.9 * math.sin(ang), ang + math.pi)
        p[4:8] = (0.3, rng.uniform(0.0, 1.5), 0.1, rng.uniform(1.6, 3.0))
        body = body_volumes(hm.points(p))
        g = M.true_separation(data.r_a, data.r_b, model.capsule_radii, body)
        if 0.01 < g < 0.3:
            return model, data, q, body


def test_approach_speed_matches_the_rate_of_the_true_separation() -> None:
    rng = np.random.default_rng(0)
    checked = 0
    for _ in range(12):
        model, data, q, body = _scene(rng)
        qd = rng.uniform(-1.0, 1.0, 6)
        model.forward(data, q, qd)
        appr, gap = M.robot_approach_speed(data.r_a, data.r_b, data.J_a @ qd, data.J_b @ qd, model.capsule_radii, body,
                                           samples=201)
        h = 1e-5
        g = []
        for s in (-h, h):
            model.forward(data, q + s * qd, np.zeros(6))
            g.append(M.true_separation(data.r_a, data.r_b, model.capsule_radii, body))
        rate = (g[1] - g[0]) / (2 * h)
        speed = float(np.max(np.linalg.norm(data.J_b @ qd, axis=1)))
        assert abs(appr + rate) <= 0.03 * speed + 2e-3, (appr, -rate)
        checked += 1
    assert checked == 12


def test_a_robot_at_rest_is_not_moving_and_a_receding_one_is_not_approaching() -> None:
    rng = np.random.default_rng(1)
    model, data, q, body = _scene(rng)
    z = np.zeros((model.capsule_radii.size, 3))
    appr, _ = M.robot_approach_speed(data.r_a, data.r_b, z, z, model.capsule_radii, body)
    assert appr == 0.0 and not appr > M.APPROACH_SPEED
    qd = rng.uniform(-1.0, 1.0, 6)
    model.forward(data, q, qd)
    a1, _ = M.robot_approach_speed(data.r_a, data.r_b, data.J_a @ qd, data.J_b @ qd, model.capsule_radii, body)
    a2, _ = M.robot_approach_speed(data.r_a, data.r_b, -(data.J_a @ qd), -(data.J_b @ qd), model.capsule_radii, body)
    assert a1 == -a2 and (a1 > 0) != (a2 > 0)  # one direction approaches, the reverse recedes
