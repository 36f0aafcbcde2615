"""The cautious adversary (today's ``adversarial`` behaviour, renamed for what it does).

It heads for the robot point nearest to its right wrist, but scales its commanded velocity by
``clip((gap - standoff) / slow_zone, 0, 1)``: it slows down near the robot and stops ``standoff``
short of it, and below half the standoff it only brakes. So it never runs into the robot itself and
cannot test the safety claim (use :mod:`.greedy`, :mod:`.lunge`, :mod:`.hider` for that); it is
kept to compare with earlier results. The policy is the one of the former ``AdversarialMotion``
(base turns toward the target and walks forward, the right arm follows ``J⁺`` of the wrist, the
torso flexes), executed through :class:`~.base.BoundedHumanDynamics`: where the former projected
positions back and froze the person (velocity jumps, counted out of bounds), this one's
accelerations are made admissible with a verified brake, so it stays within the bounds.
"""

from __future__ import annotations

import math

import numpy as np

from safe_traj.sim.motion.bounded import Adversary, AdversaryParams
from safe_traj.errors import ConfigurationError
from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import N_DOF


class CautiousAdversary(Adversary):
    """Approaches the nearest robot point, slowing within ``slow_zone_m`` and braking below ``standoff_m / 2``."""

    name = "cautious"

    def __init__(self, params: AdversaryParams, limits: HumanLimits, dt: float, rng: np.random.Generator,
                 standoff_m: float = 0.05, slow_zone_m: float = 0.5) -> None:
        if not (0.0 <= standoff_m <= 1.0 and 0.0 < slow_zone_m <= 5.0):
            raise ConfigurationError(f"cautious: standoff_m within [0, 1] m and slow_zone_m within (0, 5] m, "
                                     f"got {standoff_m!r}, {slow_zone_m!r}")
        super().__init__(params, limits, dt, rng)
        self.standoff = float(standoff_m)
        self.slow_zone = float(slow_zone_m)

    def advance(self, t, dt, seg_a, seg_b, gap, radii=None, tcp=None) -> None:  # type: ignore[override]
        dyn = self.dyn
        if t < self.t_start or gap < 0.5 * self.standoff:
            A, _, _ = dyn.admissible_candidates(dyn.brake_acceleration(dyn.v)[None])
        else:
            A, _, _ = dyn.admissible_candidates(self._desired_acceleration(np.asarray(seg_a, float),
                                                                            np.asarray(seg_b, float), gap)[None])
        dyn.apply(A[0])
        self.out_of_bounds = not dyn.in_bounds()
        self.out_of_bounds_ticks += self.out_of_bounds

    def _desired_acceleration(self, seg_a: np.ndarray, seg_b: np.ndarray, gap: float) -> np.ndarray:
        dyn = self.dyn
        p, v, dt = dyn.p, dyn.v, dyn.dt
        wrist = self.current_points()[5]
        ab = seg_b - seg_a
        L2 = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12)
        s = np.clip(np.einsum("ij,ij->i", wrist - seg_a, ab) / L2, 0, 1)
        cand = seg_a + s[:, None] * ab
        target = cand[int(np.argmin(np.linalg.norm(cand - wrist, axis=1)))]
        k = float(np.clip((gap - self.standoff) / self.slow_zone, 0.0, 1.0))
        vdes = np.zeros(N_DOF)
        to = target[:2] - p[:2]
        dist = float(np.linalg.norm(to))
        err = (math.atan2(to[1], to[0]) - p[2] + math.pi) % (2 * math.pi) - math.pi
        vdes[2] = float(np.clip(2.0 * err, dyn.vel_lo[2], dyn.vel_hi[2]))
        remaining = max(dist - (self.model.dimensions.arm_length + 0.1), 0.0)
        v_fwd = min(dyn.vel_hi[0], math.sqrt(2 * dyn.a_walk * remaining)) * k * max(math.cos(err), 0.0)
        c, sn = math.cos(p[2]), math.sin(p[2])
        vdes[0], vdes[1] = c * v_fwd, sn * v_fwd
        J = self.model.point_jacobians(p)[5][:, 4:8]
        e = target - wrist
        n = float(np.linalg.norm(e))
        if n > 1e-6:
            qd = np.linalg.lstsq(J, e / n, rcond=1e-3)[0]
            m = np.max(np.abs(qd) / dyn.vel_hi[4:8])
            if m > 0:
                vdes[4:8] = k * qd / m
        vdes[3] = k * float(np.clip(0.5 * (0.4 - p[3]), dyn.vel_lo[3], dyn.vel_hi[3]))
        return (vdes - v) / dt

    def objective(self, P, seg_a, seg_b, radii, tcp):  # pragma: no cover - not a sampling policy
        raise NotImplementedError
