"""Pereira & Althoff Cartesian models Γ_ACC, Γ_VEL, Γ_POS (and ISO 13855): soundness by
simulation of admissible motion, nesting, absolute-time intervals, API behaviour."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.geometry.distance import point_hull_distance
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.model import POINTS
from safe_traj.human.occupancy.cartesian import (
    CARTESIAN_PART_POINT_NAMES, PARTS, THORAX_POINTS, AccelerationModel, CartesianParameters,
    CartesianPredictor, PointLimits, PositionModel, VelocityModel,
)
from safe_traj.human.occupancy.iso13855 import Iso13855Predictor
from tests.human.occupancy_helpers import (
    in_ball, make_estimate, nominal_points, random_unit, simulate, volume_excess,
)

IDX = {p: i for i, p in enumerate(POINTS)}
TOL = 1e-9


def _random_params(rng: np.random.Generator) -> CartesianParameters:
    lims = {p: PointLimits(float(rng.uniform(0.5, 4.0)), float(rng.uniform(1.0, 60.0))) for p in POINTS}
    return CartesianParameters(**lims)


def _thickness(params: CartesianParameters, part: str) -> float:
    if part == "head":
        return params.head_radius
    if part == "thorax":
        return params.thorax_radius
    return params.hand_radius if part.endswith("hand") else params.arm_radius


def _body_part(points: np.ndarray, part: str) -> np.ndarray:
    names = THORAX_POINTS if part == "thorax" else CARTESIAN_PART_POINT_NAMES[part]
    return points[[IDX[n] for n in names]]


def _check_contained(vols: list[SweptVolume], params: CartesianParameters, traj: np.ndarray) -> float:
    """Worst excess (m) of the true body parts (all sampled times) beyond their volumes."""
    worst = -np.inf
    for vol in vols:
        thick = _thickness(params, vol.part)
        for pts in traj:
            worst = max(worst, volume_excess(vol, _body_part(pts, vol.part), thick))
    return worst


def _state(rng: np.random.Generator, v_max: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    y0 = nominal_points() + rng.normal(scale=0.05, size=(9, 3))
    v0 = in_ball(rng, (9,), v_max)
    return y0, v0


def _interval(rng: np.random.Generator) -> tuple[float, float]:
    t_a = float(rng.choice([0.0, rng.uniform(0.0, 0.2)]))
    return t_a, t_a + float(rng.uniform(0.0, 0.2))


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1), st.booleans())
def test_acc_and_vel_contain_admissible_motion(seed, bang_bang):
    """Bounded acceleration + velocity saturation, measured with bounded errors: every part
    of the true body at every sampled time in [t_a, t_b] lies in Γ_ACC and in Γ_VEL."""
    rng = np.random.default_rng(seed)
    params = _random_params(rng)
    t_a, t_b = _interval(rng)
    y0, v0 = _state(rng, params.v_max_array())
    dy, dv = float(rng.uniform(0, 0.01)), float(rng.uniform(0, 0.05))
    e_dy, e_dv = max(dy, params.position_error_bound), max(dv, params.velocity_error_bound)
    est = make_estimate(y0 + in_ball(rng, (9,), e_dy), v0 + in_ball(rng, (9,), e_dv), dy, dv)
    t, traj = simulate(rng, y0, v0, params.a_max_array(), params.v_max_array(), t_b, bang_bang=bang_bang)
    window = traj[(t >= t_a - 1e-12) & (t <= t_b + 1e-12)]
    vols = CartesianPredictor(params, models=("acc", "vel")).predict(est, t_a, t_b)
    assert {v.model for v in vols} == {"acc", "vel"} and len(vols) == 16
    assert _check_contained(vols, params, window) <= TOL


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_acc_contains_unsaturated_motion_with_large_initial_speed(seed):
    """Γ_ACC alone needs no velocity bound: fast initial velocities, acceleration-bounded."""
    rng = np.random.default_rng(seed)
    params = _random_params(rng)
    t_a, t_b = _interval(rng)
    y0 = nominal_points() + rng.normal(scale=0.05, size=(9, 3))
    v0 = random_unit(rng, (9,)) * rng.uniform(0, 8, (9, 1))
    est = make_estimate(y0 + in_ball(rng, (9,), 0.002), v0 + in_ball(rng, (9,), 0.02))
    t, traj = simulate(rng, y0, v0, params.a_max_array(), None, t_b)
    window = traj[(t >= t_a - 1e-12) & (t <= t_b + 1e-12)]
    assert _check_contained(AccelerationModel(params).predict(est, t_a, t_b), params, window) <= TOL


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_pos_contains_rigid_arms_with_moving_shoulders(seed):
    """Γ_POS: constant segment lengths, arbitrary arm directions, shoulders at <= v_S."""
    rng = np.random.default_rng(seed)
    params = _random_params(rng)
    t_a, t_b = _interval(rng)
    y0 = nominal_points() + rng.normal(scale=0.05, size=(9, 3))
    dy = float(rng.uniform(0, 0.01))
    e = max(dy, params.position_error_bound)
    est = make_estimate(y0 + in_ball(rng, (9,), e), np.zeros((9, 3)), dy)
    vols = PositionModel(params).predict(est, t_a, t_b)
    assert [v.part for v in vols] == list(PARTS)
    times = np.linspace(t_a, t_b, 12)
    traj = []
    for side in ("r", "l"):
        S, E, W = IDX[f"{side}_shoulder"], IDX[f"{side}_elbow"], IDX[f"{side}_wrist"]
        lu, lf = np.linalg.norm(y0[S] - y0[E]), np.linalg.norm(y0[E] - y0[W])
        vs = params.v_max_array()[S]
        for tt in times:
            pts = y0.copy()
            pts[S] = y0[S] + in_ball(rng, (), vs * tt)
            pts[E] = pts[S] + random_unit(rng, ()) * lu
            pts[W] = pts[E] + random_unit(rng, ()) * lf
            traj.append(pts)
    arm_vols = [v for v in vols if v.part not in ("head", "thorax")]
    assert _check_contained(arm_vols, params, np.array(traj)) <= TOL


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.sampled_from(["acc", "vel"]))
def test_worst_case_motion_reaches_the_boundary_but_not_beyond(seed, model):
    """Adversarial motion: every point accelerates (acc) or moves at full speed (vel) along one
    direction u for the whole horizon, and the measurement errors point against u. The true
    points then end exactly on the boundary of their reachable ball: inside, with no slack.
    (Guards against a model that is sound only because random motion rarely hits the worst case.)"""
    rng = np.random.default_rng(seed)
    params = _random_params(rng)
    t_a, t_b = _interval(rng)
    t_b = max(t_b, 0.01)
    u = random_unit(rng, (9,))
    y0 = nominal_points() + rng.normal(scale=0.05, size=(9, 3))
    dy, dv = params.position_error_bound, params.velocity_error_bound
    if model == "acc":
        v0 = u * rng.uniform(0, 3, (9, 1))
        true = y0 + v0 * t_b + 0.5 * params.a_max_array()[:, None] * u * t_b**2
        est = make_estimate(y0 - dy * u, v0 - dv * u)
    else:
        true = y0 + params.v_max_array()[:, None] * u * t_b
        est = make_estimate(y0 - dy * u, np.zeros((9, 3)))
    c, r = CartesianPredictor(params, models=(model,)).point_balls(est, t_a, t_b)[model]
    gap = r - np.linalg.norm(true - c, axis=1)
    assert np.all(gap >= -TOL)
    assert np.min(gap) <= 1e-6 * max(1.0, float(np.max(r)))  # tight: the worst case touches it
    # and the part volumes contain the true hands/elbows at t_b
    vols = CartesianPredictor(params, models=(model,)).predict(est, t_a, t_b)
    assert _check_contained(vols, params, true[None]) <= TOL


def test_pos_worst_case_straight_arm():
    """Γ_POS: straight arm, shoulder moving outward at v_S, shoulder measured δ towards the hand."""
    params = CartesianParameters.pereira2017()
    y0 = nominal_points()
    S, E, W = IDX["r_shoulder"], IDX["r_elbow"], IDX["r_wrist"]
    lu, lf = np.linalg.norm(y0[S] - y0[E]), np.linalg.norm(y0[E] - y0[W])
    u = np.array([0.0, -1.0, 0.0])
    t_b = 0.2
    true = y0.copy()
    true[S] = y0[S] + u * params.r_shoulder.v_max * t_b
    true[E], true[W] = true[S] + u * lu, true[S] + u * (lu + lf)
    meas = y0.copy()
    meas[S] = y0[S] + u * params.position_error_bound  # measured shoulder moved towards the hand
    meas[E], meas[W] = y0[S] + u * lu, y0[S] + u * (lu + lf)
    hand = next(v for v in PositionModel(params).predict(make_estimate(meas, np.zeros((9, 3))), 0.0, t_b)
                if v.part == "r_hand")
    reach = np.linalg.norm(true[W] - hand.vertices[0]) + params.hand_radius
    assert reach <= hand.radius + TOL
    # only the (conservative) error terms separate it from the boundary: the radius carries
    # δ_S (shoulder ball) + (δ_S + δ_E) + (δ_E + δ_W) (lengths), this placement uses none of them
    assert hand.radius - reach <= 5 * params.position_error_bound + 1e-12


def test_paper_eq2_inflating_one_end_would_miss_the_shoulder():
    """Why both ends are inflated: with the small shoulder ball pulled inward by CE, the
    arm surface 0.1 m behind the shoulder is outside CE(R_S, R_E ⊕ B(0.1))."""
    from safe_traj.human.occupancy.balls import capsule_enclose

    rS, rE = 0.01, 0.2
    pS, pE = np.zeros(3), np.array([0.3, 0, 0])
    x_S = pS - np.array([rS, 0, 0])  # a true shoulder position inside R_S
    surface = x_S - np.array([0.1, 0, 0])  # on the true arm capsule (radius 0.1)
    a, b, r = capsule_enclose(pS, rS, pE, rE + 0.1)  # eq. (2) as printed
    from safe_traj.geometry.distance import segment_point_distance

    assert segment_point_distance(a, b, surface[None])[0] > r + 1e-6
    a, b, r = capsule_enclose(pS, rS + 0.1, pE, rE + 0.1)  # as implemented
    assert segment_point_distance(a, b, surface[None])[0] <= r + TOL


def test_absolute_time_interval_not_duration():
    """A point moving at 1 m/s is at y0 + v t_b at t_b; [t_a, t_b] must contain it, while the
    buggy 'duration' interval [0, t_b - t_a] does not (so this test would catch the bug)."""
    y = nominal_points()
    v = np.zeros((9, 3))
    v[:, 0] = 1.0
    params = CartesianParameters.uniform(2.0, 1.0, position_error_bound=0.0, velocity_error_bound=0.0)
    est = make_estimate(y, v)
    t_a, t_b = 0.30, 0.35
    true = y + v * t_b
    for model in (AccelerationModel(params), VelocityModel(params)):
        good = model.predict(est, t_a, t_b)
        bad = model.predict(est, 0.0, t_b - t_a)
        for vols, expect in ((good, True), (bad, False)):
            hand = next(x for x in vols if x.part == "r_hand")
            inside = bool(hand.contains(true[IDX["r_wrist"]][None], tol=0.0)[0])
            assert inside is expect


def _nesting_cases(seed: int):
    rng = np.random.default_rng(seed)
    params = _random_params(rng)
    t_a, t_b = _interval(rng)
    y0, v0 = _state(rng, params.v_max_array())
    est = make_estimate(y0, v0, float(rng.uniform(0, 0.01)), float(rng.uniform(0, 0.05)))
    base = (CartesianPredictor(params), t_a, t_b)
    longer = (CartesianPredictor(params), t_a * float(rng.uniform(0, 1)), t_b + float(rng.uniform(0, 0.1)))
    bigger = (CartesianPredictor(params.scaled(float(rng.uniform(1, 2)), float(rng.uniform(1, 2)))), t_a, t_b)
    return est, base, (longer, bigger)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_point_reachable_sets_and_position_balls_nest_exactly(seed):
    """BE over a longer interval / with larger bounds contains the shorter one (exact
    inclusion), as do the eq. (4) balls and the position-model balls."""
    est, (pred, t_a, t_b), others = _nesting_cases(seed)
    small = pred.point_balls(est, t_a, t_b)
    small_pos = [v for v in pred.predict(est, t_a, t_b) if v.model == "pos"]
    for opred, oa, ob in others:
        large = opred.point_balls(est, oa, ob)
        for name, (c, r) in small.items():
            C, R = large[name]
            assert np.all(np.linalg.norm(c - C, axis=1) + r <= R + TOL), name
        large_pos = [v for v in opred.predict(est, oa, ob) if v.model == "pos"]
        for s, L in zip(small_pos, large_pos):
            assert volume_excess(L, s.vertices, s.radius) <= TOL, s.label


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_part_volumes_of_longer_horizons_contain_the_shorter_reachable_hulls(seed):
    """Every part volume for [t_a', t_b'] ⊇ [t_a, t_b] (or larger bounds) contains the convex
    hull of the shorter horizon's reachable point balls, inflated by the part thickness --
    i.e. every body placement the shorter prediction accounts for (CE itself is not monotone,
    see the cartesian module docstring)."""
    est, (pred, t_a, t_b), others = _nesting_cases(seed)
    small = pred.point_balls(est, t_a, t_b)
    params = pred.params
    for opred, oa, ob in others:
        for vol in opred.predict(est, oa, ob):
            ball_set = small["acc" if vol.model == "acc" else "vel"]
            if vol.model == "pos" and vol.part not in ("head", "thorax"):
                continue  # covered exactly by the test above
            names = THORAX_POINTS if vol.part == "thorax" else CARTESIAN_PART_POINT_NAMES[vol.part]
            idx = [IDX[n] for n in names]
            c, r = ball_set[0][idx], ball_set[1][idx]
            d = point_hull_distance(c, vol.vertices)
            assert np.all(d + r + _thickness(params, vol.part) <= vol.radius + TOL), vol.label


def test_every_volume_is_labelled_and_grouped():
    est = make_estimate(nominal_points(), np.zeros((9, 3)), human_id=3)
    vols = CartesianPredictor().predict(est, 0.0, 0.1)
    # both vel and pos: the position model's head/thorax equal the velocity model's and are omitted
    assert len(vols) == 8 + 8 + 6
    for v in vols:
        assert v.group == f"h3/{v.part}" and v.model in ("acc", "vel", "pos") and v.part in PARTS
    assert {v.part for v in vols if v.model == "pos"} == set(PARTS) - {"head", "thorax"}
    assert len(PositionModel().predict(est, 0.0, 0.1)) == 8


def test_fast_volumes_equal_validated_construction():
    rng = np.random.default_rng(0)
    est = make_estimate(nominal_points(), rng.normal(size=(9, 3)), 0.003, 0.04)
    for v in CartesianPredictor().predict(est, 0.01, 0.05):
        ref = SweptVolume(v.vertices, v.radius, part=v.part, model=v.model, group=v.group)
        assert np.array_equal(ref.vertices, v.vertices) and ref.radius == v.radius
        assert not v.vertices.flags.writeable
        assert isinstance(v.radius, float)


def test_batched_arrays_equal_single_frame():
    rng = np.random.default_rng(1)
    N = 300
    y = nominal_points() + rng.normal(scale=0.1, size=(N, 9, 3))
    v = rng.normal(size=(N, 9, 3))
    pred = CartesianPredictor()
    out = pred.predict_arrays(y, v, 0.0083, 0.0167, 0.004, 0.03, chunk=64)
    for n in (0, 17, N - 1):
        vols = pred.predict(make_estimate(y[n], v[n], 0.004, 0.03), 0.0083, 0.0167)
        for vol in vols:
            verts, rad = out[vol.model]
            k = PARTS.index(vol.part)
            assert np.isclose(rad[n, k], vol.radius)
            assert volume_excess(SweptVolume(verts[n, k], rad[n, k]), vol.vertices, vol.radius) <= 1e-12
            assert volume_excess(vol, verts[n, k], rad[n, k]) <= 1e-12
    assert out["acc"][0].shape == (N, 8, 4, 3) and out["acc"][1].shape == (N, 8)


def test_velocity_model_is_the_ball_of_eq4():
    params = CartesianParameters.pereira2017()
    est = make_estimate(nominal_points(), np.ones((9, 3)))
    hand = next(v for v in VelocityModel(params).predict(est, 0.01, 0.05) if v.part == "r_hand")
    assert np.allclose(hand.vertices, nominal_points()[IDX["r_wrist"]])
    assert np.isclose(hand.radius, 0.002 + params.r_wrist.v_max * 0.05 + 0.205)


def test_iso_predictor_uses_16_m_per_s():
    est = make_estimate(nominal_points(), np.zeros((9, 3)))
    vols = Iso13855Predictor().predict(est, 0.0, 0.1)
    assert {v.model for v in vols} == {"iso"} and len(vols) == 8
    hand = next(v for v in vols if v.part == "l_hand")
    assert np.isclose(hand.radius, 0.002 + 1.6 * 0.1 + 0.205)


def test_bad_inputs_raise():
    est = make_estimate(nominal_points(), np.zeros((9, 3)))
    pred = CartesianPredictor()
    with pytest.raises(InputError):
        pred.predict(est, 0.2, 0.1)
    with pytest.raises(InputError):
        pred.predict(est, -0.1, 0.1)
    with pytest.raises(InputError):
        pred.predict_arrays(np.full((2, 9, 3), np.nan), np.zeros((2, 9, 3)), 0.0, 0.1)
    with pytest.raises(InputError):
        pred.predict_arrays(np.zeros((2, 8, 3)), np.zeros((2, 8, 3)), 0.0, 0.1)
    with pytest.raises(ConfigurationError):
        PointLimits(-1.0, 2.0)
    with pytest.raises(ConfigurationError):
        CartesianParameters.uniform(1.0, 1.0, arm_radius=float("nan"))
    with pytest.raises(ConfigurationError):
        CartesianPredictor(models=("acc", "jerk"))


def test_toml_round_trip_and_errors(tmp_path):
    params = CartesianParameters.pereira2017().scaled(1.3, 0.7)
    f = tmp_path / "p.toml"
    f.write_text(params.to_toml())
    back = CartesianParameters.from_toml(f)
    assert back == params
    f.write_text("[cartesian]\nbogus = 1\n")
    with pytest.raises(ConfigurationError, match="bogus"):
        CartesianParameters.from_toml(f)
    f.write_text("[cartesian.points.r_wrist]\nv_max = -3\n")
    with pytest.raises(ConfigurationError, match="r_wrist"):
        CartesianParameters.from_toml(f)
    f.write_text("[cartesian.points.knee]\nv_max = 3\n")
    with pytest.raises(ConfigurationError, match="knee"):
        CartesianParameters.from_toml(f)
    with pytest.raises(ConfigurationError):
        CartesianParameters.from_toml(tmp_path / "missing.toml")
