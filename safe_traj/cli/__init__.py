"""The ``safe-traj`` command line.

Each subcommand lives in its own module (``safe_traj.cli.<name>`` or, for benchmarks,
``safe_traj.bench.<target>``) exposing ``add_arguments(parser)`` and ``run(args) -> int``.
Modules are imported lazily so ``safe-traj --help`` stays fast and one broken optional
part cannot take the whole CLI down.

Exit codes: 0 success, 1 run-time failure, 2 bad input (missing file, invalid TOML,
unknown key, out-of-range value): a one-line message naming the key, no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import NoReturn, Sequence

from safe_traj.errors import SafeTrajError

#: subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "run": ("safe_traj.cli.run", "run one pick-and-place experiment (embedded default scenario)"),
    "demo": ("safe_traj.cli.demo", "short closed-loop demo: IRB 140 past a moving convex obstacle"),
    "view": ("safe_traj.cli.view", "replay a finished run in meshcat or export self-contained HTML"),
    "campaign": ("safe_traj.cli.campaign", "many runs in parallel, one comparison table"),
    "conformance": ("safe_traj.cli.conformance", "check occupancy predictions against recorded motion"),
    "fit": ("safe_traj.cli.fit", "fit human velocity/acceleration bounds from recordings"),
    "capsules": ("safe_traj.cli.capsules", "fit link capsules to a URDF's meshes, write links.toml"),
}

#: bench target -> (module, one-line help)
BENCH_TARGETS: dict[str, tuple[str, str]] = {
    "tick": ("safe_traj.bench.tick", "controller tick time (kinematics, distances, constraints, QP)"),
    "occupancy": ("safe_traj.bench.occupancy", "per-frame time of each occupancy predictor"),
    "fusion": ("safe_traj.bench.fusion", "Kalman fusion update time per tick"),
    "cycle": ("safe_traj.bench.cycle", "whole closed-loop cycle per tick (estimate + occupancy + controller), truth and fusion sensing"),
    "run": ("safe_traj.bench.run", "simulator speed: safe-traj run's loop, per-tick stage costs (truth checks, sensing, occupancy, controller, bookkeeping)"),
}


def _add_lazy(sub: argparse._SubParsersAction, name: str, module: str, help_: str) -> None:
    mod = importlib.import_module(module)
    p = sub.add_parser(name, help=help_, description=(mod.__doc__ or help_).strip().splitlines()[0])
    mod.add_arguments(p)
    p.set_defaults(_run=mod.run)


class _Parser(argparse.ArgumentParser):
    """argparse with the CLI's one-line errors: ``safe-traj run: error: argument --controller: invalid
    choice: 'bogus' (choose from qp, scaling, qp+shield)``, exit 2 (instead of the usage block)."""

    def error(self, message: str) -> "NoReturn":  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="safe-traj", description=__doc__.strip().splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_) in COMMANDS.items():
        _add_lazy(sub, name, module, help_)
    bench = sub.add_parser("bench", help="benchmarks that write JSON (not tests)")
    bsub = bench.add_subparsers(dest="target", metavar="TARGET")
    for name, (module, help_) in BENCH_TARGETS.items():
        _add_lazy(bsub, name, module, help_)
    bench.set_defaults(_run=lambda _a: (bench.print_help(), 2)[1])
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not hasattr(args, "_run"):
        parser.print_help()
        return 2
    try:
        return int(args._run(args) or 0)
    except SafeTrajError as exc:
        print(f"safe-traj {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"safe-traj {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
