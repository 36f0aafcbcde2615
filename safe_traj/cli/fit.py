"""Fit human velocity/acceleration bounds per body point from recordings, written as a preset.

    safe-traj fit PATH... --out params.toml [--quantile 0.999] [--margin 1.5]

The preset's ``[cartesian]`` table is what ``safe-traj conformance --preset params.toml`` and
``CartesianParameters.from_toml`` load; ``[joint]`` holds the joint-rate bounds.
"""

from __future__ import annotations

import argparse
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("paths", nargs="+", metavar="PATH", help="recordings (.csv Vicon Objects, .bvh) or directories")
    parser.add_argument("--out", required=True, type=Path, help="preset TOML to write")
    parser.add_argument("--quantile", type=float, default=0.999, help="robust quantile (default: %(default)s)")
    parser.add_argument("--margin", type=float, default=1.5, help="multiplier on the quantiles (default: %(default)s)")
    parser.add_argument("--no-joint", action="store_true", help="skip the joint-rate bounds")
    parser.add_argument("--max-frames", type=int, default=None, help="only the first N frames of each recording")


def run(args: argparse.Namespace) -> int:
    from safe_traj.analysis.fit import FitConfig, fit_recordings, write_preset
    from safe_traj.human.model import POINTS

    cfg = FitConfig(quantile=args.quantile, margin=args.margin, joint=not args.no_joint, max_frames=args.max_frames)
    res = fit_recordings(args.paths, cfg)
    path = write_preset(res, args.out)
    print(f"{'point':<12} {'v_q (m/s)':>10} {'v_max':>8} {'bound':>8}   {'a_q (m/s2)':>10} {'a_max':>8} {'bound':>8}")
    for p in POINTS:
        lim = getattr(res.params, p)
        print(f"{p:<12} {res.speed_quantile[p]:10.3f} {res.speed_max[p]:8.3f} {lim.v_max:8.3f}   "
              f"{res.accel_quantile[p]:10.2f} {res.accel_max[p]:8.2f} {lim.a_max:8.2f}")
    if res.joint:
        for name, b in res.joint.items():
            print(f"{name}: vel [{b['vel_min']:.2f}, {b['vel_max']:.2f}] rad/s, acc [{b['acc_min']:.1f}, {b['acc_max']:.1f}] rad/s2")
    print(f"wrote {path} ({len(res.recordings)} recordings, q={cfg.quantile}, margin={cfg.margin})")
    return 0
