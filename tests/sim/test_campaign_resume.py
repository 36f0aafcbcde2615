"""Campaign execution: an interrupted campaign resumes from OUT/episodes.partial.jsonl without
re-running finished runs (safety and grid campaigns), a dead worker is a failed run (never lost),
and --backend ray without Ray installed is a one-line error, exit 2."""

from __future__ import annotations

import csv
import json
import os
import sys
from dataclasses import replace
from pathlib import Path

import pytest

import safe_traj.analysis.campaign as grid
import safe_traj.analysis.safety as safety
from safe_traj.analysis.executors import PARTIAL_LOG, iter_results, read_log, task_key
from safe_traj.cli import main
from safe_traj.sim.metrics import jsonable

ROOT = Path(__file__).resolve().parents[2]
SAFETY = ROOT / "experiments" / "safety.toml"
GRID = ("[campaign]\ncontrollers = ['qp', 'scaling']\nbehaviours = ['scripted']\npredictors = ['vel']\n"
        "duration_s = 0.2\n")


def _tiny_safety(n: int = 3):
    text, cfg = safety.load_safety_campaign(SAFETY)
    cfg = replace(cfg, controllers=cfg.controllers[:1], duration_s=0.3, scripted_duration_s=0.3)
    return safety.make_episodes(text, str(SAFETY), cfg, n)


def _counting(monkeypatch, module, name):
    calls: list[object] = []
    real = getattr(module, name)

    def wrapped(task):
        calls.append(task)
        return real(task)

    monkeypatch.setattr(module, name, wrapped)
    return calls


def _records(out: Path) -> list[dict]:
    recs = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    for r in recs:
        r.pop("wall_s", None)  # a measurement, not an output of the episode
    return recs


def test_safety_campaign_resumes_without_redoing_finished_episodes(tmp_path: Path, monkeypatch) -> None:
    eps = _tiny_safety(3)
    full = tmp_path / "full"
    s_full = safety.run_safety_campaign(eps, 1, full, progress=False)
    assert not (full / PARTIAL_LOG).exists()  # complete: the log is gone, episodes.jsonl holds everything
    done = [json.loads(x) for x in (full / "episodes.jsonl").read_text().splitlines()]

    # an interrupted campaign: the first episode finished (a marker proves it is reused, not re-run),
    # a second one failed, the last line was cut while being written
    out = tmp_path / "resumed"
    out.mkdir()
    by_index = {r["episode"]: r for r in done}
    kept = dict(by_index[eps[0].index], wall_s=-1.0)
    failed = {"episode": eps[1].index, "controller": eps[1].controller, "error": "worker process died"}
    (out / PARTIAL_LOG).write_text(json.dumps({"key": task_key(eps[0]), "record": kept}) + "\n"
                                   + json.dumps({"key": task_key(eps[1]), "record": failed}) + "\n"
                                   + '{"key": "' + task_key(eps[2])[:10])
    calls = _counting(monkeypatch, safety, "run_episode")
    s_res = safety.run_safety_campaign(eps, 1, out, progress=False)
    assert [c.index for c in calls] == [eps[1].index, eps[2].index]  # finished one skipped; failed + cut re-run
    recs = [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]
    assert next(r for r in recs if r["episode"] == eps[0].index)["wall_s"] == -1.0
    assert _records(out) == _records(full)
    assert s_res["controllers"] == s_full["controllers"] and s_res["by_behaviour"] == s_full["by_behaviour"]


def test_a_changed_task_is_not_taken_from_the_log(tmp_path: Path, monkeypatch) -> None:
    eps = _tiny_safety(1)
    rec = safety.run_episode(eps[0])
    (tmp_path / PARTIAL_LOG).write_text(json.dumps({"key": task_key(eps[0]), "record": jsonable(rec)}) + "\n")
    assert set(read_log(tmp_path / PARTIAL_LOG)) == {task_key(eps[0])}
    changed = [replace(eps[0], seed=eps[0].seed + 1)]
    assert task_key(changed[0]) != task_key(eps[0])
    calls = _counting(monkeypatch, safety, "run_episode")
    safety.run_safety_campaign(changed, 1, tmp_path, progress=False)
    assert len(calls) == 1


def _table(out: Path) -> list[dict]:
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k in ("tick_ms_median", "tick_ms_p99", "run_dir"):
            r.pop(k)
    return rows


def test_grid_campaign_resumes_without_redoing_finished_runs(tmp_path: Path, monkeypatch) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text(GRID)
    text, camp = grid.load_campaign(cfg)
    full = tmp_path / "full"
    specs = grid.make_specs(text, "c", camp, 1, full)
    grid.run_campaign(specs, 1, full, progress=False)
    assert not (full / PARTIAL_LOG).exists()

    out = tmp_path / "resumed"
    specs2 = grid.make_specs(text, "c", camp, 1, out)
    first = grid.execute(specs2[0])
    out.mkdir(exist_ok=True)
    (out / PARTIAL_LOG).write_text(json.dumps({"key": task_key(specs2[0]), "record": jsonable(first)}) + "\n")
    calls = _counting(monkeypatch, grid, "execute")
    rows = grid.run_campaign(specs2, 1, out, progress=False)
    assert [c.controller for c in calls] == [specs2[1].controller]
    assert len(rows) == 2 and _table(out) == _table(full)


def _die_on_one(x: int) -> int:
    if x == 1:
        os._exit(3)  # the worker process dies (no exception to catch)
    return x * 10


def test_a_dead_local_worker_is_a_failed_run_never_lost() -> None:
    got = list(iter_results(_die_on_one, [0, 1, 2, 3], workers=2))
    assert sorted(i for i, _, _ in got) == [0, 1, 2, 3]
    by = {i: (res, err) for i, res, err in got}
    assert by[1][0] is None and "worker process died" in by[1][1]
    for i, (res, err) in by.items():
        assert (res == i * 10 and err == "") or (res is None and err)


def test_backend_ray_without_ray_is_one_line_exit_2(tmp_path: Path, capsys, monkeypatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    cfg = tmp_path / "c.toml"
    cfg.write_text(GRID)
    assert main(["campaign", str(cfg), "--seeds", "1", "--backend", "ray", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and 'pip install "safe-traj[ray]"' in err
    assert not (tmp_path / "o").exists()  # nothing ran
    assert main(["campaign", str(cfg), "--seeds", "1", "--address", "auto", "--out", str(tmp_path / "o")]) == 2
    assert "--backend ray" in capsys.readouterr().err
