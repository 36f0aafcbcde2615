"""Controller tick time: kinematics, distances + safety rows, QP, for the IRB 140.

The robot follows the pick-and-place path while a realistic obstacle set moves around it:
6 convex volumes of ~30 vertices each (swept limbs) and 8 capsules, drifting on circles
0.55-1.3 m from the base, so pre-processing keeps some pairs and drops others. Volumes are
built outside the timed tick (that is the occupancy predictor's cost, see ``bench occupancy``).

Both controller backends run the same closed loop: ``compiled`` (safe_traj._core, the default)
and ``reference`` (the numpy oracle); times are thread CPU (``time.thread_time``) and wall.
A sample of the reference's tick QPs is recorded and re-solved, one-shot, through ``qpsolvers``
with ProxQP, DAQP and quadprog for comparison (the tick itself uses ProxQP directly, warm-started).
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


def _stats(x: np.ndarray) -> dict[str, float | None]:
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if x.size == 0:
        return {"median": None, "p90": None, "p99": None, "max": None, "mean": None}
    return {"median": float(np.median(x)), "p90": float(np.percentile(x, 90)), "p99": float(np.percentile(x, 99)),
            "max": float(np.max(x)), "mean": float(np.mean(x))}


def _run_backend(backend: str, args: argparse.Namespace, prepacked: bool = False,
                 solver: str = "proxqp", verifier: str | None = None) -> tuple[dict, list]:
    """Closed loop over the obstacle field with one backend; per-tick thread CPU and wall time."""
    from safe_traj.demo import initial_configuration
    from safe_traj.sim.path import ProgressClock, irb140_demo_path
    from safe_traj.robot.controller.compiled import ControllerParameters, CompiledController, VolumeArrays
    from safe_traj.robot.model import RobotModel

    rng = np.random.default_rng(args.seed)
    model = RobotModel.irb140()
    params = ControllerParameters()
    if verifier is None:
        ctrl = CompiledController(model, params, backend=backend, solver=solver)
        reference = ctrl._reference if backend == "reference" else None
    else:  # the library default: the compiled tick behind a verified stop, with the given verifier
        from safe_traj.robot.controller.verified import SafeTrajectoryController

        ctrl = SafeTrajectoryController(model, params, backend=backend, verifier_backend=verifier)
        reference = None
    verify_cpu = []
    if reference is not None:
        reference.record_qp = True
    field = _ObstacleField(rng)
    path = irb140_demo_path(cycles=3)
    q = initial_configuration(model, path)
    v = np.zeros(model.nq)
    data = model.create_data()
    model.forward(data, q, v)
    clock = ProgressClock(path)
    n = args.ticks
    cpu = np.empty(n)
    wall = np.empty(n)
    stages = {k: np.full(n, np.nan) for k in ("kinematics", "distances", "constraints", "assembly", "solve")}
    rows_b = np.empty(n)
    rows_a = np.empty(n)
    brake_cpu = []
    brakes = retries = 0
    recorded = []
    statuses: dict[str, int] = {}
    for k in range(n):
        t = k * params.dt
        if clock.done:
            clock = ProgressClock(path)
        ref = clock.reference(params.dt, data.tcp_position)
        vols = field.volumes(t)
        if prepacked:
            vols = VolumeArrays.from_volumes(vols)  # what an array-producing occupancy stage hands over
        c0, w0 = time.thread_time(), time.perf_counter()
        res = ctrl.step(q, v, vols, ref)
        w1, c1 = time.perf_counter(), time.thread_time()
        cpu[k], wall[k] = (c1 - c0) * 1e3, (w1 - w0) * 1e3
        d = res.diagnostics
        for s in stages:
            stages[s][k] = d.stages_ms.get(s, np.nan)
        rows_b[k], rows_a[k] = d.rows_before, d.rows_after
        brakes += d.brake
        retries += d.retried
        statuses[d.status] = statuses.get(d.status, 0) + 1
        if d.brake:
            brake_cpu.append(cpu[k])
        if "verify_cpu" in d.stages_ms:
            verify_cpu.append(d.stages_ms["verify_cpu"])
        if reference is not None and not d.brake and k % args.record_every == 0 and reference.last_qp is not None:
            recorded.append(reference.last_qp)
        q, v = res.q_next, res.qdot_next
        model.forward(data, q, v)
    out = {
        "tick_cpu_ms": _stats(cpu),
        "tick_wall_ms": _stats(wall),
        "stages_wall_ms_median": {s: _stats(x)["median"] for s, x in stages.items()},
        "stages_wall_ms_p99": {s: _stats(x)["p99"] for s, x in stages.items()},
        "rows": {"before": float(np.mean(rows_b)), "after": float(np.mean(rows_a)), "after_max": int(rows_a.max())},
        "brake_ticks": int(brakes),
        "brake_tick_cpu_ms": _stats(np.array(brake_cpu)) if brake_cpu else None,
        "retries": int(retries),
        "statuses": statuses,
        "fallback_ticks": int(getattr(getattr(ctrl, "inner", ctrl), "fallback_ticks", 0)),
    }
    if verifier is not None:
        out["verifier"] = verifier
        out["verify_cpu_ms"] = _stats(np.array(verify_cpu))
        out["overrides"] = int(ctrl.overrides)
    if not brake_cpu:
        out["brake_tick_cpu_ms_reason"] = "no brake tick in this run"
    return out, recorded


def run(args: argparse.Namespace) -> int:
    from safe_traj.errors import ConfigurationError

    if args.ticks < 100:
        raise ConfigurationError(f"--ticks must be >= 100, got {args.ticks}")
    backends: dict[str, dict] = {}
    notes: dict[str, str] = {}
    from safe_traj.robot.controller.compiled import load_core

    try:
        load_core()
        have_core = True
    except ConfigurationError as exc:
        have_core = False
        notes["compiled"] = str(exc)
    if have_core:
        backends["compiled"], _ = _run_backend("compiled", args)
        backends["compiled_prepacked_volumes"], _ = _run_backend("compiled", args, prepacked=True)
        backends["compiled_daqp"], _ = _run_backend("compiled", args, solver="daqp")
        # the default controller: the compiled tick behind the verified stop, both stop verifiers
        backends["verified_compiled_verifier"], _ = _run_backend("compiled", args, verifier="compiled")
        backends["verified_reference_verifier"], _ = _run_backend("compiled", args, verifier="reference")
    else:
        backends["compiled"] = None
    backends["reference"], recorded = _run_backend("reference", args)
    solvers, missing = _compare_solvers(recorded)
    ratio = None
    if have_core:
        rc, cc = backends["reference"]["tick_cpu_ms"]["median"], backends["compiled"]["tick_cpu_ms"]["median"]
        ratio = rc / cc if rc and cc else None
    out = {
        "benchmark": "tick",
        "robot": "abb_irb140",
        "ticks": args.ticks,
        "obstacles": {"convex_volumes": 6, "vertices_each": 30, "capsules": 8, "moving": True},
        "timing": "tick_cpu_ms: time.thread_time around CompiledController.step (the thread's CPU); tick_wall_ms: "
                  "time.perf_counter; 'compiled' packs the SweptVolume list into arrays inside the timed call, "
                  "'compiled_prepacked_volumes' receives the arrays (packing outside the timer); 'compiled_daqp' "
                  "solves the same QP with DAQP instead of ProxQP; 'verified_*' run SafeTrajectoryController "
                  "(compiled tick + verified stop against the volumes as a static occupancy) with the compiled or the "
                  "Python stop verifier, verify_cpu_ms = the verification's thread CPU per tick",
        "backends": backends,
        "speedup_cpu_median_reference_over_compiled": ratio,
        "solvers_ms": solvers,
        "solvers_missing": missing,
        "solvers_note": "median one-shot solve of the same recorded QPs (reference backend) through qpsolvers; "
                        "null = solver not installed (pip install -e '.[bench]')",
        "notes": notes,
        "machine": {"python": platform.python_version(), "cpu_count": os.cpu_count(), "platform": platform.platform(),
                    "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None},
    }
    _print_table(out)
    if args.json:
        _write_json(args.json, out)
    return 0


def _compare_solvers(recorded: list) -> tuple[dict[str, float | None], dict[str, str]]:
    missing: dict[str, str] = {}
    try:
        import qpsolvers
    except ImportError:  # pragma: no cover
        return {}, {"qpsolvers": "not installed"}
    res: dict[str, float | None] = {}
    for name in ("proxqp", "daqp", "quadprog"):
        if name not in qpsolvers.available_solvers:
            res[name] = None
            missing[name] = "not installed (pip install -e '.[bench]')"
            continue
        times = []
        for H, g, C, lb, ub, lo, hi in recorded:
            fin = np.isfinite(lb) & (lb > -1e19)
            G = np.vstack([C, -C[fin]])
            h = np.concatenate([ub, -lb[fin]])
            t0 = time.perf_counter()
            qpsolvers.solve_qp(H, g, G, h, lb=lo, ub=hi, solver=name)
            times.append((time.perf_counter() - t0) * 1e3)
        res[name] = float(np.median(times)) if times else None
        if not times:
            missing[name] = "no recorded QP (every tick braked)"
    return res, missing


def _fmt(x) -> str:
    return "n/a" if x is None else f"{x:.3f}"


def _print_table(out: dict) -> None:
    print(f"safe-traj bench tick: {out['ticks']} ticks, IRB 140, 6 hulls x 30 vertices + 8 capsules (moving)")
    for name, b in out["backends"].items():
        if b is None:
            print(f"  {name:<27} not available: {out['notes'].get(name, '')}")
            continue
        c, w = b["tick_cpu_ms"], b["tick_wall_ms"]
        print(f"  {name:<27} cpu median {_fmt(c['median'])} ms  p90 {_fmt(c['p90'])}  p99 {_fmt(c['p99'])}  "
              f"max {_fmt(c['max'])}   wall median {_fmt(w['median'])}  p99 {_fmt(w['p99'])}")
        print("  " + " " * 27 + " stages (wall median) " +
              "  ".join(f"{k} {_fmt(v)}" for k, v in b["stages_wall_ms_median"].items()))
        r = b["rows"]
        print("  " + " " * 27 + f" rows {r['before']:.0f} before, {r['after']:.1f} after (max {r['after_max']});  "
              f"brake ticks {b['brake_ticks']}  retries {b['retries']}")
        if "verify_cpu_ms" in b:
            vc = b["verify_cpu_ms"]
            print("  " + " " * 27 + f" stop verification cpu ({b['verifier']}) median {_fmt(vc['median'])} ms  "
                  f"p99 {_fmt(vc['p99'])}  max {_fmt(vc['max'])};  overrides {b['overrides']}")
    if out["speedup_cpu_median_reference_over_compiled"]:
        print(f"  reference / compiled (CPU median): {out['speedup_cpu_median_reference_over_compiled']:.1f}x")
    print("  solvers (ms)    " + "   ".join(f"{k} {_fmt(v)}" for k, v in out["solvers_ms"].items()))


def _json_safe(obj):
    """NaN/inf -> null (strict JSON); every place a figure can be missing carries a reason."""
    if isinstance(obj, float):
        return obj if np.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def _write_json(path: str, obj: dict) -> None:
    from safe_traj.atomic_file import write_json_file_atomic

    write_json_file_atomic(path, _json_safe(obj))
