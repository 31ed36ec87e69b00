"""The winch simulator's tracking report <-> diagnostic_msgs/DiagnosticArray (``~/tracking``).

One DiagnosticStatus named :data:`STATUS_NAME`; ``hardware_id`` = the winch
joint name; key/values = the report's keys (tether_planner.trajectory_follower.
FlightReport.to_dict, plus the node's), encoded like the plan report: strings as
they are, everything else compact JSON (``null`` for unknown numbers).

Level: OK while tracking normally; WARN when the motor hit a limit, the goal
tolerance was violated, the flight ended other than by its planned release
(replaced, stopped, trajectory tolerance), or an input was refused or did not
match (``last_rejection`` set, until the next accepted profile).
"""

from __future__ import annotations

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Header

from .plan_report import decode_value, encode_value
from .time import time_from_ns

STATUS_NAME = "winch_sim: tracking"
_NORMAL_ENDINGS = ("", "end")


def tracking_level(values: dict) -> bytes:
    """DiagnosticStatus level of a report (see the module docstring)."""
    limited = (values.get("time_at_motor_limit_s") or 0.0) > 0.0
    abnormal = (
        values.get("release_reason", "") not in _NORMAL_ENDINGS
        or values.get("goal_violated") is True
    )
    refused = bool(values.get("last_rejection"))
    return DiagnosticStatus.WARN if limited or abnormal or refused else DiagnosticStatus.OK


def to_diagnostic_array(
    values: dict, hardware_id: str, stamp_ns: int, message: str
) -> DiagnosticArray:
    """The report as a one-status DiagnosticArray.

    Parameters
    ----------
    values : dict
        JSON-serialisable report values.
    hardware_id : str
        The winch joint name.
    stamp_ns : int
        ``header.stamp`` (ns since the epoch).
    message : str
        Human summary.
    """
    status = DiagnosticStatus(
        level=tracking_level(values),
        name=STATUS_NAME,
        hardware_id=hardware_id,
        message=message,
        values=[KeyValue(key=k, value=encode_value(v)) for k, v in values.items()],
    )
    return DiagnosticArray(header=Header(stamp=time_from_ns(stamp_ns)), status=[status])


def from_diagnostic_array(msg: DiagnosticArray) -> dict:
    """The report's key/values, decoded.

    Raises
    ------
    ValueError
        When the array holds no status named :data:`STATUS_NAME`.
    """
    for status in msg.status:
        if status.name == STATUS_NAME:
            return {kv.key: decode_value(kv.value) for kv in status.values}
    raise ValueError(
        f"no DiagnosticStatus named {STATUS_NAME!r} in the array "
        f"(got {[s.name for s in msg.status]})"
    )
