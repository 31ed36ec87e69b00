"""builtin_interfaces Time/Duration <-> seconds and integer nanoseconds, exactly.

Integer nanoseconds are the exact representation: ``ns -> msg -> ns`` is the
identity over the whole range of the messages (``sec`` is int32, ``nanosec`` in
[0, 1e9)). Float seconds are converted through exact rational arithmetic, so
``seconds -> ns`` rounds the float to the nearest nanosecond (ties to even) and
``ns -> seconds`` returns the float nearest to ns / 1e9; no intermediate float
product loses precision (``1_700_000_000.5`` s is 1_700_000_000_500_000_000 ns,
not off by the ~100 ns a ``t * 1e9`` product could be). A negative Duration has
``sec < 0`` and ``nanosec >= 0`` (-0.25 s is sec=-1, nanosec=750000000), as in rclpy.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np
from builtin_interfaces.msg import Duration, Time

NS_PER_S = 1_000_000_000
_INT32_MIN, _INT32_MAX = -(2**31), 2**31 - 1


def seconds_to_ns(seconds: float) -> int:
    """Float seconds (s) -> integer nanoseconds, rounded to the nearest (ties to even)."""
    if (
        isinstance(seconds, bool)
        or not isinstance(seconds, (int, float))
        or not math.isfinite(seconds)
    ):
        raise ValueError(f"seconds must be a finite number, got {seconds!r}")
    return round(Fraction(seconds) * NS_PER_S)


ARRAY_SECONDS_MAX = 2.0**32
"""Largest magnitude (s) :func:`seconds_to_ns_array` takes (beyond any Time or Duration; int64
sums stay exact)."""


def seconds_to_ns_array(seconds) -> np.ndarray:
    """Float seconds (s) -> int64 nanoseconds, elementwise, equal to :func:`seconds_to_ns` of each.

    The float product p = |s| * 1e9 is within half a spacing of the exact value,
    so rounding p gives the exact rounding unless p's fraction is within a
    spacing of 1/2; those elements (near ties, and |p| >= 2**52) go through
    :func:`seconds_to_ns`.

    Raises
    ------
    ValueError
        For a non-finite value or one beyond :data:`ARRAY_SECONDS_MAX`.
    """
    s = np.asarray(seconds, dtype=float)
    magnitude = np.abs(s)
    if not np.all(magnitude <= ARRAY_SECONDS_MAX):  # also false for NaN
        raise ValueError(f"seconds must be finite numbers within +-{ARRAY_SECONDS_MAX:g} s")
    p = magnitude * NS_PER_S
    ns = np.rint(p)
    uncertain = np.abs(p - np.floor(p) - 0.5) <= np.spacing(p)
    ns = np.copysign(ns, s).astype(np.int64)
    for i in np.flatnonzero(uncertain):
        ns.flat[i] = seconds_to_ns(float(s.flat[i]))
    return ns


def split_ns_array(ns, kind: str = "time"):
    """int64 nanoseconds -> (sec, nanosec) arrays of a Time (``kind='time'``, ns >= 0) or Duration.

    Raises
    ------
    ValueError
        Like :func:`time_from_ns` and :func:`duration_from_ns` for out-of-range values.
    """
    ns = np.asarray(ns, dtype=np.int64)
    if kind == "time" and ns.size and ns.min() < 0:
        raise ValueError(f"a Time stamp must be >= 0 ns since the epoch, got {int(ns.min())}")
    sec, nanosec = np.divmod(ns, NS_PER_S)
    if sec.size and not (_INT32_MIN <= sec.min() and sec.max() <= _INT32_MAX):
        bad = int(ns[(sec < _INT32_MIN) | (sec > _INT32_MAX)][0])
        raise ValueError(
            f"{kind} of {bad} ns is outside the message's int32 seconds range "
            f"[{_INT32_MIN}, {_INT32_MAX}] s"
        )
    return sec.astype(np.int32), nanosec.astype(np.uint32)


def ns_to_seconds(ns: int) -> float:
    """Integer nanoseconds -> the nearest float seconds (s)."""
    return float(Fraction(int(ns), NS_PER_S))


def _split(ns: int, kind: str):
    sec, nanosec = divmod(int(ns), NS_PER_S)
    if not _INT32_MIN <= sec <= _INT32_MAX:
        raise ValueError(
            f"{kind} of {ns} ns is outside the message's int32 seconds range "
            f"[{_INT32_MIN}, {_INT32_MAX}] s"
        )
    return sec, nanosec


def duration_from_ns(ns: int) -> Duration:
    """Integer nanoseconds -> builtin_interfaces/Duration (exact)."""
    sec, nanosec = _split(ns, "duration")
    return Duration(sec=sec, nanosec=nanosec)


def duration_to_ns(msg: Duration) -> int:
    """builtin_interfaces/Duration -> integer nanoseconds (exact)."""
    return int(msg.sec) * NS_PER_S + int(msg.nanosec)


def duration_from_seconds(seconds: float) -> Duration:
    """Float seconds (s) -> Duration, rounded to the nearest nanosecond."""
    return duration_from_ns(seconds_to_ns(seconds))


def duration_to_seconds(msg: Duration) -> float:
    """Duration -> float seconds (s), the float nearest to the exact value."""
    return ns_to_seconds(duration_to_ns(msg))


def time_from_ns(ns: int) -> Time:
    """Integer nanoseconds since the epoch -> builtin_interfaces/Time (exact); ns >= 0."""
    if int(ns) < 0:
        raise ValueError(f"a Time stamp must be >= 0 ns since the epoch, got {ns}")
    sec, nanosec = _split(ns, "time")
    return Time(sec=sec, nanosec=nanosec)


def time_to_ns(msg: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds since the epoch (exact)."""
    return int(msg.sec) * NS_PER_S + int(msg.nanosec)


def time_from_seconds(seconds: float) -> Time:
    """Float seconds since the epoch (s) -> Time, rounded to the nearest nanosecond."""
    return time_from_ns(seconds_to_ns(seconds))


def time_to_seconds(msg: Time) -> float:
    """Time -> float seconds since the epoch (s), the float nearest to the exact value."""
    return ns_to_seconds(time_to_ns(msg))
