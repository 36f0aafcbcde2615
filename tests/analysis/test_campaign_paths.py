"""Grid campaigns: relative file names resolve against the campaign file's folder, ``robots``,
and the predicted-volume diagnostic (analysis/campaign.py)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import safe_traj.analysis.campaign as grid
from safe_traj.errors import ConfigurationError
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.occupancy.measure import union_volume

CAMPAIGN = """\
[predictor]
preset = "p.toml"

[[human]]
behaviour = "scripted"
file = "recordings/walk.csv"

[campaign]
controllers = ["qp"]
behaviours = ["none"]
predictors = ["ragaglia"]
duration_s = 0.05
"""


@pytest.fixture()
def campaign_elsewhere(tmp_path: Path, monkeypatch) -> Path:
    """A campaign folder with its own preset; the working folder holds a broken file of the same
    name, so resolving against the working folder fails loudly."""
    camp = tmp_path / "camp"
    camp.mkdir()
    (camp / "c.toml").write_text(CAMPAIGN)
    (camp / "p.toml").write_text("")  # a valid, empty preset: every predictor's defaults
    work = tmp_path / "work"
    work.mkdir()
    (work / "p.toml").write_text("this is [[[ not TOML")
    monkeypatch.chdir(work)
    return camp


def test_relative_preset_and_replay_file_resolve_against_the_campaign_folder(campaign_elsewhere: Path, tmp_path: Path) -> None:
    camp = campaign_elsewhere
    text, cfg = grid.load_campaign(Path("..") / "camp" / "c.toml")  # the campaign named relative to the cwd
    specs = grid.make_specs(text, "c", cfg, 1, tmp_path / "out")
    sc = grid.spec_scenario(specs[0])
    assert sc.predictor.preset == str((camp / "p.toml").resolve())
    base = grid.spec_scenario(grid.make_specs(text, "c", {**cfg, "behaviours": ["scripted"]}, 1, tmp_path / "o2")[0])
    assert base.humans[0].file == str((camp / "recordings" / "walk.csv").resolve())
    row = grid.execute(specs[0])
    assert row["error"] == ""
    m = json.loads((Path(specs[0].out_dir) / "metrics.json").read_text())
    assert m["predictor_preset"] == str((camp / "p.toml").resolve())


def test_robots_multiply_the_runs_and_replace_the_robot(tmp_path: Path) -> None:
    f = tmp_path / "c.toml"
    f.write_text("[campaign]\ncontrollers = ['qp']\nbehaviours = ['none']\npredictors = ['ragaglia']\n"
                 "robots = ['irb140', 'ur5']\n")
    text, cfg = grid.load_campaign(f)
    specs = grid.make_specs(text, "c", cfg, 2, tmp_path / "out")
    assert [(s.robot, s.seed) for s in specs] == [("irb140", 0), ("irb140", 1), ("ur5", 0), ("ur5", 1)]
    assert len({s.out_dir for s in specs}) == 4
    assert grid.spec_scenario(specs[2]).robot.name == "ur5"
    f.write_text("[campaign]\nrobots = ['kuka']\n")
    with pytest.raises(ConfigurationError, match="robots.*'kuka'"):
        grid.load_campaign(f)


def test_swept_hull_volume_closed_forms() -> None:
    r, a = 0.3, 1.0
    cube = np.array([[i, j, k] for i in (0, a) for j in (0, a) for k in (0, a)], float)
    assert grid.swept_hull_volume(cube, r) == pytest.approx(a**3 + 6 * a * a * r + 3 * math.pi * a * r * r
                                                            + 4 / 3 * math.pi * r**3, rel=1e-12)
    square = cube[cube[:, 2] == 0]
    assert grid.swept_hull_volume(square, r) == pytest.approx(2 * a * a * r + 4 * a * math.pi * r * r / 2
                                                              + 4 / 3 * math.pi * r**3, rel=1e-12)
    seg = np.array([[0, 0, 0], [0.5, 0, 0], [1.0, 0, 0], [1.0, 0, 0]], float)
    assert grid.swept_hull_volume(seg, r) == pytest.approx(math.pi * r * r + 4 / 3 * math.pi * r**3, rel=1e-12)
    assert grid.swept_hull_volume(np.zeros((3, 3)), r) == pytest.approx(4 / 3 * math.pi * r**3)


@pytest.mark.parametrize("seed", range(3))
def test_swept_hull_volume_matches_an_independent_monte_carlo_estimate(seed: int) -> None:
    rng = np.random.default_rng(seed)
    V = rng.normal(size=(int(rng.integers(4, 12)), 3)) * [0.3, 0.2, 0.5]
    r = float(rng.uniform(0.05, 0.25))
    est = union_volume([SweptVolume(V, r)], n_samples=200_000, confidence=0.999, rng=seed)
    assert abs(grid.swept_hull_volume(V, r) - est.volume) <= est.half_width


def test_mean_occupancy_volume_of_a_volumes_file(tmp_path: Path) -> None:
    f = tmp_path / "volumes.json"
    ball = {"vertices": [[0.0, 0.0, 0.0]], "radius": 0.5}
    f.write_text(json.dumps({"snapshots": [{"t": 0.0, "volumes": [ball, ball]}, {"t": 0.1, "volumes": []}]}))
    assert grid.mean_occupancy_volume(f) == pytest.approx(4 / 3 * math.pi * 0.125)  # (2 balls + nothing) / 2
    assert grid.mean_occupancy_volume(tmp_path / "missing.json") is None
