"""The two-body model-validity check (issue 8, item 4)."""

import math

import numpy as np
import pytest

from tether_planner import two_body
from tether_planner.evaluation import evaluate
from tether_planner.hill_model import integrate_plan
from tether_planner.orbit import ReferenceOrbit

ORBIT = ReferenceOrbit.from_period(5400.0)


def test_free_flight_keeps_the_ejection_energy_exactly():
    """No tension before release: the payload's Kepler energy is the one it was ejected with."""
    v0, theta0 = 10.0, 0.7
    out = two_body.propagate(theta0, [3000.0], v0=v0, tau_max=2.0, t_final=3000.0, orbit=ORBIT)
    v = np.array([-v0 * math.sin(theta0), ORBIT.speed - v0 * math.cos(theta0)])
    expected = 0.5 * v @ v - ORBIT.mu / ORBIT.radius - ORBIT.energy
    assert out["delta_e"] == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("mass_ratio", [0.0, 1.0])
def test_gravity_free_straight_line_matches_eq_27_28(mass_ratio):
    """With mu -> 0 the separation follows Eq. 27 out and Eq. 28's constant deceleration back."""
    orbit = ReferenceOrbit(radius=7.0e6, mu=1e-6)
    v0, tau, t_sw, t_f = 10.0, 2.0, 100.0, 105.0
    out = two_body.propagate(-math.pi / 2, [t_sw], v0=v0, tau_max=tau, t_final=t_f, orbit=orbit,
                             mass_ratio=mass_ratio)
    dt = t_f - t_sw
    assert out["release_state"][0] == pytest.approx(v0 * t_f - 0.5 * tau * dt**2, rel=1e-9)
    assert out["release_state"][2] == pytest.approx(v0 - tau * dt, rel=1e-9)
    assert abs(out["release_state"][1]) < 1e-6


def test_small_separations_agree_with_the_hill_model():
    """For a plan that stays within a few km the nonlinear problem is the Hill model to O(r/R0)."""
    theta0, switches, tau, t_f = -2.1, (1600.0,), 2.0, 1800.0
    out = two_body.propagate(theta0, switches, v0=1.0, tau_max=tau, t_final=t_f, orbit=ORBIT)
    hill = integrate_plan(theta0, switches, 1.0, tau, t_f, ORBIT.omega, model="hill")[1][-1]
    # The neglected terms are second order: relative size ~ r/R0 (here 2.4 km / 6650 km = 3.6e-4).
    scale = math.hypot(hill[0], hill[1]) / ORBIT.radius
    np.testing.assert_allclose(out["release_state"], hill, rtol=3 * scale)
    assert np.abs(out["release_state"] - hill).max() > 0  # not the same model


def test_model_validity_flags_large_separation_plans():
    single = evaluate(-2.93, [3359.0], v0=10.0, tau_max=5.0, t_final=3600.0)
    ok = two_body.model_validity(single)
    assert ok["linear_model_valid"] is True and ok["linear_model_error"] < two_body.LINEAR_MODEL_TOLERANCE
    # Three tension arcs reaching ~560 km from the orbiter: beyond the linear model's reach.
    far = evaluate(-3.3045, [624.0, 2508.0, 3808.0], v0=10.0, tau_max=5.0, t_final=5400.0)
    assert far.max_tether_length > 4e5
    bad = two_body.model_validity(far)
    assert bad["linear_model_valid"] is False
    assert bad["linear_model_error"] == pytest.approx(
        abs(bad["two_body_delta_e_j_kg"] - far.delta_e) / far.delta_e, rel=1e-12)


def test_mass_ratio_is_validated():
    with pytest.raises(ValueError, match="mass_ratio"):
        two_body.propagate(0.0, [10.0], v0=1.0, tau_max=1.0, t_final=20.0, orbit=ORBIT, mass_ratio=-1.0)
