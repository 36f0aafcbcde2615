"""The occupancy stage of the loop: the predicted human occupancy handed to the controller.

Every ``predictor.period_s`` the predictor(s) compute, from the latest estimate of every person,
the union over ``[0, age + H]`` with ``H = T_s + latency + period + Δt`` (times after the
estimate; ``age = t - t_est``): it encloses the person from now until the robot can have
stopped, for every tick until the next prediction. A person whose track is lost keeps being
predicted from the last estimate with the growing age (sound under the model's bounds).

The result is a :class:`~safe_traj.geometry.occupancy.TimedOccupancy` over ``[0, H]`` from the
prediction tick: the union above as ``volumes`` and ``n_slices`` time slices
``[age + e_i, age + e_{i+1}]`` with geometric edges ``e = 0, τ, 2τ, 4τ, ..., H``
(:func:`slice_edges`, τ = 25 ms; each slice predicted over its own interval, so each encloses
the person over that slice whatever the edges; the union is unchanged). Short early slices are
what a stop from low speed is checked against: a robot at rest near a person resumes once its
pose is clear of where the person can be within the next few tens of ms, not within a quarter
of the horizon (measured on 25 adversarial episodes of the safety campaign: stopped within 0.5 m
13.9 % with 4 uniform slices, 12.0 % with these 5). Union and slices
hold one member per alternatives group (:func:`~safe_traj.human.occupancy.combination.one_per_group`:
the smallest over the horizon, the same model in every slice; the stop verification has no
per-link alternatives, so the QP rows must not rely on them either). Between predictions the
occupancy is aged by the elapsed time.

**A person out of bounds** (issue 14). With a ``monitor``
(:class:`~safe_traj.human.occupancy.monitor.OutOfBoundsMonitor`, built by :func:`make_oob_monitor`
for the active predictor), every tick's new estimates are checked, and with the fusion also the
frames that arrived this tick (the monitor's measurement-side check 5: data flows fusion ->
sensing -> this stage, never back); when the monitor proves that a
person moves beyond the predictor's bounds, that person's occupancy switches at once (a new
prediction is made that tick) to the Γ_POS set of Pereira & Althoff (section III-B.4,
:func:`fallback_predictor`): each arm within its length of the shoulder's reachable ball, head
and thorax by the velocity model eq. (4), every trunk point (head, neck, hip, shoulders) with
the speed bound ``v_fb = max(trunk_v_floor, margin * max ||v̂_i|| + δv_i)`` over the trunk
points as observed (upper bound with the estimate's error) during the episode. It stays for
``hold_off_s`` after the LAST detection. Γ_POS does not depend on the arms' speed at all, so a
throw, however fast, stays inside it. **Assumption** under which it is sound: during the
hold-off the trunk points move at most ``v_fb`` (the person's trunk does not accelerate beyond
``margin`` times what was observed, nor beyond the 2 m/s floor), the segment lengths are the
estimate's (within its position error), and the estimate's error bounds hold. After the
hold-off without a new detection the regular model returns (the monitor's checks mean nothing
was proved beyond the bounds for ``hold_off_s``; motion beyond the bounds by less than the
error bound is not observable and stays the regular model's risk).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any, Callable, Sequence

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.geometry.occupancy import TimedOccupancy
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.limits import HumanLimits
from safe_traj.human.occupancy.cartesian import CartesianParameters, CartesianPredictor, PointLimits
from safe_traj.human.occupancy.combination import CombinedPredictor, one_per_group
from safe_traj.human.occupancy.growth import occupancy_growth
from safe_traj.human.occupancy.iso13855 import Iso13855Predictor
from safe_traj.human.occupancy.joint_space import JointSpacePredictor
from safe_traj.human.occupancy.monitor import TRUNK_POINTS, MonitorParams, OutOfBoundsMonitor, table1_point_speed_bound
from safe_traj.human.occupancy.ragaglia import RagagliaParams, RagagliaPredictor
from safe_traj.human.state import HumanEstimate
from safe_traj.human.model import POINTS
from safe_traj.validation import check_integer

#: time slices of the occupancy over the horizon (see the module docstring).
DEFAULT_OCCUPANCY_SLICES = 5
#: the first slice's length (s); each later slice doubles, the last ends at the horizon.
FIRST_SLICE_S = 0.025


def slice_edges(horizon: float, n_slices: int, first_s: float = FIRST_SLICE_S) -> np.ndarray:
    """Edges ``0 = e_0 < e_1 < ... < e_n = horizon`` (s): ``e_i = first_s 2^(i-1)`` for
    ``i < n`` and ``e_n = horizon``; when the doubling would reach the horizon earlier the
    remaining slices split what is left evenly. Any strictly increasing edges are sound (each
    slice is predicted over its own interval); these put the resolution where short stops are."""
    if n_slices == 1:
        return np.array([0.0, horizon])
    geo = first_s * 2.0 ** np.arange(n_slices - 1)
    if geo[-1] < horizon:
        return np.concatenate(([0.0], geo, [horizon]))
    k = int(np.searchsorted(geo, horizon / 2.0))  # geometric edges kept below half the horizon
    inner = geo[:k]
    lo = inner[-1] if k else 0.0
    rest = np.linspace(lo, horizon, n_slices - k + 1)[1:]
    return np.concatenate(([0.0], inner, rest))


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


#: predictors whose assumption is a Cartesian point bound (pereira2017: v_max 2 m/s, a_max 50 m/s^2)
CARTESIAN_PREDICTORS = ("acc", "vel", "cartesian", "combined")


@dataclass(frozen=True)
class OobFallback:
    """The out-of-bounds fallback (module docstring): ``hold_off_s`` (s) after the last detection,
    ``margin`` (>= 1) on the observed trunk speed, ``trunk_v_floor`` (m/s) the least trunk speed
    bound; ``enabled = False`` keeps only the monitor (the detections are still reported: the
    mutant of tests/sim/test_oob_monitor.py)."""

    hold_off_s: float = 1.0
    margin: float = 1.5
    trunk_v_floor: float = 2.0
    enabled: bool = True

    def __post_init__(self) -> None:
        for name, lo in (("hold_off_s", 0.0), ("margin", 1.0), ("trunk_v_floor", 0.0)):
            v = float(getattr(self, name))
            if not math.isfinite(v) or v < lo:
                raise ConfigurationError(f"OobFallback.{name} must be finite and >= {lo}, got {getattr(self, name)!r}")


def make_oob_monitor(predictor: str, limits: HumanLimits, sensing_mode: str, noise_sigma: float | None = None,
                     outliers: bool = False) -> OutOfBoundsMonitor:
    """The monitor for ``[predictor].name`` (module docstring of :mod:`safe_traj.human.occupancy.monitor`).

    Point speed / displacement: the tightest bound any of the predictor's models assumes
    (pereira2017's 2 m/s per point for the Cartesian models, the ISO 1.6 m/s for ``iso``; for the
    joint-space models :func:`table1_point_speed_bound`), acceleration with pereira2017's a_max for
    ``acc``/``cartesian``/``combined``. Joint rates against ``limits`` only with truth sensing,
    where the estimate's joint rates are the delayed truth (error 0); the fusion states no
    joint-rate bound. ``pos`` assumes only the trunk speed (2 m/s), checked on every point:
    conservative (it can only flag more, which only switches to the same Γ_POS set). ``js`` is
    checked against Table 1 (its own bounds are not loaded here).

    With the fusion (``sensing_mode = "fusion"`` and ``noise_sigma``, the sensors' stated
    per-coordinate point noise std, m) the measurement-side check 5 runs on the fusion's frames
    (:class:`~safe_traj.human.fusion.tracker.FrameObservation`): the estimate cannot show motion
    beyond Table 1 (saturation), the frames can. Its speed bound between frame and estimate is
    the same ``v`` (the fusion's own bound assumes Table 1, so a point faster than Table 1 but
    slower than ``v`` still breaks it, which check 5 sees). ``outliers`` (the rig has gross
    single-frame errors): two successive inconsistent frames of a point are required.
    """
    cart = CartesianParameters.iso13855() if predictor == "iso" else CartesianParameters.pereira2017()
    if predictor in CARTESIAN_PREDICTORS or predictor in ("iso", "pos"):
        v = cart.v_max_array()
        if predictor == "combined":
            v = np.minimum(v, table1_point_speed_bound(limits))
    else:
        v = table1_point_speed_bound(limits)
    a = cart.a_max_array() if predictor in ("acc", "cartesian", "combined") else None
    joint = predictor in ("ragaglia", "ragaglia_pos", "js", "combined") and sensing_mode == "truth"
    innov = noise_sigma if sensing_mode == "fusion" else None
    return OutOfBoundsMonitor(MonitorParams(point_v_max=v, point_a_max=a, limits=limits if joint or innov is not None else None,
                                            joint_rate_error=0.0 if joint else None, innovation_sigma=innov,
                                            innovation_confirm=2 if outliers else 1, source=predictor))


def fallback_predictor(trunk_speed: float) -> CartesianPredictor:
    """Γ_POS (Pereira & Althoff III-B.4) with every point's speed bound ``trunk_speed`` (m/s):
    only the trunk points' (head, neck, hip, shoulders) bounds enter it (module docstring)."""
    lim = PointLimits(v_max=float(trunk_speed), a_max=50.0)
    base = CartesianParameters.pereira2017()
    return CartesianPredictor(base._replace(**{p: lim for p in POINTS}, source=f"oob fallback {trunk_speed:.2f} m/s"),
                              models=("pos",), name="oob_pos")


class OccupancyStage:
    """Predicts at the prediction rate, ages the occupancy in between (module docstring).

    ``monitor`` / ``fallback``: the out-of-bounds path (module docstring); ``detections`` (episodes
    started), ``fallback_ticks`` (ticks with some person's fallback active) and
    ``last_detections`` (this tick's) report it.
    """

    def __init__(self, predictors: Sequence[Any], horizon: float, period: float, has_humans: bool,
                 n_slices: int = DEFAULT_OCCUPANCY_SLICES, monitor: OutOfBoundsMonitor | None = None,
                 fallback: OobFallback | None = None) -> None:
        n_slices = check_integer("OccupancyStage", "n_slices", n_slices, minimum=0)
        self.predictors = list(predictors)
        self.horizon = horizon
        self.period = period
        self.has_humans = has_humans
        self.edges = slice_edges(horizon, n_slices) if n_slices else None
        self.t_pred = -math.inf
        self.volumes: list[SweptVolume] = []
        #: per prediction: how far the new occupancy reaches beyond the previous one (m, issue 12)
        self.growth: list[float] = []
        self._timed = TimedOccupancy.single([], math.inf)
        self.monitor = monitor
        self.fallback = fallback if fallback is not None else OobFallback()
        self._fb_until: dict[int, float] = {}  # person -> end of the hold-off (s)
        self._fb_speed: dict[int, float] = {}  # person -> the fallback's trunk speed bound (m/s)
        self._fb_pred: dict[int, CartesianPredictor] = {}
        self.detections = 0
        self.fallback_ticks = 0
        self.last_detections: list[Any] = []

    @property
    def in_episode(self) -> bool:
        """Whether some person is within the hold-off of a detection (also with the fallback disabled)."""
        return bool(self._fb_until)

    def _predictors_for(self, human_id: int) -> Sequence[Any]:
        fb = self._fb_pred.get(human_id) if self.fallback.enabled else None
        return [fb] if fb is not None else self.predictors

    def _monitor(self, t: float, estimates: Sequence[HumanEstimate], observations: Sequence[Any] = ()) -> bool:
        """Run the monitor on this tick's estimates and frames; True when a person's fallback starts
        or its speed bound grows (re-predict now). Expired hold-offs end here."""
        dets = self.monitor.update(estimates, observations) if self.monitor is not None else []
        self.last_detections = dets
        fb, changed = self.fallback, False
        for d in dets:
            hid = d.human_id
            if hid not in self._fb_until:
                self.detections += 1
            self._fb_until[hid] = t + fb.hold_off_s
            v = max(fb.trunk_v_floor, fb.margin * float(np.max(d.speed_upper[list(TRUNK_POINTS)])))
            if v > self._fb_speed.get(hid, 0.0):
                self._fb_speed[hid] = v
                self._fb_pred[hid] = fallback_predictor(v)
                changed = True
        for hid in [h for h, until in self._fb_until.items() if t > until + 1e-9]:
            del self._fb_until[hid], self._fb_speed[hid], self._fb_pred[hid]
        self.fallback_ticks += bool(self._fb_until) and fb.enabled
        return changed and fb.enabled

    def _predict(self, estimates: Sequence[HumanEstimate]) -> TimedOccupancy:
        vols: list[SweptVolume] = []
        for e in estimates:
            tb = max(self.t_pred - e.t, 0.0) + self.horizon
            for pr in self._predictors_for(e.human_id):
                vols += pr.predict(e, 0.0, tb)
        # one member per alternatives group (combination.py): the smallest over the horizon, the same
        # model in every slice (the stop verification has no per-link alternatives)
        vols = one_per_group(vols)
        models = {v.group: v.model for v in vols if v.group}
        self.growth.append(occupancy_growth(vols, self.volumes))
        self.volumes = vols
        if self.edges is None:
            return TimedOccupancy.single(vols, self.horizon)
        slices: list[list[SweptVolume]] = [[] for _ in range(self.edges.size - 1)]
        for e in estimates:
            age = max(self.t_pred - e.t, 0.0)
            for i in range(len(slices)):
                for pr in self._predictors_for(e.human_id):
                    slices[i] += pr.predict(e, age + float(self.edges[i]), age + float(self.edges[i + 1]))
        return TimedOccupancy(vols, self.edges, [one_per_group(s, models) for s in slices])

    def step(self, t: float, estimates: Sequence[HumanEstimate],
             observations: Sequence[Any] = ()) -> tuple[TimedOccupancy, float]:
        """The occupancy at tick ``t`` (times from now) and how long it stays valid (s; inf with no
        humans in the scenario). ``estimates``: the latest estimate of every person;
        ``observations``: the fusion's frames that arrived this tick
        (:meth:`~safe_traj.sim.sensing.Sensing.take_observations`, for the monitor's check 5)."""
        if not self.has_humans:
            return self._timed, math.inf
        if self._monitor(t, estimates, observations) or (t - self.t_pred >= self.period - 1e-9):
            self.t_pred = t
            self._timed = self._predict(estimates)
        elapsed = t - self.t_pred
        valid_for = self.horizon - elapsed
        aged = self._timed.aged(elapsed)
        return (aged if aged is not None else TimedOccupancy.single(self.volumes)), valid_for
