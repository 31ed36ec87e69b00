"""Free arcs: the Clohessy-Wiltshire transition matrix (Eq. 9) against Eq. 7 integrated.

Errors are relative to the state's scale L = max(largest separation, largest speed /
Omega) on the numerical reference: position errors over L, velocity errors over
Omega L (Omega converts the CW motion's lengths and speeds into each other, so a state
that is nearly at rest, e.g. a pure along-track offset, is still measured sensibly).
"""

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from tether_planner.free_arc import (
    cw_transition_matrix,
    free_arc_extremes,
    free_arc_rhs,
    propagate_free,
)
from tether_planner.orbit import ReferenceOrbit

OMEGA = ReferenceOrbit.from_period(5400.0).omega


def eq7(t, x, omega):
    """Eq. 7 written out here, independently of free_arc_rhs."""
    return [x[2], x[3], 2.0 * omega * x[3] + 3.0 * omega**2 * x[0], -2.0 * omega * x[2]]


# Subnormal components make the DOP853 reference itself meaningless, so states
# whose scale is below metres/millimetres per second are lifted out of that range.
states = (
    st.tuples(*[st.floats(-1e5, 1e5)] * 2, *[st.floats(-100.0, 100.0)] * 2)
    .map(np.array)
    .filter(lambda x: np.abs(x[:2]).max() > 1e-3 or np.abs(x[2:]).max() > 1e-6)
)
periods = st.floats(3000.0, 20000.0)


@settings(max_examples=25, deadline=None)
@given(x0=states, period=periods)
def test_matches_eq7_over_several_periods(x0, period):
    omega = 2.0 * math.pi / period
    t = np.linspace(0.0, 3.7 * period, 15)
    size = max(np.abs(x0[:2]).max(), np.abs(x0[2:]).max() / omega, 1e-300)
    atol = 1e-15 * size * np.array([1.0, 1.0, omega, omega])
    ref = solve_ivp(
        eq7, (0.0, t[-1]), x0, method="DOP853", rtol=1e-12, atol=atol, t_eval=t, args=(omega,)
    ).y.T
    got = propagate_free(np.broadcast_to(x0, (t.size, 4)), t, omega)
    length = max(
        np.hypot(ref[:, 0], ref[:, 1]).max(), np.hypot(ref[:, 2], ref[:, 3]).max() / omega
    )
    assert np.abs(got[:, :2] - ref[:, :2]).max() <= 1e-9 * length
    assert np.abs(got[:, 2:] - ref[:, 2:]).max() <= 1e-9 * omega * length


def test_rhs_is_eq7():
    x = np.array([1.0, -2.0, 0.3, 0.7])
    np.testing.assert_allclose(free_arc_rhs(x, OMEGA), eq7(0.0, x, OMEGA), rtol=1e-15)


def test_identity_at_zero():
    assert np.array_equal(cw_transition_matrix(OMEGA, 0.0), np.eye(4))


@settings(max_examples=50, deadline=None)
@given(t1=st.floats(-2e4, 2e4), t2=st.floats(-2e4, 2e4))
def test_semigroup(t1, t2):
    # Compare the dimensionless D Phi D^-1, D = diag(1, 1, 1/Omega, 1/Omega): entries then have
    # a common scale, which grows like Omega |t| (the secular along-track drift).
    d = np.diag([1.0, 1.0, 1.0 / OMEGA, 1.0 / OMEGA])
    d_inv = np.linalg.inv(d)
    lhs = d @ cw_transition_matrix(OMEGA, t2) @ cw_transition_matrix(OMEGA, t1) @ d_inv
    rhs = d @ cw_transition_matrix(OMEGA, t1 + t2) @ d_inv
    scale = 10.0 + 6.0 * OMEGA * (abs(t1) + abs(t2))
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-14 * scale)


def test_batched_matrices_equal_single():
    dts = np.array([0.0, 10.0, 5400.0, -300.0])
    batch = cw_transition_matrix(OMEGA, dts)
    assert batch.shape == (4, 4, 4)
    for k, dt in enumerate(dts):
        assert np.array_equal(batch[k], cw_transition_matrix(OMEGA, dt))


def test_max_separation_vs_dense_sampling():
    rng = np.random.default_rng(3)
    x0 = np.column_stack([rng.normal(0, 1e3, (20, 2)), rng.normal(0, 5.0, (20, 2))])
    dts = rng.uniform(10.0, 2.0 * 5400.0, 20)
    got = free_arc_extremes(x0, dts, OMEGA)[0]
    for k in range(20):
        t = np.linspace(0.0, dts[k], 200001)
        y = propagate_free(np.broadcast_to(x0[k], (t.size, 4)), t, OMEGA)
        dense = np.hypot(y[:, 0], y[:, 1]).max()
        # The dense grid can only under-estimate; its miss is <= |r_dot|max * step ~ 1e-6 relative.
        assert dense * (1 - 1e-12) <= got[k] <= dense * (1 + 1e-6)
