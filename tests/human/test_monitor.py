"""The out-of-bounds monitor (safe_traj.human.occupancy.monitor, issue 14).

Claims checked against independent formulations:
- a person within the bounds, with estimation errors AT their stated bounds in the worst
  direction, is never flagged (the checks subtract the error bounds);
- motion beyond the bound by more than the error is flagged on the first estimate showing it;
- the Table-1 point-speed bound is an upper bound of finite-differenced point speeds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from safe_traj.errors import ConfigurationError
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import HumanModel
from safe_traj.human.occupancy.cartesian import CartesianParameters
from safe_traj.human.occupancy.monitor import MonitorParams, OutOfBoundsMonitor, table1_point_speed_bound
from safe_traj.human.state import HumanEstimate
from safe_traj.sim.motion.keyframe import scripted_motion
from safe_traj.sim.motion.throw import THROW_FACTOR, throw_motion
from safe_traj.sim.scenario import HumanConfig

LIM = HumanLimits.ragaglia2018()
DP, DV = 0.03, 0.10  # the estimate's stated error bounds (m, m/s): the default truth-sensing ones


def _worst_case_estimates(motion, t0: float, t1: float, dt: float = 0.004):
    """Estimates of ``motion`` with errors at their bounds in the direction that most inflates
    every check: velocities pushed by +DV along the true velocity, points displaced by DP
    alternately along and against the motion direction (maximises successive displacements)."""
    model = motion.model
    out = []
    for k, t in enumerate(np.arange(t0, t1, dt)):
        p, v, a = motion.state(t)
        P, V, A = model.point_kinematics(p, v, a)
        u = V / np.maximum(np.linalg.norm(V, axis=1, keepdims=True), 1e-12)
        u[np.linalg.norm(V, axis=1) < 1e-12] = (1.0, 0.0, 0.0)
        sign = 1.0 if k % 2 else -1.0
        out.append(HumanEstimate(t, 0, p, v, a, model.dimensions, P + sign * DP * u, V + DV * u, A,
                                 position_error_bound=DP, velocity_error_bound=DV))
    return out


def _table1_monitor() -> OutOfBoundsMonitor:
    return OutOfBoundsMonitor(MonitorParams(point_v_max=table1_point_speed_bound(LIM), limits=LIM, joint_rate_error=0.0))


@pytest.mark.parametrize("variant", ["reach", "lean", "walk_by"])
def test_within_bounds_person_is_never_flagged_by_noise_at_its_bound(variant: str) -> None:
    motion = scripted_motion(HumanConfig(variant=variant, jitter=False), LIM, "[test]")
    ests = _worst_case_estimates(motion, 0.0, min(motion.duration, 12.0))
    mon = _table1_monitor()
    assert all(mon.update([e]) == [] for e in ests)
    # the Cartesian pereira2017 bounds (2 m/s, 50 m/s^2): the scripted points stay far below them
    cart = CartesianParameters.pereira2017()
    mon_c = OutOfBoundsMonitor(MonitorParams(point_v_max=cart.v_max_array(), point_a_max=cart.a_max_array()))
    assert all(mon_c.update([e]) == [] for e in ests)


def test_a_monitor_ignoring_the_error_bounds_false_alarms_on_the_same_data() -> None:
    """The mutant: thresholds without the error bounds flag the within-bounds worst-case data
    (so the test above does exercise the error-bound subtraction)."""
    motion = scripted_motion(HumanConfig(variant="reach", jitter=False), LIM, "[test]")
    ests = _worst_case_estimates(motion, 0.0, 8.0)
    stripped = [HumanEstimate(e.t, 0, e.p, e.pdot, e.pddot, e.dimensions, e.points, e.point_velocities,
                              e.point_accelerations) for e in ests]
    cart = CartesianParameters.pereira2017()
    mon = OutOfBoundsMonitor(MonitorParams(point_v_max=cart.v_max_array(), point_a_max=cart.a_max_array()))
    assert any(mon.update([e]) for e in stripped)


def test_speed_check_fires_exactly_beyond_bound_plus_error() -> None:
    model = HumanModel()
    mon = OutOfBoundsMonitor(MonitorParams(point_v_max=2.0))
    p = np.zeros(12)
    P, _, A = model.point_kinematics(p, np.zeros(12), np.zeros(12))
    for k, (speed, flagged) in enumerate(((2.0 + DV - 0.01, False), (2.0 + DV + 0.01, True))):
        V = np.zeros((9, 3))
        V[5] = (speed, 0.0, 0.0)
        e = HumanEstimate(float(k), 0, p, np.zeros(12), np.zeros(12), model.dimensions, P, V, A, DP, DV)
        assert bool(mon.check(e)) == flagged


def test_displacement_check_subtracts_both_position_errors() -> None:
    model = HumanModel()
    mon = OutOfBoundsMonitor(MonitorParams(point_v_max=2.0))
    p = np.zeros(12)
    P, V, A = model.point_kinematics(p, np.zeros(12), np.zeros(12))
    h = 0.004
    e0 = HumanEstimate(0.0, 0, p, np.zeros(12), np.zeros(12), model.dimensions, P, V, A, DP, 0.0)
    for step, flagged in ((2.0 * h + 2 * DP - 1e-3, False), (2.0 * h + 2 * DP + 1e-3, True)):
        P1 = P.copy()
        P1[5, 1] += step
        e1 = HumanEstimate(h, 0, p, np.zeros(12), np.zeros(12), model.dimensions, P1, V, A, DP, 0.0)
        assert ("displacement" in mon.check(e1, e0)) == flagged


def test_throw_is_flagged_on_the_first_estimate_beyond_table1() -> None:
    """The throw's joint rates (exact estimate): flagged at the first sample whose rates exceed
    Table 1 (independently: the first sample where |v_j| > vel bound), not before."""
    motion = throw_motion(HumanConfig(start=(1.15, 0.0), t_start_s=0.1, jitter=False), LIM, "[test]", throws=1)
    arr = LIM.arrays()
    vb = np.maximum(-arr["vel_min"], arr["vel_max"])
    ab = np.maximum(-arr["acc_min"], arr["acc_max"])
    mon = _table1_monitor()
    first_truth = first_flag = None
    peak = 0.0
    for k, t in enumerate(np.arange(0.0, 1.2, 0.004)):
        p, v, a = motion.state(t)
        peak = max(peak, float(np.max(np.abs(v[3:]) / vb[3:])))
        if first_truth is None and (np.any(np.abs(v[3:]) > vb[3:] + 1e-6) or np.any(np.abs(a[3:]) > ab[3:] + 1e-6)):
            first_truth = k
        e = HumanEstimate.from_joint_state(motion.model, p, v, a, t=t)
        if first_flag is None and mon.update([e]):
            first_flag = k
    assert first_truth is not None and first_flag == first_truth
    assert peak == pytest.approx(THROW_FACTOR, rel=0.02) and 2.0 <= THROW_FACTOR <= 3.0


def test_table1_point_speed_bound_holds_for_random_states_within_table1() -> None:
    rng = np.random.default_rng(3)
    model = HumanModel()
    bound = table1_point_speed_bound(LIM, model)
    arr = LIM.arrays()
    lo, hi = arr["pos_min"].copy(), arr["pos_max"].copy()
    lo[:2], hi[:2] = -1.0, 1.0
    worst = 0.0
    for _ in range(300):
        p = LIM.project_admissible(rng.uniform(lo, hi))
        th = p[2]
        vb = rng.choice([0, 1], size=12) * (arr["vel_max"] - arr["vel_min"]) + arr["vel_min"]  # corners
        v = vb.copy()
        v[0], v[1] = math.cos(th) * vb[0] - math.sin(th) * vb[1], math.sin(th) * vb[0] + math.cos(th) * vb[1]
        h = 1e-6
        P0 = model.point_kinematics(p, np.zeros(12), np.zeros(12))[0]
        P1 = model.point_kinematics(p + h * v, np.zeros(12), np.zeros(12))[0]
        speed = np.linalg.norm(P1 - P0, axis=1) / h
        worst = max(worst, float(np.max(speed / bound)))
    assert worst <= 1.0 + 1e-6
    assert worst > 0.3  # the bound is not vacuous


def test_params_are_validated() -> None:
    with pytest.raises(ConfigurationError, match="point_v_max"):
        MonitorParams(point_v_max=-1.0)
    with pytest.raises(ConfigurationError, match="needs limits"):
        MonitorParams(joint_rate_error=0.0)
    with pytest.raises(ConfigurationError, match="joint_acc_error"):
        MonitorParams(joint_acc_error=math.nan)
