"""Fitting v_max / a_max per point: recovers known bounds, robust to glitches, loadable preset."""

from __future__ import annotations

import numpy as np
import pytest

from safe_traj.cli import main
from safe_traj.errors import ConfigurationError
from safe_traj.analysis.fit import FitConfig, fit_recordings, load_joint_bounds, write_preset
from safe_traj.human.occupancy.cartesian import CartesianParameters
from tests.human.test_recordings import IDX, write_vicon
from tests.human.occupancy_helpers import nominal_points

A, W = 0.2, 2 * np.pi * 1.5  # wrist: 0.2 m amplitude at 1.5 Hz -> 1.885 m/s, 17.8 m/s^2


def _motion(n: int = 600, rate: float = 100.0) -> np.ndarray:
    t = np.arange(n) / rate
    pts = np.repeat(nominal_points()[None], n, axis=0)
    pts[:, IDX["r_wrist"], 0] += A * np.sin(W * t)
    return pts


def _write(tmp_path, name: str, pts: np.ndarray):
    f = tmp_path / name
    write_vicon(f, pts)
    return f


def test_recovers_known_speed_and_acceleration(tmp_path):
    f = _write(tmp_path, "a.csv", _motion())
    res = fit_recordings([f], FitConfig(quantile=1.0, margin=1.0, joint=False))
    v, a = res.params.r_wrist.v_max, res.params.r_wrist.a_max
    assert abs(v - A * W) / (A * W) < 0.05, v
    assert abs(a - A * W * W) / (A * W * W) < 0.25, a
    assert res.params.head.v_max < 0.05  # a still point
    m = fit_recordings([f], FitConfig(quantile=1.0, margin=1.5, joint=False))
    assert np.isclose(m.params.r_wrist.v_max, 1.5 * v)


def test_glitches_do_not_inflate_the_fit(tmp_path):
    clean = fit_recordings([_write(tmp_path, "c.csv", _motion())], FitConfig(quantile=0.999, joint=False))
    pts = _motion()
    for k in (100, 250, 400):
        pts[k, IDX["r_wrist"]] += [0.0, 0.3, 0.0]  # 30 m/s single-frame jumps
    pts[300:305, IDX["r_wrist"]] = np.nan
    dirty = fit_recordings([_write(tmp_path, "d.csv", pts)], FitConfig(quantile=0.999, joint=False))
    assert dirty.speed_max["r_wrist"] < 1.2 * clean.speed_max["r_wrist"]
    assert abs(dirty.params.r_wrist.v_max - clean.params.r_wrist.v_max) < 0.1 * clean.params.r_wrist.v_max


def test_preset_round_trip_joint_tables_and_cli(tmp_path, capsys):
    f = _write(tmp_path, "a.csv", _motion(300))
    res = fit_recordings([f], FitConfig(joint=True, joint_stride=10))
    path = write_preset(res, tmp_path / "p.toml")
    loaded = CartesianParameters.from_toml(path)
    assert loaded == res.params
    joint = load_joint_bounds(path)
    assert set(joint) == {"alpha1", "alpha2", "alpha3", "alpha4"}
    for b in joint.values():
        assert b["vel_min"] <= 0 <= b["vel_max"] and b["acc_min"] <= 0 <= b["acc_max"]
    out = tmp_path / "cli.toml"
    assert main(["fit", str(f), "--out", str(out), "--no-joint", "--margin", "1.2"]) == 0
    assert CartesianParameters.preset(str(out)).r_wrist.v_max > 0
    assert "r_wrist" in capsys.readouterr().out
    assert main(["fit", str(f), "--out", str(out), "--margin", "0.5"]) == 2


def test_fitted_preset_contains_its_own_data(tmp_path):
    from safe_traj.analysis.conformance import ConformanceConfig, run_conformance

    f = _write(tmp_path, "a.csv", _motion(300))
    res = fit_recordings([f], FitConfig(quantile=1.0, margin=1.5, joint=False))
    cfg = ConformanceConfig(models=("acc", "vel", "pos"), cartesian=res.params, volume_samples=1000, volume_stride=100)
    conf = run_conformance([f], cfg, show_progress=False)
    assert all(r["fraction_contained"] == 1.0 for r in conf.table1())


def test_bad_config():
    with pytest.raises(ConfigurationError):
        FitConfig(quantile=0.2)
    with pytest.raises(ConfigurationError):
        FitConfig(margin=0.9)
