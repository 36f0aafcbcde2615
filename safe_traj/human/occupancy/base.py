"""The occupancy predictor interface every human-occupancy model implements."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import math

import numpy as np

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.state import HumanEstimate


@runtime_checkable
class OccupancyPredictor(Protocol):
    """Predicts a superset of the space one human can occupy during ``[t_a, t_b]``.

    ``t_a, t_b`` are ABSOLUTE times (s) after the estimate's time ``estimate.t``, with
    ``0 <= t_a <= t_b`` -- not a duration. Volumes carry ``part`` (body part name), ``model``
    (= ``name``) and ``group = group_name(estimate.human_id, part)``, so that the same body
    part predicted by several predictors forms one alternatives group.
    """

    name: str

    def predict(self, estimate: HumanEstimate, t_a: float, t_b: float) -> list[SweptVolume]: ...


def check_interval(t_a: float, t_b: float) -> tuple[float, float]:
    """Validate a prediction interval (s); raises :class:`InputError` unless ``0 <= t_a <= t_b`` finite."""
    a, b = float(t_a), float(t_b)
    if not (np.isfinite(a) and np.isfinite(b)) or a < 0.0 or b < a:
        raise InputError(f"prediction interval needs 0 <= t_a <= t_b (absolute times, s), got [{t_a!r}, {t_b!r}]")
    return a, b


def group_name(human_id: int, part: str) -> str:
    """Alternatives group of one body part of one human: ``"h{human_id}/{part}"``."""
    return f"h{int(human_id)}/{part}"


def occupancy_horizon(braking_time: float, prediction_period: float, dt: float) -> float:
    """Length (s) of the occupancy interval a prediction must cover beyond its estimate's age.

    A prediction made at time t_p from an estimate of the person at time t_e (its *age*
    a = t_p - t_e >= 0) is predicted over ``[0, a + occupancy_horizon(...)]`` (absolute times
    after t_e, the :class:`OccupancyPredictor` convention). Derivation: the volumes are used by
    every control tick t_k in [t_p, t_p + n dt) until the next prediction replaces them, with
    n = ceil(period / dt) ticks (a prediction runs at the first tick >= t_p + period); the command
    of tick t_k acts over [t_k, t_k + dt], and from t_k + dt on the robot can have stopped within
    the braking time T_s (the safety rows, Ragaglia et al. eqs. 12-16). The person must be
    enclosed from t_e until t_p + (n - 1) dt + dt + T_s, i.e.

        t_b = a + n dt + T_s,   n = ceil(period / dt).

    The sensing latency enters exactly once, through the age a: with a latency-stamped estimate
    (truth mode: the capture time) a includes it; the fusion filter extrapolates its estimate to
    the current tick (a = 0) and its error bounds cover that extrapolation. The previous formula
    T_s + latency + period + dt added it a second time (and one tick).
    """
    for name, v in (("braking_time", braking_time), ("prediction_period", prediction_period), ("dt", dt)):
        if not (np.isfinite(v) and v >= 0.0) or (name == "dt" and v <= 0.0):
            raise InputError(f"occupancy_horizon: {name} must be a finite {'positive' if name == 'dt' else 'non-negative'} time (s), got {v!r}")
    n = max(1, math.ceil(float(prediction_period) / float(dt) - 1e-9))
    return float(braking_time) + n * float(dt)


#: backends of the predictors with a compiled kernel: the C++ kernel of ``safe_traj._core`` and the
#: module's numpy code, its reference oracle (tests hold the two equal)
BACKENDS: tuple[str, ...] = ("compiled", "reference")


def resolve_backend(backend: str | None, compiled_available: bool, what: str) -> str:
    """``backend`` checked against :data:`BACKENDS`; None: ``"compiled"`` when the extension is
    built, else ``"reference"``. ConfigurationError names ``what`` and the bad value."""
    if backend is None:
        return "compiled" if compiled_available else "reference"
    if backend not in BACKENDS:
        raise ConfigurationError(f"unknown {what} backend {backend!r} (compiled, reference)")
    if backend == "compiled" and not compiled_available:
        raise ConfigurationError("backend='compiled' needs the extension safe_traj._core (build the package: "
                                 "pip install -e .)")
    return backend
