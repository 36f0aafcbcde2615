"""The package's exception hierarchy.

Everything raised on purpose by safe_traj derives from :class:`SafeTrajError`, so a caller
can catch the package's errors without catching programming bugs. Construction-time
errors (bad parameters, missing files, unknown frames) raise; inside the control loop
nothing raises: the tick brakes and reports why in its diagnostics.
"""

from __future__ import annotations


class SafeTrajError(Exception):
    """Base class of every exception raised on purpose by safe_traj."""


class ConfigurationError(SafeTrajError, ValueError):
    """A parameter, file or description is invalid; the message names the offending value."""


class ModelError(SafeTrajError):
    """A robot or human model could not be built (URDF does not load, frame missing, ...)."""


class InputError(SafeTrajError, ValueError):
    """A run-time input (state, measurement, obstacle) is malformed at an API boundary."""
