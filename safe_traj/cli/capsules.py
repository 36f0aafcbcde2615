"""Fit one capsule per rigid link chain of a URDF to its collision (or visual) meshes; write links.toml.

``safe-traj capsules URDF --out links.toml [--tcp-frame F]`` loads the URDF's meshes with coal
(:mod:`safe_traj.robot.capsules`: principal-axis fit, then the radius enlarged until every
vertex is inside) and writes the link-geometry file ``RobotModel.from_files`` reads; use it as
``[robot] links = "links.toml"`` in a scenario.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from safe_traj.errors import ConfigurationError
from safe_traj.validation import check_positive


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("urdf", metavar="URDF", help="robot description (meshes via package:// or relative paths)")
    parser.add_argument("--out", metavar="FILE", required=True, help="links TOML to write")
    parser.add_argument("--tcp-frame", metavar="F", help="TCP frame (default: the URDF's last frame)")
    parser.add_argument("--geometry", choices=("auto", "collision", "visual"), default="auto",
                        help="which meshes to enclose (default: collision, else visual)")
    parser.add_argument("--margin", type=float, default=0.01, metavar="M",
                        help="added to every fitted radius, m (default 0.01)")
    parser.add_argument("--braking-time", type=float, default=0.377, metavar="S",
                        help="T_s for u_max = qdot_max / T_s (eq. 70) written to [limits] (default 0.377 s)")
    parser.add_argument("--package-dir", action="append", default=[], metavar="DIR",
                        help="folder resolving package:// URIs (repeatable; default: the URDF's parent folders)")


def run(args: argparse.Namespace) -> int:
    import os

    from safe_traj.atomic_file import write_text_atomic
    from safe_traj.robot.capsules import fit_link_capsules, links_toml, load_geometry

    check_positive("", "--margin", args.margin, allow_zero=True, unit="m")
    check_positive("", "--braking-time", args.braking_time, unit="s")
    urdf = Path(args.urdf)
    pm, gm, kind = load_geometry(urdf, args.package_dir, args.geometry)
    tcp = args.tcp_frame or pm.frames[len(pm.frames) - 1].name
    if not pm.existFrame(tcp):
        raise ConfigurationError(f"--tcp-frame {tcp!r} is not a frame of {str(urdf)!r}")
    caps = fit_link_capsules(pm, gm, margin=args.margin)
    out = Path(args.out)
    rel = os.path.relpath(urdf.resolve(), out.resolve().parent)
    if rel.split(os.sep).count("..") > 2:  # far away: an absolute path reads better
        rel = str(urdf.resolve())
    text = links_toml(caps, rel, tcp, args.braking_time,
                      header=f"Link capsules of {pm.name} fitted by `safe-traj capsules` to its {kind} meshes\n"
                             f"(every vertex inside; margin {args.margin} m). Offsets in each link frame's axes, m.")
    write_text_atomic(out, text)
    print(f"safe-traj capsules: {len(caps)} capsules from the {kind} meshes of {pm.name} -> {out}")
    for c in caps:
        print(f"  {c.name:24s} radius {c.radius:.3f} m")
    return 0
