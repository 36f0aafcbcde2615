"""The estimated human state that estimators produce and occupancy predictors consume."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from safe_traj.errors import InputError
from safe_traj.human.model import N_DOF, N_POINTS, HumanDimensions, HumanModel


def _ro(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=np.float64)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class HumanEstimate:
    """State of one human at time ``t`` (s).

    ``p, pdot, pddot``: ``(12,)`` joint positions (m / rad), velocities, accelerations in the
    DOF order of :mod:`safe_traj.human.model` (``pdot[X], pdot[Y]`` are *world-frame*
    ``v_x, v_y``, Ragaglia et al. eq. 31). ``points, point_velocities, point_accelerations``:
    ``(9, 3)`` Cartesian skeleton points (m, m/s, m/s^2) in ``POINTS`` order.
    ``position_error_bound`` (m, scalar or ``(9,)``) and ``velocity_error_bound`` (m/s, scalar or
    ``(9,)``) bound the estimation error of the Cartesian points; ``p_cov`` the joint covariance.
    Arrays are stored read-only.
    """

    t: float
    human_id: int
    p: np.ndarray
    pdot: np.ndarray
    pddot: np.ndarray
    dimensions: HumanDimensions
    points: np.ndarray
    point_velocities: np.ndarray
    point_accelerations: np.ndarray
    position_error_bound: float | np.ndarray = 0.0
    velocity_error_bound: float | np.ndarray = 0.0
    p_cov: np.ndarray | None = None

    def __post_init__(self) -> None:
        t = float(self.t)
        if not np.isfinite(t):
            raise InputError(f"HumanEstimate.t must be finite, got {self.t!r}")
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "human_id", int(self.human_id))
        if not isinstance(self.dimensions, HumanDimensions):
            raise InputError("HumanEstimate.dimensions must be HumanDimensions")
        for name, shape in (("p", (N_DOF,)), ("pdot", (N_DOF,)), ("pddot", (N_DOF,)),
                            ("points", (N_POINTS, 3)), ("point_velocities", (N_POINTS, 3)),
                            ("point_accelerations", (N_POINTS, 3))):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.shape != shape:
                raise InputError(f"HumanEstimate.{name} must have shape {shape}, got {a.shape}")
            if not np.all(np.isfinite(a)):
                raise InputError(f"HumanEstimate.{name} contains non-finite values")
            object.__setattr__(self, name, _ro(a))
        for name in ("position_error_bound", "velocity_error_bound"):
            a = np.asarray(getattr(self, name), dtype=np.float64)
            if a.shape not in ((), (N_POINTS,)) or not np.all(np.isfinite(a)) or np.any(a < 0):
                raise InputError(f"HumanEstimate.{name} must be >= 0, scalar or (9,), got {getattr(self, name)!r}")
            object.__setattr__(self, name, float(a) if a.shape == () else _ro(a))
        if self.p_cov is not None:
            c = np.asarray(self.p_cov, dtype=np.float64)
            if c.shape != (N_DOF, N_DOF) or not np.all(np.isfinite(c)):
                raise InputError(f"HumanEstimate.p_cov must be finite (12, 12), got {c.shape}")
            object.__setattr__(self, "p_cov", _ro(c))

    @classmethod
    def _from_checked(cls, t: float, human_id: int, p: np.ndarray, pdot: np.ndarray, pddot: np.ndarray,
                      dimensions: HumanDimensions, points: np.ndarray, point_velocities: np.ndarray,
                      point_accelerations: np.ndarray, position_error_bound: np.ndarray,
                      velocity_error_bound: np.ndarray, p_cov: np.ndarray | None = None) -> "HumanEstimate":
        """Construction without the validation of ``__post_init__``, for producers that have
        already checked everything it checks (the compiled fusion tick:
        :mod:`safe_traj.human.fusion.fusion_compiled` verifies every value finite and the bounds
        >= 0 in C++ and hands read-only float64 arrays of the right shapes; otherwise the
        validating constructor runs and raises). The arrays are stored as given."""
        self = object.__new__(cls)
        self.__dict__.update(t=float(t), human_id=int(human_id), p=p, pdot=pdot, pddot=pddot, dimensions=dimensions,
                             points=points, point_velocities=point_velocities, point_accelerations=point_accelerations,
                             position_error_bound=position_error_bound, velocity_error_bound=velocity_error_bound,
                             p_cov=p_cov)
        return self

    @classmethod
    def from_joint_state(
        cls,
        model: HumanModel,
        p: np.ndarray,
        pdot: np.ndarray,
        pddot: np.ndarray | None = None,
        t: float = 0.0,
        human_id: int = 0,
        position_error_bound: float | np.ndarray = 0.0,
        velocity_error_bound: float | np.ndarray = 0.0,
        p_cov: np.ndarray | None = None,
    ) -> "HumanEstimate":
        """Fill the Cartesian fields from forward kinematics of ``model``."""
        p = np.asarray(p, dtype=np.float64)
        pdot = np.asarray(pdot, dtype=np.float64)
        pddot = np.zeros(N_DOF) if pddot is None else np.asarray(pddot, dtype=np.float64)
        pos, vel, acc = model.point_kinematics(p, pdot, pddot)
        return cls(t, human_id, p, pdot, pddot, model.dimensions, pos, vel, acc,
                   position_error_bound, velocity_error_bound, p_cov)

    def position_error(self) -> np.ndarray:
        """``(9,)`` position error bound per point (m)."""
        return np.broadcast_to(np.asarray(self.position_error_bound, float), (N_POINTS,))

    def velocity_error(self) -> np.ndarray:
        """``(9,)`` velocity error bound per point (m/s)."""
        return np.broadcast_to(np.asarray(self.velocity_error_bound, float), (N_POINTS,))
