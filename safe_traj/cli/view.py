"""Replay a finished run folder in meshcat, or export it as a self-contained HTML file.

``safe-traj view RUN_DIR`` opens a meshcat server and plays the run as an animation (the robot's
link capsules, the workers, the predicted volumes coloured by model, the nominal path);
``--html FILE`` writes the same scene to FILE instead, which any browser opens without a server.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

from safe_traj.errors import ConfigurationError
from safe_traj.validation import check_integer


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", metavar="RUN_DIR", help="a folder written by safe-traj run")
    parser.add_argument("--html", metavar="FILE", help="write a self-contained HTML replay instead of serving")
    parser.add_argument("--frames", type=int, default=300, help="animation frames (default 300)")


def run(args: argparse.Namespace) -> int:
    rd = Path(args.run_dir)
    if not rd.is_dir():
        raise ConfigurationError(f"run folder not found: {str(rd)!r}")
    check_integer("", "--frames", args.frames, minimum=2)
    from safe_traj import viewer

    if args.html:
        out = viewer.write_static_html(rd, args.html, max_frames=args.frames)
        print(f"safe-traj view: wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
        return 0
    vis = viewer.replay_run(rd)
    print(f"safe-traj view: {vis.url()} (Ctrl-C to stop)")
    try:
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        return 0
