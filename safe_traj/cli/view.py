"""Replay a finished run folder in meshcat, or export it as a self-contained HTML file.

``safe-traj view RUN_DIR`` opens a meshcat server and plays the run as an animation (the run's
robot: its URDF meshes with translucent safety capsules, or the capsules alone; the workers, the predicted volumes coloured by model, the nominal path);
``--html FILE`` writes the same scene to FILE instead, which any browser opens without a server.
The server's URL (and port) is printed; SIGTERM or SIGINT (Ctrl-C) stops it: the meshcat server
subprocess is killed before the command exits, so the port is free for the next viewer.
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
    import signal

    stop = {"signal": None}

    def _stop(signum, _frame):
        stop["signal"] = signum
        raise KeyboardInterrupt

    old = {s: signal.signal(s, _stop) for s in (signal.SIGTERM, signal.SIGINT)}
    vis = None
    try:
        vis = viewer.start_server()
        port = viewer.server_port(vis)
        print(f"safe-traj view: meshcat server at {vis.url()} (port {port}, server pid "
              f"{vis.window.server_proc.pid}); Ctrl-C or SIGTERM stops it", flush=True)
        if port is not None and port != viewer.DEFAULT_PORT:
            print(f"safe-traj view: note: port {viewer.DEFAULT_PORT} is taken (another viewer still running?), "
                  f"using {port}", flush=True)
        viewer.replay_into(vis, rd, max_frames=args.frames)
        print("safe-traj view: replay loaded", flush=True)
        while True:
            time.sleep(1.0)
    except KeyboardInterrupt:
        return 0
    finally:
        if vis is not None:
            viewer.close_visualizer(vis)
            print("safe-traj view: meshcat server stopped", flush=True)
        for s_, h in old.items():
            signal.signal(s_, h)
