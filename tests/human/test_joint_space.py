"""Pereira & Althoff III-C joint-space predictor "js": soundness against simulated motion with a
moving, rotating shoulder frame; labels; absolute interval; parameter validation."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st


def _horizon(hi: float) -> st.SearchStrategy[float]:
    """Times in s: exactly 0 or at least 1 ms (sub-ms intervals only probe float underflow)."""
    return st.just(0.0) | st.floats(1e-3, hi)

from human_sim_helpers import feasible_velocity, random_state, simulate
from safe_traj.errors import ConfigurationError
from safe_traj.geometry.distance import point_hull_distance
from safe_traj.human.limits import DofBounds, HumanLimits
from safe_traj.human.model import N_DOF, HumanModel, PointIndex, L1, R1, RHO, THETA
from safe_traj.human.occupancy import OccupancyPredictor
from safe_traj.human.occupancy.joint_space import JointSpaceParams, JointSpacePredictor
from safe_traj.human.state import HumanEstimate

MODEL = HumanModel()
PRM = JointSpaceParams.default()
_T1 = HumanLimits.ragaglia2018()
_TORSO = DofBounds(-np.inf, np.inf, -1.0, 1.0, -2.0, 2.0)
ARM = {f"{s}{i + 1}": getattr(PRM, f"alpha{i + 1}") for s in "rl" for i in range(4)}
SIM = HumanLimits(x=_TORSO, y=_TORSO, theta=DofBounds(-np.pi, np.pi, -1.0, 1.0, -2.0, 2.0, periodic=True),
                  rho=DofBounds(_T1.rho.pos_min, _T1.rho.pos_max, -1.0, 1.0, -2.0, 2.0), coupled_shoulder=False, **ARM)

PARTS = {  # part -> skeleton points and the predictor's radius for it
    "head": ([PointIndex.NECK, PointIndex.HEAD], PRM.head_radius),
    "thorax": ([PointIndex.HIP, PointIndex.NECK, PointIndex.R_SHOULDER, PointIndex.L_SHOULDER], PRM.thorax_radius),
    "r_upper_arm": ([PointIndex.R_SHOULDER, PointIndex.R_ELBOW], PRM.arm_radius),
    "r_forearm": ([PointIndex.R_ELBOW, PointIndex.R_WRIST], PRM.arm_radius),
    "r_hand": ([PointIndex.R_WRIST], PRM.hand_radius),
    "l_upper_arm": ([PointIndex.L_SHOULDER, PointIndex.L_ELBOW], PRM.arm_radius),
    "l_forearm": ([PointIndex.L_ELBOW, PointIndex.L_WRIST], PRM.arm_radius),
    "l_hand": ([PointIndex.L_WRIST], PRM.hand_radius),
}


def _frame_bounds_hold(ts: np.ndarray, P: np.ndarray) -> None:
    """Precondition of III-C.5: shoulder/neck acceleration <= a_S,max, torso angular acc <= u_max."""
    h = ts[1] - ts[0]
    pts = MODEL.points(P)
    for i in (PointIndex.NECK, PointIndex.R_SHOULDER, PointIndex.L_SHOULDER):
        acc = np.diff(pts[:, i], 2, axis=0) / h**2
        assert np.linalg.norm(acc, axis=1).max() <= PRM.shoulder_acc_max
    fr = MODEL.frames(P)
    w = np.gradient(P[:, THETA], h)[:, None] * fr.axes[:, THETA] + np.gradient(P[:, RHO], h)[:, None] * fr.axes[:, RHO]
    assert np.linalg.norm(np.diff(w, axis=0) / h, axis=1).max() <= PRM.frame_angular_acc_max


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(["bang", "random"]), t_a=_horizon(0.06),
       dt=_horizon(0.06), noisy=st.booleans())
def test_contains_simulated_motion_with_moving_shoulder_frame(seed, kind, t_a, dt, noisy) -> None:
    rng = np.random.default_rng(seed)
    h = 5e-4
    t_a, t_b = round(t_a / h) * h, round((t_a + dt) / h) * h  # on the simulation grid
    p0, pd0 = random_state(rng, SIM)
    ts, P = simulate(rng, p0, pd0, SIM, max(t_b, 0.004), dt=h, kind=kind)
    _frame_bounds_hold(ts, P)
    p_est, pd_est = p0.copy(), pd0.copy()
    if noisy:  # arm joint estimates off by at most the stated uncertainties
        arm = np.r_[R1:R1 + 4, L1:L1 + 4]
        p_est[arm] += rng.uniform(-1, 1, 8) * PRM.joint_position_uncertainty
        pd_est[arm] += rng.uniform(-1, 1, 8) * PRM.joint_velocity_uncertainty
    est = HumanEstimate.from_joint_state(MODEL, p_est, pd_est)
    # the Cartesian shoulder velocity the predictor uses is the true one here (exact torso state)
    vols = {v.part: v for v in JointSpacePredictor(PRM).predict(est, t_a, t_b)}
    sel = (ts >= t_a - 1e-9) & (ts <= t_b + 1e-9)
    pts = MODEL.points(P[sel])
    for part, (idx, r) in PARTS.items():
        d = point_hull_distance(pts[:, idx].reshape(-1, 3), vols[part].vertices) - (vols[part].radius - r)
        assert d.max() <= 1e-6, (part, d.max())


def test_error_ball_grows_with_t_b_squared_and_interval_is_absolute() -> None:
    p = np.r_[np.zeros(7), 2.0, np.zeros(3), 2.0]
    pd = np.zeros(N_DOF)
    pd[R1 + 1] = 5.0  # right shoulder flexing fast
    est = HumanEstimate.from_joint_state(MODEL, p, pd)
    pred = JointSpacePredictor()
    a = {v.part: v for v in pred.predict(est, 0.04, 0.05)}
    b = {v.part: v for v in pred.predict(est, 0.0, 0.01)}
    # the elbow at t = 0.045 (constant speed, admissible) is inside [0.04, 0.05], not inside [0, 0.01]
    q = p + pd * 0.045
    elbow = MODEL.points(q)[PointIndex.R_ELBOW][None]
    core_a = point_hull_distance(elbow, a["r_upper_arm"].vertices) - (a["r_upper_arm"].radius - PRM.arm_radius)
    core_b = point_hull_distance(elbow, b["r_upper_arm"].vertices) - (b["r_upper_arm"].radius - PRM.arm_radius)
    assert core_a[0] <= 1e-9 and core_b[0] > 0.02
    assert a["head"].radius > b["head"].radius


def test_labels_and_protocol() -> None:
    est = HumanEstimate.from_joint_state(MODEL, np.r_[np.zeros(7), 2.0, np.zeros(3), 2.0], np.zeros(N_DOF), human_id=7)
    pred = JointSpacePredictor()
    assert isinstance(pred, OccupancyPredictor) and pred.name == "js"
    vols = pred.predict(est, 0.0083, 0.0167)
    assert {v.part for v in vols} == set(PARTS)
    assert all(v.model == "js" and v.group == f"h7/{v.part}" for v in vols)
    assert len(JointSpacePredictor(JointSpaceParams(hand_radius=0.0)).predict(est, 0, 0.01)) == 6


def test_params_validation() -> None:
    with pytest.raises(ConfigurationError, match="shoulder_acc_max"):
        JointSpaceParams(shoulder_acc_max=-1.0)
    with pytest.raises(ConfigurationError):
        JointSpaceParams(alpha1="x")  # type: ignore[arg-type]
    with pytest.raises(ConfigurationError):
        JointSpaceParams(max_arc=4.0)
    assert JointSpaceParams.default().arm_radius == 0.1 and JointSpaceParams.default().hand_radius == 0.205


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), t_b=st.floats(0.005, 0.05), extra=_horizon(0.03))
def test_nesting_longer_horizon(seed: int, t_b: float, extra: float) -> None:
    """Exact mode (one triangle per arc, no sagitta balls): a longer horizon never gives a smaller set."""
    rng = np.random.default_rng(seed)
    prm = JointSpaceParams(max_arc=3.1, sagitta_tol=0.0)
    p0, pd0 = random_state(rng, SIM, speed_scale=0.2)
    est = HumanEstimate.from_joint_state(MODEL, p0, pd0)
    small = JointSpacePredictor(prm).predict(est, 0.0, t_b)
    big = JointSpacePredictor(prm).predict(est, 0.0, t_b + extra)
    for s, b in zip(small, big):
        assert s.part == b.part
        assert point_hull_distance(s.vertices, b.vertices).max() <= b.radius - s.radius + 1e-6
