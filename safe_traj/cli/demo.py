"""Short closed-loop demo: the IRB 140 follows a pick-and-place path past a moving convex obstacle."""

from __future__ import annotations

import argparse


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--duration", type=float, default=None, help="simulated time in s (default: until the path is done)")


def run(args: argparse.Namespace) -> int:
    from safe_traj.demo import run_demo

    summary = run_demo(duration=args.duration)
    print("safe-traj demo: ABB IRB 140 pick-and-place, a 0.24 x 0.4 x 0.7 m box walks into the cell at 0.5 m/s")
    for line in summary.lines():
        print("  " + line)
    return 0 if summary.contacts == 0 else 1
