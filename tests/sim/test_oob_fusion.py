"""A person out of bounds in the closed loop WITH the Kalman fusion (issue 14, check 5 of
safe_traj.human.occupancy.monitor): the throw at 3x Table 1 seen through simulated sensors.

Claims: with a motion-capture rig (0.5 mm, 120 Hz) the measurement-side check detects every
throw (no onset undetected), the Γ_POS fallback then contains the person (0 uncontained ticks
after a detection) and the robot never moves into the person; with the paper rig (2 cm noise)
nothing is flagged (the excess stays within what the noise can explain: a sound check cannot
prove it), and the fusion's own error bounds still contain the person (0 uncontained ticks).
The monitor is independent of the containment check (metrics.OobDelayLog tests the true points).
"""

from __future__ import annotations

import pytest

from safe_traj.sim.loop import run_simulation
from safe_traj.sim.scenario import parse_scenario

from tests.sim.helpers import with_sensing
from tests.sim.test_oob_monitor import THROW


def _run(preset: str) -> dict:
    sc = with_sensing(parse_scenario(THROW, "<throw>"), mode="fusion", preset=preset)
    return run_simulation(sc, seed=0, max_duration_s=1.3).metrics


@pytest.mark.slow
def test_fused_throw_with_mocap_rig_is_detected_and_contained() -> None:
    m = _run("mocap")
    assert m["human_out_of_bounds_ticks"] > 0
    assert m["contacts_robot_moving"] == 0
    assert m["oob_onsets"] >= 1 and m["oob_onsets_undetected"] == 0 and m["oob_detections"] >= 1
    assert m["oob_fallback_ticks"] > 0 and m["oob_uncontained_after_detection_ticks"] == 0
    # from the true onset: the elbow's rate excess must exceed the two frames' noise bound
    assert max(m["oob_detection_delay_ticks"]) <= 40


@pytest.mark.slow
def test_fused_throw_with_paper_rig_is_not_provable_but_still_contained() -> None:
    m = _run("paper_rig")
    assert m["human_out_of_bounds_ticks"] > 0
    assert m["oob_detections"] == 0  # no false claim either way: 2 cm noise hides a 3x throw
    assert m["oob_uncontained_ticks"] == 0 and m["contacts_robot_moving"] == 0
