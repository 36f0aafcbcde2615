"""TCP velocity and acceleration limits (Ragaglia et al. eqs. 66g-h) as rows on u.

With the TCP's linear Jacobian J (3 x n), drift Jdot*qdot ``c`` and current velocity ``x_dot``:

- (66g) ``-v_max <= x_dot + Δt (c + J u) <= v_max`` (per axis, m/s);
- (66h) ``-a_max <= c + J u <= a_max`` (per axis, m/s²). The paper writes ``x_dot^max`` on the
  bounds of (66h); it is an acceleration bound (typo in the paper).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from safe_traj.errors import ConfigurationError


@dataclass(frozen=True)
class CartesianLimits:
    """Per-axis TCP limits: ``velocity_max`` (m/s) and ``acceleration_max`` (m/s²)."""

    velocity_max: float = 1.5
    acceleration_max: float = 12.0

    def __post_init__(self) -> None:
        for name in ("velocity_max", "acceleration_max"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ConfigurationError(f"CartesianLimits.{name} must be finite and > 0, got {v!r}")


def tcp_rows(J_lin: np.ndarray, drift_lin: np.ndarray, vel_lin: np.ndarray, dt: float, lim: CartesianLimits,
             C: np.ndarray, l: np.ndarray, u: np.ndarray) -> None:
    """Write the 6 rows ``l <= C u <= u`` of eqs. (66g-h) into the given (6, n)/(6,) buffers."""
    C[:3] = dt * J_lin
    base = vel_lin + dt * drift_lin
    l[:3] = -lim.velocity_max - base
    u[:3] = lim.velocity_max - base
    C[3:6] = J_lin
    l[3:6] = -lim.acceleration_max - drift_lin
    u[3:6] = lim.acceleration_max - drift_lin


class CartesianConstraint:
    """Eqs. (66g-h) as ``lower <= G u <= upper`` (:mod:`.base` interface)."""

    def __init__(self, limits: CartesianLimits | None = None) -> None:
        self.limits = limits or CartesianLimits()

    def compute_qp_inequalities(self, data, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        n = data.tcp_jacobian.shape[1]
        C, l, u = np.empty((6, n)), np.empty(6), np.empty(6)
        tcp_rows(data.tcp_jacobian[:3], data.tcp_drift[:3], data.tcp_velocity[:3], dt, self.limits, C, l, u)
        return C, l, u
