"""HumanModel: FK geometry, Jacobians and accelerations vs finite differences, IK∘FK = id."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.human.limits import HumanLimits, alpha2_range, alpha3_range
from safe_traj.human.model import (
    BODY_PARTS, DIMENSION_NAMES, N_DOF, HumanDimensions, HumanDof, HumanModel, PointIndex,
    inverse_kinematics, L1, L2, L3, L4, R1, R2, R3, R4, RHO, THETA, X, Y,
)

MODEL = HumanModel()
D = MODEL.dimensions


def random_admissible(rng: np.random.Generator, margin: float = 0.0) -> np.ndarray:
    """A random admissible configuration; ``margin`` (rad) keeps away from the IK singularities."""
    p = np.zeros(N_DOF)
    p[X], p[Y] = rng.uniform(-3, 3, 2)
    p[THETA] = rng.uniform(-np.pi, np.pi)
    p[RHO] = rng.uniform(-np.pi / 6, np.pi / 2)
    for i1, i2, i3, i4 in ((R1, R2, R3, R4), (L1, L2, L3, L4)):
        while True:
            a1 = rng.uniform(-np.pi / 20, 8 * np.pi / 9)
            lo, hi = alpha2_range(a1)
            a2 = rng.uniform(lo, hi)
            if abs(np.cos(a2)) < margin:
                continue
            lo3, hi3 = alpha3_range(a1, a2)
            lo3, hi3 = max(lo3, -np.pi + margin), min(hi3, np.pi - margin)
            if lo3 >= hi3:
                continue
            a3 = rng.uniform(lo3, hi3)
            a4 = rng.uniform(np.pi / 9, np.pi - margin)
            break
        p[[i1, i2, i3, i4]] = a1, a2, a3, a4
    return p


def test_neutral_pose_geometry() -> None:
    p = np.zeros(N_DOF)
    p[[R4, L4]] = np.pi  # arms hanging straight
    pts = MODEL.points(p)
    assert np.allclose(pts[PointIndex.HIP], [0, 0, D.hip_height])
    assert np.allclose(pts[PointIndex.NECK], [0, 0, D.hip_height + D.torso_length])
    assert np.allclose(pts[PointIndex.HEAD], [0, 0, D.hip_height + D.torso_length + D.head_length])
    assert pts[PointIndex.R_SHOULDER][1] == pytest.approx(-D.shoulder_half_width)  # right is -y (left is +y)
    assert np.allclose(pts[PointIndex.R_WRIST], pts[PointIndex.R_SHOULDER] - [0, 0, D.arm_length])


def test_angle_conventions() -> None:
    base = np.zeros(N_DOF)
    base[[R4, L4]] = np.pi
    # rho > 0 bends forward (+x at theta = 0)
    p = base.copy(); p[RHO] = 0.3
    assert MODEL.points(p)[PointIndex.HEAD][0] > 0
    # alpha1 > 0 raises each arm sideways away from the body
    p = base.copy(); p[R1] = p[L1] = np.pi / 2
    pts = MODEL.points(p)
    assert np.allclose(pts[PointIndex.R_ELBOW] - pts[PointIndex.R_SHOULDER], [0, -D.upper_arm_length, 0], atol=1e-12)
    assert np.allclose(pts[PointIndex.L_ELBOW] - pts[PointIndex.L_SHOULDER], [0, D.upper_arm_length, 0], atol=1e-12)
    # alpha2 > 0 raises the arm forward
    p = base.copy(); p[R2] = np.pi / 2
    pts = MODEL.points(p)
    assert np.allclose(pts[PointIndex.R_ELBOW] - pts[PointIndex.R_SHOULDER], [D.upper_arm_length, 0, 0], atol=1e-12)
    # alpha4 = pi/2: forearm forward; alpha3 > 0 turns it towards the midline
    p = base.copy(); p[R4] = p[L4] = np.pi / 2; p[R3] = p[L3] = 0.4
    pts = MODEL.points(p)
    assert (pts[PointIndex.R_WRIST] - pts[PointIndex.R_ELBOW])[1] > 0
    assert (pts[PointIndex.L_WRIST] - pts[PointIndex.L_ELBOW])[1] < 0
    # heading: theta = pi/2 faces +y, the right shoulder moves to +x
    p = base.copy(); p[THETA] = np.pi / 2
    assert MODEL.points(p)[PointIndex.R_SHOULDER][0] == pytest.approx(D.shoulder_half_width)


def test_mirror_symmetry() -> None:
    rng = np.random.default_rng(3)
    p = random_admissible(rng)
    p[[X, Y, THETA]] = 0.0
    p[[L1, L2, L3, L4]] = p[[R1, R2, R3, R4]]
    pts = MODEL.points(p)
    mirrored = pts[[PointIndex.R_SHOULDER, PointIndex.R_ELBOW, PointIndex.R_WRIST]] * [1, -1, 1]
    assert np.allclose(mirrored, pts[[PointIndex.L_SHOULDER, PointIndex.L_ELBOW, PointIndex.L_WRIST]])


def test_segment_lengths_preserved() -> None:
    rng = np.random.default_rng(0)
    P = MODEL.points(np.stack([rng.normal(size=N_DOF) * 2 for _ in range(50)]))
    for a, b, L in ((PointIndex.R_SHOULDER, PointIndex.R_ELBOW, D.upper_arm_length),
                    (PointIndex.L_ELBOW, PointIndex.L_WRIST, D.forearm_length),
                    (PointIndex.HIP, PointIndex.NECK, D.torso_length)):
        assert np.allclose(np.linalg.norm(P[:, a] - P[:, b], axis=1), L)
    assert np.allclose(P[:, PointIndex.HIP, 2], D.hip_height)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_jacobian_matches_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p = rng.uniform(-3, 3, N_DOF)
    J = MODEL.point_jacobians(p)
    eps = 1e-6
    E = np.eye(N_DOF) * eps
    Jn = np.stack([(MODEL.points(p + E[j]) - MODEL.points(p - E[j])) / (2 * eps) for j in range(N_DOF)], axis=-1)
    assert np.allclose(J, Jn, atol=1e-7)


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1))
def test_point_kinematics_match_finite_differences(seed: int) -> None:
    rng = np.random.default_rng(seed)
    p, pd, pdd = rng.uniform(-3, 3, N_DOF), rng.normal(size=N_DOF), rng.normal(size=N_DOF)
    pos, vel, acc = MODEL.point_kinematics(p, pd, pdd)

    def traj(t: float) -> np.ndarray:
        return MODEL.points(p + pd * t + 0.5 * pdd * t * t)

    h = 1e-4
    assert np.allclose(pos, traj(0.0))
    assert np.allclose(vel, (traj(h) - traj(-h)) / (2 * h), atol=1e-6)
    # central second difference: O(h^2) truncation, O(eps/h^2) rounding ~ 1e-8
    assert np.allclose(acc, (traj(h) - 2 * traj(0.0) + traj(-h)) / h**2, atol=1e-5)
    # the drift term matters: J pddot alone is wrong unless pdot = 0
    J = MODEL.point_jacobians(p)
    assert not np.allclose(acc, np.einsum("pij,j->pi", J, pdd), atol=1e-3)


def test_batched_equals_single() -> None:
    rng = np.random.default_rng(1)
    P = rng.normal(size=(7, N_DOF))
    assert np.allclose(MODEL.points(P), np.stack([MODEL.points(p) for p in P]))
    assert np.allclose(MODEL.point_jacobians(P), np.stack([MODEL.point_jacobians(p) for p in P]))


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.floats(1.4, 2.0))
def test_ik_inverts_fk_on_admissible_configurations(seed: int, stature: float) -> None:
    rng = np.random.default_rng(seed)
    model = HumanModel(HumanDimensions.from_stature(stature))
    p = random_admissible(rng, margin=0.05)
    q, dims = inverse_kinematics(model.points(p))
    d = np.angle(np.exp(1j * (q - p)))  # angle difference
    d[[X, Y]] = q[[X, Y]] - p[[X, Y]]
    assert np.allclose(d, 0.0, atol=1e-7), (p, q)
    assert np.allclose(dims.as_vector(), model.dimensions.as_vector(), atol=1e-9)
    assert HumanLimits.ragaglia2018().is_admissible(q, tol=1e-7)


def test_ik_reproduces_points_at_singularities() -> None:
    p = np.zeros(N_DOF)
    p[[R4, L4]] = np.pi  # straight elbows: alpha3 undefined
    p[R2] = np.pi / 2  # right arm along the forward axis: alpha1 undefined
    q, dims = inverse_kinematics(MODEL.points(p))
    assert np.allclose(HumanModel(dims).points(q), MODEL.points(p), atol=1e-9)


def test_dimensions_validation_and_vector_roundtrip() -> None:
    d = HumanDimensions.default()
    assert HumanDimensions.from_vector(d.as_vector()) == d
    assert len(DIMENSION_NAMES) == 6
    with pytest.raises(ConfigurationError, match="torso_length"):
        HumanDimensions(0.9, -0.5, 0.2, 0.2, 0.3, 0.25)
    with pytest.raises(ConfigurationError):
        HumanDimensions(0.9, float("nan"), 0.2, 0.2, 0.3, 0.25)
    with pytest.raises(InputError):
        HumanDimensions.from_vector(np.ones(5))


def test_bad_inputs() -> None:
    with pytest.raises(InputError):
        MODEL.points(np.zeros(11))
    with pytest.raises(InputError):
        MODEL.points(np.full(12, np.nan))
    with pytest.raises(InputError):
        inverse_kinematics(np.zeros((8, 3)))
    with pytest.raises(AttributeError):
        MODEL.foo = 1  # type: ignore[attr-defined]


def test_body_capsules() -> None:
    p = np.zeros(N_DOF)
    vols = MODEL.body_capsules(p, human_id=2)
    assert [v.part for v in vols] == list(BODY_PARTS)
    assert {v.part: v.radius for v in vols} == {"head": 0.12, "thorax": 0.15, "r_upper_arm": 0.07,
                                                 "r_forearm": 0.07, "l_upper_arm": 0.07, "l_forearm": 0.07}
    assert all(v.model == "body" and v.group == f"h2/{v.part}" for v in vols)
    assert int(HumanDof.L4) == 11


def test_estimate_from_joint_state() -> None:
    from safe_traj.human.state import HumanEstimate

    rng = np.random.default_rng(5)
    p, pd, pdd = rng.normal(size=N_DOF), rng.normal(size=N_DOF), rng.normal(size=N_DOF)
    est = HumanEstimate.from_joint_state(MODEL, p, pd, pdd, t=1.5, human_id=3, position_error_bound=0.01)
    pos, vel, acc = MODEL.point_kinematics(p, pd, pdd)
    assert np.allclose(est.points, pos) and np.allclose(est.point_velocities, vel)
    assert np.allclose(est.point_accelerations, acc)
    assert est.t == 1.5 and est.human_id == 3 and np.allclose(est.position_error(), 0.01)
    assert not est.p.flags.writeable
    with pytest.raises(InputError):
        HumanEstimate.from_joint_state(MODEL, p, pd, position_error_bound=-1.0)
    with pytest.raises(InputError):
        HumanEstimate(0.0, 0, np.zeros(11), pd, pdd, D, pos, vel, acc)


def test_single_frames_match_batched() -> None:
    rng = np.random.default_rng(11)
    for _ in range(20):
        p = rng.uniform(-3, 3, N_DOF)
        a, b = MODEL.frames(p), MODEL.frames_single(p)
        for f in ("points", "axes", "origins", "R_torso"):
            assert np.allclose(getattr(a, f), getattr(b, f), atol=1e-12), f
