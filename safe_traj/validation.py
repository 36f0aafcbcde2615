"""Parameter validation: one place for "finite and > 0, name the field".

Every check returns the validated value (as ``float`` / ``int``) or raises ``error`` (default
:class:`~safe_traj.errors.ConfigurationError`) with one message format::

    {owner}.{name} must be finite and > 0 s, got -1.0
    --seeds must be an integer >= 1, got 0          (owner "" for command-line options)

Construction-time only: nothing in the control tick raises.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from safe_traj.errors import ConfigurationError, SafeTrajError


def _what(owner: str, name: str) -> str:
    return f"{owner}.{name}" if owner else name


def check_positive(owner: str, name: str, value: Any, *, allow_zero: bool = False, allow_inf: bool = False,
                   unit: str = "", error: type[SafeTrajError] = ConfigurationError) -> float:
    """``value`` as a float that is > 0 (>= 0 with ``allow_zero``) and finite (or +inf with
    ``allow_inf``); ``unit`` is only for the message (SI)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = math.nan
    finite_ok = math.isfinite(v) or (allow_inf and v == math.inf)
    if not finite_ok or v < 0.0 or (v == 0.0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise error(f"{_what(owner, name)} must be {'' if allow_inf else 'finite and '}{bound}"
                    f"{' ' + unit if unit else ''}, got {value!r}")
    return v


def check_integer(owner: str, name: str, value: Any, *, minimum: int | None = None,
                  error: type[SafeTrajError] = ConfigurationError) -> int:
    """``value`` as an int (a Python or numpy integer, not a bool) that is >= ``minimum``."""
    ok = isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    if not ok or (minimum is not None and value < minimum):
        raise error(f"{_what(owner, name)} must be an integer{f' >= {minimum}' if minimum is not None else ''}, "
                    f"got {value!r}")
    return int(value)
