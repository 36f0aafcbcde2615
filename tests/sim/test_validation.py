"""safe_traj.validation: one message format, the offending value named, the right bounds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from safe_traj.errors import ConfigurationError, InputError
from safe_traj.geometry.volume import SweptVolume
from safe_traj.sim.path import PickAndPlacePath
from safe_traj.validation import check_integer, check_positive


@pytest.mark.parametrize("bad", [0.0, -1.0, math.nan, math.inf, "x", None])
def test_check_positive_rejects_and_names_the_field(bad):
    with pytest.raises(ConfigurationError, match=r"^Owner\.speed must be finite and > 0 m/s, got "):
        check_positive("Owner", "speed", bad, unit="m/s")


def test_check_positive_bounds():
    assert check_positive("o", "n", 0.0, allow_zero=True) == 0.0
    assert check_positive("o", "n", math.inf, allow_inf=True) == math.inf
    assert check_positive("o", "n", np.float64(2.5)) == 2.5
    with pytest.raises(InputError, match=r"^o\.n must be >= 0, got -1"):
        check_positive("o", "n", -1, allow_zero=True, allow_inf=True, error=InputError)


@pytest.mark.parametrize("bad", [0, -3, 1.0, True, "2"])
def test_check_integer_rejects(bad):
    with pytest.raises(ConfigurationError, match=r"^--seeds must be an integer >= 1, got "):
        check_integer("", "--seeds", bad, minimum=1)
    assert check_integer("", "--seeds", np.int64(3), minimum=1) == 3


def test_users_report_through_it():
    with pytest.raises(ConfigurationError, match=r"PickAndPlacePath\.max_speed must be finite and > 0 m/s, got 0\.0"):
        PickAndPlacePath(np.array([[0.5, 0, 0.3], [0.6, 0, 0.3]]), max_speed=0.0)
    with pytest.raises(InputError, match=r"SweptVolume .*\.radius must be finite and >= 0 m, got -0\.1"):
        SweptVolume(np.zeros((1, 3)), -0.1)
