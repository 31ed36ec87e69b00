"""The full Hill model (Eq. 3) and how far the paper's tension-arc model drifts from it."""

import math
from dataclasses import replace

import numpy as np
import pytest

from tether_planner.evaluation import evaluate
from tether_planner.free_arc import free_arc_rhs
from tether_planner.hill_model import hill_rhs, integrate_plan
from tether_planner.orbit import ReferenceOrbit
from tether_planner.problem import LoftingProblem, Plan
from tether_planner.tension_arc import tension_arc_rhs
from tether_planner.trajectory import release_states

ORBIT = ReferenceOrbit.from_period(5400.0)
OMEGA = ORBIT.omega


def eq3(x, tau, omega):
    """Eq. 3 transcribed here independently."""
    r = math.hypot(x[0], x[1])
    return np.array(
        [
            x[2],
            x[3],
            2 * omega * x[3] + 3 * omega**2 * x[0] - x[0] / r * tau,
            -2 * omega * x[2] - x[1] / r * tau,
        ]
    )


@pytest.mark.parametrize("x", [[3.0, 4.0, 1.0, -2.0], [-1e4, 2e3, 30.0, 5.0]])
def test_hill_rhs_is_eq3_and_splits_into_the_arc_models(x):
    x = np.array(x)
    np.testing.assert_allclose(hill_rhs(x, 2.0, OMEGA), eq3(x, 2.0, OMEGA), rtol=1e-14)
    np.testing.assert_allclose(hill_rhs(x, 0.0, OMEGA), free_arc_rhs(x, OMEGA), rtol=1e-14)
    # The paper's tension model is Eq. 3 minus the gravity gradient (2 Omega^2 rho, -Omega^2 eta).
    gradient = np.array([0.0, 0.0, 2 * OMEGA**2 * x[0], -(OMEGA**2) * x[1]])
    np.testing.assert_allclose(
        hill_rhs(x, 2.0, OMEGA) - tension_arc_rhs(x, 2.0, OMEGA), gradient, rtol=1e-9, atol=1e-15
    )


def test_free_arcs_agree_between_models():
    """With tension never on before release, both models reduce to Eq. 7 (no drift)."""
    kwargs = dict(v0=10.0, tau_max=2.0, t_final=3600.0)
    paper = evaluate(Plan(0.3, [3600.0]), LoftingProblem(**kwargs, model="paper"))
    hill = evaluate(Plan(0.3, [3600.0]), LoftingProblem(**kwargs, model="hill"))
    scale = np.abs(paper.release_state).max()
    np.testing.assert_allclose(hill.release_state, paper.release_state, rtol=0, atol=1e-9 * scale)


@pytest.mark.parametrize("t_final", [900.0, 3600.0])
def test_report_paper_model_drift_from_full_hill_model(t_final):
    """Reports the drift over a plan: v0 = 10 m/s, tau = 2 m/s^2, theta0 = 0, the Eq. 29 switch.

    Run with -s to see the numbers. At T_f = 3600 s the free arc carries the payload
    ~130 km ahead, where the neglected gravity gradient (~3 Omega^2 r) is a quarter of tau.

    Sanity bound: the models differ only on the tension arc, by the gravity-gradient
    acceleration, |a_gg| <= 2 Omega^2 r. Integrated over the tension arc of duration T_t,
    the velocity difference is at most 2 Omega^2 r_max T_t (plus its own effect on the
    position, at most 2 Omega^2 r_max T_t^2 / 2 for position); doubling these bounds
    leaves room for the difference feeding back through the dynamics over this short arc.
    """
    v0, tau = 10.0, 2.0
    t_sw = t_final - math.sqrt(2.0 * v0 * t_final / tau)
    problem = LoftingProblem(v0=v0, tau_max=tau, t_final=t_final)
    paper = evaluate(Plan(0.0, [t_sw]), problem)
    hill = evaluate(Plan(0.0, [t_sw]), replace(problem, model="hill"))
    dx = np.subtract(hill.release_state, paper.release_state)
    t_tension = t_final - t_sw
    bound_v = 2.0 * (2.0 * OMEGA**2 * paper.max_tether_length * t_tension)
    bound_r = bound_v * t_tension / 2.0
    d_e = hill.delta_e - paper.delta_e
    print(
        f"\npaper vs Hill over T_f={t_final:g} s, T_sw={t_sw:.2f} s (tension {t_tension:.1f} s), "
        f"max r {paper.max_tether_length:.0f} m:\n"
        f"  release position difference {np.hypot(dx[0], dx[1]):.3f} m (bound {bound_r:.0f} m)\n"
        f"  release velocity difference {np.hypot(dx[2], dx[3]):.4f} m/s (bound {bound_v:.2f} "
        "m/s), "
        f"release speed {paper.release_speed:.2f} m/s\n"
        f"  Delta E paper {paper.delta_e:.1f} J/kg, Hill {hill.delta_e:.1f} J/kg, "
        f"difference {d_e:.2f} J/kg ({d_e / paper.delta_e:.2e} relative)"
    )
    assert 0.0 < np.hypot(dx[0], dx[1]) <= bound_r
    assert 0.0 < np.hypot(dx[2], dx[3]) <= bound_v
    # Delta E responds to the velocity change mostly through V0 * d(eta_dot + Omega rho) (Eq. 25).
    assert abs(d_e) <= (ORBIT.speed + paper.release_speed + bound_v) * (bound_v + OMEGA * bound_r)


def test_integrate_plan_paper_model_release_matches_analytic():
    _, starts, _ = integrate_plan(
        Plan(0.2, [3000.0]),
        LoftingProblem(v0=10.0, tau_max=2.0, t_final=3600.0),
        model="paper",
        atol=1e-12,
    )
    analytic = release_states([0.2], [[3000.0]], 10.0, 2.0, 3600.0, OMEGA)[0]
    np.testing.assert_allclose(starts[-1], analytic, rtol=0, atol=1e-9 * np.abs(analytic).max())


def test_integrate_plan_zero_length_arc_keeps_the_state():
    arcs, starts, sols = integrate_plan(
        Plan(0.0, [1000.0, 1000.0, 2000.0]),
        LoftingProblem(v0=10.0, tau_max=2.0, t_final=3000.0),
        model="hill",
    )
    assert arcs[1].t_start == arcs[1].t_end
    assert np.array_equal(starts[1], starts[2])
    assert np.array_equal(np.asarray(sols[1](1000.0)), starts[1])


def test_a_hill_batch_under_a_budget_goes_in_parts_polling_the_budget_between_them():
    """Under a budget, Hill plans are evaluated BUDGET_BATCH at a time (a batch cannot stop).

    The same metrics as one batch, the budget polled before each part, and a spent budget stops
    the evaluation after the part that was running.
    """
    from dataclasses import fields

    from tether_planner.optimize.decision import sample_plans
    from tether_planner.optimize.model import BUDGET_BATCH, BudgetSpent, PlanModel
    from tether_planner.problem import LoftingProblem

    problem = LoftingProblem(v0=10.0, tau_max=5.0, t_final=3600.0, tension_arcs=1, model="hill")
    z = sample_plans(1, 3 * BUDGET_BATCH + 5)
    whole = PlanModel(problem).metrics(z, need_all=True)
    polls = []
    parts = PlanModel(problem, spent=lambda: polls.append(1) is None and False).metrics(
        z, need_all=True
    )
    assert len(polls) == 4
    for f in fields(whole):
        np.testing.assert_array_equal(getattr(parts, f.name), getattr(whole, f.name))
    answers = iter([False, True])
    stopped = PlanModel(problem, spent=lambda: next(answers))
    with pytest.raises(BudgetSpent):
        stopped.metrics(z, need_all=True)
    assert stopped.nfev == BUDGET_BATCH


def test_screening_metrics_are_coarser_in_hill_only_and_the_observer_never_sees_them():
    """``PlanModel.metrics(screening=True)`` flies Hill plans at SCREENING tolerances.

    Not the plan's numbers, so the best-feasible observer is not shown them; the paper model's
    arcs are exact, so there it is the same evaluation, observed as before.
    """
    from tether_planner.optimize.decision import sample_plans
    from tether_planner.optimize.model import PlanModel
    from tether_planner.problem import LoftingProblem

    z = sample_plans(3, 16)
    for model_name in ("hill", "paper"):
        problem = LoftingProblem(v0=10.0, tau_max=5.0, t_final=3600.0, model=model_name)
        model = PlanModel(problem)
        seen = []
        model.observer = lambda rows, m, seen=seen: seen.append(len(rows))
        accurate = model.metrics(z, need_all=True)
        screened = model.metrics(z, need_all=True, screening=True)
        gain = model.energy_gain(z, screening=True)
        np.testing.assert_array_equal(gain, screened.delta_e)
        if model_name == "hill":
            assert seen == [16]
            assert not np.array_equal(screened.delta_e, accurate.delta_e)
            # The typical plan close (a plan grazing the orbiter is chaotic at any tolerance).
            assert np.median(np.abs(screened.delta_e / accurate.delta_e - 1.0)) < 1e-4
        else:
            assert seen == [16, 16]
            np.testing.assert_array_equal(screened.delta_e, accurate.delta_e)
        assert model.nfev == 48
