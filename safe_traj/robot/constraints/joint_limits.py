"""Joint limits as one box on the acceleration command (Ragaglia et al. eqs. 66d-f).

With w = qdot + Δt u (next velocity) and q+ = q + Δt qdot + Δt²/2 u (next position):

- (66f) ``-a_max <= u <= a_max``;
- (66e) ``-v_max <= qdot + Δt u <= v_max``;
- (66d) ``q_min <= q + Δt qdot + Δt²/2 u <= q_max``, strengthened by a braking look-ahead: after
  the step the robot must still be able to stop at ``a_max`` before the limit (formula in
  :func:`joint_box`). Without it (the paper's one-step form) the robot can arrive at a limit
  faster than it can brake, after which (66d) is infeasible and the brake overshoots. The
  look-ahead is recursively feasible: if the box is non-empty now, braking keeps it non-empty.

All per-joint, so the intersection is a box ``lo <= u <= hi``; an empty box (``lo > hi``) means
the tick is infeasible and the controller brakes.
"""

from __future__ import annotations

import numpy as np

from safe_traj.robot.model import JointLimits


def joint_box(limits: JointLimits, q: np.ndarray, v: np.ndarray, dt: float, lookahead: bool = True,
              out: tuple[np.ndarray, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Box ``(lo, hi)`` on u (rad/s²) implied by eqs. (66d-f) (+ braking look-ahead)."""
    amax, vmax = limits.accel_max, limits.velocity_max
    qmin, qmax = limits.position_min, limits.position_max
    lo, hi = out if out is not None else (np.empty_like(q), np.empty_like(q))
    np.maximum(-amax, (-vmax - v) / dt, out=lo)
    np.minimum(amax, (vmax - v) / dt, out=hi)
    h2 = 0.5 * dt * dt
    np.maximum(lo, (qmin - q - dt * v) / h2, out=lo)
    np.minimum(hi, (qmax - q - dt * v) / h2, out=hi)
    if lookahead:
        # Recursively feasible braking look-ahead (per joint, closed form). With w = v + dt u the
        # next velocity and q+ = q + dt (v + w) / 2 the next position, require
        #     q+ + max(w, 0)² / (2 a) + a dt² / 8 <= q_max
        # (the distance a discrete brake at a needs from q+, the last term covering the final
        # partial step); it holds again after one braking tick, so the box never empties under
        # braking. Solving for w: R = q_max - q - dt v / 2 - a dt² / 8,
        #     w <= -a dt / 2 + sqrt(a² dt² / 4 + 2 a R)   if R >= 0,   w <= 2 R / dt otherwise.
        w_hi = _max_next_velocity(qmax - q - 0.5 * dt * v - 0.125 * amax * dt * dt, amax, dt)
        w_lo = -_max_next_velocity(q - qmin + 0.5 * dt * v - 0.125 * amax * dt * dt, amax, dt)
        np.minimum(hi, (w_hi - v) / dt, out=hi)
        np.maximum(lo, (w_lo - v) / dt, out=lo)
    return lo, hi


def _max_next_velocity(R: np.ndarray, a: np.ndarray, dt: float) -> np.ndarray:
    """Largest next velocity (rad/s) toward a limit at braking room ``R`` (rad), see joint_box."""
    half = 0.5 * a * dt
    root = -half + np.sqrt(np.maximum(half * half + 2.0 * a * R, 0.0))
    return np.where(R >= 0.0, root, 2.0 * R / dt)


class JointLimitConstraint:
    """Eqs. (66d-f) (+ braking look-ahead) as ``lower <= I u <= upper`` (:mod:`.base` interface)."""

    def __init__(self, limits: JointLimits, lookahead: bool = True) -> None:
        self.limits = limits
        self.lookahead = lookahead

    def compute_qp_inequalities(self, data, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        lo, hi = joint_box(self.limits, data.q, data.v, dt, self.lookahead)
        return np.eye(lo.size), lo, hi
