"""Kalman fusion update time per tick: one human, two unsynchronised 30 Hz depth sensors.

Scene: a scripted motion (``--motion``, default ``reach_and_turn``) seen by the default two-sensor rig (2 cm noise, phases 0 and
17 ms) with 5 % dropouts and 2 % single-frame outliers; the filter runs at 250 Hz. The sensor
simulation runs before the timed loop (frames are pre-generated), so only estimator work is timed:

- ``update_us``: the filter update of one tick (Ragaglia et al. Algorithm 3 lines 6-10): a-priori
  step, update with both held frames, saturation fed back;
- ``ingest_us``: per received frame (~60 per second, i.e. one every ~4 ticks): timestamp check,
  frozen check, validity, chi-square gate (FK + Jacobian of the prediction), closed-form IK;
- ``estimate_us``: per tick, the output HumanEstimate (forward kinematics of points, velocities,
  accelerations, error bounds);
- ``tick_us``: everything the tracker does in one tick (frames received in that tick + step).
"""

from __future__ import annotations

import argparse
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


def run(args: argparse.Namespace) -> int:
    import dataclasses

    from safe_traj.errors import ConfigurationError
    from safe_traj.sim import motion as motions
    from safe_traj.sim.sensors import SensorRig, default_two_sensor_rig
    from safe_traj.human.fusion.bounds import make_estimate
    from safe_traj.human.fusion.kalman import FusionModel, FusionParams, predict, update
    from safe_traj.human.fusion.saturation import saturate
    from safe_traj.human.fusion.tracker import HumanTracker
    from safe_traj.human.limits import HumanLimits
    from safe_traj.human.model import HumanModel

    if args.ticks < 1000:
        raise ConfigurationError(f"--ticks must be >= 1000, got {args.ticks}")
    dt = 0.004
    hm = HumanModel()
    params = FusionParams(dt=dt)
    fm = FusionModel(hm, HumanLimits.ragaglia2018(), params, n_sensors=2)
    tracker = HumanTracker(fm)
    base = default_two_sensor_rig(args.seed)
    rig = SensorRig([dataclasses.replace(s, dropout_prob=0.05, outlier_prob=0.02) for s in base.specs], seed=args.seed)
    motion = getattr(motions, args.motion)(hm)
    warm = 250  # 1 s to initialise and converge, not timed
    n = args.ticks + warm
    frames_per_tick = [rig.poll(k * dt, motion) for k in range(n)]

    upd, ing, est_t, tick = [], [], [], []
    pc = time.perf_counter_ns
    for k in range(n):
        t = k * dt
        t0 = pc()
        ing_k = []
        for fr in frames_per_tick[k]:
            a = pc()
            tracker.push(fr)
            ing_k.append(pc() - a)
        if not tracker.tracks or not tracker.tracks[0].data.initialised:
            tracker.step(t)
            continue
        # the body of HumanTracker.step for the single track, timed in two parts
        tr = tracker.tracks[0]
        data = tr.data
        a = pc()
        if t > data.t:
            predict(fm, data, t)
        update(fm, data, t)
        dg_sat = saturate(tracker.bounds, data.S, dt)
        tracker.diagnostics.saturated_values += dg_sat
        b = pc()
        e = make_estimate(fm, data, tr.models.get(data.S[12:, 0]), t, tr.human_id, tr.J2)
        c = pc()
        tr.estimate = e
        tr.points_ref = e.points
        tracker._t = t
        if k >= warm:
            upd.append((b - a) / 1e3)
            est_t.append((c - b) / 1e3)
            ing.extend(x / 1e3 for x in ing_k)
            tick.append((c - t0) / 1e3)

    dg = tracker.diagnostics
    result = {
        "benchmark": "fusion",
        "scene": f"1 human ({args.motion}), 2 sensors at 30 Hz (phases 0 / 17 ms), 2 cm noise, 5 % dropouts, 2 % outliers",
        "ticks": len(upd),
        "dt_s": dt,
        "update_us": _stats(upd),
        "ingest_us_per_frame": _stats(ing),
        "estimate_us": _stats(est_t),
        "tick_us": _stats(tick),
        "frames": int(sum(len(f) for f in frames_per_tick)),
        "gated_points": dg.gated_points,
        "glitch_frames": dg.glitch_frames,
        "saturated_values": dg.saturated_values,
        "injected_outliers": int(sum(s.n_outliers for s in rig.sensors)),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "machine": platform.machine(),
        "loadavg_1min": os.getloadavg()[0],  # the machine is shared: timings scale with the load
    }
    print(f"safe-traj bench fusion: {len(upd)} ticks, {result['frames']} frames")
    print(f"{'part':<22}{'median us':>12}{'p99 us':>12}{'min us':>12}")
    for key in ("update_us", "ingest_us_per_frame", "estimate_us", "tick_us"):
        r = result[key]
        print(f"{key:<22}{r['median']:>12.1f}{r['p99']:>12.1f}{r['min']:>12.1f}")
    print(f"outliers injected {result['injected_outliers']}, glitch frames gated {dg.glitch_frames}")
    print(f"1-min load average {result['loadavg_1min']:.2f} (on a shared machine timings scale with it)")
    if args.json:
        from safe_traj.atomic_file import write_json_file_atomic

        write_json_file_atomic(args.json, result)
    return 0
