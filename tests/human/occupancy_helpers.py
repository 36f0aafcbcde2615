"""Shared helpers of the Cartesian-occupancy tests (simulation of bounded point motion)."""

from __future__ import annotations

import numpy as np

from safe_traj.geometry.distance import point_hull_distance
from safe_traj.geometry.volume import SweptVolume
from safe_traj.human.model import N_DOF, HumanDimensions, HumanModel
from safe_traj.human.state import HumanEstimate

MODEL = HumanModel()


def nominal_points() -> np.ndarray:
    """A standing human's nine skeleton points (m)."""
    return MODEL.points(np.zeros(N_DOF))


def make_estimate(points: np.ndarray, velocities: np.ndarray, dy: float | np.ndarray = 0.0,
                  dv: float | np.ndarray = 0.0, t: float = 0.0, human_id: int = 0) -> HumanEstimate:
    """A HumanEstimate carrying only Cartesian data (the joint fields are placeholders)."""
    z = np.zeros(N_DOF)
    return HumanEstimate(t, human_id, z, z, z, HumanDimensions.default(), points, velocities,
                         np.zeros_like(points), dy, dv)


def random_unit(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    u = rng.normal(size=shape + (3,))
    return u / np.linalg.norm(u, axis=-1, keepdims=True)


def in_ball(rng: np.random.Generator, shape: tuple[int, ...], radius: np.ndarray | float) -> np.ndarray:
    """Random vectors of norm <= radius (uniform direction, norm up to the bound, some on it)."""
    r = np.broadcast_to(np.asarray(radius, float), shape)
    scale = np.where(rng.random(shape) < 0.5, 1.0, rng.random(shape))
    return random_unit(rng, shape) * (r * scale)[..., None]


def simulate(rng: np.random.Generator, y0: np.ndarray, v0: np.ndarray, a_max: np.ndarray,
             v_max: np.ndarray | None, t_end: float, steps: int = 200, bang_bang: bool = True
             ) -> tuple[np.ndarray, np.ndarray]:
    """Points with ``||ÿ|| <= a_max`` (and ``||ẏ|| <= v_max`` if given, by saturation).

    Piecewise-constant accelerations (random directions, full norm if ``bang_bang``, switching
    every few steps); velocity saturation by projection onto the ball (1-Lipschitz, so the
    realised acceleration stays bounded); positions exact for piecewise-linear velocity.
    Returns times ``(steps+1,)`` and positions ``(steps+1, P, 3)``.
    """
    dt = t_end / steps
    P = y0.shape[0]
    y, v = y0.copy(), v0.copy()
    ys = [y.copy()]
    acc = np.zeros_like(y0)
    for k in range(steps):
        if k % rng.integers(1, 40) == 0:
            mag = a_max if bang_bang else a_max * rng.random(P)
            acc = random_unit(rng, (P,)) * mag[:, None]
        v_new = v + acc * dt
        if v_max is not None:
            n = np.linalg.norm(v_new, axis=1)
            over = n > v_max
            v_new[over] *= (v_max[over] / n[over])[:, None]
        y = y + 0.5 * (v + v_new) * dt
        v = v_new
        ys.append(y.copy())
    return np.linspace(0.0, t_end, steps + 1), np.array(ys)


def volume_excess(vol: SweptVolume, body_vertices: np.ndarray, body_radius: float) -> float:
    """max over body vertices of dist(vertex, conv(vol)) + body_radius - vol.radius (m).

    ``conv(body_vertices) ⊕ B(body_radius) ⊆ vol`` iff the result is <= 0 (vol is convex).
    """
    d = point_hull_distance(np.atleast_2d(body_vertices), vol.vertices)
    return float(d.max() + body_radius - vol.radius)
