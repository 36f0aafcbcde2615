"""Per-frame time of each occupancy predictor for one human, single frame and batched.

Estimates come from a recording (``--recording``; default: the first Vicon file under
``../shared/data/hrc-mocap`` if present, else synthetic waving motion) filtered with the causal
per-point Kalman filter, so the predictors see realistic states. Reported:

- ``cartesian_single_us``: Γ_ACC + Γ_VEL + Γ_POS for both arms plus head/thorax in one
  ``CartesianPredictor.predict`` call returning ``SweptVolume`` objects (median, p99 over frames);
  ``cartesian_single_arrays_us`` the same computation without building objects;
- ``cartesian_batched_frames_per_s``: ``predict_arrays`` over every frame of the recording;
- ``acc/vel/pos/iso_single_us``, ``ragaglia_single_ms``, ``js_single_ms``;
- mean vertex / volume counts per predictor.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "hrc-mocap"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--recording", type=Path, default=None, help="a .csv/.bvh recording (default: see module doc)")
    parser.add_argument("--frames", type=int, default=2000, help="frames timed single-frame for Cartesian models")
    parser.add_argument("--expensive-frames", type=int, default=100, help="frames timed for ragaglia / js")
    parser.add_argument("--batch-repeats", type=int, default=7, help="repetitions of the batched run")
    parser.add_argument("--t-a", type=float, default=0.0, help="interval start, s (default 0)")
    parser.add_argument("--t-b", type=float, default=0.377, help="interval end, s (default T_s = 0.377)")
    parser.add_argument("--json", metavar="FILE", default=None, help="write results as JSON")


def _stats(samples_s: list[float], scale: float) -> dict[str, float]:
    a = np.asarray(samples_s) * scale
    return {"median": float(np.median(a)), "p99": float(np.percentile(a, 99)), "mean": float(a.mean()), "n": int(a.size)}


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


def _time_calls(fn, items, repeat_first: int = 20) -> list[float]:
    for it in items[:repeat_first]:  # warm-up
        fn(it)
    out = []
    pc = time.perf_counter
    for it in items:
        t0 = pc()
        fn(it)
        out.append(pc() - t0)
    return out


def run(args: argparse.Namespace) -> int:
    from safe_traj.analysis.conformance import _make_expensive, _median_dimensions, available_models, joint_estimate
    from safe_traj.human.estimation_offline import filter_recording
    from safe_traj.human.model import HumanModel
    from safe_traj.human.occupancy.cartesian import CartesianPredictor
    from safe_traj.human.occupancy.iso13855 import Iso13855Predictor

    rec = _recording(args.recording)
    track = filter_recording(rec)
    usable = np.flatnonzero(track.frame_usable())
    if usable.size == 0:
        raise SystemExit("no usable frames in the recording")
    t_a, t_b = args.t_a, args.t_b
    rng = np.random.default_rng(0)
    frames = rng.choice(usable, size=min(args.frames, usable.size), replace=usable.size < args.frames)
    ests = [track.estimate(int(k)) for k in frames]
    res: dict[str, object] = {
        "machine": platform.processor() or platform.machine(), "python": platform.python_version(),
        "recording": rec.source, "interval_s": [t_a, t_b], "frames_timed": len(ests),
    }
    cart = CartesianPredictor()
    res["cartesian_single_us"] = _stats(_time_calls(lambda e: cart.predict(e, t_a, t_b), ests), 1e6)

    def arrays_only(e):
        y, v, ta, tb, dy, dv = cart._prepare(e.points, e.point_velocities, t_a, t_b,
                                             e.position_error_bound, e.velocity_error_bound)
        return cart._kernel(y, v, ta, tb, dy, dv)

    res["cartesian_single_arrays_us"] = _stats(_time_calls(arrays_only, ests), 1e6)
    vols = cart.predict(ests[0], t_a, t_b)
    res["cartesian_volumes"] = len(vols)
    res["cartesian_vertices"] = int(sum(v.n_vertices for v in vols))
    for name, pred in (("acc", CartesianPredictor(models=("acc",), name="acc")),
                       ("vel", CartesianPredictor(models=("vel",), name="vel")),
                       ("pos", CartesianPredictor(models=("pos",), name="pos")), ("iso", Iso13855Predictor())):
        res[f"{name}_single_us"] = _stats(_time_calls(lambda e, p=pred: p.predict(e, t_a, t_b), ests), 1e6)
    # batched over the whole recording
    P, V = track.positions[usable], track.velocities[usable]
    dy, dv = track.sigma * track.position_std[usable], track.sigma * track.velocity_std[usable]
    cart.predict_arrays(P[:256], V[:256], t_a, t_b, dy[:256], dv[:256])
    times = []
    for _ in range(args.batch_repeats):
        t0 = time.perf_counter()
        cart.predict_arrays(P, V, t_a, t_b, dy, dv)
        times.append(time.perf_counter() - t0)
    res["cartesian_batched_frames"] = int(P.shape[0])
    res["cartesian_batched_frames_per_s"] = float(P.shape[0] / np.median(times))
    res["cartesian_batched_us_per_frame"] = float(np.median(times) / P.shape[0] * 1e6)
    # joint-space predictors
    avail = available_models()
    model = HumanModel(_median_dimensions(track, track.frame_usable()))
    jframes = frames[: args.expensive_frames]
    jests = [joint_estimate(track, int(k), model) for k in jframes]
    for name, key in (("ragaglia", "ragaglia_single_ms"), ("js", "js_single_ms")):
        if avail.get(name) is not None:
            res[key] = {"unavailable": avail[name]}
            continue
        pred = _make_expensive(name)
        res[key] = _stats(_time_calls(lambda e, p=pred: p.predict(e, t_a, t_b), jests, repeat_first=5), 1e3)
        vv = [pred.predict(e, t_a, t_b) for e in jests[:20]]
        res[f"{name}_volumes"] = len(vv[0])
        res[f"{name}_vertices_mean"] = float(np.mean([sum(v.n_vertices for v in vs) for vs in vv]))
    print(f"occupancy predictors, interval [{t_a}, {t_b}] s, {len(ests)} frames of {rec.source}")
    for k, v in res.items():
        if isinstance(v, dict) and "median" in v:
            unit = "ms" if k.endswith("_ms") else "us"
            print(f"  {k:<28} median {v['median']:9.2f} {unit}   p99 {v['p99']:9.2f} {unit}")
    print(f"  cartesian_batched_frames_per_s {res['cartesian_batched_frames_per_s']:,.0f} "
          f"({res['cartesian_batched_frames']} frames)")
    print(f"  vertices: cartesian {res['cartesian_vertices']} in {res['cartesian_volumes']} volumes"
          + "".join(f", {n} {res.get(n + '_vertices_mean', 0):.0f} mean" for n in ("ragaglia", "js")))
    if args.json:
        from safe_traj.atomic_file import write_json_file_atomic

        write_json_file_atomic(args.json, res)
    return 0
