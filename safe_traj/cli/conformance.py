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
                        help="comma-separated: acc, vel, pos, iso, still, ragaglia, ragaglia_pos, js (default: %(default)s)")
    parser.add_argument("--out", required=True, type=Path, help="output directory")
    parser.add_argument("--preset", default="pereira2017",
                        help="bounds for EVERY model: pereira2017 (Cartesian; Table 1 for ragaglia, defaults for js), "
                             "iso13855, or a TOML written by `safe-traj fit` (default: %(default)s)")
    parser.add_argument("--intervals", default=None,
                        help="override intervals, ms, e.g. '8.3:16.7,25:33.3' (default: the paper's four and [0, 377])")
    parser.add_argument("--expensive-stride", type=int, default=10,
                        help="check ragaglia/ragaglia_pos/js on every N-th usable frame (and every volume frame); "
                             "Cartesian models are checked on every usable frame (default: %(default)s)")
    parser.add_argument("--volume-stride", type=int, default=100,
                        help="Table II volumes on every N-th usable frame (default: %(default)s)")
    parser.add_argument("--volume-samples", type=int, default=5_000,
                        help="Monte Carlo samples per volume (default: %(default)s)")
    parser.add_argument("--bvh-scale", type=float, default=None,
                        help="metres per BVH file unit (default: inferred from the skeleton's arm length)")
    parser.add_argument("--workers", type=int, default=1,
                        help="processes checking recordings in parallel (default: %(default)s)")
    parser.add_argument("--no-baseline", action="store_true",
                        help="skip the `still` baseline (v_max = a_max = 0) that shows the paper-style check's vacuity")
    parser.add_argument("--cross-validate", action="store_true",
                        help="leave one task category (recording folder) out: fit a preset on the others "
                             "(--fit-quantile, --fit-margin), check the left-out one with it and with --preset; "
                             "writes cross_validation.md and, per left-out category, the fitted and reference tables and the preset")
    parser.add_argument("--fit-quantile", type=float, default=0.999, help="quantile for --cross-validate fits (default: %(default)s)")
    parser.add_argument("--fit-margin", type=float, default=1.5, help="safety factor for --cross-validate fits (default: %(default)s)")
    parser.add_argument("--max-frames", type=int, default=None, help="only the first N frames of each recording")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-plot", action="store_true", help="skip conformance.png")
    parser.add_argument("--quiet", action="store_true", help="no progress (otherwise on stderr: a bar on a terminal, "
                                                            "a line per 2 %% when piped)")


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
    from safe_traj.analysis.conformance import (
        ConformanceConfig, run_conformance, single_thread_blas, table1_markdown, table2_markdown, write_outputs,
    )
    from safe_traj.analysis.fit import load_preset

    models = tuple(m.strip() for m in args.models.split(",") if m.strip())
    kw = {}
    if args.intervals:
        kw["intervals"] = _parse_intervals(args.intervals)
    preset = load_preset(args.preset)
    cfg = ConformanceConfig(models=models, cartesian=preset.cartesian, ragaglia=preset.ragaglia,
                            joint_space=preset.joint_space, preset_name=preset.name,
                            expensive_stride=args.expensive_stride, volume_stride=args.volume_stride,
                            volume_samples=args.volume_samples, max_frames=args.max_frames, seed=args.seed,
                            baseline=not args.no_baseline, bvh_scale=args.bvh_scale, **kw)
    single_thread_blas()
    if args.cross_validate:
        from safe_traj.atomic_file import write_text_atomic
        from safe_traj.analysis.fit import FitConfig, cross_validate, cross_validation_markdown

        fcfg = FitConfig(quantile=args.fit_quantile, margin=args.fit_margin, max_frames=args.max_frames,
                         bvh_scale=args.bvh_scale)
        cv = cross_validate(args.paths, cfg, fcfg, workers=args.workers, show_progress=not args.quiet)
        text = cross_validation_markdown(cv)
        args.out.mkdir(parents=True, exist_ok=True)
        for cat in cv.categories:  # every fold's full tables (exclusions, worst excesses) and its preset
            from safe_traj.analysis.fit import write_preset

            write_outputs(cv.fitted[cat], args.out / f"left_out_{cat}" / "fitted", make_plot=False)
            write_outputs(cv.reference[cat], args.out / f"left_out_{cat}" / "reference", make_plot=False)
            write_preset(cv.presets[cat], args.out / f"left_out_{cat}" / "preset.toml")
        write_text_atomic(args.out / "cross_validation.md", text)
        print(text)
        print(f"wrote {args.out / 'cross_validation.md'}")
        return 0
    res = run_conformance(args.paths, cfg, show_progress=not args.quiet, workers=args.workers)
    if not res.recordings and res.failed:
        raise ConfigurationError("; ".join(f"{k}: {v}" for k, v in res.failed.items()))
    files = write_outputs(res, args.out, make_plot=not args.no_plot)
    print(table1_markdown(res).split("\nData quality")[0])
    print(table2_markdown(res))
    for m, why in res.unavailable.items():
        print(f"unavailable: {m}: {why}")
    print("wrote " + ", ".join(str(p) for p in files.values()))
    return 0
