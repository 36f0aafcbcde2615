"""The pick-and-place cell of Ragaglia et al. section 6, described by a validated TOML file.

A :class:`Scenario` is everything a run depends on besides its seed: the cell (IRB 140 at the
world origin, a rack with metal pieces, a plastic box, a table; axis-aligned boxes, m), the
task (pick each piece, place it in the box, as a :class:`~safe_traj.sim.path.PickAndPlacePath`
with the quintic timing law and a downward tool), the controller, the occupancy predictor, the
sensing chain and the people in the cell with their behaviours.

The default scene (:data:`DEFAULT_SCENARIO_TOML`, ``safe-traj run`` without ``--config``) is the
experiment of Ragaglia et al. section 5 (Fig. 14-16): while the robot picks two pieces from the rack and
places them in the box (a 12.1 s nominal cycle), one worker (``scripted``, variant ``reach_in``) walks from
0.5 m behind the table to its far edge, leaning over it, and reaches with the right arm into the shared
area above the robot's rack -> box path (wrist about 0.45 m from the base, 0.2 m toward the box), holds
there 2 s, straightens up and leaves sideways, within the Table 1 limits throughout. The verified QP
deviates around the predicted volumes (their paper: 0.221 m) and places both pieces; speed scaling
(``--controller scaling``) stops instead. The seed varies the worker's start (+-0.1 m), heading, start
time, pace, hold and reach angles (:meth:`HumanConfig.jittered`).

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
walking in the Table 1 limits), ``preset`` (a TOML written by ``safe-traj fit``, relative to the
scenario file, or ``pereira2017`` / ``iso13855``: every predictor's parameters and the human limits).
``[sensing]`` ``mode`` (``fusion``: simulated depth sensors + Kalman fusion; ``truth``: the documented
fallback, ground truth + bounded noise), ``sensors`` (count),
``rate_hz``, ``latency_s``, ``noise_m``, ``dropout_prob``, ``outlier_prob``, ``truth_position_error_m``,
``truth_velocity_error_mps``. ``[[human]]`` (zero or more): ``behaviour`` (:data:`BEHAVIOURS`),
``variant`` (scripted: :data:`SCRIPTED_VARIANTS`), ``start`` ``[x, y]`` (m), ``heading_deg``,
``t_start_s``, ``stature_m``, ``standoff_m`` (adversarial), ``adversary`` (:data:`ADVERSARIES`, default
``cautious``), ``speed_mps`` (initial forward walking speed of an adversary), ``trigger_m`` (hider: distance
of a link that makes it step in), ``jitter`` (default true: the run's seed varies the start, heading,
timing, speeds and the scripted variant's parameters; false: exactly as written), ``file``/``format``/``translation``/
``yaw_deg``/``time_offset_s`` (replay).
``[robot]``: ``name`` (``irb140`` default | ``ur5`` | ``panda``, :mod:`safe_traj.robot.presets`) or
``urdf`` + ``tcp_frame`` (capsules fitted to its meshes) or ``links`` (a links TOML from
``safe-traj capsules``); ``seed`` (IK seed of the first waypoint, rad), ``capsule_margin_m``.
The reach of robots other than the IRB 140 is checked when the run starts
(:mod:`safe_traj.sim.reach`: the default cell is moved into reach, a user's cell is rejected).

The behaviours themselves (scripted keyframes, replay, the adversary) are motion sources in
:mod:`safe_traj.sim.motion`; this module is configuration and parsing only.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from safe_traj.errors import ConfigurationError
from safe_traj.sim.path import PickAndPlacePath

CONTROLLERS: tuple[str, ...] = ("qp", "qp-unverified", "scaling", "qp+shield")
#: predictor names accepted by ``[predictor].name`` / ``--predictor``; ``combined`` is the
#: per-link tightest-of-models combination of every available model.
PREDICTORS: tuple[str, ...] = ("ragaglia", "ragaglia_pos", "acc", "vel", "pos", "cartesian", "iso", "js", "combined")
#: ``throw`` (issue 14): a reach toward the robot faster than Table 1 (safe_traj/sim/motion/throw.py)
BEHAVIOURS: tuple[str, ...] = ("none", "scripted", "replay", "adversarial", "throw")
SCRIPTED_VARIANTS: tuple[str, ...] = ("reach", "reach_both", "lean", "walk_by", "reach_in")
#: adversaries of ``behaviour = "adversarial"`` (``adversary = NAME`` or ``--behaviour adversarial:NAME``),
#: motion sources in :mod:`safe_traj.sim.motion` (bounded.py); plain ``adversarial`` is ``cautious``.
ADVERSARIES: tuple[str, ...] = ("cautious", "greedy", "lunge", "hider")
SENSING_MODES: tuple[str, ...] = ("fusion", "truth")
#: [sensing].preset: the rigs of safe_traj.sim.sensors.RIG_PRESETS, or "custom"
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
# ground truth delayed by latency_s with bounded noise and exactly those bounds (see safe_traj/sim/loop.py:
# with the fusion's 3-sigma bounds, ~0.12 m and ~0.66 m/s, the predicted volumes still stop the
# robot near the worker, so the default demonstrates the controllers with the bounded-noise model)
mode = "truth"
preset = "paper_rig"   # fusion devices (safe_traj.sim.sensors.RIG_PRESETS): paper_rig = Kinect v1 + Xtion;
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

# The worker of Ragaglia et al. section 5 (Fig. 14-16): walks up to the table's far edge leaning over it
# and reaches with the right arm into the robot's rack -> box path (wrist ~0.45 m from the base, over the
# box side of the transfer), holds 2 s, straightens up and leaves sideways; within Table 1 throughout.
[[human]]
behaviour = "scripted"
variant = "reach_in"
start = [1.60, 0.0]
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

    def boolean(self, key: str, default: bool) -> bool:
        v = self.raw(key, default)
        if not isinstance(v, bool):
            raise self._err(key, f"must be true or false, got {v!r}")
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
    #: ``safe-traj fit`` preset TOML (or ``pereira2017`` / ``iso13855``) parameterising every
    #: predictor and the human limits (:func:`safe_traj.sim.occupancy.make_predictors`); None = defaults
    preset: str | None = None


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
    adversary: str = "cautious"
    speed_mps: float = 0.0
    trigger_m: float = 0.6
    jitter: bool = True
    pace: float = 1.0
    hold_scale: float = 1.0
    reach_offset_rad: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    def jittered(self, rng: np.random.Generator) -> "HumanConfig":
        """This person as the seed varies them (``jitter = true``): start +-0.10 m per axis, heading
        +-8 deg, start time + [0, 0.6] s, stature +-0.04 m, an adversary's speed x [0.85, 1], a
        script's pace x [1, 1.3] (slower only: the script stays within the bounds it was checked
        against), holds x [0.7, 1.3], reach angles +-0.08 rad. ``jitter = false``: unchanged."""
        if not self.jitter:
            return self
        u = rng.uniform
        return replace(self,
                       start=(self.start[0] + u(-0.1, 0.1), self.start[1] + u(-0.1, 0.1)),
                       heading_deg=self.heading_deg + u(-8.0, 8.0),
                       t_start_s=self.t_start_s + u(0.0, 0.6),
                       stature_m=float(np.clip(self.stature_m + u(-0.04, 0.04), 1.4, 2.1)),
                       speed_mps=self.speed_mps * u(0.85, 1.0),
                       pace=self.pace * u(1.0, 1.3),
                       hold_scale=self.hold_scale * u(0.7, 1.3),
                       reach_offset_rad=tuple(float(x) for x in np.asarray(self.reach_offset_rad) + u(-0.08, 0.08, 4)))
    file: str | None = None
    format: str = "auto"
    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    time_offset_s: float = 0.0


@dataclass(frozen=True)
class RobotConfig:
    """``[robot]``: a preset ``name`` (:data:`safe_traj.robot.presets.ROBOT_NAMES`), or ``urdf``
    (+ ``tcp_frame``; capsules fitted to its meshes) or ``links`` (a links TOML, + optional ``urdf``);
    ``seed``: optional IK seed (rad) of the first waypoint; ``capsule_margin_m`` for fitted capsules."""

    name: str = "irb140"
    urdf: str | None = None
    links: str | None = None
    tcp_frame: str | None = None
    seed: tuple[float, ...] | None = None
    capsule_margin_m: float = 0.01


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
    robot: RobotConfig = RobotConfig()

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
                raise ConfigurationError(f"--behaviour must be one of {', '.join(BEHAVIOURS)} "
                                         f"(scripted:VARIANT, adversarial:ADVERSARY allowed); got {behaviour!r}")
            if variant and not ((name == "scripted" and variant in SCRIPTED_VARIANTS)
                                or (name == "adversarial" and variant in ADVERSARIES)):
                raise ConfigurationError(f"--behaviour {behaviour!r}: variants are scripted:{{{','.join(SCRIPTED_VARIANTS)}}} "
                                         f"and adversarial:{{{','.join(ADVERSARIES)}}}")
            if name == "none":
                humans: tuple[HumanConfig, ...] = ()
            else:
                base = s.humans or (HumanConfig(),)
                if name == "adversarial":
                    humans = tuple(replace(h, behaviour=name, adversary=variant or h.adversary) for h in base)
                else:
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
        labels = [h.behaviour + (f":{h.variant}" if h.behaviour == "scripted" else
                                 f":{h.adversary}" if h.behaviour == "adversarial" else "") for h in self.humans]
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

    robot = _parse_robot(root.table("robot"), source)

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
        if robot == RobotConfig() and not 0.25 <= math.hypot(r, v[2] - 0.352) <= 0.80:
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
                           backward_speed=t.number("backward_speed", 0.0, 0.0, 2.0, unit="m/s"),
                           preset=t.string("preset", None))
    if pred.preset is not None and not pred.preset.strip():
        raise ConfigurationError(f"{source}: [predictor].preset: must be a file name, got {pred.preset!r}")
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
                adversary=ht.choice("adversary", "cautious", ADVERSARIES),
                speed_mps=ht.number("speed_mps", 0.0, 0.0, 0.8, unit="m/s"),
                trigger_m=ht.number("trigger_m", 0.6, 0.0, 5.0, lo_open=True, unit="m"),
                jitter=ht.boolean("jitter", True),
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
    return Scenario(run, cell, task, ctrl, pred, sens, tuple(humans), source, robot)


def _parse_robot(t: _Table, source: str) -> RobotConfig:
    """``[robot]`` (other robots' reach is checked by :mod:`safe_traj.sim.reach` when the run starts)."""
    from safe_traj.robot.presets import ROBOT_NAMES

    name = t.choice("name", "irb140", ROBOT_NAMES)
    urdf, links, tcp = t.string("urdf", None), t.string("links", None), t.string("tcp_frame", None)
    raw_seed = t.raw("seed", None)
    seed = None
    if raw_seed is not None:
        if not isinstance(raw_seed, list) or not 1 <= len(raw_seed) <= 12:
            raise ConfigurationError(f"{source}: [robot].seed: must be a list of joint angles (rad), got {raw_seed!r}")
        seed = t.vector("seed", (), len(raw_seed), -10.0, 10.0)
    margin = t.number("capsule_margin_m", 0.01, 0.0, 0.2, unit="m")
    t.done()
    if (urdf or links) and "name" in t.data:
        raise ConfigurationError(f"{source}: [robot]: give either name or urdf/links, not both")
    if urdf and not links and not tcp:
        raise ConfigurationError(f"{source}: [robot].tcp_frame: required with [robot].urdf")
    if tcp and links:
        raise ConfigurationError(f"{source}: [robot].tcp_frame: the links file names its own tcp_frame")
    return RobotConfig(name="custom" if (urdf or links) else name, urdf=urdf, links=links, tcp_frame=tcp,
                       seed=seed, capsule_margin_m=margin)


def default_scenario() -> Scenario:
    """The embedded default scenario (:data:`DEFAULT_SCENARIO_TOML`)."""
    return parse_scenario(DEFAULT_SCENARIO_TOML, "<default scenario>")


def load_scenario(path: str | Path | None = None) -> Scenario:
    """Read a scenario TOML file (``None``: the embedded default). Relative replay, robot and
    preset paths are resolved against the file's folder."""
    if path is None:
        return default_scenario()
    p = Path(path)
    try:
        text = p.read_text()
    except FileNotFoundError as exc:
        raise ConfigurationError(f"scenario file not found: {str(p)!r}") from exc
    except (IsADirectoryError, PermissionError, UnicodeDecodeError) as exc:
        raise ConfigurationError(f"scenario file {str(p)!r} cannot be read: {exc}") from exc
    return resolve_relative_paths(parse_scenario(text, repr(str(p))), p.parent)


def resolve_relative_paths(sc: Scenario, base: str | Path) -> Scenario:
    """``sc`` with its relative replay files (``[human].file``), ``[robot]`` ``urdf`` / ``links`` and
    ``[predictor].preset`` file resolved against the folder ``base`` (the scenario or campaign
    file's folder); absolute paths and the named presets are kept."""
    b = Path(base)
    humans = tuple(replace(h, file=str((b / h.file).resolve())) if h.file and not Path(h.file).is_absolute() else h
                   for h in sc.humans)
    rb = sc.robot
    rb = replace(rb, **{k: str((b / getattr(rb, k)).resolve()) for k in ("urdf", "links")
                        if getattr(rb, k) and not Path(getattr(rb, k)).is_absolute()})
    pred = sc.predictor
    if pred.preset and pred.preset not in _NAMED_PRESETS and not Path(pred.preset).is_absolute():
        pred = replace(pred, preset=str((b / pred.preset).resolve()))
    return replace(sc, humans=humans, robot=rb, predictor=pred)


#: presets named by ``[predictor].preset`` that are not files (:func:`safe_traj.human.occupancy.preset.load_preset`)
_NAMED_PRESETS = ("pereira2017", "iso13855")
