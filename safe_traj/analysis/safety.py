"""The safety campaign: many short episodes with randomised people, every controller, one summary.

``safe-traj campaign experiments/safety.toml --out DIR --episodes N --workers K``. The file is a
scenario TOML (the cell, the task, the sensing, ...) plus a ``[safety]`` table:

``[safety]`` ``controllers`` (names of ``[controller].name``; every episode runs with each of them,
paired: same person, same seed), ``predictor``, ``episodes`` (default 1000), ``seed`` (of the
draws), ``duration_s`` (simulated seconds of an adversarial episode), ``scripted_duration_s`` (of a
scripted one, long enough for the whole cycle: productivity). ``[safety.draw."BEHAVIOUR"]`` (one
table per behaviour, e.g. ``"adversarial:greedy"``, ``"scripted:reach"``): ``weight`` (relative
frequency), and ranges ``[lo, hi]`` drawn uniformly per episode: ``distance_m`` (start distance from
the robot base), ``bearing_deg`` (direction of the start seen from the base, 0 = +x, the worker
side), ``heading_offset_deg`` (heading relative to facing the base), ``speed_mps`` (initial walking
speed), ``t_start_s``, ``stature_m``, ``trigger_m`` (hider), ``standoff_m`` (cautious). Scripted
behaviours are placed on the worker side (``distance_m`` along +x, ``bearing_deg`` as a lateral offset
angle) so that their script stays valid.

Episode ``i`` draws its person from ``SeedSequence([seed, i])`` and runs with seed ``seed + i``
(which also jitters the person and drives the adversary's sampling and the sensor noise), so an
episode is a pure function of (file, i) and can be re-run alone (``DIR/episodes.jsonl`` holds every
episode's person, seed and metrics). Outputs: ``DIR/episodes.jsonl``, ``DIR/summary.json`` (per
controller: :data:`SUMMARY_KEYS`) and ``DIR/summary.md`` (one table, plus a per-behaviour breakdown).
"""

from __future__ import annotations

import io
import json
import math
import os
import time
import tomllib
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from safe_traj.errors import ConfigurationError, SafeTrajError
from safe_traj.sim.scenario import (
    ADVERSARIES, CONTROLLERS, PREDICTORS, SCRIPTED_VARIANTS, HumanConfig, Scenario, parse_scenario,
    resolve_relative_paths,
)

#: per-controller keys of summary.json
SUMMARY_KEYS: tuple[str, ...] = (
    "episodes", "failed_episodes", "contacts_robot_moving", "episodes_with_robot_moving_contact",
    "contacts_robot_at_rest", "contacts_joint_moving", "violations", "brake_ticks", "unverified_stops", "unproved_stops",
    "stop_overrides", "human_out_of_bounds_ticks", "min_true_distance_moving_m", "pieces_placed_mean", "pieces_total",
    "cycle_time_mean_s", "completed_fraction", "stopped_within_0p5m_adversarial", "stopped_within_0p5m_scripted",
)
_RANGE_KEYS = ("distance_m", "bearing_deg", "heading_offset_deg", "speed_mps", "t_start_s", "stature_m",
               "trigger_m", "standoff_m")
_DEFAULT_RANGES: dict[str, tuple[float, float]] = {
    "distance_m": (1.0, 2.0), "bearing_deg": (-120.0, 120.0), "heading_offset_deg": (-20.0, 20.0),
    "speed_mps": (0.0, 0.0), "t_start_s": (0.0, 0.5), "stature_m": (1.6, 1.9), "trigger_m": (0.6, 0.6),
    "standoff_m": (0.05, 0.05),
}
_LIMITS: dict[str, tuple[float, float]] = {
    "distance_m": (0.3, 10.0), "bearing_deg": (-360.0, 360.0), "heading_offset_deg": (-180.0, 180.0),
    "speed_mps": (0.0, 0.8), "t_start_s": (0.0, 600.0), "stature_m": (1.4, 2.1), "trigger_m": (0.01, 5.0),
    "standoff_m": (0.0, 1.0),
}


@dataclass(frozen=True)
class SafetyConfig:
    """The validated ``[safety]`` table (module docstring)."""

    controllers: tuple[str, ...]
    predictor: str
    episodes: int
    seed: int
    duration_s: float
    scripted_duration_s: float
    draws: tuple[tuple[str, float, dict[str, tuple[float, float]]], ...]  # (behaviour, weight, ranges)


@dataclass(frozen=True)
class Episode:
    """One episode with one controller: everything :func:`run_episode` needs (JSON-serialisable)."""

    index: int
    controller: str
    seed: int
    behaviour: str
    human: dict[str, Any]
    duration_s: float
    scenario_toml: str
    source: str
    predictor: str
    #: the campaign file's folder: relative ``[robot]``/``[predictor].preset`` files resolve against it
    base_dir: str = ""


def _strip_safety(text: str) -> str:
    """The TOML text without ``[safety]`` and its sub-tables (kept verbatim otherwise)."""
    lines, skip = [], False
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("["):
            head = s.lstrip("[").split("]")[0].strip()
            skip = head == "safety" or head.startswith("safety.")
        if not skip:
            lines.append(line)
    return "\n".join(lines) + "\n"


def is_safety_campaign(path: str | Path) -> bool:
    """Whether ``path`` is a TOML file with a ``[safety]`` table (false when unreadable: the caller reports)."""
    try:
        return "safety" in tomllib.loads(Path(path).read_text())
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError):
        return False


def load_safety_campaign(path: str | Path) -> tuple[str, SafetyConfig]:
    """Scenario text (``[safety]`` removed) and the validated campaign; ConfigurationError names the key."""
    p = Path(path)
    src = repr(str(p))
    try:
        text = p.read_text()
    except FileNotFoundError as exc:
        raise ConfigurationError(f"campaign file not found: {src}") from exc
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise ConfigurationError(f"campaign file {src} cannot be read: {exc}") from exc
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigurationError(f"{src}: invalid TOML: {exc}") from exc
    t = raw.get("safety")
    if not isinstance(t, dict):
        raise ConfigurationError(f"{src}: [safety] must be a table")
    known = {"controllers", "predictor", "episodes", "seed", "duration_s", "scripted_duration_s", "draw"}
    unknown = sorted(set(t) - known)
    if unknown:
        raise ConfigurationError(f"{src}: [safety]: unknown key(s) {', '.join(map(repr, unknown))}")

    def num(key: str, default: float, lo: float, hi: float, integer: bool = False) -> float:
        v = t.get(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
            raise ConfigurationError(f"{src}: [safety].{key}: must be {'an integer' if integer else 'a number'}, got {v!r}")
        if not (math.isfinite(float(v)) and lo <= v <= hi):
            raise ConfigurationError(f"{src}: [safety].{key}: must be within [{lo:g}, {hi:g}], got {v!r}")
        return v

    ctrls = _check_controllers(t.get("controllers", list(CONTROLLERS)), f"{src}: [safety].controllers")
    pred = t.get("predictor", "ragaglia")
    if pred not in PREDICTORS:
        raise ConfigurationError(f"{src}: [safety].predictor: must be one of {', '.join(PREDICTORS)}; got {pred!r}")
    draws = []
    dt_ = t.get("draw", {})
    if not isinstance(dt_, dict) or not dt_:
        raise ConfigurationError(f"{src}: [safety.draw.\"BEHAVIOUR\"]: at least one behaviour table is required")
    for beh, d in dt_.items():
        name, _, variant = beh.partition(":")
        ok = ((name == "adversarial" and variant in ADVERSARIES) or (name == "scripted" and variant in SCRIPTED_VARIANTS)
              or beh == "throw")  # issue 14: beyond the preset on purpose (safe_traj/sim/motion/throw.py)
        if not ok:
            raise ConfigurationError(f"{src}: [safety.draw.{beh!r}]: behaviour must be adversarial:{{{','.join(ADVERSARIES)}}}, "
                                     f"scripted:{{{','.join(SCRIPTED_VARIANTS)}}} or throw")
        if not isinstance(d, dict):
            raise ConfigurationError(f"{src}: [safety.draw.{beh!r}] must be a table")
        bad = sorted(set(d) - set(_RANGE_KEYS) - {"weight"})
        if bad:
            raise ConfigurationError(f"{src}: [safety.draw.{beh!r}]: unknown key(s) {', '.join(map(repr, bad))}")
        w = d.get("weight", 1.0)
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not 0 < w < 1e6:
            raise ConfigurationError(f"{src}: [safety.draw.{beh!r}].weight: must be > 0, got {w!r}")
        ranges = {}
        for k in _RANGE_KEYS:
            r = d.get(k, list(_DEFAULT_RANGES[k]))
            lo_, hi_ = _LIMITS[k]
            if (not isinstance(r, list) or len(r) != 2 or any(isinstance(x, bool) or not isinstance(x, (int, float)) for x in r)
                    or not lo_ <= r[0] <= r[1] <= hi_):
                raise ConfigurationError(f"{src}: [safety.draw.{beh!r}].{k}: must be [lo, hi] with {lo_:g} <= lo <= hi <= {hi_:g}, "
                                         f"got {r!r}")
            ranges[k] = (float(r[0]), float(r[1]))
        draws.append((beh, float(w), ranges))
    cfg = SafetyConfig(controllers=tuple(ctrls), predictor=pred,
                       episodes=int(num("episodes", 1000, 1, 10_000_000, integer=True)),
                       seed=int(num("seed", 0, 0, 2**31 - 1, integer=True)),
                       duration_s=float(num("duration_s", 4.0, 0.1, 3600.0)),
                       scripted_duration_s=float(num("scripted_duration_s", 20.0, 0.1, 3600.0)),
                       draws=tuple(draws))
    scen = _strip_safety(text)
    parse_scenario(scen, src)  # one-line error before any worker starts
    return scen, cfg


def _check_controllers(names: Any, where: str) -> list[str]:
    """A non-empty list of distinct controller names; ConfigurationError at ``where`` otherwise."""
    if not isinstance(names, list) or not names or any(c not in CONTROLLERS for c in names) or len(set(names)) != len(names):
        raise ConfigurationError(f"{where}: must be distinct names among {', '.join(CONTROLLERS)}; got {names!r}")
    return names


def select_controllers(cfg: SafetyConfig, names: str) -> SafetyConfig:
    """``--controllers A,B``: the campaign with only these controllers (the first is the claimed one).
    ConfigurationError names a bad or repeated name and lists the valid ones."""
    sel = _check_controllers([c.strip() for c in names.split(",") if c.strip()], "--controllers")
    return replace(cfg, controllers=tuple(sel))


def draw_human(cfg: SafetyConfig, index: int) -> tuple[str, HumanConfig]:
    """The person of episode ``index``: a behaviour by weight and its ranges, from ``SeedSequence([seed, index])``."""
    rng = np.random.default_rng(np.random.SeedSequence([cfg.seed, index]))
    w = np.array([d[1] for d in cfg.draws])
    beh, _, R = cfg.draws[int(rng.choice(len(cfg.draws), p=w / w.sum()))]
    u = {k: float(rng.uniform(*R[k])) for k in _RANGE_KEYS}
    name, _, variant = beh.partition(":")
    if name == "throw":
        # bent over the table, throwing an arm toward the robot: start near the table front, lateral offset
        x = float(np.clip(u["distance_m"], 1.0, 1.3))
        y = float(np.clip(x * math.tan(math.radians(np.clip(u["bearing_deg"], -30, 30))), -0.4, 0.4))
        h = HumanConfig(behaviour="throw", start=(x, y), heading_deg=180.0 + u["heading_offset_deg"],
                        t_start_s=u["t_start_s"], stature_m=u["stature_m"])
    elif name == "scripted":
        # the scripts walk in along -x to the table: start on the worker side, lateral offset from the bearing
        x = max(u["distance_m"], 1.45)
        y = float(np.clip(x * math.tan(math.radians(np.clip(u["bearing_deg"], -30, 30))), -0.6, 0.6))
        h = HumanConfig(behaviour="scripted", variant=variant, start=(x, y), heading_deg=180.0 + u["heading_offset_deg"],
                        t_start_s=u["t_start_s"], stature_m=u["stature_m"])
    else:
        b = math.radians(u["bearing_deg"])
        x, y = u["distance_m"] * math.cos(b), u["distance_m"] * math.sin(b)
        heading = math.degrees(math.atan2(-y, -x)) + u["heading_offset_deg"]
        h = HumanConfig(behaviour="adversarial", adversary=variant, start=(x, y), heading_deg=heading,
                        t_start_s=u["t_start_s"], stature_m=u["stature_m"], speed_mps=u["speed_mps"],
                        trigger_m=u["trigger_m"], standoff_m=u["standoff_m"])
    return beh, h


def make_episodes(scenario_toml: str, source: str, cfg: SafetyConfig, episodes: int | None = None,
                  base_dir: str | Path = "") -> list[Episode]:
    """Every episode x every controller (paired: the same person and seed for each controller)."""
    n = cfg.episodes if episodes is None else int(episodes)
    out = []
    for i in range(n):
        beh, h = draw_human(cfg, i)
        dur = cfg.scripted_duration_s if beh.startswith("scripted") else cfg.duration_s
        for c in cfg.controllers:
            out.append(Episode(i, c, cfg.seed + i, beh, asdict(h), dur, scenario_toml, source, cfg.predictor,
                               str(base_dir)))
    return out


#: metrics copied into each episode record
_EPISODE_METRICS = ("pieces_placed", "pieces_total", "completed", "cycle_time_s", "stopped_fraction",
                    "stopped_within_0p5m_fraction", "stopped_within_0p5m_body_at_arm_fraction", "min_true_distance_m", "min_true_distance_moving_m", "contacts",
                    "contacts_robot_moving", "contacts_robot_at_rest", "contacts_joint_moving", "violations",
                    "brake_ticks", "unverified_stops", "unproved_stops", "stop_overrides", "shield_overrides",
                    "human_out_of_bounds_ticks", "first_robot_moving_contact", "simulated_s", "partial",
                    # issue 14: the out-of-bounds monitor and fallback (safe_traj.sim.metrics.OobDelayLog)
                    "oob_detections", "oob_fallback_ticks", "oob_onsets", "oob_onsets_undetected",
                    "oob_detection_delay_ticks", "oob_detection_delay_after_estimate_ticks",
                    "oob_uncontained_ticks", "oob_uncontained_after_detection_ticks")


def episode_scenario(ep: Episode) -> Scenario:
    """The scenario of one episode: the campaign's, with its controller, predictor and drawn person,
    relative files resolved against the campaign file's folder (``ep.base_dir``)."""
    sc = parse_scenario(ep.scenario_toml, ep.source).with_overrides(controller=ep.controller, predictor=ep.predictor)
    if ep.base_dir:
        sc = resolve_relative_paths(sc, ep.base_dir)
    h = dict(ep.human)
    for k in ("start", "translation", "reach_offset_rad"):
        if k in h:
            h[k] = tuple(h[k])
    return replace(sc, humans=(HumanConfig(**h),))


def run_episode(ep: Episode) -> dict[str, Any]:
    """Run one episode (in any process); errors are reported in the record, never raised."""
    from safe_traj.sim.loop import run_simulation

    rec: dict[str, Any] = {"episode": ep.index, "controller": ep.controller, "seed": ep.seed, "behaviour": ep.behaviour,
                           "human": ep.human, "error": ""}
    t0 = time.perf_counter()
    try:
        m = run_simulation(episode_scenario(ep), ep.seed, None, max_duration_s=ep.duration_s).metrics
    except (SafeTrajError, ValueError, RuntimeError, ArithmeticError, LookupError) as exc:
        rec["error"] = f"{type(exc).__name__}: {exc}"  # one failing episode is reported in the table, never lost
        return rec
    for k in _EPISODE_METRICS:
        rec[k] = m.get(k)
    rec["wall_s"] = time.perf_counter() - t0
    return rec


def run_safety_campaign(episodes: Sequence[Episode], workers: int, out_dir: Path, progress: bool = True,
                        backend: str = "local", address: str | None = None, max_retries: int = 3) -> dict[str, Any]:
    """Run every episode on ``workers`` processes (``backend="local"``) or as Ray tasks (``"ray"``,
    :mod:`safe_traj.analysis.executors`); write episodes.jsonl, summary.json, summary.md. Episodes
    already finished in ``out_dir/episodes.partial.jsonl`` (an interrupted campaign) are not run again;
    an episode whose worker died is a failed record."""
    from safe_traj.analysis.executors import PARTIAL_LOG, iter_results, read_log, task_key

    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    step = max(1, len(episodes) // 50)

    def tick(n: int) -> None:
        if progress and (n % step == 0 or n == len(episodes)):
            el = time.perf_counter() - t0
            print(f"safe-traj campaign: {n}/{len(episodes)} runs, {el:.0f} s", flush=True)

    from safe_traj.atomic_file import write_text_atomic
    from safe_traj.sim.metrics import jsonable

    partial = out_dir / PARTIAL_LOG  # every finished run, as it finishes (an interrupted campaign resumes from it)
    done_before = read_log(partial)
    keys = [task_key(e) for e in episodes]
    recs: list[dict[str, Any]] = [done_before[k] for k in keys if k in done_before]
    todo = [(e, k) for e, k in zip(episodes, keys) if k not in done_before]
    if recs and progress:
        print(f"safe-traj campaign: resuming, {len(recs)} of {len(episodes)} runs already in {partial}", flush=True)
    with partial.open("a") as log:
        for i, r, err in iter_results(run_episode, [e for e, _ in todo], workers, backend, address, max_retries):
            e = todo[i][0]
            if r is None:
                r = {"episode": e.index, "controller": e.controller, "seed": e.seed, "behaviour": e.behaviour,
                     "human": e.human, "error": err}
            r = jsonable(r)
            recs.append(r)
            log.write(json.dumps({"key": todo[i][1], "record": r}) + "\n")
            log.flush()
            tick(len(recs))
    wall = time.perf_counter() - t0
    recs.sort(key=lambda r: (r["episode"], r["controller"]))

    write_text_atomic(out_dir / "episodes.jsonl", "".join(json.dumps(jsonable(r)) + "\n" for r in recs))
    if not any(r.get("error") for r in recs):
        partial.unlink(missing_ok=True)  # complete: episodes.jsonl holds everything
    controllers = list(dict.fromkeys(e.controller for e in episodes))
    summary = {"wall_s": wall, "workers": workers, "runs": len(recs),
               "episodes_per_controller": len(episodes) // max(len(controllers), 1),
               "controllers": {c: summarise(r for r in recs if r["controller"] == c) for c in controllers},
               "by_behaviour": {c: {b: summarise(r for r in recs if r["controller"] == c and r["behaviour"] == b)
                                    for b in sorted({r["behaviour"] for r in recs})} for c in controllers}}
    write_text_atomic(out_dir / "summary.json", json.dumps(jsonable(summary), indent=2) + "\n")
    write_text_atomic(out_dir / "summary.md", summary_markdown(summary))
    return summary


def _mean(xs: list[Any]) -> float | None:
    v = [float(x) for x in xs if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(float(x))]
    return sum(v) / len(v) if v else None


def summarise(records: Any) -> dict[str, Any]:
    """Per-controller aggregate (:data:`SUMMARY_KEYS`): counts summed over episodes, the worst distance
    while moving, productivity on scripted episodes, stopped-near fractions by kind."""
    rs = list(records)
    ok = [r for r in rs if not r.get("error")]

    def total(k: str) -> int | None:
        vals = [r.get(k) for r in ok]
        if ok and all(v is None for v in vals):
            return None  # the controller does not report it
        return int(sum(int(v or 0) for v in vals))

    mins = [r["min_true_distance_moving_m"] for r in ok if isinstance(r.get("min_true_distance_moving_m"), (int, float))]
    scripted = [r for r in ok if str(r.get("behaviour", "")).startswith("scripted")]
    adv = [r for r in ok if str(r.get("behaviour", "")).startswith("adversarial")]
    return {
        "episodes": len(rs), "failed_episodes": len(rs) - len(ok),
        "contacts_robot_moving": total("contacts_robot_moving"),
        "episodes_with_robot_moving_contact": sum(1 for r in ok if (r.get("contacts_robot_moving") or 0) > 0),
        "contacts_robot_at_rest": total("contacts_robot_at_rest"),
        "contacts_joint_moving": total("contacts_joint_moving"),
        "violations": total("violations"), "brake_ticks": total("brake_ticks"),
        "unverified_stops": total("unverified_stops"), "unproved_stops": total("unproved_stops"),
        "stop_overrides": total("stop_overrides"),
        "human_out_of_bounds_ticks": total("human_out_of_bounds_ticks"),
        "min_true_distance_moving_m": min(mins) if mins else None,
        "pieces_placed_mean": _mean([r.get("pieces_placed") for r in scripted]),
        "pieces_total": _mean([r.get("pieces_total") for r in scripted]),
        "cycle_time_mean_s": _mean([r.get("cycle_time_s") for r in scripted if r.get("completed")]),
        "completed_fraction": _mean([float(bool(r.get("completed"))) for r in scripted]),
        "stopped_within_0p5m_adversarial": _mean([r.get("stopped_within_0p5m_fraction") for r in adv]),
        "stopped_within_0p5m_scripted": _mean([r.get("stopped_within_0p5m_fraction") for r in scripted]),
        # of the adversaries' stopped-near time: the part with the true body within 0.1 m of the arm
        "stopped_within_0p5m_body_at_arm_adversarial": _mean([r.get("stopped_within_0p5m_body_at_arm_fraction")
                                                               for r in adv]),
        "first_robot_moving_contacts": [{"episode": r["episode"], "seed": r["seed"], "behaviour": r["behaviour"],
                                         "contact": r.get("first_robot_moving_contact")}
                                        for r in ok if (r.get("contacts_robot_moving") or 0) > 0][:10],
        "errors": sorted({r["error"] for r in rs if r.get("error")})[:5],
    }


def _f(x: Any, fmt: str, scale: float = 1.0) -> str:
    if x is None:
        return "n/a"
    return format(x, fmt) if fmt == "d" else format(x * scale, fmt)


def summary_markdown(summary: dict[str, Any]) -> str:
    """One table of the controllers (safety first, then productivity) and a per-behaviour breakdown."""
    b = io.StringIO()
    n = summary.get("episodes_per_controller")
    b.write(f"# Safety campaign: {n} episodes per controller, {summary.get('runs')} runs, "
            f"{summary.get('wall_s', 0):.0f} s wall on {summary.get('workers')} workers\n\n")
    b.write("Contacts are ticks with the true body touching a robot capsule; *robot moving* = some link point in "
            "contact approaching the body (> 1 mm/s), *at rest* = a person walking into a robot at rest "
            "(ISO/TS 15066 allows it). Productivity on the scripted episodes; *stopped near* = fraction of time "
            "stopped while the occupancy is within 0.5 m; *of which body at the arm* = the part of it with the true "
            "body within 0.1 m of a robot capsule.\n\n")
    b.write("| controller | episodes | robot-moving contacts | at-rest contacts | violations | brake ticks "
            "| unproved / unverified stops | out-of-bounds ticks | worst true distance moving [m] | pieces | cycle time [s] "
            "| stopped near, adversaries [%] (of which body at the arm) | stopped near, scripted [%] | failed |\n")
    b.write("|---|" + "---|" * 13 + "\n")
    for c, s in summary["controllers"].items():
        b.write(f"| {c} | {s['episodes']} | {_f(s['contacts_robot_moving'], 'd')} ({s['episodes_with_robot_moving_contact']} ep.) "
                f"| {_f(s['contacts_robot_at_rest'], 'd')} | {_f(s['violations'], 'd')} | {_f(s['brake_ticks'], 'd')} "
                f"| {_f(s.get('unproved_stops'), 'd')} / {_f(s['unverified_stops'], 'd')} | {_f(s['human_out_of_bounds_ticks'], 'd')} "
                f"| {_f(s['min_true_distance_moving_m'], '.3f')} "
                f"| {_f(s['pieces_placed_mean'], '.2f')} / {_f(s['pieces_total'], '.0f')} | {_f(s['cycle_time_mean_s'], '.2f')} "
                f"| {_f(s['stopped_within_0p5m_adversarial'], '.1f', 100)} ({_f(s.get('stopped_within_0p5m_body_at_arm_adversarial'), '.1f', 100)}) "
                f"| {_f(s['stopped_within_0p5m_scripted'], '.1f', 100)} "
                f"| {s['failed_episodes']} |\n")
    b.write("\n## By behaviour\n\n| controller | behaviour | episodes | robot-moving contacts | at-rest contacts "
            "| violations | worst true distance moving [m] | stopped near [%] |\n|---|---|---|---|---|---|---|---|\n")
    for c, per in summary.get("by_behaviour", {}).items():
        for beh, s in per.items():
            near = s["stopped_within_0p5m_adversarial"] if beh.startswith("adversarial") else s["stopped_within_0p5m_scripted"]
            b.write(f"| {c} | {beh} | {s['episodes']} | {_f(s['contacts_robot_moving'], 'd')} | {_f(s['contacts_robot_at_rest'], 'd')} "
                    f"| {_f(s['violations'], 'd')} | {_f(s['min_true_distance_moving_m'], '.3f')} | {_f(near, '.1f', 100)} |\n")
    for c, s in summary["controllers"].items():
        for fc in s.get("first_robot_moving_contacts", []):
            b.write(f"\nrobot-moving contact: {c}, episode {fc['episode']} (seed {fc['seed']}, {fc['behaviour']}): {fc['contact']}\n")
        for e in s.get("errors", []):
            b.write(f"\nerror ({c}): {e}\n")
    return b.getvalue()


def default_workers() -> int:
    return max(1, os.cpu_count() or 1)
