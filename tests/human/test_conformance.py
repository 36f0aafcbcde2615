"""Conformance checking (Pereira Tables I/II) on synthetic recordings the test writes."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import pytest

from safe_traj.cli import main
from safe_traj.analysis import conformance as C
from safe_traj.human.estimation_offline import KalmanParameters
from safe_traj.human.occupancy.cartesian import CartesianParameters
from tests.human.test_recordings import IDX, smooth_motion, write_vicon

FAST = dict(volume_samples=2000, volume_stride=40)


@pytest.fixture()
def recording(tmp_path: Path) -> Path:
    pts = smooth_motion(240, 100.0, seed=1)
    pts[100, IDX["r_wrist"]] += [0.3, 0.0, 0.0]  # a glitch: detected, never checked against
    pts[150:154, IDX["l_elbow"]] = np.nan  # occlusion
    f = tmp_path / "rec" / "0.csv"
    f.parent.mkdir()
    write_vicon(f, pts)
    return f


def _rows(res, model):
    return [r for r in res.table1() if r["model"] == model]


def test_admissible_motion_is_fully_contained(recording, tmp_path):
    cfg = C.ConformanceConfig(models=("acc", "vel", "pos", "iso"), **FAST)
    res = C.run_conformance([recording.parent], cfg, show_progress=False)
    assert len(res.recordings) == 1 and not res.failed
    for m in ("acc", "vel", "pos", "iso", "cs"):
        for r in _rows(res, m):
            assert r["frames_checked"] > 150, r
            assert r["fraction_contained"] == 1.0 and r["recordings_accounted"] == 1, r
    # volumes grow with the horizon for the velocity and acceleration models
    for m in ("acc", "vel"):
        t2 = sorted((r["t_b_ms"], r["mean_volume_arms_m3"]) for r in res.table2() if r["model"] == m)
        vols = [v for _, v in t2]
        assert all(np.diff(vols) > 0), t2
        assert all(r["mean_volume_arms_m3"] <= r["mean_volume_body_m3"] + 1e-9 for r in res.table2())
    files = C.write_outputs(res, tmp_path / "out")
    for key in ("table1_csv", "table1_md", "table2_csv", "table2_md", "summary", "plot"):
        assert files[key].exists() and files[key].stat().st_size > 0
    rows = list(csv.DictReader(files["table1_csv"].open()))
    assert {r["model"] for r in rows} == {"acc", "vel", "pos", "iso", "cs"}
    assert "Table I" in files["table1_md"].read_text()


def test_too_small_bounds_are_caught(recording):
    tiny = CartesianParameters.uniform(0.05, 0.2, position_error_bound=0.0, velocity_error_bound=0.0)
    cfg = C.ConformanceConfig(models=("acc", "vel"), cartesian=tiny, **FAST)
    res = C.run_conformance([recording], cfg, show_progress=False)
    for m in ("acc", "vel"):
        long = [r for r in _rows(res, m) if r["t_b_ms"] > 300][0]
        assert long["fraction_contained"] < 0.9 and long["recordings_accounted"] == 0
        assert long["worst_excess_m"] > 0.01


def test_the_glitch_and_the_gap_are_excluded_not_counted(recording):
    rec = C.read_recording(recording)
    assert not rec.valid[100, IDX["r_wrist"]] and not rec.valid[151, IDX["l_elbow"]]
    cfg = C.ConformanceConfig(models=("vel",), intervals=((0.0, 0.05),), **FAST)
    res = C.run_conformance([recording], cfg, show_progress=False)
    r = _rows(res, "vel")[0]
    assert r["fraction_contained"] == 1.0  # the 0.3 m glitch would fail if it were used
    # frames around the glitch and the gap (and the filter warm-ups after them) are not checked
    w = KalmanParameters().warmup - 1  # frames before a (re)started filter is usable
    assert r["frames_checked"] == rec.n_frames - w - (1 + w) - (4 + w)


def test_unavailable_models_are_reported_not_fatal(recording, monkeypatch):
    real = C.available_models

    def fake():
        out = real()
        out["js"] = "ImportError: not built yet"
        return out

    monkeypatch.setattr(C, "available_models", fake)
    res = C.run_conformance([recording], C.ConformanceConfig(models=("vel", "js"), **FAST), show_progress=False)
    assert "js" in res.unavailable and "js" not in res.models()
    assert "Unavailable models" in C.table1_markdown(res)


@pytest.mark.slow
def test_joint_space_models_run_on_a_recording(recording):
    cfg = C.ConformanceConfig(models=("ragaglia", "js"), intervals=((0.0083, 0.0167),), expensive_stride=40,
                              volume_stride=80, volume_samples=1000)
    res = C.run_conformance([recording], cfg, show_progress=False)
    for m in ("ragaglia", "js"):
        r = _rows(res, m)[0]
        assert r["frames_checked"] >= 3 and r["errors"] == 0


def test_cli(recording, tmp_path, capsys):
    out = tmp_path / "cli"
    rc = main(["conformance", str(recording), "--models", "acc,vel", "--out", str(out), "--quiet", "--no-plot",
               "--volume-samples", "1000", "--intervals", "8.3:16.7,0:100"])
    assert rc == 0
    assert (out / "table1.md").exists() and (out / "table2.csv").exists()
    assert "Table I" in capsys.readouterr().out
    assert main(["conformance", str(recording), "--models", "acc,warp", "--out", str(out), "--quiet"]) == 2
    assert main(["conformance", str(tmp_path / "nope.csv"), "--out", str(out), "--quiet"]) == 2


def test_strict_check_is_stricter(recording):
    """Shrinking the volumes by the body thickness can only lose containment, and for bounds a
    little too small it does while the paper-style check (inflated volumes) still passes."""
    seen_gap = False
    for v in (0.5, 1.0, 2.0):
        cfg = C.ConformanceConfig(models=("vel",), intervals=((0.0, 0.1),), cartesian=CartesianParameters.uniform(v, 2.0),
                                  **FAST)
        r = _rows(C.run_conformance([recording], cfg, show_progress=False), "vel")[0]
        assert r["fraction_contained_strict"] <= r["fraction_contained"]
        seen_gap |= r["fraction_contained_strict"] < r["fraction_contained"]
    assert seen_gap
