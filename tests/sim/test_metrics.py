"""Metric files (schema, atomic writes, partial runs) and the ground-truth geometry behind them."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_traj.sim import metrics as M
from safe_traj.sim.loop import run_simulation
from safe_traj.geometry.volume import SweptVolume

from .helpers import near_worker

coord = st.floats(-1.0, 1.0, allow_nan=False)
vec = st.tuples(coord, coord, coord).map(np.array)


@settings(max_examples=60, deadline=None)
@given(p=vec, q=vec, a=vec, b=vec, c=vec)
def test_segment_triangle_distance_matches_dense_sampling(p, q, a, b, c):
    if np.linalg.norm(np.cross(b - a, c - a)) < 1e-3:
        return
    d = M.segment_triangle_distance(p[None], q[None], a, b, c)[0]
    s = np.linspace(0, 1, 41)
    seg = p + s[:, None] * (q - p)
    u, v = np.meshgrid(s, s)
    m = (u + v) <= 1
    tri = a + u[m][:, None] * (b - a) + v[m][:, None] * (c - a)
    brute = np.min(np.linalg.norm(seg[:, None] - tri[None], axis=2))
    assert d <= brute + 1e-9  # never larger than any sampled pair (exact minimum)
    assert d >= brute - 0.1 * (np.linalg.norm(q - p) + np.linalg.norm(b - a) + np.linalg.norm(c - a)) / 2  # sampling gap


def test_true_separation_of_touching_and_separate_capsules():
    ra, rb, rr = np.array([[0.0, 0, 0]]), np.array([[1.0, 0, 0]]), np.array([0.1])
    head = SweptVolume.capsule([0.5, 0, 0.3], [0.5, 0, 0.6], 0.12)
    assert M.true_separation(ra, rb, rr, [head]) == pytest.approx(0.3 - 0.1 - 0.12)
    thorax = SweptVolume(np.array([[0.5, -0.2, 0.5], [0.5, 0.2, 0.5], [0.5, 0.0, 1.0]]), 0.15)
    assert M.true_separation(ra, rb, rr, [thorax]) == pytest.approx(0.5 - 0.1 - 0.15)
    crossing = SweptVolume(np.array([[0.5, -0.2, -0.1], [0.5, 0.2, -0.1], [0.5, 0.0, 1.0]]), 0.15)
    assert M.true_separation(ra, rb, rr, [crossing]) == pytest.approx(-0.25)


def test_row_checker_flags_an_approach_and_accepts_rest(irb140):
    d = irb140.create_data()
    q = np.array([0.0, 0.3, 0.0, 0.0, 1.2, 0.0])
    irb140.forward(d, q, np.zeros(6))
    L = np.linalg.norm(d.r_b - d.r_a, axis=1)
    chk = M.RowChecker(irb140.capsule_radii, L, irb140.moving_capsules, 0.377, 0.02)
    tip = d.r_b[-1]
    vol = SweptVolume.ball(tip + np.array([0.0, 0.0, -0.3]), 0.05)
    J = d.J_b[-1]
    w_toward = np.linalg.lstsq(J, np.array([0.0, 0.0, -2.0]), rcond=None)[0]
    assert chk.max_violation(d.r_a, d.r_b, d.J_a, d.J_b, w_toward, [vol]) > 1e-3
    assert chk.max_violation(d.r_a, d.r_b, d.J_a, d.J_b, np.zeros(6), [vol]) <= 0.0
    # an alternatives group is fine as soon as one member's rows hold
    far = SweptVolume.ball(tip + np.array([0.0, 0.0, -0.3]), 0.05, group="g")
    near = SweptVolume.ball(tip + np.array([0.0, 0.0, 3.0]), 0.05, group="g")
    w_up = -w_toward
    assert chk.max_violation(d.r_a, d.r_b, d.J_a, d.J_b, w_up, [far, near]) <= 0.0


def _independent_max_violation(d, radii, moving, Ts, margin, w, balls):
    """eqs. (12)-(16) written out per link and ball, the distance from segment-point geometry."""
    worst, by_group = -np.inf, {}
    for l in moving:
        a, b = d.r_a[l], d.r_b[l]
        per = {}
        for j, (c, r, g) in enumerate(balls):
            t = np.clip(np.dot(c - a, b - a) / max(np.dot(b - a, b - a), 1e-300), 0.0, 1.0)
            dist = np.linalg.norm(a + t * (b - a) - c) - radii[l] - r
            f = max(dist - margin, 0.0) ** 2
            rows = [Ts * ((c - a) @ d.J_a[l]), Ts * ((c - a) @ d.J_b[l] - (b - a) @ d.J_a[l])]
            # a volume whose rows all have lhs <= 0 holds whatever f >= 0 is (reported as -inf)
            e = max((row @ w - f) / max(np.linalg.norm(row), 1e-12) for row in rows)
            per[j] = e if max(row @ w for row in rows) > 0 else -np.inf
        for j, (_, _, g) in enumerate(balls):
            if g is None:
                worst = max(worst, per[j])
        for g in {g for _, _, g in balls if g is not None}:
            worst = max(worst, min(per[j] for j, (_, _, gg) in enumerate(balls) if gg == g))
    return worst


def test_row_checker_equals_an_independent_per_vertex_formulation(irb140):
    """The vectorised checker against eqs. (12)-(16) per link and ball (random states, groups)."""
    rng = np.random.default_rng(3)
    d = irb140.create_data()
    L = None
    for trial in range(60):
        q = rng.uniform(-1.0, 1.0, 6)
        irb140.forward(d, q, np.zeros(6))
        if L is None:
            L = np.linalg.norm(d.r_b - d.r_a, axis=1)
            chk = M.RowChecker(irb140.capsule_radii, L, irb140.moving_capsules, 0.377, 0.02)
        balls = []
        for k in range(int(rng.integers(1, 7))):
            c = d.r_b[int(rng.integers(0, len(L)))] + rng.normal(0.0, 0.4, 3)
            balls.append((c, float(rng.uniform(0.02, 0.2)), (None, "g1", "g2")[int(rng.integers(0, 3))]))
        vols = [SweptVolume.ball(c, r, group=g or "") for c, r, g in balls]
        w = rng.normal(0.0, 2.0, 6)
        got = chk.max_violation(d.r_a, d.r_b, d.J_a, d.J_b, w, vols)
        want = _independent_max_violation(d, irb140.capsule_radii, irb140.moving_capsules, 0.377, 0.02, w, balls)
        if np.isfinite(want):
            assert got == pytest.approx(want, abs=1e-9), trial
        else:
            assert got == want, trial


def test_atomic_json_leaves_no_temp_and_replaces(tmp_path):
    f = tmp_path / "m.json"
    M.write_json_atomic(f, {"a": 1, "x": float("inf")})
    M.write_json_atomic(f, {"a": 2})
    assert json.loads(f.read_text()) == {"a": 2}
    assert [p.name for p in tmp_path.iterdir()] == ["m.json"]


def test_run_folder_schema(tmp_path):
    res = run_simulation(near_worker(), 0, tmp_path, max_duration_s=0.4)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert set(M.METRICS_KEYS) <= set(m)
    assert m["partial"] is False
    assert set(m["tick_ms"]) >= {"median", "p99"}
    with open(tmp_path / "ticks.csv", newline="") as f:
        rows = list(csv.reader(f))
    header = rows[0]
    assert header[: len(M.TICK_COLUMNS)] == list(M.TICK_COLUMNS)
    assert len(rows) - 1 == m["ticks"] == res.metrics["ticks"] == 100
    assert all(len(r) == len(header) for r in rows)
    vj = json.loads((tmp_path / "volumes.json").read_text())
    assert vj["snapshots"] and "vertices" in vj["snapshots"][-1]["volumes"][0]
    pd = pytest.importorskip("pandas")
    df = pd.read_csv(tmp_path / "ticks.csv")
    assert len(df) == 100 and df["t"].is_monotonic_increasing


def test_interrupted_run_is_marked_partial(tmp_path):
    calls = []

    def stop(_state):
        calls.append(1)
        if len(calls) > 3:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_simulation(near_worker(), 0, tmp_path, observer=stop, observe_every=5, max_duration_s=2.0)
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["partial"] is True
    assert 0 < m["ticks"] < 500
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no temp files left
    with open(tmp_path / "ticks.csv", newline="") as f:
        assert len(list(csv.reader(f))) == m["ticks"] + 1


def test_metrics_file_exists_as_partial_while_running(tmp_path):
    seen = {}

    def peek(_state):
        if not seen:
            seen.update(json.loads((tmp_path / "metrics.json").read_text()))

    run_simulation(near_worker(), 0, tmp_path, observer=peek, max_duration_s=0.1)
    assert seen["partial"] is True and "pieces_placed" not in seen
    assert json.loads((tmp_path / "metrics.json").read_text())["partial"] is False


def test_stopped_near_fractions_and_the_body_at_arm_breakdown():
    """summarise on hand-made columns: 10 active ticks near the occupancy, 6 stopped, of which 2
    with the true body within 0.1 m; a dwell tick and a far tick do not count."""
    from safe_traj.sim.metrics import summarise

    n = 12
    cols = {"t": np.arange(n) * 0.004, "in_dwell": np.zeros(n), "done": np.zeros(n), "stopped": np.zeros(n),
            "min_volume_distance": np.full(n, 0.2), "min_true_distance": np.full(n, 0.4),
            "path_deviation": np.zeros(n)}
    cols["in_dwell"][10] = 1
    cols["min_volume_distance"][11] = 0.9  # far: not near
    cols["stopped"][[0, 1, 2, 3, 4, 5, 10, 11]] = 1
    cols["min_true_distance"][[0, 1]] = [0.05, -0.02]  # at the arm, and inside it
    cols["min_true_distance"][6] = 0.0  # at the arm but moving: not stopped
    m = summarise(cols, dt=0.004)
    assert m["stopped_within_0p5m_fraction"] == pytest.approx(6 / 10)
    assert m["stopped_within_0p5m_body_at_arm_fraction"] == pytest.approx(2 / 10)
