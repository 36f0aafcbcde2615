"""Human reachable-occupancy predictors; all return ``list[SweptVolume]`` (see :mod:`.base`).

Predictors defined here (import lazily from their modules): ``ragaglia`` / ``ragaglia_pos``
(:mod:`.ragaglia`, Ragaglia et al. Alg. 1 + 2 and the positions-only variant of their ref. [26]),
``js`` (:mod:`.joint_space`, Pereira & Althoff III-C), ``acc`` / ``vel`` / ``pos``
(:mod:`.cartesian`, Pereira & Althoff III-B, CE/BE in :mod:`.balls`), ``iso`` (:mod:`.iso13855`,
the 1.6 m/s baseline) and the per-part alternatives of every model (:mod:`.combination`).
The sweep machinery is in :mod:`.sweep`; union volumes (Table II) in :mod:`.measure`.
"""

from safe_traj.human.occupancy.base import OccupancyPredictor, check_interval, group_name

__all__ = ["OccupancyPredictor", "check_interval", "group_name"]
