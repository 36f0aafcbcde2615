"""The default scene (issue 13): the worker reaches into the robot's path, within Table 1."""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from safe_traj.human.limits import HumanLimits
from safe_traj.sim.motion.keyframe import scripted_motion
from safe_traj.sim.scenario import default_scenario, load_scenario

ROOT = Path(__file__).resolve().parents[2]


def _dist_to_polyline(w: np.ndarray, x: np.ndarray) -> float:
    best = np.inf
    for a, b in zip(w[:-1], w[1:]):
        ab = b - a
        t = np.clip(np.dot(x - a, ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0)
        best = min(best, float(np.linalg.norm(x - (a + t * ab))))
    return best


def test_experiments_default_toml_is_the_embedded_default() -> None:
    sc = load_scenario(ROOT / "experiments" / "default.toml")
    assert replace(sc, source="") == replace(default_scenario(), source="")


@pytest.mark.parametrize("seed", range(5))
def test_default_worker_reaches_into_the_shared_area_for_every_seed(seed: int) -> None:
    sc = default_scenario()
    (h,) = sc.humans
    assert (h.behaviour, h.variant) == ("scripted", "reach_in")
    hj = h.jittered(np.random.default_rng(seed))
    m = scripted_motion(hj, HumanLimits.ragaglia2018(), "[human.0]")  # raises if outside Table 1
    w = sc.task_path().waypoints
    ts = np.linspace(0.0, m.duration, 400)
    wrist = np.array([m.points(t)[5] for t in ts])
    # the start is well away from the path, the reach brings the wrist over it (a straight-line
    # distance to the TCP polyline, independent of the robot model; the wrist stays above the robot's
    # forearm, which runs ~0.3-0.4 m above the TCP)
    assert _dist_to_polyline(w, wrist[0]) > 0.85
    d = [_dist_to_polyline(w, x) for x in wrist]
    assert min(d) < 0.65
    # over the robot's working area: horizontally near the rack -> box line (x = 0.5 m, y = -0.38..0.38 m)
    flat = np.c_[wrist[:, :2], np.zeros(len(wrist))]
    horiz = min(_dist_to_polyline(np.array([[0.5, -0.38, 0.0], [0.5, 0.38, 0.0]]), x) for x in flat)
    assert horiz < 0.15
    # the worker never stands inside the table (the hip stays out of its footprint; the leaning thorax,
    # r = 0.15 m from the hip at ~0.93 m, passes above its top at 0.72 m)
    hip = np.array([m.points(t)[2] for t in ts])
    table = sc.cell.table
    lo = np.asarray(table.center[:2]) - 0.5 * np.asarray(table.size[:2])
    hi = np.asarray(table.center[:2]) + 0.5 * np.asarray(table.size[:2])
    assert not np.any(np.all((hip[:, :2] > lo) & (hip[:, :2] < hi), axis=1))
    assert hip[:, 2].min() - 0.15 > table.top


@pytest.mark.slow
def test_default_run_deviates_around_the_worker_and_places_every_piece(tmp_path: Path) -> None:
    from safe_traj.sim.loop import run_simulation

    m = run_simulation(default_scenario(), 0, tmp_path / "run").metrics
    assert m["pieces_placed"] == m["pieces_total"] == 2
    assert m["contacts_robot_moving"] == 0 and m["violations"] == 0 and m["human_out_of_bounds_ticks"] == 0
    assert m["path_deviation_max_m"] > 0.1  # evades around the worker (paper: 0.221 m)


@pytest.mark.parametrize("name", ["predictors.toml", "robots.toml"])
def test_table_campaigns_run_the_default_scene(name: str) -> None:
    """experiments/predictors.toml and robots.toml: the default scenario and its worker."""
    import safe_traj.analysis.campaign as grid

    text, camp = grid.load_campaign(ROOT / "experiments" / name)
    spec = grid.make_specs(text, name, camp, 1, Path("/nonexistent"))[0]
    sc = grid.spec_scenario(spec)
    default = default_scenario().with_overrides(controller=spec.controller, predictor=spec.predictor,
                                                behaviour=spec.behaviour)
    assert replace(sc, source="", robot=default.robot) == replace(default, source="")
