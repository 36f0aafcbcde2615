"""Shared short scenarios for the experiment tests (not a test module)."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from safe_traj.sim.scenario import Scenario, parse_scenario

DATA = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "hrc-mocap"

#: one piece, a worker already at the table reaching into the shared area from t = 0.3 s.
NEAR_WORKER = """
[run]
max_duration_s = 4.0
record_every = 50
[cell]
pieces = [[0.50, -0.38, 0.25]]
[predictor]
name = "ragaglia"
period_s = 0.04
[sensing]
mode = "truth"
latency_s = 0.02
[[human]]
behaviour = "scripted"
variant = "lean"
start = [1.10, -0.25]
heading_deg = 180.0
"""


def near_worker(**changes: str) -> Scenario:
    sc = parse_scenario(NEAR_WORKER, "<test scenario>")
    return sc.with_overrides(**changes) if changes else sc


def with_sensing(sc: Scenario, **kw: object) -> Scenario:
    return replace(sc, sensing=replace(sc.sensing, **kw))
