"""Boundary arcs (constant cable rate: hold at full length, reel at the limit) against references.

References, none from the code under test: scipy's DOP853 (rtol 1e-12) of the paper's tension
model in the rotating frame (``tension_arc_rhs``, the tension-arc equations the closed form
solves) with the tension law T = h^2 / r^3 computed here from the state; of the Hill model
(Eq. 3, ``hill_model.hill_rhs``) with the Hill tension law; and finite differences of Delta E
for the first-order gain.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tether_planner.boundary_arc import (
    constant_rate_duration,
    constant_rate_tension,
    fly_with_stretch,
    needle_gain_rate,
    propagate_constant_rate,
)
from tether_planner.hill_model import hill_rhs
from tether_planner.orbit import ReferenceOrbit
from tether_planner.pmp import costates
from tether_planner.problem import LoftingProblem, Plan
from tether_planner.tension_arc import tension_arc_rhs
from tether_planner.trajectory import release_states

ORBIT = ReferenceOrbit.from_period(5400.0)
OMEGA = ORBIT.omega
RTOL_ODE = 1e-12
TOL = 1e-7
"""Agreement with the ODE reference, relative to the arc's largest r, speed (position, velocity).

The reference's own error sets it: on these arcs the closed form's distance to DOP853 falls tenfold
per decade of rtol (6e-6, 6e-7, 6e-8 m/s at rtol 1e-11, 1e-12, 1e-13 on a 64 km, 2 km/s arc;
``test_closed_form_error_is_the_references``), up to 1.6e-8 of the speed scale at rtol 1e-12."""


def paper_law(x):
    """T = h^2 / r^3 (m/s^2) from a rotating-frame state: h from the inertial velocity."""
    vx, vy = x[2] - OMEGA * x[1], x[3] + OMEGA * x[0]
    h = x[0] * vy - x[1] * vx
    return h**2 / math.hypot(x[0], x[1]) ** 3


def integrate(x0, dt, rhs):
    sol = solve_ivp(lambda t, y: rhs(y), (0.0, dt), x0, method="DOP853", rtol=RTOL_ODE, atol=1e-12)
    assert sol.success
    return sol.y[:, -1]


def paper_rhs(y):
    return tension_arc_rhs(y, paper_law(y), OMEGA)


def random_states(seed, n, rdot=None):
    """Rotating-frame states with r in [1, 100] km, inertial transverse speed up to 200 m/s."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        r, angle = rng.uniform(1e3, 1e5), rng.uniform(-math.pi, math.pi)
        c = rng.uniform(-150.0, 50.0) if rdot is None else rdot
        w_t = rng.uniform(-200.0, 200.0)
        u, n_ = (
            np.array([math.cos(angle), math.sin(angle)]),
            np.array([-math.sin(angle), math.cos(angle)]),
        )
        pos, w = r * u, c * u + w_t * n_
        out.append(np.r_[pos, w[0] + OMEGA * pos[1], w[1] - OMEGA * pos[0]])
    return np.array(out)


def scales(x0, x1):
    r = max(np.hypot(*x0[:2]), np.hypot(*x1[:2]))
    return r, max(np.hypot(*x0[2:]), np.hypot(*x1[2:])) + OMEGA * r


@pytest.mark.parametrize("seed", range(6))
def test_constant_rate_arc_matches_dop853(seed):
    for x0 in random_states(seed, 5):
        r0, c = np.hypot(*x0[:2]), (x0[0] * x0[2] + x0[1] * x0[3]) / np.hypot(*x0[:2])
        # Up to 90 % of the way to r = 0 when reeling in, up to an hour otherwise.
        dt = min(3600.0, 0.9 * r0 / -c) if c < 0 else 3600.0
        ref = integrate(x0, dt, paper_rhs)
        got = propagate_constant_rate(x0, dt, OMEGA)
        length, speed = scales(x0, ref)
        assert np.abs(got[:2] - ref[:2]).max() <= TOL * length
        assert np.abs(got[2:] - ref[2:]).max() <= TOL * speed
        # The law keeps r_dot at its entry value.
        assert (ref[0] * ref[2] + ref[1] * ref[3]) / np.hypot(*ref[:2]) == pytest.approx(
            c, abs=1e-8 * speed
        )


def test_closed_form_error_is_the_references():
    x0 = random_states(0, 2)[1]
    dt = 2500.0
    got = propagate_constant_rate(x0, dt, OMEGA)
    errors = []
    for rtol in (1e-11, 1e-13):
        sol = solve_ivp(
            lambda t, y: paper_rhs(y), (0.0, dt), x0, method="DOP853", rtol=rtol, atol=1e-12
        )
        errors.append(np.abs(got - sol.y[:, -1]).max())
    assert errors[1] < 0.03 * errors[0]


def test_hold_is_uniform_circular_motion_at_h_over_L2():
    x0 = random_states(11, 4, rdot=0.0)
    dt = np.array([10.0, 600.0, 1800.0, 5400.0])
    got = propagate_constant_rate(x0, dt, OMEGA)
    for x, y, t in zip(x0, got, dt, strict=True):
        length = np.hypot(*x[:2])
        vx, vy = x[2] - OMEGA * x[1], x[3] + OMEGA * x[0]
        h = x[0] * vy - x[1] * vx
        assert np.hypot(*y[:2]) == pytest.approx(length, rel=1e-13)
        # Nonrotating polar angle advances at h / L^2; the rotating one at h / L^2 - Omega.
        turned = math.atan2(y[1], y[0]) - math.atan2(x[1], x[0])
        expected = h / length**2 * t - OMEGA * t
        assert math.remainder(turned - expected, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        ref = integrate(x, t, paper_rhs)
        assert np.abs(y[:2] - ref[:2]).max() <= TOL * length
        assert constant_rate_tension(x, OMEGA) == pytest.approx(h**2 / length**3, rel=1e-12)


def test_reel_ends_where_the_tension_reaches_tau_max():
    tau = 2.0
    for x0 in random_states(5, 6, rdot=-80.0):
        limit = float(constant_rate_duration(x0, tau, OMEGA))
        t0 = paper_law(x0)
        if t0 > tau:
            assert limit == 0.0
            continue
        assert 0.0 < limit < np.inf
        end = integrate(x0, limit, paper_rhs)
        assert paper_law(end) == pytest.approx(tau, rel=1e-9)
        # The closed form's r at the limit is Eq. 30's radius (h^2/tau)^(1/3).
        y = propagate_constant_rate(x0, limit, OMEGA)
        assert constant_rate_tension(y, OMEGA) == pytest.approx(tau, rel=1e-12)


def test_hold_and_reel_out_keep_within_tau_forever():
    x_hold = random_states(2, 3, rdot=0.0)
    x_out = random_states(3, 3, rdot=20.0)
    for x in np.vstack([x_hold, x_out]):
        tau = 1.5 * paper_law(x)
        assert constant_rate_duration(x, tau, OMEGA) == np.inf
        assert constant_rate_duration(x, 0.5 * paper_law(x), OMEGA) == 0.0


def test_hill_law_keeps_r_dot_constant_and_is_a_push_at_a_free_maximum():
    def hill_law_rhs(y):
        return hill_rhs(y, constant_rate_tension(y, OMEGA, model="hill"), OMEGA)

    for x0 in random_states(7, 4):
        r0 = np.hypot(*x0[:2])
        c = (x0[0] * x0[2] + x0[1] * x0[3]) / r0
        dt = min(1200.0, 0.5 * r0 / -c) if c < 0 else 1200.0
        end = integrate(x0, dt, hill_law_rhs)
        length, speed = scales(x0, end)
        assert (end[0] * end[2] + end[1] * end[3]) / np.hypot(*end[:2]) == pytest.approx(
            c, abs=1e-8 * speed
        )
        assert np.hypot(*end[:2]) == pytest.approx(r0 + c * dt, abs=1e-8 * length)
    # A free arc's radial maximum: x = (0, 20 km) on the along-track axis with a transverse
    # velocity there; r_ddot of Eq. 7 there is <= 0 exactly when the Hill hold tension is <= 0.
    for eta, u in ((2e4, 5.0), (2e4, -5.0), (-3e4, 0.0)):
        x = np.array([0.0, eta, u, 0.0])
        free = np.array([x[2], x[3], 2 * OMEGA * x[3] + 3 * OMEGA**2 * x[0], -2 * OMEGA * x[2]])
        r_ddot_free = (x[2:] @ x[2:] + x[:2] @ free[2:]) / np.hypot(*x[:2])
        assert constant_rate_tension(x, OMEGA, model="hill") == pytest.approx(
            r_ddot_free, rel=1e-12
        )


PLAN = {"theta0": 2.712762416168874, "switch_times": (3249.5338454715325,)}
"""The paper-model single-arc plan of tau 2, T_f 60 min under a 100 km tether limit."""
PROBLEM = {"v0": 10.0, "tau_max": 2.0, "t_final": 3600.0}


def test_zero_stretch_flies_the_plan():
    flight = fly_with_stretch(**PLAN, **PROBLEM, orbit=ORBIT, start=1000.0, duration=0.0)
    release = release_states([PLAN["theta0"]], [PLAN["switch_times"]], 10.0, 2.0, 3600.0, OMEGA)[0]
    np.testing.assert_allclose(flight.release_state, release, rtol=1e-12, atol=1e-9)
    assert flight.start == flight.end == 1000.0
    assert [p[2] for p in flight.pieces] == ["free", "free", "tension"]


@pytest.mark.parametrize("t_star", [1500.0, 3300.0, 3500.0])
def test_needle_gain_matches_finite_differences(t_star):
    """Gain rate at d = 0: Richardson extrapolation of two forward differences of Delta E in d."""
    base = fly_with_stretch(**PLAN, **PROBLEM, orbit=ORBIT, start=t_star, duration=0.0).delta_e
    d = 0.05
    gains = [
        (
            fly_with_stretch(**PLAN, **PROBLEM, orbit=ORBIT, start=t_star, duration=k * d).delta_e
            - base
        )
        / (k * d)
        for k in (1, 2)
    ]
    fd = 2.0 * gains[0] - gains[1]
    c = costates(
        Plan(PLAN["theta0"], PLAN["switch_times"]), LoftingProblem(**PROBLEM), times=[t_star]
    )
    tension = bool(c.tension[0])
    rate = float(needle_gain_rate(c.states[0], c.costates[0], tension, 2.0, OMEGA))
    assert rate == pytest.approx(fd, rel=1e-4, abs=1e-6 * abs(base))
    assert abs(rate) > 1.0  # the test compares something


def test_hold_at_the_aposhuttle_of_a_plan_at_the_length_limit_loses_to_first_order():
    """The tau 2, T_f 30 min, 20 km plan: its tension arc's aposhuttle is at r = L = 20 km.

    A hold there is admissible (h^2/L^3 within [0, tau_max]) and its first-order gain, negative,
    matches finite differences with steps of milliseconds (longer steps see the curvature).
    """
    theta0, switch_times = -1.38920833076207, (1653.887552326273,)
    problem = {"v0": 10.0, "tau_max": 2.0, "t_final": 1800.0}
    c = costates(Plan(theta0, switch_times), LoftingProblem(**problem), times=[1658.4479200300498])
    x = c.states[0]
    assert np.hypot(*x[:2]) == pytest.approx(20e3, rel=1e-9)
    assert abs(x[:2] @ x[2:]) / np.hypot(*x[:2]) < 1e-6  # r_dot = 0: the aposhuttle
    assert 0.0 <= constant_rate_tension(x, OMEGA) <= 2.0
    assert bool(c.tension[0])
    rate = float(needle_gain_rate(x, c.costates[0], True, 2.0, OMEGA))

    def value(d):
        return fly_with_stretch(
            theta0, switch_times, **problem, orbit=ORBIT, start=float(c.times[0]), duration=d
        ).delta_e

    base = value(0.0)
    g1, g2 = ((value(d) - base) / d for d in (0.002, 0.004))
    assert rate == pytest.approx(2.0 * g1 - g2, rel=1e-5)
    assert rate < -80.0
