"""The compiled fusion filter step (src/human/kalman.hpp via safe_traj.human.fusion.kalman_compiled)
against the numpy reference (safe_traj.human.fusion.kalman.predict / update): identical
measurement counts and states / covariances within 1e-12 over long random sequences of held
frames (stale, out-of-age, invalid channels, large angle innovations), nominal and off-nominal
steps, coasting, both re-use rules."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_traj.errors import InputError
from safe_traj.human.fusion import kalman_compiled
from safe_traj.human.fusion import kalman
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import N_DOF, HumanModel

pytestmark = pytest.mark.skipif(not kalman_compiled.AVAILABLE, reason="safe_traj._core is not built")


def _model(reuse: str, n_sensors: int) -> kalman.FusionModel:
    prm = kalman.FusionParams(dt=0.004, reuse=reuse, coast_after_s=0.02)
    return kalman.FusionModel(HumanModel(backend="reference"), HumanLimits.ragaglia2018(), prm, n_sensors=n_sensors)


def _same(a: kalman.TrackData, b: kalman.TrackData) -> None:
    np.testing.assert_allclose(a.S, b.S, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(a.P, b.P, rtol=1e-12, atol=1e-12)
    assert np.array_equal(a.z_reuse, b.z_reuse)
    assert np.array_equal(a.channel_last_valid, b.channel_last_valid)
    assert (a.t, a.oldest_valid, a.n_ticks, a.n_measurement_updates, a.last_update_t) == \
        (b.t, b.oldest_valid, b.n_ticks, b.n_measurement_updates, b.last_update_t)


@settings(max_examples=20, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["sawtooth", "once"]), st.integers(1, 3))
def test_filter_sequence_equals_reference(seed, reuse, n_sensors):
    rng = np.random.default_rng(seed)
    fm = _model(reuse, n_sensors)
    comp, ref = kalman.TrackData(fm), kalman.TrackData(fm)
    p0 = rng.uniform(-1, 1, N_DOF)
    for d in (comp, ref):
        kalman.initialise(fm, d, p0, fm.default_dimensions, 0.0)
    t = 0.0
    for _ in range(150):
        # a new frame for some sensors (held in both tracks alike)
        for i in range(n_sensors):
            if rng.random() < 0.3:
                z = np.concatenate([p0 + rng.normal(scale=0.05, size=N_DOF), fm.default_dimensions])
                if rng.random() < 0.1:
                    z[rng.integers(2, N_DOF)] += rng.choice([-1, 1]) * 2 * np.pi + 0.1  # wrapped innovation
                valid = rng.random(kalman.N_CHANNELS) < rng.choice([0.0, 0.5, 1.0])
                z_t = t - float(rng.choice([0.0, rng.uniform(0, 0.05), 1.0, -0.01]))
                for d in (comp, ref):
                    d.z[i], d.z_valid[i], d.z_t[i], d.z_reuse[i] = z, valid, z_t, 0
        t += 0.004 if rng.random() < 0.8 else float(rng.choice([0.0, rng.uniform(0.001, 0.1)]))
        kalman_compiled.predict(fm, comp, t)
        kalman.predict(fm, ref, t)
        _same(comp, ref)
        assert kalman_compiled.update(fm, comp, t) == kalman.update(fm, ref, t)
        _same(comp, ref)
    with pytest.raises(InputError):
        kalman_compiled.predict(fm, comp, t - 1.0)
