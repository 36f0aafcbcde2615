"""CLI: bad input is one line on stderr and exit code 2; the run and campaign commands work."""

from __future__ import annotations

import csv
import json

import pytest

from safe_traj.cli import main


@pytest.mark.parametrize("content, needle", [
    (None, "not found"),
    ("[run\nx=", "invalid TOML"),
    ("[controller]\nnmae = 'qp'\n", "nmae"),
    ("[controller]\nbraking_time = 99.0\n", "[controller].braking_time"),
    ("[[human]]\nbehaviour = 'dancing'\n", "[human.0].behaviour"),
])
def test_run_bad_config_is_one_line_exit_2(tmp_path, capsys, content, needle):
    f = tmp_path / "s.toml"
    if content is not None:
        f.write_text(content)
    code = main(["run", "--config", str(f), "--out", str(tmp_path / "out"), "--no-plots"])
    err = capsys.readouterr().err.strip()
    assert code == 2
    assert len(err.splitlines()) == 1 and needle in err and "Traceback" not in err


def test_view_and_campaign_bad_input(tmp_path, capsys):
    assert main(["view", str(tmp_path / "missing")]) == 2
    assert "not found" in capsys.readouterr().err
    f = tmp_path / "c.toml"
    f.write_text("[campaign]\ncontrollers = ['qp', 'magic']\n")
    assert main(["campaign", str(f), "--seeds", "1"]) == 2
    assert "magic" in capsys.readouterr().err
    assert main(["campaign", str(f), "--seeds", "0"]) == 2


def test_run_writes_a_run_folder(tmp_path, capsys):
    out = tmp_path / "run"
    code = main(["run", "--sensing", "truth", "--predictor", "vel", "--duration", "0.3", "--out", str(out), "--no-plots"])
    assert code == 0
    m = json.loads((out / "metrics.json").read_text())
    assert m["predictor"] == "vel" and m["partial"] is False and m["ticks"] == 75
    assert "pieces placed" in capsys.readouterr().out


def test_campaign_collects_one_table(tmp_path):
    f = tmp_path / "c.toml"
    f.write_text("[sensing]\nmode = 'truth'\n[predictor]\nname = 'vel'\n"
                 "[campaign]\ncontrollers = ['qp', 'scaling']\nbehaviours = ['scripted']\npredictors = ['vel']\nduration_s = 0.2\n")
    code = main(["campaign", str(f), "--seeds", "1", "--workers", "2", "--out", str(tmp_path / "c"), "--no-progress"])
    assert code == 0
    with open(tmp_path / "c" / "results.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(r["controller"] for r in rows) == ["qp", "scaling"]
    assert all(r["error"] == "" for r in rows)
    md = (tmp_path / "c" / "summary.md").read_text()
    assert "| qp |" in md and "| scaling |" in md
    assert list((tmp_path / "c").glob("compare_*.png"))


def test_print_config_is_the_embedded_default(tmp_path, capsys):
    assert main(["run", "--print-config"]) == 0
    text = capsys.readouterr().out
    from safe_traj.sim.scenario import default_scenario, parse_scenario

    assert parse_scenario(text).to_dict() | {"source": 0} == default_scenario().to_dict() | {"source": 0}
