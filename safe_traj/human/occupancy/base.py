"""The occupancy predictor interface every human-occupancy model implements."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

from safe_traj.errors import InputError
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
