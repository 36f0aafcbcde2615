"""The compiled human kinematics (src/human/human_model.hpp) against the numpy reference of
safe_traj.human.model: frames, points, point Jacobians and point kinematics (incl. the J̇ṗ
drift) within 1e-12 on random configurations, dimensions and rates."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.human import kinematics_compiled
from safe_traj.human.model import N_DOF, HumanDimensions, HumanModel

pytestmark = pytest.mark.skipif(not kinematics_compiled.AVAILABLE, reason="safe_traj._core is not built")
TOL = 1e-12


def _pair(rng: np.random.Generator) -> tuple[HumanModel, HumanModel]:
    dims = HumanDimensions.from_stature(float(rng.uniform(1.4, 2.1)))
    if rng.random() < 0.5:
        dims = HumanDimensions(*rng.uniform(0.05, 1.5, 6))
    return HumanModel(dims, backend="compiled"), HumanModel(dims, backend="reference")


def _close(a, b) -> None:
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    np.testing.assert_allclose(a, b, rtol=0, atol=TOL)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 6))
def test_kinematics_equal_reference(seed, n):
    rng = np.random.default_rng(seed)
    comp, ref = _pair(rng)
    q = rng.uniform(-4, 4, (n, N_DOF))
    qd, qdd = rng.normal(size=(n, N_DOF)) * 3, rng.normal(size=(n, N_DOF)) * 30
    fc, fr = comp.frames(q), ref.frames(q)
    for a, b in ((fc.points, fr.points), (fc.axes, fr.axes), (fc.origins, fr.origins), (fc.R_torso, fr.R_torso)):
        _close(a, b)
    _close(comp.points(q[0]), ref.points(q[0]))
    _close(comp.point_jacobians(q), ref.point_jacobians(q))
    _close(comp.point_jacobians(q[0]), ref.point_jacobians(q[0]))
    for a, b in zip(comp.point_kinematics(q, qd, qdd), ref.point_kinematics(q, qd, qdd)):
        _close(a, b)
    for a, b in zip(comp.point_kinematics(q[0], qd[0]), ref.point_kinematics(q[0], qd[0])):
        _close(a, b)
    _close(comp._jacobians(fr), ref._jacobians(fr))  # the Jacobians of a given frames batch
    s1, s2 = comp.frames_single(q[0]), ref.frames_single(q[0])
    _close(s1.points, s2.points)
    _close(s1.axes, s2.axes)
    _close(s1.origins, s2.origins)


def test_validation_is_the_models():
    comp = HumanModel(backend="compiled")
    with pytest.raises(InputError):
        comp.points(np.full(N_DOF, np.nan))
    with pytest.raises(InputError):
        comp.point_jacobians(np.zeros(11))
    with pytest.raises(InputError):
        comp.point_kinematics(np.zeros(N_DOF), np.zeros((2, N_DOF)))
    with pytest.raises(ConfigurationError):
        HumanModel(backend="gpu")


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_inverse_kinematics_equals_reference(seed):
    """On FK points of random admissible-range configurations (plus noise) and on arbitrary
    point sets, the compiled IK returns the reference's joints and dimensions."""
    from safe_traj.human.model import inverse_kinematics

    rng = np.random.default_rng(seed)
    ref_model = HumanModel(backend="reference")
    q = np.zeros(N_DOF)
    q[:2] = rng.uniform(-2, 2, 2)
    q[2] = rng.uniform(-np.pi, np.pi)
    q[3] = rng.uniform(-0.3, 1.0)
    for i in (4, 8):
        q[i:i + 4] = [rng.uniform(-0.1, 2.7), rng.uniform(-0.8, 1.4), rng.uniform(-1.0, 1.0), rng.uniform(0.3, 3.1)]
    pts = ref_model.points(q) + rng.normal(scale=rng.choice([0.0, 0.01]), size=(9, 3))
    for P in (pts, rng.uniform(-1, 2, (9, 3))):
        try:
            want = inverse_kinematics(P, backend="reference")
        except (InputError, ConfigurationError) as exc:
            with pytest.raises(type(exc)):
                inverse_kinematics(P, backend="compiled")
            continue
        got = inverse_kinematics(P, backend="compiled")
        _close(got[0], want[0])
        _close(got[1].as_vector(), want[1].as_vector())


def test_inverse_kinematics_errors_are_the_references():
    from safe_traj.human.model import inverse_kinematics

    P = HumanModel().points(np.zeros(N_DOF))
    bad = P.copy()
    bad[6] = bad[3] + [0.0, 0.0, 0.1]  # shoulders vertically aligned: heading undefined
    for arg in (np.full((9, 3), np.nan), np.zeros((8, 3)), bad):
        with pytest.raises(InputError):
            inverse_kinematics(arg, backend="compiled")
