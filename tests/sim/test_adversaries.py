"""The adversaries never leave the human model's bounds, and they do not hold back.

Independent check (not the module's own ``state_in_bounds``): at every tick the executed joint
state is compared with Ragaglia et al. Table 1 / eq. (34)-(35) through ``HumanLimits`` directly
(positions with ``is_admissible``; velocities and accelerations per DOF, the base's resolved in the
body frame, eq. 33), and the reported acceleration must be the one that was integrated
(``p+ = p + dt v + dt²/2 a``, ``v+ = v + dt a``), so a source cannot hide a velocity jump.
The robot is an IRB 140 moving along a random smooth joint trajectory.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from safe_traj.human.limits import HumanLimits
from safe_traj.robot.model import RobotModel
from safe_traj.sim.motion import ADVERSARIES, AdversaryParams, make_adversary

DT = 0.004


def _violations(lim: HumanLimits, p: np.ndarray, v: np.ndarray, a: np.ndarray, tol: float = 1e-9) -> list[str]:
    arr = lim.arrays()
    out = []
    if not lim.is_admissible(p, tol=tol):
        out.append("position")
    c, s = math.cos(p[2]), math.sin(p[2])
    for X, lo, hi, what in ((v, arr["vel_min"], arr["vel_max"], "velocity"), (a, arr["acc_min"], arr["acc_max"], "acceleration")):
        body = np.array([c * X[0] + s * X[1], -s * X[0] + c * X[1], *X[2:]])
        bad = np.flatnonzero((body < lo - tol) | (body > hi + tol))
        out += [f"{what} of DOF {j}: {body[j]:.6g} not in [{lo[j]:.6g}, {hi[j]:.6g}]" for j in bad]
    return out


def _drive(name: str, seed: int, ticks: int, start: tuple[float, float], heading: float, speed: float = 0.0,
           robot_moves: bool = True, **kw):
    rng = np.random.default_rng(seed)
    lim = HumanLimits.ragaglia2018()
    model = RobotModel.irb140()
    data = model.create_data()
    q0 = rng.uniform(-1.0, 1.0, 6) * np.array([1.5, 0.6, 0.6, 1.5, 1.0, 1.5])
    amp = rng.uniform(0.1, 0.8, 6) if robot_moves else np.zeros(6)
    om = rng.uniform(0.5, 2.0, 6)
    ph = rng.uniform(0, 2 * math.pi, 6)
    params = AdversaryParams(start=start, heading=heading, speed=speed)
    adv = make_adversary(name, params, lim, DT, np.random.default_rng(seed + 1), **kw)
    problems: list[str] = []
    min_gap = math.inf
    p, v, _ = adv.state(0.0)
    for k in range(ticks):
        t = k * DT
        q = q0 + amp * np.sin(om * t + ph)
        model.forward(data, q, amp * om * np.cos(om * t + ph))
        from safe_traj.sim.motion.bounded import body_distance  # distance of the sampled body (metric only)

        gap = float(body_distance(adv.points(t)[None], data.r_a, data.r_b, model.capsule_radii)[0])
        min_gap = min(min_gap, gap)
        adv.advance(t, DT, data.r_a, data.r_b, gap, model.capsule_radii, data.tcp_position)
        p1, v1, a1 = adv.state(t + DT)
        problems += [f"tick {k}: {m}" for m in _violations(lim, p1, v1, a1)]
        if not (np.allclose(p1, p + DT * v + 0.5 * DT * DT * a1, atol=1e-12) and np.allclose(v1, v + DT * a1, atol=1e-12)):
            problems.append(f"tick {k}: the reported acceleration is not the integrated one")
        p, v = p1, v1
    return adv, problems, min_gap


@pytest.mark.parametrize("name", ADVERSARIES)
@pytest.mark.parametrize("seed", [0, 1])
def test_adversary_stays_within_the_model_bounds(name: str, seed: int) -> None:
    rng = np.random.default_rng(100 + seed)
    ang = rng.uniform(-math.pi, math.pi)
    r = rng.uniform(0.9, 1.6)
    start = (r * math.cos(ang), r * math.sin(ang))
    heading = ang + math.pi + rng.uniform(-0.5, 0.5)
    adv, problems, _ = _drive(name, seed, 600, start, heading, speed=0.6 if name == "lunge" else 0.0,
                              **({"trigger_m": 0.9} if name == "hider" else {}))
    assert problems == []
    assert adv.out_of_bounds_ticks == 0


def test_bounds_hold_at_the_joint_limits() -> None:
    """Started at the edge of eq. (34) with the arms moving toward the limits: the brake verification
    must stop them in time (a policy ignoring the limits would leave them within a few ticks)."""
    lim = HumanLimits.ragaglia2018()
    adv = make_adversary("greedy", AdversaryParams(start=(1.2, 0.0), heading=math.pi), lim, DT, np.random.default_rng(3))
    dyn = adv.dyn
    model = RobotModel.irb140()
    data = model.create_data()
    model.forward(data, np.array([0.0, 0.4, 0.2, 0.0, 0.8, 0.0]), np.zeros(6))
    bad = []
    for k in range(600):
        # ask for the largest accelerations toward the upper bounds on every arm DOF
        A = np.tile(np.asarray(lim.arrays()["acc_max"]), (1, 1))
        A[0, :4] = 0.0
        Aok, _, _ = dyn.admissible_candidates(A)
        dyn.apply(Aok[0])
        bad += _violations(lim, *adv.state(0.0))
    assert bad == []
    # it did move toward the limits (not frozen)
    assert adv.state(0.0)[0][7] > 2.8


def test_greedy_reaches_a_static_robot_and_hider_waits() -> None:
    adv, problems, gap = _drive("greedy", 5, 2000, (1.3, 0.2), math.pi, robot_moves=False)
    assert problems == []
    assert gap <= 0.0  # it walks and reaches into the robot: nothing holds it back
    hid, problems, _ = _drive("hider", 5, 300, (1.9, 0.2), math.pi, robot_moves=False, trigger_m=0.3)
    assert problems == []
    assert hid.triggered_at is None and np.all(hid.state(0.0)[1] == 0.0)
