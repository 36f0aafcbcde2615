"""The lunge: from far away (outside the sensors' reach or just far), at full speed toward the TCP.

The person starts ``start`` with the forward walking speed ``speed`` (up to the Table 1 bound,
0.8 m/s) along ``heading`` and keeps it (no acceleration, if admissible) until ``t_start``; from then
on every tick executes, among the sampled admissible accelerations of :mod:`.base`, the one that
brings the body closest to the robot's tool point after the look-ahead: the fastest admissible
approach to the TCP, arms reaching for it.
"""

from __future__ import annotations

import numpy as np

from safe_traj.sim.motion.bounded import Adversary, body_to_point


class LungeAdversary(Adversary):
    """Full-speed approach to the TCP (coasting at the initial speed before ``t_start``)."""

    name = "lunge"

    def advance(self, t, dt, seg_a, seg_b, gap, radii=None, tcp=None) -> None:  # type: ignore[override]
        if t < self.t_start:  # coast at the initial speed (made admissible like any candidate)
            dyn = self.dyn
            A, _, _ = dyn.admissible_candidates(np.zeros((1, dyn.p.size)))
            dyn.apply(A[0])
            self.out_of_bounds = not dyn.in_bounds()
            self.out_of_bounds_ticks += self.out_of_bounds
            return
        super().advance(t, dt, seg_a, seg_b, gap, radii, tcp)

    def aim_points(self, seg_a: np.ndarray, seg_b: np.ndarray, tcp: np.ndarray) -> np.ndarray:
        return np.asarray(tcp, float).reshape(1, 3)

    def objective(self, P: np.ndarray, seg_a: np.ndarray, seg_b: np.ndarray, radii: np.ndarray,
                  tcp: np.ndarray) -> np.ndarray:
        return body_to_point(P, tcp)
