"""Follower core (no ROS): validation, sampling semantics, replace / stop / tolerance logic."""

import math

import numpy as np
import pytest

from tether_planner.trajectory_follower import (
    LATE_START_GRACE,
    REASON_END,
    REASON_REPLACED,
    REASON_STOPPED,
    REASON_TOLERANCE,
    STATUS_FLYING,
    STATUS_IDLE,
    STATUS_STOPPED,
    Follower,
    PlannedValues,
    ProfileRejected,
    Tolerances,
    TrackingStats,
    check_not_ended,
    check_not_published_before_start,
    check_not_started_late,
    reference,
    sample,
    validate_profile,
)
from tether_planner.winch_dynamics import (
    MODE_FOLLOW,
    MODE_HOLD,
    MODE_TENSION,
    Chunk,
    WinchParameters,
)
from tether_planner.winch_profile import WinchProfile

MASS = 99.9


def cubic(t):
    """p(t) = 2 + 3 t - 0.5 t^2 + 0.1 t^3 and its first two derivatives."""
    return 2 + 3 * t - 0.5 * t**2 + 0.1 * t**3, 3 - t + 0.3 * t**2, -1 + 0.6 * t


def make_profile(times, length=None, rate=None, accel=None, tension=None):
    t = np.asarray(times, dtype=float)
    zeros = np.zeros_like(t)
    return WinchProfile(
        times=t,
        tether_length=zeros if length is None else length,
        cable_rate=zeros if rate is None else rate,
        cable_accel=zeros if accel is None else accel,
        tension=zeros if tension is None else tension,
        reduced_mass=MASS,
    )


def free_profile(duration=60.0, v0=2.0):
    """A radial free flight at constant speed v0 (m/s): r = v0 t, no tension."""
    t = np.linspace(0.0, duration, 61)
    return make_profile(t, length=v0 * t, rate=np.full_like(t, v0))


def planned_for(profile, v0=2.0, theta0=-math.pi / 2, plan_id="p"):
    return PlannedValues(
        plan_id=plan_id,
        v0=v0,
        theta0=theta0,
        reduced_mass=MASS,
        orbit_period=5400.0,
        t_final=profile.duration,
        delta_e=1.0,
        delta_e_exact=1.0,
        release_speed=v0,
        max_reel_in_speed=0.0,
        release_separation=float(profile.tether_length[-1]),
    )


# ---- sampling -----------------------------------------------------------------------------------


def test_sampling_is_cubic_hermite_for_position_and_velocity_linear_for_effort():
    knots = np.array([0.0, 1.0, 2.5, 4.0])
    p, v, a = cubic(knots)
    profile = make_profile(knots, length=p, rate=v, accel=a, tension=10.0 + 4.0 * knots)
    for t in np.linspace(0.05, 3.95, 27):
        s = sample(profile, t)
        want_p, want_v, _ = cubic(t)
        assert s.position == pytest.approx(want_p, rel=1e-12)  # a cubic is reproduced exactly
        assert s.velocity == pytest.approx(want_v, rel=1e-12)
        assert s.effort == pytest.approx(10.0 + 4.0 * t, rel=1e-12)
        assert s.acceleration == pytest.approx(np.interp(t, knots, a), rel=1e-12)
        assert not s.after_end


def test_after_the_end_the_winch_holds_the_last_position():
    profile = make_profile(
        [0.0, 1.0, 2.0], length=[0.0, 1.0, 3.0], rate=[1.0, 1.5, 2.5], tension=[0, 5, 5]
    )
    s = sample(profile, 7.0)
    assert s.after_end and s.position == 3.0 and s.velocity == 0.0
    assert reference(profile, 7.0).mode == MODE_HOLD
    assert reference(profile, 0.5).mode == MODE_TENSION
    assert reference(make_profile([0.0, 1.0]), 0.5).mode == MODE_FOLLOW


# ---- validation ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"times": [0.0]}, "at least 2 points"),
        ({"times": [0.5, 1.0]}, r"points\[0\].time_from_start must be 0 s"),
        ({"times": [0.0, 1.0], "length": [2.0, 3.0]}, r"points\[0\].positions"),
        (
            {"times": [0.0, 1.0, 2.0], "tension": [0.0, -1.0, 0.0]},
            r"points\[1\].effort \(tension\) must be >= 0 N",
        ),
    ],
)
def test_validate_profile_rejects_with_a_reason(kwargs, match):
    with pytest.raises(ProfileRejected, match=match):
        validate_profile(make_profile(**kwargs))


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"times": [0.0, 2.0, 1.0]}, "strictly increasing"),
        ({"times": [0.0, 1.0], "rate": [0.0, math.nan]}, "finite"),
        ({"times": [0.0, 1.0], "tension": [0.0, 1.0, 2.0]}, "samples like times"),
    ],
)
def test_bad_arrays_never_make_a_profile(kwargs, match):
    with pytest.raises(ValueError, match=match):
        make_profile(**kwargs)


def test_a_profile_that_ended_in_the_past_is_rejected():
    check_not_ended(100.0, 600.0, 105.0, 60.0)  # ends at 110 s: fine
    with pytest.raises(ProfileRejected, match="ended in the past"):
        check_not_ended(100.0, 600.0, 111.0, 60.0)


def test_a_profile_whose_ejection_is_already_past_is_refused():
    """A winch restarted mid-profile did not eject the payload: it must not fly (or release) it."""
    check_not_started_late(100.0, 100.0 + LATE_START_GRACE)  # delivery delay within the grace
    with pytest.raises(ProfileRejected, match="did not eject the payload"):
        check_not_started_late(100.0, 100.0 + LATE_START_GRACE + 1e-3)


def test_a_start_on_receipt_plan_published_before_the_winch_started_is_refused():
    """header.stamp 0 plans latched before a restart were flown (ejected) by the winch then."""
    started = 1_000_000_000_000
    check_not_published_before_start(0, started)  # unknown: accepted
    check_not_published_before_start(started - int(0.5e9), started)  # within the grace
    with pytest.raises(ProfileRejected, match="before this winch started"):
        check_not_published_before_start(started - int(2e9), started)


def test_planned_values_need_every_key_and_match_their_profile():
    profile = free_profile()
    values = {
        "plan_id": "a",
        "v0_m_s": 2.0,
        "theta0_rad": 0.1,
        "reduced_mass_kg": MASS,
        "orbit_period_s": 5400.0,
        "t_final_s": 60.0,
        "delta_e_j_kg": 1.0,
        "delta_e_exact_j_kg": 1.0,
        "release_speed_m_s": 2.0,
        "max_reel_in_speed_m_s": 0.0,
        "release_separation_m": 120.0,
        "tau_max_m_s2": 2.0,
    }
    planned = PlannedValues.from_report(values)
    assert planned.matches(profile)
    assert not PlannedValues.from_report(dict(values, t_final_s=61.0)).matches(profile)
    with pytest.raises(ValueError, match="'theta0_rad' must be a finite number"):
        PlannedValues.from_report({k: v for k, v in values.items() if k != "theta0_rad"})


# ---- statistics ---------------------------------------------------------------------------------


def test_tracking_stats_are_time_weighted_and_exclude_the_release_instant():
    profile = make_profile([0.0, 4.0], length=[0.0, 0.0], tension=[10.0, 10.0])
    n = 4
    chunk = Chunk(
        times=np.array([1.0, 2.0, 3.0, 4.0]),
        payload=np.zeros((n, 4)),
        length=np.zeros(n),
        length_rate=np.array([0.0, -3.0, 0.0, 50.0]),
        tension=np.array([12.0, 10.0, 6.0, 0.0]),
        torque=np.zeros(n),
        torque_limited=np.array([False, True, False, True]),
        speed_limited=np.array([False, True, True, False]),
        nfev=0,
    )
    stats = TrackingStats()
    stats.add(chunk, profile)
    s = stats.summary
    assert s.duration == 3.0
    assert s.tension_error_rms == pytest.approx(math.sqrt((4.0 + 0.0 + 16.0) / 3.0))
    assert s.tension_error_max == 4.0
    assert s.reel_speed_error_rms == pytest.approx(math.sqrt(9.0 / 3.0))
    assert s.peak_reel_in_speed == 3.0
    assert (s.time_at_torque_limit, s.time_at_speed_limit, s.time_at_motor_limit) == (
        1.0,
        2.0,
        2.0,
    )


# ---- replace, stop, tolerance -------------------------------------------------------------------


def test_new_profile_releases_the_payload_in_flight_and_ejects_a_fresh_one():
    first, second = free_profile(), free_profile(duration=40.0, v0=3.0)
    follower = Follower(WinchParameters(), chunk=5.0)
    assert follower.report().status == STATUS_IDLE
    follower.start(first, planned_for(first, plan_id="first"))
    follower.advance_to(20.0)
    replaced = follower.start(second, planned_for(second, v0=3.0, plan_id="second"))
    assert replaced.plan_id == "first" and replaced.release_reason == REASON_REPLACED
    assert not replaced.release_executed
    # Upward ejection at 2 m/s: 20 s later the payload is about 40 m up (CW bends it a little).
    assert replaced.release.time == 20.0
    assert replaced.release.separation == pytest.approx(40.0, rel=1e-3)
    now = follower.report()
    assert now.status == STATUS_FLYING and now.plan_id == "second" and now.plan_time == 0.0
    follower.advance_to(40.0)
    done = follower.report()
    assert done.release_executed and done.release_reason == REASON_END
    assert done.release.separation == pytest.approx(120.0, rel=1e-3)


def test_stop_releases_where_it_is_and_the_drum_brakes_to_rest():
    profile = free_profile()
    follower = Follower(WinchParameters(), chunk=5.0)
    follower.start(profile, planned_for(profile))
    follower.advance_to(10.0)
    stopped = follower.stop()
    assert stopped.status == STATUS_STOPPED and stopped.release_reason == REASON_STOPPED
    assert stopped.release.time == 10.0
    follower.advance_to(40.0)
    _, rate, tension = follower.measured()
    assert tension == 0.0
    assert abs(rate) < 1e-3 * 2.0  # braked from 2 m/s to rest
    assert follower.report().status == STATUS_STOPPED
    assert follower.stop().release.time == 10.0  # stopping again changes nothing


def test_trajectory_tolerance_violation_stops_the_flight():
    # The profile claims the tether stays at 0 m while the payload flies off at 2 m/s.
    times = np.linspace(0.0, 60.0, 61)
    profile = make_profile(times, rate=np.r_[2.0, np.zeros(60)])
    follower = Follower(WinchParameters(), chunk=5.0, tolerances=Tolerances(trajectory=5.0))
    follower.start(profile, planned_for(profile))
    follower.advance_to(60.0)
    report = follower.report()
    assert report.release_reason == REASON_TOLERANCE
    assert report.release.time < 10.0
    assert report.status == STATUS_STOPPED


def test_goal_tolerance_flags_the_release():
    profile = free_profile()
    follower = Follower(WinchParameters(), chunk=5.0, tolerances=Tolerances(goal=1e-9))
    follower.start(profile, planned_for(profile))
    follower.advance_to(60.0)
    assert follower.report().release_executed and follower.report().goal_violated
