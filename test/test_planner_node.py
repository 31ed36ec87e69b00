"""Launch-free integration tests of the planner node, in-process and as a separate process.

The reference for every plan is the core's ``plan()`` called here on a
LoftingProblem built directly from the test's inputs (not through the node's
parameter code). Topics are checked for content, latching (a late subscriber)
and consistency between profile, path, report and service response.
"""

import itertools
import json
import subprocess

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from nav_msgs.msg import Path
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from ros_helpers import (
    REPO_ROOT,
    LatchedCollector,
    RosSession,
    call_service,
    console_command,
    console_process,
)
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from msg_adapters.plan_report import from_diagnostic_array
from msg_adapters.time import duration_to_ns, ns_to_seconds, time_to_ns
from tether_planner.nodes.parameters import stream_qos
from tether_planner.nodes.planner_node import PlannerNode, serialized_messages_ok
from tether_planner.nodes.processes import PLANNER_PARAMS_FILES, params_file_args
from tether_planner.optimizer import plan
from tether_planner.problem import LoftingProblem, SideConditions

pytestmark = pytest.mark.ros

T_FINAL = 1800.0  # s: shorter than the paper's case, so plans are quick
TOPICS = {"winch_profile": JointTrajectory, "payload_path": Path, "plan_report": DiagnosticArray}
WALL_CLOCK_KEYS = ("solve_time_s", "plan_id")
REPORT_KEYS = {
    "reduced_mass_kg",
    "payload_mass_kg",
    "orbiter_mass_kg",
    "profile_rate_hz",
    "profile_decimated",
    "profile_points",
    "published_time_ns",
}


def core_json(**problem):
    """The core's plan JSON of a LoftingProblem (the independent reference), the node's model."""
    problem.setdefault("model", "hill")
    side = {k: problem.pop(k) for k in list(problem) if k in SideConditions.__dataclass_fields__}
    return plan(LoftingProblem(side=SideConditions(**side), **problem)).to_json_dict()


def without_wall_clock(value):
    """A JSON value without its wall-clock keys at any depth (structures_tried has solve times)."""
    if isinstance(value, dict):
        return {k: without_wall_clock(v) for k, v in value.items() if k not in WALL_CLOCK_KEYS}
    if isinstance(value, list):
        return [without_wall_clock(v) for v in value]
    return value


def assert_same_plan(got: dict, expected: dict):
    got, expected = without_wall_clock(got), without_wall_clock(expected)
    assert set(got) == set(expected)
    for key, value in expected.items():
        if key in WALL_CLOCK_KEYS:
            continue
        assert (
            got[key] == pytest.approx(value, rel=1e-9, abs=1e-9)
            if isinstance(value, float)
            else got[key] == value
        ), key


def plan_via_service(node, name="/tether_planner/plan"):
    response = call_service(node, Trigger, name, timeout=60.0)
    return response.success, json.loads(response.message)


def subscribe_all(node, prefix="/tether_planner"):
    return {k: LatchedCollector(node, t, f"{prefix}/{k}") for k, t in TOPICS.items()}


def report_of(collector_msg) -> dict:
    return from_diagnostic_array(collector_msg)


def with_plan_id(plan_id):
    """Predicate on any of the three topics: the message belongs to plan ``plan_id``."""

    def predicate(msg):
        if isinstance(msg, DiagnosticArray):
            return report_of(msg).get("plan_id") == plan_id
        return True

    return predicate


def check_topics(
    received: dict,
    body: dict,
    joint="tether_winch",
    frame="orbiter_lvlh",
    payload_mass=100.0,
    orbiter_mass=1.0e5,
):
    """The three latched messages of one plan agree with its service JSON."""
    profile, path, report_msg = (
        received["winch_profile"],
        received["payload_path"],
        received["plan_report"],
    )
    report = report_of(report_msg)
    assert report["plan_id"] == body["plan_id"]
    assert set(report) - set(body) == REPORT_KEYS
    assert_same_plan({k: v for k, v in report.items() if k not in REPORT_KEYS}, body)
    assert report["profile_points"] == len(profile.points) and report["profile_decimated"] is False
    assert report["reduced_mass_kg"] == pytest.approx(
        1.0 / (1.0 / payload_mass + 1.0 / orbiter_mass), rel=1e-14
    )
    assert (report["payload_mass_kg"], report["orbiter_mass_kg"]) == (payload_mass, orbiter_mass)
    status = report_msg.status[0]
    assert status.hardware_id == joint and status.message == body["message"]
    assert status.level == (
        DiagnosticStatus.OK if body["local_optimum"] else DiagnosticStatus.WARN
    )

    assert list(profile.joint_names) == [joint] and profile.header.frame_id == frame
    assert profile.header.stamp == report_msg.header.stamp
    ns = [duration_to_ns(p.time_from_start) for p in profile.points]
    assert ns[0] == 0 and all(b > a for a, b in itertools.pairwise(ns))
    assert ns_to_seconds(ns[-1]) == body["t_final_s"]
    for t in body["switch_times_s"]:
        assert min(abs(ns_to_seconds(n) - t) for n in ns) < 1e-9
    assert profile.points[0].positions[0] == 0.0
    assert profile.points[0].velocities[0] == pytest.approx(body["v0_m_s"])
    last = profile.points[-1]
    assert last.positions[0] == pytest.approx(body["release_separation_m"], rel=1e-9)
    assert last.velocities[0] == pytest.approx(body["release_cable_rate_m_s"], rel=1e-9, abs=1e-9)
    assert last.effort[0] == pytest.approx(
        report["reduced_mass_kg"] * body["tau_max_m_s2"], rel=1e-12
    )
    assert -min(p.velocities[0] for p in profile.points) == pytest.approx(
        body["max_reel_in_speed_m_s"], rel=1e-6
    )

    assert path.header.frame_id == frame and len(path.poses) == len(profile.points)
    start = time_to_ns(path.header.stamp)
    assert [time_to_ns(p.header.stamp) - start for p in path.poses] == ns
    rho, eta = body["release_state"][:2]
    end = path.poses[-1].pose.position
    assert (end.x, end.y, end.z) == (
        pytest.approx(rho, rel=1e-9),
        pytest.approx(eta, rel=1e-9),
        0.0,
    )


# ---- in-process ----------------------------------------------------------------------

OVERRIDES = {"t_final": T_FINAL, "stream_time_scale": 1.0e3, "stream_rate": 50.0}


@pytest.fixture(scope="class")
def ros():
    # Class scope: the in-process /tether_planner is gone before the separate
    # process starts one of the same name in the same domain.
    with RosSession() as session:
        node = session.add(
            PlannerNode(
                context=session.context,
                parameter_overrides=[Parameter(k, value=v) for k, v in OVERRIDES.items()],
            )
        )
        client = session.node("test_client")
        setpoints = LatchedCollector(
            client,
            JointState,
            "/tether_planner/setpoint",
            stream_qos(depth=100),
        )
        early = subscribe_all(client)
        # The stream of a 1800-s plan at time scale 1e3 lasts 1.8 s (at 1e4, 0.2 s: a CI
        # machine busy for that long streamed the last setpoint alone): it must not start
        # before the match.
        setpoints.wait_for_publishers()
        ok, body = plan_via_service(client)
        session.planner, session.client, session.early, session.first = (
            node,
            client,
            early,
            (ok, body),
        )
        session.setpoints = setpoints
        yield session


class TestInProcess:
    def test_service_matches_core_plan(self, ros):
        ok, body = ros.first
        assert ok, body
        assert_same_plan(body, core_json(t_final=T_FINAL))
        assert body["model"] == "hill"  # the node plans in the truth model by default, and says so
        assert isinstance(body["plan_id"], str) and body["plan_id"]

    def test_early_and_late_subscribers_get_the_plan(self, ros):
        _, body = ros.first
        early = {k: c.wait(predicate=with_plan_id(body["plan_id"])) for k, c in ros.early.items()}
        check_topics(early, body)
        late_node = ros.node("late_subscriber")
        late = {k: c.wait() for k, c in subscribe_all(late_node).items()}
        check_topics(late, body)  # no other plan was made since

    def test_setpoints_stream_until_release(self, ros):
        _, body = ros.first
        profile = ros.early["winch_profile"].wait()
        final = profile.points[-1]
        msg = ros.setpoints.wait(
            predicate=lambda m: m.position[0] == final.positions[0], timeout=20.0
        )
        assert list(msg.name) == ["tether_winch"]
        assert (msg.velocity[0], msg.effort[0]) == (final.velocities[0], final.effort[0])
        streamed = ros.setpoints.messages
        assert len(streamed) >= 2
        # Tension is that of the plan at each point: 0 before the first switch, M tau after.
        first_switch = body["switch_times_s"][0]
        assert all(m.effort[0] in (0.0, final.effort[0]) for m in streamed)
        assert body["t_final_s"] > first_switch

    def test_parameter_change_replans(self, ros):
        node = ros.planner
        assert node.set_parameters([Parameter("v0", value=5.0)])[0].successful
        assert node.get_parameter("v0").value == 5.0
        try:
            ok, body = plan_via_service(ros.client)
            assert ok, body
            assert_same_plan(body, core_json(t_final=T_FINAL, v0=5.0))
            got = {
                k: c.wait(predicate=with_plan_id(body["plan_id"])) for k, c in ros.early.items()
            }
            report = report_of(
                ros.early["plan_report"].wait(predicate=with_plan_id(body["plan_id"]))
            )
            assert report["v0_m_s"] == 5.0
            got["winch_profile"] = ros.early["winch_profile"].messages[-1]
            got["payload_path"] = ros.early["payload_path"].messages[-1]
            check_topics(got, body)
        finally:
            assert node.set_parameters([Parameter("v0", value=10.0)])[0].successful

    @pytest.mark.parametrize(
        "name, value, words",
        [
            ("v0", 5000.0, ["v0", "0.01", "1000", "5000"]),
            ("tau_max", 0.0, ["tau_max", "0.0001", "1000"]),
            ("tension_arcs", 9, ["tension_arcs", "0", "5", "9"]),
            ("objective", "sideways", ["objective", "loft", "deorbit", "sideways"]),
            ("model", "exact", ["model", "paper", "hill", "exact"]),
            ("payload_mass", -1.0, ["payload_mass", "0.001", "10000000.0", "-1.0"]),
        ],
    )
    def test_bad_parameter_rejected_with_reason(self, ros, name, value, words):
        node = ros.planner
        before = node.parameter_snapshot()
        result = node.set_parameters([Parameter(name, value=value)])[0]
        assert not result.successful
        for word in words:
            assert word in result.reason, (word, result.reason)
        assert node.parameter_snapshot() == before
        assert node.get_parameter(name).value == before[name]

    def test_cross_field_rejection_and_atomic_set(self, ros):
        node = ros.planner
        before = node.parameter_snapshot()
        result = node.set_parameters_atomically(
            [
                Parameter("max_tether_length", value=100.0),
                Parameter("min_release_separation", value=500.0),
            ]
        )
        assert not result.successful
        assert (
            "min_release_separation" in result.reason
            and "100" in result.reason
            and "500" in result.reason
        )
        assert node.parameter_snapshot() == before
        assert node.get_parameter("max_tether_length").value == before["max_tether_length"]
        assert not node.set_parameters([Parameter("joint_name", value="other")])[0].successful

    def test_failed_plan_keeps_last_good_plan(self, ros):
        node = ros.planner
        latest = report_of(ros.early["plan_report"].messages[-1])["plan_id"]
        infeasible = [Parameter("t_final", value=100.0), Parameter("max_tether_length", value=1.0)]
        assert node.set_parameters_atomically(infeasible).successful
        try:
            ok, body = plan_via_service(ros.client)
        finally:
            assert node.set_parameters_atomically(
                [Parameter("max_tether_length", value=0.0), Parameter("t_final", value=T_FINAL)]
            ).successful
        assert not ok
        expected = plan(
            LoftingProblem(t_final=100.0, model="hill", side=SideConditions(max_tether_length=1.0))
        )
        assert body == {"error": expected.status, "message": expected.message}
        assert body["error"] == "INFEASIBLE"
        late = subscribe_all(ros.node("late_after_failure"))
        assert report_of(late["plan_report"].wait())["plan_id"] == latest

    def test_ejection_time_stamps(self, ros):
        node = ros.planner
        stamp_ns = 1_700_000_000_500_000_000
        assert node.set_parameters([Parameter("ejection_time", value=ns_to_seconds(stamp_ns))])[
            0
        ].successful
        try:
            ok, body = plan_via_service(ros.client)
        finally:
            node.set_parameters([Parameter("ejection_time", value=0.0)])
        assert ok
        profile = ros.early["winch_profile"].wait(
            predicate=lambda m: time_to_ns(m.header.stamp) == stamp_ns
        )
        report = ros.early["plan_report"].wait(predicate=with_plan_id(body["plan_id"]))
        assert time_to_ns(report.header.stamp) == stamp_ns
        path = ros.early["payload_path"].wait(
            predicate=lambda m: time_to_ns(m.header.stamp) == stamp_ns
        )
        offsets = [duration_to_ns(p.time_from_start) for p in profile.points]
        assert [time_to_ns(p.header.stamp) for p in path.poses] == [stamp_ns + o for o in offsets]
        # Streamed stamps are ejection_time + plan time: within [ejection, release].
        ros.setpoints.wait(
            predicate=lambda m: stamp_ns <= time_to_ns(m.header.stamp) <= stamp_ns + offsets[-1]
        )

    def test_serialized_and_object_messages_publish_the_same_plan(self, ros):
        # The node publishes profile and path serialized when its startup check passes (it
        # does with this rmw); with the check failed it publishes message objects. A
        # subscriber gets equal messages.
        node = ros.planner
        assert serialized_messages_ok("tether_winch", "orbiter_lvlh")
        assert node._serialized
        received = {}
        try:
            for serialized in (True, False):
                node._serialized = serialized
                counts = {k: len(c.messages) for k, c in ros.early.items()}
                ok, body = plan_via_service(ros.client)
                assert ok, body
                got = {k: c.wait(count=counts[k] + 1) for k, c in ros.early.items()}
                assert report_of(got["plan_report"])["plan_id"] == body["plan_id"]
                check_topics(got, body)
                received[serialized] = got
        finally:
            node._serialized = True
        for name in ("winch_profile", "payload_path"):
            assert received[True][name] == received[False][name], name


# ---- separate process ------------------------------------------------------------------

PARAMS_FILE_ARGS = params_file_args(REPO_ROOT / "config" / name for name in PLANNER_PARAMS_FILES)


@pytest.fixture(scope="class")
def planner_process():
    args = ["--ros-args", *PARAMS_FILE_ARGS, "-p", f"t_final:={T_FINAL}"]
    with console_process(
        "planner_node",
        "tether_planner.nodes.planner_node",
        "/tether_planner/plan",
        Trigger,
        args=args,
    ) as proc:
        with RosSession() as session:
            session.proc = proc
            session.client = session.node("process_client")
            yield session


class TestSeparateProcess:
    def test_service_topics_and_parameters(self, planner_process):
        ros = planner_process
        ok, body = plan_via_service(ros.client)
        assert ok, body
        assert_same_plan(body, core_json(t_final=T_FINAL))
        late = {
            k: c.wait(predicate=with_plan_id(body["plan_id"]))
            for k, c in subscribe_all(ros.client).items()
        }
        check_topics(late, body)

        good = SetParameters.Request(
            parameters=[Parameter("tau_max", value=1.0).to_parameter_msg()]
        )
        assert (
            call_service(ros.client, SetParameters, "/tether_planner/set_parameters", good)
            .results[0]
            .successful
        )
        ok, body = plan_via_service(ros.client)
        assert ok, body
        assert_same_plan(body, core_json(t_final=T_FINAL, tau_max=1.0))
        other = ros.node("late_process_subscriber")
        again = {
            k: c.wait(predicate=with_plan_id(body["plan_id"]))
            for k, c in subscribe_all(other).items()
        }
        check_topics(again, body)

    def test_bad_parameter_rejected_over_the_service(self, planner_process):
        bad = SetParameters.Request(
            parameters=[
                Parameter("stream_time_scale", value=0.0).to_parameter_msg(),
                Parameter("objective", value="up").to_parameter_msg(),
            ]
        )
        results = call_service(
            planner_process.client, SetParameters, "/tether_planner/set_parameters", bad
        ).results
        assert [r.successful for r in results] == [False, False]
        assert "stream_time_scale" in results[0].reason and "0.01" in results[0].reason
        assert (
            "objective" in results[1].reason
            and "'up'" in results[1].reason
            and "deorbit" in results[1].reason
        )


def test_invalid_startup_parameters_exit_with_reason():
    cmd = [
        *console_command("planner_node", "tether_planner.nodes.planner_node"),
        "--ros-args",
        "-p",
        "objective:=sideways",
    ]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=30)
    assert proc.returncode == 1
    assert "objective must be one of loft, deorbit, got 'sideways'" in proc.stdout + proc.stderr
