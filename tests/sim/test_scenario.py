"""Scenario TOML validation, the pick-and-place task, scripted behaviours within the model limits."""

from __future__ import annotations

import numpy as np
import pytest

from safe_traj.errors import ConfigurationError
from safe_traj.sim.motion.keyframe import KeyframeMotion, check_joint_motion, neutral_pose, scripted_motion
from safe_traj.sim.scenario import (
    DEFAULT_SCENARIO_TOML, SCRIPTED_VARIANTS, HumanConfig, default_scenario, load_scenario, parse_scenario,
)
from safe_traj.human.limits import HumanLimits


def test_default_scenario_task_visits_every_piece_and_slot():
    sc = default_scenario()
    path = sc.task_path()
    assert len(path.segments) == 6 * len(sc.cell.pieces) - 1
    wp = path.waypoints
    for piece, slot in zip(sc.cell.pieces, sc.box_slots()):
        assert np.min(np.linalg.norm(wp - np.asarray(piece), axis=1)) < 1e-12
        assert np.min(np.linalg.norm(wp - slot, axis=1)) < 1e-12
        b = sc.cell.box
        assert np.all(np.abs(slot[:2] - np.asarray(b.center[:2])) <= 0.5 * np.asarray(b.size[:2]))
    for (i_pick, i_place), piece, slot in zip(sc.pick_place_indices(), sc.cell.pieces, sc.box_slots()):
        assert np.allclose(path.segments[i_pick].end, piece)
        assert np.allclose(path.segments[i_place].end, slot)
    assert np.allclose(path.rotation[:, 2], [0, 0, -1])  # tool down


@pytest.mark.parametrize("text, key", [
    ("[run]\ndtt = 0.004\n", "dtt"),
    ("[controller]\nname = 'mpc'\n", "[controller].name"),
    ("[controller]\nbraking_time = -1.0\n", "[controller].braking_time"),
    ("[run]\ndt = 'fast'\n", "[run].dt"),
    ("[[human]]\nstature_m = 2.5\n", "[human.0].stature_m"),
    ("[[human]]\nbehaviour = 'replay'\n", "[human.0].file"),
    ("[cell]\npieces = [[3.0, 0.0, 0.2]]\n", "[cell].pieces[0]"),
    ("[cell.rack]\ncentre = [0, 0, 0]\n", "centre"),
    ("[sensing]\ndropout_prob = 1.5\n", "[sensing].dropout_prob"),
    ("bogus = 1\n", "bogus"),
])
def test_bad_keys_and_values_raise_naming_the_key(text, key):
    with pytest.raises(ConfigurationError) as e:
        parse_scenario(text, "t.toml")
    assert key in str(e.value)
    assert "\n" not in str(e.value)


def test_invalid_toml_and_missing_file(tmp_path):
    with pytest.raises(ConfigurationError, match="invalid TOML"):
        parse_scenario("[run\n", "x.toml")
    with pytest.raises(ConfigurationError, match="not found"):
        load_scenario(tmp_path / "nope.toml")


def test_embedded_default_round_trips_through_a_file(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text(DEFAULT_SCENARIO_TOML)
    assert load_scenario(f).to_dict() | {"source": None} == default_scenario().to_dict() | {"source": None}


def test_overrides_are_validated():
    sc = default_scenario()
    assert sc.with_overrides(controller="scaling").controller.name == "scaling"
    assert sc.with_overrides(behaviour="none").humans == ()
    assert sc.with_overrides(behaviour="scripted:lean").humans[0].variant == "lean"
    for bad in (dict(controller="pid"), dict(predictor="magic"), dict(behaviour="dance"), dict(behaviour="adversarial:x")):
        with pytest.raises(ConfigurationError):
            sc.with_overrides(**bad)


@pytest.mark.parametrize("variant", SCRIPTED_VARIANTS)
def test_scripted_variants_stay_within_table1(variant):
    lim = HumanLimits.ragaglia2018()
    m = scripted_motion(HumanConfig(variant=variant), lim, "[human.0]")
    # independent re-check on a finer grid, including the coupled shoulder limits
    check_joint_motion(m.state, lim, 0.0, m.duration, "test", n=4000)
    # the worker does reach: the right wrist gets nearer to the robot than where it started
    start = m.points(0.0)[5]
    assert min(m.points(t)[5][0] for t in np.linspace(0, m.duration, 200)) < start[0] - 0.1 or variant == "walk_by"


def test_keyframe_derivatives_match_finite_differences():
    m = scripted_motion(HumanConfig(variant="reach_both"), HumanLimits.ragaglia2018(), "w")
    for t in np.linspace(0.1, m.duration - 0.1, 17):
        p, v, a = m.state(t)
        h = 1e-5
        pp, pm = m.state(t + h)[0], m.state(t - h)[0]
        assert np.allclose((pp - pm) / (2 * h), v, atol=1e-6)
        vp, vm = m.state(t + h)[1], m.state(t - h)[1]
        assert np.allclose((vp - vm) / (2 * h), a, atol=1e-4)


def test_a_too_fast_script_is_rejected():
    lim = HumanLimits.ragaglia2018()
    a = neutral_pose(1.5, 0.0, np.pi)
    b = a.copy()
    b[5] += 1.0  # 1 rad of shoulder flexion in 0.5 s: peak acceleration ~20 rad/s^2 > pi/4
    m = KeyframeMotion(np.array([0.0, 0.5]), np.array([a, b]))
    with pytest.raises(ConfigurationError, match="acceleration|velocity"):
        check_joint_motion(m.state, lim, 0.0, 0.5, "[human.0]")
    c = a.copy()
    c[0] += 1.0  # walking backward (heading pi, +x is behind): forbidden by Table 1
    m = KeyframeMotion(np.array([0.0, 20.0]), np.array([a, c]))
    with pytest.raises(ConfigurationError, match="velocity"):
        check_joint_motion(m.state, lim, 0.0, 20.0, "[human.0]")
