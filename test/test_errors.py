"""The outcome vocabulary: PlanStatus, the typed errors, their service codes, and a failed plan.

tether_planner.errors holds the status and the error types; msg_adapters.plan_response's
ERROR_CODE_OF is the one table from them to the ``~/plan`` error codes; a plan the
optimizer could not produce carries no evaluation.
"""

import json

import pytest

import tether_planner.optimize.planning as planning
from msg_adapters.plan_response import (
    ERROR_CODE_OF,
    ERROR_CODES,
    error_for_exception,
    error_for_status,
    exception_message,
)
from tether_planner import errors
from tether_planner.cli import main
from tether_planner.errors import (
    InvalidProblem,
    NumericalFailure,
    PlanAbandoned,
    PlanStatus,
    ProfileRejected,
)
from tether_planner.optimizer import plan
from tether_planner.problem import LoftingProblem
from tether_planner.solution import PlanEvaluation


def test_plan_status_is_str_compatible():
    assert PlanStatus.OK == "OK" and "INFEASIBLE" == PlanStatus.INFEASIBLE
    assert PlanStatus("NOT_CONVERGED") is PlanStatus.NOT_CONVERGED
    formatted = (str(PlanStatus.OK), f"{PlanStatus.INFEASIBLE}", f"{PlanStatus.OK:>4}")
    assert formatted == ("OK", "INFEASIBLE", "  OK")
    assert json.dumps({"status": PlanStatus.OK}) == '{"status": "OK"}'
    assert {"OK": 1}[PlanStatus.OK] == 1


def test_errors_keep_their_builtin_bases():
    assert issubclass(InvalidProblem, ValueError) and issubclass(ProfileRejected, ValueError)
    assert issubclass(NumericalFailure, ArithmeticError)
    for cls in (InvalidProblem, NumericalFailure, ProfileRejected, PlanAbandoned):
        assert issubclass(cls, errors.PlannerError)


def test_every_status_and_error_type_has_a_service_code():
    assert {error_for_status(s) for s in PlanStatus} == {None, "INFEASIBLE", "NOT_CONVERGED"}
    assert error_for_status("OK") is None and error_for_status("??") == "NOT_CONVERGED"
    # The flyable statuses are the successes: a FEASIBLE plan (not converged) is published too.
    successes = {s for s in PlanStatus if error_for_status(s) is None}
    assert successes == errors.FLYABLE == {"OK", "FEASIBLE"}
    assert set(ERROR_CODE_OF.values()) - {None} == set(ERROR_CODES)
    refused = InvalidProblem("v0 must be in [0.01, 1000], got 5000.0")
    assert error_for_exception(refused) == "INVALID_PARAMETERS"
    assert error_for_exception(NumericalFailure("no convergence")) == "NOT_CONVERGED"
    assert error_for_exception(PlanAbandoned("stopping")) == "NOT_CONVERGED"

    class NewKind(errors.PlannerError):
        pass

    assert error_for_exception(NewKind("x")) == "NOT_CONVERGED"  # the base row covers it
    body = json.loads(exception_message(InvalidProblem("v0 bad")))
    assert body == {"error": "INVALID_PARAMETERS", "message": "v0 bad"}


def test_core_refusals_are_invalid_problem():
    with pytest.raises(InvalidProblem, match=r"v0 must be in \[0.01, 1000\], got 5000.0"):
        LoftingProblem(v0=5000.0)
    with pytest.raises(InvalidProblem, match="objective must be one of loft, deorbit"):
        LoftingProblem(objective="up")


@pytest.fixture
def failing_search(monkeypatch):
    """plan() whose search fails numerically (as a diverging integration would)."""

    def fail(*args, **kwargs):
        raise NumericalFailure("integration diverged")

    monkeypatch.setattr(planning, "_plan", fail)


def test_a_failed_plan_carries_no_evaluation(failing_search):
    solution = plan(LoftingProblem(t_final=900.0))
    assert solution.status is PlanStatus.NOT_CONVERGED and not solution.success
    assert solution.evaluation is None
    assert "integration diverged" in solution.message
    out = solution.to_json_dict()
    keys = set(PlanEvaluation._JSON_KEYS.values()) | set(PlanEvaluation._EXTRA_KEYS.values())
    assert keys <= set(out) and all(out[k] is None for k in keys)
    assert out["status"] == "NOT_CONVERGED"
    json.dumps(out, allow_nan=False)


def test_only_a_not_converged_plan_may_lack_its_evaluation():
    with pytest.raises(ValueError, match="OK plan must carry its evaluation"):
        planning.PlanSolution(
            evaluation=None, objective="loft", success=True, feasible=True, status="OK", message=""
        )


def test_cli_prints_a_failed_plan_without_numbers(failing_search, capsys):
    mission = ["--v0", "10", "--tau-max", "2"]
    assert main(["optimize", *mission, "--t-final", "900"]) == 1
    out = capsys.readouterr().out
    assert out.startswith("no plan\n") and "NOT_CONVERGED" in out and "integration diverged" in out
    assert main(["family", *mission, "--t-final-min", "15", "20", "--no-progress"]) == 1
    rows = capsys.readouterr().out.splitlines()
    assert rows[1].split()[:3] == ["15", "NOT_CONVERGED", "-"] and rows[2].split()[0] == "20"


def test_a_failed_plan_has_no_profile_to_sample(failing_search):
    from tether_planner.winch_profile import sample_plan

    with pytest.raises(InvalidProblem, match="the plan failed and has nothing to sample"):
        sample_plan(plan(LoftingProblem(t_final=900.0)), 1.0, 100.0)
