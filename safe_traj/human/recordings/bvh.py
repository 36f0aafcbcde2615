"""Reader for BVH skeleton animations via the maintained ``bvhio`` package (PyPI).

World joint positions per frame come from bvhio's hierarchy (``readAsHierarchy`` +
``loadPose``); they are mapped onto the skeleton points by joint name (:data:`BVH_JOINTS`, the
CMU / common naming, or a mapping given by the caller), scaled to metres and rotated from the
file's up axis to z-up.

Structure first (:func:`check_structure`): before bvhio sees the file, the header is parsed
with bounded work (at most :data:`MAX_JOINTS` joints, balanced braces, known channel names),
and the MOTION block must hold exactly ``Frames`` lines of exactly the header's channel count
of finite numbers. A truncated or corrupt file is a one-line :class:`ConfigurationError`
naming what is wrong, never a hang or a partial recording.

Units. BVH has no unit field; the unit is read from the file's own geometry: the person's
arm (shoulder -> elbow -> wrist, median over frames) must be 0.35-0.95 m long, and of metres,
centimetres, millimetres and inches (:data:`UNITS`) exactly one scale puts it there (no two do:
their ratios exceed the range's 2.7). ``unit_scale`` (``--bvh-scale``) overrides the inference.
Either way the scaled skeleton must pass the segment-length check (:data:`SEGMENT_RANGES`, m):
a 1.9 mm forearm (metres read as centimetres) or a 19 m one is refused with the lengths found.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.human.model import N_POINTS, POINTS
from safe_traj.human.recordings.recording import GlitchParameters, Recording, make_recording

#: skeleton point -> candidate BVH joint names (first present wins)
BVH_JOINTS: dict[str, tuple[str, ...]] = {
    "head": ("Head", "head"),
    "neck": ("Neck", "LowerNeck", "neck", "Neck1"),
    "hip": ("Hips", "hip", "Hip", "pelvis"),
    "r_shoulder": ("RightArm", "RightShoulder", "rShldr", "RightUpArm"),
    "r_elbow": ("RightForeArm", "rForeArm", "RightElbow", "RightLowArm"),
    "r_wrist": ("RightHand", "rHand", "RightWrist"),
    "l_shoulder": ("LeftArm", "LeftShoulder", "lShldr", "LeftUpArm"),
    "l_elbow": ("LeftForeArm", "lForeArm", "LeftElbow", "LeftLowArm"),
    "l_wrist": ("LeftHand", "lHand", "LeftWrist"),
}

#: candidate units (name, metres per file unit) for the inference
UNITS: tuple[tuple[str, float], ...] = (("m", 1.0), ("cm", 0.01), ("mm", 0.001), ("inch", 0.0254))
#: plausible arm length (shoulder -> elbow -> wrist), m, for the unit inference
ARM_RANGE = (0.35, 0.95)
#: plausible segment lengths (m) of the scaled skeleton: (from point, to point) -> (min, max)
SEGMENT_RANGES: dict[tuple[str, str], tuple[float, float]] = {
    ("r_shoulder", "r_elbow"): (0.12, 0.55), ("r_elbow", "r_wrist"): (0.12, 0.55),
    ("l_shoulder", "l_elbow"): (0.12, 0.55), ("l_elbow", "l_wrist"): (0.12, 0.55),
    ("hip", "neck"): (0.2, 1.0),
}
#: bounded header work
MAX_JOINTS = 512
_CHANNELS = {"Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation"}

_UP = {  # file axes -> z-up world
    "z": np.eye(3),
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),  # y-up, z towards viewer
}


def check_structure(path: Path) -> tuple[int, float, int]:
    """Validate a BVH file's structure with bounded work (module docstring) and return
    ``(frames, frame_time s, channels per frame)``; :class:`ConfigurationError` otherwise."""
    name = path.name
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except UnicodeDecodeError:
        raise ConfigurationError(f"{name}: corrupt BVH (not UTF-8 text)") from None
    except OSError as exc:
        raise ConfigurationError(f"{name}: cannot read ({exc.strerror})") from None
    head, sep, motion = text.partition("MOTION")
    if not head.lstrip().startswith("HIERARCHY") or not sep:
        raise ConfigurationError(f"{name}: corrupt or truncated BVH (needs HIERARCHY ... MOTION; "
                                 f"{'no MOTION section' if not sep else 'no HIERARCHY'})")
    tokens = head.split()
    depth = joints = channels = 0
    i = 0
    while i < len(tokens):
        t = tokens[i]
        if t == "{":
            depth += 1
        elif t == "}":
            depth -= 1
            if depth < 0:
                raise ConfigurationError(f"{name}: corrupt BVH hierarchy (unbalanced braces)")
        elif t in ("ROOT", "JOINT"):
            joints += 1
            if joints > MAX_JOINTS:
                raise ConfigurationError(f"{name}: corrupt BVH hierarchy (more than {MAX_JOINTS} joints)")
        elif t == "CHANNELS":
            try:
                n = int(tokens[i + 1])
            except (IndexError, ValueError):
                raise ConfigurationError(f"{name}: corrupt BVH hierarchy (CHANNELS without a count)") from None
            names = tokens[i + 2:i + 2 + n]
            if not 0 < n <= 6 or len(names) != n or not set(names) <= _CHANNELS:
                raise ConfigurationError(f"{name}: corrupt BVH hierarchy (bad CHANNELS {n} {' '.join(names)})")
            channels += n
            i += 1 + n
        i += 1
    if depth != 0 or joints == 0:
        raise ConfigurationError(f"{name}: corrupt BVH hierarchy ({'unbalanced braces' if depth else 'no joints'})")
    lines = motion.strip().splitlines()
    try:
        n_frames = int(lines[0].split(":", 1)[1]) if lines[0].strip().startswith("Frames:") else -1
        frame_time = float(lines[1].split(":", 1)[1]) if lines[1].strip().startswith("Frame Time:") else -1.0
    except (IndexError, ValueError):
        n_frames, frame_time = -1, -1.0
    if n_frames < 1 or not (np.isfinite(frame_time) and frame_time > 0):
        raise ConfigurationError(f"{name}: corrupt BVH (MOTION needs 'Frames: N' >= 1 and 'Frame Time: dt' > 0)")
    data = [ln for ln in lines[2:] if ln.strip()]
    if len(data) != n_frames:
        raise ConfigurationError(f"{name}: truncated or corrupt BVH: header says {n_frames} frames, the file has "
                                 f"{len(data)} frame lines")
    for k, ln in enumerate(data):
        vals = ln.split()
        if len(vals) != channels:
            raise ConfigurationError(f"{name}: truncated or corrupt BVH: frame {k} has {len(vals)} values, "
                                     f"the hierarchy has {channels} channels")
    try:
        arr = np.array(" ".join(data).split(), dtype=np.float64)
    except ValueError:
        raise ConfigurationError(f"{name}: corrupt BVH: non-numeric value in the MOTION data") from None
    if not np.isfinite(arr).all():
        raise ConfigurationError(f"{name}: corrupt BVH: non-finite value in the MOTION data")
    return n_frames, frame_time, channels


def _lengths(pts: np.ndarray) -> dict[tuple[str, str], float]:
    idx = {p: i for i, p in enumerate(POINTS)}
    return {(a, b): float(np.median(np.linalg.norm(pts[:, idx[a]] - pts[:, idx[b]], axis=1)))
            for a, b in SEGMENT_RANGES}


def infer_unit_scale(raw: np.ndarray, name: str = "BVH") -> tuple[float, str]:
    """Metres per file unit from the skeleton's arm length (module docstring)."""
    L = _lengths(raw)
    arm = 0.5 * (L[("r_shoulder", "r_elbow")] + L[("r_elbow", "r_wrist")]
                 + L[("l_shoulder", "l_elbow")] + L[("l_elbow", "l_wrist")])
    fits = [(u, s) for u, s in UNITS if ARM_RANGE[0] <= arm * s <= ARM_RANGE[1]]
    if len(fits) != 1:
        raise ConfigurationError(
            f"{name}: cannot tell the BVH unit: the arm is {arm:.4g} file units long, which is "
            + (f"plausible in {', '.join(u for u, _ in fits)}" if fits else "not a person in m, cm, mm or inches")
            + "; give the scale (metres per file unit, --bvh-scale)")
    return fits[0][1], fits[0][0]


def check_segment_lengths(pts: np.ndarray, name: str = "BVH") -> None:
    """Refuse a scaled skeleton whose segments are not a person's (:data:`SEGMENT_RANGES`)."""
    bad = [f"{a}-{b} {1000 * v:.1f} mm" for (a, b), v in _lengths(pts).items()
           if not SEGMENT_RANGES[(a, b)][0] <= v <= SEGMENT_RANGES[(a, b)][1]]
    if bad:
        raise ConfigurationError(f"{name}: not a person's skeleton after scaling to metres ({', '.join(bad)}); "
                                 "check the unit (--bvh-scale, metres per file unit)")


def read_bvh(path: str | Path, joints: dict[str, str | tuple[str, ...]] | None = None,
             unit_scale: float | None = None, up_axis: str = "y",
             params: GlitchParameters | None = None) -> Recording:
    """Read a BVH file into a :class:`Recording` (m, s, z up), glitches detected and reported.

    ``unit_scale``: metres per file unit (None: inferred from the skeleton, module docstring)."""
    path = Path(path)
    if not path.exists():
        raise ConfigurationError(f"recording {str(path)!r} does not exist")
    if up_axis not in _UP:
        raise ConfigurationError(f"up_axis must be 'y' or 'z', got {up_axis!r}")
    if unit_scale is not None and not (np.isfinite(unit_scale) and unit_scale > 0):
        raise ConfigurationError(f"unit_scale (--bvh-scale) must be > 0 metres per file unit, got {unit_scale!r}")
    check_structure(path)
    import bvhio  # optional dependency, imported when a BVH file is read

    try:
        container = bvhio.readAsBvh(str(path))
        root = bvhio.readAsHierarchy(str(path))
    # bvhio's parser raises SyntaxError on a malformed file, OSError/UnicodeDecodeError when it cannot
    # read it, and ValueError/IndexError/KeyError/TypeError from its token and channel handling; only
    # its two calls are inside this try, so a bug of ours still propagates
    except (SyntaxError, OSError, ValueError, IndexError, KeyError, TypeError) as exc:
        raise ConfigurationError(f"{path.name}: not a readable BVH file ({exc})") from None
    by_name = {j.Name: j for j, _, _ in root.layout()}
    wanted = joints or BVH_JOINTS
    chosen: dict[str, object] = {}
    for point in POINTS:
        names = wanted.get(point, ())
        names = (names,) if isinstance(names, str) else tuple(names)
        hit = next((n for n in names if n in by_name), None)
        if hit is None:
            raise ConfigurationError(f"{path.name}: no joint for point {point!r} (tried {list(names)}; "
                                     f"file has {sorted(by_name)[:40]})")
        chosen[point] = by_name[hit]
    n = int(container.FrameCount)
    frame_time = float(container.FrameTime)
    if not frame_time > 0:
        raise ConfigurationError(f"{path.name}: Frame Time must be > 0, got {frame_time}")
    pts = np.empty((n, N_POINTS, 3))
    order = [chosen[p] for p in POINTS]
    for f in range(n):
        root.loadPose(f)
        for i, j in enumerate(order):
            w = j.PositionWorld
            pts[f, i] = (w.x, w.y, w.z)
    if unit_scale is None:
        unit_scale, unit = infer_unit_scale(pts, path.name)
    else:
        unit = f"{unit_scale:g} m per unit, given"
    pts = (pts * unit_scale) @ _UP[up_axis].T
    check_segment_lengths(pts, path.name)
    mapping = ", ".join(f"{p}={chosen[p].Name}" for p in POINTS)
    return make_recording(pts, 1.0 / frame_time, f"bvh:{path} [unit {unit}; {mapping}]", params)
