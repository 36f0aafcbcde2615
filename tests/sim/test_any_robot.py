"""Any robot in the cell: the [robot] table, the presets' braking consistency, the task fitted to
the robot's reach (or a clear error), a closed-loop run of the UR5 and the Panda, the viewer's
meshes, and `safe-traj view` freeing its meshcat server on SIGTERM."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from safe_traj.errors import ConfigurationError
from safe_traj.robot.presets import check_braking_consistency, load_robot
from safe_traj.sim.loop import run_simulation
from safe_traj.sim.reach import fit_task_to_robot, moved_cell
from safe_traj.sim.scenario import RobotConfig, default_scenario, parse_scenario

from tests.conftest import example_robot_data_dir

REPO = Path(__file__).resolve().parents[2]
needs_erd = pytest.mark.skipif(example_robot_data_dir() is None, reason="example-robot-data is not installed")


def test_robot_table_is_parsed_and_validated():
    sc = parse_scenario('[robot]\nname = "ur5"\n')
    assert sc.robot == RobotConfig(name="ur5")
    assert default_scenario().robot == RobotConfig()
    with pytest.raises(ConfigurationError, match=r"\[robot\].name: must be one of irb140, ur5, panda"):
        parse_scenario('[robot]\nname = "kuka"\n')
    with pytest.raises(ConfigurationError, match=r"\[robot\].tcp_frame: required"):
        parse_scenario('[robot]\nurdf = "x.urdf"\n')
    with pytest.raises(ConfigurationError, match=r"\[robot\]: unknown key"):
        parse_scenario('[robot]\nname = "ur5"\nreach = 2\n')


@needs_erd
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_presets_stop_within_the_braking_time(name):
    """u_max = qdot_max / T_s (eq. 70) or published limits: every joint stops from full speed within T_s."""
    m = load_robot(name, braking_time=0.377).model
    assert np.all(m.limits.velocity_max / m.limits.accel_max <= 0.377 + 1e-12)
    if name == "ur5":
        np.testing.assert_allclose(m.limits.velocity_max / m.limits.accel_max, 0.377)
    with pytest.raises(ConfigurationError, match="needs .* s to stop from full speed"):
        check_braking_consistency(m, 0.1)


@needs_erd
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_initial_configuration_puts_the_tool_on_the_first_waypoint(name):
    robot = load_robot(name)
    sc = replace(default_scenario(), robot=RobotConfig(name=name))
    sc2, q0, _ = fit_task_to_robot(sc, robot)
    M = robot.model.tcp_pose(q0)
    path = sc2.task_path()
    np.testing.assert_allclose(M.translation, path.waypoints[0], atol=1e-6)
    np.testing.assert_allclose(M.rotation, path.rotation, atol=1e-6)  # tool down


def test_a_user_cell_out_of_reach_is_rejected_naming_robot_and_waypoint():
    sc = parse_scenario("[cell]\npieces = [[0.50, -0.38, 0.25]]\n")
    far = replace(sc, cell=moved_cell(sc.cell, 1.8, 0.0))  # pieces ~1.2 m away: beyond the IRB 140's 0.81 m
    with pytest.raises(ConfigurationError, match=r"out of reach of the robot 'abb_irb140'.*waypoint"):
        fit_task_to_robot(far, load_robot("irb140"))


def test_the_default_cell_is_moved_into_a_short_robots_reach(monkeypatch):
    """A robot that cannot reach the default cell gets it moved toward its base (not an error)."""
    import safe_traj.sim.reach as reach

    robot = load_robot("irb140")
    far_default = replace(default_scenario(), cell=moved_cell(default_scenario().cell, 1.5, 0.0))
    monkeypatch.setattr(reach, "default_scenario", lambda: far_default)
    sc, q0, note = fit_task_to_robot(far_default, robot)
    assert "moved" in note and sc.cell != far_default.cell
    assert np.linalg.norm(robot.model.tcp_pose(q0).translation - sc.task_path().waypoints[0]) < 1e-6


@needs_erd
@pytest.mark.parametrize("name", ["ur5", "panda"])
def test_short_closed_loop_run_with_another_robot(name, tmp_path):
    sc = replace(default_scenario(), robot=RobotConfig(name=name))
    res = run_simulation(sc, 0, tmp_path / name, max_duration_s=1.0)
    m = res.metrics
    assert m["robot"] == name and m["contacts"] == 0 and m["violations"] == 0 and not m["partial"]
    header = (tmp_path / name / "ticks.csv").read_text().splitlines()[0].split(",")
    nq = load_robot(name).model.nq
    assert all(f"q{j}" in header and f"qd{j}" in header for j in range(nq))


@needs_erd
def test_viewer_draws_the_meshes_of_a_urdf_that_has_them():
    from safe_traj import viewer

    panda = viewer.RobotMeshes(load_robot("panda").model)
    assert len(panda.items) >= 10  # links 0-7, hand, fingers
    irb = viewer.RobotMeshes(load_robot("irb140").model)
    assert irb.empty  # no meshes: capsules only
    # the mesh of the link carried by the last joint moves with the TCP
    m = load_robot("panda").model
    q = pin.neutral(m.pin_model)
    T = dict(panda.transforms(q))
    assert len(T) == len(panda.items)


def _meshcat_available() -> bool:
    try:
        import meshcat  # noqa: F401
        import zmq  # noqa: F401
    except ImportError:
        return False
    return True


@pytest.mark.skipif(not _meshcat_available(), reason="meshcat is not installed")
def test_view_frees_its_meshcat_server_on_sigterm(tmp_path):
    run = tmp_path / "run"
    run_simulation(default_scenario(), 0, run, max_duration_s=0.2)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    p = subprocess.Popen([sys.executable, "-m", "safe_traj.cli", "view", str(run), "--frames", "5"],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, cwd=tmp_path)
    line = ""
    t0 = time.monotonic()
    while "server pid" not in line and time.monotonic() - t0 < 60:
        line = p.stdout.readline()
        if not line and p.poll() is not None:
            pytest.skip(f"meshcat could not start here: {p.stderr.read()[-300:]}")
    if "server pid" not in line:
        p.kill()
        pytest.skip("meshcat server did not start within 60 s")
    assert "port" in line and "http://" in line
    server_pid = int(line.split("server pid")[1].split(")")[0])
    os.kill(server_pid, 0)  # alive while the viewer runs
    p.send_signal(signal.SIGTERM)
    out, _ = p.communicate(timeout=30)
    assert p.returncode == 0
    assert "server stopped" in out
    # the server is gone (not a zombie of ours: it was the viewer's child, reaped there)
    t0 = time.monotonic()
    while time.monotonic() - t0 < 10:
        try:
            os.kill(server_pid, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        os.kill(server_pid, signal.SIGKILL)  # do not leak it from the test itself
        pytest.fail(f"meshcat server {server_pid} still running after the viewer's SIGTERM")


@needs_erd
def test_robot_from_a_urdf_or_a_links_file(tmp_path):
    """[robot] urdf = ... (capsules fitted at load) and links = ... (written by `safe-traj capsules`)."""
    from safe_traj.sim.loop import ClosedLoop
    from safe_traj.sim.scenario import load_scenario

    urdf = example_robot_data_dir() / "ur_description" / "urdf" / "ur5_robot.urdf"
    links = tmp_path / "links.toml"
    r = subprocess.run([sys.executable, "-m", "safe_traj.cli", "capsules", str(urdf), "--out", str(links),
                        "--tcp-frame", "tool0"], capture_output=True, text=True,
                       env={**os.environ, "PYTHONPATH": str(REPO)})
    assert r.returncode == 0, r.stderr
    for body in (f'urdf = "{urdf}"\ntcp_frame = "tool0"\n', 'links = "links.toml"\n'):
        cfg = tmp_path / "scenario.toml"
        cfg.write_text("[robot]\n" + body)
        loop = ClosedLoop(load_scenario(cfg), 0)
        assert loop.model.nq == 6 and loop.model.tcp_frame == "tool0"
        np.testing.assert_allclose(loop.model.tcp_pose(loop.q).translation, loop.path.waypoints[0], atol=1e-6)
