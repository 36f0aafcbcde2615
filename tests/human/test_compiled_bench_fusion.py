"""`safe-traj bench fusion` reports both backends side by side, wall and thread CPU, in strict
JSON, and both backends end in the same filter state (a smoke test; no timing asserted)."""

from __future__ import annotations

import json

import pytest

from safe_traj.cli import main
from safe_traj.human.fusion import kalman_compiled


@pytest.mark.skipif(not kalman_compiled.AVAILABLE, reason="safe_traj._core is not built")
def test_bench_fusion_reports_both_backends(tmp_path):
    out = tmp_path / "f.json"
    assert main(["bench", "fusion", "--ticks", "1000", "--json", str(out)]) == 0
    res = json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"non-strict JSON constant {c}"))
    assert res["backend"] == "compiled" and res["reference"]["backend"] == "reference"
    for r in (res, res["reference"]):
        for key in ("update_us", "update_cpu_us", "kalman_us", "kalman_cpu_us", "ingest_us_per_frame",
                    "ingest_cpu_us_per_frame", "estimate_us", "tick_us", "fusion_tick_us", "fusion_tick_cpu_us"):
            assert {"median", "p99"} <= set(r[key])
        assert r["ticks"] == 1000
    # same frames, kernels equal to ~1e-16 per step: the tracks agree to far below a micrometre
    # (rounding differences reach thresholds such as the saturation's now and then)
    assert res["backends_final_state_max_diff"] < 1e-6
