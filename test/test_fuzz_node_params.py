"""Fuzzed parameters of the planner node (in-process), and malformed set_parameters requests.

Every parameter of docs/interfaces.md gets random values of every type (NaN,
+-inf, zero, negative, huge, strings, bools, arrays). The expected verdict comes
from the table of docs/interfaces.md, written out here: a rejected value leaves
the node's values unchanged and its reason names the parameter; an accepted one
is stored. Over the ROS services, malformed messages (unknown type codes,
undeclared names) are refused with a reason and the node keeps answering
``~/plan``; at documented extreme values the node plans and answers with either
a plan or an error JSON.
"""

import json
import math

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from rcl_interfaces.msg import Parameter as ParameterMsg
from rcl_interfaces.msg import ParameterValue
from rcl_interfaces.srv import SetParameters, SetParametersAtomically
from rclpy.exceptions import ParameterNotDeclaredException
from rclpy.parameter import Parameter
from ros_helpers import RosSession, call_service
from std_srvs.srv import Trigger

from tether_planner.nodes.parameters import PLANNER_PARAMETERS
from tether_planner.nodes.planner_node import PlannerNode

pytestmark = pytest.mark.ros

#: docs/interfaces.md: name -> (python type, range or choices, read-only).
TABLE = {
    "v0": (float, (0.01, 1000.0), False),
    "tau_max": (float, (1e-4, 1000.0), False),
    "t_final": (float, (1.0, 86400.0), False),
    "orbit_period": (float, (600.0, 1e6), False),
    "tension_arcs": (int, (0, 5), False),
    "objective": (str, ("loft", "deorbit"), False),
    "model": (str, ("paper", "hill"), False),
    "zero_release_cable_rate": (bool, None, False),
    "release_tangent": (bool, None, False),
    "min_release_separation": (float, (0.0, 1e8), False),
    "max_tether_length": (float, (0.0, 1e9), False),
    "max_reel_speed": (float, (0.0, 1e5), False),
    "reel_at_limit": (bool, None, False),
    "min_tension_separation": (float, (0.0, 1e8), False),
    "keep_out_radius": (float, (0.0, 1e6), False),
    "max_solve_time": (float, (0.01, 86400.0), False),
    "extra_starts": (int, (0, 64), False),
    "payload_mass": (float, (1e-3, 1e7), False),
    "orbiter_mass": (float, (1e-3, 1e9), False),
    "profile_rate": (float, (0.001, 100.0), False),
    "joint_name": (str, None, True),
    "frame_id": (str, None, True),
    "ejection_time": (float, (0.0, 1e10), False),
    "stream_rate": (float, (0.1, 100.0), True),
    "stream_time_scale": (float, (0.01, 1e4), False),
}
#: A quick baseline: short plan, few profile points.
BASE = [Parameter("t_final", value=600.0), Parameter("profile_rate", value=0.05)]
ERROR_CODES = {"INVALID_PARAMETERS", "INFEASIBLE", "NOT_CONVERGED"}

SCALARS = st.one_of(
    st.sampled_from(
        [
            math.nan,
            math.inf,
            -math.inf,
            0.0,
            -0.0,
            -1.0,
            1e308,
            5e-324,
            1e10,
            1e12,
            0,
            -1,
            50,
            2**62,
            "",
            "loft",
            "deorbit",
            "paper",
            "hill",
            "auto",
            "nan",
            True,
            False,
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(-(2**63), 2**63 - 1),
    st.text(max_size=6),
    st.booleans(),
)
VALUES = st.one_of(
    SCALARS,
    SCALARS,
    st.lists(st.floats(allow_nan=False), min_size=1, max_size=3),
    st.lists(st.integers(-5, 5), min_size=1, max_size=3),
    st.lists(st.text(max_size=3), min_size=1, max_size=3),
    st.lists(st.booleans(), min_size=1, max_size=3),
)


def documented_verdict(name, value, current: dict) -> bool:
    """True when docs/interfaces.md accepts ``name := value`` with the ``current`` values."""
    kind, allowed, read_only = TABLE[name]
    if read_only or type(value) is not kind:
        return False
    if kind in (float, int) and not (math.isfinite(value) and allowed[0] <= value <= allowed[1]):
        return False
    if kind is str and allowed is not None and value not in allowed:
        return False
    values = dict(current, **{name: value})
    limit = values[
        "max_tether_length"
    ]  # documented cross-field rule: separations within the tether limit
    if (
        limit > 0
        and max(values["min_release_separation"], values["min_tension_separation"]) > limit
    ):
        return False
    # The release stamp must fit builtin_interfaces/Time (int32 seconds).
    return values["ejection_time"] + values["t_final"] <= 2**31 - 1


@pytest.fixture(scope="module")
def planner():
    with RosSession() as ros:
        node = ros.add(PlannerNode(context=ros.context, parameter_overrides=BASE))
        yield ros, node


def values_of(node) -> dict:
    return {name: node.get_parameter(name).value for name in TABLE}


@settings(
    max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(name=st.sampled_from(sorted(TABLE)), value=VALUES, atomic=st.booleans())
def test_random_values_of_every_parameter(planner, name, value, atomic):
    _, node = planner
    before = values_of(node)
    expected = documented_verdict(name, value, before)
    parameter = Parameter(name, value=value)
    result = (
        node.set_parameters_atomically([parameter])
        if atomic
        else node.set_parameters([parameter])[0]
    )
    assert result.successful == expected, (name, value, result.reason)
    after = values_of(node)
    if expected:
        assert after == dict(before, **{name: value})
        assert node.parameter_snapshot()[name] == value
    else:
        assert name in result.reason, result.reason
        assert after == before
        assert node.parameter_snapshot() == after


def restore_defaults(node) -> None:
    """Every writable parameter back to its declared default, then BASE, in one atomic set.

    The fuzz leaves the node wherever its random walk ended (a valid ``keep_out_radius`` of 1e6 m
    makes every plan infeasible), so a later test starts from the defaults, not from that.
    """
    defaults = {spec.name: spec.default for spec in PLANNER_PARAMETERS if not spec.read_only}
    defaults.update({p.name: p.value for p in BASE})
    result = node.set_parameters_atomically([Parameter(n, value=v) for n, v in defaults.items()])
    assert result.successful, result.reason


def test_the_node_still_plans_after_the_fuzz(planner):
    ros, node = planner
    restore_defaults(node)
    node.set_parameters([Parameter("tension_arcs", value=1), Parameter("model", value="paper")])
    response = call_service(ros.node("after_fuzz"), Trigger, "/tether_planner/plan", timeout=60.0)
    assert response.success, response.message


def test_undeclared_parameter_names_itself(planner):
    _, node = planner
    with pytest.raises(ParameterNotDeclaredException, match="no_such_parameter"):
        node.set_parameters([Parameter("no_such_parameter", value=1.0)])


def raw(name, type_code, **fields):
    return ParameterMsg(name=name, value=ParameterValue(type=type_code, **fields))


MALFORMED = [
    raw("v0", 99),
    raw("v0", 255),
    raw("v0", 0),
    raw("v0", 4, string_value="ten"),
    raw("tension_arcs", 3, double_value=2.0),
    raw("no_such_parameter", 3, double_value=1.0),
    raw("joint_name", 4, string_value="other"),
]


def test_malformed_set_parameters_requests_are_refused_and_the_node_lives(planner):
    ros, node = planner
    restore_defaults(node)
    client = ros.node("malformed_client")
    before = values_of(node)
    response = call_service(
        client,
        SetParameters,
        "/tether_planner/set_parameters",
        SetParameters.Request(parameters=MALFORMED + [raw("v0", 3, double_value=12.5)]),
    )
    assert len(response.results) == len(MALFORMED) + 1
    for msg, result in zip(MALFORMED, response.results[:-1], strict=True):
        assert not result.successful
        assert msg.name in result.reason, result.reason
    assert response.results[-1].successful  # the one valid parameter of the request is applied
    assert node.get_parameter("v0").value == 12.5
    for msg in MALFORMED:
        atomic = call_service(
            client,
            SetParametersAtomically,
            "/tether_planner/set_parameters_atomically",
            SetParametersAtomically.Request(parameters=[raw("tau_max", 3, double_value=3.0), msg]),
        )
        assert not atomic.result.successful
        assert msg.name in atomic.result.reason, atomic.result.reason
    assert node.get_parameter("tau_max").value == before["tau_max"]  # atomic: nothing applied
    node.set_parameters([Parameter("v0", value=before["v0"])])
    assert call_service(client, Trigger, "/tether_planner/plan", timeout=60.0).success


#: Documented extremes that the node accepts: each must be planned and answered, never crash it.
EXTREMES = [
    ("v0", 1000.0),
    ("v0", 0.01),
    ("tau_max", 1e-4),
    ("tau_max", 1000.0),
    ("t_final", 1.0),
    ("t_final", 86400.0),
    ("orbit_period", 600.0),
    ("orbit_period", 1e6),
    ("objective", "deorbit"),
    ("min_release_separation", 1e8),
    ("max_tether_length", 1.0),
    ("max_reel_speed", 1e-3),
    ("zero_release_cable_rate", True),
    ("payload_mass", 1e7),
    ("orbiter_mass", 1e-3),
    ("ejection_time", 2.0e9),
    ("profile_rate", 100.0),
    ("tension_arcs", 0),
]


@pytest.mark.parametrize("name,value", EXTREMES)
def test_documented_extremes_are_planned_and_answered(planner, name, value):
    ros, node = planner
    default = node.get_parameter(name).value
    assert node.set_parameters([Parameter(name, value=value)])[0].successful
    try:
        response = call_service(
            ros.node(f"extreme_{name}"), Trigger, "/tether_planner/plan", timeout=60.0
        )
    finally:
        node.set_parameters([Parameter(name, value=default)])
    body = json.loads(response.message)
    if response.success:
        # A plan to fly: OK (converged) or FEASIBLE (not converged); status and 'converged' agree.
        assert body["status"] in ("OK", "FEASIBLE") and body["plan_id"]
        assert body["converged"] == (body["status"] == "OK")
    else:
        assert body["error"] in ERROR_CODES and body["message"].strip()
        assert "sampling the plan failed" not in body["message"], (
            "an accepted parameter set failed to publish"
        )


def test_ejection_time_beyond_the_stamp_range_is_rejected_when_set(planner):
    """builtin_interfaces/Time holds int32 seconds (until 2038-01-19).

    A later release stamp cannot be sent.
    """
    _, node = planner
    t_final = node.get_parameter("t_final").value
    result = node.set_parameters([Parameter("ejection_time", value=2.0**31 - t_final + 1.0)])[0]
    assert not result.successful and "ejection_time" in result.reason
    assert node.set_parameters([Parameter("ejection_time", value=2.0**31 - 1.0 - t_final)])[
        0
    ].successful
    node.set_parameters([Parameter("ejection_time", value=0.0)])
