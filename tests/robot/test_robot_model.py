"""Kinematics claims: capsule end-point Jacobians, TCP Jacobian and Jdot*qdot are exact
(checked against finite differences and against Pinocchio's own frame Jacobians), on the
IRB 140 and on a second robot loaded from example-robot-data; loader errors name the problem."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from safe_traj.errors import ConfigurationError, ModelError
from safe_traj.robot.model import CapsuleEndpoint, LinkCapsule, RobotModel


def _random_q(model: RobotModel, rng) -> np.ndarray:
    lo = np.maximum(model.limits.position_min, -np.pi)
    hi = np.minimum(model.limits.position_max, np.pi)
    return rng.uniform(lo, hi)


@pytest.mark.parametrize("robot", ["irb140", "ur5"])
def test_point_jacobians_match_finite_differences(robot, request, rng):
    model = request.getfixturevalue(robot)
    d = model.create_data()
    for _ in range(10):
        q = _random_q(model, rng)
        v = rng.normal(size=model.nq)
        model.forward(d, q, v)
        P0, J = d.points.copy(), d.point_jacobians.copy()
        eps = 1e-7
        for i in range(model.nq):
            dq = np.zeros(model.nq)
            dq[i] = eps
            model.forward(d, q + dq, v)
            Pp = d.points.copy()
            model.forward(d, q - dq, v)
            Pm = d.points.copy()
            np.testing.assert_allclose((Pp - Pm) / (2 * eps), J[:, :, i], atol=1e-6)
        # and identical to Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobian of a frame at the point
        m = model.pin_model
        pd = m.createData()
        pin.computeJointJacobians(m, pd, q)
        for k in range(P0.shape[0]):
            joint = int(model._point_parent[k])
            Jj = pin.getJointJacobian(m, pd, joint, pin.LOCAL_WORLD_ALIGNED)
            r = P0[k] - pd.oMi[joint].translation
            Jp = Jj[:3] - pin.skew(r) @ Jj[3:]
            np.testing.assert_allclose(Jp, J[k], atol=1e-12)


@pytest.mark.parametrize("robot", ["irb140", "ur5"])
def test_tcp_jacobian_and_drift_match_finite_differences(robot, request, rng):
    model = request.getfixturevalue(robot)
    d = model.create_data()
    for _ in range(10):
        q = _random_q(model, rng)
        v = rng.normal(size=model.nq)
        model.forward(d, q, v)
        J, drift, x0, R0 = d.tcp_jacobian.copy(), d.tcp_drift.copy(), d.tcp_position.copy(), d.tcp_rotation.copy()
        h = 1e-6
        # J: d x / dq along v (linear), and angular via log of rotation increments
        model.forward(d, q + h * v, v)
        xp, Rp = d.tcp_position.copy(), d.tcp_rotation.copy()
        model.forward(d, q - h * v, v)
        xm, Rm = d.tcp_position.copy(), d.tcp_rotation.copy()
        np.testing.assert_allclose((xp - xm) / (2 * h), J[:3] @ v, atol=1e-6)
        omega = pin.log3(Rp @ Rm.T) / (2 * h)
        np.testing.assert_allclose(omega, J[3:] @ v, atol=1e-6)
        # Jdot*qdot: second derivative of x(q + t v) at t = 0 (classical acceleration, linear part)
        h2 = 1e-4
        model.forward(d, q + h2 * v, v)
        xp = d.tcp_position.copy()
        model.forward(d, q - h2 * v, v)
        xm = d.tcp_position.copy()
        np.testing.assert_allclose((xp - 2 * x0 + xm) / h2**2, drift[:3], atol=1e-4)
        # angular part: d/dt (J(q+tv) v) for the angular rows
        model.forward(d, q + h2 * v, v)
        Jp = d.tcp_jacobian[3:].copy()
        model.forward(d, q - h2 * v, v)
        Jm = d.tcp_jacobian[3:].copy()
        np.testing.assert_allclose((Jp - Jm) @ v / (2 * h2), drift[3:], atol=1e-5)


def test_irb140_published_kinematics(irb140):
    """Zero configuration: TCP at x = 0.070 + 0.239 + 0.141 + 0.065 + 0.14, z = 0.352 + 0.360."""
    M = irb140.tcp_pose(np.zeros(6))
    np.testing.assert_allclose(M.translation, [0.070 + 0.380 + 0.065 + 0.14, 0.0, 0.712], atol=1e-12)
    np.testing.assert_allclose(irb140.limits.velocity_max, [3.4907, 3.4907, 4.5379, 6.2832, 6.2832, 7.854])
    # braking from full speed at the acceleration limit takes T_s = 0.377 s
    np.testing.assert_allclose(irb140.limits.velocity_max / irb140.limits.accel_max, 0.377)


def test_ur5_loads_from_example_robot_data(ur5):
    assert ur5.nq == 6
    assert len(ur5.capsules) == 5


def test_missing_urdf_and_bad_frames_are_reported(tmp_path, irb140):
    with pytest.raises(ModelError, match="not found"):
        RobotModel.from_urdf(tmp_path / "nope.urdf", irb140.capsules, "tcp", braking_time=0.3)
    bad = tmp_path / "bad.urdf"
    bad.write_text("<robot name='x'><link name='a'/><joint name='j' type='revolute'><parent link='a'/></joint></robot>")
    with pytest.raises(ModelError, match="does not load"):
        RobotModel.from_urdf(bad, irb140.capsules, "tcp", braking_time=0.3)
    caps = [LinkCapsule("x", CapsuleEndpoint("link_2"), CapsuleEndpoint("no_such_frame"), 0.1)]
    with pytest.raises(ModelError, match="no_such_frame"):
        RobotModel.from_urdf(irb140.urdf_path, caps, "tcp", braking_time=0.3)
    with pytest.raises(ModelError, match="'flange'"):
        RobotModel.from_urdf(irb140.urdf_path, irb140.capsules, "flange", braking_time=0.3)
    with pytest.raises(ConfigurationError, match="radius"):
        LinkCapsule("x", CapsuleEndpoint("link_2"), CapsuleEndpoint("link_3"), -0.1)


def test_links_toml_errors_name_the_key(tmp_path, irb140):
    src = (irb140.urdf_path.parent / "links.toml").read_text()
    p = tmp_path / "links.toml"
    p.write_text(src.replace("radius = 0.11", "radius = 0.11\ncolour = 'red'"))
    with pytest.raises(ConfigurationError, match="colour"):
        RobotModel.from_files(p, urdf=irb140.urdf_path)
    p.write_text("[robot\n")
    with pytest.raises(ConfigurationError, match="invalid TOML"):
        RobotModel.from_files(p, urdf=irb140.urdf_path)


def test_check_state_names_the_offending_value(irb140):
    q = np.zeros(6)
    assert irb140.check_state(q, np.zeros(6)) is None
    assert "shape" in irb140.check_state(np.zeros(5), np.zeros(6))
    assert "not finite" in irb140.check_state(np.array([0, np.nan, 0, 0, 0, 0.0]), np.zeros(6))
    msg = irb140.check_state(np.array([0, 2.5, 0, 0, 0, 0.0]), np.zeros(6))
    assert "joint_2" in msg and "2.5" in msg


def test_non_rigid_capsule_is_rejected(irb140):
    """Eq. (5) drops the s² term because links are rigid: a capsule spanning a joint that changes
    its length must be refused at construction, naming the capsule."""
    caps = list(irb140.capsules) + [LinkCapsule("elbow_to_wrist_side", CapsuleEndpoint("link_3"),
                                                CapsuleEndpoint("link_5", (0.0, 0.0, 0.1)), 0.05)]
    with pytest.raises(ConfigurationError, match="elbow_to_wrist_side"):
        RobotModel.from_urdf(irb140.urdf_path, caps, "tcp", braking_time=0.377)
