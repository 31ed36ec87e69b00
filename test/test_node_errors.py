"""The planner node turns typed errors into error codes, and survives an unexpected one.

A typed planner error (tether_planner.errors) gets its code from msg_adapters'
ERROR_CODE_OF; any other exception is the node's outermost guard's: logged with its
traceback, answered NOT_CONVERGED, nothing published, and the node keeps serving.
"""

import json

import pytest
from ros_helpers import RosSession, call_service
from std_srvs.srv import Trigger

import tether_planner.nodes.planner_node as planner_node
from tether_planner.errors import InvalidProblem, NumericalFailure

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def session():
    with RosSession() as ros:
        ros.planner = ros.add(planner_node.PlannerNode(context=ros.context))
        ros.client = ros.node("errors_client")
        yield ros


def call_plan(ros):
    response = call_service(ros.client, Trigger, "/tether_planner/plan", timeout=60.0)
    return response.success, json.loads(response.message)


@pytest.mark.parametrize(
    "exc, code, text",
    [
        (NumericalFailure("adjoint integration failed"), "NOT_CONVERGED", "adjoint integration"),
        (
            InvalidProblem("v0 must be in [0.01, 1000], got 5000.0"),
            "INVALID_PARAMETERS",
            "v0 must",
        ),
        (RuntimeError("a bug"), "NOT_CONVERGED", "internal error: RuntimeError: a bug"),
        (KeyError("missing"), "NOT_CONVERGED", "internal error: KeyError"),
    ],
)
def test_errors_map_to_codes_and_the_node_survives(session, monkeypatch, exc, code, text):
    def failing_plan(problem, should_stop=None):
        raise exc

    monkeypatch.setattr(planner_node, "plan", failing_plan)
    ok, body = call_plan(session)
    assert not ok and body["error"] == code and text in body["message"]
    monkeypatch.undo()
    ok, body = call_plan(session)  # the same node plans again
    assert ok and body["status"] == "OK"
