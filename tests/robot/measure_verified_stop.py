"""Cost and effect of the verified stop in a simple moving-obstacle closed loop (not a test).

    PYTHONPATH=. python tests/robot/measure_verified_stop.py [--ticks N] [--json FILE]
    PYTHONPATH=. python tests/robot/measure_verified_stop.py --adversarial [--seeds N]

``--adversarial``: instead, the closed loops of tests/robot/test_verified_stop.py (balls running
at 1.6 m/s straight at the robot's nearest link, obstacles appearing mid-run), N seeds x 100
ticks, default controller and eq. (67)-only: verification thread CPU split into accepted and
overridden ticks, override fraction, unverified/unproved stops, moving contacts.

IRB 140 on the demo pick-and-place path (progress clock), 3 balls (r = 0.1 m) on circles
0.45-0.75 m from the base at 0.4-1.0 m/s through the work area; the occupancy handed to the
controller is sound from the balls' speed bound 1.0 m/s, 21 slices of 20 ms (horizon 0.42 s).
Ideal tracking. Per controller: thread CPU (time.thread_time) of the whole tick and of the
verification (tick minus the inner controller's own step), median/p99; fraction of ticks whose
proposal was overridden; unverified stops; path progress (s of path time per s) as productivity;
moving contacts (exact numpy distances at tick boundaries).
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from safe_traj.demo import initial_configuration
from safe_traj.sim.path import ProgressClock, irb140_demo_path
from safe_traj.geometry.distance import segment_point_distance
from safe_traj.geometry.occupancy import TimedOccupancy
from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.controller import QPController, VerifiedStop, VerifiedStopParameters
from safe_traj.robot.model import RobotModel

DT = 0.004
EDGES = np.linspace(0.0, 0.42, 22)
VMAX_H = 1.0
R = 0.1


class Balls:
    def __init__(self, rng):
        self.orbits = [(rng.uniform(0.45, 0.75), rng.uniform(0, 2 * np.pi), rng.uniform(0.4, 1.0) / 1.0 * rng.choice([-1, 1]),
                        rng.uniform(0.2, 0.8)) for _ in range(3)]

    def centres(self, t):
        return np.array([[Rr * abs(np.cos(ph + w * t)) + 0.1, Rr * np.sin(ph + w * t), z] for Rr, ph, w, z in self.orbits])

    def occupancy(self, t):
        c = self.centres(t)
        slices = tuple(tuple(SweptVolume.ball(ci, R + VMAX_H * t1) for ci in c) for t1 in EDGES[1:])
        return TimedOccupancy(slices[-1], EDGES, slices)


def run(name, make, ticks, seed):
    model = RobotModel.irb140()
    ctrl = make(model)
    inner = getattr(ctrl, "inner", None)
    inner_cpu = [0.0]
    if inner is not None:
        step = inner.step

        def timed(*a):
            t = time.thread_time()
            r = step(*a)
            inner_cpu[0] = time.thread_time() - t
            return r
        inner.step = timed
    balls = Balls(np.random.default_rng(seed))
    path = irb140_demo_path(cycles=3)
    clock = ProgressClock(path)
    q = initial_configuration(model, path)
    v = np.zeros(6)
    data = model.create_data()
    tick_cpu, ver_cpu = np.empty(ticks), np.empty(ticks)
    overrides = contacts = 0
    for k in range(ticks):
        t = k * DT
        model.forward(data, q, v)
        ref = clock.reference(DT, data.tcp_position)
        occ = balls.occupancy(t)
        c0 = time.thread_time()
        res = ctrl.step(q, v, occ, ref)
        tick_cpu[k] = time.thread_time() - c0
        ver_cpu[k] = tick_cpu[k] - inner_cpu[0] if inner is not None else 0.0
        overrides += res.diagnostics.override
        q, v = res.q_next, res.qdot_next
        if np.any(v != 0):
            a, b = model.capsule_endpoints(data, q)
            cen = balls.centres(t + DT)
            for l in model.moving_capsules:
                if np.min(segment_point_distance(a[l], b[l], cen) - model.capsule_radii[l] - R) <= 0:
                    contacts += 1
                    break
    ms = lambda x, p: float(np.percentile(x, p) * 1e3)
    return {"controller": name, "ticks": ticks, "tick_cpu_ms_median": ms(tick_cpu, 50), "tick_cpu_ms_p99": ms(tick_cpu, 99),
            "verify_cpu_ms_median": ms(ver_cpu, 50), "verify_cpu_ms_p99": ms(ver_cpu, 99),
            "override_fraction": overrides / ticks, "unverified_stops": int(getattr(ctrl, "unverified_stops", 0)), "unproved_stops": int(getattr(ctrl, "unproved_stops", 0)),
            "path_progress_rate": clock.t / (ticks * DT), "moving_contacts": contacts}


def adversarial(seeds: int) -> list[dict]:
    from tests.robot.test_verified_stop import closed_loop

    model = RobotModel.irb140()
    out = []
    for name, man in (("verified sync,eq67 (default)", ("synchronised", "eq67")), ("verified eq67 only", ("eq67",))):
        ver_ms, ovr = [], []

        def make(m, man=man):
            ctrl = VerifiedStop(QPController(m), VerifiedStopParameters(manoeuvres=man))
            inner_step, outer_step = ctrl.inner.step, ctrl.step
            box = [0.0]

            def timed_inner(*a):
                t = time.thread_time()
                r = inner_step(*a)
                box[0] = time.thread_time() - t
                return r

            def timed_outer(*a):
                t = time.thread_time()
                r = outer_step(*a)
                ver_ms.append((time.thread_time() - t - box[0]) * 1e3)
                ovr.append(bool(r.diagnostics.override))
                return r
            ctrl.inner.step, ctrl.step = timed_inner, timed_outer
            return ctrl
        tot = dict(ticks=0, overrides=0, unverified=0, unproved=0, moving_contacts=0, infeasible=0)
        for seed in range(seeds):
            st = closed_loop(model, seed, ticks=100, factory=make)
            for k in tot:
                tot[k] += st[k]
        v, o = np.array(ver_ms), np.array(ovr)
        tot.update(controller=name, override_fraction=tot["overrides"] / tot["ticks"],
                   verify_cpu_ms_median=float(np.median(v)), verify_cpu_ms_p99=float(np.percentile(v, 99)),
                   verify_cpu_ms_accepted_median=float(np.median(v[~o])), verify_cpu_ms_accepted_p99=float(np.percentile(v[~o], 99)),
                   verify_cpu_ms_override_median=float(np.median(v[o])), verify_cpu_ms_override_p99=float(np.percentile(v[o], 99)))
        out.append(tot)
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--adversarial", action="store_true")
    ap.add_argument("--seeds", type=int, default=6)
    ap.add_argument("--ticks", type=int, default=1500)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    if a.adversarial:
        out = adversarial(a.seeds)
        for r in out:
            print(json.dumps(r))
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(out, fh, indent=1)
        return
    variants = [
        ("qp (unverified)", lambda m: QPController(m)),
        ("verified sync,eq67 (default)", lambda m: VerifiedStop(QPController(m))),
        ("verified eq67 only", lambda m: VerifiedStop(QPController(m), VerifiedStopParameters(manoeuvres=("eq67",)))),
        ("verified eq67,sync", lambda m: VerifiedStop(QPController(m), VerifiedStopParameters(manoeuvres=("eq67", "synchronised")))),
    ]
    out = [run(n, f, a.ticks, a.seed) for n, f in variants]
    for r in out:
        print(json.dumps(r))
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(out, fh, indent=1)


if __name__ == "__main__":
    main()
