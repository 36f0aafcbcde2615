"""safe_traj: industrial robots next to people, without ever hitting them.

Data flows one way, one sub-package per stage::

    sensors -> human.fusion -> human.occupancy -> robot.constraints -> robot.controller -> command

Implements Ragaglia, Zanchettin, Rocco (Mechatronics 2018) and Pereira, Althoff (IROS 2017).
"""

from safe_traj.errors import ConfigurationError, InputError, ModelError, SafeTrajError
from safe_traj.geometry.volume import SweptVolume

__version__ = "0.1.0"

__all__ = ["SafeTrajError", "ConfigurationError", "InputError", "ModelError", "SweptVolume", "__version__"]
