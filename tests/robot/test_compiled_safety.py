"""The controller's safety claims (tests/robot/test_controller.py) re-run on the compiled backend.

Each test of that module that builds its controller through ``SafeTrajectoryController`` runs
here with that name bound to the compiled controller, so the same independent checks (every
executed command satisfies every constraint of eq. 66 evaluated with all rows; the brake of
eq. 67; bad input never raises) hold for the compiled tick. The one test that monkeypatches the
numpy QP wrapper is replaced by tests/robot/test_compiled_tick.py::test_solver_failure_and_infeasibility_match.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

compiled = pytest.importorskip("safe_traj.robot.controller.compiled")
try:
    compiled.load_core()
except compiled.ConfigurationError as exc:  # pragma: no cover - the build failed
    pytest.skip(str(exc), allow_module_level=True)


def _load_reference_tests():
    path = Path(__file__).with_name("test_controller.py")
    spec = importlib.util.spec_from_file_location("_reference_controller_tests", path)
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


ref_tests = _load_reference_tests()


@pytest.fixture
def on_compiled(monkeypatch):
    monkeypatch.setattr(ref_tests, "QPController", compiled.CompiledController)
    return ref_tests


@pytest.mark.parametrize("seed", range(3))
def test_randomised_runs_satisfy_every_constraint(irb140, on_compiled, seed):
    on_compiled.test_randomised_runs_satisfy_every_constraint(irb140, seed)


def test_obstacle_in_the_path_makes_the_robot_deviate_or_stop(irb140, on_compiled):
    on_compiled.test_obstacle_in_the_path_makes_the_robot_deviate_or_stop(irb140)


def test_no_state_at_all_is_flagged_not_invented(irb140, on_compiled):
    on_compiled.test_no_state_at_all_is_flagged_not_invented(irb140)


def test_tracks_pick_and_place_reference_without_obstacles(irb140, on_compiled):
    on_compiled.test_tracks_pick_and_place_reference_without_obstacles(irb140)


@pytest.mark.parametrize(
    "case",
    ["nan_q", "nan_v", "inf_v", "short_q", "q_out_of_limits", "nan_reference", "bad_reference_shape", "not_a_rotation",
     "not_a_volume", "not_a_sequence"],
)
def test_bad_input_brakes_with_reason_and_never_raises(irb140, on_compiled, case):
    on_compiled.test_bad_input_brakes_with_reason_and_never_raises(irb140, case)


def test_degenerate_volumes_are_valid_obstacles(irb140, on_compiled):
    on_compiled.test_degenerate_volumes_are_valid_obstacles(irb140)


def test_the_controller_under_test_is_compiled(irb140, on_compiled):
    ctrl = on_compiled.QPController(irb140)
    assert isinstance(ctrl, compiled.CompiledController) and ctrl.backend == "compiled"
