"""Shared fixtures: the robot models are immutable, so build them once per session."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED_DATA = REPO.parent / "shared" / "data"


def example_robot_data_dir() -> Path | None:
    """The ``robots/`` folder of the installed example-robot-data (6.0 ships no Python module)."""
    try:
        import cmeel  # noqa: F401
    except ImportError:
        pass
    import sys

    for base in sys.path:
        p = Path(base) / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if p.is_dir():
            return p
    return None


@pytest.fixture(scope="session")
def irb140():
    from safe_traj.robot.model import RobotModel

    return RobotModel.irb140()


@pytest.fixture(scope="session")
def ur5():
    from safe_traj.robot.model import CapsuleEndpoint as E, LinkCapsule, RobotModel

    root = example_robot_data_dir()
    if root is None:
        pytest.skip("example-robot-data is not installed")
    urdf = root / "ur_description" / "urdf" / "ur5_robot.urdf"
    caps = [
        LinkCapsule("shoulder", E("shoulder_link"), E("upper_arm_link"), 0.08),
        LinkCapsule("upper_arm", E("upper_arm_link"), E("forearm_link", (0.0, 0.0, 0.0)), 0.07),
        LinkCapsule("forearm", E("forearm_link"), E("wrist_1_link"), 0.06),
        LinkCapsule("wrist", E("wrist_1_link"), E("wrist_3_link"), 0.05),
        LinkCapsule("tool", E("wrist_3_link"), E("tool0", (0.0, 0.0, 0.1)), 0.05),
    ]
    return RobotModel.from_urdf(urdf, caps, "tool0", package_dirs=[root], braking_time=0.3)


@pytest.fixture
def rng():
    return np.random.default_rng(12345)
