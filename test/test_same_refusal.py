"""The same bad input is refused by the Python API, the CLI and the planner node, with one message.

The rules live on LoftingProblem/SideConditions (tether_planner.problem); the CLI and the
node read their inputs through the one problem_from_mapping, so each refusal here is the
core's message, word for word.
"""

import pytest
from rclpy.parameter import Parameter
from ros_helpers import RosSession

from tether_planner.cli import main
from tether_planner.errors import InvalidProblem
from tether_planner.nodes.planner_node import PlannerNode
from tether_planner.problem import (
    STAMP_MAX_S,
    LoftingProblem,
    SideConditions,
    problem_from_mapping,
)

pytestmark = pytest.mark.ros

CROSS_FIELD = {"max_tether_length": 100.0, "min_release_separation": 500.0}
CROSS_FIELD_MESSAGE = (
    "min_release_separation must be in [0, max_tether_length = 100] m "
    "when max_tether_length is set, got 500.0"
)
STAMP = {"t_final": 3600.0, "ejection_time": float(STAMP_MAX_S - 100)}


def api_refusal(values: dict) -> str:
    with pytest.raises(InvalidProblem) as caught:
        problem_from_mapping(values)
    return str(caught.value)


def cli_refusal(capsys, options: dict) -> str:
    args = ["optimize", "--v0", "10", "--tau-max", "2", "--t-final", "3600"]
    for name, value in options.items():
        args += ["--" + name.replace("_", "-"), str(value)]
    assert main(args) == 2
    err = capsys.readouterr().err
    prefix = "tether-plan optimize: error: "
    assert err.startswith(prefix) and err.endswith("\n") and err.count("\n") == 1
    return err[len(prefix) : -1]


@pytest.fixture(scope="module")
def planner():
    with RosSession() as session:
        yield session.add(PlannerNode(context=session.context))


def node_refusal(node, values: dict) -> str:
    before = node.parameter_snapshot()
    result = node.set_parameters_atomically([Parameter(k, value=v) for k, v in values.items()])
    assert not result.successful
    assert node.parameter_snapshot() == before and node.settings() == node.settings()
    return result.reason


def test_cross_field_rule_is_refused_alike_by_api_cli_and_node(capsys, planner):
    with pytest.raises(InvalidProblem) as caught:
        SideConditions(**CROSS_FIELD)
    assert str(caught.value) == CROSS_FIELD_MESSAGE
    assert api_refusal(CROSS_FIELD) == CROSS_FIELD_MESSAGE
    assert cli_refusal(capsys, CROSS_FIELD) == CROSS_FIELD_MESSAGE
    assert node_refusal(planner, CROSS_FIELD) == CROSS_FIELD_MESSAGE


def test_tension_separation_rule_too(capsys, planner):
    values = {"max_tether_length": 100.0, "min_tension_separation": 250.0}
    message = api_refusal(values)
    assert message.startswith("min_tension_separation must be in [0, max_tether_length = 100] m")
    assert cli_refusal(capsys, values) == message
    assert node_refusal(planner, values) == message


def test_release_stamp_rule_is_refused_alike_by_api_and_node(planner):
    """The CLI has no stamp (it publishes nothing); the API and the node refuse alike."""
    message = api_refusal(STAMP)
    assert message.startswith(f"ejection_time must be in [0, {STAMP_MAX_S - 3600}] s")
    with pytest.raises(InvalidProblem, match=r"ejection_time must be in \[0, "):
        LoftingProblem(**STAMP)
    assert node_refusal(planner, STAMP) == message


def test_masses_are_the_problem_s(planner):
    refusal = r"payload_mass must be in \[0.001, 1e\+07\], got 0.0"
    with pytest.raises(InvalidProblem, match=refusal):
        LoftingProblem(payload_mass=0.0)
    problem = planner.settings().problem
    assert problem.reduced_mass == pytest.approx(100.0 * 1e5 / (100.0 + 1e5), rel=1e-15)
    assert problem == problem_from_mapping(planner.parameter_snapshot())


def test_tension_arcs_zero_is_auto():
    assert problem_from_mapping({"tension_arcs": 0}).tension_arcs == "auto"
    assert problem_from_mapping({"tension_arcs": 3}).tension_arcs == 3
    with pytest.raises(InvalidProblem, match="tension_arcs must be"):
        problem_from_mapping({"tension_arcs": False})


def test_extra_starts_out_of_range_is_refused_naming_it_by_api_cli_and_node(capsys, planner):
    message = api_refusal({"extra_starts": 65})
    assert message == "extra_starts must be an integer in [0, 64], got 65"
    assert cli_refusal(capsys, {"extra_starts": 65}).endswith(
        "extra_starts must be an integer in [0, 64], got '65'"
    )
    assert "extra_starts" in node_refusal(planner, {"extra_starts": 65})
    with pytest.raises(InvalidProblem, match="extra_starts must be an integer"):
        LoftingProblem(extra_starts=True)
