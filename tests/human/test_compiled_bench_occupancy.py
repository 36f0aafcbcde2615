"""`safe-traj bench occupancy` reports both Cartesian backends side by side, wall and thread CPU,
in strict JSON (a smoke test of the keys; no timing asserted)."""

from __future__ import annotations

import json

import pytest

from safe_traj.cli import main
from safe_traj.human.occupancy.cartesian import COMPILED_AVAILABLE
from tests.human.test_recordings import smooth_motion, write_vicon


@pytest.mark.skipif(not COMPILED_AVAILABLE, reason="safe_traj._core is not built")
def test_bench_reports_both_backends(tmp_path):
    rec = tmp_path / "r.csv"
    write_vicon(rec, smooth_motion(120, 100.0))
    out = tmp_path / "b.json"
    assert main(["bench", "occupancy", "--recording", str(rec), "--frames", "30", "--expensive-frames", "2",
                 "--batch-repeats", "2", "--json", str(out)]) == 0
    text = out.read_text()
    res = json.loads(text, parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert res["backend"] == "compiled" and res["reference"]["backend"] == "reference"
    for r in (res, res["reference"]):
        for key in ("cartesian_single_us", "cartesian_single_cpu_us", "cartesian_single_arrays_us",
                    "cartesian_single_arrays_cpu_us", "acc_single_us", "iso_single_cpu_us"):
            assert {"median", "p99"} <= set(r[key]) and r[key]["n"] == 30
        assert r["cartesian_batched_frames_per_s"] > 0 and r["cartesian_batched_cpu_frames_per_s"] > 0
        assert r["cartesian_volumes"] == 22
    assert res["cartesian_vertices"] == res["reference"]["cartesian_vertices"]
