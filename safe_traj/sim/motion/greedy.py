"""The greedy adversary: every tick, the admissible acceleration that brings the body closest to the robot.

At each tick it samples admissible joint accelerations (:mod:`.base`: bang-bang corners, the
gradient-sign corner toward the nearest robot point, uniform random ones, coasting, braking; every
one within Table 1, eq. (34)-(35) and the walking bounds, with a verified brake), predicts the pose
after holding each for ``lookahead`` seconds and executes the one whose body (Table 2 radii, sampled
points) is nearest to the robot's link capsules. It never holds back: it walks and reaches into the
robot as fast as the model allows, so contacts with a robot at rest are expected (a person may walk
into a stopped robot); contacts with a *moving* robot are the controller's fault.
"""

from __future__ import annotations

import numpy as np

from safe_traj.sim.motion.bounded import Adversary, body_distance


class GreedyAdversary(Adversary):
    """Minimises the predicted body-to-robot distance over sampled admissible accelerations."""

    name = "greedy"

    def objective(self, P: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray, radii: np.ndarray,
                  tcp: np.ndarray) -> np.ndarray:
        return body_distance(P, seg_a, seg_b, radii)
