"""Fit human velocity/acceleration bounds per body point from recordings, written as a preset.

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
                        help="quantile of the filtered speeds/accelerations/joint rates (default: %(default)s)")
    parser.add_argument("--margin", type=float, default=1.5,
                        help="safety factor multiplying every fitted quantile (default: %(default)s)")
    parser.add_argument("--no-joint", action="store_true", help="skip the ragaglia / js joint-rate bounds")
    parser.add_argument("--bvh-scale", type=float, default=None,
                        help="metres per BVH file unit (default: inferred from the skeleton)")
    parser.add_argument("--max-frames", type=int, default=None, help="only the first N frames of each recording")


def run(args: argparse.Namespace) -> int:
    from safe_traj.analysis.fit import FitConfig, fit_recordings, write_preset
    from safe_traj.human.model import POINTS

    cfg = FitConfig(quantile=args.quantile, margin=args.margin, joint=not args.no_joint, max_frames=args.max_frames,
                    bvh_scale=args.bvh_scale)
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
    print(f"wrote {path} ({len(res.recordings)} recordings, q={cfg.quantile}, margin={cfg.margin})")
    return 0
