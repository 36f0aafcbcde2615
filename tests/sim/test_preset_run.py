"""`safe-traj run` loads a preset written by `safe-traj fit`: `[predictor] preset` and `--preset`.

The expected parameters are read straight from the preset's TOML text (tomllib), not through
``load_preset``, so a loader or wiring that drops a table fails here.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import replace

import pytest

from safe_traj.analysis.fit import FitConfig, fit_recordings, write_preset
from safe_traj.cli import main
from safe_traj.errors import ConfigurationError
from safe_traj.human.limits import HumanLimits
from safe_traj.human.occupancy.joint_space import JointSpaceParams
from safe_traj.sim.loop import ClosedLoop
from safe_traj.sim.occupancy import human_limits, load_predictor_preset, make_predictors
from safe_traj.sim.scenario import load_scenario
from tests.analysis.test_fit import _motion, _write


@pytest.fixture(scope="module")
def preset_file(tmp_path_factory):
    d = tmp_path_factory.mktemp("preset")
    f = _write(d, "a.csv", _motion(300))
    res = fit_recordings([f], FitConfig(joint=True, joint_stride=10))
    path = write_preset(res, d / "fitted.toml")
    raw = tomllib.loads(path.read_text())
    assert {"cartesian", "ragaglia", "joint_space"} <= set(raw)  # the synthetic fit has every table
    return path, raw


def test_make_predictors_take_every_table_of_the_preset(preset_file):
    path, raw = preset_file
    pre = load_predictor_preset(str(path))
    lim = human_limits(pre, 0.0)
    t1 = HumanLimits.ragaglia2018()
    # fitted rates from the TOML; positions stay Table 1's
    assert lim.r4.vel_max == pytest.approx(raw["ragaglia"]["r4"]["vel_max"])
    assert lim.r4.vel_max != pytest.approx(t1.r4.vel_max)
    assert lim.r4.pos_max == t1.r4.pos_max
    assert lim.x.vel_min <= 0.0 <= lim.x.vel_max
    (rag,) = make_predictors("ragaglia", lim, pre)
    (ragp,) = make_predictors("ragaglia_pos", lim, pre)
    assert rag.params.limits == lim and not rag.params.velocity_only
    assert ragp.params.limits == lim and ragp.params.velocity_only
    for name in ("acc", "vel", "pos", "cartesian"):
        (p,) = make_predictors(name, lim, pre)
        assert p.params.r_wrist.v_max == pytest.approx(raw["cartesian"]["points"]["r_wrist"]["v_max"]), name
        assert p.params.r_wrist.v_max != pytest.approx(make_predictors(name, t1)[0].params.r_wrist.v_max)
    (js,) = make_predictors("js", lim, pre)
    assert js.params.alpha4.vel_max == pytest.approx(raw["joint_space"]["alpha4"]["vel_max"])
    assert js.params.alpha4.vel_max != pytest.approx(JointSpaceParams.default().alpha4.vel_max)
    (iso,) = make_predictors("iso", lim, pre)  # ISO 13855 speed by definition, preset geometry
    assert iso.params.r_wrist.v_max == pytest.approx(1.6)
    (comb,) = make_predictors("combined", lim, pre)
    r, c, j = comb.predictors
    assert r.params.limits == lim and c.params == p.params and j.params == js.params


def test_backward_speed_only_widens_a_fitted_preset(preset_file):
    pre = load_predictor_preset(str(preset_file[0]))
    fitted = human_limits(pre, 0.0).x.vel_min
    assert human_limits(pre, 5.0).x.vel_min == -5.0
    assert human_limits(pre, 0.0).x.vel_min == min(fitted, 0.0)
    assert human_limits(None, 0.5) == HumanLimits.ragaglia2018(backward_speed=0.5)


def test_scenario_preset_key_changes_the_run_predictors_and_limits(preset_file, tmp_path):
    path, raw = preset_file
    cfg = tmp_path / "cell.toml"
    (tmp_path / "p.toml").write_text(path.read_text())
    cfg.write_text('[predictor]\nname = "ragaglia"\npreset = "p.toml"\n')
    sc = load_scenario(cfg)
    assert sc.predictor.preset == str((tmp_path / "p.toml").resolve())  # relative to the scenario file
    loop = ClosedLoop(sc, 0)
    (pr,) = loop.occupancy.predictors
    assert pr.params.limits.r4.vel_max == pytest.approx(raw["ragaglia"]["r4"]["vel_max"])
    assert all(a.limits == pr.params.limits for a in loop.agents)  # adversaries / out-of-bounds check
    default = ClosedLoop(replace(sc, predictor=replace(sc.predictor, preset=None)), 0)
    assert default.occupancy.predictors[0].params.limits == HumanLimits.ragaglia2018()


def test_run_with_preset_cli(preset_file, tmp_path, capsys):
    path, _ = preset_file
    out = tmp_path / "run"
    rc = main(["run", "--duration", "0.5", "--preset", str(path), "--predictor", "cartesian", "--out", str(out),
               "--no-plots"])
    assert rc == 0, capsys.readouterr()
    m = json.loads((out / "metrics.json").read_text())
    assert m["predictor_preset"] == str(path.resolve()) and m["predictor"] == "cartesian"


@pytest.mark.parametrize("content", [None, "not = [valid", "[bogus]\nx = 1\n"])
def test_bad_or_missing_preset_is_one_line_exit_2(tmp_path, capsys, content):
    bad = tmp_path / "bad.toml"
    if content is not None:
        bad.write_text(content)
    assert main(["run", "--duration", "0.5", "--preset", str(bad), "--out", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "bad.toml" in err
    assert not (tmp_path / "r").exists()  # rejected before the run folder is made
    cfg = tmp_path / "cell.toml"
    cfg.write_text('[predictor]\npreset = "bad.toml"\n')
    assert main(["run", "--config", str(cfg), "--duration", "0.5", "--out", str(tmp_path / "r")]) == 2
    assert "bad.toml" in capsys.readouterr().err
    with pytest.raises(ConfigurationError, match="bad.toml"):
        ClosedLoop(load_scenario(cfg), 0)


def test_campaign_runs_load_the_scenario_preset(preset_file, tmp_path):
    path, _ = preset_file
    cfg = tmp_path / "camp.toml"
    cfg.write_text(f'[predictor]\npreset = {json.dumps(str(path))}\n\n[campaign]\ncontrollers = ["qp"]\n'
                   'behaviours = ["scripted"]\npredictors = ["js"]\nduration_s = 0.3\n')
    out = tmp_path / "camp"
    assert main(["campaign", str(cfg), "--seeds", "1", "--workers", "1", "--out", str(out), "--no-progress"]) in (0, 1)
    (metrics,) = list(out.rglob("metrics.json"))
    m = json.loads(metrics.read_text())
    assert m["predictor_preset"] == str(path) and m["predictor"] == "js" and not m["partial"]
