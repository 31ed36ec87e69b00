"""The paper's statements about its Figures 3-6, checked on our recomputed families.

Families: v0 = 10 m/s, tau_max = 2, 5, 10 m/s^2, 90-min orbit, T_f = 15, 30, ..., 105 min,
computed once per module by continuation (``tether_planner.figures.paper_families``).
Angles follow Eq. 23: the ejection velocity is (rho_dot, eta_dot) = -v0 (sin theta0, cos theta0),
eta along-track forward, rho up.

Where our results differ from the paper, the test asserts what we find (so it fails if
the behaviour changes) and its docstring says "paper says X, we find Y".
"""

import math

import numpy as np
import pytest

from tether_planner.figures import PAPER_SIDE, PAPER_T_FINALS, PAPER_V0, paper_families
from tether_planner.optimizer import family, plan
from tether_planner.orbit import EARTH_RADIUS, ReferenceOrbit
from tether_planner.problem import LoftingProblem
from tether_planner.trajectory import sample_states


@pytest.fixture(scope="module")
def loft():
    """tau_max -> list of FamilyCase (with the Hill re-evaluation)."""
    return paper_families()


@pytest.fixture(scope="module")
def deorbit():
    """The deorbit family for tau_max = 2 m/s^2 (list of PlanSolution)."""
    return family(
        LoftingProblem(
            v0=PAPER_V0,
            tau_max=2.0,
            t_final=PAPER_T_FINALS[0],
            objective="deorbit",
            side=PAPER_SIDE,
        ),
        PAPER_T_FINALS,
    )


def column(cases, attribute):
    return np.array([getattr(c.evaluation, attribute) for c in cases])


def test_every_family_member_is_a_verified_local_maximum(loft):
    for tau, cases in loft.items():
        for c in cases:
            assert c.solution.status == "OK" and c.solution.local_optimum, (
                tau,
                c.evaluation.t_final,
            )


def test_release_speed_is_closely_tracked_by_the_max_reel_in_speed(loft):
    """The release speed is "closely tracked" by the max reel-in speed.

    It stays between 60 % and 100 % of the release speed at every T_f and tau_max, and the
    two curves move together (correlation > 0.9).
    """
    for tau, cases in loft.items():
        v_f, reel = column(cases, "release_speed"), column(cases, "max_reel_in_speed")
        ratio = reel / v_f
        assert np.all((ratio >= 0.6) & (ratio <= 1.0)), (tau, ratio)
        assert np.corrcoef(v_f, reel)[0, 1] > 0.9


def test_max_winch_speed_approaches_half_a_km_per_s_for_tau_2(loft):
    """Paper: for tau_max = 2 m/s^2 the max winch speed "approaches 0.5 km/s as a maximum"."""
    reel = column(loft[2.0], "max_reel_in_speed")
    assert 450.0 <= reel.max() <= 550.0
    assert all(column(loft[tau], "max_reel_in_speed").max() > reel.max() for tau in (5.0, 10.0))


def test_release_cable_rate_changes_sign_along_t_final(loft):
    """Paper: |r_dot_f| is much smaller than the release speed and changes sign twice.

    It goes from negative (small T_f) through positive and back to negative. We find one sign
    change only: negative for T_f <= 60 min, positive for 75-105 min (and still positive up to
    180 min), at every tau_max; and |r_dot_f| reaches about half the release speed at T_f = 30 min
    (0.52 for tau_max = 2), so it is smaller than the release speed but not "much" smaller
    everywhere.
    """
    for tau, cases in loft.items():
        t_min = column(cases, "t_final") / 60.0
        rate, v_f = column(cases, "release_cable_rate"), column(cases, "release_speed")
        assert np.all(rate[t_min <= 60.0] < 0.0) and np.all(rate[t_min >= 75.0] > 0.0), (tau, rate)
        ratio = np.abs(rate) / v_f
        assert np.all(ratio < 0.6) and 0.4 < ratio.max(), (tau, ratio)
        assert np.median(ratio) < 0.3
        assert np.all(np.abs(rate) < column(cases, "max_reel_in_speed"))


def test_apogee_radius_grows_with_tau_max(loft):
    apogee = np.array([column(loft[tau], "apogee_radius") for tau in (2.0, 5.0, 10.0)])
    assert np.all(np.diff(apogee, axis=0) > 0.0)
    assert np.all(apogee > ReferenceOrbit.from_period(5400.0).radius)


def test_time_under_tension_falls_as_tau_max_grows(loft):
    under = np.array([column(loft[tau], "time_under_tension") for tau in (2.0, 5.0, 10.0)])
    assert np.all(np.diff(under, axis=0) < 0.0)
    t_final = column(loft[2.0], "t_final")
    switch = np.array([c.evaluation.switch_times[0] for c in loft[2.0]])
    np.testing.assert_allclose(under[0], t_final - switch, rtol=1e-12)


def ejection_direction(theta0):
    """(upward, forward) components of the unit ejection velocity, Eq. 23."""
    return -math.sin(theta0), -math.cos(theta0)


def test_ejection_is_rearward_for_short_t_final():
    """Eq. 29's theta0 = 0 is rearward.

    Gravity tilts it upward but it stays rearward up to 15 min.
    """
    for t_final in (300.0, 900.0):
        sol = plan(LoftingProblem(v0=PAPER_V0, tau_max=2.0, t_final=t_final, side=PAPER_SIDE))
        up, forward = ejection_direction(sol.evaluation.theta0)
        assert forward < 0.0 and up > 0.0, (t_final, up, forward)
    up, forward = ejection_direction(
        plan(
            LoftingProblem(v0=PAPER_V0, tau_max=2.0, t_final=300.0, side=PAPER_SIDE)
        ).evaluation.theta0
    )
    assert forward < -0.9


def test_ejection_for_long_t_final_is_forward_and_slightly_upward(loft):
    """Paper says: for large T_f the payload is ejected "upward and slightly forward".

    We find that only near T_f = 30 min (upward component 0.86, forward 0.51 for tau_max = 2);
    theta0 keeps rotating with T_f, so for T_f >= 60 min the ejection is forward and at most
    slightly upward (forward >= 0.97, |upward| <= 0.25), and almost purely forward at 90 min.
    """
    for tau, cases in loft.items():
        directions = {
            round(c.evaluation.t_final / 60.0): ejection_direction(c.evaluation.theta0)
            for c in cases
        }
        up, forward = directions[30]
        assert up > 0.8 and 0.0 < forward < 0.6, (tau, up, forward)
        for t_min in (60, 75, 90, 105):
            up, forward = directions[t_min]
            assert forward >= 0.97 and abs(up) <= 0.25, (tau, t_min, up, forward)
        assert abs(directions[90][0]) < 0.05


def test_no_released_orbit_intersects_the_earth(loft):
    for tau, cases in loft.items():
        assert np.all(column(cases, "perigee_radius") > EARTH_RADIUS), tau


def test_deorbit_solutions_are_close_to_reflections_through_the_origin(loft, deorbit):
    """Reflection x -> -x of the whole path.

    theta0 differs by pi within 2 deg, T_sw within 1 % of the time under tension, every sampled
    position within 2 % of the path's size, and the energy loss is 85-100 % of the loft's gain.
    """
    for up, down in zip(loft[2.0], deorbit, strict=True):
        a, b = up.evaluation, down.evaluation
        assert down.status == "OK" and down.local_optimum
        assert abs(math.remainder(b.theta0 - a.theta0 - math.pi, 2 * math.pi)) <= math.radians(2.0)
        assert abs(b.switch_times[0] - a.switch_times[0]) <= 0.01 * a.time_under_tension
        times = np.linspace(0.0, a.t_final, 500)
        pa = sample_states(a.plan, a.problem, times)[:, :2]
        pb = sample_states(b.plan, b.problem, times)[:, :2]
        assert np.max(np.hypot(*(pa + pb).T)) <= 0.02 * np.max(np.hypot(*pa.T))
        assert 0.85 <= -b.delta_e / a.delta_e <= 1.0


def test_neglected_gravity_gradient_matters_less_as_tau_max_grows(loft):
    """The paper drops the Omega^2 terms on tension arcs as small against tau_max.

    Under the full Hill model the same plans' Delta E differs by at most 3 % (tau_max = 2) and the
    worst difference shrinks as tau_max grows.
    """
    worst = [
        max(abs(c.delta_e_hill - c.evaluation.delta_e) / c.evaluation.delta_e for c in loft[tau])
        for tau in (2.0, 5.0, 10.0)
    ]
    assert worst[0] <= 0.03 and worst[0] > worst[1] > worst[2]
