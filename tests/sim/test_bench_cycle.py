"""`safe-traj bench cycle --json F`: the keys are there and the file is strict JSON (no timing assertions)."""

from __future__ import annotations

import json
import math

from safe_traj.cli import main

STATS = {"median", "p99", "max"}


def _strict(text: str):
    def bad(c):
        raise ValueError(f"non-strict JSON constant {c}")
    return json.loads(text, parse_constant=bad)


def test_bench_cycle_json_has_both_modes_and_parses_strictly(tmp_path, capsys):
    out = tmp_path / "cycle.json"
    assert main(["bench", "cycle", "--duration", "0.1", "--json", str(out)]) == 0
    data = _strict(out.read_text())
    assert data["benchmark"] == "cycle"
    for mode in ("truth", "fusion"):
        r = data[mode]
        assert r["sensing_mode"] == mode
        n = r["ticks"]
        assert n == 25  # 0.1 s at 4 ms
        for key in ("cycle_cpu_ms", "cycle_wall_ms"):
            assert STATS <= set(r[key]) and all(isinstance(r[key][s], float) and math.isfinite(r[key][s]) for s in STATS)
            assert r[key]["median"] <= r[key]["p99"] <= r[key]["max"]
        assert isinstance(r["ticks_over_4ms_cpu"], int) and 0 <= r["ticks_over_4ms_cpu"] <= n
        assert set(r["stages_cpu_ms"]) == {"sensing", "occupancy", "controller"}
        for s in r["stages_cpu_ms"].values():
            assert STATS <= set(s) and s["max"] >= 0.0
        # the cycle is the sum of its stages, tick by tick: its max cannot exceed the stages' maxima summed
        assert r["cycle_cpu_ms"]["max"] <= sum(s["max"] for s in r["stages_cpu_ms"].values()) + 1e-9
    assert "cycle" in capsys.readouterr().out


def test_bench_cycle_rejects_a_bad_duration(capsys):
    assert main(["bench", "cycle", "--duration", "0"]) == 2
    assert "--duration" in capsys.readouterr().err
