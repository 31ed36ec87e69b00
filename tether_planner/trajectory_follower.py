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
from dataclasses import dataclass

import numpy as np

from .orbit import ReferenceOrbit
from .winch_dynamics import HOLD, MODE_FOLLOW, MODE_TENSION, Reference, ReleaseState, WinchParameters, WinchSimulation
from .winch_profile import WinchProfile

EJECTION_LENGTH_TOLERANCE = 1e-3
"""Largest tether length (m) accepted at the first sample (the ejection, length 0)."""


class ProfileRejected(ValueError):
    """A winch profile the follower refuses; the message is the logged reason."""


def validate_profile(profile: WinchProfile) -> WinchProfile:
    """Check what the follower needs beyond :class:`WinchProfile`'s own checks.

    WinchProfile already guarantees finite samples of equal length and strictly
    increasing times. The follower further needs at least two samples, the first
    at t = 0 s with tether length 0 m (the ejection), and tension >= 0 N.

    Raises
    ------
    ProfileRejected
        Naming the offending sample and value.
    """
    if profile.times.size < 2:
        raise ProfileRejected(f"a profile to follow needs at least 2 points, got {profile.times.size}")
    if profile.times[0] != 0.0:
        raise ProfileRejected(f"points[0].time_from_start must be 0 s (the ejection), got {profile.times[0]!r}")
    if abs(profile.tether_length[0]) > EJECTION_LENGTH_TOLERANCE:
        raise ProfileRejected(f"points[0].positions must be the tether length at ejection, 0 m "
                              f"(within {EJECTION_LENGTH_TOLERANCE} m), got {profile.tether_length[0]!r}")
    negative = np.flatnonzero(profile.tension < 0.0)
    if negative.size:
        i = int(negative[0])
        raise ProfileRejected(f"points[{i}].effort (tension) must be >= 0 N, got {profile.tension[i]!r}")
    return profile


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
        raise ProfileRejected(f"the profile ended in the past: it starts at header.stamp {start_time:.9f} s and "
                              f"ends at {end:.9f} s (duration {duration:g} s at time scale {time_scale:g}), "
                              f"now is {now:.9f} s")


LATE_START_GRACE = 1.0
"""A profile whose ejection (header.stamp) is more than this many clock seconds in the
past when it arrives is refused: this winch was not following at ejection."""


def check_not_published_before_start(published_ns: int, started_ns: int, grace: float = LATE_START_GRACE) -> None:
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
        raise ProfileRejected(f"the plan was published {(started_ns - published_ns) / 1e9:.3f} s before this winch "
                              "started: its payload was ejected by the winch running then, so this one does not fly "
                              "it and its release is not executed; plan again to fly")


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
        raise ProfileRejected(f"the profile's ejection at header.stamp {start_time:.9f} s was {now - start_time:.3f} s "
                              f"ago (more than {grace:g} s): this winch did not eject the payload, so it does not fly "
                              "this profile and its release is not executed; plan again with a future ejection_time")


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
    """The controller's reference at plan time t (s): tension arc, free arc, or hold after the end."""
    sp = sample(profile, t)
    if sp.after_end:
        return HOLD
    mode = MODE_TENSION if sp.effort > 0.0 else MODE_FOLLOW
    return Reference(sp.position, sp.velocity, sp.acceleration, sp.effort, mode)


# ---- missions ---------------------------------------------------------------------------------------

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

    _KEYS = {"v0": "v0_m_s", "theta0": "theta0_rad", "reduced_mass": "reduced_mass_kg",
             "orbit_period": "orbit_period_s", "t_final": "t_final_s", "delta_e": "delta_e_j_kg",
             "delta_e_exact": "delta_e_exact_j_kg", "release_speed": "release_speed_m_s",
             "max_reel_in_speed": "max_reel_in_speed_m_s", "release_separation": "release_separation_m"}

    @classmethod
    def from_report(cls, values: dict) -> "PlannedValues":
        """From the decoded plan report key/values.

        Raises
        ------
        ValueError
            Naming a missing or non-finite key.
        """
        out = {"plan_id": str(values.get("plan_id", ""))}
        for attr, key in cls._KEYS.items():
            value = values.get(key)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ValueError(f"plan report key {key!r} must be a finite number, got {value!r}")
            out[attr] = float(value)
        published = values.get("published_time_ns", 0)
        out["published_time_ns"] = published if isinstance(published, int) and not isinstance(published, bool) else 0
        return cls(**out)

    def matches(self, profile: WinchProfile) -> bool:
        """Whether ``profile`` is this plan's: same duration, ejection rate v0 and release length."""
        def close(a, b):
            return abs(a - b) <= MATCH_RTOL * max(1.0, abs(a), abs(b))
        return (close(profile.duration, self.t_final) and close(float(profile.cable_rate[0]), self.v0)
                and close(float(profile.tether_length[-1]), self.release_separation))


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
        """Add a chunk's samples strictly before the profile's end (the release instant is excluded)."""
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
            peak_reel_in_speed=max(old.peak_reel_in_speed, float(np.max(-chunk.length_rate[sel])), 0.0))

    @property
    def summary(self) -> TrackingSummary:
        return self._summary


@dataclass(frozen=True)
class Tolerances:
    """Tracking tolerances (ros2_control's ``constraints.<joint>.trajectory`` / ``.goal``); 0 = not enforced.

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
            if not (math.isfinite(value) and 0.0 <= value <= 1e9):
                raise ValueError(f"tolerance {name} must be in [0, 1e9] m (0 = not enforced), got {value!r}")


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
        """JSON-ready values with SI unit suffixes (the ``~/tracking`` key/values); NaN becomes None."""
        def num(v):
            return float(v) if v is not None and math.isfinite(v) else None
        tr = self.tracking
        out = {
            "status": self.status, "plan_id": self.plan_id, "plan_time_s": num(self.plan_time),
            "duration_s": num(self.duration),
            "tension_error_rms_n": num(tr.tension_error_rms), "tension_error_max_n": num(tr.tension_error_max),
            "reel_speed_error_rms_m_s": num(tr.reel_speed_error_rms),
            "reel_speed_error_max_m_s": num(tr.reel_speed_error_max),
            "length_error_max_m": num(tr.length_error_max),
            "time_at_torque_limit_s": num(tr.time_at_torque_limit),
            "time_at_speed_limit_s": num(tr.time_at_speed_limit),
            "time_at_motor_limit_s": num(tr.time_at_motor_limit),
            "achieved_peak_reel_in_speed_m_s": num(tr.peak_reel_in_speed),
            "release_executed": self.release_executed, "release_reason": self.release_reason,
            "goal_violated": self.goal_violated,
        }
        if self.planned is not None:
            p = self.planned
            out.update({"planned_delta_e_j_kg": num(p.delta_e), "planned_delta_e_exact_j_kg": num(p.delta_e_exact),
                        "planned_release_speed_m_s": num(p.release_speed),
                        "planned_peak_reel_in_speed_m_s": num(p.max_reel_in_speed),
                        "planned_release_separation_m": num(p.release_separation)})
        if self.release is not None:
            r = self.release
            out.update({"release_time_s": num(r.time), "release_state": [num(v) for v in r.state],
                        "achieved_delta_e_j_kg": num(r.delta_e), "achieved_delta_e_exact_j_kg": num(r.delta_e_exact),
                        "achieved_release_speed_m_s": num(r.release_speed),
                        "achieved_release_separation_m": num(r.separation),
                        "achieved_release_cable_rate_m_s": num(r.cable_rate)})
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

    def __init__(self, params: WinchParameters, chunk: float, tolerances: Tolerances = Tolerances(),
                 method: str = "Radau"):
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
        """Eject a payload for ``profile`` (already validated); returns the replaced flight's report or None."""
        replaced = self._cut(REASON_REPLACED) if self.status == STATUS_FLYING else None
        self.profile = profile
        self.planned = planned
        self.sim = WinchSimulation(self.params, ReferenceOrbit.from_period(planned.orbit_period),
                                   planned.reduced_mass, method=self.method)
        self.sim.eject(planned.v0, planned.theta0)
        self.stats = TrackingStats()
        self._release, self._reason, self._goal_violated = None, "", False
        self.status = STATUS_FLYING
        return replaced

    def stop(self):
        """Stop: release a payload in flight where it is; the drum brakes and holds. Returns the report."""
        if self.status == STATUS_FLYING:
            return self._cut(REASON_STOPPED)
        return self.report()

    def _cut(self, reason: str) -> FlightReport:
        self._release = self.sim.release()
        self._reason = reason
        self.status = STATUS_RELEASED if reason == REASON_END else STATUS_STOPPED
        return self.report()

    # -- simulation --

    def advance_to(self, t: float) -> list:
        """Integrate up to simulation time t (s) in chunks of at most ``chunk``.

        Returns the chunks integrated (for joint states and plots); releases the
        payload at the profile's end, and stops the flight on a trajectory
        tolerance violation (checked at each chunk's end, like a controller update).
        """
        chunks = []
        if self.sim is None:
            return chunks
        while self.sim.t < t - 1e-12:
            end = min(self.sim.t + self.chunk, t)
            flying = self.status == STATUS_FLYING
            if flying:
                end = min(end, self.profile.duration)
            profile = self.profile
            chunk = self.sim.advance(end, lambda s: reference(profile, s))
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
        return FlightReport(status=self.status, plan_id=self.planned.plan_id if self.planned else "",
                            plan_time=self.sim.t if self.sim else 0.0,
                            duration=self.profile.duration if self.profile is not None else 0.0,
                            planned=self.planned, tracking=self.stats.summary, release=self._release,
                            release_reason=self._reason, goal_violated=self._goal_violated)
