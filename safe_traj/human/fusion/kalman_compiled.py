"""Compiled predict / update of the joint-space fusion filter (Ragaglia et al. section 4.1).

Drop-in twins of :func:`safe_traj.human.fusion.kalman.predict` and
:func:`safe_traj.human.fusion.kalman.update` (same signatures, same in-place effect on a
``TrackData``), running the C++ kernel of ``safe_traj._core`` (``src/human/kalman.hpp``): the
same block-diagonal scalar updates with the stale-measurement row, saw-tooth R_k, wrapped angle
innovations and eq. (58). The numpy functions stay the reference oracle
(tests/human/test_compiled_kalman.py: states and covariances within 1e-12 over long random
sequences). They cover the filter's state and covariance only, not the "limits" error bound
(``Pn``, ``Nf``, zonotope): the tracker's compiled backend is the whole tick of
:mod:`safe_traj.human.fusion.fusion_compiled`, which includes it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from safe_traj.errors import InputError

try:  # the compiled extension is optional at import time (a source tree without a build)
    from safe_traj._core import kalman_predict as _predict, kalman_update as _update
except ImportError:  # pragma: no cover - depends on the build
    _predict = _update = None

#: whether the compiled filter is importable (``safe_traj._core`` built)
AVAILABLE: bool = _predict is not None


def predict(model: Any, data: Any, t: float) -> None:
    """A-priori step to time t (eqs. 48-49), in place; see the reference ``kalman.predict``."""
    from safe_traj.human.fusion.kalman import taylor_transition  # rare path: off-nominal dt

    dt = float(t) - data.t
    if dt < 0.0:
        raise InputError(f"filter time must not go backwards: {t} < {data.t}")
    if dt == 0.0:
        return
    if abs(dt - model.params.dt) <= 1e-9:
        FT, FFT, G = model.FT4, model.FFT, model.G_flat
    else:
        F = taylor_transition(dt)
        FT, FFT, G = np.ascontiguousarray(F.T), np.ascontiguousarray(np.kron(F, F).T), model._g_flat(dt)
    prm = model.params
    check = data.t - data.oldest_valid > prm.coast_after_s
    decay = math.exp(-dt / prm.coast_time_constant_s) if check else 1.0
    _predict(data.S, data.P, FT, FFT, G, bool(check), float(data.t), data.channel_last_valid,
             float(prm.coast_after_s), decay)
    data.t = float(t)


def update(model: Any, data: Any, t: float | None = None) -> int:
    """A-posteriori step with every held, fresh-enough frame (eqs. 52-58), in place; returns the
    number of (sensor, channel) measurements used. See the reference ``kalman.update``."""
    t = data.t if t is None else float(t)
    prm = model.params
    used = int(_update(data.S, data.P, data.z, data.z_valid, data.z_t, data.z_reuse, data.channel_last_valid,
                       model.sigma_z2, model.angular_f, t, prm.reuse == "once", float(prm.max_measurement_age_s)))
    if used:
        data.n_measurement_updates += 1
        data.last_update_t = t
        data.oldest_valid = float(data.channel_last_valid.min())
    data.n_ticks += 1
    return used
