"""Bounded estimate (Ragaglia et al. section 4.2, eqs. 59-65): the saturated state always
satisfies the model limits, including the coupled shoulder limits of eq. (34)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from safe_traj.human.fusion.saturation import SaturationBounds, saturate, satisfies_limits
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import N_DOF, HumanDimensions

LIMITS = HumanLimits.ragaglia2018()
BOUNDS = SaturationBounds.from_limits(LIMITS, HumanDimensions.default().as_vector())
DT = 0.004

wild = st.floats(min_value=-50.0, max_value=50.0, allow_nan=False, allow_infinity=False)


def _state(p, v, a, j, lengths) -> np.ndarray:
    S = np.zeros((18, 4))
    S[:N_DOF, 0], S[:N_DOF, 1], S[:N_DOF, 2], S[:N_DOF, 3] = p, v, a, j
    S[N_DOF:, 0] = lengths
    return S


@settings(max_examples=300, deadline=None)
@given(
    p=arrays(float, N_DOF, elements=wild),
    v=arrays(float, N_DOF, elements=wild),
    a=arrays(float, N_DOF, elements=wild),
    lengths=arrays(float, 6, elements=st.floats(-1.0, 5.0)),
)
def test_saturated_state_satisfies_limits(p, v, a, lengths):
    S = _state(p, v, a, np.zeros(N_DOF), lengths)
    saturate(BOUNDS, S, DT)
    P, V, A = S[:N_DOF, 0], S[:N_DOF, 1], S[:N_DOF, 2]
    assert np.all(np.isfinite(S))
    assert LIMITS.is_admissible(P)  # box + eq. (34), the human-model's own check
    assert satisfies_limits(BOUNDS, P, V, A)
    assert np.all(S[N_DOF:, 0] >= BOUNDS.lengths_min) and np.all(S[N_DOF:, 0] <= BOUNDS.lengths_max)
    # eqs. (63)-(64): one step with the saturated velocity stays inside the position box
    # (theta is periodic, x and y unbounded; coupled DOFs use the bounds at the current configuration)
    lo, hi = BOUNDS.position_bounds(P)
    nxt = P + V * DT
    idx = [3, 4, 7, 8, 11]  # rho, alpha_1, alpha_4 of both arms: fixed boxes
    assert np.all(nxt[idx] >= lo[idx] - 1e-9) and np.all(nxt[idx] <= hi[idx] + 1e-9)


@settings(max_examples=100, deadline=None)
@given(
    p=arrays(float, N_DOF, elements=wild),
    v=arrays(float, N_DOF, elements=wild),
    a=arrays(float, N_DOF, elements=wild),
)
def test_saturation_is_idempotent(p, v, a):
    S = _state(p, v, a, np.zeros(N_DOF), HumanDimensions.default().as_vector())
    saturate(BOUNDS, S, DT)
    S2 = S.copy()
    saturate(BOUNDS, S2, DT)
    np.testing.assert_allclose(S2, S, atol=1e-9)


def test_admissible_state_is_unchanged():
    p = np.zeros(N_DOF)
    p[2], p[3] = 0.5, 0.2
    p[4:8] = p[8:12] = (0.4, 0.5, 0.2, 1.5)
    v = np.full(N_DOF, 0.05)
    a = np.full(N_DOF, 0.01)
    S = _state(p, v, a, np.ones(N_DOF), HumanDimensions.default().as_vector())
    before = S.copy()
    assert saturate(BOUNDS, S, DT) == 0
    np.testing.assert_array_equal(S, before)


def test_heading_wraps_instead_of_clipping():
    S = _state(np.zeros(N_DOF), np.zeros(N_DOF), np.zeros(N_DOF), np.zeros(N_DOF), HumanDimensions.default().as_vector())
    S[4:8, 0] = S[8:12, 0] = (0.3, 0.3, 0.2, 1.5)
    S[2, 0] = math.pi + 0.1
    saturate(BOUNDS, S, DT)
    assert math.isclose(S[2, 0], -math.pi + 0.1, abs_tol=1e-12)


def test_walking_velocity_saturated_in_body_frame():
    """Table 1 bounds forward and lateral walking speed in the body frame (eqs. 32-33)."""
    S = _state(np.zeros(N_DOF), np.zeros(N_DOF), np.zeros(N_DOF), np.zeros(N_DOF), HumanDimensions.default().as_vector())
    S[4:8, 0] = S[8:12, 0] = (0.3, 0.3, 0.2, 1.5)
    S[2, 0] = math.pi / 2  # facing +y: forward = +y, lateral = -x
    S[0, 1], S[1, 1] = 0.5, 3.0  # lateral 0.5 m/s (ok), forward 3 m/s (too fast)
    saturate(BOUNDS, S, DT)
    np.testing.assert_allclose(S[1, 1], 0.8, atol=1e-12)
    np.testing.assert_allclose(S[0, 1], 0.5, atol=1e-12)
    # a person stepping back is not clipped to standing (conservative for the estimate)
    S[0, 1], S[1, 1] = 0.0, -0.3
    saturate(BOUNDS, S, DT)
    np.testing.assert_allclose(S[1, 1], -0.3, atol=1e-12)


def test_coupled_shoulder_alpha3_follows_alpha1_alpha2():
    S = _state(np.zeros(N_DOF), np.zeros(N_DOF), np.zeros(N_DOF), np.zeros(N_DOF), HumanDimensions.default().as_vector())
    S[4:8, 0] = (math.radians(150), math.radians(100), math.radians(-80), 1.5)
    S[8:12, 0] = (0.3, 0.3, 0.2, 1.5)
    saturate(BOUNDS, S, DT)
    a1, a2, a3 = S[4:7, 0]
    a1d, a2d = math.degrees(a1), math.degrees(a2)
    lo3 = -90 + 7 * a1d / 9 - a2d / 9 + 2 * a1d * a2d / 810  # eq. (34c), degrees
    assert math.degrees(a3) >= lo3 - 1e-6
    assert LIMITS.is_admissible(S[:N_DOF, 0])


# ----------------------------------------------------------------------------- closed loop
from fusion_sim_helpers import make_tracker  # noqa: E402
from safe_traj.sim.motion import arm_waving  # noqa: E402
from safe_traj.human.fusion.measurement import SkeletonFrame  # noqa: E402
from safe_traj.human.model import HumanModel  # noqa: E402


def _assert_estimate_admissible(tracker, est) -> None:
    assert LIMITS.is_admissible(est.p)
    assert satisfies_limits(tracker.bounds, est.p, est.pdot, est.pddot)


@settings(max_examples=25, deadline=None)
@given(
    jumps=arrays(float, (12, 9, 3), elements=st.floats(-0.6, 0.6)),
    conf=arrays(float, (12, 9), elements=st.floats(0.0, 1.0)),
    gaps=arrays(int, 12, elements=st.integers(1, 40)),
)
def test_tracker_output_always_within_limits(jumps, conf, gaps):
    """Whatever the frames contain (arbitrary jumps, confidences, timing), every estimate the
    tracker outputs satisfies the model limits (the saturated state is what is fed back)."""
    hm = HumanModel()
    motion = arm_waving()
    tracker = make_tracker(1)
    t, k = 0.0, 0
    tracker.push(SkeletonFrame(0, 0.0, hm.points(motion.state(0.0)[0]), np.full(9, 0.9)))
    for i in range(12):
        for _ in range(int(gaps[i])):
            k += 1
            t = k * DT
            for est in tracker.step(t):
                _assert_estimate_admissible(tracker, est)
        pts = hm.points(motion.state(t)[0]) + jumps[i]
        tracker.push(SkeletonFrame(0, t, pts, conf[i]))


@settings(max_examples=100, deadline=None)
@given(a1=st.floats(-0.5, 3.0), a2=st.floats(-1.5, 3.0))
def test_inline_eq34_coefficients_match_limits_module(a1, a2):
    from safe_traj.human.fusion import saturation as sat
    from safe_traj.human.limits import alpha2_range, alpha3_range

    l2, h2 = alpha2_range(a1)
    l3, h3 = alpha3_range(a1, a2)
    assert math.isclose(sat._A2_LO0 + a1 / 3.0, float(l2), abs_tol=1e-12)
    assert math.isclose(sat._A2_HI0 - a1 / 6.0, float(h2), abs_tol=1e-12)
    assert math.isclose(sat._A3_LO0 + 7 * a1 / 9 - a2 / 9 + sat._A3_LO_K * a1 * a2, float(l3), abs_tol=1e-12)
    assert math.isclose(sat._A3_HI0 + 4 * a1 / 9 - 5 * a2 / 9 + sat._A3_HI_K * a1 * a2, float(h3), abs_tol=1e-12)


near = st.floats(min_value=-1.0, max_value=1.0, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(
    u=arrays(float, (N_DOF, 3), elements=st.floats(0.0, 1.0)),
    scale=st.sampled_from([0.98, 1.0, 1.02]),
)
def test_fast_path_is_exact(u, scale):
    """The shortcuts of saturate() give exactly the full eqs. (62)-(65); states are drawn across
    (and just beyond) the limit boxes, where the step rules bind."""
    from safe_traj.human.fusion import saturation as sat

    arr = LIMITS.arrays()
    lo = np.stack([np.where(np.isfinite(arr["pos_min"]), arr["pos_min"], -3.0), arr["vel_min"], arr["acc_min"]], 1)
    hi = np.stack([np.where(np.isfinite(arr["pos_max"]), arr["pos_max"], 3.0), arr["vel_max"], arr["acc_max"]], 1)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo) * scale
    X = mid + (2 * u - 1) * half
    S = _state(X[:, 0], X[:, 1], X[:, 2], np.zeros(N_DOF), HumanDimensions.default().as_vector())
    S_fast, S_full = S.copy(), S.copy()
    n_fast = saturate(BOUNDS, S_fast, DT)
    n_full = sat._saturate_full(BOUNDS, S_full, DT)
    np.testing.assert_array_equal(S_fast, S_full)
    assert n_fast == n_full
    assert satisfies_limits(BOUNDS, S_fast[:N_DOF, 0], S_fast[:N_DOF, 1], S_fast[:N_DOF, 2])


def test_fast_path_taken_for_an_ordinary_state():
    from safe_traj.human.fusion import saturation as sat

    p = np.zeros(N_DOF)
    p[2], p[3] = 0.5, 0.2
    p[4:8] = p[8:12] = (0.4, 0.5, 0.2, 1.5)
    S = _state(p, np.full(N_DOF, 0.05), np.full(N_DOF, 0.01), np.ones(N_DOF), HumanDimensions.default().as_vector())
    assert sat._unchanged(BOUNDS, S, DT)


def test_fast_path_exact_on_many_random_states():
    """Deterministic companion of the property test: thousands of states inside and around the
    limit boxes; every shortcut level is exercised and agrees exactly with the full saturation."""
    from safe_traj.human.fusion import saturation as sat

    rng = np.random.default_rng(1)
    arr = LIMITS.arrays()
    lo = np.stack([np.where(np.isfinite(arr["pos_min"]), arr["pos_min"], -3.0), arr["vel_min"], arr["acc_min"]], 1)
    hi = np.stack([np.where(np.isfinite(arr["pos_max"]), arr["pos_max"], 3.0), arr["vel_max"], arr["acc_max"]], 1)
    levels = [0, 0, 0]
    for i in range(3000):
        scale = (0.6, 0.9, 1.0, 1.05)[i % 4]
        X = 0.5 * (lo + hi) + (2 * rng.random((N_DOF, 3)) - 1) * 0.5 * (hi - lo) * scale
        if i % 3 == 0:
            X[:, 2] *= 3.0  # accelerations beyond their box: the acceleration-only shortcut
        S = _state(X[:, 0], X[:, 1], X[:, 2], rng.normal(size=N_DOF), HumanDimensions.default().as_vector())
        levels[sat._fast_level(BOUNDS, S, DT)] += 1
        S_fast, S_full = S.copy(), S.copy()
        assert saturate(BOUNDS, S_fast, DT) == sat._saturate_full(BOUNDS, S_full, DT)
        np.testing.assert_array_equal(S_fast, S_full)
    assert min(levels) > 100, levels
