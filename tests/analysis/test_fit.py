"""Fitting v_max / a_max per point: recovers known bounds, robust to glitches, loadable preset."""

from __future__ import annotations

import numpy as np
import pytest

from safe_traj.cli import main
from safe_traj.errors import ConfigurationError
from safe_traj.analysis.fit import FitConfig, fit_recordings, load_joint_bounds, load_preset, write_preset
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
    preset = load_preset(path)  # every predictor's parameters from the one file
    assert preset.cartesian == res.params
    assert preset.joint_space.alpha4.vel_max == pytest.approx(joint["alpha4"]["vel_max"])
    assert preset.ragaglia.limits.r4.vel_max == pytest.approx(joint["alpha4"]["vel_max"])
    assert preset.ragaglia.limits.x.vel_max == pytest.approx(res.dofs["x"]["vel_max"])
    # positions and the shoulder coupling stay Table 1's
    from safe_traj.human.limits import HumanLimits

    t1 = HumanLimits.ragaglia2018()
    assert preset.ragaglia.limits.r2.pos_min == t1.r2.pos_min and preset.ragaglia.limits.coupled_shoulder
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
    cfg = ConformanceConfig(models=("acc", "vel", "pos"), cartesian=res.params, volume_samples=1000, volume_stride=100,
                            baseline=False)
    conf = run_conformance([f], cfg, show_progress=False)
    assert all(r["fraction_contained_strict"] == 1.0 for r in conf.table1())


def test_bad_config():
    with pytest.raises(ConfigurationError):
        FitConfig(quantile=0.2)
    with pytest.raises(ConfigurationError):
        FitConfig(margin=0.9)


def _joint_motion(n: int = 500, rate: float = 100.0, w4: float = 2 * np.pi * 1.2, a4: float = 0.5,
                  walk: float = 0.6):
    """A person walking forward at ``walk`` m/s (heading 0.7 rad) bending the right elbow
    ``alpha4 = 1.2 + a4 sin(w4 t)``: joint-rate truth for the fit."""
    from safe_traj.human.model import R4, THETA, X, Y, HumanDimensions, HumanModel

    t = np.arange(n) / rate
    model = HumanModel(HumanDimensions.default())
    p = np.zeros((n, 12))
    p[:, 4:8] = [0.3, 0.2, 0.1, 1.2]
    p[:, 8:12] = [0.3, 0.2, 0.1, 1.2]
    p[:, THETA] = 0.7
    p[:, X] = walk * np.cos(0.7) * t
    p[:, Y] = walk * np.sin(0.7) * t
    p[:, R4] = 1.2 + a4 * np.sin(w4 * t)
    return np.stack([model.points(q) for q in p])


def test_joint_rates_and_walking_speed_are_recovered(tmp_path):
    """Known motion: elbow rate amplitude a4 w4 = 3.77 rad/s, acceleration a4 w4² = 28.4 rad/s²
    (the stage-1 need over horizons >= 0.1 s, uncalibrated), forward walking 0.6 m/s in the body
    frame (heading 0.7 rad), no lateral motion."""
    f = _write(tmp_path, "j.csv", _joint_motion())
    res = fit_recordings([f], FitConfig(quantile=1.0, margin=1.0, joint=True, joint_stride=1, calibrate=False))
    a4, w4 = 0.5, 2 * np.pi * 1.2
    assert res.dofs["r4"]["vel_max"] == pytest.approx(a4 * w4, rel=0.1)
    assert res.dofs["r4"]["vel_min"] == pytest.approx(-a4 * w4, rel=0.1)
    assert res.dofs["r4"]["acc_max"] == pytest.approx(a4 * w4 * w4, rel=0.3)
    assert res.dofs["x"]["vel_max"] == pytest.approx(0.6, rel=0.1)
    assert abs(res.dofs["y"]["vel_max"]) < 0.1 and abs(res.dofs["y"]["vel_min"]) < 0.1
    assert res.dofs["r4"] == res.dofs["l4"]  # pooled per alpha_i


def test_conformance_applies_a_preset_to_every_model(tmp_path, capsys):
    """`--preset` changes ragaglia and js too: a preset with tiny joint rates shrinks their
    volumes and does not gain containment (the Cartesian models are unchanged)."""
    f = _write(tmp_path, "j.csv", _joint_motion(300))
    tiny = tmp_path / "tiny.toml"
    rates = "vel_min = -0.01\nvel_max = 0.01\nacc_min = -0.01\nacc_max = 0.01\n"
    tiny.write_text("".join(f"[ragaglia.{d}]\n{rates}" for d in ("x", "y", "theta", "rho", "r1", "r2", "r3", "r4",
                                                                   "l1", "l2", "l3", "l4"))
                    + "[joint_space]\nshoulder_acc_max = 0.01\nframe_angular_acc_max = 0.01\n"
                    + "".join(f"[joint_space.alpha{i}]\n{rates}" for i in range(1, 5)))
    tables = {}
    for preset in ("pereira2017", str(tiny)):
        out = tmp_path / f"o{len(tables)}"
        assert main(["conformance", str(f), "--models", "ragaglia,js,vel", "--out", str(out), "--quiet", "--no-plot",
                     "--preset", preset, "--intervals", "0:377", "--expensive-stride", "20",
                     "--volume-samples", "500"]) == 0
        import csv

        tables[preset] = ({r["model"]: r for r in csv.DictReader((out / "table1.csv").open())},
                          {r["model"]: r for r in csv.DictReader((out / "table2.csv").open())})
    capsys.readouterr()
    (small, vsmall), (ref, vref) = tables[str(tiny)], tables["pereira2017"]
    for m in ("ragaglia", "js"):
        assert float(vsmall[m]["mean_volume_body_m3"]) < 0.9 * float(vref[m]["mean_volume_body_m3"]), m
        assert float(small[m]["fraction_contained_strict"]) <= float(ref[m]["fraction_contained_strict"]), m
    assert float(small["js"]["fraction_contained_strict"]) < float(ref["js"]["fraction_contained_strict"])
    assert small["vel"]["fraction_contained_strict"] == ref["vel"]["fraction_contained_strict"]
    assert vsmall["vel"]["mean_volume_body_m3"] == vref["vel"]["mean_volume_body_m3"]


def test_preset_errors_name_the_key(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[ragaglia.knee]\nvel_max = 1.0\n")
    with pytest.raises(ConfigurationError, match="knee"):
        load_preset(bad)
    bad.write_text("[joint_space.alpha1]\nspeed = 1.0\n")
    with pytest.raises(ConfigurationError, match="speed"):
        load_preset(bad)
    with pytest.raises(ConfigurationError, match="nope"):
        load_preset("nope")


def test_cross_validation_leaves_each_category_out(tmp_path, capsys):
    """Two task folders: each is checked with a preset fitted on the other only, and with the
    reference preset; a slow category's fit does not contain a fast category's motion."""
    from safe_traj.analysis.conformance import ConformanceConfig
    from safe_traj.analysis.fit import categories_of, cross_validate, cross_validation_markdown

    slow, fast = tmp_path / "Slow", tmp_path / "Fast"
    slow.mkdir()
    fast.mkdir()
    for i in range(2):
        p = _motion(300)
        p[:, IDX["r_wrist"]] = nominal_points()[IDX["r_wrist"]] + (p[:, IDX["r_wrist"]] - nominal_points()[IDX["r_wrist"]]) * 0.2
        write_vicon(slow / f"{i}.csv", p)
        write_vicon(fast / f"{i}.csv", _motion(300))
    assert {k: len(v) for k, v in categories_of(sorted(tmp_path.rglob("*.csv"))).items()} == {"Slow": 2, "Fast": 2}
    cfg = ConformanceConfig(models=("acc", "vel"), intervals=((0.0, 0.2),), volume_samples=500, volume_stride=50,
                            baseline=False)
    cv = cross_validate([tmp_path], cfg, FitConfig(quantile=1.0, margin=1.2, joint=False))
    assert cv.categories == ["Fast", "Slow"]
    # the slow fit (wrist 0.38 m/s) is checked on the fast recordings (1.9 m/s): it misses
    assert cv.presets["Fast"].params.r_wrist.v_max < 0.6
    fast_vel = next(r for r in cv.fitted["Fast"].table1() if r["model"] == "vel")
    assert fast_vel["fraction_contained_strict"] < 0.5
    assert {r.source.split("/")[-2] for r in cv.fitted["Fast"].recordings} == {"Fast"}
    # the fast fit contains the slow motion
    slow_vel = next(r for r in cv.fitted["Slow"].table1() if r["model"] == "vel")
    assert slow_vel["fraction_contained_strict"] == 1.0
    md = cross_validation_markdown(cv)
    assert "left out: Fast" in md and "left out: Slow" in md
    out = tmp_path / "cv"
    assert main(["conformance", str(tmp_path), "--models", "vel", "--out", str(out), "--quiet", "--no-plot",
                 "--cross-validate", "--no-baseline", "--intervals", "0:200", "--volume-samples", "500",
                 "--fit-quantile", "1.0"]) == 0
    assert (out / "cross_validation.md").exists() and "left out" in capsys.readouterr().out
    for cat in ("Fast", "Slow"):  # every fold's tables and preset are written
        assert (out / f"left_out_{cat}" / "fitted" / "table1.md").exists()
        assert (out / f"left_out_{cat}" / "reference" / "table2.csv").exists()
        assert load_preset(out / f"left_out_{cat}" / "preset.toml").cartesian.r_wrist.v_max > 0
