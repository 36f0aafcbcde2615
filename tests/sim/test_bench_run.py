"""`safe-traj bench run --json F`: per-tick stage costs of the simulator (keys, strict JSON, the stages
adding up to the tick; no timing assertions)."""

from __future__ import annotations

import json
import math

import pytest

from safe_traj.cli import main
from safe_traj.sim.truth import default_backend


def _strict(text: str):
    def bad(c):
        raise ValueError(f"non-strict JSON constant {c}")
    return json.loads(text, parse_constant=bad)


def test_bench_run_json_reports_the_stages(tmp_path, capsys):
    out = tmp_path / "run.json"
    checks = "compiled,reference" if default_backend() == "compiled" else "reference"
    assert main(["bench", "run", "--duration", "0.2", "--checks", checks, "--json", str(out)]) == 0
    data = _strict(out.read_text())
    assert data["benchmark"] == "run" and set(data["runs"]) == set(checks.split(","))
    for b, r in data["runs"].items():
        assert r["checks_backend"] == b and r["ticks"] == 50
        assert r["simulated_s"] == pytest.approx(0.2)
        assert set(r["stages"]) == {"truth", "sensing", "occupancy", "controller", "bookkeeping"}
        for s in r["stages"].values():
            for k in ("wall_ms", "cpu_ms"):
                assert {"median", "p99", "max"} <= set(s[k]) and all(math.isfinite(s[k][x]) for x in ("median", "max"))
        # the stages partition the tick: their totals add up to the ticks' total
        tot = sum(s["total_wall_s"] for s in r["stages"].values())
        assert tot == pytest.approx(r["tick_wall_ms"]["mean"] * r["ticks"] / 1e3, rel=1e-9)
        assert tot <= r["loop_wall_s"] + 1e-9
        assert r["metrics"]["ticks"] == 50 and r["metrics"]["violations"] == 0
    runs = list(data["runs"].values())
    if len(runs) == 2:  # both backends of the checks give the same run
        assert runs[0]["metrics"] == runs[1]["metrics"]
    assert "real time" in capsys.readouterr().out
