"""The out-of-bounds monitor's measurement-side check 5 (``innovation``, issue 14) with the fusion.

Claims checked against independent formulations:
- Table-1 bang-bang motion (every DOF at +-a_max, the fusion's worst case) seen by the paper rig
  (Kinect v1 + Xtion, 2 cm noise) through the Kalman fusion: over thousands of frames no frame
  is inconsistent and nothing is flagged (noise within its stated bound never flags);
- the allowance is the triangle inequality written out term by term (noise bound, the estimate's
  error bound, the speed bound times the frame-estimate gap), checked on hand-built frames;
- a throw at 3x Table 1 through the same fusion: the estimate-side checks (1-3) do NOT see it
  (saturation), check 5 does, on the tick its first inconsistent frame arrives;
- a single gross outlier (one point, one frame) flags with ``innovation_confirm = 1`` and not
  with 2 (mutant pair); two successive inconsistent frames of the point do flag with 2.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from safe_traj.errors import ConfigurationError
from safe_traj.human.fusion.kalman import FusionModel, FusionParams
from safe_traj.human.fusion.tracker import FrameObservation, HumanTracker
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import HumanModel
from safe_traj.human.occupancy.monitor import MonitorParams, OutOfBoundsMonitor, table1_point_speed_bound
from safe_traj.human.state import HumanEstimate
from safe_traj.sim.sensors import default_two_sensor_rig

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "fusion"))
from test_bounds_at_limits import bang_bang_motion  # noqa: E402  (the fusion tests' worst-case motion)

LIM = HumanLimits.ragaglia2018()
DT = 0.004
SIGMA = 0.02  # the paper rig's point noise std per coordinate (m)


def _monitor(confirm: int = 1, sigma: float | None = SIGMA, **kw) -> OutOfBoundsMonitor:
    return OutOfBoundsMonitor(MonitorParams(point_v_max=table1_point_speed_bound(LIM), innovation_sigma=sigma, limits=LIM,
                                            innovation_confirm=confirm, **kw))


def _fused_run(motion, duration: float, monitor: OutOfBoundsMonitor, seed: int = 10, sigma: float = SIGMA, **rig_kw):
    """Closed loop at the control rate: poll the rig, push, step the fusion, feed the monitor
    this tick's estimate and frames. Returns [(tick time, detections)] and the tracker."""
    tracker = HumanTracker(FusionModel(HumanModel(), LIM, FusionParams(point_noise_m=sigma), n_sensors=2))
    rig = default_two_sensor_rig(seed, noise_m=sigma, **rig_kw)
    out = []
    for k in range(int(round(duration / DT)) + 1):
        t = k * DT
        for fr in rig.poll(t, motion, None):
            tracker.push(fr)
        ests = tracker.step(t)
        out.append((t, monitor.update(ests, tracker.take_observations())))
    return out, tracker


#: the paper rig (Kinect v1 + Xtion: 2 cm, 30 Hz, 30 ms) and a motion-capture rig (0.5 mm, 120 Hz, 5 ms)
PAPER = dict(sigma=SIGMA)
MOCAP = dict(sigma=0.0005, rate_hz=120.0, latency_s=0.005)


@pytest.mark.parametrize("seed,rig", [(0, PAPER), (0, MOCAP), pytest.param(1, PAPER, marks=pytest.mark.slow),
                                      pytest.param(1, MOCAP, marks=pytest.mark.slow)])
def test_table1_bang_bang_never_flags(seed, rig) -> None:
    mon = _monitor(sigma=rig["sigma"])
    log, tracker = _fused_run(bang_bang_motion(seed), 6.0, mon, seed=seed + 10, **rig)
    assert mon.frames_checked > 300  # 2 sensors x 30 (120) Hz x 6 s frames, each 9 points + 3 channels
    assert tracker.diagnostics.frames_used >= mon.frames_checked
    assert mon.frames_inconsistent == 0
    assert not any(d for _, d in log)


def test_allowance_is_the_triangle_inequality_term_by_term() -> None:
    model = HumanModel()
    p = np.zeros(12)
    p[0] = 1.0
    e = HumanEstimate.from_joint_state(model, p, np.zeros(12), t=1.0)
    e = HumanEstimate(e.t, 0, e.p, e.pdot, e.pddot, e.dimensions, e.points, e.point_velocities, e.point_accelerations,
                      position_error_bound=np.linspace(0.05, 0.13, 9), velocity_error_bound=0.1)
    mon = _monitor()
    vbar = table1_point_speed_bound(LIM)
    gap = 0.01
    allow = 7.0 * SIGMA + np.linspace(0.05, 0.13, 9) + vbar * gap  # written out independently
    rng = np.random.default_rng(3)
    u = rng.normal(size=(9, 3))
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    for scale, flagged in ((0.999, False), (1.001, True)):
        pts = e.points + scale * allow[:, None] * u
        ex = mon.innovation_excess(pts, np.ones(9, bool), e.t - gap, e)
        assert np.all((ex > 1e-9) == flagged), (scale, ex)
    # untrusted and non-finite points are never evidence
    pts = e.points + 10.0 * u
    pts[0] = np.nan
    trusted = np.ones(9, bool)
    trusted[1] = False
    ex = mon.innovation_excess(pts, trusted, e.t, e)
    assert ex[0] == -math.inf and ex[1] == -math.inf and np.all(ex[2:] > 1.0)


def _outlier_frames(e: HumanEstimate, n_bad: int):
    """Frames at the estimate's time: exact points, except point 6 (right wrist) displaced by
    0.8 m in the first ``n_bad`` frames."""
    out = []
    for i in range(3):
        pts = np.array(e.points)
        if i < n_bad:
            pts[6] += [0.8, 0.0, 0.0]
        out.append(FrameObservation(0, i % 2, e.t, pts, np.ones(9, bool)))
    return out


@pytest.mark.parametrize("confirm,n_bad,expected", [(1, 1, True), (2, 1, False), (2, 2, True)])
def test_outlier_confirmation(confirm, n_bad, expected) -> None:
    model = HumanModel()
    p = np.zeros(12)
    p[0] = 1.0
    e = HumanEstimate.from_joint_state(model, p, np.zeros(12), t=0.5)
    mon = _monitor(confirm)
    dets = mon.update([e], _outlier_frames(e, n_bad))
    assert bool(dets) == expected
    if expected:
        assert dets[0].reasons == ("innovation",) and dets[0].t_frame == 0.5 and dets[0].excess > 0.3


def test_throw_through_the_fusion_is_seen_by_the_measurements_only() -> None:
    from safe_traj.sim.motion.throw import THROW_FACTOR, throw_motion
    from safe_traj.sim.scenario import HumanConfig

    motion = throw_motion(HumanConfig(behaviour="throw", start=(1.0, 0.15), t_start_s=0.1, jitter=False), LIM, "[test]")
    est_only = _monitor(sigma=None)  # checks 1-3 only: what the monitor had before (the mutant)
    both = _monitor(sigma=MOCAP["sigma"])
    log_e, _ = _fused_run(motion, 1.2, est_only, **MOCAP)
    log_b, _ = _fused_run(motion, 1.2, both, **MOCAP)
    assert THROW_FACTOR >= 2.0
    assert not any(d for _, d in log_e)  # the saturated estimate never proves the excess
    hits = [(t, d) for t, d in log_b if d]
    assert hits, "the throw is not detected from the measurements"
    t_det, dets = hits[0]
    assert "innovation" in dets[0].reasons
    # detected on the tick the first inconsistent frame arrives (confirm = 1): that frame was
    # captured at most one sensing latency + one tick before
    assert t_det - dets[0].t_frame <= MOCAP["latency_s"] + DT + 1e-9
    assert 0.66 < dets[0].t_frame < 0.85  # the throw's onset is at ~0.70 s (3x Table 1 joint rates)


def test_params_validation() -> None:
    with pytest.raises(ConfigurationError, match="innovation_sigma"):
        MonitorParams(innovation_sigma=0.02)  # no point_v_max
    with pytest.raises(ConfigurationError, match="innovation_confirm"):
        MonitorParams(point_v_max=2.0, innovation_sigma=0.02, innovation_confirm=0)
    with pytest.raises(ConfigurationError, match="innovation_k"):
        MonitorParams(point_v_max=2.0, innovation_sigma=0.02, innovation_k=-1.0)


def test_mutant_without_the_noise_allowance_false_alarms() -> None:
    """The no-false-alarm test can fail: with k = 1 (noise bound 1 sigma) the same Table-1 motion flags."""
    mon = _monitor(sigma=SIGMA, innovation_k=1.0)
    log, _ = _fused_run(bang_bang_motion(0), 2.0, mon, seed=10)
    assert mon.frames_inconsistent > 0 and any(d for _, d in log)
