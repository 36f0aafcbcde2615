"""Run one pick-and-place experiment and write its run folder (metrics.json, ticks.csv, plots).

With no arguments: the embedded default scenario (the IRB 140 cell of Ragaglia et al. section 6,
one scripted worker, depth sensors + Kalman fusion, the QP of eq. 66 with the Ragaglia
occupancy), one cycle, written to ``./runs/<timestamp>/``. Exit code 0 when the run had no
contact with a moving robot (a person walking into a robot at rest is allowed, ISO/TS 15066) and
no constraint violation, 1 otherwise, 2 on bad input.
"""

from __future__ import annotations

import argparse
import datetime as _dt
import sys
from dataclasses import replace
from pathlib import Path

from safe_traj.errors import ConfigurationError
from safe_traj.validation import check_integer, check_positive
from safe_traj.robot.presets import ROBOT_NAMES
from safe_traj.sim.scenario import ADVERSARIES, BEHAVIOURS, CONTROLLERS, PREDICTORS, SCRIPTED_VARIANTS, SENSING_MODES, RobotConfig


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", metavar="FILE", help="scenario TOML (default: the embedded scenario)")
    parser.add_argument("--controller", choices=CONTROLLERS, help="override [controller].name")
    parser.add_argument("--predictor", choices=PREDICTORS,
                        help="override [predictor].name ('combined' = per-link tightest of every model)")
    parser.add_argument("--preset", metavar="FILE",
                        help="override [predictor].preset: a preset TOML written by `safe-traj fit` (or pereira2017, "
                             "iso13855) parameterising every predictor and the human limits")
    parser.add_argument("--behaviour", metavar="NAME",
                        help=f"override every worker's behaviour: {', '.join(BEHAVIOURS)} "
                             f"(scripted:{{{','.join(SCRIPTED_VARIANTS)}}}, adversarial:{{{','.join(ADVERSARIES)}}}; "
                             "plain 'adversarial' is adversarial:cautious)")
    parser.add_argument("--sensing", choices=SENSING_MODES, help="override [sensing].mode")
    parser.add_argument("--robot", choices=ROBOT_NAMES, help="override [robot] with a preset (ur5, panda: example-robot-data)")
    parser.add_argument("--seed", type=int, default=0, help="random seed: the person's start, heading, timing, speeds and script parameters "
                             "([human] jitter = true), the adversary's sampling and the sensor noise; "
                             "a run is a pure function of config and seed")
    parser.add_argument("--duration", type=float, metavar="S", help="cap the simulated time (s)")
    parser.add_argument("--out", metavar="DIR", help="run folder (default ./runs/<timestamp>)")
    parser.add_argument("--no-plots", action="store_true", help="do not write the PNG plots")
    parser.add_argument("--view", action="store_true", help="show the run live in meshcat (opens a local server)")
    parser.add_argument("--print-config", action="store_true",
                        help="print the embedded default scenario TOML (a starting point for --config) and exit")


def build_scenario(args: argparse.Namespace):
    from safe_traj.sim.scenario import load_scenario

    sc = load_scenario(args.config)
    sc = sc.with_overrides(controller=args.controller, predictor=args.predictor, behaviour=args.behaviour)
    if getattr(args, "sensing", None):
        sc = replace(sc, sensing=replace(sc.sensing, mode=args.sensing))
    if getattr(args, "robot", None):
        sc = replace(sc, robot=RobotConfig(name=args.robot))
    preset = getattr(args, "preset", None)
    if preset is not None:
        if preset not in ("pereira2017", "iso13855"):
            preset = str(Path(preset).resolve())
        sc = replace(sc, predictor=replace(sc.predictor, preset=preset))
    if sc.predictor.preset is not None:  # a missing or bad preset: one line naming the file, before any output
        from safe_traj.sim.occupancy import load_predictor_preset

        load_predictor_preset(sc.predictor.preset)
    return sc


def run(args: argparse.Namespace) -> int:
    if getattr(args, "print_config", False):
        from safe_traj.sim.scenario import DEFAULT_SCENARIO_TOML

        print(DEFAULT_SCENARIO_TOML, end="")
        return 0
    check_integer("", "--seed", args.seed, minimum=0)
    if args.duration is not None:
        check_positive("", "--duration", args.duration, allow_inf=True, unit="s")
    sc = build_scenario(args)
    out = Path(args.out) if args.out else Path("runs") / _dt.datetime.now().strftime("%Y%m%d-%H%M%S-%f")
    if out.exists() and not out.is_dir():
        raise ConfigurationError(f"--out {str(out)!r} is an existing file, not a run folder")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # a parent is a file, no permission, ...
        raise ConfigurationError(f"--out {str(out)!r}: cannot create the run folder ({exc.strerror or exc})") from exc
    from safe_traj.sim.loop import run_simulation

    observer = None
    if args.view:
        from safe_traj.viewer import LiveViewer

        observer = LiveViewer(sc)
        print(f"safe-traj run: meshcat at {observer.url}", file=sys.stderr)
    print(f"safe-traj run: {sc.controller.name} / {sc.predictor.name} / {sc.behaviour_label()} / "
          f"sensing {sc.sensing.mode} / seed {args.seed}"
          + (f" / preset {sc.predictor.preset}" if sc.predictor.preset else "") + f" -> {out}")
    import signal

    def _term(_sig, _frame):  # a terminated run still writes its files, marked partial
        raise KeyboardInterrupt

    try:
        signal.signal(signal.SIGTERM, _term)
    except ValueError:  # not in the main thread
        pass
    res = run_simulation(sc, args.seed, out, observer=observer, max_duration_s=args.duration,
                         progress=sys.stderr.isatty())
    m = res.metrics
    if not args.no_plots:
        from safe_traj.analysis.plots import plot_run

        plot_run(out)
    for line in summary_lines(m):
        print("  " + line)
    return 0 if (m["contacts_robot_moving"] == 0 and m["violations"] == 0) else 1


def _f(x: object, fmt: str) -> str:
    return "n/a" if x is None else format(x, fmt)


def summary_lines(m: dict) -> list[str]:
    pct = lambda x: "n/a" if x is None else f"{100 * x:.1f} %"  # noqa: E731
    return [
        f"pieces placed          {m['pieces_placed']} / {m['pieces_total']}"
        f"   cycle time {_f(m['cycle_time_s'], '.2f')} s   simulated {m['simulated_s']:.2f} s",
        f"stopped                {pct(m['stopped_fraction'])} of the time, "
        f"{pct(m['stopped_within_0p5m_fraction'])} while the occupancy is within 0.5 m",
        f"path deviation         max {_f(m['path_deviation_max_m'], '.3f')} m, mean {_f(m['path_deviation_mean_m'], '.4f')} m",
        f"true min distance      {_f(m['min_true_distance_m'], '.3f')} m (robot capsules to the true body)"
        f"   violations {m['violations']}",
        f"contacts               robot moving {m['contacts_robot_moving']}   robot at rest {m['contacts_robot_at_rest']} ticks"
        f"   (true min distance while moving {_f(m.get('min_true_distance_moving_m'), '.3f')} m)",
        f"brakes / QP failures   {m['brake_ticks']} / {m['qp_failures']}   QP retries {m['qp_retries']}"
        f"   stop overrides {m.get('stop_overrides', 0)}   unproved stops {m.get('unproved_stops', 0)}",
        f"human out of bounds    {m['human_out_of_bounds_ticks']} ticks   untracked {m['untracked_human_ticks']} ticks",
        f"controller tick        median {_f(m['tick_ms']['median'], '.2f')} ms, p99 {_f(m['tick_ms']['p99'], '.2f')} ms"
        f"   occupancy p99 {_f(m['occupancy_ms']['p99'], '.1f')} ms",
        f"partial                {m['partial']}",
    ]
