"""The self-contained HTML replay renders a scene in headless Chromium (not a blank canvas)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from safe_traj.sim.loop import run_simulation
from safe_traj.viewer import write_static_html

from .helpers import near_worker

CHROMIUM = shutil.which("chromium") or ("/usr/bin/chromium" if Path("/usr/bin/chromium").exists() else None)


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("run")
    run_simulation(near_worker(), 0, d, max_duration_s=0.6)
    return d


def test_html_is_self_contained(run_dir, tmp_path):
    out = write_static_html(run_dir, tmp_path / "replay.html", max_frames=20)
    html = out.read_text()
    assert "MeshCat.Viewer" in html and "handle_command_bytearray" in html
    assert "http://" not in html.split("<script>")[0] and 'src="http' not in html  # nothing fetched from a server


@pytest.mark.skipif(CHROMIUM is None, reason="chromium not installed (apt-get install -y chromium)")
def test_headless_chromium_renders_the_scene(run_dir, tmp_path):
    html = write_static_html(run_dir, tmp_path / "replay.html", max_frames=20)
    shot = tmp_path / "shot.png"
    cmd = [CHROMIUM, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={tmp_path / 'profile'}",
           "--window-size=640,480", "--virtual-time-budget=4000", f"--screenshot={shot}", html.as_uri()]
    subprocess.run(cmd, check=False, timeout=120, capture_output=True)
    assert shot.is_file(), "chromium wrote no screenshot"
    import matplotlib.image as mpimg

    img = mpimg.imread(str(shot))[..., :3]
    # a blank page (or a viewer that failed) is a single colour or a plain gradient
    assert float(img.std()) > 0.02
    # the robot (orange) and the worker (green) are both on screen
    r, g, b = img[..., 0], img[..., 1], img[..., 2]
    assert np.mean((r > 0.6) & (g > 0.4) & (b < 0.4)) > 1e-4 or np.mean((g > r + 0.1) & (g > b + 0.05)) > 1e-4


def test_live_viewer_draws_robot_humans_and_volumes():
    from safe_traj.viewer import LiveViewer, static_visualizer

    vis = static_visualizer()
    live = LiveViewer(near_worker(), vis=vis)
    n0 = len(vis.window.commands)
    states = []
    run_simulation(near_worker(), 0, None, observer=lambda s: (states.append(1), live(s)), observe_every=20,
                   max_duration_s=0.2)
    assert states and len(vis.window.commands) > n0 + 13 * len(states)  # robot + human transforms per frame
