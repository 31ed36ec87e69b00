"""Compiled Hill-model plans (tether_planner.hill_arc) against solve_ivp and central differences.

The reference integrations are scipy's own DOP853 with a Python right-hand side
(``hill_model.hill_rhs``, itself tested against Eq. 3 in test_hill_model.py) at
rtol 1e-12 and a tiny atol; extremes are located independently on solve_ivp's
dense output: dense sampling, then brentq on the derivative of the sampled
quantity.
"""

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.optimize import brentq

from tether_planner import hill_arc
from tether_planner.errors import NumericalFailure
from tether_planner.evaluation import evaluate, plan_metrics
from tether_planner.hill_model import hill_rhs, integrate_plan
from tether_planner.optimize.decision import sample_plans, split
from tether_planner.optimizer import plan
from tether_planner.orbit import ReferenceOrbit, delta_e
from tether_planner.problem import LoftingProblem, Plan
from tether_planner.trajectory import arc_schedule

ORBIT = ReferenceOrbit.from_period(5400.0)
OMEGA = ORBIT.omega
REF_RTOL, REF_ATOL = 1e-12, 1e-12
SAMPLES = 20001


def reference_arc(x0, dt, tau, rtol=REF_RTOL, atol=REF_ATOL, dense=False):
    return solve_ivp(
        lambda t, x: hill_rhs(x, tau, OMEGA),
        (0.0, dt),
        np.asarray(x0, float),
        method="DOP853",
        rtol=rtol,
        atol=atol,
        dense_output=dense,
    )


def state_scale(x):
    """Per-component scale: |r| for positions, |v| for velocities."""
    return np.repeat([math.hypot(x[0], x[1]), math.hypot(x[2], x[3])], 2)


def assert_state_close(actual, desired, rel):
    """|actual - desired| <= rel * scale per component.

    Positions against |r|, velocities against |v|.
    """
    error = np.abs(np.asarray(actual) - desired) / state_scale(desired)
    assert error.max() <= rel, f"relative error {error.max():.2e} > {rel:g}: {actual} vs {desired}"


def random_arcs(seed, n, r_max, v_max, dt_range):
    rng = np.random.default_rng(seed)
    states = np.column_stack(
        [rng.uniform(-r_max, r_max, (n, 2)), rng.uniform(-v_max, v_max, (n, 2))]
    )
    return states, rng.uniform(*dt_range, n), rng.uniform(0.5, 10.0, n)


@pytest.mark.parametrize("seed", [0, 1])
def test_tension_arcs_match_solve_ivp_on_random_states(seed):
    """Arcs of 1-30 min from states within 100 km and 100 m/s.

    The typical tension arcs of a plan.
    """
    states, dts, taus = random_arcs(seed, 8, 1e5, 100.0, (60.0, 1800.0))
    for x0, dt, tau in zip(states, dts, taus, strict=True):
        end = hill_arc.propagate_hill_tension(x0[None], [dt], tau, OMEGA)[0]
        ref = reference_arc(x0, dt, tau).y[:, -1]
        assert_state_close(end, ref, 1e-10)
        assert delta_e(end, ORBIT) == pytest.approx(delta_e(ref, ORBIT), rel=1e-10)


@pytest.mark.parametrize("orbits", [2.0, 4.5])
def test_long_tension_arcs_match_solve_ivp(orbits):
    """Arcs of several orbits, many shuttle oscillations each: the global error grows, to ~1e-9."""
    states, _, taus = random_arcs(7, 3, 5e4, 50.0, (1.0, 2.0))
    for x0, tau in zip(states, taus, strict=True):
        dt = orbits * ORBIT.period
        end = hill_arc.propagate_hill_tension(x0[None], [dt], tau, OMEGA)[0]
        ref = reference_arc(x0, dt, tau).y[:, -1]
        assert_state_close(end, ref, 2e-9)
        assert delta_e(end, ORBIT) == pytest.approx(delta_e(ref, ORBIT), rel=2e-9)


@pytest.mark.parametrize("miss", [10.0, -30.0])
def test_near_radial_arcs_match_solve_ivp(miss):
    """A payload falling back almost straight at the orbiter from 20 km at 100 m/s.

    Inertial angular momentum miss * 100 m^2/s at the start: it passes 2-11 m from the orbiter,
    where the tension turns round within a fraction of a second.
    """
    v, r0, tau = 100.0, 2.0e4, 2.0
    # Rotating-frame state with inertial velocity (-v, miss v/r0):
    # along-track rate minus Omega rho.
    x0 = np.array([r0, 0.0, -v, miss * v / r0 - OMEGA * r0])
    dt = 2.0 * r0 / v
    end = hill_arc.propagate_hill_tension(x0[None], [dt], tau, OMEGA)[0]
    ref_sol = reference_arc(x0, dt, tau, dense=True)
    assert_state_close(end, ref_sol.y[:, -1], 1e-10)
    # Closest approach on the reference's dense output: samples, then brentq on d(r^2)/dt.
    t = np.linspace(0.0, dt, SAMPLES)
    i = int(np.argmin(np.hypot(*ref_sol.sol(t)[:2])))

    def r_rdot(tt):
        x = ref_sol.sol(tt)
        return x[0] * x[2] + x[1] * x[3]

    t_min = brentq(r_rdot, t[i - 1], t[i + 1], xtol=1e-13)
    r_min = math.hypot(*ref_sol.sol(t_min)[:2])
    assert r_min < 1e-3 * r0
    ext = hill_arc.hill_tension_arc_extremes(x0[None], [dt], tau, OMEGA)
    assert ext["r_min"][0] == pytest.approx(r_min, rel=1e-8)


def test_variations_do_not_change_the_steps():
    """The error norm runs over the state only.

    With or without Phi the state is the same to the bit.
    """
    states, dts, taus = random_arcs(3, 4, 1e5, 100.0, (60.0, 3000.0))
    for x0, dt, tau in zip(states, dts, taus, strict=True):
        plain = hill_arc.propagate_hill_tension(x0[None], [dt], tau, OMEGA)
        np.testing.assert_array_equal(
            hill_arc.hill_tension_transition(x0[None], [dt], tau, OMEGA).end, plain
        )


def test_transition_matrix_and_tau_derivative_match_central_differences():
    states, dts, taus = random_arcs(5, 4, 1e5, 100.0, (200.0, 3000.0))
    for x0, dt, tau in zip(states, dts, taus, strict=True):
        sens = hill_arc.hill_tension_transition(x0[None], [dt], tau, OMEGA)
        # Steps ~1e-5 of the state's scale: the integration's own noise
        # (~1e-13 relative) stays far below.
        steps = 1e-5 * state_scale(x0)
        fd = np.empty((4, 5))
        for c in range(4):
            shift = np.zeros(4)
            shift[c] = steps[c]
            fd[:, c] = (
                hill_arc.propagate_hill_tension((x0 + shift)[None], [dt], tau, OMEGA)[0]
                - hill_arc.propagate_hill_tension((x0 - shift)[None], [dt], tau, OMEGA)[0]
            ) / (2 * steps[c])
        d = 1e-5 * tau
        fd[:, 4] = (
            hill_arc.propagate_hill_tension(x0[None], [dt], tau + d, OMEGA)[0]
            - hill_arc.propagate_hill_tension(x0[None], [dt], tau - d, OMEGA)[0]
        ) / (2 * d)
        exact = np.column_stack([sens.transition[0], sens.tau_derivative[0]])
        # Each column against its own size: the differences carry ~1e-7
        # relative truncation and rounding.
        assert (np.abs(exact - fd) <= 1e-6 * np.abs(fd).max(axis=0)).all(), (exact, fd)


@pytest.mark.parametrize(
    "theta0, switches, t_final",
    [
        (0.3, [3000.0], 3600.0),
        (-2.9, [900.0, 1700.0, 3300.0], 3600.0),
        (1.2, [400.0, 2600.0], 4000.0),  # ends on a coast
    ],
)
def test_release_jacobian_matches_central_differences(theta0, switches, t_final):
    v0, tau = 10.0, 2.0
    sens = hill_arc.hill_release_sensitivity([theta0], [switches], v0, tau, t_final, OMEGA)
    z = np.r_[theta0, switches]
    steps = np.r_[1e-6, np.full(len(switches), 1e-3)]

    def release(zz, tt=tau):
        return hill_arc.hill_release_states([zz[0]], [zz[1:]], v0, tt, t_final, OMEGA)[0]

    np.testing.assert_array_equal(sens.release_state[0], release(z))
    for c, h in enumerate(steps):
        e = np.zeros_like(z)
        e[c] = h
        fd = (release(z + e) - release(z - e)) / (2 * h)
        np.testing.assert_allclose(
            sens.jacobian[0, :, c], fd, rtol=0, atol=1e-6 * np.abs(fd).max()
        )
    fd_tau = (release(z, tau + 1e-6) - release(z, tau - 1e-6)) / 2e-6
    np.testing.assert_allclose(
        sens.tau_derivative[0], fd_tau, rtol=0, atol=1e-6 * np.abs(fd_tau).max()
    )


def test_delta_e_gradient_from_the_jacobian():
    """What the optimizer needs.

    dDeltaE/dz = (dDeltaE/dx)^T dx/dz, against central differences of Delta E.
    """
    from tether_planner.orbit import delta_e_gradient

    v0, tau, t_final, theta0, switches = 10.0, 5.0, 3600.0, -2.93, [3359.0]
    sens = hill_arc.hill_release_sensitivity([theta0], [switches], v0, tau, t_final, OMEGA)
    grad = delta_e_gradient(sens.release_state[0], ORBIT) @ sens.jacobian[0]

    def energy(th, ts):
        return delta_e(
            hill_arc.hill_release_states([th], [[ts]], v0, tau, t_final, OMEGA)[0], ORBIT
        )

    fd = [
        (energy(theta0 + 1e-6, switches[0]) - energy(theta0 - 1e-6, switches[0])) / 2e-6,
        (energy(theta0, switches[0] + 1e-3) - energy(theta0, switches[0] - 1e-3)) / 2e-3,
    ]
    np.testing.assert_allclose(grad, fd, rtol=1e-6)


def reference_metrics(theta0, switches, v0, tau, t_final):
    """Extremes of one plan on solve_ivp's dense output.

    Dense samples, then brentq on d(r^2)/dt and d(r_dot)/dt between samples where they change sign.
    """
    arcs, starts, sols = integrate_plan(
        Plan(theta0, switches),
        LoftingProblem(v0=v0, tau_max=tau, t_final=t_final),
        model="hill",
        rtol=REF_RTOL,
        atol=REF_ATOL,
    )

    def r_rdot(t, sol):
        x = sol(t)
        return x[0] * x[2] + x[1] * x[3]

    def r_rddot(t, sol):  # r d(r_dot)/dt = |v|^2 + r.a - r_dot^2
        x = sol(t)
        a = hill_rhs(x, tau, OMEGA)[2:]
        r2 = x[0] ** 2 + x[1] ** 2
        return (
            x[2] ** 2
            + x[3] ** 2
            + x[0] * a[0]
            + x[1] * a[1]
            - (x[0] * x[2] + x[1] * x[3]) ** 2 / r2
        )

    r_max, r_min, reel = 0.0, math.inf, (-math.inf, 0.0, 0.0)
    for arc, sol in zip(arcs, sols, strict=True):
        if not arc.tension or arc.t_end <= arc.t_start:
            continue
        t = np.linspace(arc.t_start, arc.t_end, SAMPLES)
        candidates = [arc.t_start, arc.t_end]
        for g in (r_rdot, r_rddot):
            values = np.array([g(ti, sol) for ti in t]) if g is r_rddot else r_rdot(t, sol)
            for i in np.nonzero(np.sign(values[:-1]) * np.sign(values[1:]) < 0)[0]:
                candidates.append(brentq(g, t[i], t[i + 1], args=(sol,), xtol=1e-12, rtol=1e-15))
        for tc in candidates:
            x = sol(tc)
            r = math.hypot(x[0], x[1])
            r_max, r_min = max(r_max, r), min(r_min, r)
            speed = -(x[0] * x[2] + x[1] * x[3]) / r
            if speed > reel[0]:
                reel = (speed, tc, r)
    return {
        "release_state": starts[-1],
        "max_tension_r": r_max,
        "min_separation_under_tension": r_min,
        "max_reel_in_speed": max(reel[0], 0.0),
        "peak_reel_in_time": reel[1],
        "peak_reel_in_radius": reel[2],
    }


ISSUE_CASE = {"v0": 4.419, "tau": 9.002, "t_final": 4143.7, "switches": [2185.6]}
"""Issue 13's example of the sampled Hill reel-in speed (off by up to 8e-4 relative).

At theta0 below the 2001-sample estimate that hill_arc replaces was off by 1e-3 (its theta0 was
not given)."""
ISSUE_THETA0 = -2.0944


@pytest.mark.parametrize(
    "theta0, switches, v0, tau, t_final",
    [
        (
            ISSUE_THETA0,
            ISSUE_CASE["switches"],
            ISSUE_CASE["v0"],
            ISSUE_CASE["tau"],
            ISSUE_CASE["t_final"],
        ),
        (0.3, [2800.0], 10.0, 2.0, 3600.0),
        (-2.9, [900.0, 1700.0, 3300.0], 10.0, 2.0, 3600.0),
        (-3.0, [1500.0], 10.0, 5.0, 5400.0),  # a long tension arc: several shuttle oscillations
    ],
)
def test_extremes_match_dense_solve_ivp_with_brentq(theta0, switches, v0, tau, t_final):
    m = hill_arc.hill_plan_metrics([theta0], [switches], v0, tau, t_final, ORBIT)
    ref = reference_metrics(theta0, switches, v0, tau, t_final)
    assert_state_close(m.release_state[0], ref["release_state"], 3e-10)
    for key in ("max_reel_in_speed", "peak_reel_in_radius", "min_separation_under_tension"):
        assert getattr(m, key)[0] == pytest.approx(ref[key], rel=1e-9), key
    assert m.peak_reel_in_time[0] == pytest.approx(ref["peak_reel_in_time"], abs=1e-6 * t_final)
    assert m.max_tether_length[0] >= ref["max_tension_r"] * (1 - 1e-10)


def test_issue_case_sampled_estimate_was_off():
    """Issue 13's case: the 2001-sample estimate was ~1e-4 off (relative); root-finding is not."""
    c = ISSUE_CASE
    m = hill_arc.hill_plan_metrics(
        [ISSUE_THETA0], [c["switches"]], c["v0"], c["tau"], c["t_final"], ORBIT
    )
    ref = reference_metrics(ISSUE_THETA0, c["switches"], c["v0"], c["tau"], c["t_final"])
    arcs, _, sols = integrate_plan(
        Plan(ISSUE_THETA0, c["switches"]),
        LoftingProblem(v0=c["v0"], tau_max=c["tau"], t_final=c["t_final"]),
        model="hill",
    )
    arc, sol = arcs[1], sols[1]
    x = sol(np.linspace(arc.t_start, arc.t_end, 2001))
    sampled = np.max(-(x[0] * x[2] + x[1] * x[3]) / np.hypot(x[0], x[1]))
    assert abs(sampled / ref["max_reel_in_speed"] - 1.0) > 1e-5
    assert abs(m.max_reel_in_speed[0] / ref["max_reel_in_speed"] - 1.0) < 1e-10


@pytest.mark.parametrize(
    "tau, t_final", [(2.0, 1800.0), (2.0, 3600.0), (5.0, 3600.0), (10.0, 5400.0)]
)
def test_paper_optima_re_evaluated_in_hill_match_solve_ivp(tau, t_final):
    ev = plan(LoftingProblem(v0=10.0, tau_max=tau, t_final=t_final)).evaluation
    hill = hill_arc.hill_plan_metrics(
        [ev.theta0], [list(ev.switch_times)], 10.0, tau, t_final, ORBIT
    )
    ref = integrate_plan(ev.plan, ev.problem, model="hill", rtol=REF_RTOL, atol=REF_ATOL)[1][-1]
    assert hill.delta_e[0] == pytest.approx(delta_e(ref, ORBIT), rel=1e-10)
    assert hill.delta_e[0] != pytest.approx(ev.delta_e, rel=1e-6)  # a different model


def test_batch_rows_are_independent_plans_and_the_record_is_plan_metrics():
    theta0, switches = (
        [0.3, -2.9, 1.0],
        [[900.0, 1700.0, 3300.0], [1000.0, 1800.0, 3400.0], [3600.0] * 3],
    )
    batch = hill_arc.hill_plan_metrics(theta0, switches, 10.0, 2.0, 3600.0, ORBIT)
    assert type(batch) is type(plan_metrics(theta0, switches, 10.0, 2.0, 3600.0, ORBIT))
    keys = [f.name for f in dataclasses.fields(batch)]
    for j in range(3):
        one = hill_arc.hill_plan_metrics([theta0[j]], [switches[j]], 10.0, 2.0, 3600.0, ORBIT)
        for key in keys:
            np.testing.assert_array_equal(
                getattr(batch, key)[j], getattr(one, key)[0], err_msg=key
            )
    np.testing.assert_array_equal(
        batch.release_state,
        hill_arc.hill_release_states(theta0, switches, 10.0, 2.0, 3600.0, OMEGA),
    )
    # No tension before release (a zero-length tension arc at T_f): the paper model's numbers.
    free = plan_metrics([1.0], [[3600.0] * 3], 10.0, 2.0, 3600.0, ORBIT)
    for key in keys:
        np.testing.assert_allclose(
            getattr(batch, key)[2], getattr(free, key)[0], rtol=1e-14, err_msg=key
        )


def test_evaluate_hill_uses_the_compiled_path():
    ev = evaluate(
        Plan(-2.93, [3359.0]), LoftingProblem(v0=10.0, tau_max=5.0, t_final=3600.0, model="hill")
    )
    m = hill_arc.hill_plan_metrics([-2.93], [[3359.0]], 10.0, 5.0, 3600.0, ORBIT)
    assert ev.delta_e == m.delta_e[0] and ev.max_reel_in_speed == m.max_reel_in_speed[0]
    assert ev.time_under_tension == sum(
        a.t_end - a.t_start for a in arc_schedule([3359.0], 3600.0) if a.tension
    )


def test_importing_evaluation_does_not_import_scipy_integrate():
    code = "import sys, tether_planner.evaluation; print('scipy.integrate' in sys.modules)"
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "False"


def test_a_tension_arc_collapsing_onto_the_orbiter_fails_within_max_steps():
    """Pulled from 1 m at rest, the payload falls through r = 0 again and again.

    The tension's direction flips there: the arc fails after MAX_STEPS steps, like a plan through
    the orbiter, instead of running on.
    """
    with pytest.raises(NumericalFailure, match="MAX_STEPS"):
        hill_arc.propagate_hill_tension([[1.0, 0.5, 0.0, 0.0]], [1000.0], 10.0, OMEGA)
    # In a plan: NaN, the other rows of the batch unaffected.
    release = hill_arc.hill_release_states(
        [0.0, 0.3], [[10.0], [1000.0]], 0.01, 10.0, 1000.0, OMEGA
    )
    assert np.isnan(release[0]).all() and np.isfinite(release[1]).all()


@pytest.mark.parametrize(
    "n_arcs, tau, t_final", [(1, 2.0, 3600.0), (3, 5.0, 3600.0), (5, 10.0, 5400.0)]
)
def test_screening_tolerances_rank_a_sample_as_the_accurate_flight_does(n_arcs, tau, t_final):
    """SCREENING ranks a quasi-random sample as ACCURATE does.

    The best plans in the same order, and their Delta E close to solve_ivp's (an independent
    integration).
    """
    theta0, u = split(sample_plans(n_arcs, 256))
    flights = {
        name: hill_arc.hill_release_states(
            theta0, u * t_final, 10.0, tau, t_final, OMEGA, tolerances=tolerances
        )
        for name, tolerances in (("accurate", hill_arc.ACCURATE), ("screen", hill_arc.SCREENING))
    }
    gains = {name: np.nan_to_num(delta_e(x, ORBIT), nan=-np.inf) for name, x in flights.items()}
    best = np.argsort(-gains["accurate"])[:8]
    np.testing.assert_array_equal(np.argsort(-gains["screen"])[:8], best)
    problem = LoftingProblem(v0=10.0, tau_max=tau, t_final=t_final, model="hill")
    for j in best[:3]:
        one = Plan(float(theta0[j]), tuple(u[j] * t_final))
        ref = integrate_plan(one, problem, model="hill", rtol=REF_RTOL, atol=REF_ATOL)[1][-1]
        assert gains["screen"][j] == pytest.approx(delta_e(ref, ORBIT), rel=1e-5)
        assert gains["screen"][j] != gains["accurate"][j]  # the tolerances did reach the kernel
