"""Per-frame time of each occupancy predictor for one human, single frame and batched.

Estimates come from a recording (``--recording``; default: the first Vicon file under
``../shared/data/hrc-mocap`` if present, else synthetic waving motion) filtered with the causal
per-point Kalman filter, so the predictors see realistic states.

The Cartesian models are timed for both backends of
:class:`~safe_traj.human.occupancy.cartesian.CartesianPredictor` in the same run: the top-level
keys report the default backend (``"compiled"`` when ``safe_traj._core`` is built; ``backend``
says which), the numpy reference oracle's are under ``reference`` (same keys). Every timed key
``X_us`` / ``X_ms`` holds wall time (``perf_counter``) and has a twin ``X_cpu_us`` / ``X_cpu_ms``
with the thread CPU time (``CLOCK_THREAD_CPUTIME_ID``) of the same calls; the clocks' own cost
(median of empty intervals, ``timer_overhead_us``) is subtracted from every per-call sample.

- ``cartesian_single_us``: Γ_ACC + Γ_VEL + Γ_POS for both arms plus head/thorax in one
  ``CartesianPredictor.predict`` call returning ``SweptVolume`` objects (median, p99 over frames);
- ``cartesian_single_arrays_us``: the same computation without building objects (compiled:
  ``predict_packed``, the flat-array hand-off to the controller; reference: the numpy kernel);
- ``cartesian_batched_frames_per_s``: ``predict_arrays`` over every usable frame of the
  recording (median of ``--batch-repeats`` runs; ``..._cpu_frames_per_s`` in thread CPU time);
- ``acc/vel/pos/iso_single_us``, ``ragaglia_single_ms``, ``js_single_ms`` (these two with the
  predictors' default parameters and default backend -- ``ragaglia_backend`` / ``js_backend`` say
  which; when that is ``"compiled"`` the numpy reference of the same predictor is timed on the
  same frames under ``reference`` with the same keys, and ``ragaglia_speedup_cpu`` is the ratio
  of the thread-CPU medians);
- mean vertex / volume counts per predictor, the 1-minute load average.

The JSON is strict: non-finite numbers are written as ``null``.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import time
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "hrc-mocap"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--recording", type=Path, default=None, help="a .csv/.bvh recording (default: see module doc)")
    parser.add_argument("--frames", type=int, default=2000, help="frames timed single-frame for Cartesian models")
    parser.add_argument("--expensive-frames", type=int, default=100, help="frames timed for ragaglia / js")
    parser.add_argument("--batch-repeats", type=int, default=7, help="repetitions of the batched run")
    parser.add_argument("--t-a", type=float, default=0.0, help="interval start, s (default 0)")
    parser.add_argument("--t-b", type=float, default=0.377, help="interval end, s (default T_s = 0.377)")
    parser.add_argument("--backends", default="compiled,reference",
                        help="Cartesian backends to time, comma separated (default compiled,reference)")
    parser.add_argument("--json", metavar="FILE", default=None, help="write results as JSON")


def _stats(samples_s: Sequence[float], scale: float) -> dict[str, float]:
    a = np.asarray(samples_s, dtype=float) * scale
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "mean": float(a.mean()),
            "max": float(a.max()), "n": int(a.size)}


def _recording(path: Path | None):
    from safe_traj.human.recordings import find_recordings, make_recording, read_recording

    if path is not None:
        return read_recording(path)
    if DATA.exists():
        return read_recording(find_recordings([DATA])[0])
    from safe_traj.human.model import N_DOF, HumanModel

    n, rate = 3000, 100.0
    t = np.arange(n) / rate
    pts = np.repeat(HumanModel().points(np.zeros(N_DOF))[None], n, axis=0)
    pts[:, 5, 0] += 0.25 * np.sin(2 * np.pi * 1.2 * t)
    pts[:, 8, 1] += 0.2 * np.sin(2 * np.pi * 0.8 * t)
    return make_recording(pts, rate, "synthetic")


def _timer_overhead() -> tuple[float, float]:
    """Median cost (s) the timing pattern of :func:`_time_calls` adds to (wall, thread CPU)."""
    pc, tt = time.perf_counter_ns, time.thread_time_ns
    w, c = [], []
    for _ in range(5000):
        w0 = pc()
        c0 = tt()
        c1 = tt()
        w1 = pc()
        w.append(w1 - w0)
        c.append(c1 - c0)
    return float(np.median(w)) * 1e-9, float(np.median(c)) * 1e-9


_OVERHEAD: tuple[float, float] | None = None


def _time_calls(fn: Callable[[Any], Any], items: Sequence[Any], repeat_first: int = 20
                ) -> tuple[list[float], list[float]]:
    """Per-call (wall, thread CPU) seconds of ``fn(item)``, the timers' own median cost removed."""
    global _OVERHEAD
    if _OVERHEAD is None:
        _OVERHEAD = _timer_overhead()
    ow, oc = _OVERHEAD
    for it in items[:repeat_first]:  # warm-up
        fn(it)
    wall, cpu = [], []
    pc, tt = time.perf_counter_ns, time.thread_time_ns
    for it in items:
        w0 = pc()
        c0 = tt()
        fn(it)
        c1 = tt()
        w1 = pc()
        wall.append(max((w1 - w0) * 1e-9 - ow, 0.0))
        cpu.append(max((c1 - c0) * 1e-9 - oc, 0.0))
    return wall, cpu


def _put(res: dict[str, Any], key: str, samples: tuple[list[float], list[float]], scale: float) -> None:
    """``res[key]`` wall stats, ``res[key with _cpu]`` thread-CPU stats (key ends in _us / _ms)."""
    stem, unit = key.rsplit("_", 1)
    res[key] = _stats(samples[0], scale)
    res[f"{stem}_cpu_{unit}"] = _stats(samples[1], scale)


def _bench_cartesian(backend: str, ests: list, batch: tuple, t_a: float, t_b: float, repeats: int) -> dict[str, Any]:
    from safe_traj.human.occupancy.cartesian import CartesianPredictor
    from safe_traj.human.occupancy.iso13855 import Iso13855Predictor

    res: dict[str, Any] = {"backend": backend}
    cart = CartesianPredictor(backend=backend)
    _put(res, "cartesian_single_us", _time_calls(lambda e: cart.predict(e, t_a, t_b), ests), 1e6)
    if backend == "compiled":
        def arrays_only(e):
            return cart.predict_packed(e, t_a, t_b)
    else:
        def arrays_only(e):
            y, v, ta, tb, dy, dv = cart._prepare(e.points, e.point_velocities, t_a, t_b,
                                                 e.position_error_bound, e.velocity_error_bound)
            return cart._kernel(y, v, ta, tb, dy, dv)
    _put(res, "cartesian_single_arrays_us", _time_calls(arrays_only, ests), 1e6)
    vols = cart.predict(ests[0], t_a, t_b)
    res["cartesian_volumes"] = len(vols)
    res["cartesian_vertices"] = int(sum(v.n_vertices for v in vols))
    iso = Iso13855Predictor()
    if iso.backend != backend:
        iso = CartesianPredictor(iso.params, models=("vel",), name="iso", labels={"vel": "iso"}, backend=backend)
    for name, pred in (("acc", CartesianPredictor(models=("acc",), name="acc", backend=backend)),
                       ("vel", CartesianPredictor(models=("vel",), name="vel", backend=backend)),
                       ("pos", CartesianPredictor(models=("pos",), name="pos", backend=backend)), ("iso", iso)):
        _put(res, f"{name}_single_us", _time_calls(lambda e, p=pred: p.predict(e, t_a, t_b), ests), 1e6)
    # batched over the whole recording
    P, V, dy, dv = batch
    cart.predict_arrays(P[:256], V[:256], t_a, t_b, dy[:256], dv[:256])
    wall, cpu = [], []
    for _ in range(repeats):
        w0 = time.perf_counter()
        c0 = time.thread_time()
        cart.predict_arrays(P, V, t_a, t_b, dy, dv)
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - w0)
    n = int(P.shape[0])
    res["cartesian_batched_frames"] = n
    res["cartesian_batched_frames_per_s"] = float(n / np.median(wall))
    res["cartesian_batched_cpu_frames_per_s"] = float(n / max(float(np.median(cpu)), 1e-9))
    res["cartesian_batched_us_per_frame"] = float(np.median(wall) / n * 1e6)
    res["cartesian_batched_cpu_us_per_frame"] = float(np.median(cpu) / n * 1e6)
    return res


def _strict(obj: Any) -> Any:
    """JSON-safe copy: NaN / inf become None (strict JSON has no NaN)."""
    if isinstance(obj, dict):
        return {k: _strict(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_strict(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def run(args: argparse.Namespace) -> int:
    from safe_traj.analysis.conformance import (
        available_models, joint_estimate, make_expensive_predictor, median_dimensions,
    )
    from safe_traj.human.estimation_offline import filter_recording
    from safe_traj.human.model import HumanModel
    from safe_traj.bench import select_backends

    backends, missing, default = select_backends(args.backends)
    rec = _recording(args.recording)
    track = filter_recording(rec)
    usable = np.flatnonzero(track.frame_usable())
    if usable.size == 0:
        raise SystemExit("no usable frames in the recording")
    t_a, t_b = args.t_a, args.t_b
    rng = np.random.default_rng(0)
    frames = rng.choice(usable, size=min(args.frames, usable.size), replace=usable.size < args.frames)
    ests = [track.estimate(int(k)) for k in frames]
    batch = (track.positions[usable], track.velocities[usable],
             track.sigma * track.position_std[usable], track.sigma * track.velocity_std[usable])
    res: dict[str, Any] = {
        "machine": platform.processor() or platform.machine(), "python": platform.python_version(),
        "recording": rec.source, "interval_s": [t_a, t_b], "frames_timed": len(ests),
        "loadavg_1min": os.getloadavg()[0],
    }
    per_backend = {b: _bench_cartesian(b, ests, batch, t_a, t_b, args.batch_repeats) for b in backends}
    res.update(per_backend[default])
    if missing:
        res["unavailable_backends"] = missing
    res["timer_overhead_us"] = {"wall": _OVERHEAD[0] * 1e6, "cpu": _OVERHEAD[1] * 1e6} if _OVERHEAD else None
    for b in backends:
        if b != default:
            res[b] = per_backend[b]
    # joint-space predictors (their own defaults)
    avail = available_models()
    model = HumanModel(median_dimensions(track, track.frame_usable()))
    jframes = frames[: args.expensive_frames]
    jests = [joint_estimate(track, int(k), model) for k in jframes]
    for name, key in (("ragaglia", "ragaglia_single_ms"), ("js", "js_single_ms")):
        if avail.get(name) is not None:
            res[key] = {"unavailable": avail[name]}
            continue
        pred = make_expensive_predictor(name)
        kind = getattr(pred, "backend", "reference")
        res[f"{name}_backend"] = kind
        _put(res, key, _time_calls(lambda e, p=pred: p.predict(e, t_a, t_b), jests, repeat_first=5), 1e3)
        vv = [pred.predict(e, t_a, t_b) for e in jests[:20]]
        res[f"{name}_volumes"] = len(vv[0])
        res[f"{name}_vertices_mean"] = float(np.mean([sum(v.n_vertices for v in vs) for vs in vv]))
        if kind == "compiled" and "reference" in backends:  # the oracle on the same frames
            ref = type(pred)(pred.params, backend="reference")
            rr = res.setdefault("reference", {})
            _put(rr, key, _time_calls(lambda e, p=ref: p.predict(e, t_a, t_b), jests, repeat_first=5), 1e3)
            stem, unit = key.rsplit("_", 1)
            res[f"{name}_speedup_cpu"] = rr[f"{stem}_cpu_{unit}"]["median"] / max(res[f"{stem}_cpu_{unit}"]["median"], 1e-12)
    res["loadavg_1min_end"] = os.getloadavg()[0]

    print(f"occupancy predictors, interval [{t_a}, {t_b}] s, {len(ests)} frames of {rec.source}")
    print(f"  {'':<28} {'wall median':>12} {'wall p99':>10} {'CPU median':>11} {'CPU p99':>10}")

    def line(label: str, r: dict[str, Any], k: str) -> None:
        stem, unit = k.rsplit("_", 1)
        w, c = r.get(k), r.get(f"{stem}_cpu_{unit}")
        if isinstance(w, dict) and "median" in w:
            print(f"  {label:<28} {w['median']:>9.2f} {unit} {w['p99']:>7.2f} {unit} "
                  f"{c['median']:>8.2f} {unit} {c['p99']:>7.2f} {unit}")

    for b in backends:
        r = per_backend[b]
        print(f" backend {b}:")
        for k in ("cartesian_single_us", "cartesian_single_arrays_us", "acc_single_us", "vel_single_us",
                  "pos_single_us", "iso_single_us"):
            line(k, r, k)
        print(f"  cartesian_batched_frames_per_s {r['cartesian_batched_frames_per_s']:,.0f} wall, "
              f"{r['cartesian_batched_cpu_frames_per_s']:,.0f} CPU ({r['cartesian_batched_frames']} frames)")
    for k in ("ragaglia_single_ms", "js_single_ms"):
        name = k.split("_")[0]
        line(f"{k} ({res.get(name + '_backend', '?')})", res, k)
        if isinstance(res.get("reference"), dict) and k in res["reference"]:
            line(f"{k} (reference)", res["reference"], k)
    print(f"  vertices: cartesian {res['cartesian_vertices']} in {res['cartesian_volumes']} volumes"
          + "".join(f", {n} {res.get(n + '_vertices_mean', 0):.0f} mean" for n in ("ragaglia", "js")))
    print(f"  1-min load average {res['loadavg_1min']:.2f} -> {res['loadavg_1min_end']:.2f} (shared machine)")
    if args.json:
        from safe_traj.atomic_file import write_json_file_atomic

        write_json_file_atomic(args.json, _strict(res))
    return 0
