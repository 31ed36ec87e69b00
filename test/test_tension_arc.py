"""Full-tension arcs: the analytic solution (Eq. 12-22) against numerical integration.

The reference is scipy's DOP853 (rtol 1e-12, absolute tolerances 1e-15 of the
scales below) applied to ``tension_arc_rhs``, the paper's tension model in the
rotating frame (Eq. 3 without the gravity-gradient part of the Omega^2 terms).

Error measure ("relative to the state's scale"): position errors are divided by
L = alpha, the aposhuttle radius (the largest separation the arc can reach, here the
largest root of the Eq. 14 cubic found with numpy.roots, independently of the code
under test); velocity errors by V = sqrt(2 epsilon) + Omega alpha, an upper bound of
the rotating-frame speed on the arc (inertial speed <= sqrt(2 epsilon) by Eq. 12,
plus the frame velocity Omega r <= Omega alpha).
"""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from tether_planner.orbit import ReferenceOrbit
from tether_planner.tension_arc import (
    RADIAL_BETA_RATIO,
    peak_reel_in_radius,
    propagate_tension,
    shuttle_elements,
    tension_arc_extremes,
    tension_arc_rhs,
)

OMEGA = ReferenceOrbit.from_period(5400.0).omega
TOL = 1e-9
"""Required agreement with the numerical reference, relative to L and V (see module doc)."""
RTOL_ODE = 1e-12


# --- independent helpers (no code under test) ---------------------------------------------


def inertial(x, omega):
    """Rotating state -> (position, inertial velocity) at an instant when the axes coincide."""
    x = np.asarray(x, dtype=float)
    return x[:2], np.array([x[2] - omega * x[1], x[3] + omega * x[0]])


def rotating_state(position, velocity, omega):
    """Inverse of :func:`inertial` at the instant the axes coincide."""
    return np.array(
        [
            position[0],
            position[1],
            velocity[0] + omega * position[1],
            velocity[1] - omega * position[0],
        ]
    )


def integrals(x, tau, omega):
    """Epsilon (Eq. 12, m^2/s^2) and h (Eq. 13, m^2/s) of rotating-frame states (..., 4)."""
    x = np.asarray(x, dtype=float)
    vx, vy = x[..., 2] - omega * x[..., 1], x[..., 3] + omega * x[..., 0]
    r = np.hypot(x[..., 0], x[..., 1])
    return 0.5 * (vx**2 + vy**2) + tau * r, x[..., 0] * vy - x[..., 1] * vx


def scales(x0, tau, omega):
    """(L, V): aposhuttle radius (m) and rotating-frame speed bound (m/s); see module doc."""
    eps, h = integrals(x0, tau, omega)
    roots = np.roots([-2.0 * tau, 2.0 * eps, 0.0, -(h**2)])
    alpha = max(
        float(np.max(roots[np.abs(roots.imag) <= 1e-9 * abs(roots).max()].real)),
        float(np.hypot(x0[0], x0[1])),
    )
    return alpha, math.sqrt(2.0 * eps) + omega * alpha


def ode(x0, tau, omega, t_end, t_eval=None, events=None):
    """DOP853 of the paper's rotating-frame tension model from x0 over [0, t_end]."""
    length, speed = scales(x0, tau, omega)
    atol = 1e-15 * np.array([length, length, speed, speed])
    return solve_ivp(
        lambda t, x: tension_arc_rhs(x, tau, omega),
        (0.0, t_end),
        np.asarray(x0, float),
        method="DOP853",
        rtol=RTOL_ODE,
        atol=atol,
        t_eval=t_eval,
        events=events,
        dense_output=events is not None,
    )


def relative_errors(analytic, reference, x0, tau, omega):
    """Largest position and velocity errors over samples, relative to L and V."""
    length, speed = scales(x0, tau, omega)
    diff = np.abs(np.asarray(analytic) - np.asarray(reference))
    return diff[..., :2].max() / length, diff[..., 2:].max() / speed


def shuttle_period(x0, tau, omega):
    """Eq. 19 period of the arc through x0 (s), via the code under test's elements."""
    eps, h = integrals(x0, tau, omega)
    pos, vel = inertial(x0, omega)
    r = float(np.hypot(*pos))
    el = shuttle_elements(r, float(pos @ vel) / r, h, tau)
    return float(el.period)


def state_from_polar(r, angle, radial_speed, tangential_speed, omega):
    """Rotating-frame state at r (m), polar angle (rad), inertial r_dot and r theta_dot (m/s)."""
    u = np.array([math.cos(angle), math.sin(angle)])
    n = np.array([-u[1], u[0]])
    return rotating_state(r * u, radial_speed * u + tangential_speed * n, omega)


def compare_with_ode(x0, tau, omega, t_end, samples=9):
    t = np.linspace(0.0, t_end, samples)
    ref = ode(x0, tau, omega, t_end, t_eval=t).y.T
    got = propagate_tension(np.broadcast_to(x0, (t.size, 4)), t, tau, omega)
    return relative_errors(got, ref, x0, tau, omega)


# --- random states -------------------------------------------------------------------------


@st.composite
def arc_cases(draw):
    """A rotating-frame state, tau (m/s^2) and orbit rate (rad/s) spanning the planner's range."""
    r = 10.0 ** draw(st.floats(-1.0, 5.0))
    v = 10.0 ** draw(st.floats(-2.0, 2.7))
    tau = 10.0 ** draw(st.floats(-1.0, 1.0))
    period = draw(st.floats(3000.0, 20000.0))
    a, b = draw(st.floats(-math.pi, math.pi)), draw(st.floats(-math.pi, math.pi))
    x0 = np.array([r * math.cos(a), r * math.sin(a), v * math.cos(b), v * math.sin(b)])
    return x0, tau, 2.0 * math.pi / period


MAX_ERRORS = {"position": 0.0, "velocity": 0.0}


@settings(max_examples=40, deadline=None)
@given(case=arc_cases(), periods=st.floats(2.0, 4.0))
def test_matches_ode_for_random_states(case, periods):
    x0, tau, omega = case
    ep, ev = compare_with_ode(x0, tau, omega, periods * shuttle_period(x0, tau, omega))
    MAX_ERRORS["position"] = max(MAX_ERRORS["position"], ep)
    MAX_ERRORS["velocity"] = max(MAX_ERRORS["velocity"], ev)
    assert ep < TOL and ev < TOL, (ep, ev)


@pytest.mark.parametrize("transverse", [-6.29e-4, -3e-4, 0.0, 3e-5])
def test_near_radial_arcs_either_side_of_the_radial_threshold(transverse):
    """The state hypothesis found (r = 1 m, r_dot = 501 m/s, beta/alpha = 1e-11): 1.2e-6 off.

    That was the radial branch at the old threshold (1e-11); beta/alpha here spans 7e-15 to
    1e-11, both branches of RADIAL_BETA_RATIO = 4e-15.
    """
    x0, tau, omega = np.array([1.0, 0.0, 501.18723363, transverse]), 1.0, 0.0006294515434962519
    ep, ev = compare_with_ode(x0, tau, omega, 2.0 * shuttle_period(x0, tau, omega))
    assert ep < TOL and ev < TOL, (ep, ev)


def test_report_max_random_error():
    """Prints the worst relative errors of the hypothesis run above (run with -s to see)."""
    print(
        f"\ntension arc vs DOP853, worst relative error: position {MAX_ERRORS['position']:.2e}, "
        f"velocity {MAX_ERRORS['velocity']:.2e}"
    )


@settings(max_examples=30, deadline=None)
@given(case=arc_cases(), fractions=st.lists(st.floats(0.0, 7.0), min_size=1, max_size=8))
def test_conserves_epsilon_and_h(case, fractions):
    """Elliptic arcs conserve Eq. 12 and Eq. 13 to rounding.

    Arcs the kernel treats as radial (perishuttle below RADIAL_BETA_RATIO of the aposhuttle) are
    left out: there it drops h and its transverse energy by design, an O(beta) approximation
    (found by hypothesis: h = 1.2e-12 L V at x0 = (0.18 m, 0, 422 m/s, 0)); their agreement with
    DOP853 is test_matches_ode_for_random_states'.
    """
    x0, tau, omega = case
    eps0, h0 = integrals(x0, tau, omega)
    r0 = math.hypot(x0[0], x0[1])
    rdot0 = (x0[0] * x0[2] + x0[1] * x0[3]) / r0
    el = shuttle_elements(np.array([r0]), np.array([rdot0]), np.array([h0]), tau)
    assume(el.beta[0] > RADIAL_BETA_RATIO * el.alpha[0])
    t = np.array(fractions) * shuttle_period(x0, tau, omega)
    out = propagate_tension(np.broadcast_to(x0, (t.size, 4)), t, tau, omega)
    eps, h = integrals(out, tau, omega)
    length, speed = scales(x0, tau, omega)
    assert np.max(np.abs(eps - eps0)) <= 1e-12 * eps0
    # h vanishes on radial arcs, so it is measured against its largest possible value L*V.
    assert np.max(np.abs(h - h0)) <= 1e-12 * length * speed


def perishuttle_event(t, x):
    """R r_dot; crosses zero upward at each perishuttle (r_dot is frame independent)."""
    return x[0] * x[2] + x[1] * x[3]


perishuttle_event.direction = 1.0


@settings(max_examples=20, deadline=None)
@given(case=arc_cases())
def test_period_eq19_matches_measured_perishuttle_passages(case):
    x0, tau, omega = case
    period = shuttle_period(x0, tau, omega)
    res = ode(x0, tau, omega, 3.2 * period, events=perishuttle_event)
    passages = res.t_events[0]
    assert passages.size >= 3
    measured = np.diff(passages)
    assert np.max(np.abs(measured - period)) <= 1e-9 * period


def radial_acceleration_event(tau, omega):
    """d(r_dot)/dt from the ODE's own rhs; crosses zero upward where -r_dot peaks."""

    def event(t, x):
        a = tension_arc_rhs(x, tau, omega)
        r2 = x[0] ** 2 + x[1] ** 2
        return (x[2] ** 2 + x[3] ** 2 + x[0] * a[2] + x[1] * a[3]) / math.sqrt(r2) - (
            x[0] * x[2] + x[1] * x[3]
        ) ** 2 / r2**1.5

    event.direction = 1.0
    return event


@settings(max_examples=20, deadline=None)
@given(case=arc_cases())
def test_peak_reel_in_radius_eq30_matches_numerical_peak(case):
    x0, tau, omega = case
    period = shuttle_period(x0, tau, omega)
    res = ode(x0, tau, omega, 1.5 * period, events=radial_acceleration_event(tau, omega))
    _, h = integrals(x0, tau, omega)
    expected = float(peak_reel_in_radius(h, tau))
    # Near-radial arcs peak within a micro-fraction of the aposhuttle distance of the
    # orbiter, where the DOP853 reference itself cannot place the event (a 1 m start at
    # 316 m/s peaks 1.6 cm out); the tiny-h edge-case tests below cover those arcs.
    assume(expected > 1e-5 * scales(x0, tau, omega)[0])
    assert res.t_events[0].size >= 1
    for t_event, y in zip(res.t_events[0], res.y_events[0], strict=True):
        # r is not stationary at the event, so the ODE's phase error (~ rtol * elapsed time)
        # moves the numerical r by |r_dot| times it; that matters only for tiny h.
        rdot = (y[0] * y[2] + y[1] * y[3]) / math.hypot(y[0], y[1])
        assert (
            abs(math.hypot(y[0], y[1]) - expected)
            <= 1e-8 * expected + abs(rdot) * 10 * RTOL_ODE * t_event
        )
    # The extremes routine reports the same peak when the arc passes it inward.
    t_peak = float(res.t_events[0][0])
    ext = tension_arc_extremes(x0[None], [t_peak + 0.01 * period], tau, omega)
    y = res.y_events[0][0]
    reel = -(y[0] * y[2] + y[1] * y[3]) / math.hypot(y[0], y[1])
    length, speed = scales(x0, tau, omega)
    assert abs(ext["reel_max"][0] - reel) <= 1e-9 * speed
    assert abs(ext["reel_radius"][0] - expected) <= 1e-9 * expected
    assert abs(ext["reel_time"][0] - t_peak) <= 1e-6 * period


# --- edge cases ------------------------------------------------------------------------------


def bounce_reference(s0, sdot0, tau, t):
    """Exact 1-D motion s_ddot = -tau sign(s), stepped from one origin crossing to the next."""
    s, sdot, clock = float(s0), float(sdot0), 0.0
    while True:
        # Side the payload is on (or is heading to, when at the origin); time to the next crossing.
        side = math.copysign(1.0, s) if s != 0.0 else math.copysign(1.0, sdot)
        u, w = side * s, side * sdot  # distance from the origin and its rate, on that side
        to_origin = (w + math.sqrt(w * w + 2.0 * tau * u)) / tau
        if clock + to_origin >= t or to_origin == 0.0 and w == 0.0:
            dt = t - clock
            return side * (u + w * dt - 0.5 * tau * dt * dt), side * (w - tau * dt)
        clock += to_origin
        s, sdot = 0.0, side * (w - tau * to_origin)


@pytest.mark.parametrize("s0, sdot0", [(0.0, 7.0), (150.0, 0.0), (-80.0, 12.0), (2000.0, -30.0)])
def test_h_zero_is_the_exact_bouncing_line(s0, sdot0):
    tau, omega, direction = 1.5, OMEGA, 0.3
    u = np.array([math.cos(direction), math.sin(direction)])
    # Inertial velocity along u: the rotating-frame velocity then has h = 0 exactly.
    x0 = rotating_state(s0 * u, sdot0 * u, omega)
    v_center = math.sqrt(sdot0**2 + 2.0 * tau * abs(s0))
    times = np.linspace(0.0, 5.5 * 4.0 * v_center / tau, 23)
    got = propagate_tension(np.broadcast_to(x0, (times.size, 4)), times, tau, omega)
    expected = []
    for t in times:
        s, sdot = bounce_reference(s0, sdot0, tau, t)
        c, sn = math.cos(-omega * t), math.sin(-omega * t)
        rot = np.array([[c, -sn], [sn, c]])  # inertial axes -> rotating axes, t after coincidence
        expected.append(rotating_state(rot @ (s * u), rot @ (sdot * u), omega))
    ep, ev = relative_errors(got, np.array(expected), x0, tau, omega)
    assert ep < 1e-12 and ev < 1e-12, (ep, ev)


def origin_event(direction):
    """Signed distance along the fixed inertial line, in rotating coordinates at time t."""

    def event(t, x):
        c, s = math.cos(OMEGA * t), math.sin(OMEGA * t)
        return (c * x[0] - s * x[1]) * direction[0] + (s * x[0] + c * x[1]) * direction[1]

    return event


def test_h_zero_matches_ode_integrated_piecewise_between_origin_passages():
    """The ODE's direction is discontinuous at r = 0, so it is restarted at each passage."""
    tau, s0, sdot0 = 2.0, 500.0, 10.0
    u = np.array([0.6, -0.8])
    x0 = rotating_state(s0 * u, sdot0 * u, OMEGA)
    t_end = 3.3 * 4.0 * math.sqrt(sdot0**2 + 2.0 * tau * s0) / tau
    event = origin_event(u)
    event.terminal = True
    t, x = 0.0, x0.copy()
    while t < t_end:
        res = ode(x, tau, OMEGA, t_end - t, events=event)
        if res.status != 1:
            x = res.y[:, -1]
            break
        t += float(res.t_events[0][-1])
        x = res.y_events[0][-1].copy()
        # Restart just past the crossing with the state on the crossing (s = 0 exactly).
        x[:2] = 0.0
        res = ode(x, tau, OMEGA, min(1e-9, t_end - t))
        t += 1e-9
        x = res.y[:, -1]
    got = propagate_tension(x0, t_end, tau, OMEGA)
    ep, ev = relative_errors(got, x, x0, tau, OMEGA)
    assert ep < TOL and ev < TOL, (ep, ev)


@pytest.mark.parametrize("h_relative", [1e-6, 1e-8, 1e-10])
def test_tiny_h_matches_ode(h_relative):
    """H = h_relative * r * v: the payload swings past the orbiter almost on a line."""
    tau, r, v = 2.0, 3000.0, 40.0
    x0 = state_from_polar(r, 0.7, -v * math.sqrt(1.0 - h_relative**2), v * h_relative, OMEGA)
    ep, ev = compare_with_ode(x0, tau, OMEGA, 3.0 * shuttle_period(x0, tau, OMEGA))
    assert ep < TOL and ev < TOL, (ep, ev)


@pytest.mark.parametrize("apsis", ["perishuttle", "aposhuttle"])
def test_start_exactly_at_an_apsis(apsis):
    tau, r = 2.0, 800.0
    v_circ = math.sqrt(tau * r)
    x0 = state_from_polar(
        r, -2.0, 0.0, {"perishuttle": 2.5, "aposhuttle": 0.3}[apsis] * v_circ, OMEGA
    )
    ep, ev = compare_with_ode(x0, tau, OMEGA, 3.0 * shuttle_period(x0, tau, OMEGA))
    assert ep < TOL and ev < TOL, (ep, ev)


@pytest.mark.parametrize("speed_ratio, tol", [(1.0 + 1e-3, TOL), (1.0, 3e-8)])
def test_near_circular_arc(speed_ratio, tol):
    """Circular tension motion (alpha = beta) is a double root of the Eq. 14 cubic.

    A double root moves by ~sqrt(machine epsilon) under roundoff in epsilon, so the
    exactly circular case is only good to ~1e-8 relative (a known limitation of
    computing alpha, beta from epsilon); slightly off circular it meets 1e-9.
    """
    tau, r = 2.0, 800.0
    x0 = state_from_polar(r, -2.0, 0.0, speed_ratio * math.sqrt(tau * r), OMEGA)
    ep, ev = compare_with_ode(x0, tau, OMEGA, 3.0 * 2.0 * math.pi * math.sqrt(r / tau))
    assert ep < tol and ev < tol, (ep, ev)


def test_arc_spanning_fifty_periods():
    tau = 1.0
    x0 = state_from_polar(5000.0, 1.0, 30.0, 20.0, OMEGA)
    ep, ev = compare_with_ode(x0, tau, OMEGA, 50.3 * shuttle_period(x0, tau, OMEGA), samples=6)
    assert ep < TOL and ev < TOL, (ep, ev)


@pytest.mark.parametrize("r0", [0.0, 1e-9, 1e-4])
def test_start_at_the_orbiter_moving(r0):
    tau = 2.0
    x0 = np.array([r0, 0.0, 3.0, 4.0])
    if r0 == 0.0:
        # Radial from the origin: the bouncing line through the
        # orbiter along the inertial velocity.
        _, vel = inertial(x0, OMEGA)
        speed = float(np.hypot(*vel))
        t = 0.37 * 4.0 * speed / tau + 3.0 * 4.0 * speed / tau
        s, sdot = bounce_reference(0.0, speed, tau, t)
        c, sn = math.cos(-OMEGA * t), math.sin(-OMEGA * t)
        rot = np.array([[c, -sn], [sn, c]])
        expected = rotating_state(rot @ (s * vel / speed), rot @ (sdot * vel / speed), OMEGA)
        ep, ev = relative_errors(propagate_tension(x0, t, tau, OMEGA), expected, x0, tau, OMEGA)
    else:
        ep, ev = compare_with_ode(x0, tau, OMEGA, 3.4 * 4.0 * 5.0 / tau)
    assert ep < TOL and ev < TOL, (ep, ev)


def test_at_rest_at_the_orbiter_stays_there():
    out = propagate_tension(np.zeros(4), 100.0, 2.0, OMEGA)
    assert np.array_equal(out, np.zeros(4))


@pytest.mark.parametrize(
    "x0",
    [
        [100.0, 0.0, 0.0, 0.0],
        [0.0, 0.0, 3.0, 4.0],
        [-250.0, 4e3, 12.0, -7.0],
        [1e-9, 0.0, 3.0, 4.0],
    ],
)
def test_zero_duration_returns_the_state_unchanged(x0):
    x0 = np.array(x0)
    assert np.array_equal(propagate_tension(x0, 0.0, 2.0, OMEGA), x0)
    batch = propagate_tension(np.stack([x0, x0]), np.array([0.0, 1.0]), 2.0, OMEGA)
    assert np.array_equal(batch[0], x0)


def test_radial_reel_in_peak_is_at_the_next_origin_passage():
    """Starting at the orbiter outbound, -r_dot is largest when the payload comes back in.

    Over a short arc that does not return to the orbiter, the largest -r_dot is the
    end point's; over a full out-and-back it is the speed at the orbiter.
    """
    tau, speed = 2.0, 5.0
    x0 = rotating_state(np.zeros(2), np.array([speed, 0.0]), OMEGA)
    back = 2.0 * speed / tau  # time to return to the orbiter (s)
    short = tension_arc_extremes(x0[None], [0.6 * back], tau, OMEGA)
    assert short["reel_max"][0] == pytest.approx(tau * 0.6 * back - speed, rel=1e-12)
    assert short["reel_time"][0] == pytest.approx(0.6 * back, rel=1e-12)
    full = tension_arc_extremes(x0[None], [1.2 * back], tau, OMEGA)
    assert full["reel_max"][0] == pytest.approx(speed, rel=1e-12)
    assert full["reel_time"][0] == pytest.approx(back, rel=1e-12)
    assert full["reel_radius"][0] == 0.0


def test_batch_equals_single_calls():
    rng = np.random.default_rng(7)
    states = np.column_stack([rng.normal(0, 1e3, (6, 2)), rng.normal(0, 10, (6, 2))])
    states[0, :2] = 0.0
    dts = rng.uniform(0, 500, 6)
    batch = propagate_tension(states, dts, 2.0, OMEGA)
    single = np.array(
        [propagate_tension(s, d, 2.0, OMEGA) for s, d in zip(states, dts, strict=True)]
    )
    # Newton may take a different number of steps in a batch; the results agree to roundoff.
    np.testing.assert_allclose(batch, single, rtol=0, atol=1e-12 * np.abs(single).max())
