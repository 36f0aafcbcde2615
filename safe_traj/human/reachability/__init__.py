"""Reachable sets of the human's DOFs over an ABSOLUTE interval ``[t_a, t_b]`` (s after the estimate).

- :mod:`.joint`: Ragaglia et al. Algorithm 1 (+ eq. 40, clipping to eqs. 34-35), the
  velocity-only intervals of their ref. [26], and Pereira & Althoff III-C's three interval
  models intersected;
- :mod:`.walking`: the walking base, eqs. (20)-(30) as printed (not conservative) and the
  sound displacement polygon the predictors use.
"""

from safe_traj.human.reachability.joint import (
    acceleration_bounded_intervals,
    extreme_position,
    pereira_intervals,
    velocity_bounded_intervals,
)
from safe_traj.human.reachability.walking import (
    base_displacement_polygon,
    body_velocity,
    heading_interval,
    paper_base_set,
    velocity_interval,
)

__all__ = [
    "acceleration_bounded_intervals", "extreme_position", "pereira_intervals", "velocity_bounded_intervals",
    "base_displacement_polygon", "body_velocity", "heading_interval", "paper_base_set", "velocity_interval",
]
