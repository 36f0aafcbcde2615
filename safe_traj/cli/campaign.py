"""Many runs in parallel (controllers x behaviours x predictors x seeds) -> one table + a summary.

``safe-traj campaign CONFIG --seeds N --workers K``: CONFIG is a scenario TOML with an optional
``[campaign]`` table (``controllers``, ``behaviours``, ``predictors``, ``duration_s``). Writes
``OUT/results.csv`` (one row per run), ``OUT/summary.md`` (controllers compared) and every run's
folder under ``OUT/runs/``. Each run is a pure function of (config, seed).

``--backend ray [--address ADDRESS]`` runs them as Ray tasks (a local Ray instance of ``--workers``
CPUs, or the cluster at ADDRESS; the optional extra ``pip install "safe-traj[ray]"``); results and run
files come back to the driver. A re-run with the same ``--out`` resumes an interrupted campaign: runs
already in ``OUT/episodes.partial.jsonl`` are not run again.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
from pathlib import Path

from safe_traj.errors import ConfigurationError
from safe_traj.validation import check_integer


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("config", metavar="CONFIG",
                        help="scenario TOML with an optional [campaign] table, or 'default' for the embedded example")
    parser.add_argument("--seeds", type=int, default=3, help="seeds per combination (default 3; grid campaigns)")
    parser.add_argument("--episodes", type=int, metavar="N",
                        help="safety campaigns ([safety] table): episodes per controller (default [safety].episodes, 1000)")
    parser.add_argument("--controllers", metavar="A,B",
                        help="safety campaigns: run only these controllers (comma-separated, the first is the one "
                             "whose safety is claimed; default [safety].controllers). Episode i is the same person "
                             "whatever the selection, so a selection pairs with the full campaign's first episodes")
    parser.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    parser.add_argument("--out", metavar="DIR",
                        help="output folder (default ./campaigns/<timestamp>); re-using it resumes an interrupted campaign")
    parser.add_argument("--backend", choices=("local", "ray"), default="local",
                        help="local process pool (default) or Ray tasks (pip install \"safe-traj[ray]\")")
    parser.add_argument("--address", metavar="ADDRESS",
                        help="Ray cluster to join (e.g. 'auto' on a cluster node, 'ray://HEAD:10001'); "
                             "default: start a local Ray instance of --workers CPUs")
    parser.add_argument("--max-retries", type=int, default=3,
                        help="Ray: retries of a task whose worker died before it is reported failed (default 3)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    check_integer("", "--seeds", args.seeds, minimum=1)
    check_integer("", "--workers", args.workers, minimum=1)
    check_integer("", "--max-retries", args.max_retries, minimum=0)
    from safe_traj.analysis.executors import check_backend

    check_backend(args.backend, args.address)  # one line (e.g. how to install Ray) before anything runs
    out = Path(args.out) if args.out else Path("campaigns") / _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    if out.exists() and not out.is_dir():
        raise ConfigurationError(f"--out {str(out)!r} is an existing file, not a folder")
    try:
        return _run(args, out)
    except KeyboardInterrupt:
        print(f"safe-traj campaign: interrupted; finished runs are in {out / 'episodes.partial.jsonl'}: "
              f"re-run with --out {str(out)!r} to resume", file=sys.stderr)
        raise


def _run(args: argparse.Namespace, out: Path) -> int:
    from safe_traj.analysis.safety import is_safety_campaign

    if is_safety_campaign(args.config):
        return _run_safety(args, out)
    for opt, val in (("--episodes", args.episodes), ("--controllers", args.controllers)):
        if val is not None:
            raise ConfigurationError(f"{opt} applies to safety campaigns (a [safety] table); {str(args.config)!r} has none")
    from safe_traj.analysis.campaign import load_campaign, make_specs, run_campaign

    text, camp = load_campaign(args.config)
    out.mkdir(parents=True, exist_ok=True)
    specs = make_specs(text, repr(str(args.config)), camp, args.seeds, out)
    print(f"safe-traj campaign: {len(specs)} runs on {_where(args)} -> {out}", flush=True)
    rows = run_campaign(specs, args.workers, out, progress=not args.no_progress, backend=args.backend,
                        address=args.address, max_retries=args.max_retries)
    print((out / "summary.md").read_text())
    bad = [r for r in rows if r.get("error") or (r.get("contacts_robot_moving") or 0) > 0 or (r.get("violations") or 0) > 0]
    return 1 if bad else 0


def _run_safety(args: argparse.Namespace, out: Path) -> int:
    """The safety campaign (:mod:`safe_traj.analysis.safety`): exit 1 when the first controller listed
    (the one whose safety is claimed) has a robot-moving contact, a violation or a failed episode."""
    from safe_traj.analysis.safety import load_safety_campaign, make_episodes, run_safety_campaign, select_controllers

    if args.episodes is not None and args.episodes < 1:
        raise ConfigurationError(f"--episodes must be >= 1, got {args.episodes}")
    text, cfg = load_safety_campaign(args.config)
    if args.controllers is not None:
        cfg = select_controllers(cfg, args.controllers)
    eps = make_episodes(text, repr(str(args.config)), cfg, args.episodes, base_dir=Path(args.config).resolve().parent)
    print(f"safe-traj campaign: safety, {len(eps) // len(cfg.controllers)} episodes x {len(cfg.controllers)} controllers "
          f"on {_where(args)} -> {out}", flush=True)
    summary = run_safety_campaign(eps, args.workers, out, progress=not args.no_progress, backend=args.backend,
                                  address=args.address, max_retries=args.max_retries)
    print((out / "summary.md").read_text())
    s = summary["controllers"][cfg.controllers[0]]
    return 1 if (s["contacts_robot_moving"] or s["violations"] or s["failed_episodes"]) else 0


def _where(args: argparse.Namespace) -> str:
    if args.backend == "ray":
        return f"the Ray cluster at {args.address}" if args.address else f"a local Ray instance of {args.workers} CPUs"
    return f"{args.workers} workers"
