"""The fusion's error bounds cover the truth on EVERY tick when the person moves at Table 1's
limits (issue 12): bang-bang accelerations at +-a_max on every DOF at once, switching at random
times, with the velocities kept inside Table 1 -- the worst case of the bounded-acceleration
model the deterministic lag-bias term of :mod:`safe_traj.human.fusion.kalman` encloses.

Independent formulation: the ground truth is integrated exactly (piecewise-constant
accelerations) and compared with the estimate's points and point velocities (model forward
kinematics of the truth), from the first estimate on (the start-up transient included)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from fusion_sim_helpers import make_tracker, run
from safe_traj.sim.motion import FunctionMotion
from safe_traj.sim.sensors import SensorRig, default_two_sensor_rig
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import N_DOF, HumanModel

LIM = HumanLimits.ragaglia2018()


def bang_bang_motion(seed: int, duration: float = 8.0, model: HumanModel | None = None) -> FunctionMotion:
    """Every angle DOF at +-a_max (Table 1) with random switching times (0.15-0.8 s), switched
    early when its velocity would leave 90 % of Table 1's velocity range or its position the
    middle of its range; walking: forward speed bang-bang at +-0.1 m/s^2 in [0, 0.3] m/s while
    turning at +-pi/8 rad/s^2. Exact integration of the piecewise-constant accelerations."""
    rng = np.random.default_rng(seed)
    arr = LIM.arrays()
    dt = 0.001
    n = int(duration / dt) + 2
    p = np.zeros((n, N_DOF))
    v = np.zeros((n, N_DOF))
    a = np.zeros((n, N_DOF))
    c = np.array([1.5, 0.2, math.pi, 0.15, 0.5, 0.5, 0.3, 1.4, 0.5, 0.5, 0.3, 1.4])
    half = np.array([0, 0, 0, 0.15, 0.35, 0.35, 0.25, 0.4, 0.35, 0.35, 0.25, 0.4])
    amax = np.maximum(np.abs(arr["acc_min"]), np.abs(arr["acc_max"]))
    vmax = 0.9 * np.minimum(np.abs(arr["vel_min"]), np.abs(arr["vel_max"]))
    vmax[0] = 0.9 * arr["vel_max"][0]
    sign = rng.choice([-1.0, 1.0], N_DOF)
    next_switch = rng.uniform(0.15, 0.8, N_DOF)
    p[0] = c
    speed, v_speed = 0.1, 0.0
    for k in range(n - 1):
        t = k * dt
        for d in range(2, N_DOF):
            out_v = abs(v[k, d]) >= vmax[d] and np.sign(v[k, d]) == sign[d]
            out_p = d >= 3 and abs(p[k, d] - c[d]) >= half[d] and np.sign(p[k, d] - c[d]) == np.sign(v[k, d]) == sign[d]
            if t >= next_switch[d] or out_v or out_p:
                sign[d] = -sign[d]
                next_switch[d] = t + rng.uniform(0.15, 0.8)
        acc = sign * amax
        # walking: forward speed s in [0, 0.3] m/s bang-bang at 0.1 m/s^2, heading as an angle DOF
        if (speed >= 0.3 and sign[0] > 0) or (speed <= 0.0 and sign[0] < 0) or t >= next_switch[0]:
            sign[0] = -sign[0]
            next_switch[0] = t + rng.uniform(0.5, 2.0)
        a_s = sign[0] * 0.1
        th, om = p[k, 2], v[k, 2]
        a[k, 2:] = acc[2:]
        # world-frame base acceleration of a unicycle: d/dt (s e(th)) = a_s e + s om e_perp
        e = np.array([math.cos(th), math.sin(th)])
        ep = np.array([-math.sin(th), math.cos(th)])
        a[k, :2] = a_s * e + speed * om * ep
        p[k + 1] = p[k] + dt * v[k] + 0.5 * dt * dt * a[k]
        v[k + 1] = v[k] + dt * a[k]
        speed = min(max(speed + dt * a_s, 0.0), 0.3)
        v[k + 1, :2] = speed * np.array([math.cos(p[k + 1, 2]), math.sin(p[k + 1, 2])])
    a[-1] = a[-2]

    def fn(t: float):
        i = min(int(t / dt), n - 2)
        s = t - i * dt
        return p[i] + s * v[i] + 0.5 * s * s * a[i], v[i] + s * a[i], a[i]

    return FunctionMotion(fn, model or HumanModel())


def _coverage(log):
    pe, ve = log.pos_err(), log.vel_err()
    return pe / log.pos_bound, ve / log.vel_bound


@pytest.mark.parametrize("seed", [0, 1])
def test_bang_bang_at_table1_limits_inside_bounds_every_tick(seed):
    motion = bang_bang_motion(seed)
    tracker = make_tracker(2)
    log = run(tracker, default_two_sensor_rig(seed + 10), motion, 8.0)
    rp, rv = _coverage(log)
    assert log.t[0] < 0.1 and len(log.t) > 1900  # from the track start on
    assert rp.max() <= 1.0, f"position error {rp.max():.3f} x its bound"
    assert rv.max() <= 1.0, f"velocity error {rv.max():.3f} x its bound"


def test_late_sensor_and_dropouts_at_the_limits_inside_bounds():
    base = default_two_sensor_rig(5)
    rig = SensorRig([dataclasses.replace(base.specs[0], dropout_prob=0.1),
                     dataclasses.replace(base.specs[1], latency_s=0.06, dropout_prob=0.1)], seed=5)
    log = run(make_tracker(2), rig, bang_bang_motion(3), 6.0)
    rp, rv = _coverage(log)
    assert rp.max() <= 1.0 and rv.max() <= 1.0


def test_deterministic_term_is_needed_at_the_limits(monkeypatch):
    """Mutant check: with the motion (lag-bias) term removed from the bounds, motion at the
    limits leaves the noise-only bound, so that term is what makes the bound hold."""
    import safe_traj.human.fusion.bounds as B

    def no_motion_term(model, data, t=None):
        z = np.zeros(data.S.shape[0])
        return z, z

    monkeypatch.setattr(B, "deterministic_bounds", no_motion_term)
    # the numpy backend (the patch reaches it; the compiled tick equals it, tests/human/test_fusion_compiled.py)
    log = run(make_tracker(2, backend="reference"), default_two_sensor_rig(10), bang_bang_motion(0), 6.0)
    rp, rv = _coverage(log)
    assert max(rp.max(), rv.max()) > 1.0


def test_more_sensors_of_one_kind_reduce_the_bound():
    motion = bang_bang_motion(2)
    out = []
    for n in (2, 4):
        base = default_two_sensor_rig(7)
        specs = [dataclasses.replace(base.specs[i % 2], phase_s=i / (30.0 * n)) for i in range(n)]
        log = run(make_tracker(n), SensorRig(specs, seed=7), motion, 4.0)
        m = log.after(2.0)
        out.append((float(np.median(log.pos_bound[m])), float(np.median(log.vel_bound[m]))))
    assert out[1][0] < 0.95 * out[0][0] and out[1][1] < 0.95 * out[0][1], out
