"""`safe-traj bench occupancy` writes the agreed JSON keys (a smoke test; no timing asserted)."""

from __future__ import annotations

import json

from safe_traj.cli import main
from tests.human.test_recordings import smooth_motion, write_vicon


def test_bench_json_keys(tmp_path):
    rec = tmp_path / "r.csv"
    write_vicon(rec, smooth_motion(120, 100.0))
    out = tmp_path / "b.json"
    assert main(["bench", "occupancy", "--recording", str(rec), "--frames", "30", "--expensive-frames", "2",
                 "--batch-repeats", "2", "--json", str(out)]) == 0
    res = json.loads(out.read_text())
    for key in ("cartesian_single_us", "ragaglia_single_ms", "js_single_ms"):
        assert {"median", "p99"} <= set(res[key]) or "unavailable" in res[key]
    assert res["cartesian_batched_frames_per_s"] > 0
    assert res["cartesian_volumes"] == 22 and res["cartesian_vertices"] > 22
