"""The nodes' parameter layer: declared from specs, validated on set, applied after set, typed.

Checked on a small node of its own (a cross-field rule low <= high), so the layer's
semantics are tested apart from either node's rules.
"""

import dataclasses
import threading

import pytest
import rclpy
from rclpy.parameter import Parameter
from ros_helpers import RosSession

from tether_planner.nodes.parameters import (
    LATCHED_QOS,
    STREAM_QOS,
    ParameterLayer,
    ParameterSpec,
    planner_settings,
)
from tether_planner.nodes.planner_node import PARAMETERS
from tether_planner.problem import LoftingProblem

pytestmark = pytest.mark.ros


@dataclasses.dataclass(frozen=True)
class Bounds:
    low: float
    high: float


def bounds(values) -> Bounds:
    if values["low"] > values["high"]:
        raise ValueError(f"low must be <= high = {values['high']:g}, got {values['low']!r}")
    return Bounds(values["low"], values["high"])


SPECS = (
    ParameterSpec("low", 0.0, "lower bound [m]", (0.0, 100.0)),
    ParameterSpec("high", 10.0, "upper bound [m]", (0.0, 100.0)),
)


@pytest.fixture
def layered():
    with RosSession() as ros:
        node = ros.add(rclpy.create_node("layer_test", context=ros.context))
        applied = []
        layer = ParameterLayer(
            node, SPECS, bounds, lambda prev, snap, changed: applied.append((prev, snap, changed))
        )
        yield node, layer, applied


def test_declares_with_descriptors_and_builds_the_snapshot(layered):
    node, layer, _ = layered
    assert layer.snapshot == Bounds(0.0, 10.0)
    assert node.describe_parameter("low").floating_point_range[0].to_value == 100.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        layer.snapshot.low = 1.0


def test_valid_change_is_applied_after_set(layered):
    node, layer, applied = layered
    assert node.set_parameters([Parameter("low", value=4.0)])[0].successful
    assert layer.snapshot == Bounds(4.0, 10.0) and layer.values() == {"low": 4.0, "high": 10.0}
    assert applied == [(Bounds(0.0, 10.0), Bounds(4.0, 10.0), {"low": 4.0})]


def test_invalid_change_is_refused_with_the_rule_and_nothing_changes(layered):
    node, layer, applied = layered
    assert node.set_parameters([Parameter("low", value=5.0)])[0].successful
    result = node.set_parameters([Parameter("high", value=3.0)])[0]
    assert not result.successful and result.reason == "low must be <= high = 3, got 5.0"
    assert layer.snapshot == Bounds(5.0, 10.0) and node.get_parameter("high").value == 10.0
    assert len(applied) == 1


def test_concurrent_changes_never_combine_into_an_invalid_set(layered):
    """Each change is validated against the last accepted set, not a stale copy."""
    node, layer, _ = layered
    start = threading.Barrier(2)

    def change(name, values):
        start.wait()
        for value in values:
            node.set_parameters([Parameter(name, value=value)])

    threads = [
        threading.Thread(target=change, args=("low", [1.0, 9.0] * 50)),
        threading.Thread(target=change, args=("high", [9.5, 2.0] * 50)),
    ]
    for t in threads:
        t.start()
    for t in threads:
        t.join(30.0)
    final = layer.snapshot
    assert final.low <= final.high
    assert final == Bounds(node.get_parameter("low").value, node.get_parameter("high").value)


def test_planner_settings_are_the_core_problem():
    values = {spec.name: spec.default for spec in PARAMETERS}
    settings = planner_settings(values)
    assert settings.problem == LoftingProblem(model="hill")  # the node plans in Eq. 3 by default
    assert (settings.joint_name, settings.frame_id) == ("tether_winch", "orbiter_lvlh")
    with pytest.raises(ValueError, match="frame_id must be a non-empty string"):
        planner_settings(dict(values, frame_id=" "))


def test_shared_qos():
    assert (LATCHED_QOS.depth, STREAM_QOS.depth) == (1, 10)
    assert LATCHED_QOS.durability != STREAM_QOS.durability


def test_winch_sim_settings_are_the_core_winch_and_tolerances():
    from tether_planner.nodes.parameters import winch_sim_parameters, winch_sim_settings
    from tether_planner.trajectory_follower import Tolerances
    from tether_planner.winch_dynamics import WinchParameters

    values = {spec.name: spec.default for spec in winch_sim_parameters("tether_winch")}
    settings = winch_sim_settings(values)
    assert settings.winch == WinchParameters() and settings.tolerances == Tolerances()
    assert settings.chunk == values["time_scale"] / values["update_rate"]
    with pytest.raises(ValueError, match="tolerance goal must be in"):
        winch_sim_settings(dict(values, **{"constraints.tether_winch.goal": -1.0}))
