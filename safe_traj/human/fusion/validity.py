"""Per-sensor, per-frame validity of measurements from the tracker's confidences.

Ragaglia et al. section 4.1.2: a sensor's measurement is valid when the product (or the
sum) of the confidences of its skeleton points exceeds a tunable threshold; the
innovation of an invalid measurement is set to zero (eq. 58), which is the same as
removing its rows from the observation matrix H_k.

Two granularities (``ValidityParams.granularity``):

- ``"sensor"``: the paper's rule, one boolean per sensor and frame computed over all nine
  points; every joint value and segment length of that frame is valid or none is.
- ``"dof"`` (default): the same rule applied, for every filter channel (12 joint values and 6
  segment lengths), only to the points the closed-form inverse kinematics of that channel
  actually reads (``FusionModel.dependency``). An occluded left wrist then invalidates the
  left-arm angles of that sensor but not its torso or right arm. This only removes
  measurements the paper would also have used with a poorer point, so it is never less
  conservative than ``"sensor"`` about what enters the estimate.

Rules (``ValidityParams.rule``): ``"product"`` is the product of the confidences;
``"sum"`` is their sum *normalised by the number of points* (the mean), so that one
threshold fits channels reading 1 or 6 points. Both are compared with ``threshold``
(strictly greater passes). A point is also individually *trusted* only when its confidence
is at least ``point_threshold``; untrusted points are replaced by the prediction before
the inverse kinematics (see :mod:`safe_traj.human.fusion.tracker`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from safe_traj.errors import ConfigurationError

_RULES = ("product", "sum")
_GRANULARITIES = ("dof", "sensor")


@dataclass(frozen=True)
class ValidityParams:
    """Validity rule parameters.

    rule: ``"product"`` or ``"sum"`` (mean) of confidences;
    threshold: in [0, 1), a channel is valid when the rule's value is > threshold;
    granularity: ``"dof"`` or ``"sensor"`` (see module docstring);
    point_threshold: in [0, 1], a point with confidence < this is not trusted at all.
    """

    rule: str = "product"
    threshold: float = 0.3
    granularity: str = "dof"
    point_threshold: float = 0.5

    def __post_init__(self) -> None:
        if self.rule not in _RULES:
            raise ConfigurationError(f"ValidityParams.rule must be one of {_RULES}, got {self.rule!r}")
        if self.granularity not in _GRANULARITIES:
            raise ConfigurationError(
                f"ValidityParams.granularity must be one of {_GRANULARITIES}, got {self.granularity!r}"
            )
        if not (0.0 <= float(self.threshold) < 1.0):
            raise ConfigurationError(f"ValidityParams.threshold must be in [0, 1), got {self.threshold!r}")
        if not (0.0 <= float(self.point_threshold) <= 1.0):
            raise ConfigurationError(
                f"ValidityParams.point_threshold must be in [0, 1], got {self.point_threshold!r}"
            )


def trusted_points(confidences: np.ndarray, params: ValidityParams) -> np.ndarray:
    """(9,) bool: points whose confidence reaches ``params.point_threshold`` (and is > 0)."""
    c = np.asarray(confidences, dtype=float)
    return (c >= params.point_threshold) & (c > 0.0)


def channel_validity(
    confidences: np.ndarray,
    dependency: np.ndarray,
    params: ValidityParams,
    trusted: np.ndarray | None = None,
) -> np.ndarray:
    """(C,) bool validity of each filter channel for one sensor frame.

    Args:
        confidences: (9,) per-point confidences in [0, 1].
        dependency: (C, 9) bool, channel c reads point j in the inverse kinematics.
        params: the rule.
        trusted: optional (9,) bool mask of points that survived the outlier gate; a
            channel reading an untrusted point is invalid whatever its confidences.
    Implements the validity test of Ragaglia et al. section 4.1.2 per channel (``"dof"``) or
    for all channels at once (``"sensor"``).
    """
    c = np.asarray(confidences, dtype=float)
    if trusted is None:
        trusted = trusted_points(c, params)
    ok, dep_eff = channel_score_ok(c, dependency, params)
    return restrict_to_trusted(ok, dep_eff, trusted)


def channel_score_ok(confidences: np.ndarray, dependency: np.ndarray, params: ValidityParams
                     ) -> tuple[np.ndarray, np.ndarray]:
    """The confidence part of :func:`channel_validity`: (C,) bool, the rule's value is above the
    threshold, and the (C, 9) effective dependency (all points for ``"sensor"``). Shared by the
    calls of one frame with different trusted sets."""
    c = np.asarray(confidences, dtype=float)
    dep = np.asarray(dependency, dtype=bool)
    dep_eff = np.ones_like(dep) if params.granularity == "sensor" else dep
    if params.rule == "product":
        score = np.where(dep_eff, c[None, :], 1.0).prod(axis=1)
    else:
        n = np.maximum(dep_eff.sum(axis=1), 1)
        score = np.where(dep_eff, c[None, :], 0.0).sum(axis=1) / n
    return score > params.threshold, dep_eff


def restrict_to_trusted(ok: np.ndarray, dep_eff: np.ndarray, trusted: np.ndarray) -> np.ndarray:
    """``ok`` without the channels that read an untrusted point (low confidence or gated outlier);
    a new array."""
    return ok & ~np.any(dep_eff & ~np.asarray(trusted, dtype=bool)[None, :], axis=1)


def zero_invalid_innovations(innovation: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Ragaglia et al. eq. (58): zero the innovation components of invalid measurements (in place)."""
    innovation[~np.asarray(valid, dtype=bool)] = 0.0
    return innovation
