"""Ragaglia predictors ("ragaglia", "ragaglia_pos"): soundness against simulated admissible motion,
corner configurations of the joint box, nesting, absolute [t_a, t_b], labels."""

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
from safe_traj.geometry.distance import point_hull_distance
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import BODY_PARTS, BODY_PART_POINT_INDICES, TABLE2_RADII, HumanModel, THETA, X, Y
from safe_traj.human.occupancy import OccupancyPredictor
from safe_traj.human.occupancy.ragaglia import LIMB_CHAINS, RagagliaParams, RagagliaPredictor
from safe_traj.human.state import HumanEstimate

MODEL = HumanModel()
_T1 = HumanLimits.ragaglia2018()
BOX = HumanLimits(**{n: getattr(_T1, n) for n in ("x", "y", "theta", "rho", "r1", "r2", "r3", "r4", "l1", "l2",
                                                   "l3", "l4")}, coupled_shoulder=False)


def core_distance(vol, pts: np.ndarray, part: str) -> np.ndarray:
    """Distance of skeleton-segment points beyond the volume's core (radius minus the part's own
    radius): <= 0 means the whole body capsule at those points is inside the volume."""
    return point_hull_distance(pts, vol.vertices) - (vol.radius - TABLE2_RADII[part])


def check_contains(vols, P: np.ndarray, tol: float = 1e-6) -> None:
    by_part = {v.part: v for v in vols}
    pts = MODEL.points(P)  # (n, 9, 3)
    for part in BODY_PARTS:
        idx = list(BODY_PART_POINT_INDICES[part])
        seg = pts[:, idx]  # vertices of the body part's core; samples along the segments are convex combos
        w = np.linspace(0, 1, 5)
        samples = [seg.reshape(-1, 3)]
        if len(idx) >= 2:
            samples.append((seg[:, :1] * (1 - w)[None, :, None] + seg[:, 1:2] * w[None, :, None]).reshape(-1, 3))
        d = core_distance(by_part[part], np.vstack(samples), part)
        assert d.max() <= tol, (part, d.max())


@pytest.mark.parametrize("velocity_only", [False, True])
@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), kind=st.sampled_from(["bang", "random"]), t_a=_horizon(0.3),
       dt=_horizon(0.4), triangles_only=st.booleans())
def test_contains_simulated_admissible_motion(velocity_only, seed, kind, t_a, dt, triangles_only) -> None:
    rng = np.random.default_rng(seed)
    t_b = t_a + dt
    prm = RagagliaParams(limits=BOX, velocity_only=velocity_only,
                         sagitta_tol=0.0 if triangles_only else 0.001,
                         base_capsule_tol=0.0 if triangles_only else 0.02)
    pred = RagagliaPredictor(prm)
    p0, pd0 = random_state(rng, BOX)
    est = HumanEstimate.from_joint_state(MODEL, p0, pd0)
    vols = pred.predict(est, t_a, t_b)
    ts, P = simulate(rng, p0, pd0, BOX, t_b, dt=4e-3, kind=kind)
    check_contains(vols, P[ts >= t_a - 1e-12])


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), t_b=st.floats(0.05, 0.5))
def test_contains_every_corner_of_the_joint_box(seed: int, t_b: float) -> None:
    """All 2^k corners of each limb's DOF box (plus interior samples), at every vertex of the
    base displacement polygon, are inside the limb's volume."""
    rng = np.random.default_rng(seed)
    pred = RagagliaPredictor(RagagliaParams(limits=BOX))
    p0, pd0 = random_state(rng, BOX)
    est = HumanEstimate.from_joint_state(MODEL, p0, pd0)
    vols = {v.part: v for v in pred.predict(est, 0.0, t_b)}
    lo, hi = pred.joint_intervals(est, 0.0, t_b)
    base = pred.base_polygon(est, 0.0, t_b)
    for part in BODY_PARTS:
        chain = list(LIMB_CHAINS[part])
        k = len(chain)
        corners = ((np.arange(2**k)[:, None] >> np.arange(k)) & 1).astype(float)
        u = np.vstack([corners, rng.uniform(0, 1, size=(32, k))])
        P = np.tile(p0, (len(u), 1))
        P[:, chain] = lo[chain] + u * (hi[chain] - lo[chain])
        pts = MODEL.points(P)[:, list(BODY_PART_POINT_INDICES[part])].reshape(-1, 3)
        allpts = (pts[:, None, :] + base[None, :, :]).reshape(-1, 3)
        assert core_distance(vols[part], allpts, part).max() <= 1e-6


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), t_b=st.floats(0.05, 0.3), extra=_horizon(0.3))
def test_nesting_longer_horizon_and_larger_bounds(seed: int, t_b: float, extra: float) -> None:
    """Exact mode (triangles, exact base polygon, one triangle per arc): a longer horizon or
    larger acceleration bounds never give a smaller volume."""
    rng = np.random.default_rng(seed)
    prm = RagagliaParams(limits=BOX, max_arc=3.1, sagitta_tol=0.0, base_capsule_tol=0.0)
    p0, pd0 = random_state(rng, BOX, speed_scale=0.3)
    est = HumanEstimate.from_joint_state(MODEL, p0, pd0)
    small = RagagliaPredictor(prm).predict(est, 0.0, t_b)
    big = RagagliaPredictor(prm).predict(est, 0.0, t_b + extra)
    scale = 1.5
    wide = HumanLimits(**{n: type(getattr(BOX, n))(
        getattr(BOX, n).pos_min, getattr(BOX, n).pos_max, getattr(BOX, n).vel_min, getattr(BOX, n).vel_max,
        getattr(BOX, n).acc_min * scale, getattr(BOX, n).acc_max * scale, getattr(BOX, n).periodic)
        for n in ("x", "y", "theta", "rho", "r1", "r2", "r3", "r4", "l1", "l2", "l3", "l4")}, coupled_shoulder=False)
    larger = RagagliaPredictor(RagagliaParams(limits=wide, max_arc=3.1, sagitta_tol=0.0, base_capsule_tol=0.0)).predict(
        est, 0.0, t_b)
    for s, b, l in zip(small, big, larger):
        assert point_hull_distance(s.vertices, b.vertices).max() <= b.radius - s.radius + 1e-6
        assert point_hull_distance(s.vertices, l.vertices).max() <= l.radius - s.radius + 1e-6


def test_absolute_interval() -> None:
    """A forearm rotating at full elbow speed: [t_a, t_b] is absolute, not a duration."""
    p0 = np.zeros(12)
    p0[[7, 11]] = np.pi / 2
    pd0 = np.zeros(12)
    pd0[7] = BOX.r4.vel_max  # right elbow extending at max speed; stays at max speed (a = 0 admissible)
    est = HumanEstimate.from_joint_state(MODEL, p0, pd0)
    pred = RagagliaPredictor(RagagliaParams(limits=BOX))
    t_a, t_b = 0.3, 0.35
    vols = {v.part: v for v in pred.predict(est, t_a, t_b)}
    for t in np.linspace(t_a, t_b, 9):
        p = p0 + pd0 * t
        wr = MODEL.points(p)[list(BODY_PART_POINT_INDICES["r_forearm"])]
        assert core_distance(vols["r_forearm"], wr, "r_forearm").max() <= 1e-9
    # the start configuration is not reachable in [0.3, 0.35]: the volume excludes its wrist
    wr0 = MODEL.points(p0)[5]
    assert core_distance(vols["r_forearm"], wr0[None], "r_forearm")[0] > 0.01
    # the duration-bug volume ([0, 0.05]) would not contain the wrist at t = 0.325
    bug = {v.part: v for v in pred.predict(est, 0.0, t_b - t_a)}
    wr_mid = MODEL.points(p0 + pd0 * 0.325)[5]
    assert core_distance(bug["r_forearm"], wr_mid[None], "r_forearm")[0] > 0.01


def test_labels_protocol_and_bad_input() -> None:
    est = HumanEstimate.from_joint_state(MODEL, np.r_[np.zeros(7), 2.0, np.zeros(3), 2.0], np.zeros(12), human_id=4)
    for pred, name in ((RagagliaPredictor(), "ragaglia"), (RagagliaPredictor(RagagliaParams(velocity_only=True)), "ragaglia_pos")):
        assert isinstance(pred, OccupancyPredictor) and pred.name == name
        vols = pred.predict(est, 0.0, 0.377)
        assert [v.part for v in vols] == list(BODY_PARTS)
        assert all(v.model == name and v.group == f"h4/{v.part}" for v in vols)
        assert all(v.radius >= TABLE2_RADII[v.part] for v in vols)
        with pytest.raises(InputError):
            pred.predict(est, 0.3, 0.2)
        with pytest.raises(InputError):
            pred.predict(est, -0.1, 0.2)
    with pytest.raises(Exception):
        RagagliaParams(max_arc=np.pi)


def test_velocity_only_variant_is_larger_for_a_still_human() -> None:
    """Fig. 17: for slow motion the position+velocity variant is much smaller than ref. [26]'s."""
    est = HumanEstimate.from_joint_state(MODEL, np.r_[np.zeros(7), 2.0, np.zeros(3), 2.0], np.zeros(12))
    exact = dict(sagitta_tol=0.0, base_capsule_tol=0.0)  # same radii: compare the cores
    a = {v.part: v for v in RagagliaPredictor(RagagliaParams(**exact)).predict(est, 0.0, 0.377)}
    b = {v.part: v for v in RagagliaPredictor(RagagliaParams(velocity_only=True, **exact)).predict(est, 0.0, 0.377)}
    for part in BODY_PARTS:
        assert point_hull_distance(a[part].vertices, b[part].vertices).max() <= b[part].radius - a[part].radius + 1e-6
    ext_a = np.ptp(a["r_forearm"].vertices, axis=0).max()
    ext_b = np.ptp(b["r_forearm"].vertices, axis=0).max()
    assert ext_b > 2 * ext_a


def test_position_error_bound_enlarges_radius() -> None:
    p = np.r_[np.zeros(7), 2.0, np.zeros(3), 2.0]
    e0 = HumanEstimate.from_joint_state(MODEL, p, np.zeros(12))
    e1 = HumanEstimate.from_joint_state(MODEL, p, np.zeros(12), position_error_bound=0.05)
    r0 = [v.radius for v in RagagliaPredictor().predict(e0, 0, 0.2)]
    r1 = [v.radius for v in RagagliaPredictor().predict(e1, 0, 0.2)]
    assert np.allclose(np.array(r1) - np.array(r0), 0.05)


def test_velocity_error_bound_enlarges_radius_with_t_b() -> None:
    p = np.r_[np.zeros(7), 2.0, np.zeros(3), 2.0]
    e0 = HumanEstimate.from_joint_state(MODEL, p, np.zeros(12))
    e1 = HumanEstimate.from_joint_state(MODEL, p, np.zeros(12), velocity_error_bound=0.1)
    r0 = [v.radius for v in RagagliaPredictor().predict(e0, 0.1, 0.2)]
    r1 = [v.radius for v in RagagliaPredictor().predict(e1, 0.1, 0.2)]
    assert np.allclose(np.array(r1) - np.array(r0), 0.1 * 0.2)


def test_uncertain_velocity_adds_positions_only_alternatives() -> None:
    """A large velocity error bound (a track that just started) adds the ragaglia_pos volumes as
    alternatives of the same groups; a small one does not."""
    p = np.r_[np.zeros(7), 2.0, np.zeros(3), 2.0]
    small = HumanEstimate.from_joint_state(MODEL, p, np.zeros(12), velocity_error_bound=0.1)
    big = HumanEstimate.from_joint_state(MODEL, p, np.zeros(12), velocity_error_bound=2.0)
    pred = RagagliaPredictor()
    assert [v.model for v in pred.predict(small, 0.0, 0.4)] == ["ragaglia"] * 6
    vols = pred.predict(big, 0.0, 0.4)
    assert sorted({v.model for v in vols}) == ["ragaglia", "ragaglia_pos"]
    groups = {v.group for v in vols if v.model == "ragaglia"}
    assert groups == {v.group for v in vols if v.model == "ragaglia_pos"}
    never = RagagliaPredictor(RagagliaParams(positions_only_alternative_m=float("inf")))
    assert len(never.predict(big, 0.0, 0.4)) == 6
    with pytest.raises(Exception):
        RagagliaParams(positions_only_alternative_m=-1.0)


def test_positions_only_variant_has_no_velocity_error_term() -> None:
    """ragaglia_pos sweeps every admissible velocity (ref. [26]): the estimated velocity and its
    error bound must not change its volumes (issue 12)."""
    p = np.r_[np.zeros(7), 2.0, np.zeros(3), 2.0]
    e0 = HumanEstimate.from_joint_state(MODEL, p, np.zeros(12))
    e1 = HumanEstimate.from_joint_state(MODEL, p, np.zeros(12), velocity_error_bound=0.5)
    pred = RagagliaPredictor(RagagliaParams(velocity_only=True))
    r0 = [v.radius for v in pred.predict(e0, 0.0, 0.4)]
    r1 = [v.radius for v in pred.predict(e1, 0.0, 0.4)]
    assert np.allclose(r1, r0)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), velocity_only=st.booleans(), t_b=st.floats(0.01, 0.6))
def test_base_offsets_enclose_the_base_polygon(seed: int, velocity_only: bool, t_b: float) -> None:
    """Capsule or rectangle replacing the walking polygon: conv(offsets) + B(r) contains it."""
    rng = np.random.default_rng(seed)
    pred = RagagliaPredictor(RagagliaParams(limits=BOX, velocity_only=velocity_only))
    p0, pd0 = random_state(rng, BOX)
    est = HumanEstimate.from_joint_state(MODEL, p0, pd0)
    poly = pred.base_polygon(est, 0.0, t_b)
    offsets, r = pred._base_offsets(pred.base_polygon(est, 0.0, t_b, hull=False))
    assert len(offsets) <= 4 and np.allclose(offsets[:, 2], 0.0)
    assert point_hull_distance(poly, offsets).max() <= r + 1e-12


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 2**32 - 1))
def test_arm_chain_structure_used_by_the_sweep(seed: int) -> None:
    """The arm sweep relies on: alpha1..alpha3 axes through the shoulder, the alpha3 axis along
    the upper arm (through the elbow), alpha4 through the elbow; rho, theta axes through the hip;
    the neck is the shoulders' midpoint (dropped from the thorax core)."""
    rng = np.random.default_rng(seed)
    p, _ = random_state(rng, BOX)
    fr = MODEL.frames_single(p)
    pts, axes, orig = fr.points[0], fr.axes[0], fr.origins[0]

    def on_line(x, o, u):
        r = x - o
        return np.linalg.norm(r - (r @ u) * u) <= 1e-12

    for (sh, el, _wr), dofs in (((3, 4, 5), (4, 5, 6, 7)), ((6, 7, 8), (8, 9, 10, 11))):
        for j in dofs[:3]:
            assert on_line(pts[sh], orig[j], axes[j])
        assert on_line(pts[el], orig[dofs[2]], axes[dofs[2]])
        assert on_line(pts[el], orig[dofs[3]], axes[dofs[3]])
    for j in (3, 2):  # RHO, THETA
        assert on_line(pts[2], orig[j], axes[j])
    assert np.allclose(pts[1], 0.5 * (pts[3] + pts[6]), atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), half_span=st.floats(1e-3, 1.2), sag=st.sampled_from([0.0, 0.005, 0.05]),
       wrist=st.booleans())
def test_arm_chain_encloses_every_joint_box_sample(seed: int, half_span: float, sag: float, wrist: bool) -> None:
    """Elbow and wrist for configurations in (and on the corners of) the alpha1..alpha4 box lie in
    conv(E) + B(s_el), conv(W) + B(s_wr) (relative to the shoulder)."""
    from safe_traj.human.occupancy.ragaglia import arm_chain

    rng = np.random.default_rng(seed)
    p0, _ = random_state(rng, BOX)
    dofs = [4, 5, 6, 7] if rng.uniform() < 0.5 else [8, 9, 10, 11]
    sh_i, el_i, wr_i = (3, 4, 5) if dofs[0] == 4 else (6, 7, 8)
    fr = MODEL.frames_single(p0)
    pts, axes = fr.points[0], fr.axes[0]
    dlo = -rng.uniform(0, half_span, 4)
    dhi = rng.uniform(0, half_span, 4)
    E, W, s_el, s_wr = arm_chain(pts[sh_i], pts[el_i], pts[wr_i], axes[dofs], dlo, dhi, np.pi / 4, sag, 400, wrist=wrist)
    corners = ((np.arange(16)[:, None] >> np.arange(4)) & 1).astype(float)
    u = np.vstack([corners, rng.uniform(0, 1, size=(48, 4))])
    P = np.tile(p0, (len(u), 1))
    P[:, dofs] = p0[dofs] + dlo + u * (dhi - dlo)
    q = MODEL.points(P)
    assert point_hull_distance(q[:, el_i] - pts[sh_i], E).max() <= s_el + 1e-9
    if wrist:
        assert point_hull_distance(q[:, wr_i] - pts[sh_i], W).max() <= s_wr + 1e-9
    else:
        assert len(W) == 0 and s_wr == 0.0
