"""Replay of the real Vicon recordings (../shared/data/hrc-mocap) through simulated depth
sensors into the fusion: no divergence, the recordings' tracking glitches are rejected and
counted. Skips cleanly when the data is absent.

Recordings are read with ``safe_traj.human.recordings.read_recording``; its data-quality report
(``report.glitch``, the recordings' single-frame jumps) is the ground truth the gate is scored
against, and the motion reaches the simulated sensors through the replay hook
:func:`safe_traj.sim.motion.replay_from_recording`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from safe_traj.sim.motion import replay_from_recording
from safe_traj.sim.sensors import SensorRig, looking_at
from safe_traj.human.fusion.kalman import FusionModel, FusionParams
from safe_traj.human.fusion.tracker import HumanTracker
from safe_traj.human.limits import DofBounds, HumanLimits
from safe_traj.human.model import DOF_NAMES, HumanModel
from safe_traj.human.recordings import read_recording

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "hrc-mocap"


def _load(rel: str):
    """times (T,) s, points (T, 9, 3) m (NaN where missing, glitched samples raw) and the
    recording's own glitch mask (T, 9) from ``safe_traj.human.recordings``."""
    path = DATA / rel
    if not path.is_file():
        pytest.skip(f"recordings not available ({path})")
    rec = read_recording(path)
    return rec.times, rec.points, rec.report.glitch


def _physiological_limits() -> HumanLimits:
    """Real motion far exceeds Table 1 (and the Vicon skeleton does not follow the model's
    eq. 34 conventions), so the replay uses wide limits: the test is about fusion, not limits."""
    lin = DofBounds(-math.inf, math.inf, -2.5, 2.5, -10.0, 10.0)
    w, a = 4 * math.pi, 150.0  # rad/s, rad/s^2
    ang = DofBounds(-math.pi, math.pi, -w, w, -a, a)
    elbow = DofBounds(0.0, math.pi, -w, w, -a, a)  # the interior elbow angle stays in [0, pi]
    th = DofBounds(-math.pi, math.pi, -w, w, -a, a, periodic=True)
    rho = DofBounds(-math.pi / 2, math.pi / 2, -w, w, -a, a)
    arms = {n: (elbow if n.endswith("4") else ang) for n in DOF_NAMES[4:]}
    return HumanLimits(x=lin, y=lin, theta=th, rho=rho, **arms, coupled_shoulder=False)


def _replay(rel: str, first: int, last: int):
    times, pts, glitch = _load(rel)
    times, pts, glitch = times[first:last] - times[first], pts[first:last], glitch[first:last]
    hip0 = pts[np.isfinite(pts[:, 2, 0])][0, 2]
    motion = replay_from_recording((times, pts), offset=np.array([1.5, 0.0, 0.95]) - hip0)
    c = (1.5, 0.0, 1.2)
    wide = dict(fov_h=2.5, fov_v=2.5, range_max=10.0, noise_m=0.01)
    # sensor 0 samples every recorded frame (100 Hz, phase 0), sensor 1 at 30 Hz in between
    rig = SensorRig([looking_at((4.5, -1.0, 2.0), c, rate_hz=100.0, phase_s=0.0, **wide),
                     looking_at((1.5, 3.5, 2.0), c, rate_hz=30.0, phase_s=0.005, **wide)], seed=0)
    params = FusionParams(process_sigma_angular=(1.0, 1.0, 20.0, 200.0), process_sigma_linear=(1.0, 1.0, 5.0, 50.0),
                          point_noise_m=0.01)
    tracker = HumanTracker(FusionModel(HumanModel(), _physiological_limits(), params, n_sensors=2))
    dg = tracker.diagnostics
    out = dict(glitch_frames=0, glitch_gated=0, clean_frames=0, clean_gated=0, err=[], inside=[])
    for k in range(int(times[-1] / 0.004)):
        t = k * 0.004
        for fr in rig.poll(t, motion):
            before = dg.glitch_frames
            tracker.push(fr)
            if fr.sensor_id == 0:
                idx = int(round(fr.timestamp * 100))
                hit = dg.glitch_frames > before
                if glitch[idx].any():
                    out["glitch_frames"] += 1
                    out["glitch_gated"] += int(hit)
                else:
                    out["clean_frames"] += 1
                    out["clean_gated"] += int(hit)
        ests = tracker.step(t)
        assert len(ests) == 1
        e = ests[0]
        assert np.all(np.isfinite(e.points)) and np.all(np.isfinite(e.point_velocities))
        assert np.all(np.isfinite(e.position_error_bound)) and np.all(np.isfinite(e.velocity_error_bound))
        if t > 1.0:
            i = int(t * 100)
            truth = motion.points(t)
            ok = np.isfinite(truth).all(axis=1) & ~glitch[max(i - 1, 0) : i + 2].any(axis=0)
            d = np.linalg.norm(e.points - truth, axis=1)
            out["err"].append(d[ok])
            out["inside"].append(d[ok] <= np.broadcast_to(e.position_error_bound, (9,))[ok])
    out["err"] = np.concatenate(out["err"])
    out["inside"] = np.concatenate(out["inside"])
    out["diagnostics"] = dg
    return out


#: (recording, first frame, last frame, max fraction of glitch-free sensor-0 frames with a gated
#: point, max 99th-percentile error m). The joint-level observation of Ragaglia eqs. (45)-(46) needs
#: complete point sets for the IK: while the right shoulder is occluded (CollaborativeHammering/1,
#: ~1 s with head and right arm also lost) heading and torso are not measured, the prediction coasts
#: and returning points are gated until re-acquisition, hence the looser limits for that window.
CASES = [
    ("HumanRobotHandover/2.csv", 400, 900, 0.05, 0.25),  # ~8 cm elbow glitches (458, 520-524, 791, 806)
    ("CollaborativeHammering/0.csv", 1200, 1700, 0.05, 0.40),  # a hip glitch at frame 1478
    ("CollaborativeHammering/1.csv", 100, 700, 0.50, 1.00),  # hip/shoulder/elbow glitches, long occlusions
    ("CollaborativeLifting/0.csv", 0, 600, 0.10, 0.40),
]


@pytest.mark.parametrize("rel,first,last,max_false,max_p99", CASES)
def test_replay_no_divergence_glitches_rejected(rel, first, last, max_false, max_p99):
    r = _replay(rel, first, last)
    # no divergence: finite everywhere (asserted per tick), near the recorded skeleton, and the
    # recorded points inside the stated bounds
    assert np.median(r["err"]) < 0.10
    assert np.percentile(r["err"], 99) < max_p99
    assert r["inside"].mean() >= 0.99
    # glitches are rejected and counted (the counter is the tracker's diagnostics.glitch_frames)
    if r["glitch_frames"]:
        assert r["glitch_gated"] >= 0.8 * r["glitch_frames"], r
    assert r["clean_gated"] <= max_false * r["clean_frames"], r


def test_recordings_contain_the_glitches_the_replay_checks():
    """The glitch detector finds the documented single-frame jumps (so the test above is not vacuous)."""
    n = 0
    for rel, first, last, _, _ in CASES:
        n += int(_load(rel)[2][first:last].any(axis=1).sum())
    assert n >= 5
