"""Check occupancy predictions against recorded human motion (Pereira & Althoff Tables I and II).

    safe-traj conformance PATH... --models ragaglia,acc,vel,pos,iso,js --out DIR

PATH: Vicon "Objects" CSV or BVH files, or directories searched recursively. Writes
``table1.{csv,md}`` (recordings fully accounted for, fraction of frames contained, per model and
interval), ``table2.{csv,md}`` (mean volume per interval and model), ``summary.json`` and
``conformance.png`` to DIR. Models that cannot be built (a module not available) are reported
as unavailable instead of failing the run.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from safe_traj.errors import ConfigurationError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("paths", nargs="+", metavar="PATH", help="recordings (.csv Vicon Objects, .bvh) or directories")
    parser.add_argument("--models", default="ragaglia,acc,vel,pos,iso,js",
                        help="comma-separated: acc, vel, pos, iso, ragaglia, ragaglia_pos, js (default: %(default)s)")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--preset", default="pereira2017",
                        help="Cartesian parameters: pereira2017 or a TOML written by `safe-traj fit` (default: %(default)s)")
    parser.add_argument("--intervals", default=None,
                        help="override intervals, ms, e.g. '8.3:16.7,25:33.3' (default: the paper's four and [0, 377])")
    parser.add_argument("--expensive-stride", type=int, default=20,
                        help="evaluate ragaglia/js on every N-th usable frame (default: %(default)s)")
    parser.add_argument("--volume-stride", type=int, default=50,
                        help="Table II volumes on every N-th usable frame (default: %(default)s)")
    parser.add_argument("--volume-samples", type=int, default=20_000,
                        help="Monte Carlo samples per volume (default: %(default)s)")
    parser.add_argument("--max-frames", type=int, default=None, help="only the first N frames of each recording")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-plot", action="store_true", help="skip conformance.png")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def _parse_intervals(text: str) -> tuple[tuple[float, float], ...]:
    out = []
    for item in text.split(","):
        try:
            a, b = (float(x) / 1000.0 for x in item.split(":"))
        except ValueError:
            raise ConfigurationError(f"--intervals: expected 'a:b' in ms, got {item!r}") from None
        out.append((a, b))
    return tuple(out)


def run(args: argparse.Namespace) -> int:
    from safe_traj.analysis.conformance import ConformanceConfig, run_conformance, write_outputs
    from safe_traj.human.occupancy.cartesian import CartesianParameters

    models = tuple(m.strip() for m in args.models.split(",") if m.strip())
    kw = {}
    if args.intervals:
        kw["intervals"] = _parse_intervals(args.intervals)
    cfg = ConformanceConfig(models=models, cartesian=CartesianParameters.preset(args.preset),
                            expensive_stride=args.expensive_stride, volume_stride=args.volume_stride,
                            volume_samples=args.volume_samples, max_frames=args.max_frames, seed=args.seed, **kw)
    res = run_conformance(args.paths, cfg, show_progress=not args.quiet)
    files = write_outputs(res, args.out, make_plot=not args.no_plot)
    from safe_traj.analysis.conformance import table1_markdown, table2_markdown

    print(table1_markdown(res).split("\nData quality")[0])
    print(table2_markdown(res))
    for m, why in res.unavailable.items():
        print(f"unavailable: {m}: {why}")
    print("wrote " + ", ".join(str(p) for p in files.values()))
    return 0
