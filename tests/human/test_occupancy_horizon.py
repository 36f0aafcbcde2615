"""occupancy_horizon: the occupancy interval covers the person from the estimate's time until the
robot can have stopped after the last tick that uses the prediction (issue 12: latency once)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from safe_traj.errors import InputError
from safe_traj.human.occupancy.base import occupancy_horizon


def _needed_cover(t_p: float, period: float, dt: float, braking: float) -> float:
    """Independent: walk the control ticks after a prediction at t_p (the loop's rule: the next
    prediction runs at the first tick with t - t_p >= period) and return the latest time any of
    them needs covered: its tick end t_k + dt plus the braking time."""
    k0 = round(t_p / dt)
    k = k0
    latest = -math.inf
    while True:
        t = k * dt
        if k > k0 and t - t_p >= period - 1e-9:
            return latest
        latest = max(latest, t + dt + braking)
        k += 1


@settings(max_examples=60, deadline=None)
@given(period=st.floats(0.004, 0.1), braking=st.floats(0.0, 1.0), age=st.floats(0.0, 0.2), k0=st.integers(0, 1000))
def test_horizon_covers_every_tick_until_the_next_prediction(period, braking, age, k0):
    dt = 0.004
    t_p = k0 * dt
    t_e = t_p - age
    t_b = age + occupancy_horizon(braking, period, dt)
    need = _needed_cover(t_p, period, dt, braking)
    assert t_e + t_b >= need - 1e-9
    assert t_e + t_b <= need + 1e-9  # and no more: the latency is not counted twice


def test_latency_counted_once_default_numbers():
    # T_s = 0.377 s, 50 Hz prediction, 4 ms tick: 0.397 s after the estimate's age
    assert occupancy_horizon(0.377, 0.02, 0.004) == pytest.approx(0.397)


@pytest.mark.parametrize("args", [(-0.1, 0.02, 0.004), (0.3, float("nan"), 0.004), (0.3, 0.02, 0.0)])
def test_bad_input_raises(args):
    with pytest.raises(InputError):
        occupancy_horizon(*args)
