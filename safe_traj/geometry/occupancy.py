"""The human occupancy as the controller receives it: volumes over time, one hand-off per tick.

The human side predicts; the robot side consumes. This type is where the two meet, so it lives in
the shared lower layer next to :class:`~safe_traj.geometry.volume.SweptVolume` and imports
nothing above it.

Times are RELATIVE to the controller's current tick (seconds from now). An occupancy is valid
over ``[0, horizon]``:

- :attr:`TimedOccupancy.volumes` encloses every human over the whole of ``[0, horizon]`` (the
  union the safety rows of Ragaglia et al. eqs. (12)/(15)-(16) are built from);
- :attr:`TimedOccupancy.slices` encloses every human over each sub-interval
  ``[edges[i], edges[i+1]]``; a stopping manoeuvre that occupies robot volume R_c during
  ``[τ_c, τ_{c+1}]`` is verified against the union of the slices that overlap that interval
  (Pereira & Althoff, section IV: failsafe verification against time-sliced occupancy). A single
  slice equal to ``volumes`` over ``[0, horizon]`` is always a valid (looser) choice.

Soundness rests on the producer: every slice must enclose the human over its interval (the
predictors take absolute intervals, so ``predict(estimate, age + edges[i], age + edges[i+1])``
with ``age`` the estimate's age is sound). Beyond ``horizon`` nothing is known: a stop that
lasts longer cannot be verified.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from safe_traj.errors import InputError
from safe_traj.geometry.volume import SweptVolume


@dataclass(frozen=True)
class PackedVolumes:
    """Volumes as flat arrays: what crosses into the compiled kernels (the controller tick, the
    simulator's row re-check), packed once per occupancy instead of once per consumer.

    ``vertices`` (K, 3) m, stacked volume by volume; ``counts`` (V,) vertices per volume;
    ``radii`` (V,) m; ``groups`` (V,) alternatives-group id (``-1`` = mandatory; ids numbered in
    order of first appearance). Every array is read-only.
    """

    vertices: np.ndarray
    counts: np.ndarray
    radii: np.ndarray
    groups: np.ndarray

    @classmethod
    def from_volumes(cls, volumes: Sequence[SweptVolume]) -> "PackedVolumes":
        n = len(volumes)
        counts = np.empty(n, dtype=np.int64)
        radii = np.empty(n)
        groups = np.full(n, -1, dtype=np.int64)
        ids: dict[str, int] = {}
        for j, v in enumerate(volumes):
            counts[j] = v.vertices.shape[0]
            radii[j] = v.radius
            if v.group:
                groups[j] = ids.setdefault(v.group, len(ids))
        V = np.ascontiguousarray(np.concatenate([v.vertices for v in volumes])) if n else np.zeros((0, 3))
        for a in (V, counts, radii, groups):
            a.setflags(write=False)
        return cls(V, counts, radii, groups)


@dataclass(frozen=True)
class TimedOccupancy:
    """Human occupancy over ``[0, horizon]`` s from now: a union and time slices (module docstring).

    Attributes
    ----------
    volumes: encloses the humans over all of ``[0, horizon]``.
    edges: slice boundaries, s from now, strictly increasing, ``edges[0] == 0``,
        ``edges[-1] == horizon``; shape ``(S + 1,)``.
    slices: ``slices[i]`` encloses the humans over ``[edges[i], edges[i+1]]``.
    """

    volumes: tuple[SweptVolume, ...]
    edges: np.ndarray
    slices: tuple[tuple[SweptVolume, ...], ...]

    def __post_init__(self) -> None:
        e = np.asarray(self.edges, dtype=float)
        if e.ndim != 1 or e.size < 2 or not np.all(np.isfinite(e)) or e[0] != 0.0 or np.any(np.diff(e) <= 0):
            raise InputError(f"TimedOccupancy.edges must be finite, strictly increasing from 0, got {self.edges!r}")
        if len(self.slices) != e.size - 1:
            raise InputError(f"TimedOccupancy needs {e.size - 1} slices for {e.size} edges, got {len(self.slices)}")
        e.setflags(write=False)
        object.__setattr__(self, "edges", e)
        object.__setattr__(self, "volumes", tuple(self.volumes))
        object.__setattr__(self, "slices", tuple(tuple(s) for s in self.slices))

    def packed(self) -> PackedVolumes:
        """The union :attr:`volumes` as :class:`PackedVolumes`, packed on first use and shared with
        every :meth:`aged` copy (the union is immutable: a tuple of read-only volumes), so the
        prediction reaches every compiled consumer in one hand-off."""
        p = self.__dict__.get("_packed")
        if p is None:
            p = PackedVolumes.from_volumes(self.volumes)
            object.__setattr__(self, "_packed", p)
        return p

    @property
    def horizon(self) -> float:
        """End of validity, s from now."""
        return float(self.edges[-1])

    @classmethod
    def single(cls, volumes: Sequence[SweptVolume], horizon: float = math.inf) -> "TimedOccupancy":
        """One slice: ``volumes`` enclose the humans over all of ``[0, horizon]``.

        ``horizon = inf`` states that the volumes hold forever (static obstacles); a caller who
        passes a plain list of volumes to a controller gets this.
        """
        h = float(horizon)
        if not h > 0:
            raise InputError(f"TimedOccupancy.single: horizon must be > 0 s, got {horizon!r}")
        vols = tuple(volumes)
        if math.isinf(h):
            edges = np.array([0.0, np.finfo(float).max])
        else:
            edges = np.array([0.0, h])
        return cls(vols, edges, (vols,))

    def during(self, t0: float, t1: float) -> list[SweptVolume] | None:
        """Volumes enclosing the humans over ``[t0, t1]`` s from now: the union of the slices that
        overlap it; ``None`` when ``t1`` lies beyond the horizon (nothing is known there)."""
        if t1 > self.edges[-1] + 1e-12:
            return None
        lo = int(np.searchsorted(self.edges, t0, side="right")) - 1
        hi = int(np.searchsorted(self.edges, t1, side="left"))
        lo = max(lo, 0)
        hi = max(min(hi, len(self.slices)), lo + 1)
        out: list[SweptVolume] = []
        for s in self.slices[lo:hi]:
            out.extend(s)
        return out

    def aged(self, elapsed: float) -> "TimedOccupancy | None":
        """The same occupancy seen ``elapsed`` s later (times shift, slices that ended are
        dropped); ``None`` once nothing of it is valid any more."""
        el = float(elapsed)
        if el <= 0.0:
            return self
        if el >= self.edges[-1]:
            return None
        keep = self.edges[1:] > el
        first = int(np.argmax(keep))
        edges = np.concatenate([[0.0], self.edges[first + 1:] - el])
        # derived from a validated occupancy: the edges stay strictly increasing from 0 (those kept
        # end after ``el``), the slices are a suffix; built without re-validating (every tick)
        edges.setflags(write=False)
        out = object.__new__(TimedOccupancy)
        object.__setattr__(out, "volumes", self.volumes)
        object.__setattr__(out, "edges", edges)
        object.__setattr__(out, "slices", self.slices[first:])
        object.__setattr__(out, "_packed", self.packed())  # the same union: one packing per prediction
        return out
