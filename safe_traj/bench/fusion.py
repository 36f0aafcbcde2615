"""Kalman fusion update time per tick: one human, two unsynchronised 30 Hz depth sensors.

Scene: a scripted motion (``--motion``, default ``reach_and_turn``) seen by the default two-sensor rig (2 cm noise, phases 0 and
17 ms) with 5 % dropouts and 2 % single-frame outliers; the filter runs at 250 Hz. The sensor
simulation runs before the timed loop (frames are pre-generated), so only estimator work is timed:

- ``update_us``: the filter update of one tick (Ragaglia et al. Algorithm 3 lines 6-10): a-priori
  step, update with both held frames, saturation fed back; ``kalman_us`` the a-priori step and
  the update alone (without the saturation);
- ``ingest_us``: per received frame (~60 per second, i.e. one every ~4 ticks): timestamp check,
  frozen check, validity, chi-square gate (FK + Jacobian of the prediction), closed-form IK;
- ``estimate_us``: per tick, the output HumanEstimate (forward kinematics of points, velocities,
  accelerations, error bounds);
- ``tick_us``: everything the tracker does in one tick (frames received in that tick + step);
  ``fusion_tick_us`` the same numbers under the name of issue 11.

Backends, timed in the same run on the same pre-generated frames: the top-level keys report the
default (``"compiled"`` when ``safe_traj._core`` is built: the whole filter tick of
:mod:`safe_traj.human.fusion.fusion_compiled` -- predict, update with the error bound, saturation,
output with its bounds -- and the compiled human kinematics everywhere the tracker builds a
``HumanModel``), the numpy reference under ``reference`` (same keys). Each backend runs twice over
the frames: once through the parts (``update_us``, ``kalman_us``, ``estimate_us``: the a-priori
step + update, + saturation, the output estimate, each timed alone) and once through the product
path, ``HumanTracker.push`` + ``HumanTracker.step`` (``ingest_us_per_frame``, ``tick_us`` =
``fusion_tick_us``). Every ``X_us`` is wall time (``perf_counter_ns``) with a twin ``X_cpu_us`` in
thread CPU time (``CLOCK_THREAD_CPUTIME_ID``), both per sample (timer cost included,
``timer_overhead_us``). The ingest (gates, IK) is numpy + compiled kinematics on both backends.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time

import numpy as np


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--ticks", type=int, default=10_000, help="number of 4 ms filter ticks (default 10000)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--motion", choices=("reach_and_turn", "walk_past", "arm_waving"), default="reach_and_turn",
                        help="ground-truth motion (arm_waving runs at the Table 1 acceleration limits, "
                             "so the saturation binds often)")
    parser.add_argument("--backends", default="compiled,reference",
                        help="backends to time, comma separated (default compiled,reference)")
    parser.add_argument("--json", metavar="FILE", default=None, help="write results as JSON")


def _stats(x: list[float] | np.ndarray) -> dict[str, float]:
    a = np.asarray(x, dtype=float)
    return {
        "min": float(np.min(a)),  # ~ the uncontended cost on a shared machine
        "median": float(np.median(a)),
        "p90": float(np.percentile(a, 90)),
        "p99": float(np.percentile(a, 99)),
        "max": float(np.max(a)),
        "mean": float(np.mean(a)),
        "n": int(a.size),
    }


def _strict(obj):
    """JSON-safe copy: NaN / inf become None (strict JSON has no NaN)."""
    if isinstance(obj, dict):
        return {k: _strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_strict(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _run_backend(args: argparse.Namespace, backend: str, frames_per_tick: list, warm: int) -> dict:
    """Time the filter on one backend over the pre-generated frames (wall and thread CPU): the
    parts pass, then the product-path pass (module docstring)."""
    from safe_traj.human.fusion import fusion_compiled, kalman
    from safe_traj.human.fusion.bounds import make_estimate
    from safe_traj.human.fusion.kalman import FusionModel, FusionParams
    from safe_traj.human.fusion.tracker import HumanTracker
    from safe_traj.human.kinematics_compiled import using_backend
    from safe_traj.human.limits import HumanLimits
    from safe_traj.human.model import HumanModel

    dt = 0.004
    pc, tt = time.perf_counter_ns, time.thread_time_ns
    T: dict[str, list[float]] = {k: [] for k in ("upd", "ing", "est", "tick", "kal", "upd_c", "ing_c", "est_c", "tick_c", "kal_c")}
    n = len(frames_per_tick)
    with using_backend(backend):
        hm = HumanModel()
        fm = FusionModel(hm, HumanLimits.ragaglia2018(), FusionParams(dt=dt), n_sensors=2)
        # pass 1: the parts of the tick, each timed alone
        tracker = HumanTracker(fm, backend=backend)
        for k in range(n):
            t = k * dt
            for fr in frames_per_tick[k]:
                tracker.push(fr)
            if not tracker.tracks or not tracker.tracks[0].data.initialised:
                tracker.step(t)
                continue
            tr = tracker.tracks[0]
            data = tr.data
            tracker._t = t
            if backend == "compiled":
                a, ac = pc(), tt()
                if t > data.t:
                    tr.core.predict(t)
                used = tr.core.update(t)
                kc, kw = tt(), pc()
                fusion_compiled.tick_counters(data, used, t)
                tracker.diagnostics.saturated_values += tr.core.saturate()
                bc, b = tt(), pc()
                e = tracker._output_compiled(tr, t)
                cc, c = tt(), pc()
            else:
                a, ac = pc(), tt()
                if t > data.t:
                    kalman.predict(fm, data, t)
                kalman.update(fm, data, t)
                kc, kw = tt(), pc()
                tracker.diagnostics.saturated_values += tracker._saturate(data)
                bc, b = tt(), pc()
                e = make_estimate(fm, data, tr.models.get(data.S[12:, 0]), t, tr.human_id, tr.J2, tr.mismatch())
                cc, c = tt(), pc()
            tr.estimate = e
            tr.points_ref = e.points
            if k >= warm:
                T["kal"].append((kw - a) / 1e3)
                T["kal_c"].append((kc - ac) / 1e3)
                T["upd"].append((b - a) / 1e3)
                T["upd_c"].append((bc - ac) / 1e3)
                T["est"].append((c - b) / 1e3)
                T["est_c"].append((cc - bc) / 1e3)
        # pass 2: the product path, push + step
        tracker = HumanTracker(fm, backend=backend)
        for k in range(n):
            t = k * dt
            t0, c0 = pc(), tt()
            ing_k = []
            for fr in frames_per_tick[k]:
                a, ac = pc(), tt()
                tracker.push(fr)
                bc, b = tt(), pc()
                ing_k.append((b - a, bc - ac))
            tracker.step(t)
            cc, c = tt(), pc()
            if k >= warm:
                T["ing"].extend(x[0] / 1e3 for x in ing_k)
                T["ing_c"].extend(x[1] / 1e3 for x in ing_k)
                T["tick"].append((c - t0) / 1e3)
                T["tick_c"].append((cc - c0) / 1e3)
    dg = tracker.diagnostics
    res: dict = {"backend": backend, "ticks": len(T["tick"])}
    for key, name in (("upd", "update_us"), ("kal", "kalman_us"), ("ing", "ingest_us_per_frame"),
                      ("est", "estimate_us"), ("tick", "tick_us")):
        res[name] = _stats(T[key])
        stem = name.replace("_us", "_cpu_us", 1)
        res[stem] = _stats(T[key + "_c"])
    res["fusion_tick_us"] = res["tick_us"]
    res["fusion_tick_cpu_us"] = res["tick_cpu_us"]
    res["gated_points"] = dg.gated_points
    res["glitch_frames"] = dg.glitch_frames
    res["saturated_values"] = dg.saturated_values
    res["final_state"] = tracker.tracks[0].data.S[:12, 0].tolist() if tracker.tracks else None
    res["final_position_error_bound"] = (tracker.tracks[0].estimate.position_error().tolist()
                                         if tracker.tracks and tracker.tracks[0].estimate is not None else None)
    return res


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from safe_traj.errors import ConfigurationError
    from safe_traj.sim import motion as motions
    from safe_traj.sim.sensors import SensorRig, default_two_sensor_rig
    from safe_traj.human.model import HumanModel

    if args.ticks < 1000:
        raise ConfigurationError(f"--ticks must be >= 1000, got {args.ticks}")
    dt = 0.004
    hm = HumanModel()
    base = default_two_sensor_rig(args.seed)
    rig = SensorRig([dataclasses.replace(s, dropout_prob=0.05, outlier_prob=0.02) for s in base.specs], seed=args.seed)
    motion = getattr(motions, args.motion)(hm)
    warm = 250  # 1 s to initialise and converge, not timed
    n = args.ticks + warm
    frames_per_tick = [rig.poll(k * dt, motion) for k in range(n)]

    from safe_traj.bench import select_backends

    backends, missing, default = select_backends(args.backends)
    per = {b: _run_backend(args, b, frames_per_tick, warm) for b in backends}
    pcn, ttn = time.perf_counter_ns, time.thread_time_ns
    ow = [(lambda a, b, c, d: (d - a))(pcn(), ttn(), ttn(), pcn()) for _ in range(2000)]
    result = {
        "benchmark": "fusion",
        "scene": f"1 human ({args.motion}), 2 sensors at 30 Hz (phases 0 / 17 ms), 2 cm noise, 5 % dropouts, 2 % outliers",
        "dt_s": dt,
        **per[default],
        "frames": int(sum(len(f) for f in frames_per_tick)),
        "injected_outliers": int(sum(s.n_outliers for s in rig.sensors)),
        "timer_overhead_us": float(np.median(ow)) / 1e3,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "loadavg_1min": os.getloadavg()[0],  # the machine is shared: timings scale with the load
    }
    for b in backends:
        if b != default:
            result[b] = per[b]
    if missing:
        result["unavailable_backends"] = missing
    if len(per) > 1:
        fs = [np.asarray(r["final_state"]) for r in per.values() if r["final_state"] is not None]
        result["backends_final_state_max_diff"] = float(max(np.abs(f - fs[0]).max() for f in fs)) if fs else None
        fb = [np.asarray(r["final_position_error_bound"]) for r in per.values() if r["final_position_error_bound"] is not None]
        result["backends_final_bound_max_diff"] = float(max(np.abs(f - fb[0]).max() for f in fb)) if fb else None
    print(f"safe-traj bench fusion: {result['ticks']} ticks, {result['frames']} frames")
    print(f"{'backend':<10}{'part':<22}{'wall med us':>12}{'wall p99':>10}{'CPU med us':>12}{'CPU p99':>10}")
    for b in backends:
        r = per[b]
        for key in ("update_us", "kalman_us", "ingest_us_per_frame", "estimate_us", "tick_us"):
            w, c = r[key], r[key.replace("_us", "_cpu_us", 1)]
            print(f"{b:<10}{key:<22}{w['median']:>12.1f}{w['p99']:>10.1f}{c['median']:>12.1f}{c['p99']:>10.1f}")
    print(f"outliers injected {result['injected_outliers']}, glitch frames gated {result['glitch_frames']}")
    print(f"1-min load average {result['loadavg_1min']:.2f} (on a shared machine timings scale with it)")
    if args.json:
        from safe_traj.atomic_file import write_json_file_atomic

        write_json_file_atomic(args.json, _strict(result))
    return 0
