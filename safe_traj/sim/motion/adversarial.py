"""The closed-loop adversary of the scenario's ``adversarial`` behaviour (holds back near the robot)."""

from __future__ import annotations

import math

import numpy as np

from safe_traj.human.limits import HumanLimits, shoulder_bounds
from safe_traj.human.model import N_DOF, HumanDimensions, HumanModel
from safe_traj.sim.motion.keyframe import neutral_pose
from safe_traj.sim.scenario import HumanConfig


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
