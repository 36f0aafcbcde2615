"""The closed loop, every 4 ms: human motion -> depth sensors -> fusion -> occupancy -> controller -> robot.

One tick at time ``t = k Δt``:

1. **ground truth**: every human's skeleton points (scripted keyframes, recorded replay, or the
   closed-loop adversary) and the true body (Table 2 capsules);
2. **sensing**: ``sensing.mode = "fusion"``: simulated depth sensors
   (:mod:`safe_traj.sim.sensors`, robot links as occluders) feed the Kalman fusion
   (:mod:`safe_traj.human.fusion.tracker`), one estimate per tracked person.
   ``sensing.mode = "truth"`` (documented fallback): the ground truth delayed by the sensing
   latency with bounded noise (uniform in a ball of ``truth_position_error_m`` /
   ``truth_velocity_error_mps``) and exactly those bounds as the estimate's error bounds;
3. **occupancy**: every ``predictor.period_s`` the chosen predictor(s) compute the occupancy
   from the latest estimate of every person over ``[0, (t - t_est) + T_s + latency + period +
   Δt]`` (absolute times after the estimate): it encloses the person from now until the robot
   can have stopped, for every tick until the next prediction (the elapsed time is added). A
   person whose track is lost keeps being predicted from the last estimate with the growing
   elapsed time (sound under the model's bounds);
4. **controller**: ``qp`` (eq. 66 with :class:`~safe_traj.sim.path.ProgressClock`),
   ``scaling`` (:mod:`safe_traj.robot.controller.scaling`) or ``qp+shield``
   (:mod:`safe_traj.robot.controller.shield`);
5. **robot**: ideal tracking of the references of eqs. (68)-(69): the next state is the command's.

**Default sensing.** The embedded scenario uses ``mode = "truth"`` (ground truth delayed by the
latency, with bounded noise and exactly those bounds). With ``--sensing fusion`` the full chain of
simulated depth sensors and the Kalman fusion runs: its 3-sigma bounds still inflate the Ragaglia
volumes over the 0.43 s horizon enough that the robot is stopped about 24 % of the time near the
worker and does not finish the cycle in the default scenario (0 of 2 pieces, 0 contacts,
0 violations; ``safe-traj run --sensing fusion``), against 2 of 2 with truth sensing. The two
fusion knobs are exposed in ``[sensing]``.

A run is a pure function of ``(scenario, seed)``: every random draw comes from generators
seeded from ``seed`` (sensors, truth noise), nothing reads the clock except the tick timers,
which are measurements, not inputs. Metrics and files: :mod:`safe_traj.sim.metrics`.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np
import pinocchio as pin

from safe_traj.errors import ConfigurationError
from safe_traj.sim import metrics as M
from safe_traj.sim.path import PickAndPlacePath, ProgressClock
from safe_traj.sim.motion.adversaries import make_adversary
from safe_traj.sim.motion.bounded import Adversary, AdversaryParams
from safe_traj.sim.motion.keyframe import KeyframeMotion, scripted_motion
from safe_traj.sim.motion.replay import ReplayMotion, replay_motion
from safe_traj.sim.scenario import HumanConfig, Scenario
from safe_traj.geometry.distance import segments_points_distance
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import (
    BODY_PARTS, N_DOF, N_POINTS, PART_POINTS, POINTS, TABLE2_RADII, HumanDimensions, HumanModel, inverse_kinematics,
)
from safe_traj.human.state import HumanEstimate
from safe_traj.robot.constraints.safety import SafetyParameters
from safe_traj.robot.controller import ControllerParameters, SafeTrajectoryController
from safe_traj.robot.controller.controller import BRAKE_EXCEPTION, BRAKE_INFEASIBLE, BRAKE_NONFINITE, BRAKE_SOLVER_FAILURE, BRAKE_VERIFICATION
from safe_traj.robot.controller.scaling import ScalingController, ScalingParameters
from safe_traj.robot.controller.shield import ShieldedController, ShieldParameters
from safe_traj.robot.inverse_kinematics import solve_ik
from safe_traj.robot.model import RobotModel

QP_FAILURE_STATUSES = {BRAKE_INFEASIBLE, BRAKE_SOLVER_FAILURE, BRAKE_VERIFICATION, BRAKE_NONFINITE, BRAKE_EXCEPTION}
#: joint configuration used to seed the IK of the first waypoint (elbow up, wrist down)
IRB140_SEED = np.array([-0.6, 0.3, 0.0, 0.0, 1.2, 0.0])


# ============================================================================ predictors
def make_predictors(name: str, limits: HumanLimits) -> list[Any]:
    """Occupancy predictors for ``[predictor].name`` (raises ConfigurationError if unavailable).

    ``combined`` = every available model; their volumes share the groups ``h{id}/{part}`` so the
    controller uses the tightest model per robot link (the combination module is used when
    present).
    """
    def ragaglia(velocity_only: bool) -> Any:
        from safe_traj.human.occupancy.ragaglia import RagagliaParams, RagagliaPredictor

        return RagagliaPredictor(RagagliaParams(limits=limits, velocity_only=velocity_only))

    def cartesian(models: tuple[str, ...], name_: str) -> Any:
        from safe_traj.human.occupancy.cartesian import CartesianPredictor

        return CartesianPredictor(models=models, name=name_)

    def iso() -> Any:
        from safe_traj.human.occupancy.iso13855 import Iso13855Predictor

        return Iso13855Predictor()

    def js() -> Any:
        from safe_traj.human.occupancy.joint_space import JointSpacePredictor

        return JointSpacePredictor()

    factories: dict[str, Callable[[], Any]] = {
        "ragaglia": lambda: ragaglia(False), "ragaglia_pos": lambda: ragaglia(True),
        "acc": lambda: cartesian(("acc",), "acc"), "vel": lambda: cartesian(("vel",), "vel"),
        "pos": lambda: cartesian(("pos",), "pos"), "cartesian": lambda: cartesian(("acc", "vel", "pos"), "cartesian"),
        "iso": iso, "js": js,
    }
    if name == "combined":
        out = []
        for n in ("ragaglia", "cartesian", "js"):
            try:
                out.append(factories[n]())
            except ImportError:
                continue  # a model missing from this build is left out (reported by its absence in the volumes)
        if not out:
            raise ConfigurationError("predictor 'combined': no occupancy model is available")
        try:
            from safe_traj.human.occupancy.combination import CombinedPredictor

            return [CombinedPredictor(out)]
        except ImportError:
            return out
    if name not in factories:
        raise ConfigurationError(f"unknown predictor {name!r}")
    try:
        return [factories[name]()]
    except ImportError as exc:
        raise ConfigurationError(f"predictor {name!r} is not available in this build: {exc}") from exc


# ============================================================================ humans (ground truth)
def body_volumes(points: np.ndarray, human_id: int = 0) -> list[SweptVolume]:
    """The true body from skeleton points: Table 2 radii on the parts of ``PART_POINTS``."""
    return [SweptVolume(points[list(PART_POINTS[p])], TABLE2_RADII[p], part=p, model="body", group=None)
            for p in BODY_PARTS]


class HumanAgent:
    """One person's ground truth: points at t, the joint state when the source has one."""

    def __init__(self, cfg: HumanConfig, index: int, limits: HumanLimits, dt: float = 0.004,
                 rng: np.random.Generator | None = None) -> None:
        self.cfg = cfg
        self.index = index
        self.limits = limits
        where = f"[human.{index}]"
        self.adversary: Adversary | None = None
        self.keyframes: KeyframeMotion | None = None
        self.replay: ReplayMotion | None = None
        if cfg.behaviour == "scripted":
            self.keyframes = scripted_motion(cfg, limits, where)
        elif cfg.behaviour == "adversarial":
            extra: dict[str, float] = {}
            if cfg.adversary == "cautious":
                extra["standoff_m"] = cfg.standoff_m
            elif cfg.adversary == "hider":
                extra["trigger_m"] = cfg.trigger_m
            params = AdversaryParams(start=cfg.start, heading=math.radians(cfg.heading_deg), speed=cfg.speed_mps,
                                     t_start=cfg.t_start_s, stature=cfg.stature_m)
            self.adversary = make_adversary(cfg.adversary, params, limits, dt,
                                            rng if rng is not None else np.random.default_rng(0), **extra)
        elif cfg.behaviour == "replay":
            self.replay = replay_motion(cfg, where)
        else:
            raise ConfigurationError(f"{where}.behaviour: {cfg.behaviour!r} has no motion")
        self._last = None
        self._hist: deque[tuple[float, np.ndarray]] = deque(maxlen=3)

    @property
    def has_joint_state(self) -> bool:
        return self.replay is None

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
        if self.keyframes is not None:
            return self.keyframes.state(t)
        if self.adversary is not None:
            return self.adversary.state(t)
        return None

    def points(self, t: float) -> np.ndarray:
        if self.keyframes is not None:
            pts = self.keyframes.points(t)
        elif self.adversary is not None:
            pts = self.adversary.points(t)
        else:
            pts = np.array(self.replay.points(t), dtype=float)  # type: ignore[union-attr]
            bad = ~np.all(np.isfinite(pts), axis=1)
            if bad.any():  # a recording gap: hold the last finite position of that point
                if self._last is None:
                    pts[bad] = np.nanmean(pts[~bad], axis=0) if (~bad).any() else 0.0
                else:
                    pts[bad] = self._last[bad]
        self._last = pts
        return pts

    def model(self) -> HumanModel:
        if self.keyframes is not None:
            return self.keyframes.model
        if self.adversary is not None:
            return self.adversary.model
        return HumanModel(HumanDimensions.from_stature(self.cfg.stature_m))

    def replay_joint_state(self, t: float, pts: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, HumanDimensions] | None:
        """IK of the recorded points and finite-difference rates (replay only)."""
        try:
            p, dims = inverse_kinematics(pts)
        except Exception:  # noqa: BLE001 - degenerate recorded frame
            return None
        if self._hist:
            t0, p0 = self._hist[-1]
            d = p - p0
            d[2] = (d[2] + np.pi) % (2 * np.pi) - np.pi
            v = d / max(t - t0, dt)
        else:
            v = np.zeros(N_DOF)
        a = np.zeros(N_DOF)
        if len(self._hist) >= 2:
            (ta, pa), (tb, pb) = self._hist[-2], self._hist[-1]
            db = pb - pa
            db[2] = (db[2] + np.pi) % (2 * np.pi) - np.pi
            vb = db / max(tb - ta, dt)
            a = (v - vb) / max(t - tb, dt)
        self._hist.append((t, p))
        return p, v, a, dims

    def out_of_bounds(self, p: np.ndarray, v: np.ndarray, a: np.ndarray) -> bool:
        arr = self.limits.arrays()
        if not self.limits.is_admissible(p, tol=1e-3):
            return True
        c, s = math.cos(p[2]), math.sin(p[2])
        for X, lo, hi in ((v, arr["vel_min"], arr["vel_max"]), (a, arr["acc_min"], arr["acc_max"])):
            Y = np.concatenate([[c * X[0] + s * X[1], -s * X[0] + c * X[1]], X[2:]])
            if np.any(Y < lo - 1e-6) or np.any(Y > hi + 1e-6):
                return True
        return False


# ============================================================================ estimation
class _TruthEstimator:
    """Documented fallback: ground truth delayed by the latency, bounded noise, exact bounds."""

    def __init__(self, scenario: Scenario, agents: list[HumanAgent], rng: np.random.Generator, dt: float) -> None:
        s = scenario.sensing
        self.e_p = s.truth_position_error_m
        self.e_v = s.truth_velocity_error_mps
        self.delay = int(round(s.latency_s / dt))
        self.rng = rng
        self.dt = dt
        self.hist: list[deque] = [deque(maxlen=self.delay + 1) for _ in agents]

    def _ball(self, radius: float, n: int) -> np.ndarray:
        d = self.rng.normal(size=(n, 3))
        d /= np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        return d * radius * self.rng.random((n, 1)) ** (1.0 / 3.0)

    def step(self, t: float, snapshots: list[tuple[np.ndarray, tuple | None, HumanModel]]) -> list[HumanEstimate]:
        out = []
        for i, (pts, js, model) in enumerate(snapshots):
            self.hist[i].append((t, pts, js, model))
            if len(self.hist[i]) < self.delay + 1 and self.delay > 0:
                tt, pts0, js0, model0 = self.hist[i][0]
            else:
                tt, pts0, js0, model0 = self.hist[i][0]
            if js0 is None:
                continue
            p, v, a, dims = js0
            hm = model0 if dims is None else HumanModel(dims)
            P, V, A = hm.point_kinematics(p, v, a)
            if dims is not None:  # replay: the recorded points themselves, not the model's FK
                P = pts0
            noise_p = self._ball(self.e_p, N_POINTS)
            noise_v = self._ball(self.e_v, N_POINTS)
            out.append(HumanEstimate(tt, i, p, v, a, hm.dimensions, P + noise_p, V + noise_v, A,
                                     position_error_bound=self.e_p, velocity_error_bound=self.e_v))
        return out


def default_sensor_specs(scenario: Scenario) -> list[Any]:
    """``sensing.sensors`` depth sensors on an arc 2.7 m from the shared area, 2.2 m high, looking at it,
    with capture phases spread over one frame period (unsynchronised, as in Ragaglia et al. 4.1.1)."""
    from safe_traj.sim.sensors import looking_at

    s = scenario.sensing
    n = s.sensors
    target = np.array([1.2, 0.0, 1.0])
    specs = []
    for i in range(n):
        ang = math.radians(-55.0 + (110.0 * i / (n - 1) if n > 1 else 55.0))
        pos = target + np.array([2.7 * math.cos(ang), 2.7 * math.sin(ang), 1.2])
        specs.append(looking_at(pos, target, rate_hz=s.rate_hz, phase_s=i / (s.rate_hz * n), latency_s=s.latency_s,
                                noise_m=s.noise_m, dropout_prob=s.dropout_prob, outlier_prob=s.outlier_prob,
                                range_max=6.0, fov_h=math.radians(80.0), fov_v=math.radians(65.0)))
    return specs


# ============================================================================ controllers
class _Controller:
    """Uniform adapter over the three controllers: ``step -> (StepResult, path_time, extras)``."""

    def __init__(self, name: str, model: RobotModel, path: PickAndPlacePath, scenario: Scenario) -> None:
        c = scenario.controller
        dt = scenario.run.dt
        safety = SafetyParameters(braking_time=c.braking_time, safety_margin=c.safety_margin)
        self.name = name
        self.path = path
        if name == "scaling":
            self.scaling = ScalingController(model, path, ScalingParameters(dt=dt, safety=safety))
        else:
            self.qp = SafeTrajectoryController(model, ControllerParameters(dt=dt, safety=safety))
            self.clock = ProgressClock(path, lag_free=c.lag_free_m, lag_stop=c.lag_stop_m)
            if name == "qp+shield":
                self.shield = ShieldedController(self.qp, ShieldParameters(dt=dt, chunk_ticks=c.shield_chunk_ticks))

    @property
    def path_time(self) -> float:
        return self.scaling.path_time if self.name == "scaling" else self.clock.t

    def step(self, q: np.ndarray, v: np.ndarray, volumes: list[SweptVolume], tcp: np.ndarray, dt: float,
             valid_for: float) -> tuple[Any, float, bool]:
        if self.name == "scaling":
            res = self.scaling.step(q, v, volumes)
            return res, self.scaling.scale, False
        ref = self.clock.reference(dt, tcp)
        if self.name == "qp+shield":
            res = self.shield.step(q, v, volumes, ref, valid_for=valid_for)
            return res, self.clock.rate, self.shield.last_override
        return self.qp.step(q, v, volumes, ref), self.clock.rate, False


# ============================================================================ the run
@dataclass
class RunResult:
    """Outcome of :func:`run_simulation`: the metrics dict, the run folder (if any), the columns."""

    metrics: dict[str, Any]
    out_dir: Path | None
    columns: dict[str, np.ndarray] = field(repr=False, default_factory=dict)


def _volume_json(v: SweptVolume) -> dict[str, Any]:
    return {"part": v.part, "model": v.model, "group": v.group, "radius": round(float(v.radius), 5),
            "vertices": np.round(v.vertices, 4).tolist()}


def polyline_distance(path: PickAndPlacePath, x: np.ndarray) -> float:
    """Distance (m) from a point to the nominal TCP path (its straight segments), exact."""
    w = path.waypoints
    d = segments_points_distance(w[:-1], w[1:], np.broadcast_to(x, (len(w) - 1, 3)))
    return float(d.min())


def run_simulation(scenario: Scenario, seed: int = 0, out_dir: str | Path | None = None,
                   observer: Callable[[dict[str, Any]], None] | None = None, observe_every: int = 10,
                   max_duration_s: float | None = None, progress: bool = False) -> RunResult:
    """Simulate one run (module docstring); write the run folder if ``out_dir`` is given.

    Raises ConfigurationError for a scenario that cannot be built (unknown predictor, replay
    file missing, unreachable first waypoint). KeyboardInterrupt and crashes still write the
    files, marked ``partial: true``, then propagate.
    """
    if not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ConfigurationError(f"seed must be a non-negative integer, got {seed!r}")
    seed = int(seed)
    dt = scenario.run.dt
    t_end = scenario.run.max_duration_s if max_duration_s is None else float(max_duration_s)
    ctrl_cfg, pred_cfg, sens = scenario.controller, scenario.predictor, scenario.sensing
    model = RobotModel.irb140()
    path = scenario.task_path()
    limits = HumanLimits.ragaglia2018(backward_speed=pred_cfg.backward_speed)
    predictors = make_predictors(pred_cfg.name, limits)
    # every random draw from the seed (SeedSequence children: 0 sensors, 1 truth noise, 2 the people's
    # jitter, 3 the adversaries' sampling): same seed, same run, bit for bit
    rng_root = np.random.SeedSequence(seed)
    rng_sensors, rng_truth, rng_people, rng_adv = rng_root.spawn(4)
    people = [h.jittered(np.random.default_rng(c)) for h, c in zip(scenario.humans, rng_people.spawn(len(scenario.humans)))]
    agents = [HumanAgent(h, i, limits, dt, np.random.default_rng(c))
              for (i, h), c in zip(enumerate(people), rng_adv.spawn(len(people)))]
    try:
        q = solve_ik(model, pin.SE3(path.rotation, path.waypoints[0]), IRB140_SEED)
    except Exception as exc:
        raise ConfigurationError(f"the first waypoint {path.waypoints[0].tolist()} is not reachable: {exc}") from exc
    v = np.zeros(model.nq)
    controller = _Controller(ctrl_cfg.name, model, path, scenario)
    tracker = rig = None
    truth_est = None
    if agents and sens.mode == "fusion":
        from safe_traj.sim.sensors import SensorRig
        from safe_traj.human.fusion.kalman import FusionModel, FusionParams
        from safe_traj.human.fusion.tracker import HumanTracker

        rig = SensorRig(default_sensor_specs(scenario), seed=int(rng_sensors.generate_state(1)[0]))
        fm = FusionModel(HumanModel(), limits, FusionParams(dt=dt, point_noise_m=max(sens.noise_m, 1e-3),
                                                       bound_sigma=sens.fusion_bound_sigma,
                                                       covariance_inflation=sens.fusion_covariance_inflation),
                         n_sensors=sens.sensors)
        tracker = HumanTracker(fm, max_tracks=len(agents))
    elif agents:
        truth_est = _TruthEstimator(scenario, agents, np.random.default_rng(rng_truth), dt)
    latency = sens.latency_s
    horizon = ctrl_cfg.braking_time + latency + pred_cfg.period_s + dt
    checker_builder = SafetyParameters(braking_time=ctrl_cfg.braking_time, safety_margin=ctrl_cfg.safety_margin)
    data = model.create_data()
    model.forward(data, q, v)
    lengths = np.linalg.norm(data.r_b - data.r_a, axis=1)
    checker = M.RowChecker(model.capsule_radii, lengths, model.moving_capsules, checker_builder.braking_time,
                           checker_builder.safety_margin)
    picks = [np.asarray(p, float) for p in scenario.cell.pieces]
    slots = scenario.box_slots()
    seg_idx = scenario.pick_place_indices()
    picked = [False] * len(picks)
    placed = [False] * len(picks)
    tol = scenario.task.reach_tolerance

    out = Path(out_dir) if out_dir is not None else None
    base_meta = {"controller": ctrl_cfg.name, "predictor": pred_cfg.name, "behaviour": scenario.behaviour_label(),
                 "seed": seed, "pieces_total": len(picks), "sensing": sens.mode, "scenario_source": scenario.source,
                 "n_humans": len(agents), "dt": dt, "braking_time_s": ctrl_cfg.braking_time,
                 "prediction_horizon_s": horizon}
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        M.write_json_atomic(out / "config.json", {"seed": seed, "scenario": scenario.to_dict()})
        M.write_json_atomic(out / "metrics.json", {**base_meta, "partial": True})

    human_cols = []
    for i in range(len(agents)):
        human_cols += [f"h{i}_{pt}_{c}" for pt in POINTS for c in "xyz"]
        human_cols += [f"h{i}_p{j}" for j in range(N_DOF)] + [f"h{i}_pd{j}" for j in range(N_DOF)]
    header = list(M.TICK_COLUMNS) + human_cols
    rows: list[list[Any]] = []
    snapshots: list[dict[str, Any]] = []
    max_dev = -1.0
    max_dev_snapshot: dict[str, Any] | None = None
    counters = dict(contacts=0, contacts_robot_moving=0, contacts_robot_at_rest=0, contacts_joint_moving=0,
                    violations=0, brake_ticks=0, qp_retries=0, qp_failures=0,
                    shield_overrides=0, human_out_of_bounds_ticks=0, untracked_human_ticks=0)
    tick_ms: list[float] = []
    occ_ms: list[float] = []
    fus_ms: list[float] = []
    last_est: dict[int, HumanEstimate] = {}
    volumes: list[SweptVolume] = []
    t_pred = -math.inf
    done_at: float | None = None
    finished = False
    gaps = [math.inf] * len(agents)
    min_true_moving = math.inf
    first_moving_contact: dict[str, Any] | None = None
    k = 0
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(total=round(t_end, 3), unit="s sim", desc="simulating", leave=False,
                       bar_format="{desc}: {n:.1f}/{total:.1f} s simulated [{elapsed}<{remaining}]")
        except ImportError:  # pragma: no cover
            bar = None
    try:
        while k * dt < t_end - 1e-12:
            if bar is not None and k % 50 == 0 and k:
                bar.update(50 * dt)
            t = k * dt
            # ---- 1. ground truth
            truth_pts = [a.points(t) for a in agents]
            bodies = [body_volumes(p, i) for i, p in enumerate(truth_pts)]
            true_d = math.inf
            for i, b in enumerate(bodies):
                gaps[i] = M.true_separation(data.r_a, data.r_b, model.capsule_radii, b)
                true_d = min(true_d, gaps[i])
            moving = bool(np.max(np.abs(v)) > M.STOP_SPEED)
            if moving:
                min_true_moving = min(min_true_moving, true_d)
            contact = true_d <= 0.0
            counters["contacts"] += contact
            counters["contacts_joint_moving"] += contact and moving
            if contact:  # robot-moving: some link point in contact approaches the body (metrics.robot_approach_speed)
                va, vb = data.J_a @ v, data.J_b @ v
                appr = max(M.robot_approach_speed(data.r_a, data.r_b, va, vb, model.capsule_radii, b)[0]
                           for b, g in zip(bodies, gaps) if g <= 0.0)
                robot_moving = appr > M.APPROACH_SPEED
                counters["contacts_robot_moving"] += robot_moving
                counters["contacts_robot_at_rest"] += not robot_moving
                if robot_moving and first_moving_contact is None:
                    first_moving_contact = {"t": t, "approach_speed_mps": appr, "true_distance_m": true_d,
                                            "q": q.tolist(), "qdot": v.tolist()}
            # joint states for out-of-bounds checks and the truth estimator
            oob = False
            snaps = []
            joint_rows = []
            for a, pts in zip(agents, truth_pts):
                js = a.state(t)
                if js is None:
                    r = a.replay_joint_state(t, pts, dt)
                    if r is not None:
                        oob |= a.out_of_bounds(r[0], r[1], r[2])
                        snaps.append((pts, r, a.model()))
                        joint_rows.append((r[0], r[1]))
                    else:
                        snaps.append((pts, None, a.model()))
                        joint_rows.append((np.full(N_DOF, np.nan), np.full(N_DOF, np.nan)))
                else:
                    if a.adversary is not None:  # its own report and the loop's independent check
                        oob |= bool(a.adversary.out_of_bounds) or a.out_of_bounds(js[0], js[1], js[2])
                    snaps.append((pts, (js[0], js[1], js[2], None), a.model()))
                    joint_rows.append((js[0], js[1]))
            counters["human_out_of_bounds_ticks"] += oob

            # ---- 2. sensing + estimation
            t0 = time.perf_counter()
            if tracker is not None:
                occl = (np.stack([data.r_a, data.r_b], axis=1), model.capsule_radii)
                for fr in rig.poll(t, agents, occl):  # type: ignore[union-attr]
                    tracker.push(fr)
                ests = tracker.step(t)
            elif truth_est is not None:
                ests = truth_est.step(t, snaps)
            else:
                ests = []
            for e in ests:
                last_est[e.human_id] = e
            fus_ms.append((time.perf_counter() - t0) * 1e3)
            if len(ests) < len(agents):
                counters["untracked_human_ticks"] += 1

            # ---- 3. occupancy at the prediction rate (elapsed time added)
            t0 = time.perf_counter()
            if agents and t - t_pred >= pred_cfg.period_s - 1e-9:
                vols: list[SweptVolume] = []
                for e in last_est.values():
                    tb = max(t - e.t, 0.0) + horizon
                    for pr in predictors:
                        vols += pr.predict(e, 0.0, tb)
                volumes = vols
                t_pred = t
            occ_ms.append((time.perf_counter() - t0) * 1e3)

            # ---- 4. controller
            valid_for = horizon - (t - t_pred) if agents else math.inf
            t0 = time.perf_counter()
            res, scale, override = controller.step(q, v, volumes, data.tcp_position, dt, valid_for)
            tick_ms.append((time.perf_counter() - t0) * 1e3)
            dg = res.diagnostics
            counters["brake_ticks"] += dg.brake
            counters["qp_retries"] += dg.retried
            counters["qp_failures"] += dg.status in QP_FAILURE_STATUSES
            counters["shield_overrides"] += override
            # independent check of the executed command against the rows at this state
            viol = checker.max_violation(data.r_a, data.r_b, data.J_a, data.J_b, res.qdot_next, volumes)
            violation = (viol > checker.tol) and not dg.brake
            counters["violations"] += violation

            # ---- bookkeeping at this tick's state
            pt = controller.path_time
            si = path.segment_index(pt)
            in_dwell = si >= len(path.segments) or pt < path.segments[si].t0
            tcp = data.tcp_position.copy()
            for i in range(len(picks)):
                ps, pl = seg_idx[i]
                if not picked[i] and si in (ps, ps + 1) and np.linalg.norm(tcp - picks[i]) <= tol:
                    picked[i] = True
                if picked[i] and not placed[i] and si in (pl, pl + 1) and np.linalg.norm(tcp - slots[i]) <= tol:
                    placed[i] = True
            dev = polyline_distance(path, tcp)
            # stopped: null TCP velocity while the nominal timing law asks for motion here
            nominal_speed = float(np.linalg.norm(path.position_velocity(pt)[1]))
            stopped = float(np.linalg.norm(data.tcp_velocity[:3])) < M.STOP_TCP_SPEED <= nominal_speed
            done = pt >= path.duration
            row = [t, pt, *q, *v, *tcp, float(np.linalg.norm(data.tcp_velocity[:3])), dev,
                   stopped, in_dwell, done, dg.min_distance, true_d, contact, dg.brake, dg.status, dg.retried,
                   dg.status in QP_FAILURE_STATUSES, violation, viol if math.isfinite(viol) else float("nan"), override,
                   scale, dg.rows_after, len(volumes), len(ests), oob, tick_ms[-1], occ_ms[-1], fus_ms[-1]]
            for pts, (pj, pdj) in zip(truth_pts, joint_rows):
                row += pts.reshape(-1).tolist() + list(pj) + list(pdj)
            rows.append(row)
            if dev > max_dev:
                max_dev = dev
                max_dev_snapshot = {"t": t, "tcp": tcp.tolist(), "q": q.tolist(), "deviation_m": dev,
                                    "nominal_closest_time": pt, "volumes": volumes}
            if k % scenario.run.record_every == 0:
                snapshots.append({"t": t, "volumes": [_volume_json(x) for x in volumes]})
            if observer is not None and k % observe_every == 0:
                observer({"t": t, "q": q.copy(), "humans": [p.copy() for p in truth_pts], "volumes": volumes,
                          "tcp": tcp, "model": model})

            # ---- 5. robot: ideal tracking of eqs. (68)-(69); humans: the adversary moves
            q, v = res.q_next, res.qdot_next
            for i, a in enumerate(agents):
                if a.adversary is not None:  # (the cautious one brakes below half its standoff itself)
                    a.adversary.advance(t, dt, data.r_a, data.r_b, gaps[i], model.capsule_radii, data.tcp_position)
            model.forward(data, q, v)
            k += 1
            if done and done_at is None:
                done_at = t
            if done and np.max(np.abs(v)) <= M.STOP_SPEED:
                break
        finished = True
    finally:
        if bar is not None:
            bar.close()
        cols = {h: np.array([r[j] for r in rows]) for j, h in enumerate(header) if h != "status"}
        for key in ("stopped", "in_dwell", "done", "contact", "brake", "qp_retried", "qp_failure", "violation",
                    "shield_override", "out_of_bounds"):
            if key in cols:
                cols[key] = cols[key].astype(int)
        summary = M.summarise(cols, dt=dt) if rows else M.summarise({"t": np.zeros(0)}, dt=dt)
        metrics = {**base_meta,
                   "pieces_placed": int(sum(placed)),
                   "completed": bool(done_at is not None and all(placed)),
                   "cycle_time_s": done_at,
                   **summary, **counters,
                   "min_true_distance_moving_m": min_true_moving if math.isfinite(min_true_moving) else None,
                   "first_robot_moving_contact": first_moving_contact,
                   "humans": [asdict(h) for h in people],
                   "tick_ms": M.percentile_summary(tick_ms),
                   "occupancy_ms": M.percentile_summary(occ_ms),
                   "fusion_ms": M.percentile_summary(fus_ms),
                   "partial": not finished}
        if tracker is not None:
            dgn = tracker.diagnostics
            metrics["fusion_diagnostics"] = {"frames_received": dgn.frames_received, "gated_points": dgn.gated_points,
                                             "tracks_created": dgn.tracks_created, "tracks_dropped": dgn.tracks_dropped}
        if out is not None:
            M.write_csv_atomic(out / "ticks.csv", header, rows)
            mds = None
            if max_dev_snapshot is not None:
                mds = {**max_dev_snapshot, "volumes": [_volume_json(x) for x in max_dev_snapshot["volumes"]]}
            M.write_json_atomic(out / "volumes.json", {"dt": dt, "record_every": scenario.run.record_every,
                                                       "snapshots": snapshots, "max_deviation": mds,
                                                       "path": {"waypoints": path.waypoints.tolist(), "duration": path.duration},
                                                       "cell": scenario.to_dict()["cell"],
                                                       "capsules": {"names": list(model.capsule_names),
                                                                    "radii": model.capsule_radii.tolist()}})
            M.write_json_atomic(out / "metrics.json", metrics)
    return RunResult(metrics, out, cols)
