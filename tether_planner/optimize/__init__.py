"""The lofting optimizer: ejection angle and switching times that maximise Delta E (Eq. 25-26).

Modules, each depending only on those above it:

- ``decision``: the decision vector z = [theta0, t_1/T_f, ...] and operations that keep it a plan;
- ``model``: batched evaluation of plans and the side conditions as constraint functions;
- ``local``: the local solvers (batched Newton, SQP, SLSQP) and their result;
- ``starts``: starting points (Eq. 29, grid, quasi-random samples, insertions);
- ``search``: the global search over arc structures, within a time budget;
- ``planning``: ``plan`` and ``family``, and the report they return.
"""

from .local import near_pass_distance
from .planning import family, plan

__all__ = ["family", "near_pass_distance", "plan"]
