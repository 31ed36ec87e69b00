"""The simulated winch's measured joint state <-> sensor_msgs/JointState.

One prismatic joint, SI units (docs/interfaces.md): position = tether paid out
(m), velocity = reel rate (m/s, positive paying out), effort = measured tension
(N). Unknown values are NaN, never 0 (sensor_msgs convention).
"""

from __future__ import annotations

import math

from sensor_msgs.msg import JointState

from .winch_profile import setpoint_to_joint_state


def _known(value) -> float:
    return math.nan if value is None else float(value)


def to_joint_state(joint_name: str, stamp_ns: int, position, velocity, effort) -> JointState:
    """A one-joint JointState; ``None`` values become NaN.

    Parameters
    ----------
    joint_name : str
    stamp_ns : int
        ``header.stamp`` (ns since the epoch).
    position, velocity, effort : float or None
        Tether paid out (m), reel rate (m/s), tension (N).
    """
    return setpoint_to_joint_state(
        joint_name, stamp_ns, _known(position), _known(velocity), _known(effort)
    )


def from_joint_state(msg: JointState, joint_name: str) -> tuple:
    """(position m, velocity m/s, effort N) of ``joint_name``; NaN for a missing array entry.

    Raises
    ------
    ValueError
        When the joint is not in ``msg.name``.
    """
    names = list(msg.name)
    if joint_name not in names:
        raise ValueError(f"joint {joint_name!r} is not in name {names}")
    j = names.index(joint_name)
    return tuple(
        float(values[j]) if j < len(values) else math.nan
        for values in (msg.position, msg.velocity, msg.effort)
    )
