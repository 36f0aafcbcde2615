"""A person out of bounds in the closed loop (issue 14): monitor, Γ_POS fallback, metrics, throw.

The closed-loop claims: with the default verified controller (``qp``) and a person throwing an
arm toward the robot at 3x the Table 1 joint rates, 0 robot-moving contacts, the monitor
detects within 2 ticks of the estimate showing the excess, every prediction made after the
detection contains the person's true skeleton points; the mutant without the fallback (monitor
only) has predictions made after the detection that miss the true points. A within-bounds
person is never flagged.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from safe_traj.human.limits import HumanLimits
from safe_traj.human.occupancy.monitor import Detection
from safe_traj.human.state import HumanEstimate
from safe_traj.sim.loop import run_simulation
from safe_traj.sim.occupancy import OccupancyStage, OobFallback, make_oob_monitor, make_predictors
from safe_traj.sim.scenario import BEHAVIOURS, HumanConfig, parse_scenario

from tests.sim.helpers import NEAR_WORKER

#: the worker bent over the table, throwing the right arm toward the robot at t ~ 0.1 s
THROW = NEAR_WORKER.replace('behaviour = "scripted"\nvariant = "lean"\nstart = [1.10, -0.25]',
                            'behaviour = "throw"\njitter = false\nt_start_s = 0.1\nstart = [1.0, 0.15]')


def _throw_run(enabled: bool):
    sc = parse_scenario(THROW, "<throw>")
    assert sc.humans[0].behaviour == "throw" and sc.controller.name == "qp"
    return run_simulation(sc, seed=0, max_duration_s=1.3, oob_fallback=OobFallback(enabled=enabled)).metrics


@pytest.fixture(scope="module")
def with_fallback():
    return _throw_run(True)


def test_throw_in_closed_loop_is_detected_and_contained(with_fallback) -> None:
    m = with_fallback
    assert m["human_out_of_bounds_ticks"] > 0  # the behaviour does leave the bounds
    assert m["contacts_robot_moving"] == 0
    assert m["oob_onsets"] >= 1 and m["oob_onsets_undetected"] == 0 and m["oob_detections"] >= 1
    assert m["oob_detection_delay_after_estimate_ticks"] and max(m["oob_detection_delay_after_estimate_ticks"]) <= 2
    # vs the true onset the delay is the sensing latency (0.02 s = 5 ticks) plus the above
    assert max(m["oob_detection_delay_ticks"]) <= 5 + 2
    assert m["oob_fallback_ticks"] > 0
    assert m["oob_uncontained_after_detection_ticks"] == 0


def test_without_the_fallback_the_occupancy_misses_the_person(with_fallback) -> None:
    mutant = _throw_run(False)
    assert mutant["oob_detections"] == with_fallback["oob_detections"]  # same monitor, same detection
    assert mutant["oob_fallback_ticks"] == 0
    assert mutant["oob_uncontained_after_detection_ticks"] > 0


def test_within_bounds_person_is_not_flagged_in_the_loop() -> None:
    sc = parse_scenario(NEAR_WORKER, "<near worker>")
    m = run_simulation(sc, seed=1, max_duration_s=1.5).metrics
    assert m["human_out_of_bounds_ticks"] == 0
    assert m["oob_detections"] == 0 and m["oob_fallback_ticks"] == 0 and m["oob_onsets"] == 0


def test_stage_switches_to_gamma_pos_at_once_and_back_after_the_hold_off() -> None:
    lim = HumanLimits.ragaglia2018()
    from safe_traj.human.model import HumanModel
    model = HumanModel()
    p = np.zeros(12)
    p[0] = 1.2
    stage = OccupancyStage(make_predictors("ragaglia", lim), 0.43, 0.04, True, 2,
                           monitor=make_oob_monitor("ragaglia", lim, "truth"), fallback=OobFallback(hold_off_s=0.1))
    calm = HumanEstimate.from_joint_state(model, p, np.zeros(12), t=0.0)
    occ, _ = stage.step(0.0, [calm])
    assert {v.model for v in occ.volumes} != {"pos"}
    v = np.zeros(12)
    v[5] = 2.0 * np.pi / 2  # shoulder flexion at twice Table 1's pi/2 rad/s
    fast = HumanEstimate.from_joint_state(model, p, v, t=0.004)
    occ, _ = stage.step(0.008, [fast])  # before the next prediction period: re-predicted now
    assert stage.t_pred == 0.008 and stage.detections == 1
    assert {vol.model for vol in occ.volumes} == {"pos"}
    assert all(isinstance(d, Detection) and "joint_rate" in d.reasons for d in stage.last_detections)
    calm2 = HumanEstimate.from_joint_state(model, p, np.zeros(12), t=0.2)
    occ, _ = stage.step(0.2, [calm2])  # hold-off over, next period: the regular model again
    assert {vol.model for vol in occ.volumes} != {"pos"} and not stage.in_episode
    assert stage.fallback_ticks == 1


def test_throw_is_a_registered_behaviour() -> None:
    assert "throw" in BEHAVIOURS
    sc = parse_scenario(NEAR_WORKER, "<t>").with_overrides(behaviour="throw")
    assert [h.behaviour for h in sc.humans] == ["throw"] and sc.behaviour_label() == "throw"
    from safe_traj.sim.agents import HumanAgent
    agent = HumanAgent(replace(HumanConfig(), behaviour="throw"), 0, HumanLimits.ragaglia2018())
    assert agent.has_joint_state and agent.points(0.0).shape == (9, 3)
