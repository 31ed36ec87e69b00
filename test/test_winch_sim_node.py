"""The ``winch_sim`` node in-process with rclpy.

Following, saturation, rejection, replacement, stop.
"""

import copy
import math
from dataclasses import replace

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus  # noqa: E402
from rcl_interfaces.msg import ParameterType  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from ros_helpers import LatchedCollector, RosSession  # noqa: I100 (test helper, sets the environment)
from sensor_msgs.msg import JointState  # noqa: E402
from trajectory_msgs.msg import JointTrajectory  # noqa: E402

from msg_adapters.plan_report import to_diagnostic_array as plan_report  # noqa: E402
from msg_adapters.time import duration_from_seconds  # noqa: E402
from msg_adapters.tracking import STATUS_NAME  # noqa: E402
from msg_adapters.tracking import from_diagnostic_array as tracking_values
from msg_adapters.winch_profile import to_joint_trajectory  # noqa: E402
from tether_planner.evaluation import evaluate  # noqa: E402
from tether_planner.nodes.parameters import latched_qos, stream_qos  # noqa: E402
from tether_planner.nodes.winch_sim_node import WinchSimNode  # noqa: E402
from tether_planner.optimizer import plan  # noqa: E402
from tether_planner.problem import LoftingProblem  # noqa: E402
from tether_planner.winch_profile import reduced_mass, sample_plan  # noqa: E402

pytestmark = pytest.mark.ros

JOINT = "tether_winch"
MASS = reduced_mass(100.0, 1.0e5)
DELTA_E_VS_HILL = 2e-4
"""|achieved - Hill evaluation| / |Delta E| with generous limits (as in test_winch_dynamics)."""
WAIT = 60.0
#: Several tracking reports can follow each other closely (a replaced flight, then the new one):
#: a deeper subscriber queue than the publisher's keeps all of them.
TRACKING_QOS = latched_qos(depth=20)
JOINT_STATE_QOS = stream_qos(depth=100)


@pytest.fixture(scope="module")
def flight():
    problem = LoftingProblem(v0=10.0, tau_max=2.0, t_final=900.0)
    solution = plan(problem)
    ev = solution.evaluation
    hill = evaluate(ev.plan, replace(problem, model="hill"))
    profile, _ = sample_plan(solution, 1.0, MASS)
    return solution, hill, to_joint_trajectory(profile, JOINT, "orbiter_lvlh")


def report_msg(solution, plan_id):
    values = dict(
        solution.to_json_dict(),
        plan_id=plan_id,
        reduced_mass_kg=MASS,
        payload_mass_kg=100.0,
        orbiter_mass_kg=1.0e5,
    )
    return plan_report(values, JOINT, 0.0)


class Harness:
    """The node under test, a 'planner' publishing the latched inputs, the output collectors."""

    def __init__(self, ros, **params):
        overrides = [Parameter(k, value=v) for k, v in params.items()]
        self.node = ros.add(WinchSimNode(context=ros.context, parameter_overrides=overrides))
        planner = ros.node("fake_planner")
        latched = latched_qos()
        self.profile_pub = planner.create_publisher(
            JointTrajectory, "/tether_planner/winch_profile", latched
        )
        self.report_pub = planner.create_publisher(
            DiagnosticArray, "/tether_planner/plan_report", latched
        )
        probe = ros.node("probe")
        self.tracking = LatchedCollector(
            probe, DiagnosticArray, "/winch_sim/tracking", TRACKING_QOS
        )
        self.joint_states = LatchedCollector(
            probe, JointState, "/winch_sim/joint_states", JOINT_STATE_QOS
        )
        # VOLATILE: the flight's first samples must not go unheard.
        self.joint_states.wait_for_publishers()

    def publish(self, solution, profile_msg, plan_id):
        self.report_pub.publish(report_msg(solution, plan_id))
        self.profile_pub.publish(profile_msg)

    def wait_tracking(self, predicate, timeout=WAIT):
        msg = self.tracking.wait(
            predicate=lambda m: predicate(tracking_values(m)), timeout=timeout
        )
        return tracking_values(msg), msg.status[0]


@pytest.mark.parametrize("limited", [False, True], ids=["generous", "speed_limited"])
def test_follows_the_profile_to_release(flight, limited):
    solution, hill, profile_msg = flight
    radius = 0.5
    params = dict(time_scale=600.0, drum_radius=radius)
    if limited:
        params["motor_speed_limit"] = 0.7 * solution.evaluation.max_reel_in_speed / radius
    else:  # the stiff tether of the Delta E comparison
        params.update(tether_stiffness=1000.0, tether_damping=200.0)
    with RosSession() as ros:
        h = Harness(ros, **params)
        h.publish(solution, profile_msg, "p1")
        values, status = h.wait_tracking(
            lambda v: v.get("plan_id") == "p1" and v.get("release_reason")
        )
        # After the cut the drum brakes to rest with the tether paid out, at zero tension
        # (published every update, so this does not depend on a burst being delivered whole).
        resting = h.joint_states.wait(
            timeout=WAIT,
            predicate=lambda m: (
                m.position[0] > 100.0 and abs(m.velocity[0]) < 0.5 and m.effort[0] == 0.0
            ),
        )
        states = list(h.joint_states.messages)
    assert values["release_reason"] == "end" and values["release_executed"] is True
    assert status.hardware_id == JOINT and status.name == STATUS_NAME
    assert values["planned_delta_e_j_kg"] == pytest.approx(solution.evaluation.delta_e, rel=1e-12)
    achieved = values["achieved_delta_e_j_kg"]
    if limited:
        assert values["time_at_speed_limit_s"] > 1.0
        assert status.level == DiagnosticStatus.WARN
        assert achieved < 0.9 * hill.delta_e
    else:
        assert values["time_at_motor_limit_s"] == 0.0
        assert status.level == DiagnosticStatus.OK
        assert abs(achieved - hill.delta_e) < DELTA_E_VS_HILL * abs(hill.delta_e)
        assert values["achieved_delta_e_exact_j_kg"] == pytest.approx(
            hill.delta_e_exact, rel=DELTA_E_VS_HILL
        )
        assert values["tension_error_rms_n"] < 0.02 * MASS * solution.evaluation.tau_max
    assert len(values["release_state"]) == 4
    assert states and all(list(m.name) == [JOINT] for m in states)
    stamps = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in states]
    assert stamps == sorted(stamps)
    assert list(resting.name) == [JOINT]


def _nan_position(msg):
    msg.points[3].positions = [math.nan]


def _swap_times(msg):
    msg.points[2].time_from_start, msg.points[3].time_from_start = (
        msg.points[3].time_from_start,
        msg.points[2].time_from_start,
    )


def _short_velocities(msg):
    msg.points[1].velocities = []


def _negative_tension(msg):
    msg.points[5].effort = [-1.0]


def _unknown_joint(msg):
    msg.joint_names = ["other_winch"]


def _late_start(msg):
    msg.points[0].time_from_start = duration_from_seconds(0.5)


BAD_PROFILES = [
    (_nan_position, "finite"),
    (_swap_times, "strictly increasing"),
    (_short_velocities, "must have positions, velocities"),
    (_negative_tension, r"effort (tension) must be >= 0 N"),
    (_unknown_joint, "unknown joint"),
    (_late_start, "must be 0 s (the ejection)"),
]


def test_bad_profiles_are_rejected_then_replacement_and_stop(flight):
    solution, _, profile_msg = flight
    with RosSession() as ros:
        # Slow enough that everything below happens early in the free arc.
        h = Harness(ros, time_scale=20.0)
        h.publish(solution, profile_msg, "first")
        h.wait_tracking(lambda v: v.get("plan_id") == "first" and v.get("status") == "flying")

        for spoil, reason in BAD_PROFILES:
            bad = copy.deepcopy(profile_msg)
            spoil(bad)
            h.profile_pub.publish(bad)
            values, _ = h.wait_tracking(lambda v, r=reason: r in v.get("last_rejection", ""))
            assert values["status"] == "flying" and values["plan_id"] == "first", reason

        h.publish(solution, profile_msg, "second")
        old, status = h.wait_tracking(
            lambda v: v.get("plan_id") == "first" and v.get("release_reason")
        )
        assert old["release_reason"] == "replaced" and old["release_executed"] is False
        assert status.level == DiagnosticStatus.WARN
        assert 0.0 < old["release_time_s"] < solution.evaluation.switch_times[0]
        h.wait_tracking(lambda v: v.get("plan_id") == "second" and v.get("status") == "flying")

        h.profile_pub.publish(JointTrajectory(joint_names=[JOINT]))  # empty: stop
        stopped, _ = h.wait_tracking(
            lambda v: v.get("plan_id") == "second" and v.get("status") == "stopped"
        )
        assert stopped["release_reason"] == "stopped"
        latest = h.joint_states.wait(count=len(h.joint_states.messages) + 2, timeout=WAIT)
        assert latest.effort[0] == 0.0  # no payload on the tether: zero tension, measured


def test_parameters_have_ranges_and_reject_bad_values():
    with RosSession() as ros:
        node = ros.add(WinchSimNode(context=ros.context))
        for name in (
            "tether_stiffness",
            "motor_speed_limit",
            "time_scale",
            "constraints.tether_winch.goal",
        ):
            descriptor = node.describe_parameter(name)
            assert descriptor.type == ParameterType.PARAMETER_DOUBLE
            assert descriptor.description and descriptor.floating_point_range
            rng = descriptor.floating_point_range[0]
            assert (
                math.isfinite(rng.from_value) and math.isfinite(rng.to_value) and rng.step == 0.0
            )
        for name in ("joint_name", "update_rate", "profile_topic", "plan_report_topic"):
            assert node.describe_parameter(name).read_only
        assert not node.set_parameters([Parameter("tether_stiffness", value=-5.0)])[0].successful
        assert not node.set_parameters([Parameter("joint_name", value="x")])[0].successful
        assert node.set_parameters([Parameter("time_scale", value=50.0)])[0].successful
        assert node.get_parameter("time_scale").value == 50.0
