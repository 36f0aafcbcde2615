"""How close an estimate's error is to its stated bound (issue 12 metric).

For a ground truth (simulation, replayed mocap) the ratio |error| / bound per skeleton point,
of the position and the velocity: <= 1 means the truth is inside the stated bound; the largest
ratio over a run says how close the bounds came to being violated.
"""

from __future__ import annotations

import numpy as np

from safe_traj.human.state import HumanEstimate


def bound_ratios(estimate: HumanEstimate, true_points: np.ndarray,
                 true_velocities: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(9,) |point error| / position bound and (9,) |velocity error| / velocity bound (NaN where
    no true velocity is given). A zero bound with a non-zero error gives inf."""
    d = np.asarray(estimate.points) - np.asarray(true_points, dtype=float)
    ep = np.sqrt((d * d).sum(axis=1))  # np.linalg.norm(d, axis=1), the same operations
    bp, bv = estimate.position_error_bound, estimate.velocity_error_bound
    if isinstance(bp, np.ndarray) and isinstance(bv, np.ndarray) and bp.min() > 0.0 and bv.min() > 0.0:
        # the common case, without the error-state context: x / b is 0 where x is 0 (finite x)
        rp = ep / bp
        if true_velocities is None:
            rv = np.full(len(ep), np.nan)
        else:
            dv = np.asarray(estimate.point_velocities) - np.asarray(true_velocities, dtype=float)
            rv = np.sqrt((dv * dv).sum(axis=1)) / bv
        if np.isfinite(rp).all() and (true_velocities is None or np.isfinite(rv).all()):
            return rp, rv
    with np.errstate(divide="ignore", invalid="ignore"):
        rp = np.where(ep > 0, ep / estimate.position_error(), 0.0)
        if true_velocities is None:
            rv = np.full(len(ep), np.nan)
        else:
            ev = np.linalg.norm(np.asarray(estimate.point_velocities) - np.asarray(true_velocities, dtype=float), axis=1)
            rv = np.where(ev > 0, ev / estimate.velocity_error(), 0.0)
    return rp, rv


class BoundRatioLog:
    """Accumulates :func:`bound_ratios` over a run: per point the largest ratio and how many
    point-ticks were inside the bound (summary as plain numbers for metrics.json)."""

    def __init__(self, n_points: int = 9) -> None:
        self.max_p = np.zeros(n_points)
        self.max_v = np.zeros(n_points)
        self.inside_p = 0
        self.inside_v = 0
        self.n_p = 0
        self.n_v = 0

    def add(self, rp: np.ndarray, rv: np.ndarray) -> None:
        self.max_p = np.fmax(self.max_p, rp)
        self.inside_p += int(np.count_nonzero(rp <= 1.0))
        self.n_p += int(rp.size)
        ok = np.isfinite(rv)
        if ok.all():  # the common case: every point has a true velocity (same sums as below)
            self.max_v = np.fmax(self.max_v, rv)
            self.inside_v += int(np.count_nonzero(rv <= 1.0))
            self.n_v += int(rv.size)
        elif ok.any():
            self.max_v = np.fmax(self.max_v, np.where(ok, rv, 0.0))
            self.inside_v += int(np.count_nonzero(rv[ok] <= 1.0))
            self.n_v += int(ok.sum())

    def summary(self, point_names: tuple[str, ...] | None = None) -> dict:
        names = point_names or tuple(str(i) for i in range(len(self.max_p)))
        return {
            "position_max_ratio": float(self.max_p.max()) if self.n_p else None,
            "velocity_max_ratio": float(self.max_v.max()) if self.n_v else None,
            "position_inside_fraction": self.inside_p / self.n_p if self.n_p else None,
            "velocity_inside_fraction": self.inside_v / self.n_v if self.n_v else None,
            "position_max_ratio_per_point": {n: round(float(x), 4) for n, x in zip(names, self.max_p)},
            "velocity_max_ratio_per_point": {n: round(float(x), 4) for n, x in zip(names, self.max_v)},
            "point_ticks": self.n_p,
        }
