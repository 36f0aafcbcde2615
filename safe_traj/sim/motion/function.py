"""Ground truth from any function of time giving the joint state (or only the positions)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from safe_traj.human.model import HumanModel
from safe_traj.sim.motion.base import JointState


@dataclass(frozen=True, eq=False)
class FunctionMotion:
    """Ground truth from a function of time.

    ``fn(t)`` returns p (12,) or a tuple (p, p', p''). With p only, the derivatives are central
    differences with step ``fd_step_s``.
    """

    fn: Callable[[float], Any]
    model: HumanModel = field(default_factory=HumanModel)
    fd_step_s: float = 1e-4

    def state(self, t: float) -> JointState:
        out = self.fn(float(t))
        if isinstance(out, tuple):
            p, v, a = (np.asarray(x, dtype=float) for x in out)
            return p, v, a
        h = self.fd_step_s
        p = np.asarray(out, dtype=float)
        pp = np.asarray(self.fn(float(t) + h), dtype=float)
        pm = np.asarray(self.fn(float(t) - h), dtype=float)
        return p, (pp - pm) / (2 * h), (pp - 2 * p + pm) / (h * h)

    def points(self, t: float) -> np.ndarray:
        return np.asarray(self.model.points(self.state(t)[0]))
