"""The two-body model-validity check (issue 8, item 4)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tether_planner import two_body
from tether_planner.evaluation import evaluate
from tether_planner.hill_model import integrate_plan
from tether_planner.orbit import ReferenceOrbit
from tether_planner.problem import LoftingProblem, Plan
from tether_planner.trajectory import Arc

ORBIT = ReferenceOrbit.from_period(5400.0)


def test_free_flight_keeps_the_ejection_energy_exactly():
    """No tension before release: the payload's Kepler energy is the one it was ejected with."""
    v0, theta0 = 10.0, 0.7
    out = two_body.propagate(
        Plan(theta0, [3000.0]), LoftingProblem(v0=v0, tau_max=2.0, t_final=3000.0)
    )
    v = np.array([-v0 * math.sin(theta0), ORBIT.speed - v0 * math.cos(theta0)])
    expected = 0.5 * v @ v - ORBIT.mu / ORBIT.radius - ORBIT.energy
    assert out["delta_e"] == pytest.approx(expected, rel=1e-9)


@pytest.mark.parametrize("mass_ratio", [0.0, 1.0])
def test_gravity_free_straight_line_matches_eq_27_28(mass_ratio):
    """With mu -> 0 the separation follows Eq. 27 out and Eq. 28's constant deceleration back."""
    orbit = ReferenceOrbit(radius=7.0e6, mu=1e-6)
    v0, tau, t_sw, t_f = 10.0, 2.0, 100.0, 105.0
    out = two_body.propagate(
        Plan(-math.pi / 2, [t_sw]),
        LoftingProblem(v0=v0, tau_max=tau, t_final=t_f),
        mass_ratio=mass_ratio,
        orbit=orbit,
    )
    dt = t_f - t_sw
    assert out["release_state"][0] == pytest.approx(v0 * t_f - 0.5 * tau * dt**2, rel=1e-9)
    assert out["release_state"][2] == pytest.approx(v0 - tau * dt, rel=1e-9)
    assert abs(out["release_state"][1]) < 1e-6


def test_small_separations_agree_with_the_hill_model():
    """For a plan that stays within a few km the nonlinear problem is the Hill model to O(r/R0)."""
    theta0, switches, tau, t_f = -2.1, (1600.0,), 2.0, 1800.0
    problem = LoftingProblem(v0=1.0, tau_max=tau, t_final=t_f)
    out = two_body.propagate(Plan(theta0, switches), problem)
    hill = integrate_plan(Plan(theta0, switches), problem, model="hill")[1][-1]
    # The neglected terms are second order: relative size ~ r/R0 (here 2.4 km / 6650 km = 3.6e-4).
    scale = math.hypot(hill[0], hill[1]) / ORBIT.radius
    np.testing.assert_allclose(out["release_state"], hill, rtol=3 * scale)
    assert np.abs(out["release_state"] - hill).max() > 0  # not the same model


def test_model_validity_flags_large_separation_plans():
    single = evaluate(Plan(-2.93, [3359.0]), LoftingProblem(v0=10.0, tau_max=5.0, t_final=3600.0))
    ok = two_body.model_validity(single)
    assert (
        ok["linear_model_valid"] is True
        and ok["linear_model_error"] < two_body.LINEAR_MODEL_TOLERANCE
    )
    # Three tension arcs reaching ~560 km from the orbiter: beyond the linear model's reach.
    far = evaluate(
        Plan(-3.3045, [624.0, 2508.0, 3808.0]),
        LoftingProblem(v0=10.0, tau_max=5.0, t_final=5400.0),
    )
    assert far.max_tether_length > 4e5
    bad = two_body.model_validity(far)
    assert bad["linear_model_valid"] is False
    assert bad["linear_model_error"] == pytest.approx(
        abs(bad["two_body_delta_e_j_kg"] - far.delta_e) / far.delta_e, rel=1e-12
    )


def test_mass_ratio_is_validated():
    with pytest.raises(ValueError, match="mass_ratio"):
        two_body.propagate(
            Plan(0.0, [10.0]), LoftingProblem(v0=1.0, tau_max=1.0, t_final=20.0), mass_ratio=-1.0
        )


# The tightest DOP853 scipy allows: at the module's RTOL = 1e-12 the integrator itself drifts by
# ~1e-9 (relative) over 2.4 revolutions of an eccentric orbit, 300 times the closed form's error.
REF_RTOL, REF_ATOL = 100 * np.finfo(float).eps, 1e-9


def _two_body_rhs(mu, payload_acc, orbiter_acc):
    """[r_p, v_p, r_o, v_o]_dot written out independently of the module.

    Inverse-square gravity on both bodies, the tether pulling them together (payload by
    payload_acc, orbiter by orbiter_acc).
    """

    def rhs(t, y):
        xp, yp, vxp, vyp, xo, yo, vxo, vyo = y
        gp, go = mu / math.hypot(xp, yp) ** 3, mu / math.hypot(xo, yo) ** 3
        d = np.array([xp - xo, yp - yo])
        u = d / np.linalg.norm(d) if d.any() else d
        return [
            vxp,
            vyp,
            -gp * xp - payload_acc * u[0],
            -gp * yp - payload_acc * u[1],
            vxo,
            vyo,
            -go * xo + orbiter_acc * u[0],
            -go * yo + orbiter_acc * u[1],
        ]

    return rhs


def _dop853(rhs, t_span, y0, rtol=REF_RTOL, atol=REF_ATOL):
    res = solve_ivp(rhs, t_span, y0, method="DOP853", rtol=rtol, atol=atol)
    assert res.success
    return res.y[:, -1]


def _dop853_kepler(r0, v0, dt, mu):
    """Independent reference: one body under inverse-square gravity, integrated numerically."""

    def rhs(t, y):
        g = -mu / math.hypot(y[0], y[1]) ** 3
        return [y[2], y[3], g * y[0], g * y[1]]

    y = _dop853(rhs, (0.0, dt), [*r0, *v0])
    return y[:2], y[2:]


# (speed factor on the circular speed, flight-path angle (rad), duration in reference periods)
KEPLER_CASES = [
    (1.0, 0.0, 0.3),
    (1.02, 0.3, 0.97),
    (0.9, -0.5, 2.4),
    (1.2, 1.0, 1.6),
    (1.5, 0.2, 0.4),
    (1.0, 0.0, -0.6),
]


@pytest.mark.parametrize("speed, gamma, periods", KEPLER_CASES)
def test_kepler_propagation_matches_dop853(speed, gamma, periods):
    """Closed-form Kepler flight (circular, elliptic, hyperbolic; both ways) against the ODE."""
    r0 = np.array([ORBIT.radius, 0.0])
    v0 = speed * ORBIT.speed * np.array([math.sin(gamma), math.cos(gamma)])
    dt = periods * 2.0 * math.pi / ORBIT.omega
    r, v = two_body.kepler_propagate(r0[None], v0[None], dt, ORBIT.mu)
    r_ref, v_ref = _dop853_kepler(r0, v0, dt, ORBIT.mu)
    assert np.linalg.norm(r[0] - r_ref) <= 1e-10 * np.linalg.norm(r_ref)
    assert np.linalg.norm(v[0] - v_ref) <= 1e-10 * np.linalg.norm(v_ref)


def test_kepler_propagation_is_vectorised_over_bodies():
    """Several bodies in one call give what each gives alone."""
    states = [
        (np.array([ORBIT.radius, 1e4]), s * ORBIT.speed * np.array([0.1, 1.0]))
        for s in (0.95, 1.0, 1.3)
    ]
    r, v = two_body.kepler_propagate(
        [s[0] for s in states], [s[1] for s in states], 2500.0, ORBIT.mu
    )
    for i, (r0, v0) in enumerate(states):
        ri, vi = two_body.kepler_propagate(r0[None], v0[None], 2500.0, ORBIT.mu)
        np.testing.assert_allclose(r[i], ri[0], rtol=1e-14)
        np.testing.assert_allclose(v[i], vi[0], rtol=1e-14)


@pytest.mark.parametrize("speed, gamma, periods", KEPLER_CASES)
def test_kepler_flight_conserves_energy_and_angular_momentum(speed, gamma, periods):
    r0 = np.array([ORBIT.radius, 0.0])
    v0 = speed * ORBIT.speed * np.array([math.sin(gamma), math.cos(gamma)])
    r, v = two_body.kepler_propagate(
        r0[None], v0[None], periods * 2.0 * math.pi / ORBIT.omega, ORBIT.mu
    )
    energy0 = 0.5 * v0 @ v0 - ORBIT.mu / np.linalg.norm(r0)
    energy = 0.5 * v[0] @ v[0] - ORBIT.mu / np.linalg.norm(r[0])
    assert energy == pytest.approx(energy0, rel=1e-12)
    assert r[0, 0] * v[0, 1] - r[0, 1] * v[0, 0] == pytest.approx(
        r0[0] * v0[1] - r0[1] * v0[0], rel=1e-12
    )


@pytest.mark.parametrize("mass_ratio", [0.0, 0.5])
def test_plan_propagation_is_at_least_as_accurate_as_dop853_everywhere(mass_ratio):
    """Kepler free arcs + DOP853 tension arcs against a tight integration of every arc.

    No worse than the former method (DOP853 at the module's tolerances on every arc).
    """
    theta0, switches, v0, tau, t_f = -2.9, (1500.0, 1700.0, 3300.0), 10.0, 2.0, 3600.0
    out = two_body.propagate(
        Plan(theta0, switches),
        LoftingProblem(v0=v0, tau_max=tau, t_final=t_f),
        mass_ratio=mass_ratio,
    )
    got = np.concatenate([out["payload"], out["orbiter"]])
    share = 1.0 / (1.0 + mass_ratio)
    rel = np.array([-v0 * math.sin(theta0), -v0 * math.cos(theta0)])
    y0 = np.array(
        [
            ORBIT.radius,
            0.0,
            share * rel[0],
            ORBIT.speed + share * rel[1],
            ORBIT.radius,
            0.0,
            -(1 - share) * rel[0],
            ORBIT.speed - (1 - share) * rel[1],
        ]
    )
    bounds = [0.0, *switches, t_f]

    def fly(rtol, atol):
        y = y0
        for i in range(len(bounds) - 1):
            level = tau if i % 2 else 0.0
            rhs = _two_body_rhs(ORBIT.mu, level * share, level * (1.0 - share))
            y = _dop853(rhs, (bounds[i], bounds[i + 1]), y, rtol, atol)
        return y

    ref, former = fly(REF_RTOL, REF_ATOL), fly(two_body.RTOL, two_body.ATOL)
    ref_delta_e = 0.5 * ref[2:4] @ ref[2:4] - ORBIT.mu / math.hypot(ref[0], ref[1]) - ORBIT.energy
    assert out["delta_e"] == pytest.approx(ref_delta_e, rel=1e-9)
    for k in range(0, 8, 2):  # payload r, v; orbiter r, v
        error = np.linalg.norm(got[k : k + 2] - ref[k : k + 2]) / np.linalg.norm(ref[k : k + 2])
        assert error <= 1e-9
        assert error <= np.linalg.norm(former[k : k + 2] - ref[k : k + 2]) / np.linalg.norm(
            ref[k : k + 2]
        )


R0, VC = ORBIT.radius, ORBIT.speed
# (state [r_p, v_p, r_o, v_o] at the arc's start, duration (s), tau (m/s^2), mass ratio)
TENSION_ARCS = {
    "separating, 600 s": ([R0 - 3.0e3, 8.0e3, -5.0, VC + 9.0, R0, 0.0, 0.0, VC], 600.0, 2.0, 0.0),
    "a third of an orbit, 30 km out": (
        [R0 + 2.0e4, -2.2e4, 12.0, VC + 25.0, R0, 0.0, 0.0, VC],
        1800.0,
        5.0,
        0.0,
    ),
    "finite mass ratio": (
        [R0 + 5.0e3, 1.0e3, -3.0, VC + 6.0, R0 - 2.5e3, -500.0, 1.5, VC - 3.0],
        900.0,
        2.0,
        0.5,
    ),
    # Falls through the orbiter, within 0.5 m of it after 27 s: the
    # tether's pull turns round in ~0.1 s.
    "passing within 0.5 m of the orbiter": (
        [R0 + 1.0e3, 3.0, -10.0, VC, R0, 0.0, 0.0, VC],
        300.0,
        2.0,
        0.0,
    ),
}


@pytest.mark.parametrize("name", TENSION_ARCS)
def test_tension_arc_integration_matches_solve_ivp(name):
    """The compiled Dormand-Prince integration of a tension arc against scipy's tightest DOP853."""
    y0, duration, tau, mass_ratio = TENSION_ARCS[name]
    share = 1.0 / (1.0 + mass_ratio)
    y0 = np.array(y0)
    got = two_body._integrate_tension(
        y0, Arc(100.0, 100.0 + duration, tension=True), ORBIT.mu, tau, share, 1.0 - share
    )
    ref = _dop853(
        _two_body_rhs(ORBIT.mu, tau * share, tau * (1.0 - share)),
        (100.0, 100.0 + duration),
        y0,
        atol=1e-10,
    )
    for k in range(0, 8, 2):  # payload r, v; orbiter r, v
        assert np.linalg.norm(got[k : k + 2] - ref[k : k + 2]) <= 1e-9 * np.linalg.norm(
            ref[k : k + 2]
        )

    def delta_e(y):
        return 0.5 * y[2:4] @ y[2:4] - ORBIT.mu / math.hypot(y[0], y[1]) - ORBIT.energy

    assert abs(delta_e(got) - delta_e(ref)) <= 1e-9 * abs(delta_e(ref))


def test_tension_arc_integration_failure_raises():
    """A payload at the Earth's centre (infinite gravity) stops the integration, a clear error."""
    y0 = np.array([0.0, 0.0, 0.0, 0.0, R0, 0.0, 0.0, VC])
    with pytest.raises(
        ArithmeticError, match=r"two-body integration failed on arc \[0, 10\] s.*step size"
    ):
        two_body._integrate_tension(y0, Arc(0.0, 10.0, tension=True), ORBIT.mu, 2.0, 1.0, 0.0)


def test_failed_integration_leaves_the_plan_unchecked(monkeypatch):
    """model_validity turns a failed two-body integration into linear_model_valid False.

    Not into an exception.
    """
    monkeypatch.setattr(two_body, "_MAX_STEPS", 3)
    single = evaluate(Plan(-2.93, [3359.0]), LoftingProblem(v0=10.0, tau_max=5.0, t_final=3600.0))
    out = two_body.model_validity(single)
    assert out["linear_model_valid"] is False
    assert "more than 3 steps" in out["two_body_error"]
    assert "two_body_delta_e_j_kg" not in out


def test_kepler_failure_raises():
    with pytest.raises(ArithmeticError, match="Kepler solve"):
        two_body.kepler_propagate([[math.nan, 0.0]], [[0.0, VC]], 100.0, ORBIT.mu)


def test_dop853_tableau_is_scipy_s_public_one():
    """The copied coefficients equal scipy.integrate.DOP853's attributes bit for bit.

    And the file is what its generator writes from the installed scipy.
    """
    from pathlib import Path

    from scipy.integrate import DOP853

    from tether_planner import dop853, dop853_tableau

    for name, ours in zip(dop853_tableau.NAMES, dop853.tableau(), strict=True):
        assert np.array_equal(ours, np.asarray(getattr(DOP853, name))), name
    assert dop853_tableau.source() == Path(dop853_tableau.__file__).read_text()
