"""The joint-space models are checked under the preset's measurement-error floors δy, δẏ, as the
Cartesian models are (safe_traj.analysis.conformance.joint_estimate)."""

from __future__ import annotations

import numpy as np

from safe_traj.analysis.conformance import joint_estimate, median_dimensions
from safe_traj.human.estimation_offline import filter_recording
from safe_traj.human.model import HumanModel
from safe_traj.human.recordings import make_recording
from tests.analysis.test_fit_needed import _elbow_bang_bang


def test_joint_estimate_error_bounds_start_at_the_floors():
    rec = make_recording(_elbow_bang_bang(200), 100.0, "synthetic")
    tr = filter_recording(rec)
    model = HumanModel(median_dimensions(tr, tr.frame_usable()))
    k = int(np.flatnonzero(tr.frame_usable())[20])
    plain = joint_estimate(tr, k, model)
    floored = joint_estimate(tr, k, model, position_floor=0.006, velocity_floor=0.5)
    sig_p = tr.sigma * tr.position_std[k]
    assert np.all(sig_p < 0.006)  # the floor is what binds here
    residual = plain.position_error_bound - sig_p
    np.testing.assert_allclose(floored.position_error_bound, 0.006 + residual, atol=1e-12)
    assert np.all(floored.velocity_error_bound >= 0.5)
    np.testing.assert_array_equal(floored.p, plain.p)
