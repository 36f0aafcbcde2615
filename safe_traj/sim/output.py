"""The run folder: ``config.json``, ``metrics.json``, ``ticks.csv``, ``volumes.json`` (see
:mod:`safe_traj.sim.metrics` for their contents), written atomically."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Sequence

import numpy as np

from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.model import RobotModel
from safe_traj.sim import metrics as M
from safe_traj.sim.path import PickAndPlacePath
from safe_traj.sim.records import BOOLEAN_COLUMNS
from safe_traj.sim.scenario import Scenario


def volume_json(v: SweptVolume) -> dict[str, Any]:
    """A volume as JSON (vertices rounded to 0.1 mm, radius to 10 µm)."""
    return {"part": v.part, "model": v.model, "group": v.group, "radius": round(float(v.radius), 5),
            "vertices": np.round(v.vertices, 4).tolist()}


def tick_columns(header: Sequence[str], rows: Sequence[Sequence[Any]]) -> dict[str, np.ndarray]:
    """The ticks as one array per column (``status`` left out, booleans as int)."""
    cols = {h: np.array([r[j] for r in rows]) for j, h in enumerate(header) if h != "status"}
    for key in BOOLEAN_COLUMNS:
        if key in cols:
            cols[key] = cols[key].astype(int)
    return cols


def write_start(out: Path, scenario: Scenario, seed: int, base_meta: dict[str, Any]) -> None:
    """Create the folder, the scenario's ``config.json`` and a ``metrics.json`` marked partial."""
    out.mkdir(parents=True, exist_ok=True)
    M.write_json_atomic(out / "config.json", {"seed": seed, "scenario": scenario.to_dict()})
    M.write_json_atomic(out / "metrics.json", {**base_meta, "partial": True})


def write_run(out: Path, scenario: Scenario, model: RobotModel, path: PickAndPlacePath, header: Sequence[str],
              rows: Sequence[Sequence[Any]], snapshots: list[dict[str, Any]], max_dev_snapshot: dict[str, Any] | None,
              metrics: dict[str, Any]) -> None:
    """Write ``ticks.csv``, ``volumes.json`` and the final ``metrics.json``."""
    M.write_csv_atomic(out / "ticks.csv", header, rows)
    mds = None
    if max_dev_snapshot is not None:
        mds = {**max_dev_snapshot, "volumes": [volume_json(x) for x in max_dev_snapshot["volumes"]]}
    M.write_json_atomic(out / "volumes.json", {"dt": scenario.run.dt, "record_every": scenario.run.record_every,
                                               "snapshots": snapshots, "max_deviation": mds,
                                               "path": {"waypoints": path.waypoints.tolist(), "duration": path.duration},
                                               "cell": scenario.to_dict()["cell"],
                                               "capsules": {"names": list(model.capsule_names),
                                                            "radii": model.capsule_radii.tolist()}})
    M.write_json_atomic(out / "metrics.json", metrics)
