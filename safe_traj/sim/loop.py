"""The closed loop, every 4 ms: human motion -> depth sensors -> fusion -> occupancy -> controller -> robot.

One tick at time ``t = k Δt``:

1. **ground truth** (:mod:`.agents`): every human's skeleton points (scripted keyframes, recorded
   replay, or the closed-loop adversary) and the true body (Table 2 capsules);
2. **sensing** (:mod:`.sensing`): ``sensing.mode = "fusion"``: simulated depth sensors
   (:mod:`safe_traj.sim.sensors`, robot links as occluders) feed the Kalman fusion
   (:mod:`safe_traj.human.fusion.tracker`), one estimate per tracked person.
   ``sensing.mode = "truth"`` (documented fallback): the ground truth delayed by the sensing
   latency with bounded noise (uniform in a ball of ``truth_position_error_m`` /
   ``truth_velocity_error_mps``) and exactly those bounds as the estimate's error bounds;
3. **occupancy** (:mod:`.occupancy`, a :class:`~safe_traj.geometry.occupancy.TimedOccupancy`): every ``predictor.period_s`` the chosen predictor(s) compute the occupancy
   from the latest estimate of every person over ``[0, (t - t_est) + T_s + latency + period +
   Δt]`` (absolute times after the estimate): it encloses the person from now until the robot
   can have stopped, for every tick until the next prediction (the elapsed time is added). A
   person whose track is lost keeps being predicted from the last estimate with the growing
   elapsed time (sound under the model's bounds). A person the out-of-bounds monitor
   (:mod:`safe_traj.human.occupancy.monitor`) proves to move beyond the predictor's bounds gets
   the Γ_POS fallback occupancy at once, for a hold-off after the last detection (issue 14;
   metrics ``oob_detections``, ``oob_fallback_ticks``, ``oob_detection_delay_ticks``,
   ``oob_uncontained_ticks``: :class:`~safe_traj.sim.metrics.OobDelayLog`);
4. **controller** (:mod:`.controllers`, chosen by name from a registry): ``qp`` (eq. 66 with :class:`~safe_traj.sim.path.ProgressClock`),
   ``scaling`` (:mod:`safe_traj.robot.controller.scaling`) or ``qp+shield``
   (:mod:`safe_traj.robot.controller.shield`);
5. **robot**: ideal tracking of the references of eqs. (68)-(69): the next state is the command's;
   a closed-loop human then reacts.

The tick's independent checks (ground truth, row re-check) run compiled (:mod:`.truth`); the
per-stage wall and thread-CPU times of every tick are kept for ``safe-traj bench run``
(:mod:`safe_traj.bench.run`). Each tick is booked as one :class:`~safe_traj.sim.records.TickRecord` (a row of ``ticks.csv``);
the task's pick/place progress is :class:`~safe_traj.sim.task.PickPlaceTracker`'s, the files are
:mod:`.output`'s.

**Default sensing.** The embedded scenario uses ``mode = "truth"`` (ground truth delayed by the
latency, with bounded noise and exactly those bounds). With ``--sensing fusion`` the full chain of
simulated depth sensors and the Kalman fusion runs: its 3-sigma bounds still inflate the Ragaglia
volumes over the 0.43 s horizon enough that the robot is stopped about 24 % of the time near the
worker and does not finish the cycle in the default scenario (0 of 2 pieces, 0 contacts,
0 violations; ``safe-traj run --sensing fusion``), against 2 of 2 with truth sensing. The two
fusion knobs are exposed in ``[sensing]``.

A run is a pure function of ``(scenario, seed)``: every random draw comes from generators
seeded from ``seed`` (sensors, truth noise, the people's jitter of start, heading, timing, speeds
and script, the adversaries' sampling), nothing reads the clock except the tick timers,
which are measurements, not inputs. Metrics and files: :mod:`safe_traj.sim.metrics`.
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from safe_traj.geometry.occupancy import TimedOccupancy
from safe_traj.human.fusion.quality import BoundRatioLog, bound_ratios
from safe_traj.human.model import POINTS
from safe_traj.human.occupancy.base import occupancy_horizon
from safe_traj.human.state import HumanEstimate
from safe_traj.robot.constraints.safety import SafetyParameters
from safe_traj.robot.controller.controller import BRAKE_EXCEPTION, BRAKE_INFEASIBLE, BRAKE_NONFINITE, BRAKE_SOLVER_FAILURE, BRAKE_VERIFICATION
from safe_traj.robot.presets import load_robot
from safe_traj.sim import metrics as M
from safe_traj.sim.agents import HumanAgent, body_volumes
from safe_traj.sim.controllers import ControlOutput, make_controller
from safe_traj.sim.occupancy import (DEFAULT_OCCUPANCY_SLICES, OccupancyStage, OobFallback, human_limits,
                                     load_predictor_preset, make_oob_monitor, make_predictors)
from safe_traj.sim.output import tick_columns, volume_json, write_run, write_start
from safe_traj.sim.reach import fit_task_to_robot
from safe_traj.sim.records import TICK_COLUMNS, TickRecord, extra_joint_columns, human_columns, split_joints
from safe_traj.sim.scenario import Scenario
from safe_traj.sim.sensing import Sensing
from safe_traj.sim.task import PickPlaceTracker, TaskState
from safe_traj.sim.truth import CompiledRowChecker, TruthSeparation
from safe_traj.validation import check_integer

QP_FAILURE_STATUSES = {BRAKE_INFEASIBLE, BRAKE_SOLVER_FAILURE, BRAKE_VERIFICATION, BRAKE_NONFINITE, BRAKE_EXCEPTION}
#: joint configuration used to seed the IK of the first waypoint (elbow up, wrist down)
IRB140_SEED = np.array([-0.6, 0.3, 0.0, 0.0, 1.2, 0.0])


@dataclass
class RunResult:
    """Outcome of :func:`run_simulation`: the metrics dict, the run folder (if any), the columns."""

    metrics: dict[str, Any]
    out_dir: Path | None
    columns: dict[str, np.ndarray] = field(repr=False, default_factory=dict)


@dataclass
class RunCounters:
    """Tick counts of metrics.json (in this order)."""

    contacts: int = 0
    contacts_robot_moving: int = 0
    contacts_robot_at_rest: int = 0
    contacts_joint_moving: int = 0
    violations: int = 0
    brake_ticks: int = 0
    qp_retries: int = 0
    qp_failures: int = 0
    shield_overrides: int = 0
    unverified_stops: int = 0
    unproved_stops: int = 0
    stop_overrides: int = 0
    human_out_of_bounds_ticks: int = 0
    untracked_human_ticks: int = 0
    oob_detections: int = 0
    oob_fallback_ticks: int = 0
    oob_uncontained_ticks: int = 0
    oob_uncontained_after_detection_ticks: int = 0


class ClosedLoop:
    """One run's stages and state; :meth:`tick` is one 4 ms cycle (module docstring)."""

    def __init__(self, scenario: Scenario, seed: int, occupancy_slices: int = DEFAULT_OCCUPANCY_SLICES,
                 oob_fallback: OobFallback | None = None, check_backend: str | None = None) -> None:
        self.dt = dt = scenario.run.dt
        ctrl, pred = scenario.controller, scenario.predictor
        rb = scenario.robot  # [robot]: preset / URDF / links file; the task fitted to its reach
        self.robot = robot = load_robot(rb.name, urdf=rb.urdf, links=rb.links, tcp_frame=rb.tcp_frame,
                                        braking_time=ctrl.braking_time, seed=rb.seed, margin=rb.capsule_margin_m)
        self.scenario, self.q, self.reach_note = fit_task_to_robot(scenario, robot)
        sc = self.scenario
        self.model = model = robot.model
        self.path = path = sc.task_path()
        self.preset = preset = load_predictor_preset(pred.preset)  # None: every model's defaults
        limits = human_limits(preset, pred.backward_speed)  # predictors, adversaries, out-of-bounds check
        predictors = make_predictors(pred.name, limits, preset)
        # every random draw from the seed: SeedSequence(seed) children 0 sensors, 1 truth noise (Sensing),
        # 2 the people's jitter (HumanConfig.jittered), 3 the adversaries' sampling
        _, _, seq_people, seq_adv = np.random.SeedSequence(seed).spawn(4)
        self.people = [h.jittered(np.random.default_rng(c)) for h, c in zip(sc.humans, seq_people.spawn(len(sc.humans)))]
        self.agents = [HumanAgent(h, i, limits, dt, np.random.default_rng(c))
                       for (i, h), c in zip(enumerate(self.people), seq_adv.spawn(len(self.people)))]
        self.min_true_moving = math.inf
        self.first_moving_contact: dict[str, Any] | None = None
        self.v = np.zeros(model.nq)
        self.controller = make_controller(ctrl.name, model, path, sc)
        self.sensing = Sensing(sc, self.agents, limits, np.random.SeedSequence(seed), dt)
        self.horizon = occupancy_horizon(ctrl.braking_time, pred.period_s, dt)  # + the estimate's age
        # issue 14: the out-of-bounds monitor on the estimates and the Γ_POS fallback (sim/occupancy.py)
        self.occupancy = OccupancyStage(predictors, self.horizon, pred.period_s, bool(self.agents), occupancy_slices,
                                        monitor=make_oob_monitor(pred.name, limits, sc.sensing.mode, self.sensing.noise_sigma,
                                                                 self.sensing.has_outliers), fallback=oob_fallback)
        self.oob_log = M.OobDelayLog(len(self.agents), self.horizon)
        safety = SafetyParameters(braking_time=ctrl.braking_time, safety_margin=ctrl.safety_margin)
        self.data = model.create_data()
        model.forward(self.data, self.q, self.v)
        # sensing runs before the cycle; the robot starts once every track has converged
        self.warmup_s = self.sensing.warm_up(self.agents, self.data, model.capsule_radii, dt)
        lengths = np.linalg.norm(self.data.r_b - self.data.r_a, axis=1)
        # the independent checks of every tick (sim/truth.py: compiled, numpy/coal reference as oracle)
        self.checker = CompiledRowChecker(model.capsule_radii, lengths, model.moving_capsules, safety.braking_time,
                                          safety.safety_margin, backend=check_backend)
        self.truth = TruthSeparation(model.capsule_radii, backend=check_backend)
        self.task = PickPlaceTracker(sc, path)
        self.base_meta = {"controller": ctrl.name, "predictor": pred.name,
                          "predictor_preset": preset.name if preset is not None else None, "behaviour": sc.behaviour_label(),
                          "seed": seed, "pieces_total": self.task.pieces_total, "sensing": sc.sensing.mode,
                          "scenario_source": sc.source, "n_humans": len(self.agents), "dt": dt,
                          "braking_time_s": ctrl.braking_time, "prediction_horizon_s": self.horizon,
                          "robot": model.name, "cell_adapted": self.reach_note, "warmup_s": self.warmup_s}
        self.header = list(TICK_COLUMNS) + extra_joint_columns(model.nq) + human_columns(len(self.agents))
        self.rows: list[list[Any]] = []
        self.snapshots: list[dict[str, Any]] = []
        self.max_dev = -1.0
        self.max_dev_snapshot: dict[str, Any] | None = None
        self.counters = RunCounters()
        self.tick_ms: list[float] = []
        self.occ_ms: list[float] = []
        self.fus_ms: list[float] = []
        #: per-stage thread CPU time (ms, ``time.thread_time``) beside the wall times above (bench cycle)
        self.fus_cpu_ms: list[float] = []
        self.occ_cpu_ms: list[float] = []
        self.tick_cpu_ms: list[float] = []
        #: the simulator's own per-tick work (bench run): ground truth + row re-check, the whole tick
        self.truth_ms: list[float] = []
        self.truth_cpu_ms: list[float] = []
        self.total_ms: list[float] = []
        self.total_cpu_ms: list[float] = []
        self.last_est: dict[int, HumanEstimate] = {}
        self.ratio_log = BoundRatioLog()  # issue 12: estimate error vs its stated bound, per body point
        self.done_at: float | None = None

    def tick(self, k: int, observer: Callable[[dict[str, Any]], None] | None = None) -> bool:
        """Simulate tick ``k``; True when the task is done and the robot at rest (stop the run)."""
        t, dt, data, n, agents = k * self.dt, self.dt, self.data, self.counters, self.agents
        T0, C0 = time.perf_counter(), time.thread_time()
        # ---- 1. ground truth at this tick's state
        truth_pts = [a.points(t) for a in agents]
        gaps = [self.truth.separation(data.r_a, data.r_b, p, i) for i, p in enumerate(truth_pts)]
        true_d = min([math.inf, *gaps])
        moving = bool(np.max(np.abs(self.v)) > M.STOP_SPEED)
        if moving:
            self.min_true_moving = min(self.min_true_moving, true_d)
        contact = true_d <= 0.0
        n.contacts += contact
        n.contacts_joint_moving += contact and moving
        if contact:  # robot-moving: some link point in contact approaches the body (metrics.robot_approach_speed)
            va, vb = data.J_a @ self.v, data.J_b @ self.v
            appr = max(M.robot_approach_speed(data.r_a, data.r_b, va, vb, self.model.capsule_radii, body_volumes(p, i))[0]
                       for i, (p, g) in enumerate(zip(truth_pts, gaps)) if g <= 0.0)
            robot_moving = appr > M.APPROACH_SPEED
            n.contacts_robot_moving += robot_moving
            n.contacts_robot_at_rest += not robot_moving
            if robot_moving and self.first_moving_contact is None:
                self.first_moving_contact = {"t": t, "approach_speed_mps": appr, "true_distance_m": true_d,
                                             "q": self.q.tolist(), "qdot": self.v.tolist()}
        snaps, oobs = zip(*(a.snapshot(t, p, dt) for a, p in zip(agents, truth_pts))) if agents else ((), ())
        oob = any(oobs)
        n.human_out_of_bounds_ticks += oob
        truth_ms, truth_cpu = (time.perf_counter() - T0) * 1e3, (time.thread_time() - C0) * 1e3
        # ---- 2. sensing + estimation
        t0, c0 = time.perf_counter(), time.thread_time()
        ests = self.sensing.step(t, agents, snaps, data, self.model.capsule_radii)
        for e in ests:
            self.last_est[e.human_id] = e
            if self.sensing.tracker is not None and e.human_id < len(snaps) and snaps[e.human_id].joint is not None:
                js_e, hm_e = snaps[e.human_id].joint, snaps[e.human_id].model
                tv = hm_e.point_kinematics(js_e[0], js_e[1], js_e[2])[1] if js_e[3] is None else None
                self.ratio_log.add(*bound_ratios(e, truth_pts[e.human_id], tv))
        self.fus_cpu_ms.append((time.thread_time() - c0) * 1e3)
        self.fus_ms.append((time.perf_counter() - t0) * 1e3)
        n.untracked_human_ticks += len(ests) < len(agents)
        # ---- 3. occupancy at the prediction rate (aged in between)
        t0, c0 = time.perf_counter(), time.thread_time()
        occupancy, valid_for = self.occupancy.step(t, list(self.last_est.values()), self.sensing.take_observations())
        self.occ_cpu_ms.append((time.thread_time() - c0) * 1e3)
        self.occ_ms.append((time.perf_counter() - t0) * 1e3)
        n.oob_detections, n.oob_fallback_ticks = self.occupancy.detections, self.occupancy.fallback_ticks
        st = self.occupancy
        miss, miss_after = self.oob_log.update(k, t, oobs, self.last_est, st.last_detections, truth_pts,
                                               st.t_pred, st.volumes, st.in_episode)
        n.oob_uncontained_ticks += miss
        n.oob_uncontained_after_detection_ticks += miss_after
        # ---- 4. controller, and an independent check of the executed command at this state
        t0, c0 = time.perf_counter(), time.thread_time()
        out = self.controller.step(self.q, self.v, occupancy, valid_for, data.tcp_position, dt)
        self.tick_cpu_ms.append((time.thread_time() - c0) * 1e3)
        self.tick_ms.append((time.perf_counter() - t0) * 1e3)
        res, dg = out.result, out.result.diagnostics
        qp_failure = dg.status in QP_FAILURE_STATUSES
        n.brake_ticks += dg.brake
        n.qp_retries += dg.retried
        n.qp_failures += qp_failure
        n.shield_overrides += out.override
        n.unverified_stops += str(dg.status) == "stop_unverified"  # verified-stop controllers (issue 8)
        n.stop_overrides += bool(getattr(dg, "override", False))  # a proposal rejected, the verified stop continued
        # the induction invariant of the verified stop: a moving robot always executes a stop that was
        # verified against some occupancy still valid for it (0 under the assumptions)
        n.unproved_stops += bool(getattr(dg, "stop_kind", "") not in ("", "rest") and not getattr(dg, "stop_proved", True))
        t0, c0 = time.perf_counter(), time.thread_time()
        viol = self.checker.max_violation(data.r_a, data.r_b, data.J_a, data.J_b, res.qdot_next, occupancy.volumes)
        self.truth_ms.append(truth_ms + (time.perf_counter() - t0) * 1e3)
        self.truth_cpu_ms.append(truth_cpu + (time.thread_time() - c0) * 1e3)
        violation = (viol > self.checker.tol) and not dg.brake
        n.violations += violation
        # ---- 5. the task's bookkeeping and the tick's record
        pt = self.controller.path_time
        tcp = data.tcp_position.copy()
        tcp_speed = float(np.linalg.norm(data.tcp_velocity[:3]))
        task = self.task.update(pt, tcp, tcp_speed)
        self._record(t, pt, tcp, tcp_speed, task, true_d, contact, out, qp_failure, violation, viol, occupancy,
                     len(ests), oob, truth_pts, snaps)
        if k % self.scenario.run.record_every == 0:
            self.snapshots.append({"t": t, "volumes": [volume_json(x) for x in occupancy.volumes]})
        if observer is not None:
            observer({"t": t, "q": self.q.copy(), "humans": [p.copy() for p in truth_pts],
                      "volumes": occupancy.volumes, "tcp": tcp, "model": self.model})
        # ---- 6. robot: ideal tracking of eqs. (68)-(69); then a closed-loop human reacts
        self.q, self.v = res.q_next, res.qdot_next
        for a, gap in zip(agents, gaps):
            a.react(t, dt, data.r_a, data.r_b, gap, self.model.capsule_radii, data.tcp_position)
        self.model.forward(data, self.q, self.v)
        if task.done and self.done_at is None:
            self.done_at = t
        self.total_ms.append((time.perf_counter() - T0) * 1e3)
        self.total_cpu_ms.append((time.thread_time() - C0) * 1e3)
        return task.done and bool(np.max(np.abs(self.v)) <= M.STOP_SPEED)

    def _record(self, t: float, pt: float, tcp: np.ndarray, tcp_speed: float, task: TaskState, true_d: float,
                contact: bool, out: ControlOutput, qp_failure: bool, violation: bool, viol: float,
                occupancy: TimedOccupancy, n_tracks: int, oob: bool, truth_pts: list, snaps: tuple) -> None:
        q, v, dg = self.q, self.v, out.result.diagnostics
        (q6, q_extra), (v6, v_extra) = split_joints(q), split_joints(v)
        rec = TickRecord(t, pt, *q6, *v6, *tcp, tcp_speed, task.deviation, task.stopped, task.in_dwell, task.done,
                         dg.min_distance, true_d, contact, dg.brake, dg.status, dg.retried, qp_failure, violation,
                         viol if math.isfinite(viol) else float("nan"), out.override, out.scale, dg.rows_after,
                         len(occupancy.volumes), n_tracks, oob, self.tick_ms[-1], self.occ_ms[-1], self.fus_ms[-1])
        row = rec.values() + q_extra + v_extra
        for pts, snap in zip(truth_pts, snaps):
            row += pts.reshape(-1).tolist() + list(snap.p) + list(snap.pdot)
        self.rows.append(row)
        if task.deviation > self.max_dev:
            self.max_dev = task.deviation
            self.max_dev_snapshot = {"t": t, "tcp": tcp.tolist(), "q": q.tolist(), "deviation_m": task.deviation,
                                     "nominal_closest_time": pt, "volumes": occupancy.volumes}

    def metrics(self, finished: bool, cols: dict[str, np.ndarray]) -> dict[str, Any]:
        """metrics.json: the run's description, the task, the summary of the ticks, the counters."""
        dt = self.dt
        summary = M.summarise(cols, dt=dt) if self.rows else M.summarise({"t": np.zeros(0)}, dt=dt)
        metrics = {**self.base_meta,
                   "pieces_placed": self.task.pieces_placed,
                   "completed": bool(self.done_at is not None and self.task.all_placed),
                   "cycle_time_s": self.done_at,
                   **summary, **asdict(self.counters),
                   "min_true_distance_moving_m": self.min_true_moving if math.isfinite(self.min_true_moving) else None,
                   "first_robot_moving_contact": self.first_moving_contact,
                   "humans": [asdict(h) for h in self.people],
                   "tick_ms": M.percentile_summary(self.tick_ms),
                   "occupancy_ms": M.percentile_summary(self.occ_ms),
                   "fusion_ms": M.percentile_summary(self.fus_ms),
                   "occupancy_growth_per_prediction_m": M.percentile_summary(self.occupancy.growth),
                   **self.oob_log.summary(),
                   "estimate_error_vs_bound": (self.ratio_log.summary(tuple(POINTS))
                                               if self.sensing.tracker is not None else None),
                   "partial": not finished}
        fusion = self.sensing.diagnostics()
        if fusion is not None:
            metrics["fusion_diagnostics"] = fusion
        return metrics


def run_simulation(scenario: Scenario, seed: int = 0, out_dir: str | Path | None = None,
                   observer: Callable[[dict[str, Any]], None] | None = None, observe_every: int = 10,
                   max_duration_s: float | None = None, progress: bool = False,
                   occupancy_slices: int = DEFAULT_OCCUPANCY_SLICES, oob_fallback: OobFallback | None = None,
                   check_backend: str | None = None) -> RunResult:
    """Simulate one run (module docstring); write the run folder if ``out_dir`` is given.

    Raises ConfigurationError for a scenario that cannot be built (unknown predictor, replay
    file missing, unreachable first waypoint). KeyboardInterrupt and crashes still write the
    files, marked ``partial: true``, then propagate. ``occupancy_slices``: time slices of the
    occupancy handed to the controller (:mod:`safe_traj.sim.occupancy`). ``oob_fallback``: the
    out-of-bounds fallback's parameters (default :class:`~safe_traj.sim.occupancy.OobFallback`;
    ``enabled=False`` keeps only the monitor). ``check_backend``: the ground-truth and row
    re-check backend (:mod:`safe_traj.sim.truth`: ``"compiled"`` when built, ``"reference"``
    = the numpy/coal oracles; same metrics).
    """
    seed = check_integer("run_simulation", "seed", seed, minimum=0)
    loop = ClosedLoop(scenario, seed, occupancy_slices, oob_fallback, check_backend)
    dt = loop.dt
    t_end = scenario.run.max_duration_s if max_duration_s is None else float(max_duration_s)
    out = Path(out_dir) if out_dir is not None else None
    if out is not None:
        write_start(out, loop.scenario, seed, loop.base_meta)
    bar = _progress_bar(t_end) if progress else None
    finished = False
    try:
        k = 0
        while k * dt < t_end - 1e-12:
            if bar is not None and k % 50 == 0 and k:
                bar.update(50 * dt)
            stop = loop.tick(k, observer if observer is not None and k % observe_every == 0 else None)
            k += 1
            if stop:
                break
        finished = True
    finally:
        if bar is not None:
            bar.close()
        cols = tick_columns(loop.header, loop.rows)
        metrics = loop.metrics(finished, cols)
        if out is not None:
            write_run(out, loop.scenario, loop.model, loop.path, loop.header, loop.rows, loop.snapshots,
                      loop.max_dev_snapshot, metrics)
    return RunResult(metrics, out, cols)


def _progress_bar(t_end: float) -> Any:
    """A tqdm bar over simulated seconds (None if tqdm is not installed)."""
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - tqdm is a dependency; the bar is cosmetic
        return None
    return tqdm(total=round(t_end, 3), unit="s sim", desc="simulating", leave=False,
                bar_format="{desc}: {n:.1f}/{total:.1f} s simulated [{elapsed}<{remaining}]")
