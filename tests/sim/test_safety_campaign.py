"""The safety campaign, seeds that matter, and the CLI's one-line errors for bad input."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from safe_traj.analysis.safety import draw_human, load_safety_campaign, make_episodes, run_episode, summarise
from safe_traj.cli import main
from safe_traj.sim.loop import run_simulation
from safe_traj.sim.scenario import default_scenario

ROOT = Path(__file__).resolve().parents[2]
SAFETY = ROOT / "experiments" / "safety.toml"


# ---------------------------------------------------------------- seeds
def _short(sc, seed: int, dur: float = 0.6):
    return run_simulation(sc, seed, None, max_duration_s=dur)


#: per-tick timers are measurements, not outputs of (scenario, seed)
_TIMERS = {"tick_ms", "occupancy_ms", "fusion_ms"}


def test_same_seed_is_bit_identical_and_seeds_differ() -> None:
    sc = default_scenario()
    a, b, c = _short(sc, 3), _short(sc, 3), _short(sc, 4)
    for k in set(a.columns) - _TIMERS:
        assert np.array_equal(a.columns[k], b.columns[k], equal_nan=True), k
    # the seed moves the person (start, heading, timing, script): the recorded skeleton differs
    assert a.metrics["humans"] == b.metrics["humans"]
    assert a.metrics["humans"][0]["start"] != c.metrics["humans"][0]["start"]
    assert not np.array_equal(a.columns["h0_hip_x"], c.columns["h0_hip_x"])
    # the scripted variant's parameters are drawn too
    ha, hc = a.metrics["humans"][0], c.metrics["humans"][0]
    assert ha["pace"] != hc["pace"] and ha["hold_scale"] != hc["hold_scale"] and ha["reach_offset_rad"] != hc["reach_offset_rad"]


def test_adversary_seed_is_bit_identical_and_jitter_off_is_exact() -> None:
    sc = default_scenario().with_overrides(behaviour="adversarial:greedy")
    a, b = _short(sc, 7, 0.4), _short(sc, 7, 0.4)
    assert all(np.array_equal(a.columns[k], b.columns[k], equal_nan=True) for k in set(a.columns) - _TIMERS)
    fixed = replace(sc, humans=tuple(replace(h, jitter=False) for h in sc.humans))
    x, y = _short(fixed, 1, 0.2), _short(fixed, 2, 0.2)
    assert tuple(x.metrics["humans"][0]["start"]) == tuple(sc.humans[0].start) == tuple(y.metrics["humans"][0]["start"])


# ---------------------------------------------------------------- bad input
def _one_line_error(capsys, argv: list[str]) -> str:
    code = None
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse errors
        code = exc.code
    err = capsys.readouterr().err.strip()
    assert code == 2, err
    assert len(err.splitlines()) == 1, err
    return err


def test_run_out_is_an_existing_file(tmp_path: Path, capsys) -> None:
    f = tmp_path / "taken"
    f.write_text("x")
    err = _one_line_error(capsys, ["run", "--out", str(f), "--duration", "0.1", "--no-plots"])
    assert str(f) in err and "existing file" in err
    err = _one_line_error(capsys, ["run", "--out", str(f / "sub"), "--duration", "0.1", "--no-plots"])
    assert str(f / "sub") in err


@pytest.mark.parametrize("argv, names", [
    (["run", "--controller", "bogus"], ["qp", "scaling"]),
    (["run", "--predictor", "bogus"], ["ragaglia", "combined"]),
    (["run", "--sensing", "bogus"], ["fusion", "truth"]),
    (["run", "--behaviour", "adversarial:bogus"], ["greedy", "lunge", "hider", "cautious"]),
])
def test_bad_choice_is_one_line_with_the_choices(capsys, argv: list[str], names: list[str]) -> None:
    err = _one_line_error(capsys, argv)
    assert "bogus" in err and all(n in err for n in names)


def test_safety_config_errors_name_the_key(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text(SAFETY.read_text().replace('controllers = ["qp"', 'controllers = ["nope"'))
    if "nope" not in bad.read_text():
        pytest.skip("safety.toml lists other controllers")
    err = _one_line_error(capsys, ["campaign", str(bad), "--out", str(tmp_path / "o")])
    assert "[safety].controllers" in err and str(bad) in err


# ---------------------------------------------------------------- the campaign
def test_draws_are_deterministic_and_cover_the_behaviours() -> None:
    _, cfg = load_safety_campaign(SAFETY)
    assert cfg.episodes >= 1000
    d = [draw_human(cfg, i) for i in range(200)]
    assert d == [draw_human(cfg, i) for i in range(200)]
    kinds = {b for b, _ in d}
    assert {"adversarial:greedy", "adversarial:lunge", "adversarial:hider", "adversarial:cautious"} <= kinds
    assert any(b.startswith("scripted") for b in kinds)


@pytest.mark.slow
def test_reduced_safety_campaign_default_controller_never_hits_while_moving(tmp_path: Path) -> None:
    """CI-sized campaign: 20 short adversarial episodes with the controller whose safety is claimed
    (the first of experiments/safety.toml): 0 robot-moving contacts, 0 violations, 0 out-of-bounds
    ticks, and the adversaries did reach the robot (at-rest contacts or a small worst distance)."""
    text, cfg = load_safety_campaign(SAFETY)
    cfg = replace(cfg, controllers=cfg.controllers[:1], duration_s=2.0,
                  draws=tuple(d for d in cfg.draws if d[0].startswith("adversarial")))
    eps = make_episodes(text, str(SAFETY), cfg, 20)
    recs = [run_episode(e) for e in eps]
    s = summarise(recs)
    assert s["failed_episodes"] == 0, s["errors"]
    assert s["contacts_robot_moving"] == 0, s["first_robot_moving_contacts"]
    assert s["violations"] == 0
    assert s["human_out_of_bounds_ticks"] == 0
    assert s["unproved_stops"] == 0  # every moving tick executed a stop verified against a valid occupancy
    assert s["contacts_robot_at_rest"] > 0 or min(r["min_true_distance_m"] for r in recs) < 0.15
    json.dumps(s)  # the summary is JSON


def test_relative_preset_resolves_against_the_campaign_folder(tmp_path, monkeypatch):
    """A relative ``[predictor].preset`` names a file beside the campaign file, whatever the working folder."""
    camp = tmp_path / "camp"
    camp.mkdir()
    text = SAFETY.read_text().replace("[predictor]\n", '[predictor]\npreset = "fitted.toml"\n', 1)
    (camp / "safety.toml").write_text(text)
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    monkeypatch.chdir(elsewhere)
    scen, cfg = load_safety_campaign(camp / "safety.toml")
    ep = make_episodes(scen, str(camp / "safety.toml"), cfg, 1, base_dir=camp)[0]
    from safe_traj.analysis.safety import episode_scenario

    assert Path(episode_scenario(ep).predictor.preset) == (camp / "fitted.toml").resolve()
    # without a base folder the path stays as written (relative to wherever the run happens)
    assert episode_scenario(replace(ep, base_dir="")).predictor.preset == "fitted.toml"


def test_controller_selection_keeps_the_people_and_rejects_bad_names(tmp_path: Path, capsys) -> None:
    """``--controllers``: the same person for episode i whatever the selection (pairing with the full
    campaign), the first selected is the claimed one, and a bad name is a one-line error."""
    from safe_traj.analysis.safety import select_controllers

    text, cfg = load_safety_campaign(SAFETY)
    full = make_episodes(text, str(SAFETY), cfg, 6)
    sel = make_episodes(text, str(SAFETY), select_controllers(cfg, "scaling,qp"), 6)
    assert [e.controller for e in sel[:2]] == ["scaling", "qp"] and len(sel) == 12
    pick = {(e.index, e.controller): (e.behaviour, e.human, e.seed) for e in full}
    assert all(pick[(e.index, e.controller)] == (e.behaviour, e.human, e.seed) for e in sel)
    for bad in ("qp,bogus", "qp,qp", ","):
        err = _one_line_error(capsys, ["campaign", str(SAFETY), "--controllers", bad, "--out", str(tmp_path / "o")])
        assert "--controllers" in err and "qp-unverified" in err, err
    err = _one_line_error(capsys, ["campaign", "default", "--controllers", "qp", "--out", str(tmp_path / "o")])
    assert "safety campaigns" in err
