"""The ``~/plan`` service (std_srvs/srv/Trigger) message: JSON <-> plan result or error.

Success: ``success=True``, ``message`` = compact JSON of the plan (the keys of
``tether-plan optimize --json``) plus ``plan_id``. Failure: ``success=False``,
``message`` = ``{"error": CODE, "message": "..."}`` with CODE one of
:data:`ERROR_CODES`, from :data:`ERROR_CODE_OF` (the one table from the core's
statuses and typed errors to the codes, as nav2's planner_server maps its planner
exceptions). Only strict JSON is written (non-finite numbers are already ``null`` in
the plan JSON; a stray one is refused rather than sent as ``NaN``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from tether_planner.errors import (
    InvalidProblem,
    NumericalFailure,
    PlanAbandoned,
    PlannerError,
    PlanStatus,
)

INVALID_PARAMETERS = "INVALID_PARAMETERS"
INFEASIBLE = "INFEASIBLE"
NOT_CONVERGED = "NOT_CONVERGED"
ERROR_CODES = (INVALID_PARAMETERS, INFEASIBLE, NOT_CONVERGED)

ERROR_CODE_OF = {
    PlanStatus.OK: None,
    PlanStatus.FEASIBLE: None,
    PlanStatus.INFEASIBLE: INFEASIBLE,
    PlanStatus.NOT_CONVERGED: NOT_CONVERGED,
    InvalidProblem: INVALID_PARAMETERS,
    NumericalFailure: NOT_CONVERGED,
    PlanAbandoned: NOT_CONVERGED,
    PlannerError: NOT_CONVERGED,
}
"""Service error code of each plan status (None: success) and error type. An error takes
the code of the first of its classes (its MRO) in the table; the ``PlannerError`` row
covers a new error type until it gets a row of its own."""


def compact_json(value) -> str:
    """Strict, compact JSON text (no spaces, no NaN/Infinity)."""
    return json.dumps(value, separators=(",", ":"), allow_nan=False)


def error_for_status(status) -> str | None:
    """Error code of a PlanSolution status (PlanStatus or its str).

    OK and FEASIBLE (a plan to fly) -> None; an unknown string, which no PlanSolution
    holds, -> NOT_CONVERGED (it is no success).
    """
    return ERROR_CODE_OF.get(status, NOT_CONVERGED)


def error_for_exception(exc: PlannerError) -> str:
    """Error code of a typed planner error (:data:`ERROR_CODE_OF`, by its class hierarchy)."""
    return next(ERROR_CODE_OF[cls] for cls in type(exc).__mro__ if cls in ERROR_CODE_OF)


def exception_message(exc: PlannerError) -> str:
    """The failure response's message of a typed planner error."""
    return error_message(error_for_exception(exc), str(exc))


def success_message(plan_json: dict, plan_id: str) -> str:
    """The response message of a successful plan: its JSON plus ``plan_id``."""
    return compact_json(dict(plan_json, plan_id=plan_id))


def error_message(code: str, message: str) -> str:
    """The response message of a failure."""
    if code not in ERROR_CODES:
        raise ValueError(f"error code must be one of {', '.join(ERROR_CODES)}, got {code!r}")
    return compact_json({"error": code, "message": str(message)})


@dataclass(frozen=True)
class PlanResponse:
    """A decoded ``~/plan`` response.

    Attributes
    ----------
    success : bool
    plan : dict or None
        The plan JSON (with ``plan_id``) on success.
    error : str or None
        One of :data:`ERROR_CODES` on failure.
    message : str
        The plan's message on success, the failure's reason otherwise.
    """

    success: bool
    plan: dict = None
    error: str = None
    message: str = ""


def parse_response(success: bool, message: str) -> PlanResponse:
    """Decode a Trigger response's (success, message).

    Raises
    ------
    ValueError
        When the message is not the JSON object this service writes.
    """
    try:
        body = json.loads(message)
    except ValueError as exc:
        raise ValueError(f"plan response message is not JSON: {exc}") from None
    if not isinstance(body, dict):
        raise ValueError(f"plan response message must be a JSON object, got {type(body).__name__}")
    if success:
        return PlanResponse(success=True, plan=body, message=str(body.get("message", "")))
    if body.get("error") not in ERROR_CODES:
        raise ValueError(
            f"failed plan response must carry error in {ERROR_CODES}, got {body.get('error')!r}"
        )
    return PlanResponse(success=False, error=body["error"], message=str(body.get("message", "")))
