"""Fit every predictor's bounds from recordings (the bounds their sets need to contain the recorded
future, :mod:`safe_traj.analysis.fit`), written as one preset.

    safe-traj fit PATH... --out params.toml [--quantile 0.999] [--margin 1.5]

One preset for every predictor: ``[cartesian]`` (per-point v_max / a_max), ``[ragaglia.<dof>]``
(the human model's joint velocity/acceleration bounds and walking speeds), ``[joint_space]``
(the js bounds); ``safe-traj conformance --preset params.toml`` and
``safe_traj.analysis.fit.load_preset`` apply all of them.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("paths", nargs="+", metavar="PATH", help="recordings (.csv Vicon Objects, .bvh) or directories")
    parser.add_argument("--out", required=True, type=Path, help="preset TOML to write")
    parser.add_argument("--quantile", type=float, default=0.999,
                        help="quantile over frames of the needed speeds/accelerations/joint rates, and the ragaglia "
                             "calibration's target containment (default: %(default)s)")
    parser.add_argument("--margin", type=float, default=1.5,
                        help="safety factor multiplying every fitted quantile (default: %(default)s)")
    parser.add_argument("--no-joint", action="store_true", help="skip the ragaglia / js joint-rate bounds")
    parser.add_argument("--bvh-scale", type=float, default=None,
                        help="metres per BVH file unit (default: inferred from the skeleton)")
    parser.add_argument("--max-frames", type=int, default=None, help="only the first N frames of each recording")
    parser.add_argument("--horizon", type=float, default=0.377,
                        help="longest prediction horizon (s) the bounds must serve (default: T_s = %(default)s)")
    parser.add_argument("--no-calibrate", action="store_true",
                        help="skip the ragaglia calibration (acceleration bounds = margin x the joint-wise needs)")
    parser.add_argument("--calibration-stride", type=int, default=10,
                        help="calibrate ragaglia on every N-th usable frame (default: %(default)s)")


def run(args: argparse.Namespace) -> int:
    from safe_traj.analysis.fit import FitConfig, fit_recordings, write_preset
    from safe_traj.human.model import POINTS

    cfg = FitConfig(quantile=args.quantile, margin=args.margin, joint=not args.no_joint, max_frames=args.max_frames,
                    bvh_scale=args.bvh_scale, horizon=args.horizon, calibrate=not args.no_calibrate,
                    calibration_stride=args.calibration_stride)
    res = fit_recordings(args.paths, cfg)
    path = write_preset(res, args.out)
    print(f"{'point':<12} {'v_q (m/s)':>10} {'v_max':>8} {'bound':>8}   {'a_q (m/s2)':>10} {'a_max':>8} {'bound':>8}")
    for p in POINTS:
        lim = getattr(res.params, p)
        print(f"{p:<12} {res.speed_quantile[p]:10.3f} {res.speed_max[p]:8.3f} {lim.v_max:8.3f}   "
              f"{res.accel_quantile[p]:10.2f} {res.accel_max[p]:8.2f} {lim.a_max:8.2f}")
    if res.dofs:
        print(f"{'DOF':<6} {'vel_min':>8} {'vel_max':>8} {'acc_min':>8} {'acc_max':>8}   (x, y body frame m/s, m/s2; angles rad/s, rad/s2)")
        for name, b in res.dofs.items():
            print(f"{name:<6} {b['vel_min']:8.2f} {b['vel_max']:8.2f} {b['acc_min']:8.1f} {b['acc_max']:8.1f}")
        if res.frame_angular_acc is not None:
            print(f"js: shoulder_acc_max {max(res.params.r_shoulder.a_max, res.params.l_shoulder.a_max):.1f} m/s2, "
                  f"frame_angular_acc_max {res.frame_angular_acc:.1f} rad/s2")
    print(f"position floor dy: {1000 * res.params.position_error_bound:.2f} mm (margin x the {cfg.quantile} quantile "
          f"{1000 * res.position_floor_quantile:.2f} mm of the one-frame sample-vs-estimate residual; paper 2 mm)")
    ex = res.excluded
    print(f"excluded (never used): point-frames {ex.get('frames', {})}; horizon samples {ex.get('horizon', {})}; "
          f"{res.glitch_samples} samples flagged by the glitch detector in the recordings")
    if res.joint_excluded:
        print(f"joint fit: {res.joint_samples} frames used; excluded {res.joint_excluded}")
    if res.calibration:
        c = res.calibration
        print(f"ragaglia calibration: acceleration shape x {c['scale']:.4g} (then x margin {cfg.margin}); "
              f"training own-set containment {100 * c['fraction']:.3f} % (target {100 * c['target']:.1f} %"
              f"{'' if c['reached'] else ', NOT reached in the search range'}), every {c['stride']}th usable frame")
    print(f"wrote {path} ({len(res.recordings)} recordings, q={cfg.quantile}, margin={cfg.margin})")
    return 0
