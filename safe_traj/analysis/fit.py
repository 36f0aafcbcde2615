"""Fit per-point speed and acceleration bounds (and joint-rate bounds) from recorded motion.

Pereira & Althoff section IV take the maxima of filtered velocities and accelerations over an
extreme-motion dataset. Maxima are dominated by whatever tracking defects survive cleaning, so
here, after glitch/missing-sample rejection (:mod:`safe_traj.human.recordings`) and the causal
per-point Kalman filter (:mod:`safe_traj.human.estimation_offline`), each bound is

    bound = margin × quantile_q( |ẏ| or |ÿ| over all usable frames of all recordings )

with ``q = 0.999`` and ``margin = 1.5`` by default (both written into the preset). The fitted
values describe the recorded tasks only: a bound fitted on slow collaborative tasks does not
cover reflex or sport motion. The raw maxima are written alongside so the margin can be judged.

Joint-rate bounds come from the closed-form IK of the filtered points and ``pdot = J⁺ ẋ``
(Pereira's appendix), joint accelerations from finite differences of ``pdot`` over consecutive
usable frames; both as margin × the signed quantiles ``1 - q`` and ``q`` (widened to contain 0).
One preset serves every predictor:

- ``[cartesian]``: per-point v_max / a_max (Γ_ACC, Γ_VEL, Γ_POS; loaded by
  :meth:`CartesianParameters.from_toml`);
- ``[ragaglia.<dof>]``: the human model's velocity and acceleration bounds of every DOF for
  ``ragaglia`` / ``ragaglia_pos`` -- walking speeds ``x`` (forward, signed: backward steps give
  ``vel_min < 0``), ``y`` (lateral) in the body frame, ``theta``, ``rho``, and each arm joint
  (``r1..r4`` and ``l1..l4``, left and right pooled per ``alpha_i``); positions keep Table 1 and
  its shoulder coupling (eq. 34), which are anatomical, not fitted;
- ``[joint_space]``: the ``js`` predictor's ``alpha1..alpha4`` velocity/acceleration bounds
  (the same pooled fits), ``shoulder_acc_max`` (a_S,max: the shoulders' fitted Cartesian
  acceleration bound) and ``frame_angular_acc_max`` (u_max: margin × quantile of
  ``|(θ̈, ρ̈)|``).

:func:`load_preset` reads any of them (``pereira2017``, ``iso13855`` or a TOML) into the
parameters of every predictor.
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
from safe_traj.human.model import (
    DOF_NAMES, N_DOF, N_POINTS, POINTS, RHO, THETA, X, Y, HumanModel,
)
from safe_traj.human.occupancy.cartesian import CartesianParameters, PointLimits
from safe_traj.human.occupancy.preset import ARM_DOFS, Preset, load_joint_bounds, load_preset
from safe_traj.human.recordings import find_recordings, read_recording

__all__ = ["FitConfig", "FitResult", "Preset", "fit_recordings", "write_preset", "load_joint_bounds", "load_preset"]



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
    bvh_scale: float | None = None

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
    dofs: dict[str, dict[str, float]] | None = None
    frame_angular_acc: float | None = None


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
        rec = read_recording(f, bvh_scale=cfg.bvh_scale)
        if cfg.max_frames is not None:
            from safe_traj.analysis.conformance import truncate_report
            from safe_traj.human.recordings import Recording

            n = cfg.max_frames
            rec = Recording(rec.times[:n], rec.points[:n], rec.valid[:n], rec.frame_rate, rec.source,
                            truncate_report(rec, n))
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
    joint = dofs = None
    u_max = None
    nj = 0
    if cfg.joint and jv:
        V = np.concatenate(jv)
        A = np.concatenate(ja)
        nj = int(V.shape[0])
        if nj:
            joint = {name: _signed_bounds(V[:, list(d)].reshape(-1), A[:, list(d)].reshape(-1), q, cfg.margin)
                     for name, d in ARM_DOFS.items()}
            dofs = {}
            for i, name in enumerate(DOF_NAMES):
                arm = next((a for a, d in ARM_DOFS.items() if i in d), None)
                dofs[name] = joint[arm] if arm else _signed_bounds(V[:, i], A[:, i], q, cfg.margin)
            w = np.hypot(A[:, THETA], A[:, RHO])
            w = w[np.isfinite(w)]
            u_max = cfg.margin * float(np.quantile(w, q)) if w.size else None
    return FitResult(cfg, params, sq, aq, smax, amax, ns, used, joint, nj, dofs, u_max)


def _signed_bounds(v: np.ndarray, a: np.ndarray, q: float, margin: float) -> dict[str, float]:
    """margin × the signed quantiles 1 - q and q of velocities ``v`` and accelerations ``a``,
    widened to contain 0, plus the raw absolute maxima."""
    v, a = v[np.isfinite(v)], a[np.isfinite(a)]
    return {
        "vel_min": margin * min(float(np.quantile(v, 1 - q)), 0.0),
        "vel_max": margin * max(float(np.quantile(v, q)), 0.0),
        "acc_min": margin * min(float(np.quantile(a, 1 - q)), 0.0),
        "acc_max": margin * max(float(np.quantile(a, q)), 0.0),
        "vel_abs_max": float(np.abs(v).max()), "acc_abs_max": float(np.abs(a).max()),
    }


def _body_frame(pd: np.ndarray, theta: float) -> np.ndarray:
    """``pdot`` with the base velocity (x, y) expressed in the body frame (forward, lateral),
    as Ragaglia's walking bounds are."""
    out = pd.copy()
    c, s_ = np.cos(theta), np.sin(theta)
    out[X] = c * pd[X] + s_ * pd[Y]
    out[Y] = -s_ * pd[X] + c * pd[Y]
    return out


def _joint_rates(tr: Any, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Joint velocities at usable frames (every ``stride``-th) and accelerations from finite
    differences of consecutive usable frames' velocities."""
    from safe_traj.analysis.conformance import median_dimensions
    from safe_traj.human.model import inverse_kinematics

    usable = tr.frame_usable()
    model = HumanModel(median_dimensions(tr, usable))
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
                pd.append(_body_frame(np.linalg.lstsq(J, tr.velocities[kk].reshape(-1), rcond=None)[0], p[THETA]))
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
    if res.dofs:
        out += ["# Ragaglia's human model: velocity/acceleration bounds per DOF (x, y body frame, m/s;",
                "# angles rad/s); positions and the shoulder coupling stay Table 1's."]
        for name, b in res.dofs.items():
            out += [f"[ragaglia.{name}]"] + [f"{k} = {b[k]!r}" for k in ("vel_min", "vel_max", "acc_min", "acc_max")]
            out += [f"# raw |vel| max {b['vel_abs_max']:.4g}, |acc| max {b['acc_abs_max']:.4g}", ""]
    if res.joint:
        sh = max(res.params.r_shoulder.a_max, res.params.l_shoulder.a_max)
        out += ["[joint_space]", f"shoulder_acc_max = {sh!r}"]
        if res.frame_angular_acc is not None:
            out.append(f"frame_angular_acc_max = {res.frame_angular_acc!r}")
        out.append("")
        for name, b in res.joint.items():
            out += [f"[joint_space.{name}]"] + [f"{k} = {b[k]!r}" for k in ("vel_min", "vel_max", "acc_min", "acc_max")]
            out += [f"# raw |vel| max {b['vel_abs_max']:.4g}, |acc| max {b['acc_abs_max']:.4g}", ""]
    return "\n".join(out)


def write_preset(res: FitResult, path: str | Path) -> Path:
    """Write :func:`preset_toml` atomically to ``path``."""
    from safe_traj.atomic_file import write_text_atomic

    return write_text_atomic(path, preset_toml(res))


_ = DOF_NAMES  # DOF order documented in safe_traj.human.model


# ---------------------------------------------------------------------------- cross-validation


@dataclass
class CrossValidation:
    """Leave-one-task-category-out results: per left-out category, the conformance results on
    its recordings with the preset fitted on the other categories (``fitted``) and with the
    reference preset (``reference``), and the fitted presets."""

    categories: list[str]
    fitted: dict[str, Any]
    reference: dict[str, Any]
    presets: dict[str, FitResult]
    reference_name: str


def categories_of(files: Sequence[Path]) -> dict[str, list[Path]]:
    """Task category of each recording: its folder name (``CollaborativeLifting/3.csv``)."""
    out: dict[str, list[Path]] = {}
    for f in files:
        out.setdefault(Path(f).parent.name, []).append(Path(f))
    return out


def cross_validate(paths: Sequence[str | Path], conf_cfg: Any, fit_cfg: FitConfig | None = None,
                   workers: int = 1, show_progress: bool = False) -> CrossValidation:
    """For every task category: fit a preset on all other categories (``fit_cfg``), check the
    left-out category with it and with ``conf_cfg``'s own preset (the reference). Needs at
    least two categories."""
    from dataclasses import replace as _replace

    from safe_traj.analysis.conformance import run_conformance

    fit_cfg = fit_cfg or FitConfig()
    cats = categories_of(find_recordings(paths))
    if len(cats) < 2:
        raise ConfigurationError(f"cross-validation needs recordings in >= 2 task folders, got {sorted(cats)}")
    fitted, reference, presets = {}, {}, {}
    for c, files in cats.items():
        train = [f for k, fs in cats.items() if k != c for f in fs]
        res = fit_recordings(train, fit_cfg)
        presets[c] = res
        pre = _preset_from_fit(res, f"fitted without {c}")
        cfg = _replace(conf_cfg, cartesian=pre.cartesian, ragaglia=pre.ragaglia, joint_space=pre.joint_space,
                       preset_name=pre.name)
        fitted[c] = run_conformance(files, cfg, show_progress=show_progress, workers=workers)
        reference[c] = run_conformance(files, conf_cfg, show_progress=show_progress, workers=workers)
    return CrossValidation(sorted(cats), fitted, reference, presets, conf_cfg.preset_name)


def _preset_from_fit(res: FitResult, name: str) -> Preset:
    """The :class:`Preset` a fit result's TOML would load (same code path: through the text)."""
    import tempfile

    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "preset.toml"
        p.write_text(preset_toml(res), encoding="utf-8")
        pre = load_preset(p)
    return Preset(pre.cartesian._replace(source=name), pre.ragaglia, pre.joint_space, name)


def cross_validation_markdown(cv: CrossValidation) -> str:
    """Per left-out category and model: own-set (strict) and paper-style containment and the
    mean whole-body volume, fitted preset vs reference, at every interval."""
    out = ["# Cross-validation: leave one task category out", "",
           f"Each category is checked with a preset fitted on the others (q = {next(iter(cv.presets.values())).config.quantile}, "
           f"margin = {next(iter(cv.presets.values())).config.margin}) and with `{cv.reference_name}`. "
           "Cells: own-set strict % / paper-style % / mean body volume m³, fitted -> reference.", ""]
    for c in cv.categories:
        fr, rr = cv.fitted[c], cv.reference[c]
        t1f, t1r = fr.table1(), rr.table1()
        t2f, t2r = {(r["model"], r["t_b_ms"]): r for r in fr.table2()}, {(r["model"], r["t_b_ms"]): r for r in rr.table2()}
        ivs = [(round(a * 1000, 1), round(b * 1000, 1)) for a, b in fr.config.intervals]
        out += [f"## left out: {c} ({len(fr.recordings)} recordings)", "",
                "| model | " + " | ".join(f"[{a}, {b}] ms" for a, b in ivs) + " |", "|---|" + "---|" * len(ivs)]
        for m in [m for m in fr.models() if m not in ("cs", "still")]:
            cells = []
            for a, b in ivs:
                f = next(x for x in t1f if x["model"] == m and (x["t_a_ms"], x["t_b_ms"]) == (a, b))
                r = next(x for x in t1r if x["model"] == m and (x["t_a_ms"], x["t_b_ms"]) == (a, b))
                vf, vr = t2f.get((m, b), {}), t2r.get((m, b), {})
                cells.append(f"{100 * f['fraction_contained_strict']:.2f} -> {100 * r['fraction_contained_strict']:.2f} / "
                             f"{100 * f['fraction_contained']:.2f} -> {100 * r['fraction_contained']:.2f} / "
                             f"{vf.get('mean_volume_body_m3', float('nan')):.3g} -> {vr.get('mean_volume_body_m3', float('nan')):.3g}")
            out.append(f"| {m} | " + " | ".join(cells) + " |")
        out.append("")
    out += ["Fitted bounds (right wrist v_max m/s, a_max m/s²; ragaglia r4 vel_max rad/s) per left-out category: "
            + "; ".join(f"{c}: {p.params.r_wrist.v_max:.2f}, {p.params.r_wrist.a_max:.1f}"
                        + (f", {p.dofs['r4']['vel_max']:.2f}" if p.dofs else "") for c, p in cv.presets.items())]
    return "\n".join(out) + "\n"
