"""The pick-and-place cell of Ragaglia et al. section 6, described by a validated TOML file.

A :class:`Scenario` is everything a run depends on besides its seed: the cell (IRB 140 at the
world origin, a rack with metal pieces, a plastic box, a table; axis-aligned boxes, m), the
task (pick each piece, place it in the box, as a :class:`~safe_traj.experiment.path.PickAndPlacePath`
with the quintic timing law and a downward tool), the controller, the occupancy predictor, the
sensing chain and the people in the cell with their behaviours.

TOML schema (every key optional; defaults = :data:`DEFAULT_SCENARIO_TOML`). Unknown or mistyped
keys and out-of-range values raise :class:`~safe_traj.errors.ConfigurationError` naming the key
(``[human.1].stature_m: must be within 1.4..2.1 m, got 2.5``):

``[run]`` ``dt`` (s), ``max_duration_s`` (s, simulated), ``record_every`` (ticks between recorded
volume snapshots for plots/viewer). ``[cell]`` ``rack``, ``box``, ``table`` as ``{center = [x, y, z],
size = [sx, sy, sz]}`` (m), ``pieces`` = list of ``[x, y, z]`` grasp points (m). ``[task]``
``approach_height``, ``place_height`` (m above the box floor), ``max_speed`` (m/s), ``max_accel``
(m/s²), ``dwell`` (s), ``reach_tolerance`` (m). ``[controller]`` ``name`` (qp | scaling | qp+shield),
``braking_time`` (T_s, s), ``safety_margin`` (m), ``shield_chunk_ticks``. ``[predictor]`` ``name``
(:data:`PREDICTORS`), ``period_s`` (prediction rate), ``backward_speed`` (m/s allowed backward
walking in the Table 1 limits). ``[sensing]`` ``mode`` (``fusion``: simulated depth sensors + Kalman
fusion; ``truth``: the documented fallback, ground truth + bounded noise), ``sensors`` (count),
``rate_hz``, ``latency_s``, ``noise_m``, ``dropout_prob``, ``outlier_prob``, ``truth_position_error_m``,
``truth_velocity_error_mps``. ``[[human]]`` (zero or more): ``behaviour`` (:data:`BEHAVIOURS`),
``variant`` (scripted: :data:`SCRIPTED_VARIANTS`), ``start`` ``[x, y]`` (m), ``heading_deg``,
``t_start_s``, ``stature_m``, ``standoff_m`` (adversarial), ``file``/``format``/``translation``/
``yaw_deg``/``time_offset_s`` (replay).

Scripted behaviours are joint-space keyframes joined by cosine blends (exact derivatives) and
are checked against the Table 1 limits at construction: a script outside the model's bounds is a
configuration error, not a silent unsafe test. Walking uses only forward (body x) and lateral
(body y) steps because Table 1 forbids walking backward.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.experiment.path import PickAndPlacePath
from safe_traj.human.limits import HumanLimits, shoulder_bounds
from safe_traj.human.model import N_DOF, N_POINTS, HumanDimensions, HumanModel

CONTROLLERS: tuple[str, ...] = ("qp", "scaling", "qp+shield")
#: predictor names accepted by ``[predictor].name`` / ``--predictor``; ``combined`` is the
#: per-link tightest-of-models combination of every available model.
PREDICTORS: tuple[str, ...] = ("ragaglia", "ragaglia_pos", "acc", "vel", "pos", "cartesian", "iso", "js", "combined")
BEHAVIOURS: tuple[str, ...] = ("none", "scripted", "replay", "adversarial")
SCRIPTED_VARIANTS: tuple[str, ...] = ("reach", "reach_both", "lean", "walk_by")
SENSING_MODES: tuple[str, ...] = ("fusion", "truth")
#: [sensing].preset: the rigs of safe_traj.experiment.sensors.RIG_PRESETS, or "custom"
SENSOR_RIGS: tuple[str, ...] = ("paper_rig", "kinect_v1", "xtion", "azure_kinect", "mocap", "custom")

DEFAULT_SCENARIO_TOML = """\
# safe-traj default scenario: the ABB IRB 140 pick-and-place cell of Ragaglia et al. section 6.
# The robot base is the world origin, z up, x toward the worker side. Units: m, s, deg.

[run]
dt = 0.004               # control period (s), 250 Hz as the IRC5 external interface
max_duration_s = 40.0    # simulated time after which an unfinished cycle is cut off
record_every = 25        # ticks between recorded occupancy snapshots (plots, viewer)

[cell]
rack = { center = [0.50, -0.38, 0.11], size = [0.24, 0.20, 0.22] }
box = { center = [0.50, 0.38, 0.06], size = [0.26, 0.22, 0.12] }
table = { center = [0.95, 0.00, 0.36], size = [0.30, 1.40, 0.72] }
pieces = [[0.44, -0.38, 0.25], [0.56, -0.38, 0.25]]

[task]
approach_height = 0.15   # above each grasp / place point
place_height = 0.14      # place point above the box floor
max_speed = 0.8          # TCP, m/s
max_accel = 3.0          # TCP, m/s^2
dwell = 0.2              # pause at every waypoint (grasp, release)
reach_tolerance = 0.03   # a grasp / place counts when the TCP gets this close

[controller]
name = "qp"
braking_time = 0.377     # T_s, Ragaglia et al. eq. (70)
safety_margin = 0.02
shield_chunk_ticks = 8   # failsafe steps merged into one swept robot volume by the shield
lag_free_m = 0.10        # qp: the path clock runs at full rate while the TCP is this close to it ...
lag_stop_m = 0.30        # ... and stops when the TCP lags this far (deviation room for evasion)

[predictor]
name = "ragaglia"
period_s = 0.02          # occupancy recomputed at 50 Hz, valid until the next one (elapsed time added)
backward_speed = 0.0     # m/s of backward walking allowed on top of Table 1

[sensing]
# "fusion": simulated depth sensors + the Kalman fusion of Ragaglia et al. section 4; "truth": the
# ground truth delayed by latency_s with bounded noise and exactly those bounds (see simulation.py:
# with the fusion's 3-sigma bounds, ~0.12 m and ~0.66 m/s, the predicted volumes still stop the
# robot near the worker, so the default demonstrates the controllers with the bounded-noise model)
mode = "truth"
preset = "paper_rig"   # fusion devices (safe_traj.experiment.sensors.RIG_PRESETS): paper_rig = Kinect v1 + Xtion;
                       # kinect_v1, xtion, azure_kinect, mocap; "custom" = rate_hz, latency_s, noise_m below
sensors = 2
rate_hz = 30.0
latency_s = 0.03
noise_m = 0.02
dropout_prob = 0.0
outlier_prob = 0.0
truth_position_error_m = 0.03    # truth mode: noise bound on the points (m) ...
truth_velocity_error_mps = 0.10  # ... and on their velocities (m/s), also the estimate's bounds
fusion_bound_sigma = 3.0         # fusion mode: k of the filter's k-sigma error bounds
fusion_covariance_inflation = 1.0

[[human]]
behaviour = "scripted"
variant = "reach"
start = [1.85, 0.0]
heading_deg = 180.0
t_start_s = 0.0
stature_m = 1.75
"""


# ============================================================================ validation helpers
_REQUIRED = object()


class _Table:
    """Strict reader of one TOML table: typed getters with range checks; ``done`` rejects unknown keys."""

    def __init__(self, data: Any, where: str, source: str) -> None:
        if not isinstance(data, dict):
            raise ConfigurationError(f"{source}: {where} must be a table, got {type(data).__name__}")
        self.data = data
        self.where = where
        self.source = source
        self.used: set[str] = set()

    def _err(self, key: str, msg: str) -> ConfigurationError:
        return ConfigurationError(f"{self.source}: {self.where}.{key}: {msg}")

    def raw(self, key: str, default: Any = _REQUIRED) -> Any:
        self.used.add(key)
        if key not in self.data:
            if default is _REQUIRED:
                raise self._err(key, "missing")
            return default
        return self.data[key]

    def number(self, key: str, default: float, lo: float = -math.inf, hi: float = math.inf,
               lo_open: bool = False, unit: str = "") -> float:
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise self._err(key, f"must be a number{' in ' + unit if unit else ''}, got {v!r}")
        v = float(v)
        bad = not math.isfinite(v) or v > hi or v < lo or (lo_open and v <= lo)
        if bad:
            rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g}]"
            raise self._err(key, f"must be within {rng}{' ' + unit if unit else ''}, got {v!r}")
        return v

    def integer(self, key: str, default: int, lo: int, hi: int) -> int:
        v = self.raw(key, default)
        if isinstance(v, bool) or not isinstance(v, int):
            raise self._err(key, f"must be an integer, got {v!r}")
        if not lo <= v <= hi:
            raise self._err(key, f"must be within [{lo}, {hi}], got {v!r}")
        return int(v)

    def choice(self, key: str, default: str, options: Sequence[str]) -> str:
        v = self.raw(key, default)
        if not isinstance(v, str) or v not in options:
            raise self._err(key, f"must be one of {', '.join(options)}; got {v!r}")
        return v

    def string(self, key: str, default: str | None) -> str | None:
        v = self.raw(key, default)
        if v is not None and not isinstance(v, str):
            raise self._err(key, f"must be a string, got {v!r}")
        return v

    def vector(self, key: str, default: Sequence[float], n: int, lo: float = -50.0, hi: float = 50.0) -> tuple[float, ...]:
        v = self.raw(key, default)
        if not isinstance(v, (list, tuple)) or len(v) != n or not all(
                isinstance(x, (int, float)) and not isinstance(x, bool) for x in v):
            raise self._err(key, f"must be a list of {n} numbers, got {v!r}")
        out = tuple(float(x) for x in v)
        if not all(math.isfinite(x) and lo <= x <= hi for x in out):
            raise self._err(key, f"values must be finite and within [{lo:g}, {hi:g}], got {v!r}")
        return out

    def table(self, key: str) -> "_Table":
        return _Table(self.raw(key, {}), f"{self.where}.{key}" if self.where != "[root]" else f"[{key}]", self.source)

    def done(self) -> None:
        unknown = sorted(set(self.data) - self.used)
        if unknown:
            raise ConfigurationError(f"{self.source}: {self.where}: unknown key(s) {', '.join(map(repr, unknown))}")


# ============================================================================ configuration
@dataclass(frozen=True)
class BoxGeometry:
    """An axis-aligned box: ``center`` and full ``size`` (m)."""

    name: str
    center: tuple[float, float, float]
    size: tuple[float, float, float]

    @property
    def top(self) -> float:
        return self.center[2] + 0.5 * self.size[2]

    def corners(self) -> np.ndarray:
        s = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
        return np.asarray(self.center) + 0.5 * s * np.asarray(self.size)


@dataclass(frozen=True)
class RunConfig:
    dt: float = 0.004
    max_duration_s: float = 40.0
    record_every: int = 25


@dataclass(frozen=True)
class CellConfig:
    rack: BoxGeometry
    box: BoxGeometry
    table: BoxGeometry
    pieces: tuple[tuple[float, float, float], ...]


@dataclass(frozen=True)
class TaskConfig:
    approach_height: float = 0.15
    place_height: float = 0.14
    max_speed: float = 0.8
    max_accel: float = 3.0
    dwell: float = 0.2
    reach_tolerance: float = 0.03


@dataclass(frozen=True)
class ControllerConfig:
    name: str = "qp"
    braking_time: float = 0.377
    safety_margin: float = 0.02
    shield_chunk_ticks: int = 8
    lag_free_m: float = 0.10
    lag_stop_m: float = 0.30


@dataclass(frozen=True)
class PredictorConfig:
    name: str = "ragaglia"
    period_s: float = 0.02
    backward_speed: float = 0.0


@dataclass(frozen=True)
class SensingConfig:
    mode: str = "truth"
    sensors: int = 2
    rate_hz: float = 30.0
    latency_s: float = 0.03
    noise_m: float = 0.02
    dropout_prob: float = 0.0
    outlier_prob: float = 0.0
    truth_position_error_m: float = 0.03
    truth_velocity_error_mps: float = 0.10
    fusion_bound_sigma: float = 3.0
    fusion_covariance_inflation: float = 1.0
    preset: str = "paper_rig"


@dataclass(frozen=True)
class HumanConfig:
    behaviour: str = "scripted"
    variant: str = "reach"
    start: tuple[float, float] = (1.85, 0.0)
    heading_deg: float = 180.0
    t_start_s: float = 0.0
    stature_m: float = 1.75
    standoff_m: float = 0.05
    file: str | None = None
    format: str = "auto"
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    time_offset_s: float = 0.0


@dataclass(frozen=True)
class Scenario:
    """A complete, validated experiment description (a run is a pure function of it and a seed)."""

    run: RunConfig
    cell: CellConfig
    task: TaskConfig
    controller: ControllerConfig
    predictor: PredictorConfig
    sensing: SensingConfig
    humans: tuple[HumanConfig, ...]
    source: str = "<default>"

    # ------------------------------------------------------------------ derived objects
    def box_slots(self) -> list[np.ndarray]:
        """Place points (m) spread along the box's longer horizontal axis, one per piece."""
        b = self.cell.box
        n = len(self.cell.pieces)
        c = np.asarray(b.center, float)
        floor = b.center[2] - 0.5 * b.size[2]
        axis = 0 if b.size[0] >= b.size[1] else 1
        span = 0.5 * b.size[axis]
        offs = np.linspace(-0.5 * span, 0.5 * span, n) if n > 1 else np.zeros(1)
        out = []
        for o in offs:
            p = c.copy()
            p[axis] += o
            p[2] = floor + self.task.place_height
            out.append(p)
        return out

    def task_path(self) -> PickAndPlacePath:
        """Pick every piece and place it in the box: 6 quintic segments per piece, tool down."""
        up = np.array([0.0, 0.0, self.task.approach_height])
        pts: list[np.ndarray] = []
        labels: list[str] = []
        for i, (piece, slot) in enumerate(zip(self.cell.pieces, self.box_slots())):
            pick = np.asarray(piece, float)
            if i == 0:
                pts.append(pick + up)
            else:
                labels.append(f"to piece {i}")
                pts.append(pick + up)
            pts += [pick, pick + up, slot + up, slot, slot + up]
            labels += [f"approach pick {i}", f"lift {i}", f"transfer {i}", f"approach place {i}", f"retract {i}"]
        return PickAndPlacePath(np.array(pts), max_speed=self.task.max_speed, max_accel=self.task.max_accel,
                                dwell=self.task.dwell, labels=tuple(labels))

    def pick_place_indices(self) -> list[tuple[int, int]]:
        """For each piece, the indices of the path segments that END at its pick and place points."""
        out = []
        seg = 0
        for i in range(len(self.cell.pieces)):
            if i > 0:
                seg += 1  # "to piece i"
            out.append((seg, seg + 3))
            seg += 5
        return out

    def with_overrides(self, controller: str | None = None, predictor: str | None = None,
                       behaviour: str | None = None) -> "Scenario":
        """A copy with the CLI/campaign choices applied (validated like the TOML keys).

        ``behaviour``: ``none`` removes every human; ``scripted[:variant]``, ``adversarial`` or
        ``replay`` sets every human's behaviour (one default human is added if there is none).
        """
        s = self
        if controller is not None:
            if controller not in CONTROLLERS:
                raise ConfigurationError(f"--controller must be one of {', '.join(CONTROLLERS)}; got {controller!r}")
            s = replace(s, controller=replace(s.controller, name=controller))
        if predictor is not None:
            if predictor not in PREDICTORS:
                raise ConfigurationError(f"--predictor must be one of {', '.join(PREDICTORS)}; got {predictor!r}")
            s = replace(s, predictor=replace(s.predictor, name=predictor))
        if behaviour is not None:
            name, _, variant = behaviour.partition(":")
            if name not in BEHAVIOURS:
                raise ConfigurationError(f"--behaviour must be one of {', '.join(BEHAVIOURS)} (scripted:VARIANT allowed); got {behaviour!r}")
            if variant and (name != "scripted" or variant not in SCRIPTED_VARIANTS):
                raise ConfigurationError(f"--behaviour {behaviour!r}: variants are scripted:{{{','.join(SCRIPTED_VARIANTS)}}}")
            if name == "none":
                humans: tuple[HumanConfig, ...] = ()
            else:
                base = s.humans or (HumanConfig(),)
                humans = tuple(replace(h, behaviour=name, variant=variant or h.variant) for h in base)
                if name == "replay":
                    for i, h in enumerate(humans):
                        if h.file is None:
                            raise ConfigurationError(f"--behaviour replay: [human.{i}].file is not set in the scenario")
            s = replace(s, humans=humans)
        return s

    def behaviour_label(self) -> str:
        if not self.humans:
            return "none"
        labels = [h.behaviour + (f":{h.variant}" if h.behaviour == "scripted" else "") for h in self.humans]
        return "+".join(labels)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["humans"] = [asdict(h) for h in self.humans]
        return d


# ============================================================================ parsing
def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    """Parse and validate a scenario TOML string (keys missing from it take the defaults)."""
    try:
        raw = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigurationError(f"{source}: invalid TOML: {exc}") from exc
    root = _Table(raw, "[root]", source)

    t = root.table("run")
    run = RunConfig(dt=t.number("dt", 0.004, 1e-4, 0.1, lo_open=True, unit="s"),
                    max_duration_s=t.number("max_duration_s", 40.0, 0.0, 3600.0, lo_open=True, unit="s"),
                    record_every=t.integer("record_every", 25, 1, 100000))
    t.done()

    t = root.table("cell")

    def box(key: str, default: tuple[tuple[float, ...], tuple[float, ...]]) -> BoxGeometry:
        bt = t.table(key)
        b = BoxGeometry(key, bt.vector("center", default[0], 3, -5.0, 5.0), bt.vector("size", default[1], 3, 0.0, 5.0))  # type: ignore[arg-type]
        if min(b.size) <= 0:
            raise ConfigurationError(f"{source}: [cell].{key}.size: every side must be > 0 m, got {list(b.size)}")
        bt.done()
        return b

    rack = box("rack", ((0.50, -0.38, 0.11), (0.24, 0.20, 0.22)))
    pbox = box("box", ((0.50, 0.38, 0.06), (0.26, 0.22, 0.12)))
    table = box("table", ((0.95, 0.00, 0.36), (0.30, 1.40, 0.72)))
    raw_pieces = t.raw("pieces", [[0.44, -0.38, 0.25], [0.56, -0.38, 0.25]])
    if not isinstance(raw_pieces, list) or not 1 <= len(raw_pieces) <= 20:
        raise ConfigurationError(f"{source}: [cell].pieces: must be a list of 1..20 points [x, y, z] (m), got {raw_pieces!r}")
    pieces = []
    for i, pc in enumerate(raw_pieces):
        sub = _Table({"p": pc}, f"[cell].pieces[{i}]", source)
        v = sub.vector("p", (0, 0, 0), 3, -2.0, 2.0)
        r = math.hypot(v[0], v[1])
        if not 0.25 <= math.hypot(r, v[2] - 0.352) <= 0.80:
            raise ConfigurationError(f"{source}: [cell].pieces[{i}]: {list(v)} is outside the IRB 140 reach "
                                     "(0.25..0.80 m from the shoulder at z = 0.352 m)")
        pieces.append(v)
    t.done()
    cell = CellConfig(rack, pbox, table, tuple(pieces))  # type: ignore[arg-type]

    t = root.table("task")
    task = TaskConfig(approach_height=t.number("approach_height", 0.15, 0.02, 0.5, unit="m"),
                      place_height=t.number("place_height", 0.14, 0.0, 0.6, unit="m"),
                      max_speed=t.number("max_speed", 0.8, 0.0, 2.5, lo_open=True, unit="m/s"),
                      max_accel=t.number("max_accel", 3.0, 0.0, 20.0, lo_open=True, unit="m/s^2"),
                      dwell=t.number("dwell", 0.2, 0.0, 5.0, unit="s"),
                      reach_tolerance=t.number("reach_tolerance", 0.03, 0.0, 0.3, lo_open=True, unit="m"))
    t.done()

    t = root.table("controller")
    ctrl = ControllerConfig(name=t.choice("name", "qp", CONTROLLERS),
                            braking_time=t.number("braking_time", 0.377, 0.0, 5.0, lo_open=True, unit="s"),
                            safety_margin=t.number("safety_margin", 0.02, 0.0, 0.5, unit="m"),
                            shield_chunk_ticks=t.integer("shield_chunk_ticks", 8, 1, 200),
                            lag_free_m=t.number("lag_free_m", 0.10, 0.0, 1.0, unit="m"),
                            lag_stop_m=t.number("lag_stop_m", 0.30, 0.0, 2.0, lo_open=True, unit="m"))
    if not ctrl.lag_free_m < ctrl.lag_stop_m:
        raise ConfigurationError(f"{source}: [controller].lag_stop_m: must be > lag_free_m ({ctrl.lag_free_m}), got {ctrl.lag_stop_m}")
    t.done()

    t = root.table("predictor")
    pred = PredictorConfig(name=t.choice("name", "ragaglia", PREDICTORS),
                           period_s=t.number("period_s", 0.02, 0.0, 0.5, lo_open=True, unit="s"),
                           backward_speed=t.number("backward_speed", 0.0, 0.0, 2.0, unit="m/s"))
    t.done()

    t = root.table("sensing")
    sens = SensingConfig(mode=t.choice("mode", "truth", SENSING_MODES),
                         sensors=t.integer("sensors", 2, 1, 8),
                         rate_hz=t.number("rate_hz", 30.0, 1.0, 1000.0, unit="Hz"),
                         latency_s=t.number("latency_s", 0.03, 0.0, 0.5, unit="s"),
                         noise_m=t.number("noise_m", 0.02, 0.0, 0.2, unit="m"),
                         dropout_prob=t.number("dropout_prob", 0.0, 0.0, 0.9),
                         outlier_prob=t.number("outlier_prob", 0.0, 0.0, 0.5),
                         truth_position_error_m=t.number("truth_position_error_m", 0.03, 0.0, 0.3, unit="m"),
                         truth_velocity_error_mps=t.number("truth_velocity_error_mps", 0.10, 0.0, 2.0, unit="m/s"),
                         fusion_bound_sigma=t.number("fusion_bound_sigma", 3.0, 0.0, 10.0, lo_open=True),
                         fusion_covariance_inflation=t.number("fusion_covariance_inflation", 1.0, 0.0, 10.0, lo_open=True),
                         preset=t.choice("preset", "paper_rig", SENSOR_RIGS))
    t.done()

    raw_h = root.raw("human", None)
    humans: list[HumanConfig] = []
    if raw_h is not None:
        if not isinstance(raw_h, list):
            raise ConfigurationError(f"{source}: human must be an array of tables [[human]]")
        if len(raw_h) > 4:
            raise ConfigurationError(f"{source}: at most 4 [[human]] entries are supported, got {len(raw_h)}")
        for i, h in enumerate(raw_h):
            ht = _Table(h, f"[human.{i}]", source)
            hc = HumanConfig(
                behaviour=ht.choice("behaviour", "scripted", BEHAVIOURS),
                variant=ht.choice("variant", "reach", SCRIPTED_VARIANTS),
                start=ht.vector("start", (1.85, 0.0), 2, -10.0, 10.0),  # type: ignore[arg-type]
                heading_deg=ht.number("heading_deg", 180.0, -360.0, 360.0, unit="deg"),
                t_start_s=ht.number("t_start_s", 0.0, 0.0, 600.0, unit="s"),
                stature_m=ht.number("stature_m", 1.75, 1.4, 2.1, unit="m"),
                standoff_m=ht.number("standoff_m", 0.05, 0.0, 1.0, unit="m"),
                file=ht.string("file", None),
                format=ht.choice("format", "auto", ("auto", "vicon_csv", "bvh")),
                translation=ht.vector("translation", (0.0, 0.0, 0.0), 3, -20.0, 20.0),  # type: ignore[arg-type]
                yaw_deg=ht.number("yaw_deg", 0.0, -360.0, 360.0, unit="deg"),
                time_offset_s=ht.number("time_offset_s", 0.0, 0.0, 36000.0, unit="s"),
            )
            ht.done()
            if hc.behaviour == "replay" and not hc.file:
                raise ConfigurationError(f"{source}: [human.{i}].file: required for behaviour = \"replay\"")
            if hc.behaviour != "none":
                humans.append(hc)
    root.done()
    return Scenario(run, cell, task, ctrl, pred, sens, tuple(humans), source)


def default_scenario() -> Scenario:
    """The embedded default scenario (:data:`DEFAULT_SCENARIO_TOML`)."""
    return parse_scenario(DEFAULT_SCENARIO_TOML, "<default scenario>")


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Read a scenario TOML file (``None``: the embedded default). Relative replay paths are
    resolved against the file's folder."""
    if path is None:
        return default_scenario()
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError as exc:
        raise ConfigurationError(f"scenario file not found: {str(p)!r}") from exc
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise ConfigurationError(f"scenario file {str(p)!r} cannot be read: {exc}") from exc
    sc = parse_scenario(text, repr(str(p)))
    humans = tuple(replace(h, file=str((p.parent / h.file).resolve())) if h.file and not Path(h.file).is_absolute() else h
                   for h in sc.humans)
    return replace(sc, humans=humans)


# ============================================================================ human behaviours
def _cos_blend(tau: np.ndarray | float) -> tuple[Any, Any, Any]:
    """s(tau) = (1 - cos(pi tau)) / 2 on [0, 1] and its first two derivatives in tau."""
    s = 0.5 * (1.0 - np.cos(np.pi * tau))
    ds = 0.5 * np.pi * np.sin(np.pi * tau)
    dds = 0.5 * np.pi**2 * np.cos(np.pi * tau)
    return s, ds, dds


@dataclass(frozen=True, eq=False)
class KeyframeMotion:
    """Joint-space keyframes ``poses[i]`` at ``times[i]`` (s), joined by cosine blends.

    Every DOF moves from pose i to pose i+1 with ``s = (1 - cos(pi tau)) / 2``: zero velocity
    at each keyframe, exact derivatives, peak velocity ``pi |Δ| / (2T)`` and acceleration
    ``pi² |Δ| / (2T²)``. Before the first / after the last keyframe the pose is held.
    """

    times: np.ndarray
    poses: np.ndarray
    model: HumanModel = field(default_factory=HumanModel)

    def __post_init__(self) -> None:
        t = np.asarray(self.times, float)
        P = np.asarray(self.poses, float)
        if t.ndim != 1 or P.shape != (t.size, N_DOF) or t.size < 1 or np.any(np.diff(t) <= 0):
            raise ConfigurationError("KeyframeMotion needs increasing times (K,) and poses (K, 12)")
        object.__setattr__(self, "times", t)
        object.__setattr__(self, "poses", P)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ts, P = self.times, self.poses
        z = np.zeros(N_DOF)
        if t <= ts[0]:
            return P[0].copy(), z, z.copy()
        if t >= ts[-1]:
            return P[-1].copy(), z, z.copy()
        k = int(np.searchsorted(ts, t, side="right")) - 1
        T = ts[k + 1] - ts[k]
        s, ds, dds = _cos_blend((t - ts[k]) / T)
        d = P[k + 1] - P[k]
        return P[k] + s * d, d * ds / T, d * dds / T**2

    def points(self, t: float) -> np.ndarray:
        return np.asarray(self.model.points(self.state(t)[0]))


def check_joint_motion(state: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]], limits: HumanLimits,
                       t0: float, t1: float, where: str, n: int = 1500) -> None:
    """Raise ConfigurationError if a joint motion leaves ``limits`` on a grid of ``n`` times:
    positions incl. eq. (34), velocities and accelerations (walking in the body frame, eq. 33)."""
    a = limits.arrays()
    for t in np.linspace(t0, t1, n):
        p, v, acc = state(float(t))
        if not limits.is_admissible(p, tol=1e-6):
            raise ConfigurationError(f"{where}: the scripted posture at t = {t:.2f} s violates the joint position limits")
        c, s = math.cos(p[2]), math.sin(p[2])
        for X, lo, hi, what in ((v, a["vel_min"], a["vel_max"], "velocity"), (acc, a["acc_min"], a["acc_max"], "acceleration")):
            body = np.array([c * X[0] + s * X[1], -s * X[0] + c * X[1]])
            Y = np.concatenate([body, X[2:]])
            bad = (Y < lo - 1e-9) | (Y > hi + 1e-9)
            if bad.any():
                j = int(np.flatnonzero(bad)[0])
                raise ConfigurationError(f"{where}: the script exceeds the Table 1 {what} bound of DOF {j} at t = {t:.2f} s "
                                         f"({Y[j]:.3f} not in [{lo[j]:.3f}, {hi[j]:.3f}])")


def neutral_pose(x: float, y: float, heading: float) -> np.ndarray:
    """Standing, arms relaxed (slightly abducted, flexed, bent; away from the IK singularities)."""
    p = np.zeros(N_DOF)
    p[0], p[1], p[2], p[3] = x, y, heading, 0.05
    p[4:8] = (0.25, 0.25, 0.2, 2.2)
    p[8:12] = (0.25, 0.25, 0.2, 2.2)
    return p


def _blend_time(delta: float, acc: float, vel: float, margin: float = 1.15) -> float:
    """Shortest cosine-blend duration (s) moving ``delta`` within ``acc`` and ``vel``, times a margin."""
    d = abs(delta)
    if d == 0:
        return 0.0
    return margin * max(math.sqrt(math.pi**2 * d / (2 * acc)), math.pi * d / (2 * vel))


def scripted_motion(h: HumanConfig, limits: HumanLimits, where: str, table_front_x: float = 1.1) -> KeyframeMotion:
    """Scripted worker: walks in (forward), reaches into the shared area, retracts, leaves sideways.

    Variants: ``reach`` (right arm over the table), ``reach_both`` (both arms), ``lean`` (torso
    flexion plus right-arm reach), ``walk_by`` (walks sideways past the cell without stopping,
    arm swinging). Keyframe spacing comes from the Table 1 velocity/acceleration bounds (cosine
    blends with a 15 % margin); :func:`check_joint_motion` verifies the whole script.
    """
    model = HumanModel(HumanDimensions.from_stature(h.stature_m))
    a = limits.arrays()
    th = math.radians(h.heading_deg)
    x0, y0 = h.start
    fwd = np.array([math.cos(th), math.sin(th)])
    lat = np.array([-math.sin(th), math.cos(th)])
    # stand point: 0.25 m in front of the table front edge along the heading, clipped to not walk back
    dist_in = max(0.0, (x0 - (table_front_x + 0.25)) / max(abs(fwd[0]), 1e-6)) if fwd[0] < 0 else 0.0
    poses: list[np.ndarray] = []
    times: list[float] = []
    t = h.t_start_s
    cur = neutral_pose(x0, y0, th)
    poses.append(cur.copy())
    times.append(t)

    def go(target: np.ndarray, hold: float = 0.0) -> None:
        nonlocal t, cur
        d = target - cur
        body = np.array([fwd @ d[:2], lat @ d[:2]])
        T = max(_blend_time(body[0], a["acc_max"][0], a["vel_max"][0]),
                _blend_time(body[1], a["acc_max"][1], a["vel_max"][1]),
                max((_blend_time(d[j], a["acc_max"][j], a["vel_max"][j]) for j in range(2, N_DOF)), default=0.0), 0.05)
        t += T
        cur = target.copy()
        poses.append(cur.copy())
        times.append(t)
        if hold > 0:
            t += hold
            poses.append(cur.copy())
            times.append(t)

    if h.variant == "walk_by":
        # sideways walk of 1.6 m across the cell front while swinging the right arm forward
        mid = cur.copy()
        mid[:2] = cur[:2] + 0.8 * lat
        mid[4:8] = (0.35, 0.9, 0.2, 1.9)
        go(mid)
        end = cur.copy()
        end[:2] = cur[:2] + 0.8 * lat
        end[4:8] = neutral_pose(0, 0, 0)[4:8]
        go(end)
    else:
        stand = cur.copy()
        stand[:2] = cur[:2] + dist_in * fwd
        go(stand, hold=0.3)
        reach = cur.copy()
        reach[3] = 0.3  # slight torso flexion
        reach[4:8] = (0.1, 1.0, 0.1, 2.8)  # right arm forward and down over the table, elbow open
        if h.variant == "reach_both":
            reach[8:12] = (0.1, 1.0, 0.1, 2.8)
        if h.variant == "lean":
            reach[3] = 0.6  # deep torso flexion
            reach[4:8] = (0.1, 0.8, 0.1, 2.9)
        go(reach, hold=1.5)
        back = cur.copy()
        back[3:12] = neutral_pose(0, 0, 0)[3:12]
        go(back, hold=0.3)
        out = cur.copy()
        out[:2] = cur[:2] + 1.0 * lat
        go(out)
    motion = KeyframeMotion(np.array(times), np.array(poses), model)
    check_joint_motion(motion.state, limits, times[0], times[-1], where)
    return motion


class AdversarialMotion:
    """A worker who heads for the nearest robot point as fast as the joint bounds allow.

    Closed loop: :meth:`advance` takes the robot's link capsules at the current tick. The base
    turns toward the target (theta bounds) and walks forward (x bounds; accelerates at the bound,
    decelerates so as to stop ``standoff + reach`` short of the target), and the right arm's
    joints are driven along ``J⁺`` of the wrist toward the target at the acceleration bounds, with
    the commanded velocity scaled by ``clip((gap - standoff) / slow_zone, 0, 1)`` so that the
    worker does not run into the robot himself (contacts must then be the robot's fault).
    A state leaving the admissible positions is projected back; a tick where that projection
    (or a last-resort freeze at ``standoff``) changes the velocity beyond the acceleration bounds is
    reported through :attr:`out_of_bounds`. Deterministic (no randomness).
    """

    def __init__(self, h: HumanConfig, limits: HumanLimits, slow_zone_m: float = 0.5) -> None:
        self.model = HumanModel(HumanDimensions.from_stature(h.stature_m))
        self.limits = limits
        self.arr = limits.arrays()
        self.p = neutral_pose(h.start[0], h.start[1], math.radians(h.heading_deg))
        self.pdot = np.zeros(N_DOF)
        self.pddot = np.zeros(N_DOF)
        self.standoff = h.standoff_m
        self.slow_zone = slow_zone_m
        self.t_start = h.t_start_s
        self.out_of_bounds = False

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return self.p.copy(), self.pdot.copy(), self.pddot.copy()

    def points(self, t: float) -> np.ndarray:
        return np.asarray(self.model.points(self.p))

    def advance(self, t: float, dt: float, seg_a: np.ndarray, seg_b: np.ndarray, gap: float) -> None:
        """Integrate one tick: ``seg_a, seg_b`` (m, (m, 3)) robot capsule axes, ``gap`` (m) current
        true body-to-robot separation."""
        self.out_of_bounds = False
        if t < self.t_start:
            return
        a = self.arr
        p, v = self.p, self.pdot
        pts = self.model.points(p)
        wrist = pts[5]
        # nearest robot point to the right wrist (on the capsule axes)
        ab = seg_b - seg_a
        L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
        s = np.clip(np.einsum("ij,ij->i", wrist - seg_a, ab) / L2, 0, 1)
        cand = seg_a + s[:, None] * ab
        target = cand[int(np.argmin(np.linalg.norm(cand - wrist, axis=1)))]
        k = float(np.clip((gap - self.standoff) / self.slow_zone, 0.0, 1.0))
        vdes = np.zeros(N_DOF)
        # base: turn toward the target, walk forward if far
        to = target[:2] - p[:2]
        dist = float(np.linalg.norm(to))
        heading_des = math.atan2(to[1], to[0])
        err = (heading_des - p[2] + math.pi) % (2 * math.pi) - math.pi
        vdes[2] = float(np.clip(2.0 * err, a["vel_min"][2], a["vel_max"][2]))
        reach = self.model.dimensions.arm_length + 0.1
        remaining = max(dist - reach, 0.0)
        v_fwd = min(a["vel_max"][0], math.sqrt(2 * a["acc_max"][0] * remaining)) * k * max(math.cos(err), 0.0)
        c, sn = math.cos(p[2]), math.sin(p[2])
        vdes[0], vdes[1] = c * v_fwd, sn * v_fwd
        # right arm: J+ of the wrist toward the target
        J = self.model.point_jacobians(p)[5][:, 4:8]
        e = target - wrist
        n = float(np.linalg.norm(e))
        if n > 1e-6:
            qd = np.linalg.lstsq(J, e / n, rcond=1e-3)[0]
            m = np.max(np.abs(qd) / a["vel_max"][4:8])
            if m > 0:
                vdes[4:8] = k * qd / m
        vdes[3] = k * float(np.clip(0.5 * (0.4 - p[3]), a["vel_min"][3], a["vel_max"][3]))
        # braking look-ahead toward the position limits (box, and eq. 34b/c at the current angles)
        lo, hi = a["pos_min"].copy(), a["pos_max"].copy()
        for i1, i2, i3 in ((4, 5, 6), (8, 9, 10)):
            (l2, h2), (l3, h3) = shoulder_bounds(p[i1], p[i2])
            lo[i2], hi[i2] = max(lo[i2], float(l2)), min(hi[i2], float(h2))
            lo[i3], hi[i3] = max(lo[i3], float(l3)), min(hi[i3], float(h3))
        acc_brake = np.minimum(np.abs(a["acc_min"]), a["acc_max"])
        for j in range(3, N_DOF):
            room_hi = max(hi[j] - p[j] - 1e-3, 0.0)
            room_lo = max(p[j] - lo[j] - 1e-3, 0.0)
            vdes[j] = float(np.clip(vdes[j], -0.6 * math.sqrt(2 * acc_brake[j] * room_lo),
                                    0.6 * math.sqrt(2 * acc_brake[j] * room_hi)))
        # world-frame base velocity limits in the body frame: accelerate toward vdes at the bounds
        acc = np.clip((vdes - v) / dt, a["acc_min"], a["acc_max"])
        fwd_acc = c * acc[0] + sn * acc[1]
        fwd_acc = float(np.clip(fwd_acc, a["acc_min"][0], a["acc_max"][0]))
        acc[0], acc[1] = c * fwd_acc, sn * fwd_acc
        v_new = v + dt * acc
        p_new = p + dt * v + 0.5 * dt * dt * acc
        proj = np.asarray(self.limits.project_admissible(p_new))
        moved = np.abs(proj - p_new) > 1e-12
        moved[2] = False  # theta wrap is not a limit
        p_new = np.where(moved, proj, p_new)
        v_new = np.where(moved, 0.0, v_new)
        p_new[2] = proj[2]
        if moved.any() and np.any(np.abs(v[moved]) > dt * np.maximum(np.abs(a["acc_max"][moved]), 1e-9) + 1e-12):
            self.out_of_bounds = True
        self.pddot = (v_new - v) / dt
        self.p, self.pdot = p_new, v_new

    def freeze(self) -> None:
        """Last resort: stop dead (counts as out of bounds if it was moving)."""
        if np.any(np.abs(self.pdot) > 1e-9):
            self.out_of_bounds = True
        self.pdot = np.zeros(N_DOF)
        self.pddot = np.zeros(N_DOF)


@dataclass(frozen=True, eq=False)
class PlacedReplay:
    """Recorded skeleton points with a rigid placement: ``R_z(yaw) x + translation``, time offset."""

    times: np.ndarray
    samples: np.ndarray  # (T, 9, 3)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def points(self, t: float) -> np.ndarray:
        ts = self.times
        tt = min(max(float(t), float(ts[0])), float(ts[-1]))
        k = min(max(int(np.searchsorted(ts, tt, side="right")) - 1, 0), ts.size - 2)
        w = (tt - ts[k]) / (ts[k + 1] - ts[k])
        return (1 - w) * self.samples[k] + w * self.samples[k + 1]


def replay_motion(h: HumanConfig, where: str) -> PlacedReplay:
    """Load a recording with the readers of ``safe_traj.human.recordings`` and place it rigidly."""
    if not h.file:
        raise ConfigurationError(f"{where}.file: required for behaviour = \"replay\"")
    path = Path(h.file)
    if not path.is_file():
        raise ConfigurationError(f"{where}.file: recording not found: {str(path)!r}")
    try:
        from safe_traj.human import recordings  # type: ignore[attr-defined]
    except ImportError as exc:
        raise ConfigurationError(f"{where}: replay needs safe_traj.human.recordings, which is not available ({exc})") from exc
    rec = _read_recording(recordings, path, h.format, where)
    times = np.asarray(getattr(rec, "times", getattr(rec, "t", None)), float).reshape(-1)
    pts = np.array(rec.points if not callable(getattr(rec, "points", None)) else rec.points(), dtype=float)
    valid = getattr(rec, "valid", None)
    if valid is not None and np.shape(valid) == pts.shape[:2]:
        pts[~np.asarray(valid, bool)] = np.nan  # glitched samples are not the truth: held at the last valid value
    if pts.ndim != 3 or pts.shape[1:] != (N_POINTS, 3) or pts.shape[0] != times.size or times.size < 2:
        raise ConfigurationError(f"{where}.file: recording has points {pts.shape}, expected (T, 9, 3)")
    yaw = math.radians(h.yaw_deg)
    R = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    placed = pts @ R.T + np.asarray(h.translation)
    keep = np.concatenate([[True], np.diff(times) > 0])
    return PlacedReplay(times[keep] - times[0] - h.time_offset_s, placed[keep])


def _read_recording(recordings: Any, path: Path, fmt: str, where: str) -> Any:
    """Call whichever reader the recordings package offers for this file."""
    names = []
    if fmt in ("auto",):
        names = ["load_recording", "read_recording", "load", "read"]
        names += ["read_bvh", "load_bvh"] if path.suffix.lower() == ".bvh" else ["read_vicon_csv", "load_vicon_csv"]
    elif fmt == "bvh":
        names = ["read_bvh", "load_bvh", "load_recording", "read_recording"]
    else:
        names = ["read_vicon_csv", "load_vicon_csv", "load_recording", "read_recording"]
    for n in names:
        fn = getattr(recordings, n, None)
        if callable(fn):
            try:
                rec = fn(path)
            except ConfigurationError:
                raise
            except Exception as exc:  # reader-specific errors become one-line config errors
                raise ConfigurationError(f"{where}.file: cannot read {str(path)!r}: {exc}") from exc
            to_sk = getattr(rec, "skeleton", None) or getattr(rec, "to_skeleton", None)
            if callable(to_sk) and getattr(rec, "points", None) is None:
                rec = to_sk()
            return rec
    raise ConfigurationError(f"{where}: safe_traj.human.recordings has no reader for {str(path)!r} (format {fmt})")
