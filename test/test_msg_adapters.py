"""msg_adapters round trips, without a ROS graph (message classes only)."""

import itertools
import json
import math
from decimal import ROUND_HALF_EVEN, Decimal

import numpy as np
import pytest
from builtin_interfaces.msg import Duration, Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point, Pose, PoseStamped, Quaternion
from nav_msgs.msg import Path
from rclpy.serialization import deserialize_message, serialize_message
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from msg_adapters import time as mt
from msg_adapters.cdr import same_message
from msg_adapters.payload_path import from_path, serialize_path, to_path
from msg_adapters.plan_report import STATUS_NAME, from_diagnostic_array, to_diagnostic_array
from msg_adapters.plan_response import (
    compact_json,
    error_for_status,
    error_message,
    parse_response,
    success_message,
)
from msg_adapters.winch_profile import (
    from_joint_trajectory,
    serialize_joint_trajectory,
    setpoint_to_joint_state,
    to_joint_trajectory,
)
from tether_planner.evaluation import evaluate
from tether_planner.optimizer import plan
from tether_planner.problem import LoftingProblem, Plan
from tether_planner.winch_profile import (
    PayloadPath,
    WinchProfile,
    build_winch_profile,
    reduced_mass,
    sample_plan,
)

pytestmark = pytest.mark.ros


def _exact_ns(seconds: float) -> int:
    """Independent reference: the float's exact decimal value times 1e9, rounded half-even."""
    return int((Decimal(seconds) * 10**9).to_integral_value(rounding=ROUND_HALF_EVEN))


# ---- time -------------------------------------------------------------------

STAMPS_NS = [
    0,
    1,
    999_999_999,
    1_000_000_000,
    1_700_000_000_123_456_789,
    (2**31 - 1) * 10**9 + 999_999_999,
]


@pytest.mark.parametrize("ns", STAMPS_NS)
def test_time_ns_round_trip_is_exact(ns):
    msg = mt.time_from_ns(ns)
    assert (msg.sec, msg.nanosec) == (ns // 10**9, ns % 10**9)
    assert mt.time_to_ns(msg) == ns
    assert mt.time_to_ns(Time(sec=msg.sec, nanosec=msg.nanosec)) == ns


@pytest.mark.parametrize("ns", [-1, -250_000_000, -(2**31) * 10**9, *STAMPS_NS])
def test_duration_ns_round_trip_is_exact(ns):
    msg = mt.duration_from_ns(ns)
    assert 0 <= msg.nanosec < 10**9
    assert msg.sec * 10**9 + msg.nanosec == ns
    assert mt.duration_to_ns(msg) == ns


def test_negative_duration_convention():
    msg = mt.duration_from_seconds(-0.25)
    assert (msg.sec, msg.nanosec) == (-1, 750_000_000)
    assert mt.duration_to_seconds(msg) == -0.25


@pytest.mark.parametrize(
    "seconds",
    [
        1e9 + 0.123456789,
        1_700_000_000.5,
        0.1,
        2.0 / 3.0,
        3599.999999999,
        123456.000000001,
        2**31 - 1 + 0.999999999,
    ],
)
def test_seconds_to_ns_rounds_exactly(seconds):
    assert mt.seconds_to_ns(seconds) == _exact_ns(seconds)
    # Back to float: the float nearest to the exact ns value.
    assert mt.ns_to_seconds(mt.seconds_to_ns(seconds)) == float(
        Decimal(_exact_ns(seconds)) / Decimal(10**9)
    )


@pytest.mark.parametrize(
    "seconds", [1e9 + 0.123456789, 1_700_000_000.5, 4.6e6 + 1e-3, 2**31 - 1.5]
)
def test_float_seconds_round_trip_where_float_is_coarser_than_ns(seconds):
    # Above ~4.5e6 s a float's spacing exceeds 1 ns, so no information is lost.
    assert mt.time_to_seconds(mt.time_from_seconds(seconds)) == seconds
    assert mt.duration_to_seconds(mt.duration_from_seconds(seconds)) == seconds


@pytest.mark.parametrize("bad", [math.nan, math.inf, "1.0", True])
def test_seconds_to_ns_rejects_non_numbers(bad):
    with pytest.raises(ValueError, match="seconds must be a finite number"):
        mt.seconds_to_ns(bad)


def _near_ties():
    """Floats whose exact value times 1e9 is at or next to a half nanosecond, of several sizes."""
    out = []
    for whole_ns in (
        0,
        1,
        2,
        7,
        999_999_999,
        3_599_999_999_999,
        86_400 * 10**9,
        4_500_000 * 10**9,
    ):
        center = (whole_ns + 0.5) / 1e9
        out += [center, np.nextafter(center, 0.0), np.nextafter(center, 1e30), whole_ns / 1e9]
    return out


def test_seconds_to_ns_array_equals_the_exact_rounding():
    rng = np.random.default_rng(7)
    values = np.concatenate(
        [
            rng.uniform(0, 1, 200),
            rng.uniform(0, 86_400, 200),
            rng.uniform(-3e9, 3e9, 200),
            np.arange(0, 3600, 0.7),
            -np.asarray(_near_ties()),
            _near_ties(),
            [
                0.0,
                -0.0,
                1e-12,
                0.5e-9,
                1.5e-9,
                2.5e-9,
                2.0**32,
                -(2.0**32),
                2**31 - 1 + 0.999999999,
            ],
        ]
    )
    got = mt.seconds_to_ns_array(values)
    assert got.dtype == np.int64
    assert got.tolist() == [_exact_ns(x) for x in values.tolist()]
    assert mt.seconds_to_ns_array(values.reshape(2, -1)).tolist() == got.reshape(2, -1).tolist()


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 2.0**32 * (1 + 2**-52)])
def test_seconds_to_ns_array_rejects_non_finite_and_huge(bad):
    with pytest.raises(ValueError, match="seconds must be finite numbers"):
        mt.seconds_to_ns_array([0.0, bad])


def test_split_ns_array_equals_the_scalar_messages():
    ns = [0, 1, 999_999_999, 10**9, 1_700_000_000_123_456_789, (2**31 - 1) * 10**9 + 999_999_999]
    sec, nanosec = mt.split_ns_array(np.array(ns), "time")
    assert list(zip(sec.tolist(), nanosec.tolist(), strict=True)) == [
        (m.sec, m.nanosec) for m in map(mt.time_from_ns, ns)
    ]
    durations = [-1, -250_000_000, -(2**31) * 10**9, *ns]
    sec, nanosec = mt.split_ns_array(np.array(durations), "duration")
    assert list(zip(sec.tolist(), nanosec.tolist(), strict=True)) == [
        (m.sec, m.nanosec) for m in map(mt.duration_from_ns, durations)
    ]
    with pytest.raises(ValueError, match="a Time stamp must be >= 0 ns"):
        mt.split_ns_array(np.array([0, -1]), "time")
    with pytest.raises(ValueError, match="outside the message's int32 seconds range"):
        mt.split_ns_array(np.array([0, 2**31 * 10**9]), "time")
    with pytest.raises(ValueError, match="outside the message's int32 seconds range"):
        mt.split_ns_array(np.array([-(2**31) * 10**9 - 1]), "duration")


def test_out_of_range_stamps_are_rejected():
    with pytest.raises(ValueError, match=r"outside the message's int32 seconds range"):
        mt.time_from_ns(2**31 * 10**9)
    with pytest.raises(ValueError, match=r"a Time stamp must be >= 0 ns"):
        mt.time_from_ns(-1)


# ---- winch profile <-> JointTrajectory --------------------------------------


@pytest.fixture(scope="module")
def profile():
    tf, v0, tau = 3600.0, 10.0, 2.0
    ev = evaluate(
        Plan(0.0, [tf - math.sqrt(2 * v0 * tf / tau)]),
        LoftingProblem(v0=v0, tau_max=tau, t_final=tf),
    )
    return build_winch_profile(ev, 0.7, reduced_mass(100.0, 1.0e5), ejection_time=1.7e9 + 0.25)


def test_profile_to_joint_trajectory_fields(profile):
    msg = to_joint_trajectory(profile, "tether_winch", "orbiter_lvlh")
    assert list(msg.joint_names) == ["tether_winch"]
    assert msg.header.frame_id == "orbiter_lvlh"
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (1_700_000_000, 250_000_000)
    assert len(msg.points) == profile.times.size
    ns = [mt.duration_to_ns(p.time_from_start) for p in msg.points]
    assert ns[0] == 0 and all(b > a for a, b in itertools.pairwise(ns))
    assert ns == [_exact_ns(t) for t in profile.times.tolist()]
    k = len(msg.points) // 2
    p = msg.points[k]
    assert list(p.positions) == [profile.tether_length[k]]
    assert list(p.velocities) == [profile.cable_rate[k]]
    assert list(p.accelerations) == [profile.cable_accel[k]]
    assert list(p.effort) == [profile.tension[k]]
    assert msg.points[-1].velocities[0] != 0.0


def test_profile_joint_trajectory_round_trip(profile):
    back = from_joint_trajectory(
        to_joint_trajectory(profile, "tether_winch", "f"), profile.reduced_mass
    )
    np.testing.assert_allclose(back.times, profile.times, rtol=0, atol=5e-10)
    for name in ("tether_length", "cable_rate", "cable_accel", "tension", "tau"):
        np.testing.assert_array_equal(getattr(back, name), getattr(profile, name), err_msg=name)
    assert back.ejection_time == profile.ejection_time
    assert back.reduced_mass == profile.reduced_mass
    assert math.isnan(back.rate_hz)


def test_zero_stamp_round_trip():
    t = np.array([0.0, 0.5, 1.0])
    p = WinchProfile(
        times=t, tether_length=t, cable_rate=t + 1, cable_accel=-t, tension=2 * t, reduced_mass=3.0
    )
    msg = to_joint_trajectory(p, "j", "f")
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (0, 0)
    assert from_joint_trajectory(msg, 3.0, "j").ejection_time == 0.0


def _point(t, n=1):
    return JointTrajectoryPoint(
        positions=[1.0] * n,
        velocities=[1.0] * n,
        accelerations=[0.0] * n,
        effort=[1.0] * n,
        time_from_start=mt.duration_from_seconds(t),
    )


@pytest.mark.parametrize(
    "names, points, joint, match",
    [
        (["a"], [], "", "points must not be empty"),
        (["a", "b"], [_point(0.0, 2)], "", "exactly one joint"),
        (["a"], [_point(0.0)], "b", "joint 'b' is not in joint_names"),
        (["a"], [JointTrajectoryPoint(positions=[1.0])], "", r"points\[0\] must have positions"),
        (["a"], [_point(0.0), _point(0.0)], "", "strictly increasing"),
    ],
)
def test_bad_joint_trajectories_are_rejected(names, points, joint, match):
    msg = JointTrajectory(joint_names=names, points=points)
    with pytest.raises(ValueError, match=match):
        from_joint_trajectory(msg, 1.0, joint)


def test_two_joint_message_reads_the_named_joint():
    p = JointTrajectoryPoint(
        positions=[1.0, 2.0],
        velocities=[3.0, 4.0],
        accelerations=[5.0, 6.0],
        effort=[7.0, 8.0],
        time_from_start=Duration(sec=0),
    )
    back = from_joint_trajectory(JointTrajectory(joint_names=["x", "w"], points=[p]), 2.0, "w")
    assert (back.tether_length[0], back.cable_rate[0], back.cable_accel[0], back.tension[0]) == (
        2,
        4,
        6,
        8,
    )


def test_setpoint_joint_state():
    msg = setpoint_to_joint_state("tether_winch", 1_700_000_000_123_456_789, 12.5, -3.0, 199.8)
    assert list(msg.name) == ["tether_winch"]
    assert (list(msg.position), list(msg.velocity), list(msg.effort)) == ([12.5], [-3.0], [199.8])
    assert mt.time_to_ns(msg.header.stamp) == 1_700_000_000_123_456_789


# ---- payload path <-> nav_msgs/Path -------------------------------------------


def test_payload_path_round_trip_and_stamps():
    t = np.array([0.0, 0.1, 1800.000000001, 3600.0])
    path = PayloadPath(
        times=t, rho=[0.0, 1.5, -2.0, 3.25], eta=[0.0, -0.5, 7.0, 1e5], ejection_time=1.7e9 + 0.5
    )
    msg = to_path(path, "orbiter_lvlh")
    assert msg.header.frame_id == "orbiter_lvlh"
    start = mt.time_to_ns(msg.header.stamp)
    assert start == 1_700_000_000_500_000_000
    assert [mt.time_to_ns(p.header.stamp) - start for p in msg.poses] == [
        _exact_ns(x) for x in t.tolist()
    ]
    assert [(p.pose.position.x, p.pose.position.y, p.pose.position.z) for p in msg.poses] == list(
        zip(path.rho.tolist(), path.eta.tolist(), [0.0] * 4, strict=True)
    )
    assert all(p.pose.orientation.w == 1.0 for p in msg.poses)
    back = from_path(msg)
    np.testing.assert_allclose(back.times, t, rtol=0, atol=5e-10)
    np.testing.assert_array_equal(back.rho, path.rho)
    np.testing.assert_array_equal(back.eta, path.eta)
    assert back.ejection_time == path.ejection_time


# ---- serialized profile and path (msg_adapters.cdr) ---------------------------

#: (joint, frame): the string lengths put the first trajectory point and the first pose
#: at both alignments (0 and 4 bytes past an 8-byte boundary); one is not ASCII, one empty.
NAMES = [
    ("tether_winch", "orbiter_lvlh"),
    ("j", "f"),
    ("joint_7", "abc"),
    ("winch_\u00e9", ""),
    ("jt", "frame_4"),
]


@pytest.fixture(scope="module")
def real_plan_samples():
    """The paper's case (60-min plan at 1 Hz, about 3600 samples), stamped off the epoch."""
    return sample_plan(
        plan(LoftingProblem()), 1.0, reduced_mass(100.0, 1.0e5), ejection_time=1.7e9 + 0.25
    )


def reference_joint_trajectory(profile, joint, frame):
    """Independent reference: the message built field by field, one point at a time."""
    points = [
        JointTrajectoryPoint(
            positions=[float(profile.tether_length[i])],
            velocities=[float(profile.cable_rate[i])],
            accelerations=[float(profile.cable_accel[i])],
            effort=[float(profile.tension[i])],
            time_from_start=mt.duration_from_ns(_exact_ns(float(profile.times[i]))),
        )
        for i in range(profile.times.size)
    ]
    return JointTrajectory(
        header=Header(stamp=mt.time_from_ns(_exact_ns(profile.ejection_time)), frame_id=frame),
        joint_names=[joint],
        points=points,
    )


def reference_path(path, frame):
    """Independent reference: the message built field by field, one pose at a time."""
    start = _exact_ns(path.ejection_time)
    poses = [
        PoseStamped(
            header=Header(
                stamp=mt.time_from_ns(start + _exact_ns(float(path.times[i]))), frame_id=frame
            ),
            pose=Pose(
                position=Point(x=float(path.rho[i]), y=float(path.eta[i]), z=0.0),
                orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
            ),
        )
        for i in range(path.times.size)
    ]
    return Path(header=Header(stamp=mt.time_from_ns(start), frame_id=frame), poses=poses)


@pytest.mark.parametrize("joint, frame", NAMES)
def test_serialized_joint_trajectory_is_the_message_built_field_by_field(
    real_plan_samples, joint, frame
):
    profile = real_plan_samples[0]
    expected = reference_joint_trajectory(profile, joint, frame)
    data = serialize_joint_trajectory(profile, joint, frame)
    assert len(data) == len(serialize_message(expected))
    assert deserialize_message(data, JointTrajectory) == expected
    assert to_joint_trajectory(profile, joint, frame) == expected
    assert same_message(expected, data)


@pytest.mark.parametrize("joint, frame", NAMES)
def test_serialized_path_is_the_message_built_field_by_field(real_plan_samples, joint, frame):
    path = real_plan_samples[1]
    expected = reference_path(path, frame)
    data = serialize_path(path, frame)
    assert len(data) == len(serialize_message(expected))
    assert deserialize_message(data, Path) == expected
    assert to_path(path, frame) == expected
    assert same_message(expected, data)


def test_serialized_messages_of_short_and_zero_stamped_samples():
    for n in (1, 2, 3):
        t = np.arange(n) * 0.25
        p = WinchProfile(
            times=t,
            tether_length=t,
            cable_rate=t + 1,
            cable_accel=-t,
            tension=2 * t,
            reduced_mass=3.0,
        )
        q = PayloadPath(times=t, rho=t, eta=-t)
        assert deserialize_message(
            serialize_joint_trajectory(p, "j", "f"), JointTrajectory
        ) == reference_joint_trajectory(p, "j", "f")
        assert deserialize_message(serialize_path(q, "frame_4"), Path) == reference_path(
            q, "frame_4"
        )


def test_same_message_tells_other_messages_apart(real_plan_samples):
    profile, path = real_plan_samples
    other = build_winch_profile(plan(LoftingProblem(t_final=1800.0)), 1.0, profile.reduced_mass)
    assert not same_message(
        to_joint_trajectory(profile, "j", "f"), serialize_joint_trajectory(other, "j", "f")
    )
    assert not same_message(
        to_joint_trajectory(profile, "j", "f"), serialize_joint_trajectory(profile, "k", "f")
    )
    assert not same_message(to_path(path, "f"), serialize_path(path, "g"))


def test_serialized_messages_refuse_out_of_range_stamps():
    t = np.array([0.0, 1.0])
    late = PayloadPath(times=t, rho=t, eta=t, ejection_time=2.0**31 - 0.5)
    with pytest.raises(ValueError, match="outside the message's int32 seconds range"):
        serialize_path(late, "f")
    with pytest.raises(ValueError, match="outside the message's int32 seconds range"):
        to_path(late, "f")


# ---- plan report <-> DiagnosticArray -----------------------------------------


@pytest.fixture(scope="module")
def plan_json():
    return plan(LoftingProblem(t_final=1800.0)).to_json_dict()


def test_plan_report_round_trip(plan_json):
    values = dict(plan_json, plan_id="abc", reduced_mass_kg=99.9, apogee_radius_m=None)
    msg = to_diagnostic_array(values, "tether_winch", 1.7e9)
    assert len(msg.status) == 1
    status = msg.status[0]
    assert (status.name, status.hardware_id, status.message) == (
        STATUS_NAME,
        "tether_winch",
        plan_json["message"],
    )
    assert status.level == DiagnosticStatus.OK
    raw = {kv.key: kv.value for kv in status.values}
    assert raw["model"] == "paper" and raw["apogee_radius_m"] == "null"
    assert json.loads(raw["switch_times_s"]) == plan_json["switch_times_s"]
    assert mt.time_to_ns(msg.header.stamp) == 1_700_000_000 * 10**9
    back = from_diagnostic_array(msg)
    assert back == values  # floats survive json.dumps/loads exactly (repr round trip)


@pytest.mark.parametrize(
    "change",
    [
        {"local_optimum": False},
        {"status": "INFEASIBLE"},
        {"model_valid": False},
        {"pmp_certified": False},
    ],
)
def test_plan_report_warns_when_not_certified(plan_json, change):
    assert (
        to_diagnostic_array(dict(plan_json, **change), "j", 0.0).status[0].level
        == DiagnosticStatus.WARN
    )


def test_plan_report_needs_its_status():
    with pytest.raises(ValueError, match="no DiagnosticStatus named 'tether_planner: plan'"):
        from_diagnostic_array(DiagnosticArray(status=[DiagnosticStatus(name="other")]))


# ---- service response ----------------------------------------------------------


def test_success_response_round_trip(plan_json):
    text = success_message(plan_json, "id-1")
    assert " " not in text.replace(plan_json["message"], "")
    assert json.loads(text) == dict(plan_json, plan_id="id-1")
    parsed = parse_response(True, text)
    assert (
        parsed.success and parsed.plan == dict(plan_json, plan_id="id-1") and parsed.error is None
    )
    assert parsed.message == plan_json["message"]


@pytest.mark.parametrize("code", ["INVALID_PARAMETERS", "INFEASIBLE", "NOT_CONVERGED"])
def test_error_response_round_trip(code):
    text = error_message(code, "v0 must be in [0.01, 1000], got 5000.0")
    assert json.loads(text) == {"error": code, "message": "v0 must be in [0.01, 1000], got 5000.0"}
    parsed = parse_response(False, text)
    assert (parsed.success, parsed.error, parsed.plan) == (False, code, None)


def test_response_errors():
    with pytest.raises(ValueError, match="error code must be one of"):
        error_message("BOOM", "x")
    with pytest.raises(ValueError, match="not JSON"):
        parse_response(True, "not json")
    with pytest.raises(ValueError, match="must carry error"):
        parse_response(False, '{"error": "BOOM"}')
    with pytest.raises(ValueError):
        compact_json({"x": math.nan})
    assert [error_for_status(s) for s in ("OK", "INFEASIBLE", "NOT_CONVERGED", "??")] == [
        None,
        "INFEASIBLE",
        "NOT_CONVERGED",
        "NOT_CONVERGED",
    ]
