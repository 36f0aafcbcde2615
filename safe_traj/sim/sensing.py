"""The sensing stage of the loop: from the people's ground truth to one estimate per tracked person.

``sensing.mode = "fusion"``: simulated depth sensors (:mod:`safe_traj.sim.sensors`, the robot's
links as occluders) feed the Kalman fusion (:class:`~safe_traj.human.fusion.tracker.HumanTracker`).
``sensing.mode = "truth"`` (documented fallback): :class:`TruthEstimator`, the ground truth
delayed by the sensing latency with bounded noise and exactly those bounds as the estimate's
error bounds.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, Sequence

import numpy as np

from safe_traj.human.fusion.kalman import FusionModel, FusionParams
from safe_traj.human.fusion.tracker import HumanTracker
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import N_POINTS, HumanModel
from safe_traj.human.state import HumanEstimate
from safe_traj.robot.model import RobotData
from safe_traj.sim.agents import HumanAgent, HumanSnapshot
from safe_traj.sim.scenario import Scenario
from safe_traj.sim.sensors import DepthSensorSpec, SensorRig, looking_at, rig_device_fields, warm_up

#: sensing starts this long before the cycle (s); the fusion converges within it (metric warmup_s)
WARMUP_MAX_S = 3.0


class TruthEstimator:
    """Documented fallback: ground truth delayed by the latency, bounded noise, exact bounds.

    The noise is uniform in a ball of ``truth_position_error_m`` (points) and
    ``truth_velocity_error_mps`` (point velocities); the estimate's error bounds are exactly
    those radii, so every predictor stays sound on it.
    """

    def __init__(self, scenario: Scenario, agents: Sequence[HumanAgent], rng: np.random.Generator, dt: float) -> None:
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

    def step(self, t: float, snapshots: Sequence[HumanSnapshot]) -> list[HumanEstimate]:
        out = []
        for i, snap in enumerate(snapshots):  # (points, joint state or None, model, ...)
            self.hist[i].append((t, snap[0], snap[1], snap[2]))
            tt, pts0, js0, model0 = self.hist[i][0]  # the oldest kept sample: delayed by the latency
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


def default_sensor_specs(scenario: Scenario) -> list[DepthSensorSpec]:
    """``sensing.sensors`` depth sensors on an arc 2.7 m from the shared area, 2.2 m high, looking at it,
    with capture phases spread over one frame period (unsynchronised, as in Ragaglia et al. 4.1.1).
    The devices come from ``sensing.preset`` (:func:`~safe_traj.sim.sensors.rig_device_fields`;
    ``"custom"`` uses the scalar ``rate_hz``/``latency_s``/``noise_m`` settings)."""
    s = scenario.sensing
    n = s.sensors
    target = np.array([1.2, 0.0, 1.0])
    custom = dict(rate_hz=s.rate_hz, latency_s=s.latency_s, noise_m=s.noise_m, range_max=6.0,
                  fov_h=math.radians(80.0), fov_v=math.radians(65.0))
    devices = [custom] * n if s.preset == "custom" else rig_device_fields(s.preset, n)
    specs = []
    for i in range(n):
        ang = math.radians(-55.0 + (110.0 * i / (n - 1) if n > 1 else 55.0))
        pos = target + np.array([2.7 * math.cos(ang), 2.7 * math.sin(ang), 1.2])
        dev = devices[i]
        specs.append(looking_at(pos, target, phase_s=i / (dev["rate_hz"] * n), dropout_prob=s.dropout_prob,
                                outlier_prob=s.outlier_prob, **dev))
    return specs


class Sensing:
    """The sensing stage: ``step(t, agents, snapshots, robot_data, capsule_radii) -> estimates``.

    The random streams are spawned from the run's seed sequence (sensors first, truth noise
    second), so a run stays a pure function of (scenario, seed).
    """

    def __init__(self, scenario: Scenario, agents: Sequence[HumanAgent], limits: HumanLimits,
                 seeds: np.random.SeedSequence, dt: float) -> None:
        sens = scenario.sensing
        rng_sensors, rng_truth = seeds.spawn(2)
        self.tracker: HumanTracker | None = None
        self.rig: SensorRig | None = None
        self.truth: TruthEstimator | None = None
        if agents and sens.mode == "fusion":
            specs = default_sensor_specs(scenario)
            self.rig = SensorRig(specs, seed=int(rng_sensors.generate_state(1)[0]), start_s=-WARMUP_MAX_S)
            fm = FusionModel(HumanModel(), limits, FusionParams(dt=dt, point_noise_m=max(max(sp.noise_m for sp in specs), 1e-4),
                                                           bound_sigma=sens.fusion_bound_sigma,
                                                           covariance_inflation=sens.fusion_covariance_inflation),
                             n_sensors=sens.sensors)
            self.tracker = HumanTracker(fm, max_tracks=len(agents))
        elif agents:
            self.truth = TruthEstimator(scenario, agents, np.random.default_rng(rng_truth), dt)

    def warm_up(self, agents: Sequence[HumanAgent], data: RobotData, capsule_radii: np.ndarray, dt: float) -> float | None:
        """Sensing and fusion run for :data:`WARMUP_MAX_S` before the cycle starts, every person held
        at its start pose and the robot at rest occluding; returns when every track had converged
        (the ``warmup_s`` metric; None in truth mode or if not converged by t = 0)."""
        if self.tracker is None or self.rig is None:
            return None
        occl = (np.stack([data.r_a, data.r_b], axis=1), capsule_radii)
        out = warm_up(self.tracker, self.rig, agents, -WARMUP_MAX_S, dt, occl)
        self.tracker.take_observations()  # the warm-up's frames are not the loop's evidence
        return out

    def step(self, t: float, agents: Sequence[HumanAgent], snapshots: Sequence[HumanSnapshot], data: RobotData,
             capsule_radii: np.ndarray) -> list[HumanEstimate]:
        if self.tracker is not None and self.rig is not None:
            occl = (np.stack([data.r_a, data.r_b], axis=1), capsule_radii)
            for fr in self.rig.poll(t, agents, occl):
                self.tracker.push(fr)
            return self.tracker.step(t)
        if self.truth is not None:
            return self.truth.step(t, snapshots)
        return []

    def take_observations(self) -> list[Any]:
        """The fusion's frames associated since the last call
        (:meth:`~safe_traj.human.fusion.tracker.HumanTracker.take_observations`; [] in truth mode)."""
        return self.tracker.take_observations() if self.tracker is not None else []

    @property
    def noise_sigma(self) -> float | None:
        """The fusion's stated per-coordinate point noise std (m; the largest sensor's), None in truth mode."""
        return self.tracker.model.params.point_noise_m if self.tracker is not None else None

    @property
    def has_outliers(self) -> bool:
        """Whether the rig's sensors produce gross single-frame point errors (``outlier_prob > 0``)."""
        return self.rig is not None and any(sp.outlier_prob > 0 for sp in self.rig.specs)

    def diagnostics(self) -> dict[str, Any] | None:
        """The fusion's counters for metrics.json (None in truth mode)."""
        if self.tracker is None:
            return None
        dgn = self.tracker.diagnostics
        return {"frames_received": dgn.frames_received, "gated_points": dgn.gated_points,
                "tracks_created": dgn.tracks_created, "tracks_dropped": dgn.tracks_dropped}
