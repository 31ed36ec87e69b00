"""PayloadPath <-> nav_msgs/Path.

Frame convention (docs/interfaces.md): ``header.frame_id`` is the planner's
``frame_id`` (default ``orbiter_lvlh``), a frame centred on the orbiter and
rotating with the orbit: x = rho (radially up, m), y = eta (along-track, along
the orbiter's velocity, m), z = 0 (the motion is in the orbit plane; z completes
a right-handed frame, pointing along the negative orbit normal). Orientations are
the identity. ``header.stamp`` is the planned ejection time (0 = start at the
first sample) and each pose's stamp is header.stamp + the time after ejection.

:func:`to_path` builds the message object; :func:`serialize_path` writes the same
message's serialized bytes directly (msg_adapters.cdr), for ``Publisher.publish``.
"""

from __future__ import annotations

from geometry_msgs.msg import PoseStamped
from nav_msgs.msg import Path
from std_msgs.msg import Header

from tether_planner.winch_profile import PayloadPath

from .cdr import CdrWriter, string_fields
from .time import (
    ns_to_seconds,
    seconds_to_ns,
    seconds_to_ns_array,
    split_ns_array,
    time_from_ns,
    time_to_ns,
)

_POSE_FIELDS = (
    ("x", "<f8"),
    ("y", "<f8"),
    ("z", "<f8"),
    ("qx", "<f8"),
    ("qy", "<f8"),
    ("qz", "<f8"),
    ("qw", "<f8"),
)
"""CDR fields of a geometry_msgs/Pose (position, orientation)."""


def _stamps(path: PayloadPath):
    """The header stamp (Time) and the pose stamps (sec, nanosec arrays)."""
    start_ns = seconds_to_ns(path.ejection_time)
    sec, nanosec = split_ns_array(start_ns + seconds_to_ns_array(path.times), "time")
    return time_from_ns(start_ns), sec, nanosec


def to_path(path: PayloadPath, frame_id: str) -> Path:
    """The payload path as a nav_msgs/Path (see the module docstring)."""
    stamp, sec, nanosec = _stamps(path)
    msg = Path(header=Header(stamp=stamp, frame_id=frame_id))
    poses = []
    columns = (sec.tolist(), nanosec.tolist(), path.rho.tolist(), path.eta.tolist())
    for s, ns, rho, eta in zip(*columns, strict=True):
        pose = PoseStamped()
        header, position = pose.header, pose.pose.position
        header.stamp.sec, header.stamp.nanosec, header.frame_id = s, ns, frame_id
        position.x, position.y = rho, eta
        pose.pose.orientation.w = 1.0
        poses.append(pose)
    msg.poses = poses
    return msg


def serialize_path(path: PayloadPath, frame_id: str) -> bytes:
    """The serialized form (CDR) of ``to_path(path, frame_id)``.

    For ``Publisher.publish``; see msg_adapters.cdr (the planner node checks it
    against the rmw's serialization at startup).
    """
    stamp, sec, nanosec = _stamps(path)
    frame_fields, frame_values = string_fields("frame_id", frame_id)
    fields = (("sec", "<i4"), ("nanosec", "<u4"), *frame_fields, *_POSE_FIELDS)
    out = CdrWriter()
    out.header(stamp.sec, stamp.nanosec, frame_id)
    values = dict(frame_values, sec=sec, nanosec=nanosec, x=path.rho, y=path.eta, qw=1.0)
    out.sequence(fields, values, int(path.times.size))
    return out.getvalue()


def from_path(msg: Path) -> PayloadPath:
    """A PayloadPath from a nav_msgs/Path written by :func:`to_path`.

    Times are the pose stamps minus the header stamp, exact to the nanosecond.

    Raises
    ------
    ValueError
        No poses, or pose stamps not strictly increasing from header.stamp.
    """
    if not msg.poses:
        raise ValueError("poses must not be empty")
    start_ns = time_to_ns(msg.header.stamp)
    times = [ns_to_seconds(time_to_ns(p.header.stamp) - start_ns) for p in msg.poses]
    return PayloadPath(
        times=times,
        rho=[p.pose.position.x for p in msg.poses],
        eta=[p.pose.position.y for p in msg.poses],
        ejection_time=ns_to_seconds(start_ns),
    )
