"""Truth model of the simulated winch (no ROS).

References are independent of the code under test: the analytic CW free arc
(tether_planner.free_arc), the numerical Hill evaluation of the same plan
(tether_planner.evaluation with model='hill'), the paper-model plan itself, and
hand-written formulas for the tether and the motor envelope.
"""

import math
from dataclasses import replace

import numpy as np
import pytest

from tether_planner.evaluation import evaluate
from tether_planner.free_arc import propagate_free
from tether_planner.optimizer import plan
from tether_planner.orbit import ReferenceOrbit
from tether_planner.problem import LoftingProblem
from tether_planner.trajectory import ejection_state
from tether_planner.trajectory_follower import Follower, PlannedValues, reference
from tether_planner.winch_dynamics import (
    MODE_TENSION,
    SPEED_LIMIT_BAND,
    Reference,
    WinchParameters,
    WinchSimulation,
    control,
    motor_envelope,
    tether_tension,
)
from tether_planner.winch_profile import reduced_mass, sample_plan

T_FINAL = 900.0
"""A short plan (s) keeps the suite fast; its tension arc is about 94 s long."""
CHUNK = 10.0
"""Integration chunk (s), as the node uses at a high time scale."""
MASS = reduced_mass(100.0, 1.0e5)

#: Stated tracking tolerances with generous limits and a stiff tether.
TENSION_RMS_FRACTION = 0.02  # RMS tension error / commanded tension
DELTA_E_VS_HILL = 2e-4  # |achieved - Hill evaluation| / |Delta E|
STRETCH_FRACTION = 0.005  # |r - L| / r while taut (r > 1 km)


@pytest.fixture(scope="module")
def flight_plan():
    problem = LoftingProblem(v0=10.0, tau_max=2.0, t_final=T_FINAL)
    solution = plan(problem)
    assert solution.status == "OK"
    ev = solution.evaluation
    hill = evaluate(ev.plan, replace(problem, model="hill"))
    profile, _ = sample_plan(solution, 1.0, MASS)
    planned = PlannedValues.from_report(
        dict(solution.to_json_dict(), plan_id="test", reduced_mass_kg=MASS)
    )
    return solution, hill, profile, planned


def fly(profile, planned, **params):
    follower = Follower(WinchParameters(**params), CHUNK)
    follower.start(profile, planned)
    chunks = follower.advance_to(profile.duration)
    return follower, chunks


# ---- tether and motor ---------------------------------------------------------------------------


@pytest.mark.parametrize(
    "r, r_dot, length, rate, expected",
    [
        (100.0, 5.0, 101.0, 0.0, 0.0),  # slack: no force whatever the rates
        (100.0, 5.0, 100.0, 0.0, 0.0),  # just straight: still no force
        (100.0, 0.0, 98.0, 0.0, 2.0 * 300.0),  # stretched 2 m at rest: k s
        (100.0, 3.0, 98.0, 1.0, 2.0 * 300.0 + 2.0 * 40.0),  # plus c (r_dot - L_dot)
        (100.0, -30.0, 99.0, 0.0, 0.0),  # closing fast: damping cannot push
    ],
)
def test_tether_tension_is_kelvin_voigt_when_taut_and_zero_when_slack(
    r, r_dot, length, rate, expected
):
    p = WinchParameters(stiffness=300.0, damping=40.0)
    assert tether_tension(r, r_dot, length, rate, p) == pytest.approx(expected, rel=1e-12)


def test_motor_envelope_fades_driving_torque_at_the_speed_limit():
    p = WinchParameters(torque_limit=50.0, speed_limit=100.0)
    band = SPEED_LIMIT_BAND * 100.0
    assert motor_envelope(0.0, p) == (-50.0, 50.0)
    assert motor_envelope(100.0 - band, p) == pytest.approx((-50.0, 50.0))
    assert motor_envelope(100.0 - band / 2, p) == pytest.approx((-50.0, 25.0))
    assert motor_envelope(100.0, p) == pytest.approx((-50.0, 0.0))
    low, high = motor_envelope(100.0 + band / 2, p)  # beyond the limit it can only brake
    assert low == -50.0 and high == pytest.approx(-25.0)
    assert motor_envelope(-100.0, p) == pytest.approx((0.0, 50.0))


def test_tension_feedforward_holds_the_tension_on_the_drum():
    p = WinchParameters(drum_radius=0.4, drum_inertia=0.8)
    ref = Reference(length=1000.0, rate=-20.0, accel=0.3, tension=150.0, mode=MODE_TENSION)
    out = control(ref, 150.0, 1000.0, -20.0, 1000.0, -20.0, 0.0, p)
    # J omega_dot = R T + tau: with T = T_ref the drum accelerates at a_ref exactly.
    omega_dot = (p.drum_radius * 150.0 + out.torque) / p.drum_inertia
    assert omega_dot * p.drum_radius == pytest.approx(0.3, rel=1e-12)
    assert not (out.torque_limited or out.speed_limited)


def test_torque_limit_clips_and_freezes_the_integrator():
    p = WinchParameters(torque_limit=10.0, drum_radius=0.5)
    ref = Reference(length=0.0, rate=0.0, accel=0.0, tension=200.0, mode=MODE_TENSION)
    out = control(ref, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, p)
    assert out.torque == -10.0 and out.torque_limited and not out.speed_limited
    assert out.integral_rate == 0.0


@pytest.mark.parametrize(
    "name, value", [("stiffness", 0.0), ("drum_radius", -1.0), ("speed_limit", math.nan)]
)
def test_parameters_out_of_range_name_the_parameter(name, value):
    with pytest.raises(ValueError, match=name):
        WinchParameters(**{name: value})


# ---- whole flights ------------------------------------------------------------------------------


def test_free_arc_is_unforced_cw_motion_with_no_spurious_tension(flight_plan):
    solution, _, profile, planned = flight_plan
    ev = solution.evaluation
    sim = WinchSimulation(WinchParameters(), ReferenceOrbit.from_period(ev.orbit_period), MASS)
    sim.eject(ev.v0, ev.theta0)
    t_end = 0.5 * ev.switch_times[0]
    tensions = []
    while sim.t < t_end:
        chunk = sim.advance(min(sim.t + CHUNK, t_end), lambda t: reference(profile, t))
        tensions.append(chunk.tension)
    omega = ReferenceOrbit.from_period(ev.orbit_period).omega
    expected = propagate_free(
        ejection_state(ev.v0, np.array([ev.theta0])), np.array([t_end]), omega
    )[0]
    np.testing.assert_allclose(sim.y[:2], expected[:2], rtol=0, atol=1e-4)
    np.testing.assert_allclose(sim.y[2:4], expected[2:], rtol=0, atol=1e-7)
    assert np.max(np.concatenate(tensions)) == 0.0
    r = math.hypot(*sim.y[:2])
    # The drum follows the payload: the tether stays paid out to the range (small slack only).
    assert 0.0 <= sim.y[4] - r < 0.05


def test_generous_limits_follow_the_profile_and_match_the_hill_delta_e(flight_plan):
    solution, hill, profile, planned = flight_plan
    params = dict(stiffness=1000.0, damping=200.0)
    follower, chunks = fly(profile, planned, **params)
    report = follower.report()
    tracking = report.tracking
    assert report.release_executed and report.release.time == pytest.approx(T_FINAL)

    tension_ref = MASS * solution.evaluation.tau_max
    assert tracking.tension_error_rms < TENSION_RMS_FRACTION * tension_ref
    assert tracking.time_at_motor_limit == 0.0
    # The stiff tether: r tracks L within a fraction of a percent while taut.
    x = np.concatenate([c.payload for c in chunks])
    length = np.concatenate([c.length for c in chunks])
    tension = np.concatenate([c.tension for c in chunks])
    r = np.hypot(x[:, 0], x[:, 1])
    taut = (tension > 0) & (r > 1000.0)
    assert taut.any()
    assert np.max(np.abs(r - length)[taut] / r[taut]) < STRETCH_FRACTION

    achieved = report.release.delta_e
    paper = solution.evaluation.delta_e
    assert abs(achieved - hill.delta_e) < DELTA_E_VS_HILL * abs(hill.delta_e)
    # ... so the plan is met within the paper-vs-Hill model difference plus that allowance.
    assert abs(achieved - paper) < abs(paper - hill.delta_e) + DELTA_E_VS_HILL * abs(paper)
    assert report.release.delta_e_exact == pytest.approx(hill.delta_e_exact, rel=DELTA_E_VS_HILL)
    assert tracking.peak_reel_in_speed == pytest.approx(hill.max_reel_in_speed, rel=0.01)


def test_speed_limit_below_peak_reel_in_saturates_and_loses_energy(flight_plan):
    solution, hill, profile, planned = flight_plan
    radius = 0.5
    reel_limit = 0.7 * solution.evaluation.max_reel_in_speed
    follower, _ = fly(profile, planned, drum_radius=radius, speed_limit=reel_limit / radius)
    report = follower.report()
    assert report.tracking.time_at_speed_limit > 1.0
    assert report.tracking.time_at_torque_limit == 0.0
    assert report.tracking.peak_reel_in_speed <= reel_limit * (1.0 + 1e-6)
    assert report.release_executed
    assert report.release.delta_e < 0.9 * hill.delta_e
