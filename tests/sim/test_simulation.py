"""The closed loop: determinism in (config, seed), several humans, the truth fallback, degradation."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from safe_traj.errors import ConfigurationError
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import HumanModel
from safe_traj.sim import loop as S
from safe_traj.sim.agents import HumanAgent, body_volumes
from safe_traj.sim.occupancy import make_predictors
from safe_traj.sim.sensing import TruthEstimator
from safe_traj.sim.scenario import HumanConfig

from .helpers import near_worker, with_sensing

TIMING = ("tick_ms", "occupancy_ms", "fusion_ms")


def _strip(m):
    return {k: v for k, v in m.items() if k not in TIMING}


def _short_fusion():
    sc = with_sensing(near_worker(), mode="fusion", noise_m=0.02)
    return replace(sc, predictor=replace(sc.predictor, name="vel"))


def test_a_run_is_a_pure_function_of_config_and_seed():
    sc = _short_fusion()
    a = S.run_simulation(sc, 7, max_duration_s=0.6)
    b = S.run_simulation(sc, 7, max_duration_s=0.6)
    c = S.run_simulation(sc, 8, max_duration_s=0.6)
    assert _strip(a.metrics) == _strip(b.metrics)
    for k in ("q0", "q3", "tcp_x", "min_volume_distance"):
        assert np.array_equal(a.columns[k], b.columns[k], equal_nan=True)
    # another seed: other sensor noise, so another occupancy, and (issue 13) another person: the seed
    # jitters the start, heading, timing and script ([human] jitter = true, the default)
    assert not np.array_equal(a.columns["min_volume_distance"], c.columns["min_volume_distance"], equal_nan=True)
    assert not np.array_equal(a.columns["h0_r_wrist_x"], c.columns["h0_r_wrist_x"])
    # without the jitter the truth is the same for every seed
    fixed = replace(sc, humans=tuple(replace(h, jitter=False) for h in sc.humans))
    x = S.run_simulation(fixed, 7, max_duration_s=0.2)
    y = S.run_simulation(fixed, 8, max_duration_s=0.2)
    assert np.array_equal(x.columns["h0_r_wrist_x"], y.columns["h0_r_wrist_x"])


def test_two_workers_are_tracked_and_avoided():
    sc = _short_fusion()
    h2 = HumanConfig(behaviour="scripted", variant="walk_by", start=(1.6, -0.9), heading_deg=180.0)
    sc = replace(sc, humans=sc.humans + (h2,))
    r = S.run_simulation(sc, 0, max_duration_s=0.8)
    assert r.metrics["n_humans"] == 2
    assert r.columns["n_tracks"][-1] == 2  # the fusion tracks both people
    assert "h1_head_x" in r.columns
    assert r.metrics["contacts"] == 0 and r.metrics["violations"] == 0


def test_truth_fallback_bounds_hold():
    sc = with_sensing(near_worker(), mode="truth", truth_position_error_m=0.02, truth_velocity_error_mps=0.05)
    r = S.run_simulation(replace(sc, predictor=replace(sc.predictor, name="vel")), 0, max_duration_s=0.3)
    assert r.metrics["sensing"] == "truth" and r.metrics["untracked_human_ticks"] == 0


def test_estimator_noise_stays_within_its_bound():
    sc = with_sensing(near_worker(), mode="truth", truth_position_error_m=0.03, latency_s=0.0)
    agent = HumanAgent(sc.humans[0], 0, HumanLimits.ragaglia2018())
    est = TruthEstimator(sc, [agent], np.random.default_rng(0), 0.004)
    for k in range(50):
        t = 0.004 * k
        pts = agent.points(t)
        js = agent.state(t)
        (e,) = est.step(t, [(pts, (*js, None), agent.model())])
        assert np.all(np.linalg.norm(e.points - pts, axis=1) <= 0.03 + 1e-12)
        assert e.position_error_bound == 0.03


def test_unknown_predictor_is_a_configuration_error_naming_the_valid_ones():
    # replaces test_unavailable_predictor_is_reported_not_crashed: the loop no longer guards the
    # imports of the package's own predictors (issue 9), so there is no "unavailable" case left
    with pytest.raises(ConfigurationError, match="unknown predictor 'bogus'.*ragaglia.*combined"):
        make_predictors("bogus", HumanLimits.ragaglia2018())
    preds = make_predictors("combined", HumanLimits.ragaglia2018())
    inner = getattr(preds[0], "predictors", preds)
    assert {p.name for p in inner} == {"ragaglia", "cartesian", "js"}


def test_body_volumes_are_table2_capsules():
    pts = HumanModel().points(np.zeros(12) + np.r_[1.0, 0, 0, 0, 0.3, 0.3, 0.2, 2.0, 0.3, 0.3, 0.2, 2.0])
    vols = {v.part: v for v in body_volumes(pts)}
    assert vols["head"].radius == 0.12 and vols["thorax"].radius == 0.15 and vols["r_forearm"].radius == 0.07
    assert np.allclose(vols["r_forearm"].vertices, pts[[4, 5]])
