"""The fusion tick compiled: predict, update, error bound, saturation and output in one call.

:class:`~safe_traj.human.fusion.tracker.HumanTracker` with ``backend="compiled"`` (the default when
``safe_traj._core`` is built and the process model is ``"limits"``) runs, per track and tick, one
call of ``FusionTrackCore.tick`` (``src/human/fusion.hpp``): the a-priori step (Ragaglia et al.
eqs. 48-49) with the propagation of the sound error bound (noise-only covariances ``Pn``, ``Nf``,
motion-error zonotope), the update with every held frame (eqs. 52-58, the stale row h(a), the
input enclosure and the Joseph-form noise update of :mod:`safe_traj.human.fusion.kalman`), the
saturation of eqs. (59-65) with its known shift moved into the zonotope's centre, and the output
of :func:`safe_traj.human.fusion.bounds.make_estimate` (forward kinematics, J and dJ/dt, the
point bounds of :func:`~safe_traj.human.fusion.bounds.sound_error_bounds` with the learnt mismatch,
:func:`~safe_traj.human.fusion.bounds.smooth_bounds`). The same operations in the same order as
the numpy functions, which stay the reference oracle (tests/human/test_fusion_compiled.py: states,
bounds and estimates within 1e-12 on random inputs and along fusion runs): every approximation,
and the side it errs on, is the reference's.

Model/data split: :func:`model_core` builds the constants of one :class:`FusionModel` once (cached
on it); :func:`track_core` binds one :class:`TrackData`'s arrays (and the track's learnt mismatch
array) by reference, so the compiled and the numpy code share one state, in place, and the
compiled tick allocates nothing. The ``"taylor"`` process model has no compiled tick (the backend
resolves to the reference).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from safe_traj.errors import ConfigurationError

try:  # the compiled extension is optional at import time (a source tree without a build)
    from safe_traj._core import FusionModelCore as _ModelCore, FusionTrackCore as _TrackCore
except ImportError:  # pragma: no cover - depends on the build
    _ModelCore = _TrackCore = None

#: whether the compiled fusion tick is importable (``safe_traj._core`` built with fusion.hpp)
AVAILABLE: bool = _ModelCore is not None

BACKENDS = ("compiled", "reference")

#: layout of ``FusionTrackCore.out_buffer()``: name -> (start, stop, shape)
OUT_LAYOUT: dict[str, tuple[int, int, tuple[int, ...]]] = {}
_o = 0
for _name, _shape in (("p", (12,)), ("pdot", (12,)), ("pddot", (12,)), ("points", (9, 3)), ("point_velocities", (9, 3)),
                      ("point_accelerations", (9, 3)), ("position_error_bound", (9,)), ("velocity_error_bound", (9,)),
                      ("hist_bp", (12,)), ("hist_sd", (12,)), ("p_cov", (12, 12))):
    _n = int(np.prod(_shape))
    OUT_LAYOUT[_name] = (_o, _o + _n, _shape)
    _o += _n
OUT_SIZE = _o


def supports(model: Any) -> bool:
    """The compiled tick covers this FusionModel (process model ``"limits"``)."""
    return model.params.process_model == "limits"


def resolve_backend(backend: str | None, model: Any) -> str:
    """``backend`` checked: None -> ``"compiled"`` when built and :func:`supports` the model, else
    ``"reference"``; ``"compiled"`` for a model it does not cover, or unbuilt, raises
    ConfigurationError naming the value."""
    if backend is None:
        return "compiled" if AVAILABLE and supports(model) else "reference"
    if backend not in BACKENDS:
        raise ConfigurationError(f"unknown fusion backend {backend!r} (compiled, reference)")
    if backend == "compiled":
        if not AVAILABLE:
            raise ConfigurationError("fusion backend='compiled' needs the extension safe_traj._core (build the package)")
        if not supports(model):
            raise ConfigurationError(f"fusion backend='compiled' needs process_model='limits', got "
                                     f"{model.params.process_model!r}")
    return backend


def unique_directions(U: np.ndarray) -> np.ndarray:
    """The rows of ``U`` (n, 3) without exact repeats up to sign (the covering grid's cube faces
    share their edges): the support function is even, h(-u) = h(u), so its maximum over the
    rows is unchanged, bit for bit."""
    U = np.asarray(U, dtype=float)
    lead = U[np.arange(len(U)), np.argmax(U != 0.0, axis=1)]
    canon = np.where(lead[:, None] < 0, -U, U)
    _, first = np.unique(canon, axis=0, return_index=True)
    return U[np.sort(first)]


def _f(a: Any) -> list[float]:
    return [float(x) for x in np.asarray(a, dtype=float).ravel()]


def model_core(model: Any, bounds: Any) -> Any:
    """The ``FusionModelCore`` of ``model`` (a FusionModel) with the saturation ``bounds``
    (SaturationBounds), built once and cached on the model per bounds object."""
    from safe_traj.human.fusion import bounds as bmod
    from safe_traj.human.fusion.kalman import N_DOF
    from safe_traj.human.fusion.saturation import _boxes, _margin_boxes

    cache = model.__dict__.setdefault("_compiled_cores", {})
    key = id(bounds)
    got = cache.get(key)
    if got is not None and got[0] is bounds:
        return got[1]
    prm = model.params
    q = np.square(model.design_acceleration()[:N_DOF]) * prm.process_time_s
    scal = [prm.dt, prm.process_sigma_dimension**2, prm.coast_after_s, prm.coast_time_constant_s,
            prm.max_measurement_age_s, model.theta_rate_bound, prm.bound_sigma, prm.covariance_inflation,
            prm.velocity_model_error_mps, prm.position_bound_shrink_mps, prm.velocity_bound_shrink_mps2,
            prm.bound_shrink_time_s, bmod._DIRS_FACTOR, bmod.JDOT_STEP_S]
    ch = np.concatenate([model.sigma_z2, model.angular_f, model.vel_bound, model.acc_bound])
    pts = np.concatenate([model.model_error, model.length_dependency.astype(float).ravel()])
    plo, phi, vlo, vhi, alo, ahi = _boxes(bounds)
    sat = np.concatenate([plo, phi, vlo, vhi, alo, ahi, bounds.lengths_min, bounds.lengths_max,
                          np.asarray(bounds.walk_vel, float), np.asarray(bounds.walk_acc, float)])
    lo, hi = _margin_boxes(bounds, prm.dt)
    core = _ModelCore(model.n_sensors, prm.zonotope_generators, [float(x) for x in scal], _f(model.FT4), _f(model.FFT),
                      _f(model.G_flat), _f(q), _f(ch), _f(pts), _f(sat), _f(np.concatenate([lo.ravel(), hi.ravel()])),
                      _f(unique_directions(bmod._DIRS)), bool(bounds.theta_periodic), bool(bounds.coupled_shoulder), prm.reuse == "once")
    cache[key] = (bounds, core)
    return core


def track_core(model: Any, bounds: Any, data: Any, bias: np.ndarray) -> Any:
    """The ``FusionTrackCore`` bound (by reference, no copy) to ``data``'s arrays and the track's
    learnt per-sensor mismatch ``bias`` (n_sensors, 9, 3)."""
    if not (bias.dtype == np.float64 and bias.flags.c_contiguous and bias.shape == (model.n_sensors, 9, 3)):
        raise ConfigurationError(f"track_core: bias must be C-contiguous float64 ({model.n_sensors}, 9, 3)")
    return _TrackCore(model_core(model, bounds), data.S, data.P, data.Pn, data.Nf, data.Zc, data.ZG, data.z,
                      data.z_valid.view(np.uint8), data.z_t, data.z_reuse, data.z_R, data.channel_last_valid,
                      data.input_scale, data.bound_p, data.bound_v, data._sc, bias)


def views(buf: np.ndarray) -> tuple[np.ndarray, ...]:
    """:func:`unpack` as a tuple in :data:`OUT_LAYOUT` order (p, pdot, pddot, points,
    point_velocities, point_accelerations, position_error_bound, velocity_error_bound, hist_bp,
    hist_sd, p_cov), the hot path's cheaper form."""
    return (buf[0:12], buf[12:24], buf[24:36], buf[36:63].reshape(9, 3), buf[63:90].reshape(9, 3),
            buf[90:117].reshape(9, 3), buf[117:126], buf[126:135], buf[135:147], buf[147:159],
            buf[159:303].reshape(12, 12))


assert [v[:2] for v in OUT_LAYOUT.values()] == [(0, 12), (12, 24), (24, 36), (36, 63), (63, 90), (90, 117), (117, 126),
                                                (126, 135), (135, 147), (147, 159), (159, 303)]

_LAYOUT_ITEMS = tuple((k, a, b, shape if len(shape) > 1 else None) for k, (a, b, shape) in OUT_LAYOUT.items())


def unpack(buf: np.ndarray) -> dict[str, np.ndarray]:
    """Views of a (read-only) copy of ``out_buffer()`` by :data:`OUT_LAYOUT` name."""
    return {k: (buf[a:b] if shape is None else buf[a:b].reshape(shape)) for k, a, b, shape in _LAYOUT_ITEMS}


def tick_counters(data: Any, used: int, t_update: float) -> None:
    """The diagnostics counters of ``kalman.update`` after a compiled update."""
    if used:
        data.n_measurement_updates += 1
        data.last_update_t = float(t_update)
    data.n_ticks += 1


__all__ = ["AVAILABLE", "BACKENDS", "OUT_LAYOUT", "model_core", "resolve_backend", "supports", "track_core",
           "tick_counters", "unpack", "views"]
