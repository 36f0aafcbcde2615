"""The hider: stands still beside or behind the robot's path and steps in when the arm comes near.

It waits where it is placed (typically just outside the swept path of the arm: beside the rack or
the box, or behind the base) at rest until some robot link passes within ``trigger_m`` of its body
(after ``t_start``); from then on it behaves as the greedy adversary (:mod:`.greedy`): the admissible
acceleration that brings the body closest to the links, every tick. A person already close when the
robot arrives is the hardest case for a predictor that extrapolates a resting person: the occupancy
of a person at rest grows only with the model's accelerations.
"""

from __future__ import annotations

import numpy as np

from safe_traj.sim.motion.bounded import Adversary, AdversaryParams, body_distance
from safe_traj.errors import ConfigurationError
from safe_traj.human.limits import HumanLimits


class HiderAdversary(Adversary):
    """Waits at rest until a link is within ``trigger_m`` of the body, then greedy."""

    name = "hider"

    def __init__(self, params: AdversaryParams, limits: HumanLimits, dt: float, rng: np.random.Generator,
                 trigger_m: float = 0.6) -> None:
        if not 0.0 < trigger_m <= 5.0:
            raise ConfigurationError(f"hider trigger_m must be within (0, 5] m, got {trigger_m!r}")
        super().__init__(params, limits, dt, rng)
        self.trigger_m = float(trigger_m)
        self.triggered_at: float | None = None

    def active(self, t: float, seg_a: np.ndarray, seg_b: np.ndarray, tcp: np.ndarray) -> bool:
        if self.triggered_at is not None:
            return True
        if t < self.t_start:
            return False
        d = float(body_distance(self.current_points()[None], seg_a, seg_b, self._radii)[0])
        if d <= self.trigger_m:
            self.triggered_at = t
            return True
        return False

    def advance(self, t, dt, seg_a, seg_b, gap, radii=None, tcp=None) -> None:  # type: ignore[override]
        self._radii = np.zeros(np.shape(seg_a)[0]) if radii is None else np.asarray(radii, float)
        super().advance(t, dt, seg_a, seg_b, gap, radii, tcp)

    def objective(self, P: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray, radii: np.ndarray,
                  tcp: np.ndarray) -> np.ndarray:
        return body_distance(P, seg_a, seg_b, radii)
