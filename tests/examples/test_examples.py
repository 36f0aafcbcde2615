"""Every script in examples/ runs (small sizes), so the examples a user copies never rot."""

from __future__ import annotations

import runpy
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _load(name: str) -> dict:
    return runpy.run_path(str(EXAMPLES / name), run_name="example_under_test")


def test_every_example_is_tested():
    assert {p.name for p in EXAMPLES.glob("*.py")} == {
        "step_controller.py", "ur5_capsules.py", "predict_occupancy.py", "campaign_pandas.py"}
    assert (EXAMPLES / "../safe_traj/py.typed").resolve().is_file()


def test_step_controller_past_a_moving_obstacle():
    out = _load("step_controller.py")["main"](ticks=400)
    assert out["ticks"] == 400 and out["min_distance_m"] >= 0.0 and out["path_time_s"] > 0.0


def test_ur5_from_example_robot_data_with_capsules():
    mod = _load("ur5_capsules.py")
    try:
        mod["example_robot_data_dir"]()
    except SystemExit:
        pytest.skip("example-robot-data is not installed")
    out = mod["main"](ticks=60)
    assert out["tcp_moved_m"] > 0.01 and out["min_distance_m"] > 0.0


@pytest.mark.parametrize("source", ["recording", "synthetic"])
def test_predict_occupancy_and_draw(tmp_path, source):
    mod = _load("predict_occupancy.py")
    rec = mod["DEFAULT"] if source == "recording" else tmp_path / "missing.csv"
    if source == "recording" and not rec.is_file():
        pytest.skip("../shared/data/hrc-mocap not available")
    png = tmp_path / "occ.png"
    out = mod["main"](rec, frame=50, horizon=0.2, out=png)
    assert png.stat().st_size > 1000 and out["volumes"] == 8 and out["inside_fraction"] == 1.0


def test_campaign_from_python_loads_with_pandas(tmp_path, monkeypatch):
    pytest.importorskip("pandas")
    monkeypatch.chdir(tmp_path)
    results = _load("campaign_pandas.py")["main"](duration=0.2, out=tmp_path / "camp", controllers=("qp", "scaling"))
    assert len(results) == 2 and set(results["controller"]) == {"qp", "scaling"}
    assert (results["error"].isna() | (results["error"] == "")).all()


def test_readme_public_api_example_runs(capsys):
    """The 30-line example of README's "Public API" section, executed as written."""
    readme = (EXAMPLES.parent / "README.md").read_text()
    section = readme[readme.index("### Public API"):]
    code = section[section.index("```python\n") + len("```python\n"):]
    code = code[:code.index("```")]
    exec(compile(code, "README.md", "exec"), {})
    out = capsys.readouterr().out.split("\n")
    lines = [line for line in out if line.strip()]
    assert lines[0].startswith("solved") and lines[-1].split()[:2] == ["0", "0"]
