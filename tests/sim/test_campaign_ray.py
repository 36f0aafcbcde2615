"""The Ray backend on a local 2-CPU Ray instance: the same seeds give the same tables as the local
process pool (safety and grid campaigns), run files come back to the driver, and a task whose worker
dies is retried, then reported as a failed run. Skipped when Ray is not installed."""

from __future__ import annotations

import csv
import os
from dataclasses import replace
from pathlib import Path

import pytest

ray = pytest.importorskip("ray")

import safe_traj.analysis.campaign as grid  # noqa: E402
import safe_traj.analysis.safety as safety  # noqa: E402
from safe_traj.analysis.executors import iter_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
SAFETY = ROOT / "experiments" / "safety.toml"


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"PYTHONPATH": os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)}})
    yield ray
    ray.shutdown()


def test_safety_campaign_same_tables_on_both_backends(local_ray, tmp_path: Path) -> None:
    text, cfg = safety.load_safety_campaign(SAFETY)
    cfg = replace(cfg, controllers=cfg.controllers[:2], duration_s=0.3, scripted_duration_s=0.3)
    eps = safety.make_episodes(text, str(SAFETY), cfg, 2)
    a = safety.run_safety_campaign(eps, 2, tmp_path / "local", progress=False)
    b = safety.run_safety_campaign(eps, 2, tmp_path / "ray", progress=False, backend="ray")
    assert a["runs"] == b["runs"] == 4
    assert a["controllers"] == b["controllers"] and a["by_behaviour"] == b["by_behaviour"]
    assert all(s["failed_episodes"] == 0 for s in b["controllers"].values())
    md = [(tmp_path / d / "summary.md").read_text().splitlines()[1:] for d in ("local", "ray")]  # line 0: wall time
    assert md[0] == md[1]


def _table(out: Path) -> list[dict]:
    with (out / "results.csv").open() as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        for k in ("tick_ms_median", "tick_ms_p99", "run_dir"):  # timers and the output folder differ
            r.pop(k)
    return rows


def test_grid_campaign_same_table_and_run_files_come_back(local_ray, tmp_path: Path) -> None:
    cfg = tmp_path / "c.toml"
    cfg.write_text("[campaign]\ncontrollers = ['qp', 'scaling']\nbehaviours = ['scripted']\npredictors = ['vel']\n"
                   "duration_s = 0.2\n")
    text, camp = grid.load_campaign(cfg)
    files = {}
    for be in ("local", "ray"):
        out = tmp_path / be
        rows = grid.run_campaign(grid.make_specs(text, "c", camp, 1, out), 2, out, progress=False, backend=be)
        assert len(rows) == 2 and not any(r["error"] for r in rows)
        files[be] = sorted(str(p.relative_to(out)) for p in (out / "runs").rglob("*") if p.is_file())
    assert _table(tmp_path / "local") == _table(tmp_path / "ray")
    assert files["ray"] == files["local"] and any(f.endswith("metrics.json") for f in files["ray"])


def test_a_dead_ray_worker_is_retried_then_reported(local_ray, tmp_path: Path) -> None:
    # nested functions: pickled by value (the workers cannot import this test module)
    def die_first_time(marker: str) -> str:
        if not os.path.exists(marker):
            Path(marker).write_text("died once")
            os._exit(3)  # the worker process dies
        return "ok"

    def always_die(_: str) -> str:
        os._exit(3)

    got = list(iter_results(die_first_time, [str(tmp_path / "m")], 2, backend="ray", max_retries=2))
    assert got == [(0, "ok", "")]  # retried after the crash
    got = list(iter_results(always_die, ["x"], 2, backend="ray", max_retries=1))
    assert len(got) == 1 and got[0][1] is None and "failed after 1 retries" in got[0][2]
