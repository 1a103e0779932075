"""Geometric trajectories for the baselines: a lawnmower sweep and random waypoints (SPEC 7)."""

from .sweeps import lawnmower_paths, random_waypoint_paths, strip_bounds

__all__ = ["lawnmower_paths", "random_waypoint_paths", "strip_bounds"]
