"""Winch profile and payload path sampled from a plan (core, no ROS).

References are independent of the code under test: the states come from a
numerical DOP853 integration of the arc equations (tether_planner.hill_model),
and r_dot / r_ddot are checked against finite differences of it.
"""

import math

import numpy as np
import pytest

from tether_planner.evaluation import evaluate
from tether_planner.hill_model import integrate_plan
from tether_planner.orbit import ReferenceOrbit
from tether_planner.problem import LoftingProblem, Plan
from tether_planner.trajectory import arc_schedule, cable_rate, separation
from tether_planner.winch_profile import (
    MAX_PROFILE_POINTS,
    MERGE_TOLERANCE,
    PayloadPath,
    WinchProfile,
    build_payload_path,
    build_winch_profile,
    plan_kinematics,
    reduced_mass,
    sample_plan,
    sample_times,
)

M_PAYLOAD, M_ORBITER = 100.0, 1.0e5

# (theta0 rad, switch_times s, v0 m/s, tau m/s^2, t_final s): the paper's case with
# the gravity-free switch time, an interior peak reel-in, and three tension arcs.
PAPER_SWITCH = 3600.0 - math.sqrt(2 * 10.0 * 3600.0 / 2.0)
CASES = {
    "paper": (0.0, (PAPER_SWITCH,), 10.0, 2.0, 3600.0),
    "interior_peak": (0.3, (1500.0,), 10.0, 0.05, 3600.0),
    "three_arcs": (-0.2, (1000.0, 2000.0, 3000.0), 10.0, 0.05, 3600.0),
}


def _plan(case, model="paper"):
    theta0, sw, v0, tau, tf = CASES[case]
    return evaluate(Plan(theta0, sw), LoftingProblem(v0=v0, tau_max=tau, t_final=tf, model=model))


def _numeric_reference(ev):
    """Dense numerical solution of the plan's own model: t -> state (4,) per arc."""
    model = "hill" if ev.model == "hill" else "paper"
    arcs, _, sols = integrate_plan(ev.plan, ev.problem, model=model)
    return arcs, sols


def test_reduced_mass_matches_harmonic_form():
    assert reduced_mass(M_PAYLOAD, M_ORBITER) == pytest.approx(
        1.0 / (1.0 / M_PAYLOAD + 1.0 / M_ORBITER), rel=1e-15
    )
    with pytest.raises(ValueError, match=r"payload_mass must be a finite mass > 0 kg, got 0"):
        reduced_mass(0, 1.0)
    with pytest.raises(ValueError, match=r"orbiter_mass must be a finite mass > 0 kg, got nan"):
        reduced_mass(1.0, float("nan"))


@pytest.mark.parametrize("case", sorted(CASES))
@pytest.mark.parametrize("rate", [1.0, 0.37])
def test_sample_times_hold_grid_and_events(case, rate):
    ev = _plan(case)
    times, used, decimated = sample_times(ev, rate)
    assert not decimated and used == rate
    assert times[0] == 0.0 and times[-1] == ev.t_final
    assert np.all(np.diff(times) > MERGE_TOLERANCE)
    events = [0.0, *ev.switch_times, ev.peak_reel_in_time, ev.t_final]
    for e in events:
        assert np.min(np.abs(times - e)) == 0.0, f"event {e} s missing"
    grid = np.arange(0, math.floor(ev.t_final * rate) + 1) / rate
    kept = [g for g in grid if np.min(np.abs(np.array(events) - g)) > MERGE_TOLERANCE]
    assert set(kept) <= set(times.tolist())
    assert len(times) == len(set(kept) | set(events))


def test_decimation_caps_points_and_keeps_events():
    ev = evaluate(
        Plan(0.0, (50000.0, 60000.0, 80000.0)),
        LoftingProblem(v0=10.0, tau_max=0.01, t_final=86400.0),
    )
    times, used, decimated = sample_times(ev, 100.0)
    assert decimated and used < 100.0
    assert len(times) <= MAX_PROFILE_POINTS
    # The cap is used, not wasted: one more grid point per second would not fit.
    assert math.floor(ev.t_final * used * (1 + 1e-3)) + 1 > MAX_PROFILE_POINTS - 5
    for e in (0.0, *ev.switch_times, ev.t_final):
        assert np.min(np.abs(times - e)) == 0.0
    profile = build_winch_profile(ev, 100.0, 1.0)
    assert profile.decimated and profile.requested_rate_hz == 100.0 and profile.rate_hz == used


@pytest.mark.parametrize("model", ["paper", "hill"])
@pytest.mark.parametrize("case", sorted(CASES))
def test_profile_matches_numerical_reference(case, model):
    ev = _plan(case, model)
    m = reduced_mass(M_PAYLOAD, M_ORBITER)
    profile = build_winch_profile(ev, 0.05, m)
    arcs, sols = _numeric_reference(ev)
    index = np.clip(
        np.searchsorted([a.t_start for a in arcs], profile.times, side="right") - 1,
        0,
        len(arcs) - 1,
    )
    h = 1e-3
    for k, (t, i) in enumerate(zip(profile.times, index, strict=True)):
        arc, sol = arcs[i], sols[i]
        if t == 0.0:
            assert profile.tether_length[k] == 0.0
            assert profile.cable_rate[k] == pytest.approx(ev.v0, rel=1e-12)
        x = sol(t)
        assert profile.tether_length[k] == pytest.approx(separation(x), rel=1e-7, abs=1e-5)
        if t > 0.0:
            assert profile.cable_rate[k] == pytest.approx(cable_rate(x), rel=1e-6, abs=1e-6)
        # One-sided difference inside the arc owning the sample (the arc that
        # starts at a switch; the last arc at release).
        if t + h <= arc.t_end:
            fd = (cable_rate(sol(t + h)) - cable_rate(sol(t))) / h
        else:
            fd = (cable_rate(sol(t)) - cable_rate(sol(t - h))) / h
        if t > 10 * h:
            assert profile.cable_accel[k] == pytest.approx(fd, abs=2e-4 + 1e-3 * abs(fd))
        expected_tension = m * ev.tau_max if arc.tension else 0.0
        assert profile.tension[k] == pytest.approx(expected_tension, rel=1e-15)
    np.testing.assert_allclose(profile.tau, profile.tension / m)


def test_switch_sample_takes_the_starting_arc():
    ev = _plan("three_arcs")
    profile = build_winch_profile(ev, 1.0, 2.0)
    arcs = arc_schedule(ev.switch_times, ev.t_final)
    for arc in arcs[1:]:
        k = int(np.flatnonzero(profile.times == arc.t_start)[0])
        assert profile.tension[k] == (2.0 * ev.tau_max if arc.tension else 0.0)
        assert profile.tension[k - 1] == (0.0 if arc.tension else 2.0 * ev.tau_max)
        # Just before the switch the old arc's r_ddot holds; across the switch it
        # jumps by the radial part of the change of the equations of motion: the
        # tension -tau and the paper model's centrifugal (w^2 r) replacing Hill's
        # tidal term (3 w^2 rho^2 / r).
        before = plan_kinematics(ev, [arc.t_start - 1e-7])[3][0]
        rho, r = path_rho(ev, arc.t_start), profile.tether_length[k]
        w2 = ReferenceOrbit.from_period(ev.orbit_period).omega ** 2
        jump = -ev.tau_max + w2 * r - 3 * w2 * rho**2 / r
        assert profile.cable_accel[k] - before == pytest.approx(
            jump if arc.tension else -jump, rel=1e-5
        )
    assert profile.tension[-1] == 2.0 * ev.tau_max  # release belongs to the last (tension) arc


def path_rho(ev, t):
    """Rho (m) at time t from the numerical reference."""
    arcs, sols = _numeric_reference(ev)
    i = int(np.searchsorted([a.t_start for a in arcs], t, side="right")) - 1
    return float(sols[i](t)[0])


def test_interior_peak_reel_in_is_a_stationary_point():
    ev = _plan("interior_peak")
    assert 1500.0 < ev.peak_reel_in_time < ev.t_final
    profile = build_winch_profile(ev, 1.0, 1.0)
    k = int(np.flatnonzero(profile.times == ev.peak_reel_in_time)[0])
    assert -profile.cable_rate[k] == pytest.approx(ev.max_reel_in_speed, rel=1e-9)
    assert abs(profile.cable_accel[k]) < 1e-6 * ev.tau_max
    assert -profile.cable_rate.min() == pytest.approx(ev.max_reel_in_speed, rel=1e-9)


def test_payload_path_shares_profile_times_and_matches_reference():
    ev = _plan("paper")
    profile, path = sample_plan(ev, 0.1, 1.0, ejection_time=1.7e9)
    assert isinstance(path, PayloadPath) and path.ejection_time == 1.7e9
    np.testing.assert_array_equal(path.times, profile.times)
    np.testing.assert_allclose(np.hypot(path.rho, path.eta), profile.tether_length, rtol=1e-15)
    arcs, sols = _numeric_reference(ev)
    t = ev.t_final
    ref = sols[-1](t)
    assert path.rho[-1] == pytest.approx(ref[0], rel=1e-7)
    assert path.eta[-1] == pytest.approx(ref[1], rel=1e-7)
    alone = build_payload_path(ev, 0.1, 1.7e9)
    np.testing.assert_array_equal(alone.rho, path.rho)


def test_setpoint_interpolates_between_samples():
    ev = _plan("interior_peak")
    profile = build_winch_profile(ev, 1.0, 3.0)
    mids = profile.times[:-1] + 0.5 * np.diff(profile.times)
    _, r, r_dot, _, tau = plan_kinematics(ev, mids)
    for t, r_ref, v_ref, tau_ref in zip(mids[::50], r[::50], r_dot[::50], tau[::50], strict=True):
        pos, vel, eff = profile.setpoint(t)
        assert pos == pytest.approx(r_ref, rel=1e-6, abs=1e-4)
        assert vel == pytest.approx(v_ref, rel=1e-4, abs=1e-4)
        assert eff == 3.0 * tau_ref
    assert profile.setpoint(-5.0) == (0.0, profile.cable_rate[0], 0.0)
    assert profile.setpoint(1e9)[1] == profile.cable_rate[-1]


def test_profile_validates_and_is_immutable():
    t = np.array([0.0, 1.0, 2.0])
    good = dict(times=t, tether_length=t, cable_rate=t, cable_accel=t, tension=t, reduced_mass=1.0)
    profile = WinchProfile(**good)
    with pytest.raises(ValueError):
        profile.times[0] = 5.0
    with pytest.raises(ValueError, match="times must be >= 0 s and strictly increasing"):
        WinchProfile(**dict(good, times=[0.0, 2.0, 2.0]))
    with pytest.raises(ValueError, match="tension must have 3 samples like times, got 2"):
        WinchProfile(**dict(good, tension=[0.0, 1.0]))
    with pytest.raises(ValueError, match="cable_rate must be finite"):
        WinchProfile(**dict(good, cable_rate=[0.0, math.nan, 1.0]))
    with pytest.raises(ValueError, match="reduced_mass must be a finite mass > 0 kg"):
        WinchProfile(**dict(good, reduced_mass=0.0))
    with pytest.raises(ValueError, match="rate_hz must be a finite rate > 0 Hz, got 0"):
        build_winch_profile(_plan("paper"), 0, 1.0)
