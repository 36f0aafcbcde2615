"""Campaigns: controllers x behaviours x predictors x seeds, in parallel worker processes.

A campaign is a list of :class:`RunSpec` (scenario file text + overrides + seed); each run is a
pure function of its spec (:func:`execute`), so the same list can be shipped to a cluster engine
unchanged (every spec is JSON-serialisable, :meth:`RunSpec.to_dict`). Locally the specs run in a
``concurrent.futures.ProcessPoolExecutor`` (the default), or as Ray tasks (``backend="ray"``,
:mod:`safe_traj.analysis.ray_backend`: each run writes into a temporary folder on its worker and its
files come back to the driver as bytes, :func:`execute_shipped`), with a tqdm progress bar. Every
finished row is appended to ``OUT/episodes.partial.jsonl`` as it arrives; a re-run with the same
``OUT`` skips the runs already there (:mod:`safe_traj.analysis.executors`). Results are collected into
one CSV table (``results.csv``, one row per run) and a Markdown summary (``summary.md``) that
compares the controllers (means over seeds, per behaviour and predictor).

Campaign TOML: a scenario file (every scenario key) plus an optional ``[campaign]`` table with
``controllers``, ``behaviours``, ``predictors``, ``robots`` (lists of names; ``robots`` replaces the
scenario's ``[robot]`` by the presets of :mod:`safe_traj.robot.presets`) and ``duration_s``. Relative
file names in the scenario (``[predictor].preset``, ``[human].file``, ``[robot]`` ``urdf`` / ``links``)
are resolved against the campaign file's folder, as ``safe-traj run --config`` resolves them against
the scenario file's (:func:`~safe_traj.sim.scenario.resolve_relative_paths`).

Each row also carries ``occupancy_volume_mean_m3``, the mean over the recorded snapshots of the summed
predicted volumes (:func:`swept_hull_volume`, overlaps counted twice): the number that shows why a
predictor stops the robot, read from the run's ``volumes.json``.
"""

from __future__ import annotations

import io
import itertools
import json
import math
import os
import tempfile
import time
import tomllib
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np
from scipy.spatial import ConvexHull

from safe_traj.analysis.executors import PARTIAL_LOG, iter_results, read_log, task_key
from safe_traj.analysis.plots import plot_comparison
from safe_traj.atomic_file import write_text_atomic
from safe_traj.errors import ConfigurationError, SafeTrajError
from safe_traj.sim.loop import run_simulation
from safe_traj.sim.metrics import jsonable, write_csv_atomic
from safe_traj.sim.scenario import (
    ADVERSARIES, BEHAVIOURS, CONTROLLERS, PREDICTORS, SCRIPTED_VARIANTS, RobotConfig, Scenario, parse_scenario,
    resolve_relative_paths,
)

#: columns of results.csv (scalar metrics of each run)
RESULT_COLUMNS = ("controller", "behaviour", "predictor", "robot", "seed", "pieces_placed", "pieces_total", "completed",
                  "cycle_time_s", "stopped_fraction", "stopped_within_0p5m_fraction", "path_deviation_max_m",
                  "path_deviation_mean_m", "min_true_distance_m", "contacts_robot_moving", "contacts_robot_at_rest", "contacts",
                  "violations", "brake_ticks", "unverified_stops",
                  "qp_failures", "shield_overrides", "human_out_of_bounds_ticks", "occupancy_volume_mean_m3",
                  "tick_ms_median", "tick_ms_p99", "partial", "error", "run_dir")


@dataclass(frozen=True)
class RunSpec:
    """One run: the scenario TOML text (the [campaign] table removed), overrides, seed, folder;
    ``robot``: a preset name replacing the scenario's ``[robot]`` (None: the scenario's);
    ``base_dir``: the folder relative file names in the scenario are resolved against (the
    campaign file's; None: the working folder)."""

    scenario_toml: str
    source: str
    controller: str
    behaviour: str
    predictor: str
    seed: int
    out_dir: str | None
    duration_s: float | None = None
    robot: str | None = None
    base_dir: str | None = None

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def spec_scenario(spec: RunSpec) -> Scenario:
    """The scenario one spec runs: parsed, relative paths resolved against ``spec.base_dir``, the
    robot and the controller / predictor / behaviour overrides applied."""
    sc = parse_scenario(spec.scenario_toml, spec.source)
    if spec.base_dir is not None:
        sc = resolve_relative_paths(sc, spec.base_dir)
    if spec.robot is not None:
        sc = replace(sc, robot=RobotConfig(name=spec.robot))
    return sc.with_overrides(controller=spec.controller, predictor=spec.predictor, behaviour=spec.behaviour)


def execute(spec: RunSpec) -> dict[str, Any]:
    """Run one spec (in any process); returns a flat result row (errors are reported, not raised)."""
    row: dict[str, Any] = {"controller": spec.controller, "behaviour": spec.behaviour, "predictor": spec.predictor,
                           "robot": spec.robot or "", "seed": spec.seed, "run_dir": spec.out_dir, "error": ""}
    wall0, cpu0 = time.perf_counter(), time.process_time()
    try:
        sc = spec_scenario(spec)
        row["robot"] = sc.robot.name
        m = run_simulation(sc, spec.seed, spec.out_dir, max_duration_s=spec.duration_s).metrics
    except SafeTrajError as exc:  # a run that cannot be built is reported; a bug still stops the campaign
        row["error"] = f"{type(exc).__name__}: {exc}"
        return row
    for k in RESULT_COLUMNS:
        if k in m and k != "robot":
            row[k] = m[k]
    row["tick_ms_median"] = m["tick_ms"]["median"]
    row["tick_ms_p99"] = m["tick_ms"]["p99"]
    if spec.out_dir is not None:
        row["occupancy_volume_mean_m3"] = mean_occupancy_volume(Path(spec.out_dir) / "volumes.json")
    # measurements, not outputs of the spec: in the summary's timing line, not in results.csv
    row["run_wall_s"], row["run_cpu_s"] = time.perf_counter() - wall0, time.process_time() - cpu0
    return row


def swept_hull_volume(vertices: np.ndarray, radius: float) -> float:
    """Exact volume (m³) of ``conv(vertices) ⊕ B(radius)`` by Steiner's formula for a convex body K:
    ``V(K ⊕ rB) = V + S r + M r² + 4/3 π r³`` with ``M = Σ_edges l_e α_e / 2`` (α_e: the angle between
    the normals of the two faces at edge e); a segment (``π r² L``) and a planar polygon (``2 A r +
    P π r² / 2``) are the degenerate cases. Coplanar hull triangles meet at α = 0 and add nothing."""
    V = np.unique(np.round(np.asarray(vertices, float).reshape(-1, 3), 9), axis=0)
    r = float(radius)
    ball = 4.0 / 3.0 * math.pi * r**3
    if len(V) == 1:
        return ball
    d = V[1:] - V[0]
    rank = int(np.linalg.matrix_rank(d, tol=1e-9))
    if rank == 1:
        u = d[int(np.argmax(np.linalg.norm(d, axis=1)))]
        L = float(np.ptp(np.r_[0.0, d @ (u / np.linalg.norm(u))]))
        return math.pi * r * r * L + ball
    if rank == 2:
        c = V.mean(axis=0)
        uv = (V - c) @ np.linalg.svd(V - c)[2][:2].T
        h2 = ConvexHull(uv)  # 2-D: .volume is the area, .area the perimeter
        return 2.0 * h2.volume * r + h2.area * math.pi * r * r / 2.0 + ball
    h = ConvexHull(V)
    S, N = h.simplices, h.neighbors
    a, b = V[np.roll(S, -1, axis=1)], V[np.roll(S, -2, axis=1)]  # the edge opposite vertex j of facet i
    cosang = np.clip(np.einsum("ik,ijk->ij", h.equations[:, :3], h.equations[N, :3]), -1.0, 1.0)
    M = float(np.sum(np.linalg.norm(a - b, axis=2) * np.arccos(cosang))) / 4.0  # every edge seen twice
    return float(h.volume + h.area * r + M * r * r + ball)


def mean_occupancy_volume(volumes_json: Path) -> float | None:
    """Mean over the recorded snapshots of ``volumes_json`` (a run's ``volumes.json``) of the summed
    volumes of the predicted occupancy (m³; overlaps counted twice, so an upper bound of the union);
    None when the run wrote no snapshots."""
    try:
        snaps = json.loads(volumes_json.read_text())["snapshots"]
    except (OSError, ValueError, KeyError):
        return None
    totals = [sum(swept_hull_volume(np.asarray(v["vertices"], float), v["radius"]) for v in s["volumes"])
              for s in snaps]
    return float(np.mean(totals)) if totals else None


def example_campaign_toml() -> str:
    """The embedded example campaign (``safe-traj campaign default``): the default scenario, the
    three controllers, three worker behaviours, the Ragaglia occupancy."""
    from safe_traj.sim.scenario import DEFAULT_SCENARIO_TOML

    return DEFAULT_SCENARIO_TOML + """
[campaign]
controllers = ["qp", "scaling", "qp+shield"]
behaviours = ["scripted:reach", "scripted:lean", "adversarial"]
predictors = ["ragaglia"]
duration_s = 20.0
"""


def load_campaign(path: str | Path) -> tuple[str, dict[str, Any]]:
    """Scenario text (without [campaign]) and the campaign table, validated. ``"default"`` is the
    embedded example (:func:`example_campaign_toml`)."""
    p = Path(path)
    text_is_default = str(path) == "default" and not p.exists()
    if text_is_default:
        text = example_campaign_toml()
    else:
        try:
            text = p.read_text()
        except FileNotFoundError as exc:
            raise ConfigurationError(f"campaign file not found: {str(p)!r}") from exc
        except (IsADirectoryError, UnicodeDecodeError) as exc:
            raise ConfigurationError(f"campaign file {str(p)!r} cannot be read: {exc}") from exc
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigurationError(f"{str(p)!r}: invalid TOML: {exc}") from exc
    camp = raw.pop("campaign", {})
    if not isinstance(camp, dict):
        raise ConfigurationError(f"{str(p)!r}: [campaign] must be a table")
    unknown = set(camp) - {"controllers", "behaviours", "predictors", "robots", "duration_s"}
    if unknown:
        raise ConfigurationError(f"{str(p)!r}: [campaign]: unknown key(s) {', '.join(map(repr, sorted(unknown)))}")
    out: dict[str, Any] = {}
    for key, allowed, default in (("controllers", CONTROLLERS, list(CONTROLLERS)),
                                  ("behaviours", None, ["scripted", "adversarial"]),
                                  ("predictors", PREDICTORS, ["ragaglia"])):
        v = camp.get(key, default)
        if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
            raise ConfigurationError(f"{str(p)!r}: [campaign].{key} must be a non-empty list of names")
        for x in v:
            ok = x in allowed if allowed is not None else (
                x.partition(":")[0] in BEHAVIOURS and (not x.partition(":")[2] or x.partition(":")[2] in (
                    SCRIPTED_VARIANTS if x.partition(":")[0] == "scripted" else ADVERSARIES)))
            if not ok:
                raise ConfigurationError(f"{str(p)!r}: [campaign].{key}: unknown name {x!r}")
        out[key] = v
    from safe_traj.robot.presets import ROBOT_NAMES

    robots = camp.get("robots")
    if robots is not None:
        if not isinstance(robots, list) or not robots or not all(isinstance(x, str) for x in robots):
            raise ConfigurationError(f"{str(p)!r}: [campaign].robots must be a non-empty list of names")
        bad = [x for x in robots if x not in ROBOT_NAMES]
        if bad:
            raise ConfigurationError(f"{str(p)!r}: [campaign].robots: unknown name {bad[0]!r} (one of {', '.join(ROBOT_NAMES)})")
    out["robots"] = robots if robots is not None else [None]
    out["base_dir"] = None if text_is_default else str(p.resolve().parent)
    d = camp.get("duration_s")
    if d is not None and (isinstance(d, bool) or not isinstance(d, (int, float)) or not 0 < d <= 3600):
        raise ConfigurationError(f"{str(p)!r}: [campaign].duration_s must be within (0, 3600] s, got {d!r}")
    out["duration_s"] = None if d is None else float(d)
    # validate the scenario part now (one-line error before any worker starts)
    scen_text = _strip_campaign(text)
    parse_scenario(scen_text, repr(str(p)))
    return scen_text, out


def _strip_campaign(text: str) -> str:
    """The TOML text without the [campaign] table (kept verbatim otherwise)."""
    lines, skip = [], False
    for line in text.splitlines():
        s = line.strip()
        if s.startswith("["):
            skip = s.replace(" ", "") in ("[campaign]",)
        if not skip:
            lines.append(line)
    return "\n".join(lines) + "\n"


def make_specs(scenario_toml: str, source: str, camp: dict[str, Any], seeds: int, out_dir: Path) -> list[RunSpec]:
    specs = []
    # a predictor's behaviours next to each other: an interrupted campaign has whole rows of the table
    for rb, c, p, b, s in itertools.product(camp.get("robots", [None]), camp["controllers"], camp["predictors"],
                                            camp["behaviours"], range(seeds)):
        name = ("" if rb is None else f"{rb}__") + f"{c.replace('+', '_')}__{b.replace(':', '-')}__{p}__s{s}"
        specs.append(RunSpec(scenario_toml, source, c, b, p, s, str(out_dir / "runs" / name), camp.get("duration_s"),
                             robot=rb, base_dir=camp.get("base_dir")))
    return specs


def execute_shipped(spec: RunSpec) -> tuple[dict[str, Any], dict[str, bytes]]:
    """:func:`execute` into a temporary folder on the worker; returns the row and the run's files
    (path relative to the run folder -> bytes), so the driver can write them: no shared disk."""
    if spec.out_dir is None:
        return execute(spec), {}
    with tempfile.TemporaryDirectory(prefix="safe_traj_run_") as tmp:
        row = execute(replace(spec, out_dir=tmp))
        root = Path(tmp)
        files = {str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}
    row["run_dir"] = spec.out_dir
    return row, files


def _write_files(run_dir: str | None, files: dict[str, bytes]) -> None:
    if run_dir is None:
        return
    root = Path(run_dir)
    for rel, data in files.items():
        dest = root / rel
        dest.parent.mkdir(parents=True, exist_ok=True)
        tmp = dest.with_name(dest.name + ".part")
        tmp.write_bytes(data)
        tmp.replace(dest)


def run_campaign(specs: Sequence[RunSpec], workers: int, out_dir: Path, progress: bool = True,
                 backend: str = "local", address: str | None = None, max_retries: int = 3) -> list[dict[str, Any]]:
    """Execute specs on ``workers`` processes (``backend="local"``) or as Ray tasks (``"ray"``, a
    local instance of ``workers`` CPUs or the cluster at ``address``); write results.csv and
    summary.md into ``out_dir``. Runs already finished in ``out_dir/episodes.partial.jsonl`` (an
    interrupted campaign) are not run again; a run whose worker died is a row with an error."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    out_dir.mkdir(parents=True, exist_ok=True)
    log_path = out_dir / PARTIAL_LOG
    done = read_log(log_path)
    keys = [task_key(s) for s in specs]
    rows: list[dict[str, Any]] = [done[k] for k in keys if k in done]
    todo = [s for s, k in zip(specs, keys) if k not in done]
    todo_keys = [k for k in keys if k not in done]
    if rows and progress:
        print(f"safe-traj campaign: resuming, {len(rows)} of {len(specs)} runs already in {log_path}", flush=True)
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=len(specs), initial=len(rows), unit="run", desc="campaign")
        except ImportError:  # pragma: no cover
            bar = None
    fn = execute_shipped if backend == "ray" else execute
    with log_path.open("a") as log:
        for i, res, err in iter_results(fn, todo, workers, backend, address, max_retries):
            if backend == "ray" and res is not None:
                row, files = res
                _write_files(row.get("run_dir"), files)
            elif res is not None:
                row = res
            else:
                s = todo[i]
                row = {"controller": s.controller, "behaviour": s.behaviour, "predictor": s.predictor,
                       "seed": s.seed, "run_dir": s.out_dir, "error": err}
            row = jsonable(row)
            rows.append(row)
            log.write(json.dumps({"key": todo_keys[i], "record": row}) + "\n")
            log.flush()
            if bar:
                bar.update(1)
    if bar:
        bar.close()
    rows.sort(key=lambda r: (str(r.get("robot") or ""), r["controller"], r["behaviour"], r["predictor"], r["seed"]))
    write_csv_atomic(out_dir / "results.csv", RESULT_COLUMNS, [[r.get(k, "") for k in RESULT_COLUMNS] for r in rows])
    cpu = sum(float(r.get("run_cpu_s") or 0.0) for r in rows)
    timing = (f"{len(todo)} of {len(specs)} runs executed in {time.perf_counter() - wall0:.1f} s wall "
              f"({'Ray' if backend == 'ray' else 'local'} backend, {workers} workers); CPU of the runs (their "
              f"worker processes) {cpu:.1f} s in all, the driver's {time.process_time() - cpu0:.1f} s")
    write_text_atomic(out_dir / "summary.md", summary_markdown(rows, timing))
    plot_comparisons(rows, out_dir)
    if not any(r.get("error") for r in rows):
        log_path.unlink(missing_ok=True)  # complete: the tables hold everything
    return rows


def plot_comparisons(rows: Sequence[dict[str, Any]], out_dir: Path) -> list[Path]:
    """One side-by-side figure of the controllers per (behaviour, predictor), first seed."""
    groups: dict[tuple[str, str], list[str]] = {}
    first_seed = min((r["seed"] for r in rows), default=0)
    for r in rows:
        if r["seed"] == first_seed and not r.get("error") and r.get("run_dir"):
            groups.setdefault((r["behaviour"], r["predictor"]), []).append(r["run_dir"])
    out = []
    for (b, p), dirs in sorted(groups.items()):
        if len(dirs) >= 2:
            try:
                out.append(plot_comparison(dirs, out_dir / f"compare_{b.replace(':', '-')}_{p}.png"))
            except (SafeTrajError, OSError, ValueError):  # a run folder without usable ticks: no figure, table kept
                continue
    return out


def _mean(vals: list[Any]) -> float | None:
    v = [float(x) for x in vals if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(float(x))]
    return sum(v) / len(v) if v else None


def _fmt(rs: Sequence[dict[str, Any]], key: str, scale: float = 1.0, fmt: str = ".2f") -> str:
    m = _mean([r.get(key) for r in rs])
    return "n/a" if m is None else format(m * scale, fmt)


def overview_markdown(rows: Sequence[dict[str, Any]]) -> str:
    """One line per robot x predictor x behaviour x controller (means over seeds): the predictor x
    behaviour table of issue 13 (pieces, cycle time, stopped near, deviation, contacts, and the
    mean predicted volume that explains a robot that stops)."""
    groups: dict[tuple[str, str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((str(r.get("robot") or ""), r["predictor"], r["behaviour"], r["controller"]), []).append(r)
    buf = io.StringIO()
    buf.write("| robot | predictor | behaviour | controller | runs | pieces placed | cycle time [s] | stopped near [%] "
              "| max deviation [m] | robot-moving contacts | violations | mean predicted volume [m³] | errors |\n")
    buf.write("|---|" + "---|" * 12 + "\n")
    for (rb, p, b, c), rr in sorted(groups.items()):
        ok = [r for r in rr if not r.get("error")]
        total = _mean([r.get("pieces_total") for r in ok])
        done = bool(ok) and all(r.get("completed") in (True, "True") for r in ok)
        buf.write(f"| {rb} | {p} | {b} | {c} | {len(rr)} | {_fmt(ok, 'pieces_placed', 1, '.1f')} / "
                  f"{'n/a' if total is None else format(total, '.0f')} "
                  f"| {_fmt(ok, 'cycle_time_s', 1, '.2f') if done else 'not completed'} "
                  f"| {_fmt(ok, 'stopped_within_0p5m_fraction', 100, '.1f')} | {_fmt(ok, 'path_deviation_max_m', 1, '.3f')} "
                  f"| {sum(int(r.get('contacts_robot_moving') or 0) for r in ok)} "
                  f"| {sum(int(r.get('violations') or 0) for r in ok)} | {_fmt(ok, 'occupancy_volume_mean_m3', 1, '.2f')} "
                  f"| {len(rr) - len(ok)} |\n")
    return buf.getvalue()


def summary_markdown(rows: Sequence[dict[str, Any]], timing: str | None = None) -> str:
    """Markdown tables comparing the controllers (means over seeds) per behaviour and predictor
    (and robot, when the campaign has ``robots``), after an overview line per combination."""
    buf = io.StringIO()
    buf.write("# Campaign summary\n\n")
    if timing:
        buf.write(timing + "\n\n")
    buf.write("Means over seeds. *stopped near* = fraction of time the robot is stopped while the predicted "
              "occupancy is within 0.5 m (Ragaglia et al. report 86.44 % for scaling vs 30.06 % for the QP). "
              "*mean predicted volume* = the summed volumes of the predicted occupancy, mean over the recorded "
              "snapshots (overlaps counted twice). *cycle time* is shown when every run completed.\n\n")
    buf.write("## Overview\n\n" + overview_markdown(rows) + "\n")
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((str(r.get("robot") or ""), r["behaviour"], r["predictor"]), []).append(r)
    for (rb, b, p), rs in sorted(groups.items()):
        buf.write(f"## {f'robot `{rb}`, ' if rb else ''}behaviour `{b}`, predictor `{p}`\n\n")
        buf.write("| controller | runs | pieces placed | cycle time [s] | stopped [%] | stopped near [%] | max deviation [m] "
                  "| min true distance [m] | robot-moving contacts | at-rest contacts | violations | shield overrides | tick p99 [ms] | errors |\n")
        buf.write("|---|" + "---|" * 13 + "\n")
        by_c: dict[str, list[dict[str, Any]]] = {}
        for r in rs:
            by_c.setdefault(r["controller"], []).append(r)
        for c in sorted(by_c):
            rr = by_c[c]
            ok = [r for r in rr if not r.get("error")]

            def f(key: str, scale: float = 1.0, fmt: str = ".2f") -> str:
                m = _mean([r.get(key) for r in ok])
                return "n/a" if m is None else format(m * scale, fmt)

            mins = [r.get("min_true_distance_m") for r in ok if isinstance(r.get("min_true_distance_m"), (int, float))]
            buf.write(f"| {c} | {len(rr)} | {f('pieces_placed')} | {f('cycle_time_s')} | {f('stopped_fraction', 100, '.1f')} "
                      f"| {f('stopped_within_0p5m_fraction', 100, '.1f')} | {f('path_deviation_max_m', 1, '.3f')} "
                      f"| {min(mins) if mins else float('nan'):.3f} | {sum(int(r.get('contacts_robot_moving') or 0) for r in ok)} "
                      f"| {sum(int(r.get('contacts_robot_at_rest') or 0) for r in ok)} "
                      f"| {sum(int(r.get('violations') or 0) for r in ok)} | {f('shield_overrides', 1, '.0f')} "
                      f"| {f('tick_ms_p99')} | {len(rr) - len(ok)} |\n")
        buf.write("\n")
    return buf.getvalue()


def default_workers() -> int:
    return max(1, (os.cpu_count() or 2) - 0)
