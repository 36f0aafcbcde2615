"""Reader for BVH skeleton animations via the maintained ``bvhio`` package (PyPI).

World joint positions per frame come from bvhio's hierarchy (``readAsHierarchy`` +
``loadPose``); they are mapped onto the skeleton points by joint name (:data:`BVH_JOINTS`, the
CMU / common naming, or a mapping given by the caller), scaled to metres (``unit_scale``, e.g.
0.01 for centimetres) and rotated from the file's up axis to z-up.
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

_UP = {  # file axes -> z-up world
    "z": np.eye(3),
    "y": np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]),  # y-up, z towards viewer
}


def read_bvh(path: str | Path, joints: dict[str, str | tuple[str, ...]] | None = None,
             unit_scale: float = 0.01, up_axis: str = "y",
             params: GlitchParameters | None = None) -> Recording:
    """Read a BVH file into a :class:`Recording` (m, s, z up), glitches detected and reported."""
    import bvhio  # optional dependency, imported when a BVH file is read

    path = Path(path)
    if not path.exists():
        raise ConfigurationError(f"recording {str(path)!r} does not exist")
    if up_axis not in _UP:
        raise ConfigurationError(f"up_axis must be 'y' or 'z', got {up_axis!r}")
    if not (np.isfinite(unit_scale) and unit_scale > 0):
        raise ConfigurationError(f"unit_scale must be > 0, got {unit_scale!r}")
    try:
        container = bvhio.readAsBvh(str(path))
        root = bvhio.readAsHierarchy(str(path))
    except Exception as exc:  # bvhio raises assorted exceptions on malformed files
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
    pts = (pts * unit_scale) @ _UP[up_axis].T
    mapping = ", ".join(f"{p}={chosen[p].Name}" for p in POINTS)
    return make_recording(pts, 1.0 / frame_time, f"bvh:{path} [{mapping}]", params)
