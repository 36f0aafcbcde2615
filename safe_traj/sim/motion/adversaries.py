"""The adversaries of ``behaviour = "adversarial"``: name -> class (closed-loop motion sources within the bounds).

``cautious`` (the former ``adversarial``: slows near the robot, stops at a standoff), ``greedy``
(the admissible acceleration nearest to the links, every tick), ``lunge`` (from far, at full speed
toward the TCP), ``hider`` (waits beside the path, steps in when the arm comes near). See
:mod:`.bounded` for why none leaves the Table 1 / eq. (34)-(35) bounds.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.sim.motion.bounded import Adversary, AdversaryParams, BoundedHumanDynamics, state_in_bounds
from safe_traj.sim.motion.cautious import CautiousAdversary
from safe_traj.sim.motion.greedy import GreedyAdversary
from safe_traj.sim.motion.hider import HiderAdversary
from safe_traj.sim.motion.lunge import LungeAdversary
from safe_traj.human.limits import HumanLimits
from safe_traj.sim.scenario import ADVERSARIES
_CLASSES: dict[str, type[Adversary]] = {"cautious": CautiousAdversary, "greedy": GreedyAdversary,
                                        "lunge": LungeAdversary, "hider": HiderAdversary}


def make_adversary(name: str, params: AdversaryParams, limits: HumanLimits, dt: float, rng: np.random.Generator,
                   **kwargs: Any) -> Adversary:
    """Build the adversary ``name`` (:data:`ADVERSARIES`); raises ConfigurationError naming the choices."""
    cls = _CLASSES.get(name)
    if cls is None:
        raise ConfigurationError(f"unknown adversary {name!r}: must be one of {', '.join(ADVERSARIES)}")
    return cls(params, limits, dt, rng, **kwargs)


__all__ = ["ADVERSARIES", "Adversary", "AdversaryParams", "BoundedHumanDynamics", "CautiousAdversary",
           "GreedyAdversary", "HiderAdversary", "LungeAdversary", "make_adversary", "state_in_bounds"]
