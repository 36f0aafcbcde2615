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

    def problem(self, trusted_rotation: np.ndarray | None = None) -> str | None:
        """``None`` if usable, else the reason (shapes, non-finite values, not a rotation).

        ``trusted_rotation``: a read-only matrix already found valid (a path hands out the same
        array every tick); the orthonormality check is skipped when ``rotation`` is that object.
        """
        for name, shape in (("position", (3,)), ("velocity", (3,)), ("rotation", (3, 3)), ("angular_velocity", (3,))):
            a = np.asarray(getattr(self, name))
            if a.shape != shape:
                return f"reference.{name} has shape {a.shape}, expected {shape}"
            if not np.all(np.isfinite(a)):
                return f"reference.{name} is not finite"
        R = np.asarray(self.rotation)
        if R is trusted_rotation and not R.flags.writeable:
            return None
        r0, r1, r2 = R
        det = r0[0] * (r1[1] * r2[2] - r1[2] * r2[1]) - r0[1] * (r1[0] * r2[2] - r1[2] * r2[0]) + r0[2] * (r1[0] * r2[1] - r1[1] * r2[0])
        if det < 0.0 or np.abs(R.T @ R - _EYE).max() > 1e-6:
            return "reference.rotation is not a rotation matrix"
        return None


_EYE = np.eye(3)
