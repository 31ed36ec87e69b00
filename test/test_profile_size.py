"""Message size: a 120-min plan at 100 Hz keeps its winch profile and path bounded.

The documented rule (tether_planner/winch_profile.py, "Decimation"; the
profile_rate parameter's description): a profile holds at most
:data:`DOCUMENTED_CAP` points (grid plus the exact event instants); beyond it
the grid rate is lowered to the largest rate that fits, the event instants are
kept, and the plan report says so (``profile_decimated``, ``profile_rate_hz``,
``profile_points``). The bound on bytes is an independent estimate of the CDR
encoding: per JointTrajectoryPoint 4 one-element float64 arrays (4-byte length,
alignment, 8-byte value: at most 16 bytes each) and a Duration (8 bytes); per
PoseStamped a Header (stamp 8 + frame_id string) and a Pose (7 float64).
"""

import itertools
import json

import pytest
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Path
from rclpy.parameter import Parameter
from rclpy.serialization import serialize_message
from ros_helpers import LatchedCollector, RosSession, call_service
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from msg_adapters.plan_report import from_diagnostic_array
from msg_adapters.time import duration_to_ns, ns_to_seconds
from tether_planner.nodes.planner_node import PlannerNode

pytestmark = pytest.mark.ros

T_FINAL = 7200.0  # s: a 120-min plan
HIGH_RATE = 100.0  # Hz: the largest profile_rate, 720 001 grid points asked for
DOCUMENTED_CAP = 20000  # points, the documented decimation cap
FRAME = "orbiter_lvlh"
POINT_BYTES = 4 * 16 + 8  # CDR upper estimate per JointTrajectoryPoint (see the module docstring)
POSE_BYTES = (
    8 + 4 + len(FRAME) + 1 + 7 + 7 * 8
)  # stamp, frame_id (length, text, NUL, padding), pose
OVERHEAD_BYTES = 1024  # headers, joint name, sequence lengths


def plan_and_collect(rate: float):
    with RosSession() as ros:
        ros.add(
            PlannerNode(
                context=ros.context,
                parameter_overrides=[
                    Parameter("t_final", value=T_FINAL),
                    Parameter("profile_rate", value=rate),
                ],
            )
        )
        client = ros.node("size_client")
        profile = LatchedCollector(client, JointTrajectory, "/tether_planner/winch_profile")
        path = LatchedCollector(client, Path, "/tether_planner/payload_path")
        report = LatchedCollector(client, DiagnosticArray, "/tether_planner/plan_report")
        response = call_service(client, Trigger, "/tether_planner/plan", timeout=120.0)
        assert response.success, response.message
        return (
            json.loads(response.message),
            profile.wait(timeout=60.0),
            path.wait(timeout=60.0),
            from_diagnostic_array(report.wait(timeout=60.0)),
        )


@pytest.fixture(scope="module")
def high_rate_plan():
    return plan_and_collect(HIGH_RATE)


def test_profile_at_100_hz_is_decimated_to_the_cap_and_stays_small(high_rate_plan):
    body, profile, path, report = high_rate_plan
    n = len(profile.points)
    assert n <= DOCUMENTED_CAP < T_FINAL * HIGH_RATE
    assert report["profile_decimated"] is True
    assert report["profile_points"] == n == len(path.poses)
    assert report["profile_rate_hz"] < HIGH_RATE
    # "the largest rate that fits": the grid alone at that rate fills
    # the cap up to the event instants.
    assert report["profile_rate_hz"] * T_FINAL + 1 <= DOCUMENTED_CAP
    assert n >= DOCUMENTED_CAP - 2 * len(body["switch_times_s"]) - 4
    profile_bytes = len(serialize_message(profile))
    path_bytes = len(serialize_message(path))
    print(
        f"120-min plan at {HIGH_RATE:g} Hz: {n} points at {report['profile_rate_hz']:.6g} Hz, "
        f"JointTrajectory {profile_bytes} B, Path {path_bytes} B"
    )
    assert profile_bytes <= DOCUMENTED_CAP * POINT_BYTES + OVERHEAD_BYTES
    assert path_bytes <= DOCUMENTED_CAP * POSE_BYTES + OVERHEAD_BYTES


def test_decimated_profile_keeps_every_event_instant(high_rate_plan):
    body, profile, _, _ = high_rate_plan
    ns = [duration_to_ns(p.time_from_start) for p in profile.points]
    assert ns[0] == 0 and all(b > a for a, b in itertools.pairwise(ns))
    assert ns_to_seconds(ns[-1]) == pytest.approx(T_FINAL, abs=1e-9)
    for t in body["switch_times_s"]:
        assert min(abs(ns_to_seconds(k) - t) for k in ns) < 1e-9, t


def test_low_rate_profile_is_not_decimated():
    body, profile, _, report = plan_and_collect(1.0)
    assert report["profile_decimated"] is False
    assert report["profile_rate_hz"] == 1.0
    # Grid 0, 1, ..., 7200 s plus the switches and the peak reel-in
    # instant not already on the grid.
    assert (
        int(T_FINAL) + 1
        <= len(profile.points)
        <= int(T_FINAL) + 1 + len(body["switch_times_s"]) + 1
    )
