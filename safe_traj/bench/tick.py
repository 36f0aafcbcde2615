"""Controller tick time: kinematics, distances + safety rows, QP, for the IRB 140.

The robot follows the pick-and-place path while a realistic obstacle set moves around it:
6 convex volumes of ~30 vertices each (swept limbs) and 8 capsules, drifting on circles
0.55-1.3 m from the base, so pre-processing keeps some pairs and drops others. Volumes are
built outside the timed tick (that is the occupancy predictor's cost, see ``bench occupancy``).

A sample of the tick QPs is recorded and re-solved, one-shot, through ``qpsolvers`` with
ProxQP, DAQP and quadprog for comparison (the tick itself uses ProxQP directly, warm-started).
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ticks", type=int, default=10_000, help="number of control ticks (default 10000)")
    parser.add_argument("--record-every", type=int, default=10, help="record every N-th QP for the solver comparison")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", metavar="FILE", default=None, help="write results as JSON")


def _ellipsoid_points(rng: np.random.Generator, k: int, axes: np.ndarray) -> np.ndarray:
    p = rng.normal(size=(k, 3))
    p /= np.linalg.norm(p, axis=1, keepdims=True)
    return p * axes


class _ObstacleField:
    """6 convex volumes + 8 capsules moving on circles around the robot."""

    def __init__(self, rng: np.random.Generator) -> None:
        self.hull_shapes = [_ellipsoid_points(rng, 30, rng.uniform(0.08, 0.22, 3)) for _ in range(6)]
        self.hull_orbits = [(rng.uniform(0.6, 1.3), rng.uniform(0, 2 * np.pi), rng.uniform(0.15, 0.4) * rng.choice([-1, 1]),
                             rng.uniform(0.2, 1.2)) for _ in range(6)]
        self.cap_orbits = [(rng.uniform(0.55, 1.3), rng.uniform(0, 2 * np.pi), rng.uniform(0.1, 0.4) * rng.choice([-1, 1]),
                            rng.uniform(0.1, 1.0), rng.uniform(0.2, 0.45)) for _ in range(8)]

    def volumes(self, t: float):
        from safe_traj.geometry.volume import SweptVolume

        out = []
        for shape, (R, ph, w, z) in zip(self.hull_shapes, self.hull_orbits):
            a = ph + w * t
            # restrict to the robot's front half-plane where the pick-and-place happens
            c = np.array([R * abs(np.cos(a)) + 0.1, R * np.sin(a), z])
            out.append(SweptVolume(shape + c, 0.07, part="limb", model="bench"))
        for R, ph, w, z, L in self.cap_orbits:
            a = ph + w * t
            c = np.array([R * abs(np.cos(a)) + 0.1, R * np.sin(a), z])
            out.append(SweptVolume.capsule(c, c + np.array([0.0, 0.0, L]), 0.07, part="segment", model="bench"))
        return out


def _stats(x: np.ndarray) -> dict[str, float]:
    return {"median": float(np.median(x)), "p90": float(np.percentile(x, 90)), "p99": float(np.percentile(x, 99)),
            "max": float(np.max(x)), "mean": float(np.mean(x))}


def run(args: argparse.Namespace) -> int:
    from safe_traj.errors import ConfigurationError
    from safe_traj.demo import initial_configuration
    from safe_traj.sim.path import ProgressClock, irb140_demo_path
    from safe_traj.robot.controller import ControllerParameters, SafeTrajectoryController
    from safe_traj.robot.model import RobotModel

    if args.ticks < 100:
        raise ConfigurationError(f"--ticks must be >= 100, got {args.ticks}")
    rng = np.random.default_rng(args.seed)
    model = RobotModel.irb140()
    params = ControllerParameters()
    ctrl = SafeTrajectoryController(model, params)
    ctrl.record_qp = True
    field = _ObstacleField(rng)
    path = irb140_demo_path(cycles=3)
    q = initial_configuration(model, path)
    v = np.zeros(model.nq)
    data = model.create_data()
    model.forward(data, q, v)
    clock = ProgressClock(path)
    n = args.ticks
    tick = np.empty(n)
    stages = {k: np.empty(n) for k in ("kinematics", "distances", "constraints", "assembly", "solve")}
    rows_b = np.empty(n)
    rows_a = np.empty(n)
    brakes = retries = 0
    recorded = []
    for k in range(n):
        t = k * params.dt
        if clock.done:
            clock = ProgressClock(path)
        ref = clock.reference(params.dt, data.tcp_position)
        vols = field.volumes(t)
        res = ctrl.step(q, v, vols, ref)
        d = res.diagnostics
        tick[k] = d.total_ms
        for s in stages:
            stages[s][k] = d.stages_ms.get(s, np.nan)
        rows_b[k], rows_a[k] = d.rows_before, d.rows_after
        brakes += d.brake
        retries += d.retried
        if not d.brake and k % args.record_every == 0 and ctrl.last_qp is not None:
            recorded.append(ctrl.last_qp)
        q, v = res.q_next, res.qdot_next
        model.forward(data, q, v)

    solvers = _compare_solvers(recorded)
    out = {
        "benchmark": "tick",
        "robot": "abb_irb140",
        "ticks": n,
        "obstacles": {"convex_volumes": 6, "vertices_each": 30, "capsules": 8, "moving": True},
        "tick_ms": _stats(tick),
        "stages_ms": {s: float(np.nanmedian(x)) for s, x in stages.items()},
        "stages_ms_p99": {s: float(np.nanpercentile(x, 99)) for s, x in stages.items()},
        "rows": {"before": float(np.mean(rows_b)), "after": float(np.mean(rows_a)), "after_max": int(rows_a.max())},
        "brake_ticks": int(brakes),
        "retries": int(retries),
        "solvers_ms": solvers,
        "solvers_note": "median one-shot solve of the same recorded QPs through qpsolvers; "
                        "'proxqp_warm_direct' is the tick's own warm-started dense ProxQP",
        "machine": {"python": platform.python_version(), "cpu_count": os.cpu_count(), "platform": platform.platform()},
    }
    out["solvers_ms"]["proxqp_warm_direct"] = float(np.nanmedian(stages["solve"]))
    _print_table(out)
    if args.json:
        _write_json(args.json, out)
    return 0


def _compare_solvers(recorded: list) -> dict[str, float]:
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover
        return {}
    res: dict[str, float] = {}
    for name in ("proxqp", "daqp", "quadprog"):
        if name not in qpsolvers.available_solvers:
            res[name] = float("nan")
            continue
        times = []
        for H, g, C, lb, ub, lo, hi in recorded:
            fin = np.isfinite(lb) & (lb > -1e19)
            G = np.vstack([C, -C[fin]])
            h = np.concatenate([ub, -lb[fin]])
            t0 = time.perf_counter()
            qpsolvers.solve_qp(H, g, G, h, lb=lo, ub=hi, solver=name)
            times.append((time.perf_counter() - t0) * 1e3)
        res[name] = float(np.median(times)) if times else float("nan")
    return res


def _print_table(out: dict) -> None:
    t = out["tick_ms"]
    print(f"safe-traj bench tick: {out['ticks']} ticks, IRB 140, 6 hulls x 30 vertices + 8 capsules (moving)")
    print(f"  tick            median {t['median']:.3f} ms   p90 {t['p90']:.3f}   p99 {t['p99']:.3f}   max {t['max']:.3f}")
    print("  stages (median) " + "   ".join(f"{k} {v:.3f}" for k, v in out["stages_ms"].items()))
    r = out["rows"]
    print(f"  safety rows     {r['before']:.0f} before, {r['after']:.1f} after pre-processing (max {r['after_max']})")
    print(f"  brake ticks     {out['brake_ticks']}   cold retries {out['retries']}")
    print("  solvers (ms)    " + "   ".join(f"{k} {v:.3f}" for k, v in out["solvers_ms"].items()))


def _write_json(path: str, obj: dict) -> None:
    from safe_traj.atomic_file import write_json_file_atomic

    write_json_file_atomic(path, obj)
