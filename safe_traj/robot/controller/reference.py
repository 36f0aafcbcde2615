"""What the controller tracks: the pre-programmed TCP reference at step k+1 (eq. 66a)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TaskReference:
    """TCP reference at the next control step, world frame.

    ``position`` (m), ``velocity`` (m/s), ``rotation`` (3x3, tool orientation), ``angular_velocity``
    (rad/s). Not validated here: the controller checks finiteness inside the tick and brakes on
    a bad reference instead of raising.
    """

    position: np.ndarray
    velocity: np.ndarray
    rotation: np.ndarray
    angular_velocity: np.ndarray

    @classmethod
    def hold(cls, position: np.ndarray, rotation: np.ndarray) -> "TaskReference":
        """A reference at rest at ``position`` with orientation ``rotation``."""
        return cls(np.asarray(position, float), np.zeros(3), np.asarray(rotation, float), np.zeros(3))

    def problem(self) -> str | None:
        """``None`` if usable, else the reason (shapes, non-finite values)."""
        for name, shape in (("position", (3,)), ("velocity", (3,)), ("rotation", (3, 3)), ("angular_velocity", (3,))):
            a = np.asarray(getattr(self, name))
            if a.shape != shape:
                return f"reference.{name} has shape {a.shape}, expected {shape}"
            if not np.all(np.isfinite(a)):
                return f"reference.{name} is not finite"
        R = np.asarray(self.rotation)
        if np.abs(R.T @ R - np.eye(3)).max() > 1e-6 or np.linalg.det(R) < 0.0:
            return "reference.rotation is not a rotation matrix"
        return None
