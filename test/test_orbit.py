"""Reference orbit and release energy: Eq. 24, Eq. 25 and the released two-body orbit."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tether_planner.orbit import (
    MU_EARTH,
    ReferenceOrbit,
    delta_e,
    delta_e_exact,
    delta_e_gradient,
    released_orbit,
)

ORBIT = ReferenceOrbit.from_period(5400.0)

directions = (
    st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda d: max(map(abs, d)) > 0.1).map(np.array)
)


@settings(max_examples=30, deadline=None)
@given(d=directions)
def test_eq25_is_eq24_to_second_order(d):
    """Scaling a state by s, Eq. 24 - E_circ - Eq. 25 scales like s^3 (difference third order)."""
    base = d * np.array([1e4, 1e4, 10.0, 10.0])  # (m, m, m/s, m/s)
    scales = np.array([1.0, 2.0, 4.0])
    diffs = np.array(
        [float(delta_e_exact(s * base, ORBIT) - delta_e(s * base, ORBIT)) for s in scales]
    )
    # Position third-order term ~ mu rho^3 / R0^4 ~ 1e-3 J/kg here, far above the roundoff of
    # Eq. 24 (~1e-16 * V0^2 ~ 1e-8 J/kg), unless rho is tiny; then only the bound applies.
    bound = 2.0 * MU_EARTH * (4.0 * np.abs(base[:2]).max()) ** 3 / ORBIT.radius**4 + 1e-7
    assert np.all(np.abs(diffs) <= bound)
    if abs(diffs[0]) > 1e-5:
        ratios = diffs[1:] / diffs[:-1]
        np.testing.assert_allclose(ratios, 8.0, rtol=0.05)


def test_delta_e_of_the_origin_is_zero():
    assert delta_e(np.zeros(4), ORBIT) == 0.0
    assert abs(delta_e_exact(np.zeros(4), ORBIT)) <= 1e-15 * abs(ORBIT.energy)


@settings(max_examples=30, deadline=None)
@given(d=directions)
def test_gradient_vs_central_differences(d):
    x = d * np.array([1e4, 1e4, 50.0, 50.0])
    # Eq. 25 is quadratic, so central differences are exact for any step; large steps keep
    # the roundoff (~1e-16 |Delta E| / h) far below the tolerance.
    steps = np.array([1.0, 1.0, 1e-2, 1e-2])
    fd = np.array(
        [
            (delta_e(x + h * e, ORBIT) - delta_e(x - h * e, ORBIT)) / (2 * h)
            for h, e in zip(steps, np.eye(4), strict=True)
        ]
    )
    np.testing.assert_allclose(delta_e_gradient(x, ORBIT), fd, rtol=1e-6, atol=1e-6)


def cartesian_apsides(state, orbit):
    """Apsis radii from the Cartesian position and velocity in an Earth-centred inertial frame.

    The orbiter sits at (R0, 0) moving at (0, V0); the payload at (R0 + rho, eta) with the
    inertial velocity of Eq. 24's geometry: radial rho_dot - Omega eta, tangential
    V0 + eta_dot + Omega rho, taken along the local radial/tangential directions of the payload.
    """
    rho, eta, rho_dot, eta_dot = state
    omega = orbit.omega
    # Eq. 24 keeps the payload on the orbiter's radial line (eta only enters through velocity).
    pos = np.array([orbit.radius + rho, 0.0])
    vel = np.array([rho_dot - omega * eta, orbit.speed + eta_dot + omega * rho])
    r, v2 = np.linalg.norm(pos), vel @ vel
    energy = 0.5 * v2 - MU_EARTH / r
    h = pos[0] * vel[1] - pos[1] * vel[0]
    a = -MU_EARTH / (2.0 * energy)
    e_vec = ((v2 - MU_EARTH / r) * pos - (pos @ vel) * vel) / MU_EARTH
    e = np.linalg.norm(e_vec)
    return energy, a * (1 + e), a * (1 - e), h


@pytest.mark.parametrize(
    "state",
    [
        [0.0, 0.0, 0.0, 0.0],
        [1e4, -5e4, 30.0, 200.0],
        [-2e3, 1e5, -80.0, -150.0],
        [5e3, 0.0, 400.0, 0.0],
    ],
)
def test_released_orbit_vs_cartesian_elements(state):
    got = released_orbit(np.array(state), ORBIT)
    energy, apo, peri, _ = cartesian_apsides(np.array(state), ORBIT)
    assert got.energy == pytest.approx(energy, rel=1e-12)
    # Near-circular orbits make apo - peri ill-conditioned; compare
    # against the semi-major axis scale.
    a = 0.5 * (apo + peri)
    assert abs(got.apogee_radius - apo) <= 1e-9 * a
    assert abs(got.perigee_radius - peri) <= 1e-9 * a


def test_escape_has_infinite_apogee():
    got = released_orbit(np.array([0.0, 0.0, 0.0, 0.5 * ORBIT.speed]), ORBIT)
    assert got.energy > 0.0 and math.isinf(got.apogee_radius)
    assert got.perigee_radius == pytest.approx(ORBIT.radius, rel=1e-12)


@pytest.mark.parametrize("period", [600.0, 5400.0, 86164.0, 1.0e6])
def test_from_period_round_trip(period):
    orbit = ReferenceOrbit.from_period(period)
    assert orbit.period == pytest.approx(period, rel=1e-14)
    # Independent: Kepler's third law and circular speed.
    assert orbit.radius**3 == pytest.approx(MU_EARTH * (period / (2 * math.pi)) ** 2, rel=1e-14)
    assert orbit.speed == pytest.approx(2 * math.pi * orbit.radius / period, rel=1e-14)
    assert orbit.energy == pytest.approx(-0.5 * orbit.speed**2, rel=1e-14)


@pytest.mark.parametrize("period", [599.0, 1.0e6 + 1, math.nan, math.inf])
def test_from_period_rejects_out_of_range(period):
    with pytest.raises(ValueError, match="orbit_period"):
        ReferenceOrbit.from_period(period)
