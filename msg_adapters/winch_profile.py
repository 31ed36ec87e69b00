"""WinchProfile <-> trajectory_msgs/JointTrajectory; setpoints as sensor_msgs/JointState.

One prismatic joint, SI units (docs/interfaces.md): positions = [tether paid out r
(m)], velocities = [cable rate r_dot (m/s), positive paying out], accelerations =
[r_ddot (m/s^2)], effort = [commanded tension (N)]. ``time_from_start`` is the
plan time after ejection, rounded to the nanosecond (the profile's samples are at
least 1 us apart, so it stays strictly increasing). ``header.stamp`` is the
planned ejection time; a zero stamp means "start at the first sample". The last
point (release) has a nonzero velocity: the follower must accept a nonzero final
velocity (ros2_control's ``allow_nonzero_velocity_at_trajectory_end``).

:func:`to_joint_trajectory` builds the message object; :func:`serialize_joint_trajectory`
writes the same message's serialized bytes directly (msg_adapters.cdr), for
``Publisher.publish``.
"""

from __future__ import annotations

import copy
import math
from dataclasses import dataclass

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Header
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from tether_planner.winch_profile import WinchProfile

from .cdr import CdrReader, CdrWriter, double_sequence_fields
from .time import (
    NS_PER_S,
    duration_to_seconds,
    ns_to_seconds,
    seconds_to_ns_array,
    split_ns_array,
    time_from_ns,
    time_from_seconds,
    time_to_seconds,
)

_POINT_ARRAYS = ("positions", "velocities", "accelerations", "effort")
_POINT_FIELDS = (
    *(f for name in _POINT_ARRAYS for f in double_sequence_fields(name)),
    ("sec", "<i4"),
    ("nanosec", "<u4"),
)
"""CDR fields of a one-joint trajectory_msgs/JointTrajectoryPoint."""


def _columns(profile: WinchProfile):
    """(time_from_start sec, nanosec) and the four per-point values, as arrays."""
    sec, nanosec = split_ns_array(seconds_to_ns_array(profile.times), "duration")
    values = (profile.tether_length, profile.cable_rate, profile.cable_accel, profile.tension)
    return sec, nanosec, dict(zip(_POINT_ARRAYS, values, strict=True))


def to_joint_trajectory(profile: WinchProfile, joint_name: str, frame_id: str) -> JointTrajectory:
    """The profile as a one-joint JointTrajectory (see the module docstring).

    Parameters
    ----------
    profile : WinchProfile
    joint_name : str
        Name of the winch joint.
    frame_id : str
        ``header.frame_id`` (the frame of the companion payload path).
    """
    msg = JointTrajectory()
    msg.header = Header(stamp=time_from_seconds(profile.ejection_time), frame_id=frame_id)
    msg.joint_names = [joint_name]
    sec, nanosec, values = _columns(profile)
    points = []
    columns = (sec.tolist(), nanosec.tolist(), *(x.tolist() for x in values.values()))
    for s, ns, r, v, a, f in zip(*columns, strict=True):
        point = JointTrajectoryPoint(
            positions=(r,), velocities=(v,), accelerations=(a,), effort=(f,)
        )
        point.time_from_start.sec, point.time_from_start.nanosec = s, ns
        points.append(point)
    msg.points = points
    return msg


def serialize_joint_trajectory(profile: WinchProfile, joint_name: str, frame_id: str) -> bytes:
    """The serialized form (CDR) of ``to_joint_trajectory(profile, joint_name, frame_id)``.

    For ``Publisher.publish``; see msg_adapters.cdr (the planner node checks it
    against the rmw's serialization at startup).
    """
    stamp = time_from_seconds(profile.ejection_time)
    sec, nanosec, values = _columns(profile)
    out = CdrWriter()
    out.header(stamp.sec, stamp.nanosec, frame_id)
    out.uint32(1)
    out.string(joint_name)
    lengths = {name + "_length": 1 for name in _POINT_ARRAYS}
    out.sequence(
        _POINT_FIELDS, dict(values, sec=sec, nanosec=nanosec, **lengths), int(profile.times.size)
    )
    return out.getvalue()


def from_joint_trajectory(
    msg: JointTrajectory, reduced_mass: float, joint_name: str = ""
) -> WinchProfile:
    """A WinchProfile from a JointTrajectory, validated.

    Parameters
    ----------
    msg : JointTrajectory
        With positions, velocities, accelerations and effort for every point.
    reduced_mass : float
        Reduced mass (kg) relating tension to tau (from the plan report's
        ``reduced_mass_kg``).
    joint_name : str
        Joint to read; '' takes the only joint of a one-joint message.

    Raises
    ------
    ValueError
        Unknown or ambiguous joint, no points, a point missing a field or with
        mismatched array lengths, non-increasing times, or non-finite values.
        (``rate_hz`` and ``requested_rate_hz`` are not carried by the message
        and come back as NaN.)
    """
    names = list(msg.joint_names)
    j = _joint_index(names, joint_name)
    if not msg.points:
        raise ValueError("points must not be empty")
    rows = []
    for i, p in enumerate(msg.points):
        fields = (p.positions, p.velocities, p.accelerations, p.effort)
        if any(len(f) != len(names) for f in fields):
            raise ValueError(_lengths_error(i, len(names), [len(f) for f in fields]))
        rows.append((duration_to_seconds(p.time_from_start), *(float(f[j]) for f in fields)))
    t, r, v, a, f = np.array(rows).T
    return _profile(t, r, v, a, f, reduced_mass, time_to_seconds(msg.header.stamp))


def _joint_index(names: list, joint_name: str) -> int:
    if joint_name:
        if joint_name not in names:
            raise ValueError(f"joint {joint_name!r} is not in joint_names {names}")
        return names.index(joint_name)
    if len(names) == 1:
        return 0
    raise ValueError(f"joint_names must hold exactly one joint when none is named, got {names}")


def _lengths_error(i: int, joints: int, lengths) -> str:
    return (
        f"points[{i}] must have positions, velocities, accelerations and effort of "
        f"length {joints} (one per joint), got {list(lengths)}"
    )


def _profile(t, r, v, a, f, reduced_mass: float, stamp_seconds: float) -> WinchProfile:
    return WinchProfile(
        times=t,
        tether_length=r,
        cable_rate=v,
        cable_accel=a,
        tension=f,
        reduced_mass=float(reduced_mass),
        ejection_time=stamp_seconds,
        rate_hz=math.nan,
        requested_rate_hz=math.nan,
        decimated=False,
    )


@dataclass(frozen=True)
class TrajectoryHead:
    """What precedes the points of a serialized JointTrajectory (read in microseconds, any size).

    Attributes
    ----------
    stamp_ns : int
        header.stamp (ns since the epoch).
    joint_names : list of str
    points : int
        Number of points.
    """

    stamp_ns: int
    joint_names: list
    points: int
    _reader: CdrReader = None


def read_joint_trajectory_head(data) -> TrajectoryHead:
    """The header, joint names and point count of a serialized JointTrajectory.

    Raises
    ------
    ValueError
        For data that is not a JointTrajectory's CDR (truncated, bad lengths), or a
        point count that cannot fit in the data.
    """
    reader = CdrReader(data)
    sec = reader.int32("header.stamp.sec")
    nanosec = reader.uint32("header.stamp.nanosec")
    reader.string("header.frame_id")
    count = reader.uint32("joint_names length")
    if count > reader.remaining // 4:
        raise ValueError(
            f"serialized JointTrajectory: {count} joint names do not fit in the message"
        )
    names = [reader.string(f"joint_names[{i}]") for i in range(count)]
    points = reader.uint32("points length")
    # A point is at least four sequence lengths and a Duration (24 bytes).
    if points > reader.remaining // 24:
        raise ValueError(
            f"serialized JointTrajectory truncated: {points} points do not fit in "
            f"{reader.remaining} bytes"
        )
    return TrajectoryHead(
        stamp_ns=sec * NS_PER_S + nanosec, joint_names=names, points=points, _reader=reader
    )


def profile_from_serialized(
    head: TrajectoryHead, reduced_mass: float, joint_name: str = ""
) -> WinchProfile:
    """The WinchProfile of a serialized JointTrajectory (see :func:`read_joint_trajectory_head`).

    One-joint messages (what the planner sends) are decoded as numpy record arrays,
    in about a millisecond per 100000 points; other layouts point by point. Same
    validation and messages as :func:`from_joint_trajectory`.

    Raises
    ------
    ValueError
        As :func:`from_joint_trajectory`, or for truncated data.
    """
    j = _joint_index(head.joint_names, joint_name)
    if head.points == 0:
        raise ValueError("points must not be empty")
    reader = copy.copy(head._reader)
    columns = None
    if len(head.joint_names) == 1:
        columns = _uniform_points(copy.copy(reader), head.points)
    if columns is None:
        columns = _points_one_by_one(reader, head.points, len(head.joint_names), j)
    ns, r, v, a, f = columns
    return _profile(ns / NS_PER_S, r, v, a, f, reduced_mass, ns_to_seconds(head.stamp_ns))


def _uniform_points(reader: CdrReader, count: int):
    """(time ns, positions, velocities, accelerations, effort) of one-joint points.

    None for another layout.
    """
    try:
        blocks = reader.records(_POINT_FIELDS, count, "points")
    except ValueError:
        return None  # other lengths make other sizes: read point by point, which names the point
    if any(np.any(b[name + "_length"] != 1) for b in blocks for name in _POINT_ARRAYS):
        return None
    cat = np.concatenate if len(blocks) > 1 else (lambda parts: parts[0])
    ns = cat([b["sec"].astype(np.int64) * NS_PER_S + b["nanosec"] for b in blocks])
    return (ns, *(cat([b[name] for b in blocks]).astype(float) for name in _POINT_ARRAYS))


def _points_one_by_one(reader: CdrReader, count: int, joints: int, j: int):
    out = np.empty((5, count))
    for i in range(count):
        lengths = []
        for k, name in enumerate(_POINT_ARRAYS):
            n = reader.uint32(f"points[{i}].{name} length")
            if n > reader.remaining // 8:
                raise ValueError(
                    f"serialized JointTrajectory truncated: points[{i}].{name} has length {n}"
                )
            lengths.append(n)
            if n:
                reader.align(8)
            values = [reader.float64(f"points[{i}].{name}") for _ in range(n)]
            out[k + 1, i] = values[j] if j < n else math.nan
        if any(n != joints for n in lengths):
            raise ValueError(_lengths_error(i, joints, lengths))
        out[0, i] = reader.int32(f"points[{i}].time_from_start.sec") * NS_PER_S + reader.uint32(
            f"points[{i}].time_from_start.nanosec"
        )
    return out[0].astype(np.int64), out[1], out[2], out[3], out[4]


def setpoint_to_joint_state(
    joint_name: str, stamp_ns: int, position: float, velocity: float, effort: float
) -> JointState:
    """One streamed setpoint as a JointState.

    Parameters
    ----------
    joint_name : str
    stamp_ns : int
        ``header.stamp`` (ns since the epoch).
    position, velocity, effort : float
        Tether length (m), predicted cable rate (m/s), commanded tension (N).
    """
    return JointState(
        header=Header(stamp=time_from_ns(stamp_ns)),
        name=[joint_name],
        position=[float(position)],
        velocity=[float(velocity)],
        effort=[float(effort)],
    )
