"""Recorded human motion: Vicon "Objects" CSV and BVH readers, mapped onto the skeleton points.

:func:`read_recording` picks the reader by suffix (``.csv`` Vicon, ``.bvh`` BVH);
:func:`find_recordings` expands directories. Missing frames and glitches are detected and
reported (:class:`GlitchReport`), never silently used.
"""

from __future__ import annotations

from pathlib import Path
from typing import Iterable

from safe_traj.errors import ConfigurationError
from safe_traj.human.recordings.recording import (
    GlitchParameters, GlitchReport, Recording, RigidTransform, detect_glitches, make_recording, segment_ids,
)
from safe_traj.human.recordings.vicon import VICON_SEGMENTS, read_vicon_csv

__all__ = [
    "GlitchParameters", "GlitchReport", "Recording", "RigidTransform", "VICON_SEGMENTS",
    "detect_glitches", "find_recordings", "make_recording", "read_bvh", "read_recording", "read_vicon_csv",
    "segment_ids",
]

SUFFIXES = (".csv", ".bvh")


def read_bvh(*args, **kwargs) -> Recording:  # re-exported lazily (bvhio imported on use)
    from safe_traj.human.recordings.bvh import read_bvh as _read

    return _read(*args, **kwargs)


read_bvh.__doc__ = "See :func:`safe_traj.human.recordings.bvh.read_bvh`."


def read_recording(path: str | Path, params: GlitchParameters | None = None,
                   bvh_scale: float | None = None) -> Recording:
    """Read a ``.csv`` (Vicon Objects) or ``.bvh`` file; ``bvh_scale``: metres per BVH file
    unit (None: inferred from the skeleton, :mod:`safe_traj.human.recordings.bvh`)."""
    p = Path(path)
    if p.suffix.lower() == ".csv":
        return read_vicon_csv(p, params)
    if p.suffix.lower() == ".bvh":
        return read_bvh(p, unit_scale=bvh_scale, params=params)
    raise ConfigurationError(f"unsupported recording {str(p)!r} (expected .csv or .bvh)")


def find_recordings(paths: Iterable[str | Path]) -> list[Path]:
    """Files given, plus every ``.csv``/``.bvh`` below given directories (sorted)."""
    out: list[Path] = []
    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            out.extend(sorted(f for f in p.rglob("*") if f.suffix.lower() in SUFFIXES and f.is_file()))
        elif p.exists():
            out.append(p)
        else:
            raise ConfigurationError(f"recording path {str(p)!r} does not exist")
    if not out:
        raise ConfigurationError(f"no .csv/.bvh recordings found in {[str(p) for p in paths]}")
    return out
