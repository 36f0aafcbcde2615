"""meshcat viewer: the robot's link capsules, the workers as capsules, the predicted volumes as
translucent hulls coloured by model, the nominal path and the cell.

The IRB 140 URDF has no meshes, so every link is drawn as its safety capsule (a cylinder plus two
spheres), which is exactly the geometry the controller reasons about. Two modes:

- live (:class:`LiveViewer`, ``safe-traj run --view``): a meshcat server, updated while the run goes;
- replay (:func:`replay_run`, ``safe-traj view RUN_DIR``): a meshcat animation of a finished run
  folder; :func:`write_static_html` (``--html FILE``) records the same scene and animation into a
  self-contained HTML file (meshcat's JavaScript inlined, commands embedded as base64 msgpack),
  which any browser opens without a server.

Volumes are animated by visibility: each recorded snapshot gets its own hull objects, shown only
during its time slot.
"""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path
from typing import Any, Sequence

import meshcat
import meshcat.geometry as g
import meshcat.transformations as tf
import numpy as np
import umsgpack
from meshcat.animation import Animation
from scipy.spatial import ConvexHull, QhullError

from safe_traj.errors import ConfigurationError

MODEL_COLOURS = {"ragaglia": 0xFF8C00, "ragaglia_pos": 0x9370DB, "acc": 0xDC143C, "vel": 0x8B4513, "pos": 0xFF69B4,
                 "iso": 0x808080, "js": 0x6B8E23, "cartesian": 0x00CED1}
ROBOT_COLOUR = 0xE8A33D
HUMAN_COLOUR = 0x2E8B57
FPS = 25


# ============================================================================ geometry helpers
def capsule_transform(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """4x4 placing a y-axis meshcat cylinder of unit length between a and b (m), scaled along y."""
    d = np.asarray(b, float) - np.asarray(a, float)
    L = float(np.linalg.norm(d))
    T = np.eye(4)
    if L > 1e-9:
        y = d / L
        helper = np.array([1.0, 0, 0]) if abs(y[0]) < 0.9 else np.array([0, 0, 1.0])
        x = np.cross(y, helper)
        x /= np.linalg.norm(x)
        z = np.cross(x, y)
        T[:3, :3] = np.stack([x, y, z], axis=1)
    T[:3, 3] = 0.5 * (np.asarray(a) + np.asarray(b))
    S = np.diag([1.0, max(L, 1e-6), 1.0, 1.0])
    return T @ S


def hull_mesh(vertices: np.ndarray, radius: float, n_dirs: int = 14) -> g.TriangularMeshGeometry | None:
    """Triangle mesh of conv(vertices ⊕ sampled sphere of ``radius``) (a slightly inner
    approximation of the sphere-swept volume, for display only)."""
    V = np.asarray(vertices, float)
    if radius > 0:
        i = np.arange(n_dirs) + 0.5
        phi = np.arccos(1 - 2 * i / n_dirs)
        th = np.pi * (1 + 5**0.5) * i
        dirs = np.stack([np.cos(th) * np.sin(phi), np.sin(th) * np.sin(phi), np.cos(phi)], axis=1)
        V = (V[:, None, :] + radius * dirs[None, :, :]).reshape(-1, 3)
    try:
        h = ConvexHull(V)
    except QhullError:
        return None
    return g.TriangularMeshGeometry(V, h.simplices)


def _material(colour: int, opacity: float = 1.0) -> g.MeshLambertMaterial:
    return g.MeshLambertMaterial(color=colour, opacity=opacity, transparent=opacity < 1.0)


# ============================================================================ static recording window
class RecordingWindow:
    """Stands in for meshcat's ZMQ window: records every command; :meth:`static_html` packs them
    with meshcat's own viewer JavaScript into one self-contained page (no server needed)."""

    web_url = "(static recording, no server)"

    def __init__(self) -> None:
        self.commands: list[bytes] = []

    def send(self, command: Any) -> None:
        self.commands.append(umsgpack.packb(command.lower()))

    def static_html(self) -> str:
        js_path = Path(meshcat.__file__).parent / "viewer" / "dist" / "main.min.js"
        main_js = js_path.read_text()
        cmds = ",\n".join(f'"{base64.b64encode(c).decode()}"' for c in self.commands)
        return f"""<!DOCTYPE html>
<html>
<head><meta charset="utf-8"><title>safe-traj run</title>
<style>body {{ margin: 0; }} #meshcat-pane {{ width: 100vw; height: 100vh; overflow: hidden; }}</style>
</head>
<body>
<div id="meshcat-pane"></div>
<script>{main_js}</script>
<script>
var viewer = new MeshCat.Viewer(document.getElementById("meshcat-pane"));
var cmds = [{cmds}];
for (var i = 0; i < cmds.length; i++) {{
  var s = atob(cmds[i]);
  var b = new Uint8Array(s.length);
  for (var j = 0; j < s.length; j++) b[j] = s.charCodeAt(j);
  viewer.handle_command_bytearray(b);
}}
</script>
</body>
</html>
"""


def static_visualizer() -> meshcat.Visualizer:
    """A :class:`meshcat.Visualizer` whose commands are recorded (no server, no subprocess)."""
    return meshcat.Visualizer.view_into(RecordingWindow(), meshcat.path.Path(("meshcat",)))


# ============================================================================ scene drawing
def draw_static_scene(vis: Any, waypoints: np.ndarray, cell: dict[str, Any] | None, capsule_radii: Sequence[float],
                      n_humans: int) -> None:
    """Cell boxes, the nominal path, and one robot capsule / human capsule object each (unit length)."""
    vis["/Background"].set_property("top_color", [0.95, 0.95, 0.97])
    vis["/Background"].set_property("bottom_color", [0.75, 0.78, 0.82])
    # camera from the robot's side, looking across the cell (meshcat's camera frame is y-up)
    vis["/Cameras/default"].set_transform(tf.translation_matrix([0.7, 0.0, 0.4]))
    vis["/Cameras/default/rotated/<object>"].set_property("position", [1.0, 1.4, 2.6])
    wp = np.asarray(waypoints, float)
    vis["path"].set_object(g.Line(g.PointsGeometry(wp.T), g.LineBasicMaterial(color=0x1F4FFF, linewidth=3)))
    if cell:
        colours = {"rack": 0x8B8B83, "box": 0xFFD700, "table": 0xA0522D}
        for name in ("rack", "box", "table"):
            b = cell.get(name)
            if not b:
                continue
            vis["cell"][name].set_object(g.Box(list(b["size"])), _material(colours[name], 0.6))
            vis["cell"][name].set_transform(tf.translation_matrix(b["center"]))
        for i, p in enumerate(cell.get("pieces", [])):
            vis["cell"]["pieces"][str(i)].set_object(g.Box([0.04, 0.04, 0.04]), _material(0x32CD32))
            vis["cell"]["pieces"][str(i)].set_transform(tf.translation_matrix(np.asarray(p) - [0, 0, 0.02]))
    for l, r in enumerate(capsule_radii):
        _capsule_object(vis["robot"][f"link{l}"], float(r), ROBOT_COLOUR)
    for h in range(n_humans):
        for part, r in HUMAN_PARTS:
            _capsule_object(vis["humans"][f"h{h}"][part], r, HUMAN_COLOUR)


#: parts drawn for each worker: (name, radius m); thorax drawn as a capsule hip-neck
HUMAN_PARTS = (("head", 0.12), ("thorax", 0.15), ("r_upper_arm", 0.07), ("r_forearm", 0.07),
               ("l_upper_arm", 0.07), ("l_forearm", 0.07), ("shoulders", 0.07))
#: skeleton point indices (safe_traj.human.model.POINTS) of each drawn human capsule
HUMAN_SEGMENTS = {"head": (1, 0), "thorax": (2, 1), "r_upper_arm": (3, 4), "r_forearm": (4, 5),
                  "l_upper_arm": (6, 7), "l_forearm": (7, 8), "shoulders": (3, 6)}


def _capsule_object(node: Any, radius: float, colour: int) -> None:
    node["cyl"].set_object(g.Cylinder(1.0, radius), _material(colour))
    node["a"].set_object(g.Sphere(radius), _material(colour))
    node["b"].set_object(g.Sphere(radius), _material(colour))


def capsule_transforms(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return capsule_transform(a, b), tf.translation_matrix(a), tf.translation_matrix(b)


def set_capsule(node: Any, a: np.ndarray, b: np.ndarray) -> None:
    c, ta, tb = capsule_transforms(a, b)
    node["cyl"].set_transform(c)
    node["a"].set_transform(ta)
    node["b"].set_transform(tb)


def draw_volumes(node: Any, volumes: Sequence[dict[str, Any]]) -> None:
    for i, v in enumerate(volumes):
        mesh = hull_mesh(np.asarray(v["vertices"]), float(v["radius"]))
        if mesh is None:
            continue
        node[f"{v.get('model', 'v')}_{v.get('part', i)}_{i}"].set_object(
            mesh, _material(MODEL_COLOURS.get(v.get("model", ""), 0xFF8C00), 0.3))


# ============================================================================ replay of a run folder
def _read_run(run_dir: Path) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    from safe_traj.analysis.plots import read_ticks, read_volumes

    if not (run_dir / "ticks.csv").is_file() or not (run_dir / "volumes.json").is_file():
        raise ConfigurationError(f"{str(run_dir)!r} is not a run folder (ticks.csv / volumes.json missing)")
    return read_ticks(run_dir), read_volumes(run_dir)


def build_replay(vis: Any, run_dir: str | Path, max_frames: int = 300, max_snapshots: int = 60) -> Animation:
    """Draw a run folder into ``vis`` and return its animation (robot, workers, volume slots)."""
    from safe_traj.robot.model import RobotModel

    run_dir = Path(run_dir)
    cols, vj = _read_run(run_dir)
    model = RobotModel.irb140()
    data = model.create_data()
    n_h = len([k for k in cols if k.endswith("_head_x")])
    draw_static_scene(vis, np.asarray(vj["path"]["waypoints"]), vj.get("cell"), model.capsule_radii, n_h)
    T = cols["t"].size
    step = max(1, int(math.ceil(T / max_frames)))
    frames = list(range(0, T, step))
    anim = Animation(default_framerate=FPS)
    # volume snapshots: one group each, visible during its slot
    snaps = vj.get("snapshots", [])
    if len(snaps) > max_snapshots:
        snaps = snaps[:: int(math.ceil(len(snaps) / max_snapshots))]
    snap_t = np.array([s["t"] for s in snaps]) if snaps else np.zeros(0)
    for i, s in enumerate(snaps):
        draw_volumes(vis["volumes"][f"s{i}"], s["volumes"])
    ts = cols["t"]
    for fi, k in enumerate(frames):
        q = np.array([cols[f"q{j}"][k] for j in range(model.nq)])
        model.forward(data, q, np.zeros(model.nq))
        with anim.at_frame(vis, fi) as fr:
            for l in range(len(model.capsule_radii)):
                set_capsule(fr["robot"][f"link{l}"], data.r_a[l], data.r_b[l])
            for h in range(n_h):
                pts = np.array([[cols[f"h{h}_{p}_{c}"][k] for c in "xyz"] for p in _POINT_NAMES])
                for part, (i0, i1) in HUMAN_SEGMENTS.items():
                    set_capsule(fr["humans"][f"h{h}"][part], pts[i0], pts[i1])
            if snap_t.size:
                cur = int(np.searchsorted(snap_t, ts[k], side="right")) - 1
                for i in range(len(snaps)):
                    fr["volumes"][f"s{i}"].set_property("visible", "boolean", i == cur)
    return anim


_POINT_NAMES = ("head", "neck", "hip", "r_shoulder", "r_elbow", "r_wrist", "l_shoulder", "l_elbow", "l_wrist")


def write_static_html(run_dir: str | Path, out: str | Path, **kw: Any) -> Path:
    """Self-contained HTML replay of a run folder (atomic write)."""
    vis = static_visualizer()
    anim = build_replay(vis, run_dir, **kw)
    vis.set_animation(anim, play=True, repetitions=0)
    html = vis.window.static_html()
    from safe_traj.atomic_file import write_text_atomic

    return write_text_atomic(out, html)


def replay_run(run_dir: str | Path) -> meshcat.Visualizer:
    """Open a meshcat server and play the run folder as an animation."""
    vis = meshcat.Visualizer()
    anim = build_replay(vis, run_dir)
    vis.set_animation(anim, play=True, repetitions=0)
    return vis


# ============================================================================ live view
class LiveViewer:
    """Observer for :func:`~safe_traj.sim.loop.run_simulation` (``--view``)."""

    def __init__(self, scenario: Any, vis: Any | None = None) -> None:
        from safe_traj.robot.model import RobotModel

        self.vis = vis if vis is not None else meshcat.Visualizer()
        self.url = self.vis.url() if hasattr(self.vis, "url") else ""
        model = RobotModel.irb140()
        sd = scenario.to_dict()
        draw_static_scene(self.vis, scenario.task_path().waypoints, sd["cell"], model.capsule_radii, len(scenario.humans))
        self._vol_ids: tuple[int, ...] = ()

    def __call__(self, state: dict[str, Any]) -> None:
        model = state["model"]
        d = model.create_data()
        model.forward(d, state["q"], np.zeros(model.nq))
        for l in range(len(model.capsule_radii)):
            set_capsule(self.vis["robot"][f"link{l}"], d.r_a[l], d.r_b[l])
        for h, pts in enumerate(state["humans"]):
            for part, (i0, i1) in HUMAN_SEGMENTS.items():
                set_capsule(self.vis["humans"][f"h{h}"][part], pts[i0], pts[i1])
        ids = tuple(id(v) for v in state["volumes"])
        if ids != self._vol_ids:
            self._vol_ids = ids
            self.vis["volumes"].delete()
            draw_volumes(self.vis["volumes"], [{"vertices": v.vertices, "radius": v.radius, "model": v.model,
                                               "part": v.part} for v in state["volumes"]])


def run_dir_summary(run_dir: str | Path) -> dict[str, Any]:
    return json.loads((Path(run_dir) / "metrics.json").read_text())
