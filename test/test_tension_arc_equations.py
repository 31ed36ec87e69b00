"""The named equations of the tension-arc solution against independent quadrature.

Eq. 16 (time of phi), its inverse, Eq. 20 (angle) and Eq. 22 (dt/dphi) are checked
against scipy.integrate.quad of the defining integrals, dt = r dr / sqrt(P(r)) and
dtheta = h dr / (r sqrt(P(r))) with P(r) = -2 tau r^3 + 2 epsilon r^2 - h^2 (Eq. 14),
and the inertial propagator against DOP853 of Eq. 11.
"""

import numpy as np
import pytest
from scipy.integrate import quad, solve_ivp

from tether_planner.tension_arc import (
    angle_since_perishuttle,
    dt_dphi,
    propagate_tension_inertial,
    radius_of_phi,
    shuttle_elements,
    solve_phase,
    time_since_perishuttle,
)

TAU = 2.0
STATES = [(1000.0, 7.66, -46000.0), (500.0, -30.0, 20000.0), (20000.0, 100.0, 3.0e6)]
"""(r (m), r_dot (m/s), h (m^2/s)) of a few arcs, eccentric to near-circular."""
PHASES = [0.2, 0.9, 1.4]
"""Auxiliary angles (rad) below pi/2, where the quadrature runs from perishuttle outward."""


def elements(state):
    r, rdot, h = state
    return shuttle_elements(np.array([r]), np.array([rdot]), np.array([h]), TAU)


def cubic(el, r):
    return -2.0 * TAU * r**3 + 2.0 * el.epsilon[0] * r**2 - el.h[0] ** 2


def quad_from_perishuttle(el, phi, integrand):
    """Integral from beta to r(phi), with r = beta + (r_phi - beta) sin^2 u.

    The substitution removes the endpoint singularity.
    """
    beta, r_phi = el.beta[0], float(radius_of_phi(np.array([phi]), el)[0])

    def f(u):
        r = beta + (r_phi - beta) * np.sin(u) ** 2
        dr = 2.0 * (r_phi - beta) * np.sin(u) * np.cos(u)
        return integrand(r) * dr / np.sqrt(max(cubic(el, r), 1e-300))

    return quad(f, 0.0, 0.5 * np.pi, epsabs=0.0, epsrel=1e-13, limit=200)[0]


@pytest.mark.parametrize("state", STATES)
@pytest.mark.parametrize("phi", PHASES)
def test_eq16_time_matches_quadrature(state, phi):
    el = elements(state)
    expected = quad_from_perishuttle(el, phi, lambda r: r)
    assert time_since_perishuttle(np.array([phi]), el)[0] == pytest.approx(expected, rel=1e-10)


@pytest.mark.parametrize("state", STATES)
@pytest.mark.parametrize("phi", PHASES)
def test_eq20_angle_matches_quadrature(state, phi):
    el = elements(state)
    expected = quad_from_perishuttle(el, phi, lambda r: el.h[0] / r**2 * r)
    assert angle_since_perishuttle(np.array([phi]), el)[0] == pytest.approx(expected, rel=1e-10)


@pytest.mark.parametrize("state", STATES)
def test_eq22_is_the_derivative_of_eq16(state):
    el = elements(state)
    phi = np.linspace(0.1, 3.0, 12)
    step = 1e-6
    numeric = (time_since_perishuttle(phi + step, el) - time_since_perishuttle(phi - step, el)) / (
        2 * step
    )
    np.testing.assert_allclose(dt_dphi(phi, el), numeric, rtol=1e-7)


@pytest.mark.parametrize("state", STATES)
def test_solve_phase_inverts_eq16_over_the_whole_period(state):
    phi = np.linspace(0.0, np.pi, 25, endpoint=False)
    el = shuttle_elements(*(np.full(phi.size, v) for v in state), TAU)  # one arc per target
    t = time_since_perishuttle(phi, el)
    np.testing.assert_allclose(solve_phase(t, el), phi, atol=1e-12)


def test_inertial_propagation_matches_eq11_integrated():
    pos, vel, dt = np.array([1000.0, 300.0]), np.array([20.0, -40.0]), 123.4

    def rhs(_, y):
        r = np.hypot(y[0], y[1])
        return [y[2], y[3], -TAU * y[0] / r, -TAU * y[1] / r]

    ref = solve_ivp(rhs, (0.0, dt), np.r_[pos, vel], method="DOP853", rtol=1e-13, atol=1e-10).y[
        :, -1
    ]
    p, v = propagate_tension_inertial(pos[None], vel[None], [dt], TAU)
    np.testing.assert_allclose(p[0], ref[:2], rtol=0, atol=1e-9 * 1000.0)
    np.testing.assert_allclose(v[0], ref[2:], rtol=0, atol=1e-9 * 100.0)
