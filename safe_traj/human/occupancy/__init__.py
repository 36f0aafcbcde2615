"""Human reachable-occupancy predictors; all return ``list[SweptVolume]`` (see :mod:`.base`).

Predictors defined here (import lazily from their modules): ``ragaglia`` / ``ragaglia_pos``
(:mod:`.ragaglia`, Ragaglia et al. Alg. 1 + 2 and the positions-only variant of their ref. [26]),
``js`` (:mod:`.joint_space`, Pereira & Althoff III-C). The sweep machinery is in :mod:`.sweep`.
"""

from safe_traj.human.occupancy.base import OccupancyPredictor, check_interval, group_name

__all__ = ["OccupancyPredictor", "check_interval", "group_name"]
