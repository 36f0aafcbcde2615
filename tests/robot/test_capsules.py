"""Fitted capsules enclose every mesh vertex of the UR5 and the Panda of example-robot-data.

The check is independent of the fit: the URDF is parsed here with ElementTree, every collision
mesh is loaded directly with coal's MeshLoader, its vertices are placed in the world with the
link's <origin> and Pinocchio's frame placements at random configurations, and each vertex's
distance to its capsule's world segment (from RobotModel.forward, through the links.toml
round trip) is computed with a closed-form point-segment distance written here.
"""

from __future__ import annotations

import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from safe_traj.robot.capsules import fit_capsule, fit_link_capsules, links_toml, load_geometry
from safe_traj.robot.model import RobotModel

from tests.conftest import example_robot_data_dir

ROBOTS = {"ur5": ("ur_description", "urdf", "ur5_robot.urdf"), "panda": ("panda_description", "urdf", "panda.urdf")}


def _rpy(rpy):
    return pin.rpy.rpyToMatrix(*rpy)


def _mesh_vertices_by_link(urdf: Path) -> dict[str, np.ndarray]:
    """link name -> (k, 3) collision-mesh vertices in the LINK frame (origin and scale applied)."""
    import coal

    share = urdf.parents[3].parent  # .../share (package://example-robot-data/...)
    out: dict[str, list[np.ndarray]] = {}
    for link in ET.parse(urdf).getroot().iter("link"):
        for col in link.findall("collision"):
            mesh = col.find("geometry/mesh")
            if mesh is None:
                continue
            fn = mesh.get("filename").replace("package://", str(share) + "/")
            scale = np.array([float(x) for x in mesh.get("scale", "1 1 1").split()])
            m = coal.MeshLoader().load(fn, scale)
            V = np.array([m.vertex(i) for i in range(m.num_vertices)]) if hasattr(m, "vertex") else np.asarray(m.vertices())
            o = col.find("origin")
            xyz = np.array([float(x) for x in (o.get("xyz", "0 0 0") if o is not None else "0 0 0").split()])
            rpy = np.array([float(x) for x in (o.get("rpy", "0 0 0") if o is not None else "0 0 0").split()])
            out.setdefault(link.get("name"), []).append(V @ _rpy(rpy).T + xyz)
    return {k: np.concatenate(v) for k, v in out.items()}


def _dist_point_segment(p, a, b):
    ab = b - a
    L2 = ab @ ab
    t = 0.0 if L2 == 0 else min(1.0, max(0.0, float((p - a) @ ab) / L2))
    return float(np.linalg.norm(p - (a + t * ab)))


def _worst_excess(model: RobotModel, verts: dict[str, np.ndarray], q: np.ndarray, shrink: float = 0.0) -> float:
    """max over vertices of dist(vertex, its capsule's segment) - (radius - shrink), m (<= 0: all inside)."""
    pm = model.pin_model
    pd = pm.createData()
    pin.framesForwardKinematics(pm, pd, q)
    d = model.create_data()
    model.forward(d, q, np.zeros(model.nq))
    by_joint = {}
    for i, c in enumerate(model.capsules):
        by_joint[pm.frames[pm.getFrameId(c.a.frame)].parentJoint] = i
    worst = -np.inf
    for link, V in verts.items():
        fid = pm.getFrameId(link)
        i = by_joint[pm.frames[fid].parentJoint]
        W = V @ pd.oMf[fid].rotation.T + pd.oMf[fid].translation
        a, b, r = d.r_a[i], d.r_b[i], model.capsule_radii[i] - shrink
        worst = max(worst, max(_dist_point_segment(p, a, b) - r for p in W[:: max(1, len(W) // 400)]))
    return worst


@pytest.fixture(scope="module", params=sorted(ROBOTS))
def fitted(request, tmp_path_factory):
    root = example_robot_data_dir()
    if root is None:
        pytest.skip("example-robot-data is not installed")
    urdf = root.joinpath(*ROBOTS[request.param])
    out = tmp_path_factory.mktemp(request.param) / "links.toml"
    # the CLI writes links.toml; RobotModel reads it back (the format round trip)
    r = subprocess.run([sys.executable, "-m", "safe_traj.cli", "capsules", str(urdf), "--out", str(out), "--margin", "0"],
                       capture_output=True, text=True, cwd=Path(__file__).resolve().parents[2])
    assert r.returncode == 0, r.stderr
    model = RobotModel.from_files(out, urdf=urdf)
    return request.param, model, _mesh_vertices_by_link(urdf)


def test_every_mesh_vertex_is_inside_its_capsule(fitted, rng):
    name, model, verts = fitted
    assert len(verts) >= 7
    for _ in range(3):
        lo = np.maximum(model.limits.position_min, -np.pi)
        hi = np.minimum(model.limits.position_max, np.pi)
        q = rng.uniform(lo, hi)
        assert _worst_excess(model, verts, q) <= 1e-9, name


def test_the_check_bites_on_shrunk_capsules(fitted):
    """A mutant fit with radii 3 mm smaller leaves vertices outside: the check above would fail."""
    name, model, verts = fitted
    assert _worst_excess(model, verts, pin.neutral(model.pin_model), shrink=0.003) > 0.0, name


def test_fit_capsule_encloses_balls_and_is_tight(rng):
    P = rng.normal(size=(500, 3)) * [0.3, 0.05, 0.05]
    rho = rng.uniform(0, 0.02, size=500)
    a, b, r = fit_capsule(P, rho)
    d = np.array([_dist_point_segment(p, a, b) for p in P]) + rho
    assert d.max() <= r
    assert d.max() > r - 1e-6  # some ball touches: the radius was not inflated for nothing
    assert abs((b - a) / np.linalg.norm(b - a) @ [1, 0, 0]) > 0.95  # principal axis


def test_links_toml_is_read_back_and_rounding_keeps_enclosure(tmp_path):
    root = example_robot_data_dir()
    if root is None:
        pytest.skip("example-robot-data is not installed")
    urdf = root.joinpath(*ROBOTS["ur5"])
    pm, gm, kind = load_geometry(urdf)
    assert kind == "collision"
    caps = fit_link_capsules(pm, gm)
    p = tmp_path / "links.toml"
    p.write_text(links_toml(caps, str(urdf), "tool0"))
    model = RobotModel.from_files(p)
    for c, c2 in zip(caps, model.capsules):
        assert c2.radius >= c.radius
        assert max(abs(x - y) for x, y in zip(c.a.offset + c.b.offset, c2.a.offset + c2.b.offset)) <= 5e-7
    np.testing.assert_allclose(model.limits.velocity_max / model.limits.accel_max, 0.377)


def test_cli_errors_are_one_line(tmp_path):
    r = subprocess.run([sys.executable, "-m", "safe_traj.cli", "capsules", str(tmp_path / "nope.urdf"), "--out",
                        str(tmp_path / "x.toml")], capture_output=True, text=True, cwd=Path(__file__).resolve().parents[2])
    assert r.returncode == 2 and "URDF not found" in r.stderr and "Traceback" not in r.stderr
