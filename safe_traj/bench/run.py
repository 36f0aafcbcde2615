"""Simulator speed: ``safe-traj run``'s loop and where each tick's time goes (``safe-traj bench run``).

Runs the real loop (:class:`safe_traj.sim.loop.ClosedLoop`, the embedded default scenario or
``--config``, truth sensing unless the scenario says otherwise) for ``--duration`` simulated
seconds (default: the scenario's, i.e. until the task is done) without writing a run folder, and
reports per tick, in wall time (``time.perf_counter``) and thread CPU time (``time.thread_time``):

- ``truth``: the simulator's independent checks (ground-truth separation of the link capsules
  and the true body, the re-check of the executed command's rows; :mod:`safe_traj.sim.truth`);
- ``sensing`` (estimate), ``occupancy`` (prediction at its rate, aged in between), ``controller``;
- ``bookkeeping``: the rest of the tick (records, snapshots, task progress, the robot's forward
  kinematics, the adversary's reaction, the out-of-bounds log).

``simulated_over_wall`` is simulated time / loop wall time (the real-time factor; construction
and the sensors' warm-up are reported separately). ``--checks compiled,reference`` also times the
loop with the numpy/coal reference checks (the key metrics of both runs are reported: they agree).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import time
from pathlib import Path
from typing import Any

import numpy as np

from safe_traj.bench.cycle import _stats

STAGES = ("truth", "sensing", "occupancy", "controller", "bookkeeping")
KEY_METRICS = ("pieces_placed", "completed", "cycle_time_s", "ticks", "min_true_distance_m", "min_volume_distance_m",
               "contacts", "contacts_robot_moving", "contacts_robot_at_rest", "violations", "brake_ticks",
               "stopped_fraction")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="FILE", help="scenario TOML (default: the embedded scenario)")
    parser.add_argument("--duration", type=float, default=None, metavar="S",
                        help="cap the simulated seconds (default: the scenario's max_duration_s, ends when the task is done)")
    parser.add_argument("--behaviour", metavar="NAME", help="override every worker's behaviour (as `safe-traj run --behaviour`)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--checks", default="compiled", metavar="B[,B]",
                        help="backends of the simulator's checks to time: compiled, reference (default compiled)")
    parser.add_argument("--json", metavar="FILE", default=None, help="write results as JSON")


def _stage_report(wall: np.ndarray, cpu: np.ndarray, loop_wall_s: float) -> dict[str, Any]:
    return {"wall_ms": _stats(wall), "cpu_ms": _stats(cpu), "total_wall_s": float(np.sum(wall)) / 1e3,
            "total_cpu_s": float(np.sum(cpu)) / 1e3,
            "share_of_loop_wall": float(np.sum(wall)) / 1e3 / loop_wall_s if loop_wall_s > 0 else None}


def bench_loop(scenario: Any, seed: int, duration: float | None, checks: str) -> dict[str, Any]:
    """One timed run of the loop (module docstring)."""
    from safe_traj.sim.loop import ClosedLoop
    from safe_traj.sim.output import tick_columns

    w0, c0 = time.perf_counter(), time.thread_time()
    loop = ClosedLoop(scenario, seed, check_backend=checks)
    build_wall, build_cpu = time.perf_counter() - w0, time.thread_time() - c0
    t_end = scenario.run.max_duration_s if duration is None else float(duration)
    dt = loop.dt
    w0, c0 = time.perf_counter(), time.thread_time()
    k, finished = 0, True
    while k * dt < t_end - 1e-12:
        stop = loop.tick(k)
        k += 1
        if stop:
            break
    loop_wall, loop_cpu = time.perf_counter() - w0, time.thread_time() - c0
    metrics = loop.metrics(finished, tick_columns(loop.header, loop.rows))
    a = {name: np.asarray(x, dtype=float) for name, x in (
        ("truth", loop.truth_ms), ("truth_cpu", loop.truth_cpu_ms), ("sensing", loop.fus_ms),
        ("sensing_cpu", loop.fus_cpu_ms), ("occupancy", loop.occ_ms), ("occupancy_cpu", loop.occ_cpu_ms),
        ("controller", loop.tick_ms), ("controller_cpu", loop.tick_cpu_ms), ("total", loop.total_ms),
        ("total_cpu", loop.total_cpu_ms))}
    a["bookkeeping"] = a["total"] - a["truth"] - a["sensing"] - a["occupancy"] - a["controller"]
    a["bookkeeping_cpu"] = a["total_cpu"] - a["truth_cpu"] - a["sensing_cpu"] - a["occupancy_cpu"] - a["controller_cpu"]
    simulated = k * dt
    return {
        "checks_backend": loop.checker.backend,
        "ticks": k, "simulated_s": simulated,
        "construction_wall_s": build_wall, "construction_cpu_s": build_cpu,
        "loop_wall_s": loop_wall, "loop_cpu_s": loop_cpu,
        "simulated_over_wall": simulated / loop_wall if loop_wall > 0 else None,
        "simulated_over_cpu": simulated / loop_cpu if loop_cpu > 0 else None,
        "tick_wall_ms": _stats(a["total"]), "tick_cpu_ms": _stats(a["total_cpu"]),
        "stages": {s: _stage_report(a[s], a[s + "_cpu"], loop_wall) for s in STAGES},
        "metrics": {key: metrics.get(key) for key in KEY_METRICS},
    }


def run(args: argparse.Namespace) -> int:
    from safe_traj.errors import ConfigurationError
    from safe_traj.sim.scenario import load_scenario
    from safe_traj.sim.truth import BACKENDS

    checks = [b.strip() for b in str(args.checks).split(",") if b.strip()]
    for b in checks:
        if b not in BACKENDS:
            raise ConfigurationError(f"--checks: unknown backend {b!r} (compiled, reference)")
    sc = load_scenario(args.config)
    if args.behaviour:
        sc = sc.with_overrides(behaviour=args.behaviour)
    out: dict[str, Any] = {"benchmark": "run", "scenario": args.config or "embedded default", "seed": args.seed, "behaviour": sc.behaviour_label(),
                           "sensing": sc.sensing.mode, "controller": sc.controller.name, "predictor": sc.predictor.name,
                           "python": platform.python_version(), "cpus": os.cpu_count(),
                           "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None, "runs": {}}
    for b in checks:
        r = bench_loop(sc, args.seed, args.duration, b)
        out["runs"][b] = r
        print(f"checks {b}: {r['simulated_s']:.2f} s simulated in {r['loop_wall_s']:.2f} s wall "
              f"({r['loop_cpu_s']:.2f} s thread CPU): {r['simulated_over_wall']:.2f}x real time; "
              f"tick median {r['tick_wall_ms']['median']:.3f} ms wall / {r['tick_cpu_ms']['median']:.3f} ms CPU")
        for s in STAGES:
            st = r["stages"][s]
            print(f"  {s:<12} {st['total_wall_s']:7.3f} s wall {st['total_cpu_s']:7.3f} s CPU "
                  f"({100 * (st['share_of_loop_wall'] or 0):5.1f} %)  median {st['wall_ms']['median']:.3f} ms")
    first = out["runs"][checks[0]]
    out.update({k: first[k] for k in ("simulated_s", "loop_wall_s", "loop_cpu_s", "simulated_over_wall", "stages")})
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")
    return 0
