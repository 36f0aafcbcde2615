"""Reader for the Vicon Nexus "Objects" CSV export (``../shared/data/hrc-mocap/README.md``).

Layout: line 1 ``Objects`` (UTF-8 BOM), line 2 the frame rate (Hz), line 3 segment names as
``Global Angle <name>:<name>`` every 6 columns from column 3, line 4 column labels
(``Frame, Sub Frame, RX, RY, RZ, TX, TY, TZ, ...``), line 5 units (rad, mm), then one row per
frame until the first empty line (some rows carry one extra trailing value). Empty cells are
untracked samples. Positions are in millimetres, z up, arbitrary world origin.

Segment -> skeleton point mapping (:data:`VICON_SEGMENTS`): collar -> neck, head -> head,
hip -> hip, {left,right}_shoulder -> {l,r}_shoulder, {left,right}_elbow -> {l,r}_elbow,
{left,right}_hand -> {l,r}_wrist. The segments' global positions are used as they are (they
are the segment origins of the Vicon skeleton, i.e. joint centres; unlike the raw markers in
Pereira & Althoff no 40 mm shoulder offset applies).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.human.model import N_POINTS, POINTS
from safe_traj.human.recordings.recording import GlitchParameters, Recording, make_recording

#: Vicon segment name -> skeleton point
VICON_SEGMENTS: dict[str, str] = {
    "head": "head", "collar": "neck", "hip": "hip",
    "right_shoulder": "r_shoulder", "right_elbow": "r_elbow", "right_hand": "r_wrist",
    "left_shoulder": "l_shoulder", "left_elbow": "l_elbow", "left_hand": "l_wrist",
}


def read_vicon_csv(path: str | Path, params: GlitchParameters | None = None,
                   segments: dict[str, str] | None = None) -> Recording:
    """Read one Objects export into a :class:`Recording` (m, s), glitches detected and reported.

    Raises :class:`ConfigurationError` for a file that is not an Objects export or lacks a
    mapped segment (the message names what is wrong).
    """
    path = Path(path)
    mapping = segments or VICON_SEGMENTS
    try:
        text = path.read_text(encoding="utf-8-sig")
    except FileNotFoundError:
        raise ConfigurationError(f"recording {str(path)!r} does not exist") from None
    except UnicodeDecodeError:
        raise ConfigurationError(f"recording {str(path)!r} is not a UTF-8 text file") from None
    lines = text.splitlines()
    if len(lines) < 5 or lines[0].strip().strip(",") != "Objects":
        raise ConfigurationError(f"{path.name}: not a Vicon 'Objects' export (line 1 is {lines[0][:30]!r})")
    try:
        rate = float(lines[1].split(",")[0])
    except ValueError:
        raise ConfigurationError(f"{path.name}: line 2 must be the frame rate, got {lines[1][:30]!r}") from None
    if not rate > 0:
        raise ConfigurationError(f"{path.name}: frame rate must be > 0, got {rate}")
    header = lines[2].split(",")
    cols: dict[str, int] = {}
    for c, cell in enumerate(header):
        cell = cell.strip()
        if cell.startswith("Global Angle "):
            name = cell[len("Global Angle "):].split(":")[0].strip()
            cols[name] = c
    missing_segments = [s for s in mapping if s not in cols]
    if missing_segments:
        raise ConfigurationError(f"{path.name}: segments {missing_segments} not in the export (has {sorted(cols)})")
    rows: list[list[str]] = []
    for line in lines[5:]:
        if not line.strip():
            break  # the data block ends at the first empty line
        rows.append(line.split(","))
    N = len(rows)
    pts = np.full((N, N_POINTS, 3), np.nan)
    idx = {p: i for i, p in enumerate(POINTS)}
    for seg, point in mapping.items():
        c0 = cols[seg] + 3  # TX, TY, TZ follow RX, RY, RZ
        j = idx[point]
        for i, r in enumerate(rows):
            cells = r[c0:c0 + 3]
            if len(cells) == 3 and all(s.strip() for s in cells):
                try:
                    pts[i, j] = [float(s) for s in cells]
                except ValueError:
                    raise ConfigurationError(f"{path.name}: row {i + 6}: non-numeric position {cells}") from None
    pts *= 1e-3  # mm -> m
    return make_recording(pts, rate, f"vicon:{path}", params)
