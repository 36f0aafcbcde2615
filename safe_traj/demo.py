"""The issue-2 closed-loop demo: the IRB 140 follows a pick-and-place path while a convex
obstacle (a person-sized box predicted over the braking time) crosses its workspace.

The obstacle's occupancy is the box swept along its velocity for T_s (16 vertices, the convex
hull of the box now and T_s later) plus a 0.05 m radius: sound for an obstacle moving at
constant velocity. The human predictors of ``safe_traj.human.occupancy`` replace it in
``safe-traj run``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from safe_traj.sim.path import PickAndPlacePath, ProgressClock, irb140_demo_path
from safe_traj.geometry.volume import SweptVolume
from safe_traj.robot.controller import ControllerParameters, SafeTrajectoryController
from safe_traj.robot.inverse_kinematics import solve_ik
from safe_traj.robot.model import RobotModel

IRB140_SEED = np.array([-0.6, 0.3, 0.0, 0.0, 1.2, 0.0])


@dataclass(frozen=True)
class MovingBox:
    """An axis-aligned box (half extents m) moving between ``start`` and ``stop`` (m) at ``speed``
    (m/s), waiting ``dwell`` s at ``stop`` before going back."""

    half_extents: np.ndarray = field(default_factory=lambda: np.array([0.12, 0.2, 0.35]))
    start: np.ndarray = field(default_factory=lambda: np.array([1.3, 0.0, 0.45]))
    stop: np.ndarray = field(default_factory=lambda: np.array([0.78, 0.0, 0.45]))
    speed: float = 0.5
    t_start: float = 0.8
    dwell: float = 2.0
    radius: float = 0.05

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        d = self.stop - self.start
        L = float(np.linalg.norm(d))
        T = L / self.speed
        u = d / L
        if t < self.t_start:
            return self.start.copy(), np.zeros(3)
        tt = t - self.t_start
        if tt < T:
            return self.start + u * self.speed * tt, u * self.speed
        if tt < T + self.dwell:
            return self.stop.copy(), np.zeros(3)
        if tt < 2 * T + self.dwell:
            return self.stop - u * self.speed * (tt - T - self.dwell), -u * self.speed
        return self.start.copy(), np.zeros(3)

    def corners(self, centre: np.ndarray) -> np.ndarray:
        s = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], dtype=float)
        return centre + s * self.half_extents

    def occupancy(self, t: float, horizon: float) -> SweptVolume:
        """Everything the box occupies within ``horizon`` s, for any motion at <= ``speed``.

        Swept along its current velocity only if moving (constant velocity assumed); as a
        demonstration obstacle, not a human model.
        """
        c, v = self.state(t)
        pts = np.vstack([self.corners(c), self.corners(c + v * horizon)])
        return SweptVolume(pts, self.radius, part="box", model="demo")


@dataclass
class DemoSummary:
    ticks: int
    duration_s: float
    path_completed: bool
    brake_ticks: int
    qp_retries: int
    min_separation_m: float
    contacts: int
    max_path_deviation_m: float
    tick_ms_median: float
    tick_ms_p99: float
    rows_before_mean: float
    rows_after_mean: float

    def lines(self) -> list[str]:
        return [
            f"ticks                {self.ticks} ({self.duration_s:.2f} s simulated at 4 ms)",
            f"path completed       {'yes' if self.path_completed else 'NO'}",
            f"brake ticks          {self.brake_ticks}   QP cold retries {self.qp_retries}",
            f"min separation       {self.min_separation_m:.3f} m (robot capsules to the box, radii included)",
            f"contacts             {self.contacts}",
            f"max path deviation   {self.max_path_deviation_m:.3f} m (TCP vs nominal path at the same time)",
            f"safety rows / tick   {self.rows_before_mean:.0f} before, {self.rows_after_mean:.1f} after pre-processing",
            f"tick time            median {self.tick_ms_median:.3f} ms, p99 {self.tick_ms_p99:.3f} ms",
        ]


def initial_configuration(model: RobotModel, path: PickAndPlacePath) -> np.ndarray:
    return solve_ik(model, pin.SE3(path.rotation, path.waypoints[0]), IRB140_SEED)


def run_demo(duration: float | None = None, obstacle: MovingBox | None = None,
             params: ControllerParameters | None = None, max_extra_time: float = 6.0) -> DemoSummary:
    """Simulate the demo (ideal tracking of eqs. 68-69) and summarise it."""
    model = RobotModel.irb140()
    params = params or ControllerParameters()
    ctrl = SafeTrajectoryController(model, params)
    path = irb140_demo_path()
    box = obstacle or MovingBox()
    q = initial_configuration(model, path)
    v = np.zeros(model.nq)
    dt = params.dt
    Ts = params.safety.braking_time
    # The nominal timing law is tracked in progress time (ProgressClock): a stopped or
    # deviating robot does not skip ahead on its path.
    clock = ProgressClock(path)
    t_sim = 0.0
    end = duration if duration is not None else path.duration + max_extra_time
    data = model.create_data()
    model.forward(data, q, v)
    ticks = brakes = retries = contacts = 0
    min_sep, max_dev = np.inf, 0.0
    times, rows_b, rows_a = [], [], []
    while t_sim < end:
        ref = clock.reference(dt, data.tcp_position)
        vol = box.occupancy(t_sim, Ts)
        res = ctrl.step(q, v, [vol], ref)
        d = res.diagnostics
        ticks += 1
        brakes += d.brake
        retries += d.retried
        times.append(d.total_ms)
        rows_b.append(d.rows_before)
        rows_a.append(d.rows_after)
        q, v = res.q_next, res.qdot_next
        t_sim += dt
        model.forward(data, q, v)
        t_path = clock.t
        pos_nom, _ = path.position_velocity(t_path)
        max_dev = max(max_dev, float(np.linalg.norm(data.tcp_position - pos_nom)))
        # true separation: robot capsules vs the box at its true current position
        c, _ = box.state(t_sim)
        sep = _capsules_to_box(data.r_a, data.r_b, model.capsule_radii, c, box.half_extents)
        min_sep = min(min_sep, sep)
        contacts += sep <= 0.0
        if duration is None and t_path >= path.duration:
            break
    t = np.array(times)
    return DemoSummary(ticks, t_sim, bool(t_path >= path.duration), brakes, retries, float(min_sep), contacts, max_dev,
                       float(np.median(t)), float(np.percentile(t, 99)), float(np.mean(rows_b)), float(np.mean(rows_a)))


def _capsules_to_box(a: np.ndarray, b: np.ndarray, r: np.ndarray, c: np.ndarray, h: np.ndarray) -> float:
    """Lower bound (m) of the separation between capsules and an axis-aligned box (conservative:
    the box is enclosed by its circumscribing... no: sampled exactly along each segment)."""
    s = np.linspace(0.0, 1.0, 33)
    pts = a[:, None, :] + s[None, :, None] * (b - a)[:, None, :]  # (m, 33, 3)
    q = np.abs(pts - c) - h
    d = np.linalg.norm(np.maximum(q, 0.0), axis=2) + np.minimum(q.max(axis=2), 0.0)
    # sampling at 33 points can miss the closest point by at most half a sample spacing
    spacing = np.linalg.norm(b - a, axis=1) / 32.0
    return float(np.min(d.min(axis=1) - r - 0.5 * spacing))
