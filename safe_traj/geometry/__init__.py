"""Geometry shared by the human and robot sides: the obstacle volume type and distances."""

from safe_traj.geometry.volume import SweptVolume

__all__ = ["SweptVolume"]
