"""Costates, switching quantity and the Pontryagin certificate (issue 8, items 1, 2, 5)."""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tether_planner import pmp
from tether_planner.free_arc import free_arc_rhs
from tether_planner.hill_model import integrate_plan
from tether_planner.optimizer import plan
from tether_planner.orbit import ReferenceOrbit, delta_e, delta_e_gradient
from tether_planner.problem import LoftingProblem, Plan
from tether_planner.tension_arc import tension_arc_rhs
from tether_planner.trajectory import arc_schedule, propagate_arc, release_states, sample_states

ORBIT = ReferenceOrbit.from_period(5400.0)
OMEGA = ORBIT.omega
V0 = 10.0

# Plans that are not optima (so that nothing vanishes by optimality): (theta0, switches, tau, T_f).
PLANS = [
    (-2.0, (1500.0,), 2.0, 1800.0),
    (-2.9, (3000.0,), 5.0, 3600.0),
    (3.1, (1200.0, 1700.0, 4300.0), 5.0, 5400.0),
]


def _problem(tau, t_final, model="paper"):
    """The LoftingProblem of a test plan: V0, ``tau``, ``t_final``, the 5400 s orbit (ORBIT)."""
    return LoftingProblem(v0=V0, tau_max=tau, t_final=t_final, model=model)


def _release_from(state, t, switch_times, tau, t_final):
    """Paper model: propagate ``state`` at time t to release with the analytic arcs."""
    x = np.asarray(state, dtype=float)
    for arc in arc_schedule(switch_times, t_final):
        if arc.t_end <= t:
            continue
        x = propagate_arc(
            x[None], np.array([arc.t_end - max(arc.t_start, t)]), arc.tension, tau, OMEGA
        )[0]
    return x


def _fd_costate(state, t, switch_times, tau, t_final, release):
    """Central differences of Delta E at release in x(t) (position steps 1 m, velocity 1 mm/s)."""
    out = np.empty(4)
    for j, h in enumerate((1.0, 1.0, 1e-3, 1e-3)):
        e = np.zeros(4)
        e[j] = h
        out[j] = (
            delta_e(release(state + e, t), ORBIT) - delta_e(release(state - e, t), ORBIT)
        ) / (2 * h)
    return out


@pytest.mark.parametrize("theta0, switches, tau, t_final", PLANS)
def test_costates_match_finite_differences_of_delta_e_paper_model(theta0, switches, tau, t_final):
    times = np.array([0.1, 0.35, 0.6, 0.8, 0.97]) * t_final
    problem = _problem(tau, t_final)
    c = pmp.costates(Plan(theta0, switches), problem, times=times)
    np.testing.assert_allclose(
        c.states,
        sample_states(Plan(theta0, switches), problem, times),
        rtol=1e-8,
        atol=1e-4,
    )
    release = lambda x, t: _release_from(x, t, switches, tau, t_final)  # noqa: E731
    for t, x, lam in zip(times, c.states, c.costates, strict=True):
        fd = _fd_costate(x, t, switches, tau, t_final, release)
        np.testing.assert_allclose(lam, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())
    assert c.state_closure < 1e-9


def test_costates_match_finite_differences_of_delta_e_hill_model():
    theta0, switches, tau, t_final = PLANS[1]
    times = np.array([0.2, 0.9, 0.95]) * t_final

    def release(x, t):
        y = np.asarray(x, dtype=float)
        for arc in arc_schedule(switches, t_final):
            if arc.t_end > t:
                level = tau if arc.tension else 0.0

                def rhs(_, s, level=level):
                    r = math.hypot(s[0], s[1])
                    return [
                        s[2],
                        s[3],
                        2 * OMEGA * s[3] + 3 * OMEGA**2 * s[0] - level * s[0] / r,
                        -2 * OMEGA * s[2] - level * s[1] / r,
                    ]

                y = solve_ivp(
                    rhs,
                    (max(arc.t_start, t), arc.t_end),
                    y,
                    method="DOP853",
                    rtol=1e-13,
                    atol=1e-10,
                ).y[:, -1]
        return y

    problem = _problem(tau, t_final, model="hill")
    c = pmp.costates(Plan(theta0, switches), problem, times=times)
    _, _, sols = integrate_plan(Plan(theta0, switches), problem, model="hill")
    for t, x, lam in zip(times, c.states, c.costates, strict=True):
        np.testing.assert_allclose(x, sols[1 if t >= switches[0] else 0](t), rtol=1e-7, atol=1e-3)
        fd = _fd_costate(x, t, switches, tau, t_final, release)
        np.testing.assert_allclose(lam, fd, rtol=1e-5, atol=1e-6 * np.abs(fd).max())


def _hill_adjoint_rhs(tau: float):
    """[x, lambda]_dot on a Hill-model tension arc (Eq. 3) and its adjoint, for solve_ivp.

    The adjoint is -(df/dx)^T lambda.
    """

    def rhs(_, y):
        rho, eta, vr, ve, l1, l2, l3, l4 = y
        r = math.hypot(rho, eta)
        k, ur, ue = (
            (tau / r**3, rho / r, eta / r) if tau else (0.0, 0.0, 0.0)
        )  # a free arc: tau = 0
        a_rr, a_re, a_ee = 3.0 * OMEGA**2 - k * eta * eta, k * rho * eta, -k * rho * rho
        return [
            vr,
            ve,
            2.0 * OMEGA * ve + 3.0 * OMEGA**2 * rho - tau * ur,
            -2.0 * OMEGA * vr - tau * ue,
            -(a_rr * l3 + a_re * l4),
            -(a_re * l3 + a_ee * l4),
            -(l1 - 2.0 * OMEGA * l4),
            -(l2 + 2.0 * OMEGA * l3),
        ]

    return rhs


@pytest.mark.parametrize("theta0, switches, tau, t_final", PLANS)
def test_hill_costates_match_a_backward_adjoint_integration(theta0, switches, tau, t_final):
    """Hill-model costates on the default 400 samples (compiled transition matrices).

    Against [x, lambda] integrated backward by solve_ivp DOP853 at rtol 1e-13 from release, arc
    by arc.
    """
    problem = _problem(tau, t_final, model="hill")
    c = pmp.costates(Plan(theta0, switches), problem)
    _, starts, _ = integrate_plan(
        Plan(theta0, switches), problem, model="hill", rtol=1e-13, atol=1e-10
    )
    lam = delta_e_gradient(starts[-1], ORBIT)
    arcs = arc_schedule(switches, t_final)
    for i in range(len(arcs) - 1, -1, -1):
        arc = arcs[i]
        res = solve_ivp(
            _hill_adjoint_rhs(tau if arc.tension else 0.0),
            (arc.t_end, arc.t_start),
            np.r_[starts[i + 1], lam],
            method="DOP853",
            rtol=1e-13,
            atol=1e-12,
            dense_output=True,
        )
        sel = (c.times >= arc.t_start) & (c.times < arc.t_end)
        y = res.sol(c.times[sel]).T
        np.testing.assert_allclose(c.states[sel], y[:, :4], rtol=1e-8, atol=1e-6)
        scale = np.abs(y[:, 4:]).max()
        np.testing.assert_allclose(c.costates[sel], y[:, 4:], rtol=1e-7, atol=1e-8 * scale)
        lam = res.y[4:, -1]
    np.testing.assert_allclose(c.initial_costate, lam, rtol=1e-7, atol=1e-8 * np.abs(lam).max())
    assert c.state_closure < 1e-10


@pytest.mark.parametrize("model", ["paper", "hill"])
def test_switching_quantity_is_the_switch_time_derivative(model):
    """dDeltaE/dt_on = -tau D(t_on), dDeltaE/dt_off = +tau D(t_off).

    Checks D's drift term for 'paper'.
    """
    theta0, switches, tau, t_final = PLANS[2]
    problem = _problem(tau, t_final, model=model)
    c = pmp.costates(Plan(theta0, switches), problem, times=np.array(switches))

    def de(sw):
        if model == "paper":
            return float(
                delta_e(release_states([theta0], [list(sw)], V0, tau, t_final, OMEGA)[0], ORBIT)
            )
        return float(
            delta_e(integrate_plan(Plan(theta0, sw), problem, model="hill")[1][-1], ORBIT)
        )

    h = 1e-2
    for i, t_i in enumerate(switches):
        up, down = list(switches), list(switches)
        up[i], down[i] = t_i + h, t_i - h
        fd = (de(up) - de(down)) / (2 * h)
        # The sample at a switch instant belongs to the arc that starts there; D is continuous.
        expected = (-1.0 if i % 2 == 0 else 1.0) * tau * c.switching[i]
        assert fd == pytest.approx(expected, rel=1e-5, abs=1e-7 * abs(fd) + 1e-3)


def test_theta0_residual_is_the_normalised_angle_derivative():
    theta0, switches, tau, t_final = PLANS[0]
    c = pmp.costates(Plan(theta0, switches), _problem(tau, t_final), times=[0.0])
    h = 1e-6
    de = [
        float(delta_e(release_states([th], [list(switches)], V0, tau, t_final, OMEGA)[0], ORBIT))
        for th in (theta0 + h, theta0 - h)
    ]
    fd = (de[0] - de[1]) / (2 * h)
    residual = pmp.theta0_residual(theta0, V0, c.initial_costate)
    assert residual == pytest.approx(fd / (V0 * math.hypot(*c.initial_costate[2:])), rel=1e-5)
    assert abs(residual) > 1e-3  # not an optimum, so the check can fail


def _single_arc(tau, minutes):
    sol = plan(LoftingProblem(v0=V0, tau_max=tau, t_final=60.0 * minutes))
    assert sol.status == "OK" and sol.tension_arcs == 1
    return sol


@pytest.mark.parametrize("tau", [2.0, 5.0, 10.0])
@pytest.mark.parametrize("minutes", [30, 60])
def test_certificate_passes_for_single_arc_optima_up_to_60_min(tau, minutes):
    sol = _single_arc(tau, minutes)
    cert = sol.certificate
    assert cert["pmp_certified"] is True
    assert cert["pmp_consistent_fraction"] == 1.0
    assert abs(cert["theta0_transversality_residual"]) <= pmp.THETA0_TOLERANCE
    assert (
        abs(cert["pmp_switch_offsets_s"][0])
        <= pmp.SWITCH_OFFSET_TOLERANCE * sol.evaluation.t_final
    )
    assert sol.to_json_dict()["pmp_certified"] is True


@pytest.mark.parametrize("tau", [5.0, 10.0])
def test_certificate_fails_for_single_arc_at_90_min(tau):
    sol = _single_arc(tau, 90)
    cert = sol.certificate
    assert cert["pmp_certified"] is False
    assert cert["pmp_consistent_fraction"] < 0.9
    # The disagreement is on the coast: S > 0 there, so a tension arc would pay.
    bad = pmp.disagreements(sol.evaluation.plan, _problem(tau, sol.evaluation.t_final))
    assert bad and all(
        not inside_tension and end <= sol.evaluation.switch_times[0]
        for _, end, inside_tension in bad
    )


def _reference_costates(theta0, switches, tau, t_final, times):
    """Paper-model costates by backward DOP853 integration of [x, lambda], independent of pmp.

    The Jacobians are built from the vector fields' geometry: the free arc is Eq. 7; on a tension
    arc d(-tau r_hat)/dr = -tau (I - r_hat r_hat^T)/r, plus the centrifugal Omega^2 I.
    """
    coriolis = np.array([[0.0, 2 * OMEGA], [-2 * OMEGA, 0.0]])

    def jacobian(x, tension):
        if tension:
            r = math.hypot(x[0], x[1])
            u = x[:2] / r
            stiffness = OMEGA**2 * np.eye(2) - tau * (np.eye(2) - np.outer(u, u)) / r
        else:
            stiffness = np.diag([3 * OMEGA**2, 0.0])
        return np.block([[np.zeros((2, 2)), np.eye(2)], [stiffness, coriolis]])

    def rhs(_, y, tension):
        x, lam = y[:4], y[4:]
        x_dot = tension_arc_rhs(x, tau, OMEGA) if tension else free_arc_rhs(x, OMEGA)
        return np.r_[x_dot, -jacobian(x, tension).T @ lam]

    y = np.r_[
        release_states([theta0], [list(switches)], V0, tau, t_final, OMEGA)[0], 0.0, 0.0, 0.0, 0.0
    ]
    y[4:] = delta_e_gradient(y[:4], ORBIT)
    out = np.full((len(times), 4), np.nan)
    for arc in reversed(arc_schedule(switches, t_final)):
        sol = solve_ivp(
            rhs,
            (arc.t_end, arc.t_start),
            y,
            method="DOP853",
            rtol=1e-12,
            atol=1e-12,
            dense_output=True,
            args=(arc.tension,),
        )
        inside = (times >= arc.t_start) & (times < arc.t_end)
        out[inside] = sol.sol(times[inside]).T[:, 4:]
        y = sol.y[:, -1]
    return out, y[4:]


@pytest.mark.parametrize("case", PLANS + ["optimum"])
def test_analytic_tension_arc_costates_match_adjoint_integration(case):
    if case == "optimum":
        problem = LoftingProblem()
        e = plan(problem).evaluation
        case = (e.theta0, tuple(e.switch_times), problem.tau_max, e.t_final)
    theta0, switches, tau, t_final = case
    c = pmp.costates(Plan(theta0, switches), _problem(tau, t_final))
    ref, ref_initial = _reference_costates(theta0, switches, tau, t_final, c.times)
    # Relative to each component's largest magnitude: lambda_1, 2 and lambda_3, 4 differ in units.
    scale = np.abs(ref).max(axis=0)
    for j in range(4):
        np.testing.assert_allclose(c.costates[:, j], ref[:, j], rtol=0.0, atol=1e-6 * scale[j])
        assert abs(c.initial_costate[j] - ref_initial[j]) <= 1e-6 * scale[j]
    assert c.state_closure < 1e-9
