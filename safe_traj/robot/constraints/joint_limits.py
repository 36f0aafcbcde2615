"""Joint limits as one box on the acceleration command (Ragaglia et al. eqs. 66d-f).

With w = qdot + Δt u (next velocity) and q+ = q + Δt qdot + Δt²/2 u (next position):

- (66f) ``-a_max <= u <= a_max``;
- (66e) ``-v_max <= qdot + Δt u <= v_max``;
- (66d) ``q_min <= q + Δt qdot + Δt²/2 u <= q_max``, strengthened by a braking look-ahead: the
  next velocity must allow a stop at ``a_max`` before the limit,
  ``|w| <= sqrt(2 a_max (distance to limit after the step))``. Without it (the paper's one-step
  form) the robot can arrive at a limit faster than it can brake, after which (66d) is
  infeasible and the brake overshoots. The look-ahead is conservative: it uses the largest
  position the step can reach.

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
        # farthest the step can go toward each limit, then the largest velocity that still stops
        room_hi = np.maximum(qmax - (q + dt * v + h2 * amax), 0.0)
        room_lo = np.maximum((q + dt * v - h2 * amax) - qmin, 0.0)
        np.minimum(hi, (np.sqrt(2.0 * amax * room_hi) - v) / dt, out=hi)
        np.maximum(lo, (-np.sqrt(2.0 * amax * room_lo) - v) / dt, out=lo)
    return lo, hi
