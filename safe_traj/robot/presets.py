"""Robot presets and the one place robot description files are looked up.

:func:`load_robot` builds the :class:`~safe_traj.robot.model.RobotModel` a scenario's ``[robot]``
table names:

- ``name = "irb140"`` (default): the case-study ABB IRB 140 (``RobotModel.irb140()``);
- ``name = "ur5"`` / ``"panda"``: the URDFs of ``example-robot-data`` (the 6.x wheel installs
  them under ``<site-packages>/cmeel.prefix/share/example-robot-data/robots/``, without a Python
  module), with capsules fitted to their collision meshes (:mod:`safe_traj.robot.capsules`), a
  TCP frame and the gripper/payload capsule the pick-and-place task needs;
- ``urdf = FILE`` (+ ``tcp_frame``): any URDF, capsules fitted to its meshes;
- ``links = FILE`` (+ optional ``urdf``): a links TOML as written by ``safe-traj capsules``.

Acceleration limits: ``u_max,i = qdot_max,i / T_s`` (Ragaglia et al. eq. 70, braking from full
speed takes exactly the braking time T_s) unless the preset gives published limits; those must
satisfy ``qdot_max,i / u_max,i <= T_s`` (checked), i.e. every joint can stop within T_s — the
assumption under which the safety rows' braking time is conservative.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import numpy as np
import pinocchio as pin

from safe_traj.errors import ConfigurationError, ModelError
from safe_traj.robot.model import CapsuleEndpoint, LinkCapsule, RobotModel

#: names accepted by ``[robot].name`` / ``--robot``
ROBOT_NAMES: tuple[str, ...] = ("irb140", "ur5", "panda")


def example_robot_data_dir() -> Path | None:
    """The ``robots/`` folder of the installed example-robot-data, or None."""
    for base in sys.path:
        p = Path(base or ".") / "cmeel.prefix" / "share" / "example-robot-data" / "robots"
        if p.is_dir():
            return p.resolve()
    return None


def robot_file(source: str, *parts: str) -> Path:
    """THE lookup of a robot description file: ``source`` is ``"safe_traj"`` (the package's own
    robot descriptions) or ``"example-robot-data"``. ModelError naming what is missing."""
    if source == "safe_traj":
        from safe_traj.robot import model as _model

        return Path(_model.ROBOTS_DIR, *parts)
    if source == "example-robot-data":
        root = example_robot_data_dir()
        if root is None:
            raise ModelError("example-robot-data is not installed (pip install example-robot-data): "
                             f"needed for {'/'.join(parts)}")
        return root.joinpath(*parts)
    raise ModelError(f"unknown robot file source {source!r}")


@dataclass(frozen=True)
class RobotPreset:
    """A robot from example-robot-data: URDF, locked joints, TCP, extra capsules, IK seed.

    ``add_tcp``: (frame name, parent frame, offset m along the parent's axes) of a TCP frame
    added to the model; ``extra_capsules``: the gripper / payload the meshes do not contain;
    ``seed``: an elbow-up, tool-down configuration (rad) near the cell; ``accel_max``: published
    acceleration limits (rad/s²) or None for eq. (70).
    """

    name: str
    urdf: tuple[str, ...]
    tcp_frame: str
    seed: tuple[float, ...]
    lock: dict[str, float] = field(default_factory=dict)
    add_tcp: tuple[str, str, tuple[float, float, float]] | None = None
    extra_capsules: tuple[LinkCapsule, ...] = ()
    accel_max: tuple[float, ...] | None = None
    margin: float = 0.01
    note: str = ""


PRESETS: dict[str, RobotPreset] = {
    "ur5": RobotPreset(
        name="ur5", urdf=("ur_description", "urdf", "ur5_robot.urdf"), tcp_frame="tcp",
        seed=(-0.7, -1.9, 1.9, -1.57, -1.57, 0.0),
        add_tcp=("tcp", "tool0", (0.0, 0.0, 0.14)),
        # parallel gripper + grasped piece, as the IRB 140's (safe_traj/robots/abb_irb140/links.toml)
        extra_capsules=(LinkCapsule("gripper", CapsuleEndpoint("tool0"), CapsuleEndpoint("tcp", (0.0, 0.0, 0.03)), 0.07),),
        note="UR5 (example-robot-data ur5_robot.urdf); UR publishes no per-joint acceleration: eq. (70)",
    ),
    "panda": RobotPreset(
        name="panda", urdf=("panda_description", "urdf", "panda.urdf"), tcp_frame="panda_hand_tcp",
        seed=(-0.7, 0.2, 0.0, -2.0, 0.0, 2.2, 0.0),
        lock={"panda_finger_joint1": 0.04, "panda_finger_joint2": 0.04},  # fingers open: the widest hand
        extra_capsules=(LinkCapsule("payload", CapsuleEndpoint("panda_hand_tcp", (0.0, 0.0, -0.03)),
                                    CapsuleEndpoint("panda_hand_tcp", (0.0, 0.0, 0.03)), 0.05),),
        # Franka Emika datasheet, joint acceleration limits (rad/s²): qdot_max/u_max <= 0.29 s
        accel_max=(15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
        note="Franka Panda (example-robot-data panda.urdf), fingers locked open at 0.04 m",
    ),
}


@dataclass(frozen=True)
class LoadedRobot:
    """A robot for the closed loop: its model, an IK seed (rad), a one-line description."""

    model: RobotModel
    seed: np.ndarray
    description: str


def check_braking_consistency(model: RobotModel, braking_time: float) -> None:
    """Every joint must stop from full speed within T_s: ``qdot_max,i / u_max,i <= T_s``."""
    tb = model.limits.velocity_max / model.limits.accel_max
    i = int(np.argmax(tb))
    if tb[i] > braking_time * (1 + 1e-9):
        raise ConfigurationError(
            f"{model.name}: joint {model.limits.names[i]!r} needs {tb[i]:.3f} s to stop from full speed "
            f"({model.limits.velocity_max[i]:.3g} rad/s at {model.limits.accel_max[i]:.3g} rad/s^2), longer than "
            f"[controller].braking_time = {braking_time} s: raise the braking time or the acceleration limit")


def load_robot(name: str | None = "irb140", *, urdf: str | Path | None = None, links: str | Path | None = None,
               tcp_frame: str | None = None, braking_time: float = 0.377, seed: Sequence[float] | None = None,
               margin: float = 0.01) -> LoadedRobot:
    """The robot of a ``[robot]`` table (module docstring), checked against the braking time."""
    if links is not None:
        model = RobotModel.from_files(links, urdf=urdf, package_dirs=_package_dirs(urdf or links))
        desc = f"{model.name} from {links}"
        q0 = _default_seed(model)
    elif urdf is not None:
        if tcp_frame is None:
            raise ConfigurationError(f"[robot].tcp_frame: required with [robot].urdf = {str(urdf)!r}")
        model = _from_urdf(str(Path(urdf).resolve()), tcp_frame, braking_time, margin)
        desc = f"{model.name} from {urdf} (capsules fitted to its meshes)"
        q0 = _default_seed(model)
    elif name in (None, "irb140"):
        model = RobotModel.irb140()
        desc = "ABB IRB 140 (safe_traj/robots/abb_irb140)"
        q0 = np.array([-0.6, 0.3, 0.0, 0.0, 1.2, 0.0])
    elif name in PRESETS:
        model = _preset_model(name, braking_time)
        p = PRESETS[name]
        desc = p.note
        q0 = np.array(p.seed, dtype=float)
    else:
        raise ConfigurationError(f"[robot].name must be one of {', '.join(ROBOT_NAMES)}; got {name!r}")
    check_braking_consistency(model, braking_time)
    if seed is not None:
        q0 = np.asarray(seed, dtype=float)
        if q0.shape != (model.nq,):
            raise ConfigurationError(f"[robot].seed: {model.name} has {model.nq} joints, got {q0.shape[0]} values")
    return LoadedRobot(model, q0, desc)


def _default_seed(model: RobotModel) -> np.ndarray:
    lo = np.maximum(model.limits.position_min, -math.pi)
    hi = np.minimum(model.limits.position_max, math.pi)
    return np.clip(np.zeros(model.nq), lo, hi)


def _package_dirs(path: str | Path) -> list[str]:
    return [str(p) for p in Path(path).resolve().parents]


@lru_cache(maxsize=8)
def _from_urdf(urdf: str, tcp_frame: str, braking_time: float, margin: float) -> RobotModel:
    from safe_traj.robot.capsules import fit_link_capsules, load_geometry

    pm, gm, _ = load_geometry(urdf)
    caps = fit_link_capsules(pm, gm, margin=margin)
    return RobotModel(pm, caps, tcp_frame, braking_time=braking_time, name=pm.name, urdf_path=Path(urdf),
                      package_dirs=_package_dirs(urdf))


def preset_pin_model(name: str) -> tuple[pin.Model, Path, list[str]]:
    """The preset's kinematic model (locked joints removed, TCP frame added), URDF, package dirs."""
    p = PRESETS[name]
    urdf = robot_file("example-robot-data", *p.urdf)
    share = _package_dirs(urdf)  # package://example-robot-data/... resolves under .../share
    pm = pin.buildModelFromUrdf(str(urdf))
    if p.lock:
        q = pin.neutral(pm)
        ids = []
        for jn, val in p.lock.items():
            jid = pm.getJointId(jn)
            q[pm.joints[jid].idx_q] = val
            ids.append(jid)
        pm = pin.buildReducedModel(pm, ids, q)
    if p.add_tcp is not None:
        fname, parent, off = p.add_tcp
        pf = pm.frames[pm.getFrameId(parent)]
        placement = pf.placement * pin.SE3(np.eye(3), np.asarray(off, float))
        pm.addFrame(pin.Frame(fname, pf.parentJoint, pm.getFrameId(parent), placement, pin.FrameType.OP_FRAME))
    return pm, urdf, share


@lru_cache(maxsize=8)
def _preset_model(name: str, braking_time: float) -> RobotModel:
    from safe_traj.robot.capsules import fit_link_capsules, load_geometry

    p = PRESETS[name]
    pm, urdf, dirs = preset_pin_model(name)
    _, gm, _ = load_geometry(urdf, dirs, pin_model=pm)
    caps = fit_link_capsules(pm, gm, margin=p.margin) + list(p.extra_capsules)
    accel = None if p.accel_max is None else np.array(p.accel_max, dtype=float)
    return RobotModel(pm, caps, p.tcp_frame, accel_max=accel, braking_time=None if accel is not None else braking_time,
                      name=name, urdf_path=urdf, package_dirs=dirs)
