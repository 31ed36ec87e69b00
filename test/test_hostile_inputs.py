"""Hostile and expensive inputs (issue 17).

The winch never dies or flies garbage, the planner stops on signals.

Reliability tier: loopback only (conftest), every wait bounded by a timeout, every
process stopped in a ``finally`` (``console_process``). The winch tests run the node
in-process against a fake planner publishing the latched topics; the crash-loop and
signal tests run the console scripts.
"""

import dataclasses
import json
import math
import signal
import subprocess
import threading

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from ros_helpers import LatchedCollector, RosSession, console_process, ros_environment  # noqa: I100
from std_srvs.srv import Trigger
from test_winch_sim_node import JOINT, MASS, Harness, report_msg
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from msg_adapters.tracking import from_diagnostic_array as tracking_values
from msg_adapters.winch_profile import (
    from_joint_trajectory,
    profile_from_serialized,
    read_joint_trajectory_head,
    serialize_joint_trajectory,
)
from tether_planner.nodes.parameters import latched_qos
from tether_planner.nodes.planner_node import PlannerNode
from tether_planner.nodes.processes import console_command
from tether_planner.nodes.winch_sim_node import WinchSimNode
from tether_planner.optimizer import plan
from tether_planner.problem import LoftingProblem
from tether_planner.trajectory_follower import MAX_FOLLOWED_POINTS
from tether_planner.winch_profile import WinchProfile, plan_kinematics, sample_plan

pytestmark = pytest.mark.ros

WAIT = 30.0
QUIET_S = 2.0  # s without a further tracking message: a rejection is not repeated
STOP_WITHIN_S = 2.0  # issue 17: SIGTERM/SIGINT end the planner within 2 s, even mid-plan
TRACKING_QOS = latched_qos(depth=100)


@pytest.fixture(scope="module")
def flight():
    solution = plan(LoftingProblem(v0=10.0, tau_max=2.0, t_final=900.0))
    profile, _ = sample_plan(solution, 1.0, MASS)
    return solution, profile


def report_values(solution, plan_id="p"):
    return dict(
        solution.to_json_dict(),
        plan_id=plan_id,
        reduced_mass_kg=MASS,
        payload_mass_kg=100.0,
        orbiter_mass_kg=1.0e5,
    )


def raw_report(values: dict, hardware_id=JOINT, name="tether_planner: plan") -> DiagnosticArray:
    """A report whose values are written as given (NaN too), bypassing the planner's encoder."""

    def text(v):
        return v if isinstance(v, str) else json.dumps(v)

    status = DiagnosticStatus(
        name=name,
        hardware_id=hardware_id,
        values=[KeyValue(key=k, value=text(v)) for k, v in values.items()],
    )
    return DiagnosticArray(status=[status])


def joint_trajectory(profile: WinchProfile) -> bytes:
    return serialize_joint_trajectory(profile, JOINT, "orbiter_lvlh")


def spoiled(profile: WinchProfile, **columns) -> WinchProfile:
    """``profile`` with some columns changed: {name: (index, value)}."""
    arrays = {}
    for name, (i, value) in columns.items():
        arrays[name] = getattr(profile, name).copy()
        arrays[name][i] = value
    return dataclasses.replace(profile, **arrays)


class Winch(Harness):
    """Harness plus helpers for raw publishing and waiting for a new rejection."""

    def rejection(self, needle: str, timeout=WAIT):
        values, status = self.wait_tracking(
            lambda v: needle in v.get("last_rejection", ""), timeout
        )
        assert status.level == DiagnosticStatus.WARN and needle in status.message, status.message
        return values

    def fly(self, solution, profile, plan_id):
        self.report_pub.publish(report_msg(solution, plan_id))
        self.profile_pub.publish(joint_trajectory(profile))
        return self.wait_tracking(
            lambda v: v.get("plan_id") == plan_id and v.get("status") == "flying"
        )[0]


# ---- deliverable 1: the plan report is validated; no message ends the node ----------------------

BAD_REPORTS = [  # (change to a valid report, the key the reason must name)
    ({"theta0_rad": 1e15}, "theta0_rad"),
    ({"theta0_rad": math.nan}, "theta0_rad"),
    ({"reduced_mass_kg": 0.0}, "reduced_mass_kg"),
    ({"reduced_mass_kg": 1e300}, "reduced_mass_kg"),
    ({"orbit_period_s": -5400.0}, "orbit_period_s"),
    ({"v0_m_s": 1e6}, "v0_m_s"),
    ({"v0_m_s": None}, "v0_m_s"),
    ({"t_final_s": "nine hundred"}, "t_final_s"),
    ({"tau_max_m_s2": True}, "tau_max_m_s2"),
    ({"delta_e_j_kg": 1.87e24}, "delta_e_j_kg"),
    ({"release_separation_m": 1e300}, "release_separation_m"),
    ({"published_time_ns": -1}, "published_time_ns"),
    ({"published_time_ns": 1.5}, "published_time_ns"),
    ({"plan_id": 5}, "plan_id"),
]


@pytest.mark.parametrize(
    "change, key", BAD_REPORTS, ids=[f"{k}={next(iter(c.values()))!r}" for c, k in BAD_REPORTS]
)
def test_a_bad_plan_report_field_is_rejected_naming_it_and_the_flight_goes_on(flight, change, key):
    solution, profile = flight
    with RosSession() as ros:
        h = Winch(ros, time_scale=1.0)
        h.fly(solution, profile, "good")
        values = dict(report_values(solution, "bad"), **change)
        if change.get(key, 0) is None:
            del values[key]
        h.report_pub.publish(raw_report(values))
        rejected = h.rejection(key)
        assert rejected["input_status"] == "rejected"
        assert (
            rejected["status"] == "flying" and rejected["plan_id"] == "good"
        )  # the node and its flight live


@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda v: raw_report(v, hardware_id="other_winch"), "hardware_id 'other_winch'"),
        (lambda v: raw_report(v, name="something else"), "no DiagnosticStatus named"),
        (lambda v: raw_report(dict(v, t_final_s=600.0)), "t_final_s 600.0 does not match"),
    ],
    ids=["wrong_hardware_id", "no_plan_status", "wrong_t_final"],
)
def test_a_report_for_another_joint_or_plan_is_visible_and_cleared_by_the_next_flight(
    flight, make, needle
):
    solution, profile = flight
    with RosSession() as ros:
        h = Winch(ros, time_scale=1.0)
        h.profile_pub.publish(joint_trajectory(profile))
        h.report_pub.publish(make(report_values(solution, "odd")))
        rejected = h.rejection(needle)
        assert rejected["status"] == "idle"  # nothing flew
        flying = h.fly(solution, profile, "next")
        assert flying["last_rejection"] == "" and flying["input_status"] == "ok"


def test_a_latched_bad_report_is_rejected_once_and_the_winch_survives_restarts(flight):
    """The crash loop of issue 17.

    The bad latched report killed every restarted winch within 2 s.
    """
    solution, profile = flight
    with RosSession() as ros:
        fake = ros.node("latched_planner")
        latched = latched_qos()
        fake.create_publisher(JointTrajectory, "/tether_planner/winch_profile", latched).publish(
            joint_trajectory(profile)
        )
        fake.create_publisher(DiagnosticArray, "/tether_planner/plan_report", latched).publish(
            raw_report(dict(report_values(solution), theta0_rad=1e15))
        )
        probe = ros.node("probe")
        for attempt in range(3):
            tracking = LatchedCollector(
                probe, DiagnosticArray, "/winch_sim/tracking", TRACKING_QOS
            )
            args = ["--ros-args", "-p", "tracking_rate:=0.1"]  # periodic reports every 10 s only
            with console_process(
                "winch_sim_node",
                "tether_planner.nodes.winch_sim_node",
                "/winch_sim/get_parameters",
                _get_parameters(),
                args=args,
            ) as winch:
                tracking.wait(
                    predicate=lambda m: "theta0_rad" in tracking_values(m)["last_rejection"],
                    timeout=WAIT,
                )
                seen = len(tracking.messages)
                with pytest.raises(TimeoutError):  # no further rejection: not in a loop
                    tracking.wait(count=seen + 1, timeout=QUIET_S)
                assert winch.poll() is None, (
                    f"attempt {attempt}: the winch exited with {winch.returncode}"
                )
            probe.destroy_subscription(tracking.subscription)


def _get_parameters():
    from rcl_interfaces.srv import GetParameters

    return GetParameters


# ---- deliverable 2: plausibility of the profile -------------------------------------------------

BAD_PROFILES = [  # (columns to spoil, words the reason must contain)
    ({"tension": (100, 1e12)}, "points[100].effort (tension) must be in [0, 2000] N"),
    ({"tether_length": (300, 1e300)}, "points[300].positions (tether length) must be in"),
    (
        {"tether_length": (300, 2e8)},
        "points[300].positions (tether length) must be in [-0.001, 1e+08] m",
    ),
    ({"cable_rate": (200, 1e6)}, "points[199] and points[200]: velocities"),
    ({"cable_accel": (400, 1e9)}, "points[400].accelerations must be in"),
    ({"tension": (50, 150.0)}, "points[50].effort 150.0 N is neither 0 nor"),
]


@pytest.mark.parametrize(
    "columns, needle",
    BAD_PROFILES,
    ids=[next(iter(c)) + str(c[next(iter(c))]) for c, _ in BAD_PROFILES],
)
def test_an_implausible_profile_is_rejected_naming_the_point(flight, columns, needle):
    solution, profile = flight
    with RosSession() as ros:
        h = Winch(ros, time_scale=1.0)
        h.report_pub.publish(report_msg(solution, "garbage"))
        h.profile_pub.publish(joint_trajectory(spoiled(profile, **columns)))
        rejected = h.rejection(needle)
        assert rejected["status"] == "idle" and rejected["release_executed"] is False


# ---- deliverable 3: plan_time_s stops at release ------------------------------------------------


def test_plan_time_stops_at_release(flight):
    solution, profile = flight
    with RosSession() as ros:
        h = Winch(ros, time_scale=600.0, tracking_rate=20.0)
        h.fly(solution, profile, "p")
        released, _ = h.wait_tracking(lambda v: v.get("status") == "released")
        count = len(h.tracking.messages)
        later = tracking_values(
            h.tracking.wait(count=count + 10, timeout=WAIT)
        )  # 0.5 s = 300 s of holding
    assert released["plan_time_s"] == released["release_time_s"] == pytest.approx(900.0)
    assert later["plan_time_s"] == released["plan_time_s"]


# ---- deliverable 4: bounded intake; the control loop keeps running; stops are served ------------


def test_oversized_and_maximal_profiles_do_not_stall_the_loop_and_a_stop_is_served(flight):
    solution, profile = flight
    with RosSession() as ros:
        h = Winch(ros, time_scale=1.0, update_rate=20.0)
        h.fly(solution, profile, "p")
        too_big = MAX_FOLLOWED_POINTS + 1
        t = np.linspace(0.0, 900.0, too_big)
        _, r, r_dot, r_ddot, tau = plan_kinematics(solution, t)
        big = WinchProfile(
            times=t,
            tether_length=r,
            cable_rate=r_dot,
            cable_accel=r_ddot,
            tension=MASS * tau,
            reduced_mass=MASS,
        )
        h.profile_pub.publish(joint_trajectory(big))
        h.rejection(f"the profile has {too_big} points, more than the {MAX_FOLLOWED_POINTS}")
        maximal = WinchProfile(
            times=t[:-1] * (900.0 / t[-2]),
            tether_length=r[:-1],
            cable_rate=r_dot[:-1],
            cable_accel=r_ddot[:-1],
            tension=MASS * tau[:-1],
            reduced_mass=MASS,
        )
        seen = len(h.joint_states.messages)
        h.profile_pub.publish(
            joint_trajectory(maximal)
        )  # taken (or refused) while joint states keep coming
        h.profile_pub.publish(JointTrajectory(joint_names=[JOINT]))  # stop
        h.joint_states.wait(count=seen + 10, timeout=WAIT)
        stopped, _ = h.wait_tracking(lambda v: v.get("status") == "stopped")
    assert stopped["release_reason"] == "stopped" and stopped["plan_id"] == "p"


def test_serialized_intake_equals_the_message_objects_for_any_layout():
    """The numpy/point-by-point CDR reader against rclpy's own deserialization.

    Random one- and multi-joint messages (some with wrong array lengths), and truncated data never
    raising anything but ValueError.
    """
    rng = np.random.default_rng(17)
    for _ in range(150):
        joints = int(rng.integers(1, 4))
        names = [f"j{k}" * int(rng.integers(1, 4)) for k in range(joints)]
        msg = JointTrajectory(joint_names=names)
        msg.header.frame_id = "f" * int(rng.integers(0, 9))
        msg.header.stamp.sec, msg.header.stamp.nanosec = (
            int(rng.integers(0, 100)),
            int(rng.integers(0, 10**9)),
        )
        for i in range(int(rng.integers(1, 6))):
            point = JointTrajectoryPoint()
            for field in ("positions", "velocities", "accelerations", "effort"):
                setattr(
                    point,
                    field,
                    list(rng.random(joints if rng.random() < 0.85 else int(rng.integers(0, 4)))),
                )
            point.time_from_start.sec, point.time_from_start.nanosec = (
                i,
                int(rng.integers(0, 10**9)),
            )
            msg.points.append(point)
        data = serialize_message(msg)
        joint = names[int(rng.integers(0, joints))]
        outcomes = []
        for read, source in (
            (lambda m, j: from_joint_trajectory(m, 1.0, j), msg),
            (lambda d, j: profile_from_serialized(read_joint_trajectory_head(d), 1.0, j), data),
        ):
            try:
                outcomes.append(read(source, joint))
            except ValueError as exc:
                outcomes.append(str(exc))
        want, got = outcomes
        if isinstance(want, str) or isinstance(got, str):
            assert want == got
        else:
            for name in ("times", "tether_length", "cable_rate", "cable_accel", "tension"):
                np.testing.assert_array_equal(getattr(got, name), getattr(want, name))
            assert got.ejection_time == want.ejection_time
        for cut in sorted(set(rng.integers(0, len(data), 5).tolist())):
            try:
                profile_from_serialized(read_joint_trajectory_head(data[:cut]), 1.0, joint)
            except ValueError:
                pass


# ---- deliverable 5 (planner side) ---------------------------------------------------------------


@pytest.mark.parametrize("name", ["joint_name", "frame_id"])
@pytest.mark.parametrize("value", ["", "  "], ids=["empty", "blank"])
def test_planner_refuses_empty_name_parameters(name, value):
    with (
        RosSession() as ros,
        pytest.raises(ValueError, match=f"{name} must be a non-empty string"),
    ):
        PlannerNode(context=ros.context, parameter_overrides=[Parameter(name, value=value)])


@pytest.mark.parametrize("name", ["joint_name", "profile_topic", "plan_report_topic"])
def test_winch_refuses_empty_name_parameters(name):
    with (
        RosSession() as ros,
        pytest.raises(ValueError, match=f"{name} must be a non-empty string"),
    ):
        WinchSimNode(context=ros.context, parameter_overrides=[Parameter(name, value="")])


def test_planner_exits_on_empty_joint_name_from_the_command_line():
    env = ros_environment()
    proc = subprocess.run(
        [
            *console_command("planner_node", "tether_planner.nodes.planner_node"),
            "--ros-args",
            "-p",
            "joint_name:=''",
        ],
        env=env,
        capture_output=True,
        text=True,
        timeout=WAIT,
        check=False,
    )
    assert (
        proc.returncode == 1
        and "joint_name must be a non-empty string" in proc.stdout + proc.stderr
    )


#: The unbounded plan of issue 17 (30+ minutes on main); the node must stop on a signal during it.
SLOW_PLAN_ARGS = [
    "--ros-args",
    "-p",
    "tension_arcs:=0",
    "-p",
    "max_tether_length:=20000.0",
    "-p",
    "model:=hill",
    "-p",
    "t_final:=86400.0",
    "-p",
    "profile_rate:=100.0",
]


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT], ids=["SIGTERM", "SIGINT"])
def test_planner_stops_on_a_signal_mid_plan(signum):
    with RosSession() as ros:
        probe = ros.node("signal_probe")
        with console_process(
            "planner_node",
            "tether_planner.nodes.planner_node",
            "/tether_planner/plan",
            Trigger,
            args=SLOW_PLAN_ARGS,
        ) as planner:
            client = probe.create_client(Trigger, "/tether_planner/plan")
            answered = threading.Event()
            client.call_async(Trigger.Request()).add_done_callback(lambda _: answered.set())
            assert not answered.wait(1.0), "the slow plan finished before the signal"
            planner.send_signal(signum)
            try:
                code = planner.wait(STOP_WITHIN_S)
            except subprocess.TimeoutExpired:
                pytest.fail(
                    f"the planner was still running {STOP_WITHIN_S} s after {signum.name} mid-plan"
                )
        assert code in (0, -signum), code


# ---- JSON ---------------------------------------------------------------------------------------


def test_json_booleans_and_integers_keep_their_kind():
    solution = plan(LoftingProblem(v0=10.0, tau_max=2.0, t_final=900.0))
    tried = (
        {
            "tension_arcs": np.int64(2),
            "converged": np.bool_(False),
            "feasible": np.bool_(True),
            "delta_e_j_kg": np.float64(1.5),
            "nested": {"ok": np.bool_(True)},
        },
    )
    text = json.dumps(dataclasses.replace(solution, structures_tried=tried).to_json_dict())
    entry = json.loads(text)["structures_tried"][0]
    assert entry == {
        "tension_arcs": 2,
        "converged": False,
        "feasible": True,
        "delta_e_j_kg": 1.5,
        "nested": {"ok": True},
    }
    assert '"converged": false' in text
