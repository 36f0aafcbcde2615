"""Fit per-point speed and acceleration bounds (and joint-rate bounds) from recorded motion.

Pereira & Althoff section IV take the maxima of filtered velocities and accelerations over an
extreme-motion dataset. Maxima are dominated by whatever tracking defects survive cleaning, so
here, after glitch/missing-sample rejection (:mod:`safe_traj.human.recordings`) and the causal
per-point Kalman filter (:mod:`safe_traj.human.estimation_offline`), each bound is

    bound = margin × quantile_q( |ẏ| or |ÿ| over all usable frames of all recordings )

with ``q = 0.999`` and ``margin = 1.5`` by default (both written into the preset). The fitted
values describe the recorded tasks only: a bound fitted on slow collaborative tasks does not
cover reflex or sport motion. The raw maxima are written alongside so the margin can be judged.

Joint-rate bounds (``alpha1..alpha4`` of both arms, pooled per DOF) come from the closed-form IK
of the filtered points and ``pdot = J⁺ ẋ``; joint accelerations from finite differences of
``pdot``; both as margin × quantiles ``1 - q`` and ``q`` (signed).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from safe_traj.errors import ConfigurationError, SafeTrajError
from safe_traj.human.estimation_offline import KalmanParameters, filter_recording
from safe_traj.human.model import DOF_NAMES, L1, L2, L3, L4, N_DOF, N_POINTS, POINTS, R1, R2, R3, R4, HumanModel
from safe_traj.human.occupancy.cartesian import CartesianParameters, PointLimits
from safe_traj.human.recordings import find_recordings, read_recording

__all__ = ["FitConfig", "FitResult", "fit_recordings", "write_preset", "load_joint_bounds"]

#: arm DOFs pooled per alpha_i: (right, left)
ARM_DOFS = {"alpha1": (R1, L1), "alpha2": (R2, L2), "alpha3": (R3, L3), "alpha4": (R4, L4)}


@dataclass(frozen=True)
class FitConfig:
    """``quantile`` q in (0.5, 1]; ``margin`` >= 1 multiplies every fitted bound; ``joint``:
    also fit joint-rate bounds (needs the human model's IK); ``joint_stride``: every N-th usable
    frame for the joint fit."""

    quantile: float = 0.999
    margin: float = 1.5
    joint: bool = True
    joint_stride: int = 5
    kalman: KalmanParameters = field(default_factory=KalmanParameters)
    max_frames: int | None = None

    def __post_init__(self) -> None:
        if not (0.5 < self.quantile <= 1.0):
            raise ConfigurationError(f"quantile must be in (0.5, 1], got {self.quantile!r}")
        if not (math.isfinite(self.margin) and self.margin >= 1.0):
            raise ConfigurationError(f"margin must be >= 1, got {self.margin!r}")
        if int(self.joint_stride) < 1:
            raise ConfigurationError(f"joint_stride must be >= 1, got {self.joint_stride!r}")


@dataclass
class FitResult:
    config: FitConfig
    params: CartesianParameters
    speed_quantile: dict[str, float]
    accel_quantile: dict[str, float]
    speed_max: dict[str, float]
    accel_max: dict[str, float]
    samples: dict[str, int]
    recordings: list[str]
    joint: dict[str, dict[str, float]] | None = None
    joint_samples: int = 0


def fit_recordings(paths: Sequence[str | Path], cfg: FitConfig | None = None) -> FitResult:
    """Fit the bounds from every recording found under ``paths`` (module docstring)."""
    cfg = cfg or FitConfig()
    files = find_recordings(paths)
    speeds: list[list[np.ndarray]] = [[] for _ in POINTS]
    accs: list[list[np.ndarray]] = [[] for _ in POINTS]
    jv: list[np.ndarray] = []
    ja: list[np.ndarray] = []
    used: list[str] = []
    for f in files:
        rec = read_recording(f)
        if cfg.max_frames is not None:
            from safe_traj.analysis.conformance import _truncate_report
            from safe_traj.human.recordings import Recording

            n = cfg.max_frames
            rec = Recording(rec.times[:n], rec.points[:n], rec.valid[:n], rec.frame_rate, rec.source,
                            _truncate_report(rec, n))
        tr = filter_recording(rec, cfg.kalman)
        for i in range(N_POINTS):
            u = tr.usable[:, i]
            speeds[i].append(np.linalg.norm(tr.velocities[u, i], axis=1))
            accs[i].append(np.linalg.norm(tr.accelerations[u, i], axis=1))
        used.append(str(f))
        if cfg.joint:
            v, a = _joint_rates(tr, cfg.joint_stride)
            jv.append(v)
            ja.append(a)
    q = cfg.quantile
    sq, aq, smax, amax, ns = {}, {}, {}, {}, {}
    lims = {}
    for i, p in enumerate(POINTS):
        s = np.concatenate(speeds[i]) if speeds[i] else np.zeros(0)
        a = np.concatenate(accs[i]) if accs[i] else np.zeros(0)
        if s.size == 0:
            raise ConfigurationError(f"no usable samples of point {p!r} in {len(files)} recordings")
        sq[p], aq[p] = float(np.quantile(s, q)), float(np.quantile(a, q))
        smax[p], amax[p] = float(s.max()), float(a.max())
        ns[p] = int(s.size)
        lims[p] = PointLimits(cfg.margin * sq[p], cfg.margin * aq[p])
    base = CartesianParameters.pereira2017()
    params = base._replace(**lims, source=f"safe-traj fit: q={q}, margin={cfg.margin}, {len(used)} recordings")
    joint = None
    nj = 0
    if cfg.joint and jv:
        V = np.concatenate(jv)
        A = np.concatenate(ja)
        nj = int(V.shape[0])
        joint = {}
        if nj:
            for name, dofs in ARM_DOFS.items():
                v = V[:, list(dofs)].reshape(-1)
                a = A[:, list(dofs)].reshape(-1)
                v, a = v[np.isfinite(v)], a[np.isfinite(a)]
                joint[name] = {
                    "vel_min": cfg.margin * min(float(np.quantile(v, 1 - q)), 0.0),
                    "vel_max": cfg.margin * max(float(np.quantile(v, q)), 0.0),
                    "acc_min": cfg.margin * min(float(np.quantile(a, 1 - q)), 0.0),
                    "acc_max": cfg.margin * max(float(np.quantile(a, q)), 0.0),
                    "vel_abs_max": float(np.abs(v).max()), "acc_abs_max": float(np.abs(a).max()),
                }
    return FitResult(cfg, params, sq, aq, smax, amax, ns, used, joint, nj)


def _joint_rates(tr: Any, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Joint velocities at usable frames (every ``stride``-th) and accelerations from finite
    differences of consecutive usable frames' velocities."""
    from safe_traj.analysis.conformance import _median_dimensions
    from safe_traj.human.model import inverse_kinematics

    usable = tr.frame_usable()
    model = HumanModel(_median_dimensions(tr, usable))
    idx = np.flatnonzero(usable)
    vs, as_ = [], []
    dt = float(tr.times[1] - tr.times[0]) if len(tr.times) > 1 else 1.0
    for k in idx[::stride]:
        if k + 1 >= len(usable) or not usable[k + 1] or (tr.segment[k] != tr.segment[k + 1]).any():
            continue
        try:
            pd = []
            for kk in (k, k + 1):
                p, _ = inverse_kinematics(tr.positions[kk])
                J = model.point_jacobians(p).reshape(3 * N_POINTS, N_DOF)
                pd.append(np.linalg.lstsq(J, tr.velocities[kk].reshape(-1), rcond=None)[0])
        except (SafeTrajError, np.linalg.LinAlgError, ValueError):
            continue
        vs.append(pd[0])
        as_.append((pd[1] - pd[0]) / dt)
    if not vs:
        return np.zeros((0, N_DOF)), np.zeros((0, N_DOF))
    return np.array(vs), np.array(as_)


def preset_toml(res: FitResult) -> str:
    """The preset TOML: ``[cartesian]`` (loaded by ``CartesianParameters.from_toml``), ``[fit]``
    (how it was made, raw quantiles/maxima) and ``[joint.alpha1..4]`` bounds."""
    out = ["# Written by `safe-traj fit`. Bounds = margin x quantile of the filtered, glitch-free",
           f"# recorded motion (q = {res.config.quantile}, margin = {res.config.margin}); they describe the",
           "# recorded tasks only (not reflex or sport motion).", "", res.params.to_toml()]
    out += ["[fit]", f"quantile = {res.config.quantile!r}", f"margin = {res.config.margin!r}",
            f"recordings = {json.dumps(res.recordings)}", f"joint_samples = {res.joint_samples}", ""]
    for p in POINTS:
        out += [f"[fit.points.{p}]", f"samples = {res.samples[p]}",
                f"speed_quantile = {res.speed_quantile[p]!r}", f"speed_max = {res.speed_max[p]!r}",
                f"accel_quantile = {res.accel_quantile[p]!r}", f"accel_max = {res.accel_max[p]!r}", ""]
    if res.joint:
        for name, b in res.joint.items():
            out += [f"[joint.{name}]"] + [f"{k} = {v!r}" for k, v in b.items()] + [""]
    return "\n".join(out)


def write_preset(res: FitResult, path: str | Path) -> Path:
    """Write :func:`preset_toml` atomically to ``path``."""
    from safe_traj.atomic_file import write_text_atomic

    return write_text_atomic(path, preset_toml(res))


def load_joint_bounds(path: str | Path) -> dict[str, dict[str, float]]:
    """The ``[joint]`` tables of a fitted preset (rad/s, rad/s²): ``{alpha_i: {vel_min, ...}}``."""
    import tomllib

    try:
        data = tomllib.loads(Path(path).read_text(encoding="utf-8"))
    except (FileNotFoundError, tomllib.TOMLDecodeError) as exc:
        raise ConfigurationError(f"preset {str(path)!r}: {exc}") from None
    joint = data.get("joint", {})
    for name, b in joint.items():
        if name not in ARM_DOFS:
            raise ConfigurationError(f"preset {str(path)!r}: unknown joint table {name!r}")
        if not (b.get("vel_min", 0) <= 0 <= b.get("vel_max", 0) and b.get("acc_min", 0) <= 0 <= b.get("acc_max", 0)):
            raise ConfigurationError(f"preset {str(path)!r}: joint.{name} bounds must bracket 0")
    return joint


_ = DOF_NAMES  # DOF order documented in safe_traj.human.model
