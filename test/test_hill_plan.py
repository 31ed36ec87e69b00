"""Planning in the Hill model (issue 13, items 1, 2 and 6).

The exact Hill gradient, Hill optima against the paper's optima flown in the Hill model, and which
model the plan JSON says made it.

References: central differences of the Hill release (``hill_arc.hill_release_states``, itself
tested against solve_ivp DOP853 in test_hill_arc.py), and the paper-model optimum re-evaluated in
the Hill model by ``evaluate(model='hill')``.
"""

from dataclasses import replace

import numpy as np
import pytest

from tether_planner.evaluation import evaluate
from tether_planner.optimize.local import stencil_derivatives
from tether_planner.optimize.model import PlanModel
from tether_planner.optimizer import plan
from tether_planner.problem import DEFAULT_KEEP_OUT_RADIUS, LoftingProblem, SideConditions

V0 = 10.0
PAPER_CASES = tuple(
    (tau, 60.0 * minutes) for tau in (2.0, 5.0, 10.0) for minutes in (15, 30, 45, 60, 75, 90, 105)
)
"""The 21 paper cases: tau_max (m/s^2), T_f (s), v0 10 m/s, 90-min orbit."""

PLANS = [
    (2.0, 3600.0, [0.3, 0.85]),
    (5.0, 5400.0, [2.5, 0.2, 0.4, 0.8]),
    (10.0, 2700.0, [-1.0, 0.1, 0.3, 0.5, 0.7, 0.9]),
]
"""Plans that are not optima: (tau_max m/s^2, T_f s, z = [theta0 rad, fractions of T_f])."""


def central_gradient(model, z, steps):
    out = np.empty(z.size)
    for i, h in enumerate(steps):
        e = np.zeros(z.size)
        e[i] = h
        out[i] = (model.energy_gain((z + e)[None])[0] - model.energy_gain((z - e)[None])[0]) / (
            2.0 * h
        )
    return out


@pytest.mark.parametrize("tau, t_final, z", PLANS)
def test_hill_gradient_matches_central_differences(tau, t_final, z):
    model = PlanModel(
        LoftingProblem(v0=V0, tau_max=tau, t_final=t_final, model="hill", tension_arcs=len(z) // 2)
    )
    z = np.array(z)
    assert model.exact_gradient
    value, grad = model.energy_gradient(z[None])
    assert value[0] == model.energy_gain(z[None])[0]
    fd = central_gradient(model, z, [1e-5] + [1e-6] * (z.size - 1))
    np.testing.assert_allclose(grad[0], fd, rtol=0, atol=2e-6 * np.abs(fd).max())


@pytest.mark.parametrize("tau, t_final, z", PLANS[:2])
def test_hill_newton_hessian_matches_second_differences(tau, t_final, z):
    """The Newton solver's Hessian (exact: second-order variational equations), against Delta E's.

    Measured: 5.5e-5 and 1.5e-5 of the largest entry here, the 4-point differences' own error (the
    stencil of differences of exact gradients it replaced erred by up to 8e-4 on these plans).
    """
    model = PlanModel(
        LoftingProblem(v0=V0, tau_max=tau, t_final=t_final, model="hill", tension_arcs=len(z) // 2)
    )
    z = np.array(z)
    f, grad, hess, _ = stencil_derivatives(model, 1.0, z[None])
    n, h = z.size, np.r_[1e-5, np.full(z.size - 1, 1e-6)]
    ref = np.empty((n, n))
    for i in range(n):
        for j in range(n):
            ei, ej = np.eye(n)[i] * h[i], np.eye(n)[j] * h[j]
            corners = np.array([z + ei + ej, z + ei - ej, z - ei + ej, z - ei - ej])
            values = model.energy_gain(corners)
            ref[i, j] = (values[0] - values[1] - values[2] + values[3]) / (4.0 * h[i] * h[j])
    np.testing.assert_allclose(hess[0], ref, rtol=0, atol=3e-4 * np.abs(ref).max())
    # The same chain rule in another order (the second-order kernel's): rounding apart.
    exact = model.energy_gradient(z[None])[1][0]
    np.testing.assert_allclose(grad[0], exact, rtol=0, atol=1e-9 * np.abs(exact).max())
    assert f[0] == model.energy_gain(z[None])[0]


@pytest.fixture(scope="module")
def paper_and_hill_optima():
    out = []
    for tau, t_final in PAPER_CASES:
        paper = plan(LoftingProblem(v0=V0, tau_max=tau, t_final=t_final))
        hill = plan(LoftingProblem(v0=V0, tau_max=tau, t_final=t_final, model="hill"))
        out.append((tau, t_final, paper, hill))
    return out


def test_hill_optimum_is_at_least_the_paper_optimum_flown_in_hill(paper_and_hill_optima):
    """On the 21 paper cases the Hill-model plan is worth at least the paper-model plan, flown.

    Flown in the Hill model (the truth model the winch flies), wherever that flight keeps out of
    the default 100-m keep-out sphere (otherwise it is not a plan the Hill model may choose); and
    every Hill plan is OK.
    """
    compared = 0
    for tau, t_final, paper, hill in paper_and_hill_optima:
        ev = paper.evaluation
        hill_problem = LoftingProblem(v0=V0, tau_max=tau, t_final=t_final, model="hill")
        flown = evaluate(ev.plan, hill_problem)
        assert hill.status == "OK", (tau, t_final, hill.message)
        assert hill.evaluation.min_separation_after_exit >= DEFAULT_KEEP_OUT_RADIUS * (1.0 - 1e-6)
        if flown.min_separation_after_exit >= DEFAULT_KEEP_OUT_RADIUS:
            compared += 1
            assert hill.evaluation.delta_e >= flown.delta_e * (1.0 - 1e-12), (tau, t_final)
        # The plan's own numbers are the Hill model's: re-evaluating its
        # controls in Hill gives them back.
        again = evaluate(hill.evaluation.plan, hill_problem)
        assert again.delta_e == pytest.approx(hill.evaluation.delta_e, rel=1e-12)
    assert compared >= 20


def test_hill_plans_are_certified_where_the_paper_plans_are(paper_and_hill_optima):
    """The certificate of a Hill plan uses the Hill costates (compiled transition matrices).

    Where the paper-model single arc is certified in its model and no side condition is active at
    the Hill plan, the Hill single arc is certified in the Hill model.
    """
    checked = 0
    for tau, t_final, paper, hill in paper_and_hill_optima:
        if (
            paper.certificate.get("pmp_certified")
            and not hill.certificate["pmp_side_conditions_active"]
        ):
            checked += 1
            assert hill.certificate["pmp_certified"], (tau, t_final, hill.certificate)
    assert checked >= 10


def test_the_paper_cases_fly_close_enough_in_hill_to_skip_the_hill_screen(paper_and_hill_optima):
    """The Hill-model screen of single arcs costs 0.1-1 s; the 21 paper cases never need it.

    Each paper-model optimum, flown in the Hill model by ``evaluate``, is within
    HILL_SCREEN_TRIGGER of its paper-model value (measured: at most 2.6 %, tau_max 2 at 90 and 105
    min), and no Hill plan there says it ran the screen.
    """
    from tether_planner.optimize.planning import HILL_SCREEN_TRIGGER

    worst = 0.0
    for tau, t_final, paper, hill in paper_and_hill_optima:
        flown = evaluate(
            paper.evaluation.plan,
            LoftingProblem(v0=V0, tau_max=tau, t_final=t_final, model="hill"),
        )
        worst = max(worst, abs(flown.delta_e / paper.evaluation.delta_e - 1.0))
        assert "screened in the Hill model" not in hill.message, (tau, t_final, hill.message)
    assert 0.01 < worst < HILL_SCREEN_TRIGGER


@pytest.mark.parametrize("model", ["paper", "hill"])
def test_plan_json_says_which_model_made_it(model):
    body = plan(LoftingProblem(v0=V0, tau_max=2.0, t_final=1800.0, model=model)).to_json_dict()
    assert body["model"] == model


def test_structures_tried_reports_each_structure_in_the_model_that_made_it():
    """A Hill plan's records are its Hill outcomes; a paper plan's, the paper model's.

    The single arc's record is the plan itself in the Hill model: its Delta E, certificate (Hill
    costates) and two-body check. Under 'auto' every record the Hill refinement reached is a Hill
    plan within the limits, none worth more than the plan chosen.
    """
    one = plan(LoftingProblem(v0=V0, tau_max=2.0, t_final=3600.0, model="hill"))
    (record,) = one.structures_tried
    assert record["model"] == "hill"
    assert record["delta_e_j_kg"] == one.evaluation.delta_e
    assert record["certified"] == one.certificate["pmp_certified"] is True
    assert record["two_body_delta_e_j_kg"] == one.extra["two_body_delta_e_j_kg"]
    side = SideConditions(max_tether_length=1.0e5)
    paper = plan(LoftingProblem(v0=V0, tau_max=2.0, t_final=1800.0, tension_arcs=3, side=side))
    assert {r["model"] for r in paper.structures_tried} == {"paper"}
    problem = LoftingProblem(
        v0=V0, tau_max=2.0, t_final=1800.0, tension_arcs=3, model="hill", side=side
    )
    sol = plan(problem)
    hill = [r for r in sol.structures_tried if r["model"] == "hill"]
    assert [r["model"] for r in sol.structures_tried] == ["hill"] * len(hill) + ["paper"] * (
        len(sol.structures_tried) - len(hill)
    )
    assert any(r["delta_e_j_kg"] == sol.evaluation.delta_e for r in hill), sol.structures_tried
    for r in hill:
        assert r["delta_e_j_kg"] <= sol.evaluation.delta_e * (1.0 + 1e-6)
        assert r["max_tether_length_m"] <= 1.0e5 * (1.0 + 1e-6) or not r["feasible"]


def test_hill_auto_starts_from_every_structure():
    """With tension_arcs 'auto' the Hill refinement starts from each structure's paper-model plan.

    It keeps the best in the Hill model: never below the refinement of the paper-model choice.
    Its status is OK or FEASIBLE: which structures the 10-s budget reaches, and whether the last
    refinement converges, depends on the machine (measured on one: OK in 3.3 s alone, FEASIBLE
    inside the test session; FEASIBLE with a 60-s budget).
    """
    problem = LoftingProblem(
        v0=V0,
        tau_max=2.0,
        t_final=1800.0,
        tension_arcs="auto",
        model="hill",
        side=SideConditions(max_tether_length=1.0e5),
    )
    sol = plan(problem)
    assert sol.feasible, sol.message
    # Either provenance: a converged refinement, or the best feasible plan a refinement flew.
    assert any(
        words in sol.message
        for words in ("refined under the full Hill model from", "plan a Hill refinement flew")
    ), sol.message
    paper = plan(
        LoftingProblem(
            v0=V0,
            tau_max=2.0,
            t_final=1800.0,
            tension_arcs="auto",
            side=SideConditions(max_tether_length=1.0e5),
        )
    ).evaluation
    flown = evaluate(paper.plan, LoftingProblem(v0=V0, tau_max=2.0, t_final=1800.0, model="hill"))
    assert sol.evaluation.delta_e >= flown.delta_e * (1.0 - 1e-12)
    assert sol.evaluation.max_tether_length <= 1.0e5 * (1.0 + 1e-6)


def test_hill_starts_drop_collapsed_arcs_keep_distinct_rows_and_rank_the_structures():
    """The Hill refinement's starts.

    The paper-model choice first, then the structures from the best paper value down; a plan with a
    collapsed inner arc joins the structure with one arc fewer; no duplicates. Then up to
    HILL_OTHER_BASINS feasible SLSQP optima of the paper-model search per structure, best first:
    not one within BASIN_SEPARATION of a start, nor an infeasible one.
    """
    from tether_planner.optimize.decision import MIN_ARC_FRACTION
    from tether_planner.optimize.local import LocalResult
    from tether_planner.optimize.model import PlanModel
    from tether_planner.optimize.planning import (
        BASIN_SEPARATION,
        HILL_OTHER_BASINS,
        _hill_starts,
    )
    from tether_planner.optimize.search import StructureOutcome

    def result(z, value, violation=0.0):
        z = np.array(z, dtype=float)
        violations = {"max_tether_length": violation}
        return LocalResult(
            z, value, np.zeros(z.size), np.zeros((z.size, z.size)), 1, True, "", violations
        )

    def outcome(z, value):
        z = np.array(z, dtype=float)
        return StructureOutcome(z.size // 2, result(z, value), "", 0.0)

    one = outcome([0.1, 0.9], 1.0e6)
    two = outcome([0.2, 0.3, 0.5, 0.8], 3.0e6)
    collapsed = outcome(
        [0.3, 0.2, 0.4, 0.4 + MIN_ARC_FRACTION, 0.6, 0.7], 2.0e6
    )  # arc 3 collapsed: a 2-arc plan
    problem = LoftingProblem(model="hill", tension_arcs="auto")
    paper_model = PlanModel(replace(problem, model="paper"))
    runs = [
        result([0.2, 0.3, 0.5, 0.8 + 0.5 * BASIN_SEPARATION], 2.9e6),  # the best 2-arc plan
        result([0.25, 0.3, 0.5, 0.8], 2.0e6),
        result([0.4, 0.3, 0.5, 0.8], 2.5e6, violation=1.0),  # infeasible
        result([0.5, 0.3, 0.5, 0.8], 1.5e6),
        result([0.6, 0.3, 0.5, 0.8], 1.8e6),
        result([0.6, 0.8], 0.5e6),
    ]
    paper_model.runs = {i: r for i, r in enumerate(runs)}
    starts = _hill_starts(problem, one, [one, two, collapsed], paper_model)
    assert list(starts) == [
        1,
        2,
    ]  # the choice, then the best paper value (the 3-arc plan is a 2-arc one)
    assert len(starts[1]) == 2 and len(starts[2]) == 2 + HILL_OTHER_BASINS
    np.testing.assert_array_equal(starts[2][0], two.result.z)
    np.testing.assert_allclose(starts[2][1], [0.3, 0.2, 0.6, 0.7])
    np.testing.assert_array_equal(starts[2][2], runs[1].z)
    np.testing.assert_array_equal(starts[2][3], runs[4].z)
    np.testing.assert_array_equal(starts[1][1], runs[5].z)


DENSE_GRID = 48
"""Points per axis of the dense single-arc grid of :func:`_single_arcs_flown_in_hill`."""


def _single_arcs_flown_in_hill(theta0, switch, tau, t_final, length):
    """Delta E (J/kg) of single-arc plans flown in Eq. 3, and whether each holds the limits.

    Plans by theta0 (rad) and switching time (s); the limits are the tether length ``length`` (m)
    and the keep-out sphere. The dense theta0 x switching-time grid (DENSE_GRID^2) comes first,
    independent of the planner's starts (not its 16 x 9 grid or its quasi-random sample).
    """
    from tether_planner.hill_arc import hill_plan_metrics

    theta, times = np.meshgrid(
        np.linspace(-np.pi, np.pi, DENSE_GRID, endpoint=False),
        np.linspace(0.02, 0.98, DENSE_GRID) * t_final,
        indexing="ij",
    )
    m = hill_plan_metrics(
        np.r_[theta.ravel(), theta0],
        np.r_[times.ravel(), switch][:, None],
        V0,
        tau,
        t_final,
        LoftingProblem().orbit,
    )
    ok = (m.arc_max_separation.max(axis=1) <= length * (1.0 + 1e-6)) & (
        m.arc_min_separation.min(axis=1) >= DEFAULT_KEEP_OUT_RADIUS * (1.0 - 1e-6)
    )
    return m.delta_e, ok


def _dense_grid_best(delta_e, ok) -> float:
    """The best feasible Delta E (J/kg) of :func:`_single_arcs_flown_in_hill`'s dense grid."""
    grid = DENSE_GRID**2
    return float(np.max(np.where(ok[:grid], delta_e[:grid], -np.inf)))


def test_where_the_paper_model_misleads_the_hill_plan_beats_a_dense_hill_grid():
    """One arc, tau_max 10 / 90 min / 20 km: the paper-model optimum flies far off in Eq. 3.

    Its Hill refinement alone ended in another basin (3.03e6 J/kg, "verified local maximum"); a
    dense theta0 x switching-time grid flown in Eq. 3 holds a feasible single-arc plan worth
    3.36e6. The Hill plan must be at least that, and feasible by the same metrics.
    """
    tau, t_final, length = 10.0, 5400.0, 2.0e4
    problem = LoftingProblem(
        v0=V0,
        tau_max=tau,
        t_final=t_final,
        tension_arcs=1,
        model="hill",
        side=SideConditions(max_tether_length=length),
    )
    sol = plan(problem)
    assert sol.feasible, sol.message
    assert "screened in the Hill model" in sol.message
    ev = sol.evaluation
    delta_e, ok = _single_arcs_flown_in_hill(ev.theta0, ev.switch_times[0], tau, t_final, length)
    assert ok[-1]
    grid_best = _dense_grid_best(delta_e, ok)
    assert grid_best > 3.3e6  # the grid does find the better basin
    assert delta_e[-1] >= grid_best
    assert ev.delta_e == pytest.approx(delta_e[-1], rel=1e-9)


def test_hill_auto_reports_a_single_arc_worth_the_dense_hill_grid():
    """Hill auto, tau_max 10 / 90 min / 20 km: the 1-arc structure's record beats the dense grid.

    The paper model's best single arc (4.48e6 J/kg) flies at a fraction of that in Eq. 3, while
    auto's paper-model choice (4 arcs) flies within 5 %: the single-arc screen in Eq. 3 ran only on
    the choice's word, and the 1-arc record was 5.1e4 J/kg (its Hill refinement from the paper
    plan), against 3.46e6 for the plan with tension_arcs 1. The screen now runs when either flies
    off. (60-s budget: the record must not depend on the machine's speed.)
    """
    tau, t_final, length = 10.0, 5400.0, 2.0e4
    sol = plan(
        LoftingProblem(
            v0=V0,
            tau_max=tau,
            t_final=t_final,
            tension_arcs="auto",
            model="hill",
            max_solve_time=60.0,
            side=SideConditions(max_tether_length=length),
        )
    )
    single = next(r for r in sol.structures_tried if r["tension_arcs"] == 1)
    assert single["model"] == "hill" and single["feasible"], single
    grid_best = _dense_grid_best(*_single_arcs_flown_in_hill([], [], tau, t_final, length))
    assert single["delta_e_j_kg"] >= grid_best
    assert sol.evaluation.delta_e >= single["delta_e_j_kg"]


def test_a_failed_exact_gradient_slsqp_run_is_retried_with_central_differences(monkeypatch):
    """A failed exact-gradient SLSQP run (Hill model) is retried with central differences.

    From the same start, and the better of the two is kept. The exact runs are made to report
    failure here; every one must be followed by a central-difference run from its start, and the
    refinement ends at least at the best of those.
    """
    from dataclasses import replace

    from tether_planner.optimize import local
    from tether_planner.optimize.decision import to_z

    problem = LoftingProblem(
        v0=V0,
        tau_max=2.0,
        t_final=3600.0,
        model="hill",
        side=SideConditions(max_tether_length=2e4),
    )
    # The unlimited-tether optimum breaks the 20 km limit: the constrained solver has to run.
    unlimited = plan(replace(problem, model="paper", side=SideConditions())).evaluation
    assert unlimited.max_tether_length > 2e4
    start = to_z(unlimited.theta0, unlimited.switch_times, problem.t_final)
    real, calls = local._slsqp, []

    def failing_exact(model, sign, z0, conditions, exact=True):
        result = real(model, sign, z0, conditions, exact=exact)
        calls.append((np.array(z0), exact, result))
        return replace(result, success=False) if exact else result

    monkeypatch.setattr(local, "_slsqp", failing_exact)
    result = local.refine(PlanModel(problem), problem, start[None])
    exact_runs = [i for i, (_, exact, _) in enumerate(calls) if exact]
    assert exact_runs
    for i in exact_runs:
        z0, exact, _ = calls[i + 1]
        assert not exact and np.array_equal(z0, calls[i][0])
    retries = [r for _, exact, r in calls if not exact and local.feasible(r)]
    assert retries and result.value >= max(r.value for r in retries) * (1 - 1e-4)


@pytest.mark.slow
def test_hill_extra_runs_from_plans_screened_in_eq3_reach_the_peer_basin():
    """Tau 2 / 60 min / 100 km, Hill model, 5 arcs: the basin the paper-model seeds miss.

    The standard Hill refinement starts in the paper model's basins and ends at 5.084e6 J/kg
    (2 arcs); the constrained collocation peer's plan ejects at theta0 1.73 rad with 5 arcs. The
    reference is independent of the stage under test: the local solver run from the peer's
    switching times. The stage's 5-arc plan (SLSQP from the best plans of the quasi-random sample
    flown in Eq. 3) must be worth as much within 0.1 % and hold the tether limit and the keep-out
    sphere on a dense DOP853 integration of Eq. 3, which also gives its Delta E.
    """
    from test_structure_search import PEER_PLAN_2_60_100, _dense_separation

    from tether_planner.optimize.decision import split, to_z
    from tether_planner.optimize.local import feasible, refine
    from tether_planner.optimize.planning import _hill_screened_runs
    from tether_planner.optimize.search import Budget
    from tether_planner.problem import Plan

    side = SideConditions(max_tether_length=1.0e5)
    problem = LoftingProblem(
        v0=V0,
        tau_max=2.0,
        t_final=3600.0,
        tension_arcs=5,
        model="hill",
        side=side,
        extra_starts=4,
    )
    (outcome,) = _hill_screened_runs(problem, PlanModel(problem), [5], Budget(600.0))
    peer = refine(PlanModel(problem), problem, to_z(*PEER_PLAN_2_60_100, problem.t_final)[None])
    assert outcome.tension_arcs == 5 and feasible(outcome.result) and feasible(peer)
    assert outcome.result.value >= peer.value * (1.0 - 1e-3), (outcome.result.value, peer.value)
    theta0, u = split(outcome.result.z[None])
    flown = Plan(float(theta0[0]), tuple(float(t) for t in u[0] * problem.t_final))
    r, _ = _dense_separation(flown, problem, model="hill")
    exit_index = int(np.argmax(r >= DEFAULT_KEEP_OUT_RADIUS))
    assert exit_index > 0 and r[exit_index:].min() >= DEFAULT_KEEP_OUT_RADIUS * (1 - 1e-6)
    assert r.max() <= 1.0e5 * (1 + 1e-6)
    assert evaluate(flown, problem).delta_e == pytest.approx(outcome.result.value, rel=1e-9)
