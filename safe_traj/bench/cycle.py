"""Closed-loop cycle time: estimate + occupancy + controller per 4 ms tick of the default scenario.

The real loop (:class:`safe_traj.sim.loop.ClosedLoop`, the embedded default scenario, its default
controller and predictor) runs ``--duration`` simulated seconds twice: with ``truth`` sensing (the
ground truth delayed by the latency, bounded noise) and with ``fusion`` sensing (simulated depth
sensors + the Kalman fusion). Per tick the loop times its three stages -- ``sensing`` (estimate),
``occupancy`` (prediction at its rate, aged in between) and ``controller`` (the command) -- in thread
CPU time (``time.thread_time``) and wall time (``time.perf_counter``); the cycle is their sum, the
work that must fit in the tick's period (4 ms). ``tick_total_cpu_ms`` adds the simulation's own
bookkeeping (ground truth, metrics, records), which a real cell does not run.
Construction and the sensors' warm-up happen before the first timed tick.

Both modes run twice: with the compiled stop verifier (the default, under ``truth``/``fusion``)
and with the Python one (``reference_verifier``); ``verify_cpu_ms`` is the verification's share
of the controller stage (``stages_ms["verify_cpu"]`` of the verified stop, per tick).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from dataclasses import replace
from typing import Any

import numpy as np

#: the period the cycle must fit in (s): the tick of the papers' cell
PERIOD_MS = 4.0
STAGES = ("sensing", "occupancy", "controller")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=5.0, metavar="S",
                        help="simulated seconds per sensing mode (default 5)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", metavar="FILE", default=None, help="write results as JSON")


def _stats(x: Any) -> dict[str, float | None]:
    """median/p90/p99/max/mean of the finite values (None for every figure when there are none)."""
    a = np.asarray(x, dtype=float)
    a = a[np.isfinite(a)]
    if a.size == 0:
        return {"median": None, "p90": None, "p99": None, "max": None, "mean": None}
    return {"median": float(np.median(a)), "p90": float(np.percentile(a, 90)), "p99": float(np.percentile(a, 99)),
            "max": float(np.max(a)), "mean": float(np.mean(a))}


class _VerifierProbe:
    """Selects the stop verifier of every VerifiedStop built while active and records, per
    verified tick, the verification's thread CPU and wall time (``stages_ms["verify_cpu"/"verify"]``)."""

    def __init__(self, backend: str) -> None:
        self.backend = backend
        self.cpu: list[float] = []
        self.wall: list[float] = []

    def __enter__(self) -> "_VerifierProbe":
        from safe_traj.robot.controller import verified

        self._cls = cls = verified.VerifiedStop
        self._init, self._step = cls.__init__, cls.step
        probe, init, step = self, cls.__init__, cls.step

        def __init__(self, inner, stop_params=None, verifier_backend="compiled"):
            init(self, inner, stop_params, probe.backend)

        def stepper(self, *a, **k):
            res = step(self, *a, **k)
            st = res.diagnostics.stages_ms
            probe.cpu.append(st.get("verify_cpu", float("nan")))
            probe.wall.append(st.get("verify", float("nan")))
            return res

        cls.__init__, cls.step = __init__, stepper
        return self

    def __exit__(self, *exc) -> None:
        self._cls.__init__, self._cls.step = self._init, self._step


def run_mode(mode: str, duration_s: float, seed: int = 0, verifier: str = "compiled") -> dict[str, Any]:
    """One closed-loop run of the default scenario with ``[sensing].mode = mode``, timed per tick;
    ``verifier`` selects the stop verifier (compiled core or the Python reference)."""
    with _VerifierProbe(verifier) as probe:
        out = _run_mode(mode, duration_s, seed)
    out["verifier"] = verifier
    out["verify_cpu_ms"] = _stats(probe.cpu)
    out["verify_wall_ms"] = _stats(probe.wall)
    return out


def _run_mode(mode: str, duration_s: float, seed: int = 0) -> dict[str, Any]:
    from safe_traj.sim.loop import ClosedLoop
    from safe_traj.sim.scenario import default_scenario

    sc = default_scenario()
    sc = replace(sc, sensing=replace(sc.sensing, mode=mode))
    loop = ClosedLoop(sc, seed)
    dt = loop.dt
    total_cpu: list[float] = []
    prediction_tick: list[bool] = []
    braking: list[bool] = []
    k = 0
    stopped_early = False
    while k * dt < duration_s - 1e-12:
        brakes = loop.counters.brake_ticks
        c0 = time.thread_time()
        stop = loop.tick(k)
        total_cpu.append((time.thread_time() - c0) * 1e3)
        prediction_tick.append(abs(loop.occupancy.t_pred - k * dt) < 1e-9)
        braking.append(loop.counters.brake_ticks > brakes)
        k += 1
        if stop:
            stopped_early = True
            break
    cpu = {"sensing": np.array(loop.fus_cpu_ms), "occupancy": np.array(loop.occ_cpu_ms),
           "controller": np.array(loop.tick_cpu_ms)}
    wall = {"sensing": np.array(loop.fus_ms), "occupancy": np.array(loop.occ_ms), "controller": np.array(loop.tick_ms)}
    cycle_cpu = cpu["sensing"] + cpu["occupancy"] + cpu["controller"]
    cycle_wall = wall["sensing"] + wall["occupancy"] + wall["controller"]
    over = cycle_cpu > PERIOD_MS
    pred = np.array(prediction_tick, dtype=bool)
    brk = np.array(braking, dtype=bool)
    worst = int(np.argmax(cycle_cpu)) if cycle_cpu.size else None
    return {
        "sensing_mode": mode,
        "ticks": int(k),
        "simulated_s": k * dt,
        "stopped_early_task_done": stopped_early,
        "warmup_s": loop.warmup_s,
        "cycle_cpu_ms": _stats(cycle_cpu),
        "cycle_wall_ms": _stats(cycle_wall),
        "ticks_over_4ms_cpu": int(np.sum(over)),
        "ticks_over_4ms_wall": int(np.sum(cycle_wall > PERIOD_MS)),
        "fraction_over_4ms_cpu": float(np.mean(over)) if over.size else None,
        "ticks_over_4ms_cpu_on_prediction_ticks": int(np.sum(over & pred)),
        "ticks_over_4ms_cpu_braking": int(np.sum(over & brk)),
        "prediction_ticks": int(np.sum(pred)),
        "brake_ticks": int(np.sum(brk)),
        "stages_cpu_ms": {s: _stats(cpu[s]) for s in STAGES},
        "stages_wall_ms": {s: _stats(wall[s]) for s in STAGES},
        "occupancy_cpu_ms_prediction_ticks": _stats(cpu["occupancy"][pred]),
        "occupancy_cpu_ms_aged_ticks": _stats(cpu["occupancy"][~pred]),
        "worst_tick": None if worst is None else {
            "k": worst, "t": worst * dt, "cycle_cpu_ms": float(cycle_cpu[worst]), "prediction_tick": bool(pred[worst]),
            "braking": bool(brk[worst]), **{f"{s}_cpu_ms": float(cpu[s][worst]) for s in STAGES}},
        "tick_total_cpu_ms": _stats(total_cpu),
        "pieces_placed": loop.task.pieces_placed,
        "pieces_total": loop.task.pieces_total,
        "controller": sc.controller.name,
        "predictor": sc.predictor.name,
    }


def run(args: argparse.Namespace) -> int:
    from safe_traj.validation import check_integer, check_positive

    check_positive("bench cycle", "--duration", args.duration, unit="s")
    check_integer("bench cycle", "--seed", args.seed, minimum=0)
    wall0 = time.perf_counter()
    out: dict[str, Any] = {
        "benchmark": "cycle",
        "scenario": "<default scenario>",
        "duration_s": float(args.duration),
        "seed": int(args.seed),
        "period_ms": PERIOD_MS,
        "timing": "per tick of safe_traj.sim.loop.ClosedLoop: cycle = sensing (estimate) + occupancy + controller, "
                  "each timed by the loop with time.thread_time (cycle_cpu_ms, the thread's CPU) and time.perf_counter "
                  "(cycle_wall_ms); tick_total_cpu_ms = the whole loop.tick call including the simulation's ground "
                  "truth, metrics and records; construction and sensor warm-up are not timed",
    }
    for mode in ("truth", "fusion"):
        out[mode] = run_mode(mode, args.duration, args.seed)
    # the same runs with the Python stop verifier (the oracle), for the verifier's cost
    keep = ("cycle_cpu_ms", "cycle_wall_ms", "ticks_over_4ms_cpu", "stages_cpu_ms", "verify_cpu_ms", "verify_wall_ms",
            "pieces_placed", "brake_ticks")
    out["reference_verifier"] = {}
    for mode in ("truth", "fusion"):
        r = run_mode(mode, args.duration, args.seed, verifier="reference")
        out["reference_verifier"][mode] = {k: r[k] for k in keep}
    out["bench_wall_s"] = time.perf_counter() - wall0
    out["machine"] = {"python": platform.python_version(), "cpu_count": os.cpu_count(), "platform": platform.platform(),
                      "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None}
    _print_table(out)
    if args.json:
        from safe_traj.atomic_file import write_json_file_atomic

        write_json_file_atomic(args.json, _json_safe(out))
    return 0


def _json_safe(obj: Any) -> Any:
    """NaN/inf -> null (strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    return obj


def _fmt(x: float | None) -> str:
    return "n/a" if x is None else f"{x:.3f}"


def _print_table(out: dict[str, Any]) -> None:
    print(f"safe-traj bench cycle: default scenario, {out['duration_s']:g} s simulated per sensing mode, "
          f"period {out['period_ms']:g} ms")
    for mode in ("truth", "fusion"):
        r = out[mode]
        c, w = r["cycle_cpu_ms"], r["cycle_wall_ms"]
        print(f"  {mode:<7} {r['ticks']} ticks  cycle cpu median {_fmt(c['median'])} ms  p99 {_fmt(c['p99'])}  "
              f"max {_fmt(c['max'])}   wall median {_fmt(w['median'])}  p99 {_fmt(w['p99'])}  max {_fmt(w['max'])}")
        print(f"  {'':<7} over 4 ms cpu: {r['ticks_over_4ms_cpu']} ticks ({r['ticks_over_4ms_cpu_on_prediction_ticks']} "
              f"on prediction ticks, {r['ticks_over_4ms_cpu_braking']} braking)   stages cpu median/p99: " +
              "  ".join(f"{s} {_fmt(r['stages_cpu_ms'][s]['median'])}/{_fmt(r['stages_cpu_ms'][s]['p99'])}"
                        for s in STAGES))
        ref = out.get("reference_verifier", {}).get(mode)
        vc = r["verify_cpu_ms"]
        line = f"  {'':<7} stop verification cpu ({r['verifier']}) median {_fmt(vc['median'])} ms  p99 {_fmt(vc['p99'])}"
        if ref:
            rv, rc = ref["verify_cpu_ms"], ref["cycle_cpu_ms"]
            line += (f"   | reference verifier: median {_fmt(rv['median'])}  p99 {_fmt(rv['p99'])}; cycle cpu median "
                     f"{_fmt(rc['median'])}  p99 {_fmt(rc['p99'])}  max {_fmt(rc['max'])}, over 4 ms {ref['ticks_over_4ms_cpu']}")
        print(line)
