"""Reachable joint intervals (Alg. 1, ref. [26], Pereira III-C.3) and the walking base set."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st


def _horizon(hi: float) -> st.SearchStrategy[float]:
    """Times in s: exactly 0 or at least 1 ms (sub-ms intervals only probe float underflow)."""
    return st.just(0.0) | st.floats(1e-3, hi)

from human_sim_helpers import random_state, simulate
from safe_traj.errors import InputError
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import N_DOF, THETA, X, Y
from safe_traj.geometry.sweep import hull_vertices
from safe_traj.human.reachability import (
    acceleration_bounded_intervals, base_displacement_polygon, extreme_position, paper_base_set,
    pereira_intervals, velocity_bounded_intervals,
)

BOX = HumanLimits.ragaglia2018().replace()  # same bounds
BOX = HumanLimits(**{**{k: getattr(BOX, k) for k in ("x", "y", "theta", "rho", "r1", "r2", "r3", "r4",
                                                      "l1", "l2", "l3", "l4")}, "coupled_shoulder": False})
BODY = slice(THETA, N_DOF)  # joint-interval DOFs (x, y are handled by the walking set)


def test_algorithm1_closed_form_cases() -> None:
    # no saturation: q0 + v0 T + a T^2 / 2
    assert extreme_position(0.0, 0.1, 1.0, 0.5, 10.0) == pytest.approx(0.1 + 0.25)
    # saturation at T* = (vmax - v0) / a = 1 s, then coasting for 1 s
    assert extreme_position(0.0, 0.0, 2.0, 1.0, 1.0) == pytest.approx(0.5 + 1.0)
    # lower extreme mirrors
    assert extreme_position(0.0, 0.0, 2.0, -1.0, -1.0) == pytest.approx(-1.5)
    # v0 above the bound (inconsistent state): kept, never reduced
    assert extreme_position(0.0, 2.0, 1.0, 1.0, 1.0) == pytest.approx(2.0)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["bang", "random"]), _horizon(0.5), _horizon(0.6))
def test_acceleration_intervals_contain_simulated_trajectories(seed: int, kind: str, t_a: float, dt: float) -> None:
    rng = np.random.default_rng(seed)
    t_b = t_a + dt
    p0, pd0 = random_state(rng, BOX)
    ts, P = simulate(rng, p0, pd0, BOX, t_b, kind=kind)
    lo, hi = acceleration_bounded_intervals(p0, pd0, BOX, t_a, t_b)
    sel = ts >= t_a - 1e-12
    Q = P[sel][:, BODY]
    assert np.all(Q >= lo[BODY] - 1e-9) and np.all(Q <= hi[BODY] + 1e-9)
    if t_a == 0.0:  # eq. (40)
        assert np.all(lo <= p0) and np.all(p0 <= hi)
    # the positions-only variant of ref. [26] contains it as well and is never smaller here
    vlo, vhi = velocity_bounded_intervals(p0, BOX, t_a, t_b)
    assert np.all(Q >= vlo[BODY] - 1e-9) and np.all(Q <= vhi[BODY] + 1e-9)


def test_intervals_clip_to_position_limits() -> None:
    p0 = np.zeros(N_DOF)
    p0[4] = BOX.r1.pos_max - 0.01
    pd0 = np.zeros(N_DOF)
    pd0[4] = BOX.r1.vel_max
    lo, hi = acceleration_bounded_intervals(p0, pd0, BOX, 0.0, 1.0)
    assert hi[4] == pytest.approx(BOX.r1.pos_max)
    # theta is periodic: never clipped to [-pi, pi]
    p0[THETA], pd0[THETA] = 3.1, BOX.theta.vel_max
    lo, hi = acceleration_bounded_intervals(p0, pd0, BOX, 0.0, 1.0)
    assert hi[THETA] > np.pi


def test_coupled_shoulder_clipping_is_outer() -> None:
    lim = HumanLimits.ragaglia2018()
    p0 = np.zeros(N_DOF)
    p0[[4, 5, 6, 7]] = 1.0, 1.0, 0.3, 2.0
    pd0 = np.zeros(N_DOF)
    pd0[[4, 5, 6]] = 1.5, 1.5, -1.5
    lo, hi = acceleration_bounded_intervals(p0, pd0, lim, 0.0, 0.4)
    lo_b, hi_b = acceleration_bounded_intervals(p0, pd0, BOX, 0.0, 0.4)
    assert np.all(lo >= lo_b - 1e-12) and np.all(hi <= hi_b + 1e-12)  # coupling only shrinks
    # every admissible (a1, a2, a3) with a1, a2 in their intervals and a3 in its box interval is kept
    from safe_traj.human.limits import alpha2_range, alpha3_range
    rng = np.random.default_rng(0)
    for _ in range(2000):
        a1 = rng.uniform(lo[4], hi[4])
        l2, h2 = alpha2_range(a1)
        a2 = rng.uniform(max(l2, lo_b[5]), min(h2, hi_b[5])) if max(l2, lo_b[5]) < min(h2, hi_b[5]) else None
        if a2 is None:
            continue
        assert lo[5] - 1e-12 <= a2 <= hi[5] + 1e-12
        l3, h3 = alpha3_range(a1, a2)
        if max(l3, lo_b[6]) < min(h3, hi_b[6]):
            a3 = rng.uniform(max(l3, lo_b[6]), min(h3, hi_b[6]))
            assert lo[6] - 1e-12 <= a3 <= hi[6] + 1e-12


def test_absolute_interval_not_duration() -> None:
    """[t_a, t_b] is absolute: a joint moving at constant speed is at q0 + v t for t in [t_a, t_b]."""
    v = 1.0
    q = lambda t: 0.0 + v * t  # noqa: E731 - zero acceleration is admissible
    lo, hi, _ = pereira_intervals(np.zeros(1), np.full(1, v), np.full(1, -10.0), np.full(1, 10.0), np.full(1, -2.0),
                                  np.full(1, 2.0), np.full(1, -5.0), np.full(1, 5.0), 0.5, 0.6)
    assert lo[0] <= q(0.5) and q(0.6) <= hi[0]
    # the known bug (using t_b - t_a = 0.1) would not contain q(0.55)
    blo, bhi, _ = pereira_intervals(np.zeros(1), np.full(1, v), np.full(1, -10.0), np.full(1, 10.0), np.full(1, -2.0),
                                    np.full(1, 2.0), np.full(1, -5.0), np.full(1, 5.0), 0.0, 0.1)
    assert not (blo[0] <= q(0.55) <= bhi[0])
    p0 = np.zeros(N_DOF)
    p0[[7, 11]] = 2.0
    pd0 = np.zeros(N_DOF)
    pd0[7] = 0.9
    lo, hi = acceleration_bounded_intervals(p0, pd0, BOX, 0.5, 0.6)
    assert lo[7] >= 2.0 + 0.9 * 0.5 - 0.5 * BOX.r4.acc_max * 0.25 - 1e-12 > 2.0  # excludes the start value
    with pytest.raises(InputError):
        acceleration_bounded_intervals(p0, pd0, BOX, 0.6, 0.5)


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["bang", "random"]), _horizon(0.1), _horizon(0.1))
def test_pereira_intervals_contain_trajectories(seed: int, kind: str, t_a: float, dt: float) -> None:
    rng = np.random.default_rng(seed)
    t_b = t_a + dt
    d = 4
    pmin, pmax = np.full(d, -1.0), np.full(d, 2.0)
    vmin, vmax = -rng.uniform(1, 10, d), rng.uniform(1, 10, d)
    amin, amax = -rng.uniform(10, 200, d), rng.uniform(10, 200, d)
    from human_sim_helpers import acceleration_profile, brake_before_limits, feasible_velocity, step_dof
    q0 = rng.uniform(pmin, pmax)
    v0 = feasible_velocity(q0, rng.uniform(vmin, vmax), amin, amax, pmin, pmax)
    dq, dv = 0.01, 0.1
    # the estimate is off by at most (dq, dv)
    q_est, v_est = q0 + rng.uniform(-dq, dq, d), v0 + rng.uniform(-dv, dv, d)
    from human_sim_helpers import acceleration_profile, brake_before_limits, feasible_velocity, step_dof
    n = 200
    h = t_b / (n - 1) if t_b > 0 else 0.0
    acc = acceleration_profile(rng, n, amin, amax, kind)
    q, v = q0.copy(), v0.copy()
    lo, hi, empty = pereira_intervals(q_est, v_est, pmin, pmax, vmin, vmax, amin, amax, t_a, t_b, dq, dv)
    assert not np.any(empty)
    for k in range(n):
        t = k * h
        if t >= t_a - 1e-12:
            assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
        u = brake_before_limits(q, v, acc[k], h, amin, amax, pmin, pmax)
        q, v = step_dof(q, v, u, h, vmin, vmax, pmin, pmax)


def test_pereira_intersection_is_tighter_than_each_model() -> None:
    q0, v0 = np.array([0.0]), np.array([3.0])
    args = (np.array([-1.0]), np.array([1.0]), np.array([-5.0]), np.array([5.0]), np.array([-50.0]), np.array([50.0]))
    lo, hi, _ = pereira_intervals(q0, v0, *args, 0.0, 0.3)
    assert hi[0] == pytest.approx(min(1.0, 5.0 * 0.3, 3.0 * 0.3 + 25 * 0.09))
    assert lo[0] == pytest.approx(max(-1.0, -5.0 * 0.3, min(0.0, 3.0 * 0.3 - 25 * 0.09)))


# --------------------------------------------------------------------------- walking


def _inside_polygon(poly: np.ndarray, pts: np.ndarray, tol: float) -> np.ndarray:
    from safe_traj.geometry.distance import point_hull_distance
    return point_hull_distance(pts, poly) <= tol


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["bang", "random"]), _horizon(0.5), _horizon(1.0),
       st.booleans())
def test_walking_set_contains_unicycle_trajectories(seed: int, kind: str, t_a: float, dt: float, backward: bool) -> None:
    rng = np.random.default_rng(seed)
    lim = HumanLimits.ragaglia2018(backward_speed=0.5 if backward else 0.0)
    t_b = t_a + dt
    p0, pd0 = random_state(rng, lim)
    ts, P = simulate(rng, p0, pd0, lim, t_b, kind=kind)
    D = base_displacement_polygon(p0[THETA], pd0[X], pd0[Y], pd0[THETA], lim, t_a, t_b)
    sel = ts >= t_a - 1e-12
    disp = np.column_stack([P[sel][:, X] - p0[X], P[sel][:, Y] - p0[Y], np.zeros(sel.sum())])
    assert np.all(_inside_polygon(D, disp, 1e-6))
    Dv = base_displacement_polygon(p0[THETA], pd0[X], pd0[Y], pd0[THETA], lim, t_a, t_b, velocity_only=True)
    assert np.all(_inside_polygon(Dv, disp, 1e-6))


def test_paper_walking_set_is_not_conservative_but_ours_is() -> None:
    """A human walking at full speed while turning leaves the theta0 line of eqs. (22)-(23)."""
    lim = HumanLimits.ragaglia2018()
    T = 2.0
    theta0, v0, w0 = 0.0, 0.8, np.pi / 4  # walking forward at v_sup while turning at omega_sup
    # exact unicycle: x = v/w sin(w t), y = v/w (1 - cos(w t))
    end = np.array([v0 / w0 * np.sin(w0 * T), v0 / w0 * (1 - np.cos(w0 * T)), 0.0])
    paper = paper_base_set(0.0, 0.0, theta0, v0, w0, 0.0, lim, T)
    in_paper_box = paper["x"][0] - 1e-9 <= end[0] <= paper["x"][1] + 1e-9 and \
        min(paper["y"]) - 1e-9 <= end[1] <= max(paper["y"]) + 1e-9
    assert not in_paper_box  # y_end = 0.74 m, but eq. (23) gives y in [0, 0]
    D = base_displacement_polygon(theta0, v0, 0.0, w0, lim, 0.0, T)
    assert _inside_polygon(D, end[None], 1e-9)[0]
    assert paper["beta"][1] == pytest.approx(min(w0 + lim.theta.acc_max * T, lim.theta.vel_max) * T)


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(0.05, 0.5), _horizon(0.5))
def test_walking_set_nests_with_horizon(seed: int, t_b: float, extra: float) -> None:
    rng = np.random.default_rng(seed)
    lim = HumanLimits.ragaglia2018()
    p0, pd0 = random_state(rng, lim)
    small = base_displacement_polygon(p0[THETA], pd0[X], pd0[Y], pd0[THETA], lim, 0.0, t_b, max_arc=3.0)
    big = base_displacement_polygon(p0[THETA], pd0[X], pd0[Y], pd0[THETA], lim, 0.0, t_b + extra, max_arc=3.0)
    assert np.all(_inside_polygon(big, small, 1e-9))
