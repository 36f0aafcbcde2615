"""HumanLimits: Table 1 preset, eq. (34) coupling in radians, admissibility and projection."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_traj.errors import ConfigurationError
from safe_traj.human.limits import (
    DofBounds, HumanLimits, alpha2_range, alpha3_range, shoulder_interval_bounds,
)
from safe_traj.human.model import N_DOF, HumanDof, R1, R2, R3, R4, RHO, THETA, X

LIM = HumanLimits.ragaglia2018()


def test_table1_values() -> None:
    a = LIM.arrays()
    assert a["vel_min"][X] == 0.0 and a["vel_max"][X] == 0.8 and a["acc_max"][X] == 0.1
    assert LIM.theta.vel_max == pytest.approx(np.pi / 4) and LIM.theta.acc_max == pytest.approx(np.pi / 8)
    assert LIM.theta.periodic
    assert (LIM.rho.pos_min, LIM.rho.pos_max) == pytest.approx((-np.pi / 6, np.pi / 2))
    assert (LIM.r1.pos_min, LIM.r1.pos_max) == pytest.approx((-np.pi / 20, 8 * np.pi / 9))
    assert (LIM.l4.pos_min, LIM.l4.pos_max) == pytest.approx((np.pi / 9, np.pi))
    assert LIM.l4.vel_max == pytest.approx(3 * np.pi / 10) and LIM.l4.acc_max == pytest.approx(3 * np.pi / 20)
    assert LIM[HumanDof.R2] is LIM.r2
    assert all(v.shape == (N_DOF,) for v in a.values())
    assert HumanLimits.ragaglia2018(backward_speed=0.5).x.vel_min == -0.5


def test_eq34_in_radians_matches_degrees() -> None:
    rng = np.random.default_rng(0)
    a1d, a2d = rng.uniform(-9, 160, 100), rng.uniform(-50, 160, 100)
    lo2, hi2 = alpha2_range(np.deg2rad(a1d))
    assert np.allclose(np.rad2deg(lo2), -43 + a1d / 3) and np.allclose(np.rad2deg(hi2), 153 - a1d / 6)
    lo3, hi3 = alpha3_range(np.deg2rad(a1d), np.deg2rad(a2d))
    assert np.allclose(np.rad2deg(lo3), -90 + 7 * a1d / 9 - a2d / 9 + 2 * a1d * a2d / 810)
    assert np.allclose(np.rad2deg(hi3), 60 + 4 * a1d / 9 - 5 * a2d / 9 + 5 * a1d * a2d / 810)


@settings(max_examples=200, deadline=None)
@given(st.floats(-np.pi / 20, 8 * np.pi / 9), st.floats(0, 1), st.floats(0, 1))
def test_box_bounds_contain_the_coupled_region(a1: float, u2: float, u3: float) -> None:
    lo2, hi2 = alpha2_range(a1)
    a2 = lo2 + u2 * (hi2 - lo2)
    lo3, hi3 = alpha3_range(a1, a2)
    assert lo3 <= hi3  # eq. (34c) never empty on the (34a, 34b) region
    a3 = lo3 + u3 * (hi3 - lo3)
    assert LIM.r2.pos_min - 1e-9 <= a2 <= LIM.r2.pos_max + 1e-9
    assert LIM.r3.pos_min - 1e-9 <= a3 <= LIM.r3.pos_max + 1e-9


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-np.pi / 20, 8 * np.pi / 9), min_size=3, max_size=3),
       st.lists(st.floats(-1.0, 3.0), min_size=3, max_size=3))
def test_shoulder_interval_bounds_are_outer(a1s: list[float], a2s: list[float]) -> None:
    a1_lo, a1_hi = min(a1s[:2]), max(a1s[:2])
    a2_lo, a2_hi = min(a2s[:2]), max(a2s[:2])
    (m2, M2), (m3, M3) = shoulder_interval_bounds(a1_lo, a1_hi, a2_lo, a2_hi)
    a1 = np.clip(a1s[2], a1_lo, a1_hi)
    a2 = np.clip(a2s[2], a2_lo, a2_hi)
    lo2, hi2 = alpha2_range(a1)
    lo3, hi3 = alpha3_range(a1, a2)
    assert m2 <= lo2 + 1e-12 and hi2 <= M2 + 1e-12
    assert m3 <= lo3 + 1e-12 and hi3 <= M3 + 1e-12


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=N_DOF, max_size=N_DOF))
def test_projection_is_admissible_and_idempotent(values: list[float]) -> None:
    p = np.array(values)
    q = LIM.project_admissible(p)
    assert LIM.is_admissible(q)
    assert np.allclose(LIM.project_admissible(q), q)
    assert -np.pi <= q[THETA] < np.pi


def test_is_admissible_detects_coupled_violation() -> None:
    p = np.zeros(N_DOF)
    p[[R4, 11]] = np.pi
    assert LIM.is_admissible(p)
    p[R1] = np.deg2rad(150)
    p[R2] = np.deg2rad(-30)  # (34b) lower bound at 150 deg is 7 deg
    assert LIM.rho.pos_min <= p[RHO] and LIM.is_admissible(p) is False
    ok = np.zeros(N_DOF)
    ok[[R4, 11]] = np.pi
    assert list(LIM.is_admissible(np.stack([ok, p]))) == [True, False]
    ok[11] = 0.0  # elbow below 20 deg
    assert not LIM.is_admissible(ok)


def test_presets_never_violate_their_own_bounds() -> None:
    for lim in (LIM, HumanLimits.ragaglia2018(backward_speed=0.3)):
        a = lim.arrays()
        assert np.all(a["pos_min"] <= a["pos_max"]) and np.all(a["vel_min"] <= a["vel_max"])
        assert np.all(a["acc_min"] <= 0) and np.all(a["acc_max"] >= 0)


def test_dofbounds_validation() -> None:
    with pytest.raises(ConfigurationError, match="vel_min"):
        DofBounds(0, 1, 2, 1, -1, 1)
    with pytest.raises(ConfigurationError, match="acc_min <= 0"):
        DofBounds(0, 1, -1, 1, 0.5, 1)
    with pytest.raises(ConfigurationError):
        DofBounds(0, 1, -np.inf, 1, -1, 1)
    DofBounds(-np.inf, np.inf, 0, 1, -1, 1)
    with pytest.raises(ConfigurationError):
        HumanLimits(*([DofBounds(0, 1, -1, 1, -1, 1)] * 11), "x")  # type: ignore[arg-type]
