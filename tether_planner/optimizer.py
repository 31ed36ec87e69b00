"""Public entry points of ``tether_planner.optimize`` under their historical module name."""

from .optimize import family, near_pass_distance, plan

__all__ = ["family", "near_pass_distance", "plan"]
