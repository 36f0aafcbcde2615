"""The compiled human kinematics behind :class:`safe_traj.human.model.HumanModel` (backend switch).

Thin wrappers around ``safe_traj._core`` (``src/human/human_model.hpp``): forward kinematics,
point Jacobians and point kinematics of the 12-DOF human of Ragaglia et al. section 3, for
configurations already validated by the model (``(N, 12)`` finite float64). The numpy code of
:mod:`safe_traj.human.model` stays the reference oracle (tests/human/test_compiled_model.py:
equal within 1e-12). This module imports nothing from the package but the extension, so the
model can import it without a cycle.
"""

from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator

import numpy as np

try:  # the compiled extension is optional at import time (a source tree without a build)
    from safe_traj._core import human_frames as _frames, human_jacobians as _jacobians
    from safe_traj._core import human_ik as _ik, human_point_kinematics as _point_kinematics
    from safe_traj._core import human_jacobians_from_frames as _jacobians_from_frames
except ImportError:  # pragma: no cover - depends on the build
    _frames = _jacobians = _point_kinematics = _ik = _jacobians_from_frames = None
try:  # an extension built before the IK noise kernel lacks it: the gating's numpy loop is used
    from safe_traj._core import human_ik_noise_covariance as _ik_noise
except ImportError:  # pragma: no cover - depends on the build
    _ik_noise = None

#: whether the compiled kinematics are importable (``safe_traj._core`` built)
AVAILABLE: bool = _frames is not None


#: whether the compiled IK noise covariance (:func:`ik_noise_covariance`) is importable
IK_NOISE_AVAILABLE: bool = _ik_noise is not None

#: the backend a ``HumanModel(backend=None)`` gets (None: compiled when built); see using_backend
_DEFAULT: list[str | None] = [None]


@contextmanager
def using_backend(backend: str | None) -> Iterator[None]:
    """Within the block, ``HumanModel(backend=None)`` resolves to ``backend`` (benchmarks time
    whole pipelines that build their own models, e.g. the tracker, on either backend)."""
    use_compiled(backend)  # validate
    prev = _DEFAULT[0]
    _DEFAULT[0] = backend
    try:
        yield
    finally:
        _DEFAULT[0] = prev


def use_compiled(backend: str | None) -> bool:
    """Resolve a ``backend`` argument: None -> the default (compiled when built, see
    :func:`using_backend`); ``"compiled"`` / ``"reference"``.

    Raises ``ValueError`` subclasses of the package (ConfigurationError) for anything else.
    """
    from safe_traj.errors import ConfigurationError

    if backend is None:
        backend = _DEFAULT[0]
    if backend is None:
        return AVAILABLE
    if backend == "reference":
        return False
    if backend == "compiled":
        if not AVAILABLE:
            raise ConfigurationError("backend='compiled' needs the extension safe_traj._core (build the package)")
        return True
    raise ConfigurationError(f"unknown human-model backend {backend!r} (compiled, reference)")


def frames(d: np.ndarray, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(points (N, 9, 3), axes (N, 12, 3), origins (N, 12, 3), R_torso (N, 3, 3))`` for q ``(N, 12)``."""
    n = q.shape[0]
    pts, axes, orig, rt = np.empty((n, 9, 3)), np.empty((n, 12, 3)), np.empty((n, 12, 3)), np.empty((n, 3, 3))
    _frames(d, np.ascontiguousarray(q), pts, axes, orig, rt)
    return pts, axes, orig, rt


def jacobians(d: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Point Jacobians ``(N, 9, 3, 12)`` for q ``(N, 12)``."""
    n = q.shape[0]
    pts, J = np.empty((n, 9, 3)), np.empty((n, 9, 3, 12))
    _jacobians(d, np.ascontiguousarray(q), pts, J)
    return J


def jacobians_from_frames(points: np.ndarray, axes: np.ndarray, origins: np.ndarray) -> np.ndarray:
    """Point Jacobians ``(N, 9, 3, 12)`` from a frames batch (points, axes, origins)."""
    J = np.empty(points.shape[:1] + (9, 3, 12))
    _jacobians_from_frames(np.ascontiguousarray(points, dtype=np.float64), np.ascontiguousarray(axes, dtype=np.float64),
                           np.ascontiguousarray(origins, dtype=np.float64), J)
    return J


def point_kinematics(d: np.ndarray, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Positions, velocities and accelerations ``(N, 9, 3)`` each."""
    n = q.shape[0]
    pos, vel, acc = np.empty((n, 9, 3)), np.empty((n, 9, 3)), np.empty((n, 9, 3))
    _point_kinematics(d, np.ascontiguousarray(q), np.ascontiguousarray(qd), np.ascontiguousarray(qdd), pos, vel, acc)
    return pos, vel, acc


def inverse_kinematics(points: object, alpha1_chart_lo: float) -> tuple[np.ndarray, np.ndarray] | None:
    """Closed-form IK ``(q (12,), dimensions (6,))``, or None when the points are not a valid
    input (wrong shape, non-finite, degenerate): the reference then raises its error."""
    P = np.ascontiguousarray(points, dtype=np.float64)
    if P.shape != (9, 3):
        return None
    q, dims = np.empty(12), np.empty(6)
    if _ik(P, alpha1_chart_lo, q, dims) != 0:
        return None
    return q, dims


def ik_noise_covariance(points: object, alpha1_chart_lo: float, eps: float, sigma: float,
                        with_jacobian: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray] | None:
    """``sigma^2 J J^T`` (18, 18) with J (18, 27) the forward-difference Jacobian of the closed-form
    IK at ``points`` (step ``eps`` m, angle differences of DOFs 2..11 wrapped; rows: 12 joint
    values then the 6 lengths), i.e. :func:`safe_traj.human.fusion.gating.ik_noise_covariance` in
    one call; ``(C, J)`` with ``with_jacobian``. None when the points are not a valid input or
    the IK / its derivative fails at any of the 28 skeletons: the reference then raises its error."""
    P = np.ascontiguousarray(points, dtype=np.float64)
    if P.shape != (9, 3):
        return None
    C = np.empty((18, 18))
    J = np.empty((18, 27)) if with_jacobian else np.empty(0)
    if _ik_noise(P, float(alpha1_chart_lo), float(eps), float(sigma), C, J) != 0:
        return None
    return (C, J) if with_jacobian else C
