"""The planner's vocabulary of outcomes: the plan status and the typed errors.

One module for every layer (core, CLI, msg_adapters, nodes), in the way nav2's
``nav2_core/planner_exceptions.hpp`` gives its planners one exception per failure kind
that ``planner_server`` maps to an error code. The errors keep their builtin bases
(``ValueError``, ``ArithmeticError``), so code that caught those keeps working; the
mapping to the ``~/plan`` service's error codes is one table in
``msg_adapters.plan_response``.

This module is part of the numeric core: no ROS.
"""

from __future__ import annotations

from enum import Enum


class PlanStatus(str, Enum):
    """Outcome of a plan (``PlanSolution.status``).

    A ``str`` Enum: ``PlanStatus.OK == "OK"``, and it is written to JSON as its name,
    so the CLI's, the service's and the report's ``status`` strings are unchanged.
    """

    OK = "OK"
    """Converged and feasible."""
    FEASIBLE = "FEASIBLE"
    """Feasible, the best plan the search found, but its local solver did not converge: a plan the
    winch can fly, without the optimality evidence of OK (the message says why)."""
    INFEASIBLE = "INFEASIBLE"
    """A side condition cannot be met; the message names it."""
    NOT_CONVERGED = "NOT_CONVERGED"
    """The optimizer failed or was stopped before a feasible plan converged."""

    # Python 3.10/3.11 format a mixed-in Enum as "PlanStatus.OK"; the value is what
    # every table, log line and JSON document shows.
    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


FLYABLE = frozenset({PlanStatus.OK, PlanStatus.FEASIBLE})
"""The statuses of a plan the winch can fly: the service answers success and publishes it, the CLI
exits 0."""


class PlannerError(Exception):
    """Base of the errors raised by tether_planner."""


class InvalidProblem(PlannerError, ValueError):
    """An input the planner refuses; the message names the parameter, its value and the range.

    Raised by the core's checks (LoftingProblem, SideConditions, the evaluation and
    sampling inputs), so the API, the CLI and the nodes refuse the same input with the
    same message.
    """


class NumericalFailure(PlannerError, ArithmeticError):
    """A numerical method failed on a valid input.

    An integration or an iteration did not converge, or a result was not finite.
    """


class ProfileRejected(PlannerError, ValueError):
    """A winch profile (or its plan report) the follower refuses; the message is the reason."""


class PlanAbandoned(PlannerError):
    """A plan stopped before its end: the process is shutting down (nothing is published)."""
