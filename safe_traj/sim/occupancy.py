"""The occupancy stage of the loop: the predicted human occupancy handed to the controller.

Every ``predictor.period_s`` the predictor(s) compute, from the latest estimate of every person,
the union over ``[0, age + H]`` with ``H = T_s + latency + period + Δt`` (times after the
estimate; ``age = t - t_est``): it encloses the person from now until the robot can have
stopped, for every tick until the next prediction. A person whose track is lost keeps being
predicted from the last estimate with the growing age (sound under the model's bounds).

The result is a :class:`~safe_traj.geometry.occupancy.TimedOccupancy` over ``[0, H]`` from the
prediction tick: the union above as ``volumes`` and ``n_slices`` time slices
``[age + e_i, age + e_{i+1}]`` with ``e_i = i H / n_slices`` (each predicted over its own
interval, so each encloses the person over that slice; the union is unchanged). Between
predictions the occupancy is aged by the elapsed time.
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, Callable, Sequence

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.geometry.occupancy import TimedOccupancy
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.limits import HumanLimits
from safe_traj.human.occupancy.cartesian import CartesianPredictor
from safe_traj.human.occupancy.combination import CombinedPredictor
from safe_traj.human.occupancy.growth import occupancy_growth
from safe_traj.human.occupancy.iso13855 import Iso13855Predictor
from safe_traj.human.occupancy.joint_space import JointSpacePredictor
from safe_traj.human.occupancy.ragaglia import RagagliaParams, RagagliaPredictor
from safe_traj.human.state import HumanEstimate
from safe_traj.validation import check_integer

#: time slices of the occupancy over the horizon (see the module docstring).
DEFAULT_OCCUPANCY_SLICES = 4


def load_predictor_preset(name: str | None) -> Any:
    """``[predictor].preset`` / ``run --preset``: None -> None (every model's defaults), else
    :func:`safe_traj.human.occupancy.preset.load_preset` (a missing or bad file raises ConfigurationError
    naming it)."""
    if name is None:
        return None
    from safe_traj.human.occupancy.preset import load_preset  # one format for the loop, campaigns and analysis

    return load_preset(name)


def human_limits(preset: Any = None, backward_speed: float = 0.0) -> HumanLimits:
    """The human limits of a run: Ragaglia et al. Table 1 with ``backward_speed`` (m/s of backward
    walking, :meth:`HumanLimits.ragaglia2018`), or, when ``preset`` (a
    :class:`safe_traj.human.occupancy.preset.Preset`) has ``[ragaglia.<dof>]`` tables, its fitted
    velocity/acceleration bounds (positions and the shoulder coupling stay Table 1's).

    Conservative: with a preset the backward speed the scenario allows is kept
    (``x.vel_min = min(fitted, -backward_speed)``), so the bounds only widen. The same limits
    bound the Ragaglia predictors, the adversaries and the out-of-bounds check (one model of the
    person per run).
    """
    table1 = HumanLimits.ragaglia2018(backward_speed=backward_speed)
    rag = getattr(preset, "ragaglia", None)
    if rag is None:
        return table1
    lim = rag.limits
    x = replace(lim.x, vel_min=min(lim.x.vel_min, table1.x.vel_min))
    return lim.replace(x=x)


def make_predictors(name: str, limits: HumanLimits, preset: Any = None) -> list[Any]:
    """Occupancy predictors for ``[predictor].name`` (ConfigurationError for an unknown name).

    ``combined`` = the Ragaglia, Cartesian and joint-space models combined per body part
    (:class:`~safe_traj.human.occupancy.combination.CombinedPredictor`): their volumes share the
    groups ``h{id}/{part}`` so the controller uses the tightest model per robot link.

    ``preset`` (a :class:`safe_traj.human.occupancy.preset.Preset` from ``load_preset``, e.g. written by
    ``safe-traj fit``; None = every model's defaults) parameterises every model:
    ``preset.cartesian`` -> acc, vel, pos, cartesian (Pereira & Althoff eqs. 1-7) and iso's
    body geometry and measurement errors (iso keeps the ISO 13855 approach speed by definition);
    ``preset.ragaglia`` -> ragaglia / ragaglia_pos (its radii and options; the joint bounds are
    ``limits``, pass :func:`human_limits` of the same preset); ``preset.joint_space`` -> js.
    A preset's bounds are fitted to recorded tasks: they are sound only for motion like it.
    """
    cart = getattr(preset, "cartesian", None)
    rag = getattr(preset, "ragaglia", None)
    js = getattr(preset, "joint_space", None)

    def ragaglia(velocity_only: bool) -> RagagliaPredictor:
        base = rag if rag is not None else RagagliaParams()
        return RagagliaPredictor(replace(base, limits=limits, velocity_only=velocity_only))

    factories: dict[str, Callable[[], Any]] = {
        "ragaglia": lambda: ragaglia(False),
        "ragaglia_pos": lambda: ragaglia(True),
        "acc": lambda: CartesianPredictor(cart, models=("acc",), name="acc"),
        "vel": lambda: CartesianPredictor(cart, models=("vel",), name="vel"),
        "pos": lambda: CartesianPredictor(cart, models=("pos",), name="pos"),
        "cartesian": lambda: CartesianPredictor(cart, models=("acc", "vel", "pos"), name="cartesian"),
        "iso": lambda: Iso13855Predictor(params=cart),
        "js": lambda: JointSpacePredictor(js),
    }
    if name == "combined":
        return [CombinedPredictor([factories[n]() for n in ("ragaglia", "cartesian", "js")])]
    if name not in factories:
        raise ConfigurationError(f"unknown predictor {name!r}; valid: {', '.join([*factories, 'combined'])}")
    return [factories[name]()]


class OccupancyStage:
    """Predicts at the prediction rate, ages the occupancy in between (module docstring)."""

    def __init__(self, predictors: Sequence[Any], horizon: float, period: float, has_humans: bool,
                 n_slices: int = DEFAULT_OCCUPANCY_SLICES) -> None:
        n_slices = check_integer("OccupancyStage", "n_slices", n_slices, minimum=0)
        self.predictors = list(predictors)
        self.horizon = horizon
        self.period = period
        self.has_humans = has_humans
        self.edges = np.linspace(0.0, horizon, n_slices + 1) if n_slices else None
        self.t_pred = -math.inf
        self.volumes: list[SweptVolume] = []
        #: per prediction: how far the new occupancy reaches beyond the previous one (m, issue 12)
        self.growth: list[float] = []
        self._timed = TimedOccupancy.single([], math.inf)

    def _predict(self, estimates: Sequence[HumanEstimate]) -> TimedOccupancy:
        vols: list[SweptVolume] = []
        for e in estimates:
            tb = max(self.t_pred - e.t, 0.0) + self.horizon
            for pr in self.predictors:
                vols += pr.predict(e, 0.0, tb)
        self.growth.append(occupancy_growth(vols, self.volumes))
        self.volumes = vols
        if self.edges is None:
            return TimedOccupancy.single(vols, self.horizon)
        slices: list[list[SweptVolume]] = [[] for _ in range(self.edges.size - 1)]
        for e in estimates:
            age = max(self.t_pred - e.t, 0.0)
            for i in range(len(slices)):
                for pr in self.predictors:
                    slices[i] += pr.predict(e, age + float(self.edges[i]), age + float(self.edges[i + 1]))
        return TimedOccupancy(vols, self.edges, slices)

    def step(self, t: float, estimates: Sequence[HumanEstimate]) -> tuple[TimedOccupancy, float]:
        """The occupancy at tick ``t`` (times from now) and how long it stays valid (s; inf with no
        humans in the scenario). ``estimates``: the latest estimate of every person."""
        if not self.has_humans:
            return self._timed, math.inf
        if t - self.t_pred >= self.period - 1e-9:
            self.t_pred = t
            self._timed = self._predict(estimates)
        elapsed = t - self.t_pred
        valid_for = self.horizon - elapsed
        aged = self._timed.aged(elapsed)
        return (aged if aged is not None else TimedOccupancy.single(self.volumes)), valid_for
