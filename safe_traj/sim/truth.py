"""The simulator's per-tick checks at compiled speed: ground-truth separation and the independent row re-check.

Two checks run every tick of :mod:`safe_traj.sim.loop`, both independent of the controller:

- **ground truth** (:class:`TruthSeparation`): the minimum distance between the robot's link
  capsules (axes ``r_a``-``r_b``, radii) and the true body (Ragaglia et al. Table 2 radii on the
  parts of :data:`~safe_traj.human.model.BODY_PART_POINT_INDICES`), exact segment-segment /
  segment-triangle geometry (Ericson ch. 5). The body is handed over as arrays (stacked part
  vertices, counts, radii: one fancy index of the 9 skeleton points per tick), no
  :class:`~safe_traj.geometry.volume.SweptVolume` per part;
- **row re-check** (:class:`CompiledRowChecker`): the rows of Ragaglia et al. eqs. (12)-(16)
  written directly per moving link and volume vertex (``T_s (v - a)ᵀ J_a w <= f``,
  ``T_s ((v - a)ᵀ J_b - (b - a)ᵀ J_a) w <= f``, ``f = max(d - Δ_margin, 0)²``) in
  ``src/sim_check.cpp``, with the link-volume distance ``d`` from that file's own GJK (segment
  vs ``conv(vertices)``, brute-force support; NOT the tick's row builder nor its coal shapes).

**No distance slack.** The C++ distance is exact (GJK to 1e-12 relative; tested against the
exact hull facets). coal's GJK (tolerance 1e-6) was measured up to 1.2e-6 m *above* the exact
distance, so the controller subtracts
:data:`~safe_traj.geometry.distance.COAL_DISTANCE_SLACK_M` (1e-5 m) from every coal distance
(rows and stop verification): its rows then hold against the exact distances, and this check
is strict (no distance error is excused). A wrong margin, sign, Jacobian or radius is flagged.

The numpy implementations stay the reference oracles (:func:`safe_traj.sim.metrics.true_separation`,
:class:`safe_traj.sim.metrics.RowChecker`); ``backend="reference"`` runs them, and the tests hold
the two equal on random states and volumes (groups included). Conservative direction: the GJK
returns its lower bound on the distance at convergence, so ``f`` is never larger than the exact
one by more than rounding (the checker errs toward flagging a violation).
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.geometry.occupancy import PackedVolumes
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.model import BODY_PART_POINT_INDICES, BODY_PARTS, TABLE2_RADII
from safe_traj.sim import metrics as M

BACKENDS = ("compiled", "reference")

#: skeleton-point indices of the body parts, stacked in BODY_PARTS order, and per-part counts/radii
BODY_INDEX = np.array([i for p in BODY_PARTS for i in BODY_PART_POINT_INDICES[p]], dtype=np.intp)
BODY_COUNTS = np.array([len(BODY_PART_POINT_INDICES[p]) for p in BODY_PARTS], dtype=np.int64)
BODY_RADII = np.array([TABLE2_RADII[p] for p in BODY_PARTS], dtype=float)
BODY_COUNTS.setflags(write=False)
BODY_RADII.setflags(write=False)


def _core():
    try:
        from safe_traj import _core
    except ImportError:
        return None
    return _core if hasattr(_core, "sim_row_check") else None


def default_backend() -> str:
    """``"compiled"`` when ``safe_traj._core`` has the simulator checks, else ``"reference"``."""
    return "compiled" if _core() is not None else "reference"


def _resolve(backend: str | None, what: str):
    b = default_backend() if backend is None else backend
    if b not in BACKENDS:
        raise ConfigurationError(f"{what} backend must be one of {BACKENDS}, got {backend!r}")
    core = _core() if b == "compiled" else None
    if b == "compiled" and core is None:
        raise ConfigurationError(f"{what}: safe_traj._core has no simulator checks (rebuild the extension) "
                                 "or use backend='reference'")
    return b, core


def body_arrays(points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The true body of skeleton points ``(9, 3)`` m as arrays: stacked part vertices ``(16, 3)``,
    vertices per part, Table 2 radii (m), parts in :data:`~safe_traj.human.model.BODY_PARTS` order."""
    return np.ascontiguousarray(np.asarray(points, dtype=float)[BODY_INDEX]), BODY_COUNTS, BODY_RADII


class TruthSeparation:
    """Ground-truth separation of link capsules and a person's true body (module docstring)."""

    def __init__(self, capsule_radii: np.ndarray, backend: str | None = None) -> None:
        self.backend, self._core = _resolve(backend, "TruthSeparation")
        self.radii = np.ascontiguousarray(capsule_radii, dtype=float)

    def separation(self, ra: np.ndarray, rb: np.ndarray, points: np.ndarray, human_id: int = 0) -> float:
        """Minimum surface separation (m) between the capsules and the body of ``points``; <= 0 is contact."""
        if self._core is None:
            from safe_traj.sim.agents import body_volumes  # the reference's SweptVolumes

            return M.true_separation(ra, rb, self.radii, body_volumes(points, human_id))
        V, counts, radii = body_arrays(points)
        return float(self._core.sim_true_separation(np.ascontiguousarray(ra), np.ascontiguousarray(rb), self.radii,
                                                    V, counts, radii)[0])


def pack_volumes(volumes: Sequence[SweptVolume]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Stacked vertices ``(K, 3)``, counts, radii and alternatives-group ids (``-1`` mandatory, ids
    in order of first appearance) of ``volumes``: the checker packs the volume objects itself
    (:meth:`~safe_traj.geometry.occupancy.PackedVolumes.from_volumes`), not the arrays the
    occupancy handed the controller, so an error in those cannot hide from the check."""
    pk = PackedVolumes.from_volumes(volumes)
    return pk.vertices, pk.counts, pk.radii, pk.groups


class CompiledRowChecker:
    """:class:`safe_traj.sim.metrics.RowChecker`'s interface (``max_violation``, ``tol``) on the C++ re-check.

    ``backend="reference"`` delegates to the numpy/coal :class:`~safe_traj.sim.metrics.RowChecker`.
    The packed arrays are kept per volume sequence (by identity: the occupancy's union tuple is
    immutable and is handed over unchanged between predictions)."""

    def __init__(self, capsule_radii: np.ndarray, capsule_lengths: np.ndarray, moving: np.ndarray,
                 braking_time: float, safety_margin: float, tolerance: float = 1e-6, backend: str | None = None) -> None:
        self.backend, self._core = _resolve(backend, "CompiledRowChecker")
        self._reference_args = (capsule_radii, capsule_lengths, moving, braking_time, safety_margin, tolerance)
        self._reference: M.RowChecker | None = None
        self.radii = np.ascontiguousarray(capsule_radii, dtype=float)
        self.moving = np.ascontiguousarray(moving, dtype=np.int64)
        self.Ts = float(braking_time)
        self.margin = float(safety_margin)
        self.tol = float(tolerance)
        self._src: object = None
        self._packed: tuple[np.ndarray, ...] | None = None

    @property
    def reference(self) -> M.RowChecker:
        """The numpy/coal checker (built on first use: it holds coal shapes)."""
        if self._reference is None:
            self._reference = M.RowChecker(*self._reference_args)
        return self._reference

    def max_violation(self, ra: np.ndarray, rb: np.ndarray, Ja: np.ndarray, Jb: np.ndarray, w: np.ndarray,
                      volumes: Sequence[SweptVolume]) -> float:
        """Largest normalised row excess (m) (:meth:`safe_traj.sim.metrics.RowChecker.max_violation`).
        The volumes are packed here, from the volume objects (not the occupancy's packing the
        controller receives: an error there must not hide from the check)."""
        if self._core is None:
            return self.reference.max_violation(ra, rb, Ja, Jb, w, volumes)
        if not volumes:
            return -math.inf
        if type(volumes) is not tuple:  # a mutable sequence: packed every call
            V, counts, radii, groups = pack_volumes(volumes)
        else:
            if volumes is not self._src or self._packed is None:
                self._src, self._packed = volumes, pack_volumes(volumes)
            V, counts, radii, groups = self._packed
        c = np.ascontiguousarray
        return float(self._core.sim_row_check(c(ra), c(rb), c(Ja), c(Jb), c(w, dtype=float), self.moving, self.radii,
                                              self.Ts, self.margin, V, counts, radii, groups))
