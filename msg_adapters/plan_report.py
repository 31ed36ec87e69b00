"""Plan JSON <-> diagnostic_msgs/DiagnosticArray (the ``~/plan_report`` topic).

One DiagnosticStatus named :data:`STATUS_NAME`; ``hardware_id`` = the winch
joint name; ``message`` = the plan's message. Its key/values carry every key of
the plan JSON: strings as they are, every other value ``json.dumps``'ed (numbers
in full precision, lists, ``null`` for non-finite numbers, ``true``/``false``).
Decoding tries ``json.loads`` and keeps the raw text when it is not JSON, so a
string value that happens to be valid JSON text (say "3") comes back decoded;
the plan's string fields (model, objective, status, message) are not affected.

The level is OK for a certified plan and WARN otherwise: when ``local_optimum``
is false, or any boolean key whose name ends in ``_valid``, ``_certified`` or
``_ok`` is false (model-validity and Pontryagin checks), or ``status`` is not 'OK'.
"""

from __future__ import annotations

import json

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Header

from .time import time_from_seconds

STATUS_NAME = "tether_planner: plan"
_CHECK_SUFFIXES = ("_valid", "_certified", "_ok")


def report_values(plan_json: dict, plan_id: str, problem, profile, published_time_ns: int) -> dict:
    """The report's key/values: the plan's JSON plus ``tether_planner.schema.REPORT_KEYS``.

    Parameters
    ----------
    plan_json : dict
        ``PlanSolution.to_json_dict()``.
    plan_id : str
    problem : LoftingProblem
        For the masses (kg).
    profile : WinchProfile
        The published profile (its rate in Hz, decimation and points).
    published_time_ns : int
        Node clock at publication (ns since the epoch).
    """
    added = {
        "plan_id": plan_id,
        "reduced_mass_kg": problem.reduced_mass,
        "payload_mass_kg": problem.payload_mass,
        "orbiter_mass_kg": problem.orbiter_mass,
        "profile_rate_hz": profile.rate_hz,
        "profile_decimated": profile.decimated,
        "profile_points": int(profile.times.size),
        "published_time_ns": published_time_ns,
    }
    return dict(plan_json, **added)  # test/test_schema.py: exactly REPORT_KEYS, in order


def encode_value(value) -> str:
    """A KeyValue value: strings unchanged, anything else compact JSON."""
    if isinstance(value, str):
        return value
    return json.dumps(value, separators=(",", ":"), allow_nan=False)


def decode_value(text: str):
    """Inverse of :func:`encode_value` (see the module docstring for the ambiguity)."""
    try:
        return json.loads(text)
    except ValueError:
        return text


def report_level(values: dict) -> bytes:
    """DiagnosticStatus.OK for a certified plan, WARN otherwise (module docstring)."""
    checks = [v for k, v in values.items() if isinstance(v, bool) and k.endswith(_CHECK_SUFFIXES)]
    certified = (
        values.get("status") == "OK" and values.get("local_optimum") is True and all(checks)
    )
    return DiagnosticStatus.OK if certified else DiagnosticStatus.WARN


def to_diagnostic_array(values: dict, hardware_id: str, stamp_seconds: float) -> DiagnosticArray:
    """The plan report as a DiagnosticArray with one status.

    Parameters
    ----------
    values : dict
        The plan JSON plus the report keys (``plan_id``, ``reduced_mass_kg``,
        ``payload_mass_kg``, ``orbiter_mass_kg``, ...), JSON-serialisable.
    hardware_id : str
        The winch joint name.
    stamp_seconds : float
        ``header.stamp`` (s since the epoch), the same as the winch profile's.
    """
    status = DiagnosticStatus(
        level=report_level(values),
        name=STATUS_NAME,
        hardware_id=hardware_id,
        message=str(values.get("message", "")),
        values=[KeyValue(key=k, value=encode_value(v)) for k, v in values.items()],
    )
    return DiagnosticArray(header=Header(stamp=time_from_seconds(stamp_seconds)), status=[status])


def status_values(msg: DiagnosticArray, name: str) -> dict:
    """The json-decoded key/values of the status called ``name`` (see :func:`decode_value`).

    Raises
    ------
    ValueError
        When the array holds no status called ``name``.
    """
    for status in msg.status:
        if status.name == name:
            return {kv.key: decode_value(kv.value) for kv in status.values}
    raise ValueError(
        f"no DiagnosticStatus named {name!r} in the array (got {[s.name for s in msg.status]})"
    )


def from_diagnostic_array(msg: DiagnosticArray) -> dict:
    """The plan report's key/values, json-decoded (status :data:`STATUS_NAME`)."""
    return status_values(msg, STATUS_NAME)
