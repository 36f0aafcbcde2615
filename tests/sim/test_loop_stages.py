"""The loop's stages: controller registry, the TickRecord columns, the time-sliced occupancy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safe_traj.errors import ConfigurationError
from safe_traj.geometry.occupancy import TimedOccupancy
from safe_traj.human.limits import HumanLimits
from safe_traj.sim.agents import HumanAgent
from safe_traj.sim.controllers import CONTROLLERS, make_controller
from safe_traj.sim.occupancy import OccupancyStage, make_predictors
from safe_traj.sim.records import TICK_COLUMNS, TickRecord
from safe_traj.sim.scenario import CONTROLLERS as SCENARIO_CONTROLLERS
from safe_traj.sim.sensing import TruthEstimator

from .helpers import near_worker, with_sensing

#: the ticks.csv header before TickRecord existed (a file format: changing it breaks readers)
LEGACY_TICK_COLUMNS = (
    "t", "path_time", "q0", "q1", "q2", "q3", "q4", "q5", "qd0", "qd1", "qd2", "qd3", "qd4", "qd5",
    "tcp_x", "tcp_y", "tcp_z", "tcp_speed", "path_deviation", "stopped", "in_dwell", "done",
    "min_volume_distance", "min_true_distance", "contact", "brake", "status", "qp_retried", "qp_failure",
    "violation", "max_row_violation", "shield_override", "scale", "rows_after", "n_volumes", "n_tracks",
    "out_of_bounds", "tick_ms", "occupancy_ms", "fusion_ms",
)


def test_tick_record_fields_are_the_csv_columns():
    assert TICK_COLUMNS == LEGACY_TICK_COLUMNS
    rec = TickRecord(*range(len(LEGACY_TICK_COLUMNS)))
    assert rec.values() == list(range(len(LEGACY_TICK_COLUMNS)))


def test_every_scenario_controller_is_registered_and_unknown_names_are_refused():
    assert set(CONTROLLERS) == set(SCENARIO_CONTROLLERS)
    sc = near_worker()
    from safe_traj.robot.model import RobotModel

    with pytest.raises(ConfigurationError, match="unknown controller .bogus.; valid: qp, qp-unverified, scaling, qp\\+shield"):
        make_controller("bogus", RobotModel.irb140(), sc.task_path(), sc)


def test_time_slices_enclose_the_true_body_over_their_interval():
    """Each slice [e_i, e_{i+1}] (s from the prediction tick) contains the person's true points at
    every time of the slice (independent check: the ground truth, not the predictor)."""
    sc = with_sensing(near_worker(), latency_s=0.0)
    limits = HumanLimits.ragaglia2018()
    agent = HumanAgent(sc.humans[0], 0, limits)
    est = TruthEstimator(sc, [agent], np.random.default_rng(0), 0.004)
    t0 = 0.3  # the worker starts leaning in
    (e,) = est.step(t0, [agent.snapshot(t0, agent.points(t0), 0.004)[0]])
    horizon = 0.43
    stage = OccupancyStage(make_predictors("ragaglia", limits), horizon, 0.02, True, n_slices=4)
    age = 0.6  # an old estimate (a lost track): the slices must start from its age
    t0 = t0 + age
    occ, valid_for = stage.step(t0, [e])
    assert isinstance(occ, TimedOccupancy) and len(occ.slices) == 4
    assert math.isclose(valid_for, horizon) and math.isclose(occ.horizon, horizon)
    for i in range(4):
        for tau in np.linspace(occ.edges[i], occ.edges[i + 1], 7):
            p = agent.points(t0 + tau)
            inside = np.zeros(len(p), bool)
            for v in occ.slices[i]:
                inside |= v.contains(p, tol=1e-6)
            assert inside.all(), f"slice {i} misses the body at {tau:.3f} s"
    # and each slice is the predictor's occupancy over the documented absolute interval
    (pred,) = make_predictors("ragaglia", limits)
    for i in range(4):
        ref = pred.predict(e, age + occ.edges[i], age + occ.edges[i + 1])
        assert len(ref) == len(occ.slices[i])
        for a, b in zip(ref, occ.slices[i]):
            assert np.allclose(a.vertices, b.vertices) and math.isclose(a.radius, b.radius)
    # the union covers every slice's interval
    p = agent.points(t0 + horizon)
    inside = np.zeros(len(p), bool)
    for v in occ.volumes:
        inside |= v.contains(p, tol=1e-6)
    assert inside.all()
