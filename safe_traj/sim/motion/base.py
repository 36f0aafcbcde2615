"""The one interface of every ground-truth human motion source.

A motion source answers, for any time t (s): the skeleton points (9, 3) m in
:data:`safe_traj.human.model.POINTS` order (what a sensor sees) and, when it has one, the model's
joint state (p, p', p'') (what an estimate is compared with). Sources in this package:

- :class:`~safe_traj.sim.motion.function.FunctionMotion`: any function of time;
- :class:`~safe_traj.sim.motion.sinusoid.SinusoidMotion` and its presets (analytic, exact derivatives);
- :class:`~safe_traj.sim.motion.keyframe.KeyframeMotion`: scripted joint-space keyframes;
- :class:`~safe_traj.sim.motion.replay.ReplayMotion`: recorded points (no joint state);
- the adversaries (:mod:`~safe_traj.sim.motion.adversaries`: cautious, greedy, lunge, hider on
  :mod:`~safe_traj.sim.motion.bounded`): closed loop (react to the robot), always within the bounds.

A source with a joint state satisfies :class:`JointMotionSource`; one that reacts to the robot
every tick satisfies :class:`ClosedLoopMotion` (the loop calls :meth:`ClosedLoopMotion.advance`
after the robot moved).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from safe_traj.human.model import HumanModel

#: (p, p', p'') (12,) each: positions (m / rad), velocities, accelerations in DOF order.
JointState = tuple[np.ndarray, np.ndarray, np.ndarray]


@runtime_checkable
class MotionSource(Protocol):
    """Anything that gives skeleton points (9, 3) m at time t (s)."""

    def points(self, t: float) -> np.ndarray: ...


@runtime_checkable
class JointMotionSource(MotionSource, Protocol):
    """A motion source that also knows the model's joint state (p, p', p'') at t, for ``model``."""

    model: HumanModel

    def state(self, t: float) -> JointState: ...


@runtime_checkable
class ClosedLoopMotion(JointMotionSource, Protocol):
    """A joint motion source integrated by the loop, one tick at a time, seeing the robot.

    ``out_of_bounds`` is True after a tick where the source had to leave the model's bounds
    (``out_of_bounds_ticks`` counts them; the adversaries keep it 0). ``seg_a, seg_b`` (m, (m, 3)):
    the robot's capsule axes, ``gap`` (m) the true separation, ``radii`` (m) the capsule radii,
    ``tcp`` (m) the tool point.
    """

    out_of_bounds: bool
    out_of_bounds_ticks: int

    def advance(self, t: float, dt: float, seg_a: np.ndarray, seg_b: np.ndarray, gap: float,
                radii: np.ndarray | None = None, tcp: np.ndarray | None = None) -> None: ...
