"""Ground-truth human motion: one file per source, all behind :class:`~.base.MotionSource`.

Room for more sources (e.g. further adversaries): one module each, implementing the protocols
of :mod:`.base`.
"""

from safe_traj.sim.motion.base import ClosedLoopMotion, JointMotionSource, JointState, MotionSource
from safe_traj.sim.motion.function import FunctionMotion
from safe_traj.sim.motion.keyframe import KeyframeMotion, check_joint_motion, neutral_pose, scripted_motion
from safe_traj.sim.motion.replay import ReplayMotion, replay_from_recording, replay_motion
from safe_traj.sim.motion.sinusoid import SinusoidMotion, arm_waving, reach_and_turn, walk_past
from safe_traj.sim.motion.bounded import Adversary, AdversaryParams, BoundedHumanDynamics, state_in_bounds
from safe_traj.sim.motion.adversaries import (
    ADVERSARIES, CautiousAdversary, GreedyAdversary, HiderAdversary, LungeAdversary, make_adversary,
)

__all__ = [
    "MotionSource", "JointMotionSource", "ClosedLoopMotion", "JointState",
    "FunctionMotion", "SinusoidMotion", "reach_and_turn", "walk_past", "arm_waving",
    "KeyframeMotion", "scripted_motion", "check_joint_motion", "neutral_pose",
    "ReplayMotion", "replay_from_recording", "replay_motion",
    "ADVERSARIES", "Adversary", "AdversaryParams", "BoundedHumanDynamics", "state_in_bounds", "make_adversary",
    "CautiousAdversary", "GreedyAdversary", "LungeAdversary", "HiderAdversary",
]
