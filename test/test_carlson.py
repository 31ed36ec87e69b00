"""The compiled Carlson integrals against scipy.special's (an independent implementation, Boost's).

Arguments span 16 decades, with one argument zero (complete integrals, phi = pi/2
in Eq. 16 and 20) and nearly equal arguments (the series branch), over the
argument ranges the arc solutions use: x, y, z >= 0 with at most one zero, p > 0.
R_J is compared for p >= 1e-3 max(x, y, z) (the arcs use p >= 1 >= x, y, z): for p
far below the other arguments both implementations lose digits to cancellation
(they differ by 1e-13 at p = 1e-8, x = 70).
"""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from scipy import special

from tether_planner.carlson import elliprd, elliprf, elliprj

REL_TOL = 1e-13
positive = st.floats(min_value=1e-8, max_value=1e8)
argument = st.one_of(st.just(0.0), positive)


def close(value, reference):
    return abs(value - reference) <= REL_TOL * abs(reference)


@settings(max_examples=400, deadline=None)
@given(argument, positive, positive)
def test_rf_matches_scipy(x, y, z):
    assert close(elliprf(x, y, z), special.elliprf(x, y, z))
    assert close(elliprf(y, x, z), special.elliprf(x, y, z))  # symmetric in all three


@settings(max_examples=400, deadline=None)
@given(argument, positive, positive)
def test_rd_matches_scipy(x, y, z):
    assert close(elliprd(x, y, z), special.elliprd(x, y, z))


@settings(max_examples=400, deadline=None)
@given(argument, positive, positive, positive)
def test_rj_matches_scipy(x, y, z, p):
    assume(p >= 1e-3 * max(x, y, z))
    assert close(elliprj(x, y, z, p), special.elliprj(x, y, z, p))


def test_closed_forms():
    # DLMF 19.20.1-19.20.2 and 19.20.5: R_F(0, 1, 1) = pi/2, R_F(x, x, x) = x^-1/2,
    # R_D(x, x, x) = R_J(x, x, x, x) = x^-3/2; R_J(0, y, y, y) = 3 pi / (4 y^3/2).
    assert elliprf(0.0, 1.0, 1.0) == pytest.approx(math.pi / 2, rel=1e-15)
    for x in (1e-6, 0.3, 7.0, 1e9):
        assert elliprf(x, x, x) == pytest.approx(x**-0.5, rel=1e-15)
        assert elliprd(x, x, x) == pytest.approx(x**-1.5, rel=1e-15)
        assert elliprj(x, x, x, x) == pytest.approx(x**-1.5, rel=1e-15)
        assert elliprj(0.0, x, x, x) == pytest.approx(3 * math.pi / (4 * x**1.5), rel=1e-14)


def test_degenerate_arguments_follow_scipy():
    # Two zero arguments diverge; NaN propagates instead of looping.
    assert elliprf(0.0, 0.0, 1.0) == math.inf == special.elliprf(0.0, 0.0, 1.0)
    assert elliprd(0.0, 0.0, 1.0) == math.inf
    assert math.isnan(elliprf(np.nan, 1.0, 1.0))
    assert math.isnan(elliprj(np.nan, 1.0, 1.0, 1.0))
