"""PayloadPath <-> nav_msgs/Path.

Frame convention (docs/interfaces.md): ``header.frame_id`` is the planner's
``frame_id`` (default ``orbiter_lvlh``), a frame centred on the orbiter and
rotating with the orbit: x = rho (radially up, m), y = eta (along-track, along
the orbiter's velocity, m), z = 0 (the motion is in the orbit plane; z completes
a right-handed frame, pointing along the negative orbit normal). Orientations are
the identity. ``header.stamp`` is the planned ejection time (0 = start at the
first sample) and each pose's stamp is header.stamp + the time after ejection.
"""

from __future__ import annotations

from geometry_msgs.msg import Pose, PoseStamped
from nav_msgs.msg import Path
from std_msgs.msg import Header

from tether_planner.winch_profile import PayloadPath

from .time import ns_to_seconds, seconds_to_ns, time_from_ns, time_to_ns


def to_path(path: PayloadPath, frame_id: str) -> Path:
    """The payload path as a nav_msgs/Path (see the module docstring)."""
    start_ns = seconds_to_ns(path.ejection_time)
    msg = Path(header=Header(stamp=time_from_ns(start_ns), frame_id=frame_id))
    poses = []
    for t, rho, eta in zip(path.times.tolist(), path.rho.tolist(), path.eta.tolist()):
        pose = Pose()
        pose.position.x, pose.position.y = rho, eta
        pose.orientation.w = 1.0
        poses.append(PoseStamped(header=Header(stamp=time_from_ns(start_ns + seconds_to_ns(t)),
                                               frame_id=frame_id), pose=pose))
    msg.poses = poses
    return msg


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
    return PayloadPath(times=times, rho=[p.pose.position.x for p in msg.poses],
                       eta=[p.pose.position.y for p in msg.poses], ejection_time=ns_to_seconds(start_ns))
