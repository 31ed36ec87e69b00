"""Following a winch profile: validation, sampling, and the replace/stop/release logic.

Semantics (those of ros2_control's joint_trajectory_controller where they apply;
see docs/winch_sim.md):

* Sampling: the desired tether length and reel rate are the cubic Hermite
  interpolant of the samples' (position, velocity); the reel acceleration
  (feedforward only) and the tension (effort) are interpolated linearly. Before
  the first sample the first is held; after the last (release) the winch holds.
  Linear effort turns the tension step at a switch into a ramp over the grid
  interval before the switch (at most 1 / profile_rate s).
  The last sample's velocity may be nonzero (ros2_control's
  ``allow_nonzero_velocity_at_trajectory_end``): the payload is released there.
* A profile is a mission: the payload is ejected at its first sample (t = 0,
  tether length 0) and released at its last.
* A new valid profile replaces the executing one at once. A payload in flight is
  released (cut) where it is, reported with the reason ``replaced``, and a fresh
  payload is ejected on the new profile's time base.
* An empty profile (no points) or a one-point profile (the ROS "hold" trajectory)
  stops: the payload in flight, if any, is released where it is (reason
  ``stopped``), the drum brakes to rest and holds with zero tension.
* A profile with bad data is rejected with a reason and changes nothing.

This module is part of the numeric core: numpy/scipy only, no ROS.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .errors import InvalidProblem, ProfileRejected
from .orbit import ReferenceOrbit
from .problem import RANGES, STAMP_MAX_S
from .schema import json_key
from .winch_dynamics import (
    HOLD,
    MODE_FOLLOW,
    MODE_TENSION,
    Reference,
    ReleaseState,
    WinchParameters,
    WinchSimulation,
)
from .winch_profile import MAX_PROFILE_POINTS, WinchProfile

EJECTION_LENGTH_TOLERANCE = 1e-3
"""Largest tether length (m) accepted at the first sample (the ejection, length 0)."""


MAX_FOLLOWED_POINTS = 5 * MAX_PROFILE_POINTS
"""Largest profile the follower takes (points): five times the planner's own cap
(:data:`tether_planner.winch_profile.MAX_PROFILE_POINTS`, 20000), so any planner profile
fits with room for a finer one made by hand, while intake and validation stay in the
tens of milliseconds."""

FD_ACCEL_FACTOR = 2.0
"""Velocity check (dimensionless): over each interval the mean velocity implied by the
positions, (p[i+1] - p[i]) / h, may differ from the trapezoid mean of the velocities by
at most ``FD_ACCEL_FACTOR * h * max(|a[i]|, |a[i+1]|)`` plus :data:`FD_RTOL` and
:data:`FD_ATOL`. A C^2 motion with |p''| <= A has an error of at most A h / 4; measured on
planner profiles (T_f 10 s to 24 h, 0.001 to 100 Hz, 1 to 4 tension arcs, both models) at
most 0.81 h A, in an under-sampled plan whose payload circles the orbiter within one sample."""
FD_RTOL = 1e-6
"""Relative part of the velocity check's tolerance, of max(|v[i]|, |v[i+1]|) (dimensionless)."""
FD_ATOL = 1e-6
"""Absolute part of the velocity check's tolerance (m/s)."""
KINEMATIC_FACTOR = 2.0
"""Safety factor on the kinematic bounds of :func:`check_kinematics` (dimensionless); the
largest ratio measured on planner profiles is 0.98 (accelerations) and 1.0 (speed, a
plan that never reels in)."""


def validate_profile(profile: WinchProfile, params: WinchParameters = None) -> WinchProfile:
    """Check what the follower needs beyond :class:`WinchProfile`'s own checks.

    WinchProfile already guarantees finite samples of equal length and strictly
    increasing times. The follower further needs at least two samples and at most
    :data:`MAX_FOLLOWED_POINTS`, the first at t = 0 s with tether length 0 m (the
    ejection), and tension >= 0 N. With ``params`` (the winch's), also: tension at
    most ``params.max_tension``, tether lengths in [0, ``params.tether_capacity``],
    and velocities consistent with the positions (:data:`FD_ACCEL_FACTOR`).

    Raises
    ------
    ProfileRejected
        Naming the offending point (``points[i]``), the value and the valid range.
    """
    n = profile.times.size
    if n < 2:
        raise ProfileRejected(f"a profile to follow needs at least 2 points, got {n}")
    check_profile_size(n)
    if profile.times[0] != 0.0:
        raise ProfileRejected(
            f"points[0].time_from_start must be 0 s (the ejection), got {profile.times[0]!r}"
        )
    if abs(profile.tether_length[0]) > EJECTION_LENGTH_TOLERANCE:
        raise ProfileRejected(
            f"points[0].positions must be the tether length at ejection, 0 m "
            f"(within {EJECTION_LENGTH_TOLERANCE} m), got {profile.tether_length[0]!r}"
        )
    negative = np.flatnonzero(~(profile.tension >= 0.0))
    if negative.size:
        i = int(negative[0])
        raise ProfileRejected(
            f"points[{i}].effort (tension) must be >= 0 N, got {float(profile.tension[i])!r}"
        )
    if params is not None:
        _check_within(
            "effort (tension)",
            profile.tension,
            0.0,
            params.max_tension,
            "N",
            " (motor_torque_limit / drum_radius)",
        )
        _check_within(
            "positions (tether length)",
            profile.tether_length,
            -EJECTION_LENGTH_TOLERANCE,
            params.tether_capacity,
            "m",
            " (tether_capacity)",
        )
        _check_velocities(profile)
    return profile


def check_profile_size(points: int) -> None:
    """Reject a profile of more than :data:`MAX_FOLLOWED_POINTS` points (before parsing it)."""
    if points > MAX_FOLLOWED_POINTS:
        raise ProfileRejected(
            f"the profile has {points} points, more than the {MAX_FOLLOWED_POINTS} this winch "
            f"follows (5 x the planner's cap of {MAX_PROFILE_POINTS})"
        )


def _check_within(
    what: str, values: np.ndarray, low: float, high: float, unit: str, why: str = ""
) -> None:
    bad = np.flatnonzero((values < low) | (values > high))
    if bad.size:
        i = int(bad[0])
        raise ProfileRejected(
            f"points[{i}].{what} must be in [{low:g}, {high:g}] {unit}{why}, "
            f"got {float(values[i])!r}"
        )


def _check_velocities(profile: WinchProfile) -> None:
    """Finite-difference check of the velocities against the positions; :data:`FD_ACCEL_FACTOR`."""
    t, p, v, a = profile.times, profile.tether_length, profile.cable_rate, profile.cable_accel
    h = np.diff(t)
    implied = np.diff(p) / h
    mean = 0.5 * (v[1:] + v[:-1])
    speed = np.maximum(np.abs(v[1:]), np.abs(v[:-1]))
    tolerance = (
        FD_ACCEL_FACTOR * h * np.maximum(np.abs(a[1:]), np.abs(a[:-1])) + FD_RTOL * speed + FD_ATOL
    )
    error = np.abs(implied - mean)
    bad = np.flatnonzero(~(error <= tolerance))  # also catches an overflow to inf or NaN
    if bad.size:
        i = int(bad[0])
        raise ProfileRejected(
            f"points[{i}] and points[{i + 1}]: velocities {float(v[i])!r}, {float(v[i + 1])!r} "
            "m/s are "
            f"inconsistent with positions {float(p[i])!r}, {float(p[i + 1])!r} m over "
            f"{float(h[i])!r} s "
            f"(mean rate {float(implied[i])!r} m/s, error "
            f"{error[i]:.6g} m/s, tolerance {tolerance[i]:.6g} m/s = {FD_ACCEL_FACTOR:g} h max|a| "
            "+ "
            f"{FD_RTOL:g} max|v| + {FD_ATOL:g})"
        )


def speed_bound(profile: WinchProfile, v0: float, omega: float, reduced_mass: float) -> float:
    """Upper bound V (m/s) on the payload's speed relative to the orbiter over the profile.

    Hill's frame (Eq. 3): the Coriolis force does no work and the gravity gradient's
    potential is -3/2 Omega^2 rho^2, so |v|^2 <= v0^2 + 3 Omega^2 r_max^2 + 2 W, W the
    work of the tether per unit mass, at most the sum of (T / M) h max(|r_dot|) over the
    intervals.
    """
    h = np.diff(profile.times)
    rate = np.maximum(np.abs(profile.cable_rate[1:]), np.abs(profile.cable_rate[:-1]))
    work = float(np.sum(profile.tension[:-1] / reduced_mass * h * rate))
    r_max = float(np.max(profile.tether_length))
    return math.sqrt(v0**2 + 3.0 * omega**2 * r_max**2 + 2.0 * work)


def check_kinematics(profile: WinchProfile, v0: float, omega: float, reduced_mass: float) -> None:
    """Reject velocities and accelerations no payload on this tether could have.

    With V = :func:`speed_bound`, at each point |r_dot| <= V and, from
    r_ddot = (|v|^2 - r_dot^2) / r + r_hat . a (a = tension / M + gravity gradient +
    Coriolis), -T / M - 4 Omega^2 r <= r_ddot <= V^2 / r + T / M + 3 Omega^2 r + 2 Omega V,
    the upper bounds widened by :data:`KINEMATIC_FACTOR`. (The accelerations cannot be
    checked against finite differences of the velocities: near a close pass r_ddot
    legitimately spikes between samples.)

    Raises
    ------
    ProfileRejected
        Naming the point, the value and the bound.
    """
    bound = speed_bound(profile, v0, omega, reduced_mass)
    r, v, a = profile.tether_length, profile.cable_rate, profile.cable_accel
    tau = profile.tension / reduced_mass
    _check_within(
        "velocities",
        np.abs(v),
        0.0,
        KINEMATIC_FACTOR * bound,
        "m/s (absolute value)",
        f" ({KINEMATIC_FACTOR:g} x the speed bound {bound:.6g} m/s of v0, the tether's work and "
        "the "
        "gravity gradient)",
    )
    r_pos = np.maximum(r, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        centripetal = np.where(r_pos > 0.0, bound**2 / r_pos, 0.0)
    upper = KINEMATIC_FACTOR * (centripetal + tau + 3.0 * omega**2 * r_pos + 2.0 * omega * bound)
    lower = -(1.0 + FD_RTOL) * (tau + 4.0 * omega**2 * r_pos) - FD_ATOL
    bad = np.flatnonzero(~((a >= lower) & (a <= upper)))
    if bad.size:
        i = int(bad[0])
        raise ProfileRejected(
            f"points[{i}].accelerations must be in [{lower[i]:.6g}, {upper[i]:.6g}] m/s^2 "
            f"at tether length {float(r[i])!r} m (kinematic bound), got {float(a[i])!r}"
        )


def check_not_ended(start_time: float, duration: float, now: float, time_scale: float) -> None:
    """Reject a profile whose end (start + duration / time_scale) is before ``now``.

    Parameters
    ----------
    start_time : float
        Wall (node clock) time of the ejection (s since the epoch).
    duration : float
        Profile duration in simulated time (s).
    now : float
        Current node clock time (s since the epoch).
    time_scale : float
        Simulated seconds per clock second.
    """
    end = start_time + duration / time_scale
    if end < now:
        raise ProfileRejected(
            f"the profile ended in the past: it starts at header.stamp {start_time:.9f} s and "
            f"ends at {end:.9f} s (duration {duration:g} s at time scale {time_scale:g}), "
            f"now is {now:.9f} s"
        )


LATE_START_GRACE = 1.0
"""A profile whose ejection (header.stamp) is more than this many clock seconds in the
past when it arrives is refused: this winch was not following at ejection."""


def check_not_published_before_start(
    published_ns: int, started_ns: int, grace: float = LATE_START_GRACE
) -> None:
    """Reject a start-on-receipt plan (header.stamp 0) published before this winch started.

    Such a plan is a latched one from before a restart: its payload was ejected (by
    the winch that was running then) and flying it again would report a flight and a
    release that never happened.

    Parameters
    ----------
    published_ns : int
        When the planner published the plan (ns since the epoch); 0 = unknown, accepted.
    started_ns : int
        When this winch started (ns since the epoch).
    grace : float
        Accepted clock difference (s).
    """
    if published_ns and published_ns < started_ns - int(grace * 1e9):
        raise ProfileRejected(
            f"the plan was published {(started_ns - published_ns) / 1e9:.3f} s before this winch "
            "started: its payload was ejected by the winch running then, so this one does not fly "
            "it and its release is not executed; plan again to fly"
        )


def check_not_started_late(start_time: float, now: float, grace: float = LATE_START_GRACE) -> None:
    """Reject a profile whose ejection is already past by more than ``grace`` (s).

    A winch that was not running at ejection (for instance restarted mid-profile) did
    not eject the payload; catching the profile up in simulation would report a flight,
    and a release, that never happened.

    Parameters
    ----------
    start_time : float
        Wall (node clock) time of the ejection (s since the epoch).
    now : float
        Current node clock time (s since the epoch).
    grace : float
        Accepted delivery delay (s).
    """
    if now - start_time > grace:
        raise ProfileRejected(
            f"the profile's ejection at header.stamp {start_time:.9f} s was "
            f"{now - start_time:.3f} s "
            f"ago (more than {grace:g} s): this winch did not eject the payload, so it does not "
            "fly "
            "this profile and its release is not executed; plan again with a future ejection_time"
        )


@dataclass(frozen=True)
class Sample:
    """Desired winch state at one instant.

    Attributes
    ----------
    position : float
        Tether length (m).
    velocity : float
        Reel rate (m/s), positive paying out.
    acceleration : float
        Reel acceleration (m/s^2).
    effort : float
        Tension (N).
    after_end : bool
        The instant is at or after the last sample (release).
    """

    position: float
    velocity: float
    acceleration: float
    effort: float
    after_end: bool


def sample(profile: WinchProfile, t: float) -> Sample:
    """The profile's desired state at plan time t (s); see the module docstring."""
    times = profile.times
    if t >= times[-1]:
        return Sample(float(profile.tether_length[-1]), 0.0, 0.0, float(profile.tension[-1]), True)
    # WinchProfile.setpoint is the cubic Hermite interpolant of (position, velocity).
    position, velocity, _ = profile.setpoint(t)
    acceleration = np.interp(t, times, profile.cable_accel)
    effort = np.interp(t, times, profile.tension)
    return Sample(float(position), float(velocity), float(acceleration), float(effort), False)


def reference(profile: WinchProfile, t: float) -> Reference:
    """The controller's reference at plan time t (s).

    Tension arc, free arc, or hold after the end.
    """
    sp = sample(profile, t)
    if sp.after_end:
        return HOLD
    mode = MODE_TENSION if sp.effort > 0.0 else MODE_FOLLOW
    return Reference(sp.position, sp.velocity, sp.acceleration, sp.effort, mode)


# ---- missions -----------------------------------------------------------------------------------

STATUS_IDLE = "idle"
STATUS_FLYING = "flying"
STATUS_RELEASED = "released"
STATUS_STOPPED = "stopped"

REASON_END = "end"
REASON_REPLACED = "replaced"
REASON_STOPPED = "stopped"
REASON_TOLERANCE = "trajectory_tolerance"

MATCH_RTOL = 1e-9
"""Relative tolerance of the profile/report fingerprint comparison (dimensionless)."""

#: Documented ranges of the plan report's keys the winch uses (docs/winch_sim.md): the
#: planner's parameter ranges where a key is one (docs/interfaces.md), physical bounds
#: otherwise. A report outside them is rejected, naming the key.
REPORT_RANGES = {
    "v0_m_s": RANGES["v0"],
    "theta0_rad": (-2.0 * math.pi, 2.0 * math.pi),  # an angle: at most one turn either way
    "reduced_mass_kg": (5e-4, 1e7),  # M of masses in the planner's ranges
    "orbit_period_s": RANGES["orbit_period"],
    "t_final_s": RANGES["t_final"],
    "tau_max_m_s2": RANGES["tau_max"],
    "delta_e_j_kg": (-1e12, 1e12),  # |Delta E| <= 1e12 J/kg: a 1.4e6 m/s speed change
    "delta_e_exact_j_kg": (-1e12, 1e12),
    "release_speed_m_s": (0.0, 1e7),
    "max_reel_in_speed_m_s": (0.0, 1e7),
    "release_separation_m": (0.0, 1e10),  # the largest tether_capacity
}
PUBLISHED_TIME_MAX_NS = STAMP_MAX_S * 1_000_000_000
"""Latest ``published_time_ns`` (the int32 seconds of builtin_interfaces/Time)."""


@dataclass(frozen=True)
class PlannedValues:
    """What the plan report says about a plan (the keys of docs/interfaces.md).

    Attributes
    ----------
    plan_id : str
    v0 : float
        Ejection speed (m/s), key ``v0_m_s``.
    theta0 : float
        Ejection angle (rad), key ``theta0_rad``.
    reduced_mass : float
        Reduced mass M (kg), key ``reduced_mass_kg``.
    orbit_period : float
        Reference orbit period (s), key ``orbit_period_s``.
    t_final : float
        Release time (s), key ``t_final_s``.
    delta_e, delta_e_exact : float
        Planned Delta E, Eq. 25 and exact (J/kg).
    release_speed : float
        Planned release speed (m/s).
    max_reel_in_speed : float
        Planned peak reel-in speed (m/s).
    release_separation : float
        Planned separation at release (m).
    published_time_ns : int
        When the planner published the plan (node clock, ns since the epoch), key
        ``published_time_ns``; 0 when the report does not say.
    tau_max : float
        Tether acceleration on the tension arcs (m/s^2), key ``tau_max_m_s2``; NaN
        (not checked) only for values built by hand.
    """

    plan_id: str
    v0: float
    theta0: float
    reduced_mass: float
    orbit_period: float
    t_final: float
    delta_e: float
    delta_e_exact: float
    release_speed: float
    max_reel_in_speed: float
    release_separation: float
    published_time_ns: int = 0
    tau_max: float = math.nan

    _KEYS: ClassVar[dict] = {
        attr: json_key(attr)
        for attr in (
            "v0",
            "theta0",
            "reduced_mass",
            "orbit_period",
            "t_final",
            "delta_e",
            "delta_e_exact",
            "release_speed",
            "max_reel_in_speed",
            "release_separation",
            "tau_max",
        )
    }
    """The report keys read (tether_planner.schema): attribute -> key."""

    @classmethod
    def from_report(cls, values: dict) -> PlannedValues:
        """From the decoded plan report key/values.

        Raises
        ------
        ProfileRejected (a ValueError)
            Naming a missing, non-numeric, non-finite or out-of-range key
            (:data:`REPORT_RANGES`), with its value and range.
        """
        plan_id = values.get("plan_id", "")
        # A bad report is refused like every other invalid input (not a TypeError).
        if not isinstance(plan_id, str):
            raise ProfileRejected(f"plan report key 'plan_id' must be a string, got {plan_id!r}")
        out = {"plan_id": plan_id}
        for attr, key in cls._KEYS.items():
            low, high = REPORT_RANGES[key]
            value = values.get(key)
            if (
                isinstance(value, bool)
                or not isinstance(value, (int, float))
                or not math.isfinite(value)
            ):
                raise ProfileRejected(
                    f"plan report key {key!r} must be a finite number in [{low:g}, {high:g}], "
                    f"got {value!r}"
                )
            if not low <= value <= high:
                raise ProfileRejected(
                    f"plan report key {key!r} must be in [{low:g}, {high:g}], got {value!r}"
                )
            out[attr] = float(value)
        published = values.get("published_time_ns", 0)
        if (
            isinstance(published, bool)
            or not isinstance(published, int)
            or not (0 <= published <= PUBLISHED_TIME_MAX_NS)
        ):
            raise ProfileRejected(
                f"plan report key 'published_time_ns' must be an integer in [0, "
                f"{PUBLISHED_TIME_MAX_NS}] ns since the epoch, got {published!r}"
            )
        out["published_time_ns"] = published
        return cls(**out)

    def mismatch(self, profile: WinchProfile) -> str:
        """Why ``profile`` is not this plan's ('' when it is).

        The fingerprint (duration = ``t_final_s``, first velocity = ``v0_m_s``, last
        position = ``release_separation_m``, within :data:`MATCH_RTOL`), every nonzero
        effort = ``reduced_mass_kg`` x ``tau_max_m_s2``, and the profile's velocities and
        accelerations within the kinematic bounds of the report's v0, orbit and mass
        (:func:`check_kinematics`); the planned peak reel-in and release speeds within
        those bounds too.
        """

        def close(a, b):
            return abs(a - b) <= MATCH_RTOL * max(1.0, abs(a), abs(b))

        for key, planned, actual, what in (
            (
                "t_final_s",
                self.t_final,
                profile.duration,
                "the profile's duration (last time_from_start)",
            ),
            (
                "v0_m_s",
                self.v0,
                float(profile.cable_rate[0]),
                "the profile's ejection rate points[0].velocities",
            ),
            (
                "release_separation_m",
                self.release_separation,
                float(profile.tether_length[-1]),
                "the profile's release length (last positions)",
            ),
        ):
            if not close(planned, actual):
                return f"plan report {key} {planned!r} does not match {what} {actual!r}"
        if math.isfinite(self.tau_max):
            tension = self.reduced_mass * self.tau_max
            off = np.flatnonzero(
                (profile.tension != 0.0)
                & ~(np.abs(profile.tension - tension) <= MATCH_RTOL * tension)
            )
            if off.size:
                i = int(off[0])
                return (
                    f"points[{i}].effort {float(profile.tension[i])!r} N is neither 0 nor the "
                    "plan report's tension "
                    f"reduced_mass_kg x tau_max_m_s2 = {tension!r} N"
                )
        omega = 2.0 * math.pi / self.orbit_period
        try:
            check_kinematics(profile, self.v0, omega, self.reduced_mass)
        except ProfileRejected as exc:
            return str(exc)
        bound = KINEMATIC_FACTOR * speed_bound(profile, self.v0, omega, self.reduced_mass)
        r_max = float(np.max(profile.tether_length))
        for key, value, limit in (
            ("max_reel_in_speed_m_s", self.max_reel_in_speed, bound),
            ("release_speed_m_s", self.release_speed, bound + omega * r_max),
        ):
            if value > limit:
                return (
                    f"plan report {key} {value!r} exceeds {limit:.6g} m/s, what the profile "
                    "allows "
                    f"({KINEMATIC_FACTOR:g} x its speed bound)"
                )
        return ""

    def matches(self, profile: WinchProfile) -> bool:
        """Whether ``profile`` is this plan's (:meth:`mismatch` is empty)."""
        return not self.mismatch(profile)


@dataclass(frozen=True)
class TrackingSummary:
    """Tracking statistics over a flight (ejection to the cut).

    Attributes
    ----------
    duration : float
        Time covered (s).
    tension_error_rms, tension_error_max : float
        RMS (time-weighted) and largest |T - T_ref| (N).
    reel_speed_error_rms, reel_speed_error_max : float
        RMS and largest |L_dot - v_ref| (m/s).
    length_error_max : float
        Largest |L - L_ref| (m).
    time_at_torque_limit, time_at_speed_limit, time_at_motor_limit : float
        Time with the motor torque clipped by the torque limit, by the speed
        limit, by either (s).
    peak_reel_in_speed : float
        Largest -L_dot (m/s); 0 when it never reels in.
    """

    duration: float = 0.0
    tension_error_rms: float = 0.0
    tension_error_max: float = 0.0
    reel_speed_error_rms: float = 0.0
    reel_speed_error_max: float = 0.0
    length_error_max: float = 0.0
    time_at_torque_limit: float = 0.0
    time_at_speed_limit: float = 0.0
    time_at_motor_limit: float = 0.0
    peak_reel_in_speed: float = 0.0


class TrackingStats:
    """Accumulates :class:`TrackingSummary` from the samples of integration chunks."""

    def __init__(self):
        self._t_last = 0.0
        self._sums = np.zeros(2)
        self._summary = TrackingSummary()

    def add(self, chunk, profile: WinchProfile) -> None:
        """Add a chunk's samples strictly before the profile's end (not the release instant)."""
        sel = chunk.times < profile.duration
        if not np.any(sel):
            return
        t = chunk.times[sel]
        dt = np.diff(np.concatenate([[self._t_last], t]))
        refs = [sample(profile, ti) for ti in t]
        e_tension = np.abs(chunk.tension[sel] - np.array([s.effort for s in refs]))
        e_speed = np.abs(chunk.length_rate[sel] - np.array([s.velocity for s in refs]))
        e_length = np.abs(chunk.length[sel] - np.array([s.position for s in refs]))
        torque, speed = chunk.torque_limited[sel], chunk.speed_limited[sel]
        self._t_last = float(t[-1])
        self._sums += [np.dot(e_tension**2, dt), np.dot(e_speed**2, dt)]
        old = self._summary
        span = self._t_last
        self._summary = TrackingSummary(
            duration=span,
            tension_error_rms=math.sqrt(self._sums[0] / span) if span > 0 else 0.0,
            tension_error_max=max(old.tension_error_max, float(e_tension.max())),
            reel_speed_error_rms=math.sqrt(self._sums[1] / span) if span > 0 else 0.0,
            reel_speed_error_max=max(old.reel_speed_error_max, float(e_speed.max())),
            length_error_max=max(old.length_error_max, float(e_length.max())),
            time_at_torque_limit=old.time_at_torque_limit + float(np.dot(torque, dt)),
            time_at_speed_limit=old.time_at_speed_limit + float(np.dot(speed, dt)),
            time_at_motor_limit=old.time_at_motor_limit + float(np.dot(torque | speed, dt)),
            peak_reel_in_speed=max(
                old.peak_reel_in_speed, float(np.max(-chunk.length_rate[sel])), 0.0
            ),
        )

    @property
    def summary(self) -> TrackingSummary:
        """The tracking summary so far (errors, time at the motor limits, peaks)."""
        return self._summary


TOLERANCE_RANGE = (0.0, 1e9)
"""Accepted tracking tolerances (m); also the winch_sim parameters' range."""


@dataclass(frozen=True)
class Tolerances:
    """Tracking tolerances (ros2_control's ``constraints.<joint>.trajectory`` / ``.goal``).

    0 = not enforced.

    Attributes
    ----------
    trajectory : float
        Largest |L - L_ref| (m) during the flight; a violation stops the flight
        (the payload is released where it is and the drum holds).
    goal : float
        Largest |L - L_ref| (m) at release; a violation is flagged and logged.
    """

    trajectory: float = 0.0
    goal: float = 0.0

    def __post_init__(self):
        for name in ("trajectory", "goal"):
            value = getattr(self, name)
            low, high = TOLERANCE_RANGE
            if not (math.isfinite(value) and low <= value <= high):
                raise InvalidProblem(
                    f"tolerance {name} must be in [{low:g}, {high:g}] m (0 = not enforced), "
                    f"got {value!r}"
                )


@dataclass(frozen=True)
class FlightReport:
    """The follower's status and one flight's tracking and release results.

    Attributes
    ----------
    status : str
        idle, flying, released or stopped.
    plan_id : str
        The flight's plan ('' before any).
    plan_time : float
        Simulation time since the flight's ejection (s).
    duration : float
        The flight's profile duration, ejection to release (s).
    planned : PlannedValues or None
    tracking : TrackingSummary
    release : ReleaseState or None
        The payload at the cut, once released.
    release_reason : str
        end (the profile's release), replaced, stopped, trajectory_tolerance; '' before.
    goal_violated : bool
        The goal tolerance was exceeded at release.
    """

    status: str
    plan_id: str = ""
    plan_time: float = 0.0
    duration: float = 0.0
    planned: PlannedValues = None
    tracking: TrackingSummary = TrackingSummary()
    release: ReleaseState = None
    release_reason: str = ""
    goal_violated: bool = False

    @property
    def release_executed(self) -> bool:
        """The payload was released at the profile's end, as planned."""
        return self.release_reason == REASON_END

    def to_dict(self) -> dict:
        """JSON-ready values with SI unit suffixes (the ``~/tracking`` key/values).

        NaN becomes None.
        """

        def num(v):
            return float(v) if v is not None and math.isfinite(v) else None

        tr = self.tracking
        out = {
            "status": self.status,
            "plan_id": self.plan_id,
            "plan_time_s": num(self.plan_time),
            "duration_s": num(self.duration),
            "tension_error_rms_n": num(tr.tension_error_rms),
            "tension_error_max_n": num(tr.tension_error_max),
            "reel_speed_error_rms_m_s": num(tr.reel_speed_error_rms),
            "reel_speed_error_max_m_s": num(tr.reel_speed_error_max),
            "length_error_max_m": num(tr.length_error_max),
            "time_at_torque_limit_s": num(tr.time_at_torque_limit),
            "time_at_speed_limit_s": num(tr.time_at_speed_limit),
            "time_at_motor_limit_s": num(tr.time_at_motor_limit),
            "achieved_peak_reel_in_speed_m_s": num(tr.peak_reel_in_speed),
            "release_executed": self.release_executed,
            "release_reason": self.release_reason,
            "goal_violated": self.goal_violated,
        }
        if self.planned is not None:
            p = self.planned
            out.update(
                {
                    "planned_delta_e_j_kg": num(p.delta_e),
                    "planned_delta_e_exact_j_kg": num(p.delta_e_exact),
                    "planned_release_speed_m_s": num(p.release_speed),
                    "planned_peak_reel_in_speed_m_s": num(p.max_reel_in_speed),
                    "planned_release_separation_m": num(p.release_separation),
                }
            )
        if self.release is not None:
            r = self.release
            out.update(
                {
                    "release_time_s": num(r.time),
                    "release_state": [num(v) for v in r.state],
                    "achieved_delta_e_j_kg": num(r.delta_e),
                    "achieved_delta_e_exact_j_kg": num(r.delta_e_exact),
                    "achieved_release_speed_m_s": num(r.release_speed),
                    "achieved_release_separation_m": num(r.separation),
                    "achieved_release_cable_rate_m_s": num(r.cable_rate),
                }
            )
        return out


class Follower:
    """Executes winch profiles on the truth model (see the module docstring for the semantics).

    Parameters
    ----------
    params : WinchParameters
    chunk : float
        Integration chunk (s of simulation time), the simulated time of one update.
    tolerances : Tolerances
    method : str
        ``solve_ivp`` method of the truth model.
    """

    def __init__(
        self,
        params: WinchParameters,
        chunk: float,
        tolerances: Tolerances = Tolerances(),
        method: str = "Radau",
    ):
        if not (math.isfinite(chunk) and chunk > 0.0):
            raise ValueError(f"chunk must be a finite time > 0 s, got {chunk!r}")
        self.params = params
        self.chunk = float(chunk)
        self.tolerances = tolerances
        self.method = method
        self.sim = None
        self.profile = None
        self.planned = None
        self.stats = TrackingStats()
        self.status = STATUS_IDLE
        self._release = None
        self._reason = ""
        self._goal_violated = False

    # -- lifecycle --

    def start(self, profile: WinchProfile, planned: PlannedValues):
        """Eject a payload for ``profile`` (already validated).

        Returns the replaced flight's report or None.
        """
        replaced = self._cut(REASON_REPLACED) if self.status == STATUS_FLYING else None
        self.profile = profile
        self.planned = planned
        self.sim = WinchSimulation(
            self.params,
            ReferenceOrbit.from_period(planned.orbit_period),
            planned.reduced_mass,
            method=self.method,
        )
        self.sim.eject(planned.v0, planned.theta0)
        self.stats = TrackingStats()
        self._release, self._reason, self._goal_violated = None, "", False
        self.status = STATUS_FLYING
        return replaced

    def stop(self):
        """Stop: release a payload in flight where it is; the drum brakes and holds.

        Returns the report.
        """
        if self.status == STATUS_FLYING:
            return self._cut(REASON_STOPPED)
        return self.report()

    def _cut(self, reason: str) -> FlightReport:
        self._release = self.sim.release()
        self._reason = reason
        self.status = STATUS_RELEASED if reason == REASON_END else STATUS_STOPPED
        return self.report()

    # -- simulation --

    def advance_to(self, t: float, budget: float = math.inf) -> list:
        """Integrate up to simulation time t (s) in chunks of at most ``chunk``.

        Returns the chunks integrated (for joint states and plots); releases the
        payload at the profile's end, and stops the flight on a trajectory
        tolerance violation (checked at each chunk's end, like a controller update).
        ``budget`` (s of wall time) ends a catch-up early, after the chunk that
        exceeds it, so a caller holding a lock hands it over between updates (the
        rest is integrated on the next call).
        """
        chunks = []
        if self.sim is None:
            return chunks
        deadline = time.monotonic() + budget
        while self.sim.t < t - 1e-12 and (not chunks or time.monotonic() < deadline):
            end = min(self.sim.t + self.chunk, t)
            flying = self.status == STATUS_FLYING
            if flying:
                end = min(end, self.profile.duration)
            profile = self.profile
            chunk = self.sim.advance(end, lambda s, profile=profile: reference(profile, s))
            chunks.append(chunk)
            if not flying:
                continue
            self.stats.add(chunk, profile)
            limit = self.tolerances.trajectory
            if limit > 0.0 and self.stats.summary.length_error_max > limit:
                self._cut(REASON_TOLERANCE)
            elif self.sim.t >= profile.duration:
                goal = self.tolerances.goal
                error = abs(self.sim.y[4] - profile.tether_length[-1])
                self._goal_violated = goal > 0.0 and error > goal
                self._cut(REASON_END)
        return chunks

    def measured(self) -> tuple:
        """(tether paid out m, reel rate m/s, tension N) now; before any flight (0, 0, 0)."""
        if self.sim is None:
            return 0.0, 0.0, 0.0
        return float(self.sim.y[4]), float(self.sim.y[5]), float(self.sim.tension())

    def report(self) -> FlightReport:
        """The current :class:`FlightReport`."""
        # After the cut the drum keeps being simulated (braking, holding): the flight's
        # plan time is the cut's, not the simulation's.
        if self._release is not None:
            plan_time = self._release.time
        else:
            plan_time = self.sim.t if self.sim else 0.0
        return FlightReport(
            status=self.status,
            plan_id=self.planned.plan_id if self.planned else "",
            plan_time=plan_time,
            duration=self.profile.duration if self.profile is not None else 0.0,
            planned=self.planned,
            tracking=self.stats.summary,
            release=self._release,
            release_reason=self._reason,
            goal_violated=self._goal_violated,
        )
