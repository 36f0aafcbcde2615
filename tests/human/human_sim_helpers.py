"""Test helpers: exact simulation of admissible human joint trajectories (bounded velocity and
acceleration, velocity saturation, position limits) for the soundness tests of tests/human."""

from __future__ import annotations

import numpy as np

from safe_traj.human.limits import HumanLimits
from safe_traj.human.model import N_DOF, THETA, X, Y


def step_dof(q, v, a, dt, vmin, vmax, pmin, pmax):
    """Exact integration of one step with constant acceleration ``a`` and velocity saturation,
    then a stop at the position limits (arrays, vectorised)."""
    vt = np.where(a >= 0, np.maximum(vmax, v), np.minimum(vmin, v))  # saturation speed (never reduces |v| beyond v)
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = np.where(a != 0, (vt - v) / np.where(a != 0, a, 1.0), dt)
    tau = np.clip(tau, 0.0, dt)
    vs = v + a * tau
    dq = v * tau + 0.5 * a * tau**2 + vs * (dt - tau)
    q2 = q + dq
    hit = (q2 > pmax) | (q2 < pmin)
    q2 = np.clip(q2, pmin, pmax)
    return q2, np.where(hit, 0.0, vs)


def brake_before_limits(q, v, u, h, amin, amax, pmin, pmax):
    """Replace the commanded acceleration ``u`` by full braking when one more step of the worst
    acceleration towards a position limit would make stopping before it impossible: the
    trajectory then respects the position limits *with* bounded acceleration (no impact)."""
    # moving up: worst case one step at amax, then braking at amin
    v1 = np.maximum(v + amax * h, 0.0)
    d_up = np.maximum(v, 0.0) * h + 0.5 * amax * h * h + v1**2 / (2.0 * np.maximum(-amin, 1e-300))
    v1d = np.minimum(v + amin * h, 0.0)
    d_dn = np.maximum(-v, 0.0) * h - 0.5 * amin * h * h + v1d**2 / (2.0 * np.maximum(amax, 1e-300))
    u = np.where((v > 0) & (d_up >= pmax - q), amin, u)
    u = np.where((v < 0) & (d_dn >= q - pmin), amax, u)
    return u


def feasible_velocity(q, v, amin, amax, pmin, pmax):
    """Clip initial velocities so that the joint can still stop before its limits."""
    vmax_ok = np.sqrt(np.maximum(2.0 * -amin * np.maximum(pmax - q, 0.0), 0.0)) * 0.9
    vmin_ok = -np.sqrt(np.maximum(2.0 * amax * np.maximum(q - pmin, 0.0), 0.0)) * 0.9
    return np.clip(v, vmin_ok, vmax_ok)


def acceleration_profile(rng, n_steps, acc_min, acc_max, kind):
    """(n_steps, d) accelerations: bang-bang with random switches, or random piecewise-constant."""
    d = len(acc_min)
    if kind == "bang":
        n_sw = rng.integers(0, 4, size=d)
        out = np.empty((n_steps, d))
        for j in range(d):
            sw = np.sort(rng.integers(0, n_steps, size=n_sw[j]))
            sign = rng.integers(0, 2)
            lvl = np.zeros(n_steps, dtype=int)
            for s in sw:
                lvl[s:] += 1
            out[:, j] = np.where((lvl + sign) % 2 == 0, acc_max[j], acc_min[j])
        return out
    seg = max(1, n_steps // int(rng.integers(1, 8)))
    u = rng.uniform(0, 1, size=(n_steps // seg + 1, d)).repeat(seg, axis=0)[:n_steps]
    return acc_min + u * (acc_max - acc_min)


def simulate(rng, p0, pdot0, limits: HumanLimits, t_end: float, dt: float = 2e-3, kind: str = "bang",
             coupled: bool = False):
    """Simulate all 12 DOFs; walking as the unicycle with lateral walking (eq. 25) driven by
    body-frame (v, v_perp) within the x / y bounds. Returns times (n,), p (n, 12)."""
    a = limits.arrays()
    n = int(np.ceil(t_end / dt)) + 1
    ts = np.linspace(0.0, t_end, n)
    h = ts[1] - ts[0] if n > 1 else 0.0
    acc = acceleration_profile(rng, n, a["acc_min"], a["acc_max"], kind)
    pmin = a["pos_min"].copy()
    pmax = a["pos_max"].copy()
    pmin[[X, Y, THETA]], pmax[[X, Y, THETA]] = -np.inf, np.inf
    q = np.array(p0, float)
    v = np.array(pdot0, float)
    c, s = np.cos(q[THETA]), np.sin(q[THETA])
    vb = np.array([c * v[X] + s * v[Y], -s * v[X] + c * v[Y]])  # eq. (33)
    out = np.empty((n, N_DOF))
    out[0] = q
    for k in range(1, n):
        th_old = q[THETA]
        vb_old = vb.copy()
        u = brake_before_limits(q, v, acc[k - 1], h, a["acc_min"], a["acc_max"], pmin, pmax)
        q_new, v_new = step_dof(q, v, u, h, a["vel_min"], a["vel_max"], pmin, pmax)
        ab = acc[k - 1, [X, Y]]
        vlo, vhi = a["vel_min"][[X, Y]], a["vel_max"][[X, Y]]
        vb = np.where(ab >= 0, np.minimum(vb + ab * h, np.maximum(vhi, vb)), np.maximum(vb + ab * h, np.minimum(vlo, vb)))
        # base: integrate the world velocity with the trapezoid rule (O(h^2) error, ~1e-7 m here)
        def world(th, b):
            return np.array([np.cos(th) * b[0] - np.sin(th) * b[1], np.sin(th) * b[0] + np.cos(th) * b[1]])
        dxy = 0.5 * h * (world(th_old, vb_old) + world(q_new[THETA], vb))
        q_new[[X, Y]] = q[[X, Y]] + dxy
        q, v = q_new, v_new
        out[k] = q
    return ts, out


def random_state(rng, limits: HumanLimits, speed_scale: float = 1.0, coupled: bool = False):
    """Random admissible p0 (box limits) and pdot0 within the velocity bounds (world-frame base velocity)."""
    a = limits.arrays()
    p = np.zeros(N_DOF)
    for j in range(N_DOF):
        lo, hi = a["pos_min"][j], a["pos_max"][j]
        if not np.isfinite(lo) or j == THETA:
            lo, hi = (-2.0, 2.0) if j != THETA else (-np.pi, np.pi)
        p[j] = rng.uniform(lo, hi)
    vb = rng.uniform(a["vel_min"], a["vel_max"]) * speed_scale
    body = slice(THETA + 1, N_DOF)
    vb[body] = feasible_velocity(p[body], vb[body], a["acc_min"][body], a["acc_max"][body], a["pos_min"][body],
                                 a["pos_max"][body])
    pd = vb.copy()
    c, s = np.cos(p[THETA]), np.sin(p[THETA])
    pd[X], pd[Y] = c * vb[X] - s * vb[Y], s * vb[X] + c * vb[Y]
    return p, pd
