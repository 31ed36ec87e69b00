"""Public entry points of the optimizer (``tether_planner.optimize``), under their historical name."""

from .optimize import family, near_pass_distance, plan

__all__ = ["family", "near_pass_distance", "plan"]
