"""The analytic brake of Ragaglia et al. eq. (67): the last-resort command.

    u_i = min(u_max,i, max(-qdot_i / Δt, u_min,i))

brings every joint to rest in the minimum time its acceleration limit allows (each joint
independently, so the path is not preserved; this is a stop, not a path-following stop).
With u_max = qdot_max / T_s (the IRB 140 choice) any admissible velocity is zero within T_s.
"""

from __future__ import annotations

import numpy as np


def brake_command(qdot: np.ndarray, accel_max: np.ndarray, dt: float, out: np.ndarray | None = None) -> np.ndarray:
    """Eq. (67) for joint velocities ``qdot`` (rad/s), limits ``accel_max`` (rad/s²), step ``dt`` (s)."""
    out = np.empty_like(qdot) if out is None else out
    np.clip(-qdot / dt, -accel_max, accel_max, out=out)
    return out


def brake_time(qdot: np.ndarray, accel_max: np.ndarray) -> float:
    """Time (s) the brake needs to reach standstill: ``max_i |qdot_i| / u_max,i`` (continuous time)."""
    return float(np.max(np.abs(qdot) / accel_max)) if qdot.size else 0.0
