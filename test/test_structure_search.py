"""Global arc-structure search, keep-out sphere and constrained optimality evidence (issue 12).

Independent references: the keep-out is checked on a DOP853 integration of each plan
(hill_model.integrate_plan with the paper's model), densely sampled; constrained optima
against random feasible perturbations; auto against every fixed structure.
"""

from dataclasses import replace

import numpy as np
import pytest

from tether_planner.hill_model import integrate_plan
from tether_planner.optimize.decision import (
    MIN_ARC_FRACTION,
    arc_fractions,
    degenerate,
    ordering_ok,
    to_z,
)
from tether_planner.optimize.local import feasible, refine
from tether_planner.optimize.model import PlanModel
from tether_planner.optimizer import plan
from tether_planner.orbit import delta_e
from tether_planner.problem import DEFAULT_KEEP_OUT_RADIUS, LoftingProblem, SideConditions
from tether_planner.trajectory import separation

V0 = 10.0
CASES = [  # (tau_max m/s^2, T_f s, tether limit m; 0 = unlimited)
    (2.0, 1800.0, 1.0e5),
    (2.0, 1800.0, 0.0),
    (5.0, 3600.0, 1.0e5),
    (10.0, 5400.0, 2.0e4),
    (5.0, 5400.0, 2.0e4),
]


def _problem(tau, t_f, limit, arcs="auto", **side):
    # A budget far above the search's few seconds: the results must
    # not depend on the machine's load.
    return LoftingProblem(
        v0=V0,
        tau_max=tau,
        t_final=t_f,
        tension_arcs=arcs,
        max_solve_time=600.0,
        side=SideConditions(max_tether_length=limit, **side),
    )


@pytest.fixture(scope="module")
def auto_plans():
    return {case: plan(_problem(*case)) for case in CASES}


def _dense_separation(plan, problem, model="paper"):
    """r(t) (m) on 20,001 points per arc of a DOP853 integration of the Plan, and r at release.

    In the paper's model, or with ``model='hill'`` in Eq. 3.
    """
    arcs, starts, solutions = integrate_plan(plan, problem, model=model)
    r = np.concatenate(
        [
            separation(np.asarray(s(np.linspace(a.t_start, a.t_end, 20001))).T)
            for a, s in zip(arcs, solutions, strict=True)
        ]
    )
    return r, starts[-1]


@pytest.mark.parametrize("case", CASES)
def test_keep_out_holds_on_every_returned_plan(auto_plans, case):
    sol = auto_plans[case]
    problem = _problem(*case)
    r, release = _dense_separation(sol.evaluation.plan, problem)
    exit_index = int(np.argmax(r >= DEFAULT_KEEP_OUT_RADIUS))
    assert exit_index > 0 and r[exit_index:].min() >= DEFAULT_KEEP_OUT_RADIUS * (1 - 1e-6)
    assert sol.evaluation.min_separation_after_exit >= DEFAULT_KEEP_OUT_RADIUS * (1 - 1e-6)
    # The same plan integrated independently has the reported energy gain and tether length.
    assert delta_e(release, problem.orbit) == pytest.approx(sol.evaluation.delta_e, rel=1e-6)
    assert r.max() == pytest.approx(sol.evaluation.max_tether_length, rel=1e-5)
    if case[2] > 0:
        assert r.max() <= case[2] * (1 + 1e-6)


@pytest.mark.parametrize("case", CASES)
def test_auto_is_at_least_every_fixed_structure(auto_plans, case):
    """Auto >= every fixed N: in the model's Delta E where the two-body check confirms auto's plan.

    Where it does not, auto chose by the two-body flight, and is at least every fixed N there.
    """
    auto = auto_plans[case]
    assert auto.feasible
    for n in (1, 2, 3):
        fixed = plan(_problem(*case, arcs=n))
        assert fixed.tension_arcs <= n
        if "fails the two-body check" not in auto.message:
            assert auto.evaluation.delta_e >= fixed.evaluation.delta_e * (1 - 1e-9)
        else:
            assert auto.extra["two_body_delta_e_j_kg"] >= fixed.extra["two_body_delta_e_j_kg"] * (
                1 - 1e-9
            )
    assert [s["tension_arcs"] for s in auto.structures_tried] == [1, 2, 3, 4, 5]
    for s in auto.structures_tried:
        assert {
            "delta_e_j_kg",
            "feasible",
            "converged",
            "certified",
            "max_tether_length_m",
            "max_reel_in_speed_m_s",
            "two_body_delta_e_j_kg",
            "linear_model_error",
            "solve_time_s",
        } <= set(s)
        assert isinstance(s["feasible"], bool) and isinstance(s["certified"], bool)
        assert 1 <= s["tension_arcs_in_use"] <= s["tension_arcs"]


def test_a_structure_whose_extra_arc_collapsed_reports_the_arcs_in_use(auto_plans):
    """Tau 2, 30 min, tether <= 100 km: the best 3-5 arc plans are the 2-arc plan with empty arcs.

    Each is worth what the 2-arc plan is (less the collapsed arcs' minimum length) and says it uses
    2 arcs.
    """
    tried = auto_plans[(2.0, 1800.0, 1.0e5)].structures_tried
    two = plan(_problem(2.0, 1800.0, 1.0e5, arcs=2))
    assert two.tension_arcs == 2
    for s in tried[2:]:
        assert s["tension_arcs_in_use"] == 2
        assert s["delta_e_j_kg"] == pytest.approx(two.evaluation.delta_e, rel=1e-3)


def test_auto_does_not_stop_at_a_certified_single_arc(auto_plans):
    """Tau 2, 30 min, tether <= 100 km.

    The single arc is Pontryagin-certified, yet two arcs are worth 2x.
    """
    sol = auto_plans[(2.0, 1800.0, 1.0e5)]
    single = sol.structures_tried[0]
    assert single["certified"] is True
    assert sol.tension_arcs >= 2 and sol.evaluation.delta_e > 1.9 * single["delta_e_j_kg"]


def test_default_keep_out_leaves_the_paper_single_arc_unchanged():
    for t_f in (1800.0, 3600.0, 5400.0):
        with_sphere = plan(LoftingProblem(v0=V0, tau_max=2.0, t_final=t_f))
        without = plan(
            LoftingProblem(
                v0=V0, tau_max=2.0, t_final=t_f, side=SideConditions(keep_out_radius=0.0)
            )
        )
        assert (
            with_sphere.status == "OK" and with_sphere.certificate["kkt_active_conditions"] == []
        )
        assert with_sphere.evaluation.delta_e == pytest.approx(
            without.evaluation.delta_e, rel=1e-12
        )


def test_an_active_keep_out_moves_a_close_pass_onto_the_sphere():
    """Tau 10, T_f 15 min: the paper's optimum passes 72 m from the orbiter.

    With the sphere it touches it.
    """
    free = plan(
        LoftingProblem(
            v0=V0, tau_max=10.0, t_final=900.0, side=SideConditions(keep_out_radius=0.0)
        )
    )
    kept = plan(LoftingProblem(v0=V0, tau_max=10.0, t_final=900.0))
    assert free.evaluation.min_separation_after_exit < DEFAULT_KEEP_OUT_RADIUS
    assert kept.feasible and kept.evaluation.min_separation_after_exit == pytest.approx(
        DEFAULT_KEEP_OUT_RADIUS, rel=1e-5
    )
    assert "keep_out_radius" in kept.certificate["kkt_active_conditions"]
    assert kept.evaluation.delta_e <= free.evaluation.delta_e


def test_constrained_optimum_passes_the_feasible_direction_perturbation_test():
    """No random small feasible perturbation of a KKT point gains Delta E (beyond rounding)."""
    problem = _problem(2.0, 3600.0, 1.0e5, arcs=1)
    sol = plan(problem)
    assert sol.status == "OK" and "max_tether_length" in sol.certificate["kkt_active_conditions"]
    assert sol.certificate["kkt_satisfied"] is True
    assert all(mu >= 0.0 for mu in sol.certificate["kkt_multipliers"].values())
    from tether_planner.evaluation import plan_metrics

    ev, orbit = sol.evaluation, problem.orbit
    rng = np.random.default_rng(12)
    base = np.r_[ev.theta0, ev.switch_times]
    steps = (
        rng.normal(size=(4000, base.size))
        * np.r_[1e-4, 0.5][None, :]
        * rng.uniform(0.1, 3, (4000, 1))
    )
    trial = base + steps
    m = plan_metrics(trial[:, 0], trial[:, 1:], V0, 2.0, 3600.0, orbit)
    ok = (m.max_tether_length <= 1.0e5) & (m.min_separation_after_exit >= DEFAULT_KEEP_OUT_RADIUS)
    assert ok.sum() > 100
    assert m.delta_e[ok].max() <= ev.delta_e * (1 + 1e-9)


def test_time_budget_ends_the_search_with_the_best_plan_so_far():
    sol = plan(
        LoftingProblem(
            v0=V0,
            tau_max=5.0,
            t_final=3600.0,
            tension_arcs="auto",
            max_solve_time=0.01,
            side=SideConditions(max_tether_length=1.0e5),
        )
    )
    assert sol.feasible and len(sol.structures_tried) < 5
    assert "time budget" in sol.message


def test_stop_request_ends_the_search():
    sol = plan(_problem(2.0, 1800.0, 0.0), should_stop=lambda: True)
    assert len(sol.structures_tried) == 1 and "stop requested" in sol.message


@pytest.mark.parametrize("name, value", [("keep_out_radius", -1.0), ("keep_out_radius", 2e6)])
def test_bad_keep_out_is_refused_naming_it(name, value):
    with pytest.raises(ValueError, match=name):
        SideConditions(**{name: value})


def test_bad_time_budget_is_refused_naming_it():
    with pytest.raises(ValueError, match="max_solve_time"):
        LoftingProblem(max_solve_time=0.0)


def test_time_budget_bounds_the_hill_refinement_too():
    """A budget spent during the Hill refinement returns the paper-model plan flown in Hill.

    What the search reached in 0.05 s depends on the machine: the status must match the plan
    (FEASIBLE or OK only for a plan that holds its side conditions).
    """
    sol = plan(
        LoftingProblem(
            v0=V0,
            tau_max=5.0,
            t_final=5400.0,
            tension_arcs="auto",
            model="hill",
            max_solve_time=0.05,
            side=SideConditions(max_tether_length=2.0e4),
        )
    )
    assert "time budget" in sol.message
    assert sol.evaluation.model == "hill"
    assert sol.message
    if sol.status in ("OK", "FEASIBLE"):
        assert sol.feasible
    else:
        assert not sol.feasible


@pytest.mark.parametrize("case", CASES)
def test_a_feasible_problem_comes_back_ok_with_its_best_flyable_plan(auto_plans, case):
    """Every case has feasible plans: none comes back NOT_CONVERGED (tau 5 / 90 min / 20 km did).

    The plan is worth at least every structure's converged feasible plan; OK when its own solver
    converged, FEASIBLE (and the message says so) when it did not.
    """
    sol = auto_plans[case]
    assert sol.feasible and sol.status in ("OK", "FEASIBLE")
    assert (sol.status == "OK") == sol.success
    assert ("not converged" in sol.message) == (sol.status == "FEASIBLE")
    # Judged in the model, or by the two-body flight where that does not confirm the model's best
    # plan (test_a_plan_the_two_body_flight_does_not_confirm_gives_way_to_the_truest_plan).
    key, value = (
        ("delta_e_j_kg", sol.evaluation.delta_e)
        if "fails the two-body check" not in sol.message
        else ("two_body_delta_e_j_kg", sol.extra["two_body_delta_e_j_kg"])
    )
    verified = [s[key] for s in sol.structures_tried if s["feasible"] and s["converged"]]
    # (Some cases have no converged structure: every structure's best plan is FEASIBLE.)
    assert value >= max(verified, default=-np.inf) * (1 - 1e-9)


def test_hill_plan_when_the_budget_ends_the_refinement_is_the_best_start_flown_in_hill():
    """With no time left for the Hill refinement, the plan is the best start flown in Eq. 3.

    That is the best of every structure's paper-model plan flown in the Hill model (feasible
    there first; when none is, the one with the smallest worst violation), not the paper-model
    choice alone: checked against each start integrated under Eq. 3 by solve_ivp DOP853.
    """
    from dataclasses import replace

    from tether_planner.optimize.model import PlanModel
    from tether_planner.optimize.planning import (
        TwoBodyCheck,
        _choice,
        _hill_refinement,
        _hill_starts,
    )
    from tether_planner.optimize.search import Budget, search

    paper = _problem(5.0, 5400.0, 2.0e4)
    paper_model = PlanModel(paper)
    outcomes = search(paper, paper_model, 5, Budget(600.0))
    chosen = _choice(paper, outcomes)
    hill = replace(paper, model="hill")
    result, n_arcs, note, _ = _hill_refinement(
        hill, PlanModel(hill), chosen, outcomes, paper_model, Budget(0.0), TwoBodyCheck(hill)
    )
    assert "cut short" in note and result.success is False

    candidates = [
        (z, *_flown_in_hill(z, hill, with_violation=True))
        for rows in _hill_starts(paper, chosen, outcomes, paper_model).values()
        for z in rows
    ]
    holding = [c for c in candidates if c[1]]
    # When no start holds the limits in Eq. 3, the one that comes closest (local.best_of).
    best = max(holding, key=lambda c: c[2]) if holding else min(candidates, key=lambda c: c[3])
    assert len(candidates) > 1
    np.testing.assert_array_equal(result.z, best[0])
    # The compiled Hill arcs (rtol 1e-13) against solve_ivp at 1e-11: these plans pass near the
    # orbiter, where the integration error is amplified (2e-7 relative here).
    assert result.value == pytest.approx(best[2], rel=1e-6)
    assert n_arcs == result.z.size // 2


def _flown_in_hill(z, hill, with_violation=False):
    """(holds the tether limit and the keep-out, Delta E J/kg) of plan z flown under Eq. 3.

    ``with_violation``: a third item, the worst violation of the two in units of the limits.

    Independent of the compiled kernels: solve_ivp DOP853, the separation sampled densely and
    each sampled local minimum refined on the dense output (a pass by the orbiter at hundreds of
    m/s falls between samples 0.7 s apart).
    """
    from scipy.optimize import minimize_scalar

    from tether_planner.optimize.decision import split
    from tether_planner.problem import Plan

    theta0, u = split(np.asarray(z)[None])
    p = Plan(float(theta0[0]), tuple(float(t) for t in u[0] * hill.t_final))
    arcs, starts, solutions = integrate_plan(p, hill, rtol=1e-11, atol=1e-6)
    pieces = []
    for a, s in zip(arcs, solutions, strict=True):
        t = np.linspace(a.t_start, a.t_end, 4001)
        r = separation(np.asarray(s(t)).T)
        for i in np.flatnonzero((r[1:-1] <= r[:-2]) & (r[1:-1] <= r[2:])) + 1:
            # The pass is refined in place: the minimum between the neighbouring samples.
            found = minimize_scalar(
                lambda x, s=s: float(separation(np.asarray(s(x)))),
                bounds=(t[i - 1], t[i + 1]),
                method="bounded",
                options={"xatol": 1e-9},
            )
            r[i] = min(r[i], found.fun)
        pieces.append(r)
    r = np.concatenate(pieces)
    r_after_exit = r[np.argmax(r > DEFAULT_KEEP_OUT_RADIUS) :]
    ok = r.max() <= hill.side.max_tether_length * (
        1 + 1e-6
    ) and r_after_exit.min() >= DEFAULT_KEEP_OUT_RADIUS * (1 - 1e-3)
    value = float(delta_e(starts[-1], hill.orbit))
    if not with_violation:
        return ok, value
    violation = max(
        r.max() / hill.side.max_tether_length - 1.0,
        1.0 - r_after_exit.min() / DEFAULT_KEEP_OUT_RADIUS,
        0.0,
    )
    return ok, value, violation


def test_a_hill_refinement_cut_short_keeps_the_best_feasible_plan_it_flew(monkeypatch):
    """The budget ending a Hill refinement loses the solver's state, not the plans it flew.

    A stand-in refinement flies two plans and is then cut short (BudgetSpent): the Hill optimum
    (feasible, worth more than every start flown in Eq. 3) and the unlimited-tether optimum (worth
    more, beyond the tether limit). The plan returned is the first, both checked by solve_ivp.
    """
    from dataclasses import replace

    import tether_planner.optimize.planning as planning
    from tether_planner.optimize.model import BudgetSpent, PlanModel
    from tether_planner.optimize.search import Budget, search

    paper = _problem(2.0, 3600.0, 2.0e4, arcs=1)
    hill = replace(paper, model="hill")
    hill_optimum = plan(hill).evaluation.plan
    beyond = plan(_problem(2.0, 3600.0, 0.0, arcs=1)).evaluation.plan
    visited = [
        np.r_[p.theta0, np.asarray(p.switch_times) / hill.t_final] for p in (hill_optimum, beyond)
    ]
    (ok_optimum, value_optimum), (ok_beyond, value_beyond) = (
        _flown_in_hill(z, hill) for z in visited
    )
    assert ok_optimum and not ok_beyond and value_beyond > value_optimum

    def cut_short(model, problem, z0, **options):
        model.metrics(np.array(visited), need_all=True)
        raise BudgetSpent()

    monkeypatch.setattr(planning, "refine", cut_short)
    paper_model = PlanModel(paper)
    outcomes = search(paper, paper_model, 1, Budget(600.0))
    chosen = planning._choice(paper, outcomes)
    starts = [
        z
        for rows in planning._hill_starts(paper, chosen, outcomes, paper_model).values()
        for z in rows
    ]
    assert all(_flown_in_hill(z, hill)[1] < value_optimum for z in starts)
    result, n_arcs, note, _ = planning._hill_refinement(
        hill,
        PlanModel(hill),
        chosen,
        outcomes,
        paper_model,
        Budget(600.0),
        planning.TwoBodyCheck(hill),
    )
    assert "cut short" in note and "the best feasible plan it flew" in note
    np.testing.assert_allclose(result.z, visited[0], rtol=0, atol=1e-15)
    assert result.value == pytest.approx(value_optimum, rel=1e-6)
    assert n_arcs == 1 and not result.success


def test_a_plan_the_two_body_flight_does_not_confirm_gives_way_to_the_truest_plan():
    """A plan the two-body flight does not confirm gives way to the plan that gains most there.

    Tau 2 / 90 min / unlimited tether: the paper model's best plan (3 arcs, 6.9e7 J/kg, 10,000 km
    out) loses energy in the two-body flight; among the structures' plans the one that gains the
    most there is chosen instead, and the note says so; auto, which has every optimum of its runs
    as candidates too, gains at least as much there.

    Reference: each structure's best plan flown by ``two_body.propagate`` (tested against solve_ivp
    DOP853 in test_two_body.py), the argmax taken here.
    """
    from tether_planner import two_body
    from tether_planner.optimize.model import PlanModel
    from tether_planner.optimize.planning import TwoBodyCheck, _choice, _confirmed_choice
    from tether_planner.optimize.search import Budget, search
    from tether_planner.problem import Plan

    problem = _problem(2.0, 5400.0, 0.0)
    outcomes = search(problem, PlanModel(problem), 5, Budget(600.0))

    def two_body_gain(outcome):
        z = outcome.result.z
        flown = two_body.propagate(Plan(z[0], tuple(z[1:] * problem.t_final)), problem)
        return flown["delta_e"]

    model_best = _choice(problem, outcomes)
    truth = two_body_gain(model_best)
    assert abs(truth - model_best.result.value) > 0.05 * abs(model_best.result.value)
    expected = max(outcomes, key=two_body_gain)
    chosen, note = _confirmed_choice(problem, outcomes, TwoBodyCheck(problem))
    assert chosen is expected and chosen is not model_best
    assert two_body_gain(chosen) > truth
    assert "fails the two-body check" in note and "chosen instead" in note
    # The plan chooses among every feasible optimum of the search's runs too (and the structures'
    # plans re-solved without collapsed arcs): at least as much in the two-body flight.
    sol = plan(problem)
    assert sol.extra["two_body_delta_e_j_kg"] >= two_body_gain(chosen) * (1 - 1e-9)
    assert "fails the two-body check" in sol.message
    flown = two_body.propagate(sol.evaluation.plan, problem)["delta_e"]
    assert sol.extra["two_body_delta_e_j_kg"] == pytest.approx(flown, rel=1e-9)


def test_where_the_two_body_flight_judges_a_structures_other_optima_are_candidates_too():
    """An outcome that is not its structure's best counts where the two-body flight judges.

    Three plans, their two-body records given: the model's best fails the check, the alternative
    gains the most in the two-body flight and is chosen; without it, the best outcome there is.
    """
    from tether_planner.optimize.local import unrefined
    from tether_planner.optimize.planning import _confirmed_choice
    from tether_planner.optimize.search import StructureOutcome

    problem = _problem(5.0, 1800.0, 0.0, arcs=2)
    model = PlanModel(problem)
    plans = {
        "best": [1.3625, 0.4271, 0.4636, 0.8107],
        "outcome": [-1.7102, 0.4179, 0.5214, 0.8247],
        "alternative": [-1.7102, 0.4179, 0.50, 0.8247],
    }
    result = {
        k: replace(unrefined(model, problem, np.array(z), k), violation={}, value=v)
        for (k, z), v in zip(plans.items(), (3.0e6, 2.0e6, 1.0e6), strict=True)
    }
    truth = {"best": (1.0e6, False), "outcome": (2.0e6, True), "alternative": (2.5e6, True)}

    def check(r):
        gain, valid = truth[r.message]
        error = abs(gain - r.value) / abs(r.value)
        return dict(two_body_delta_e_j_kg=gain, linear_model_valid=valid, linear_model_error=error)

    outcomes = [StructureOutcome(2, result[k], "", 0.0) for k in ("best", "outcome")]
    alternative = StructureOutcome(2, result["alternative"], "", 0.0)
    chosen, note = _confirmed_choice(problem, outcomes, check, [alternative])
    assert chosen is alternative and "fails the two-body check" in note
    chosen, _ = _confirmed_choice(problem, outcomes, check)
    assert chosen is outcomes[1]


def test_refine_keeps_every_runs_result_when_asked():
    """``keep`` receives the result refine returns and one per start at least."""
    from tether_planner.optimize.local import VALUE_TIE

    problem = _problem(5.0, 1800.0, 0.0, arcs=2)
    model = PlanModel(problem)
    starts = np.array([[1.3625, 0.4271, 0.4636, 0.8107], [-1.7102, 0.4179, 0.5214, 0.8247]])
    runs = []
    best = refine(model, problem, starts, keep=runs)
    assert len(runs) >= len(starts) and any(r is best for r in runs)
    # best_of prefers a converged result within VALUE_TIE of a better unconverged one.
    ceiling = problem.sign * best.value + VALUE_TIE * (abs(best.value) + 1.0)
    assert all(problem.sign * r.value <= ceiling for r in runs if feasible(r))


PEER_DELTA_E_10_60_20 = 5.08895e6
"""The constrained collocation peer's Delta E (J/kg, its control re-simulated in Eq. 3) at tau 10 /
60 min / 20 km tether, Hill model (bench/peer_constrained.py, its cached run)."""


def test_a_hill_plan_the_two_body_flight_judges_may_be_any_optimum_a_refinement_reached():
    """Tau 10 / 60 min / 20 km, Hill model: the best 3-arc optimum in Eq. 3 flies 22 % off.

    Another 3-arc optimum of the same refinement flies as planned. Choosing among each structure's
    best only, the plan was the single arc (4.933e6 J/kg, 0.969 of the collocation peer); the
    reference is the peer's value, independent of the search.
    """
    problem = replace(_problem(10.0, 3600.0, 2.0e4), model="hill", max_solve_time=60.0)
    sol = plan(problem)
    assert sol.feasible and sol.extra["linear_model_valid"]
    assert sol.evaluation.delta_e >= 0.99 * PEER_DELTA_E_10_60_20
    assert sol.extra["two_body_delta_e_j_kg"] >= 0.97 * PEER_DELTA_E_10_60_20
    r, _ = _dense_separation(sol.evaluation.plan, problem, model="hill")
    exit_index = int(np.argmax(r >= DEFAULT_KEEP_OUT_RADIUS))
    assert exit_index > 0 and r[exit_index:].min() >= DEFAULT_KEEP_OUT_RADIUS * (1 - 1e-6)


PEER_DELTA_E_2_60_20 = 2.23304e6
"""The constrained collocation peer's Delta E (J/kg, its control re-simulated in Eq. 3) at tau 2 /
60 min / 20 km tether (bench/peer_constrained.py, its cached run)."""


def test_the_paper_plan_at_tau_2_60_min_20_km_flies_as_planned_in_the_two_body_flight():
    """Tau 2 / 60 min / 20 km, paper model: the plan returned flies within 5 % in two-body flight.

    It gains about what the collocation peer's plan gains in Eq. 3 (the reference, independent of
    the search; within 20 km Eq. 3 and the two-body flight agree to 0.1 %). Measured: choosing
    among each structure's best only, the plan gained 2.115e6 J/kg in the two-body flight; on
    ee3097b the model's best plan (2.224e6) failed the two-body check (5.99 % off) and another
    optimum of the search was chosen (2.239e6 in two-body flight); with the SQP's resolved steps
    the model's best plan (2.2246e6) flies within 1 % (2.244e6).
    """
    sol = plan(_problem(2.0, 3600.0, 2.0e4))
    assert sol.feasible
    two_body = sol.extra["two_body_delta_e_j_kg"]
    assert abs(two_body - sol.evaluation.delta_e) <= 0.05 * sol.evaluation.delta_e
    assert sol.extra["two_body_delta_e_j_kg"] >= 0.99 * PEER_DELTA_E_2_60_20
    r, _ = _dense_separation(sol.evaluation.plan, _problem(2.0, 3600.0, 2.0e4))
    exit_index = int(np.argmax(r >= DEFAULT_KEEP_OUT_RADIUS))
    assert exit_index > 0 and r[exit_index:].min() >= DEFAULT_KEEP_OUT_RADIUS * (1 - 1e-6)
    assert r.max() <= 2.0e4 * (1 + 1e-6)


def test_a_structure_the_budget_cuts_short_keeps_the_best_feasible_plan_it_evaluated(monkeypatch):
    """The paper search: a structure cut short by the budget keeps its best feasible plan.

    A stand-in two-arc search evaluates a batch of two-arc plans and is then cut short
    (BudgetSpent). The two-arc outcome is the best of the batch's plans that hold the side
    conditions, judged independently here by ``local.with_violations`` and ``local.feasible``.
    """
    from tether_planner.optimize import local
    from tether_planner.optimize import search as search_module
    from tether_planner.optimize.decision import sample_plans
    from tether_planner.optimize.model import BudgetSpent, PlanModel
    from tether_planner.optimize.search import Budget, search

    problem = _problem(2.0, 1800.0, 1.0e5)
    batch = sample_plans(2, 256)

    def cut_short(problem, model, n_arcs, fewer, budget):
        model.metrics(batch, need_all=True)
        raise BudgetSpent()

    monkeypatch.setattr(search_module, "_more_arcs", cut_short)
    outcomes = search(problem, PlanModel(problem), 3, Budget(600.0))
    assert [o.tension_arcs for o in outcomes] == [1, 2]
    cut = outcomes[1]
    assert "evaluated before" in cut.note and not cut.result.success
    model = PlanModel(problem)
    conditions = local.side_conditions(problem, 2)
    rows = [
        local.LocalResult(z, float(model.energy_gain(z[None])[0]), None, None, 0, False, "", {})
        for z in batch
    ]
    held = [r for r in local.with_violations(model, conditions, rows) if local.feasible(r)]
    assert held and len(held) < len(rows)
    best = max(held, key=lambda r: r.value)
    np.testing.assert_array_equal(cut.result.z, best.z)
    assert cut.result.value == pytest.approx(best.value, rel=1e-12)


def test_a_plan_held_at_the_keep_out_sphere_is_not_said_to_pass_through_the_orbiter():
    """Tau_max 10 / 60 min / unlimited, 2 arcs: 1,500 km of tether, a tension arc at the sphere.

    The near-pass distance grows with the tether (1e-4 of it: 150 m here), but a plan that holds
    the keep-out sphere is smooth at its pass (the ridge is at r -> 0), so it is not reported as
    one passing through the orbiter; the keep-out itself is checked on a densely sampled DOP853
    flight.
    """
    from tether_planner.optimizer import near_pass_distance

    assert near_pass_distance(1.0e7) == 1.0e3
    assert 100.0 * (1.0 - 1e-5) < near_pass_distance(1.0e7, 100.0) < 100.0
    assert near_pass_distance(2.0e4, 100.0) == 10.0
    problem = _problem(10.0, 3600.0, 0.0, arcs=2)
    sol = plan(problem)
    ev = sol.evaluation
    assert sol.feasible, sol.message
    assert ev.max_tether_length > 1.0e6
    assert ev.min_separation_under_tension == pytest.approx(DEFAULT_KEEP_OUT_RADIUS, rel=1e-5)
    r, _ = _dense_separation(sol.evaluation.plan, problem)
    leaving = np.argmax(r > DEFAULT_KEEP_OUT_RADIUS)
    assert r[leaving:].min() >= DEFAULT_KEEP_OUT_RADIUS * (1.0 - 1e-4)
    assert "from the orbiter" not in sol.message, sol.message


def test_the_continuation_in_t_final_polls_the_search_budget():
    """Each continuation step's model polls the budget of the model it reports to.

    Unpolled, the 8 steps of tau 10 / 90 min / 20 km ran past a 0.25-s budget by 0.25 s. A spent
    budget stops the continuation at its first evaluation, and what it evaluated is counted.
    """
    from tether_planner.optimize.model import BudgetSpent, PlanModel
    from tether_planner.optimize.search import _continuation_schedule, continue_family

    problem = _problem(10.0, 5400.0, 2.0e4, arcs=1)
    schedule = _continuation_schedule(problem.t_final)
    assert schedule.size >= 8
    polls = []
    counter = PlanModel(problem, spent=lambda: polls.append(1) is None and len(polls) > 3)
    with pytest.raises(BudgetSpent):
        continue_family(problem, np.array([1.0, 0.8]), float(schedule[0]), schedule[1:], counter)
    assert len(polls) == 4 and counter.nfev > 0
    free = PlanModel(problem)
    start = np.array([1.0, 0.8])
    result = continue_family(problem, start, float(schedule[0]), schedule[1:3], free)
    assert np.isfinite(result.value) and free.nfev > counter.nfev


# A single-arc plan of tau 5 / 60 min / 20 km whose tension arc touches the keep-out sphere
# (where an SLSQP run of that cell's search once stalled): z = [theta0 (rad), u (switch / T_f)].
ON_SPHERE = np.array([-1.14731489, 0.82702185])


def _on_sphere_problem():
    return _problem(5.0, 3600.0, 2.0e4, arcs=1)


def test_slsqp_gradients_at_keep_out_sphere_match_fine_differences():
    """SLSQP's central differences against Richardson-extrapolated ones of 100x finer steps.

    At the keep-out sphere Delta E curves sharply: the default steps misjudge its gradient by
    ~10 %, which this test would catch; the gradient SLSQP uses must be within 1 %.
    """
    from tether_planner.optimize.local import _unit_steps, central_gradients
    from tether_planner.optimize.model import ConditionTable, PlanModel, side_conditions

    problem = _on_sphere_problem()
    model = PlanModel(problem)
    conditions = side_conditions(problem, 1)
    keep_out = [c for c in conditions if c.name == "keep_out_radius" and c.arc == 1][0]
    m = model.metrics(ON_SPHERE[None], need_all=True)
    assert abs(keep_out.value(m)[0]) <= 1e-6 * keep_out.scale  # the plan is on the sphere

    def fine_gradient(h):
        pts = np.vstack([ON_SPHERE + np.diag(h), ON_SPHERE - np.diag(h)])
        f = model.energy_gain(pts)
        return (f[:2] - f[2:]) / (2.0 * h)

    h = 1e-2 * _unit_steps(2)
    reference = (4.0 * fine_gradient(0.5 * h) - fine_gradient(h)) / 3.0
    gradient, _ = central_gradients(model, 1.0, ON_SPHERE, ConditionTable(conditions))
    assert np.abs(gradient - reference).max() <= 1e-2 * np.abs(reference).max()
    coarse = fine_gradient(_unit_steps(2))
    assert np.abs(coarse - reference).max() > 5e-2 * np.abs(reference).max()  # what it fixes


def test_slsqp_converges_from_a_plan_on_the_keep_out_sphere():
    """From the plan on the sphere SLSQP reaches a KKT point.

    It stalled there with the default steps' gradients. Checked against random feasible
    perturbations of its result.
    """
    from tether_planner.optimize.local import CONSTRAINT_TOLERANCE, _slsqp
    from tether_planner.optimize.model import PlanModel, side_conditions, total_violation

    problem = _on_sphere_problem()
    model = PlanModel(problem)
    conditions = side_conditions(problem, 1)
    result = _slsqp(model, 1.0, ON_SPHERE, conditions)
    assert result.success, result.message
    assert max(result.violation.values()) <= CONSTRAINT_TOLERANCE
    assert np.linalg.norm(result.grad) <= 1e-6 * abs(result.value)
    rng = np.random.default_rng(7)
    trials = result.z + rng.normal(size=(4000, 2)) * np.r_[1e-3, 1e-4]
    m = model.metrics(trials, need_all=True)
    ok = total_violation(conditions, m) <= CONSTRAINT_TOLERANCE
    assert ok.sum() > 100
    assert m.delta_e[ok].max() <= result.value * (1.0 + 1e-9)


def test_a_repeated_slsqp_run_returns_the_first_result_without_flying_a_plan():
    """An SLSQP run repeated on the same model (same start, conditions) costs no evaluation.

    It is the result a fresh model computes from that start, to the bit: the run is
    deterministic, so remembering it changes no plan.
    """
    from tether_planner.optimize.local import _slsqp
    from tether_planner.optimize.model import PlanModel, side_conditions

    problem = _on_sphere_problem()
    conditions = side_conditions(problem, 1)
    model = PlanModel(problem)
    first = _slsqp(model, 1.0, ON_SPHERE, conditions)
    spent = model.nfev
    assert spent > 0
    again = _slsqp(model, 1.0, np.array(ON_SPHERE, dtype=float), conditions)
    assert again is first and model.nfev == spent
    fresh = _slsqp(PlanModel(problem), 1.0, ON_SPHERE, conditions)
    assert fresh.value == first.value and np.array_equal(fresh.z, first.z)
    other = _slsqp(model, 1.0, np.asarray(ON_SPHERE) + np.r_[1e-3, 0.0], conditions)
    assert model.nfev > spent and other is not first


def test_slsqp_runs_whose_line_searches_find_no_step_end_early_with_plans_as_good(monkeypatch):
    """Tau 5 / 60 min / 20 km, two arcs, from the 12 best screened starts.

    Runs whose line searches fail SLSQP_STUCK_ITERATIONS iterations in a row end there and say so.
    Each flies fewer plans than the run from its start kept to the iteration limit, ends
    feasible, and the best of them is worth at least the best of those full runs. Which starts get
    stuck depends on the machine's floating point (an Intel and an AMD machine differed), so the
    starts are the search's own, not one pinned plan.
    """
    from tether_planner.optimize import local
    from tether_planner.optimize.model import PlanModel, side_conditions
    from tether_planner.optimize.starts import screened_starts

    problem = _problem(5.0, 3600.0, 2.0e4, arcs=2)
    conditions = side_conditions(problem, 2)
    starts = screened_starts(problem, PlanModel(problem), 2, count=12)
    stopped = []
    for z in starts:
        model = PlanModel(problem)
        run = local._slsqp(model, 1.0, z, conditions)
        if "no step found" in run.message:
            stopped.append((z, run, model.nfev))
    assert stopped
    monkeypatch.setattr(local, "SLSQP_STUCK_ITERATIONS", 10**9)
    full_values = []
    for z, run, flown in stopped:
        model = PlanModel(problem)
        full = local._slsqp(model, 1.0, z, conditions)
        assert "no step found" not in full.message
        assert local.feasible(run) and flown < model.nfev
        full_values.append(full.value)
    assert max(run.value for _, run, _ in stopped) >= max(full_values) * (1 - 1e-9)


def test_slsqp_runs_whose_objective_is_flat_end_there_at_the_optimum_they_would_reach(monkeypatch):
    """Tau 5 / 15 min, one arc on the keep-out sphere, from the 6 best screened starts.

    A run ends once its objective moved by at most SLSQP_FLAT over SLSQP_FLAT_ITERATIONS feasible
    iterates. Against the runs from the same starts without that test (which wandered at the
    noise floor of their central-difference gradients until the stuck test or SLSQP's own one
    ended them): each ends feasible within 1e-10 of that run's Delta E (relative), together they
    fly at least a fifth fewer plans, and the best of them is a constrained maximum: no random
    feasible perturbation of it is worth more.
    """
    from tether_planner.optimize import local
    from tether_planner.optimize.model import PlanModel, side_conditions, total_violation
    from tether_planner.optimize.starts import screened_starts

    problem = _problem(5.0, 900.0, 0.0, arcs=1)
    conditions = side_conditions(problem, 1)
    starts = screened_starts(problem, PlanModel(problem), 1, count=6)

    def runs():
        out, flown = [], 0
        for z in starts:
            model = PlanModel(problem)
            out.append(local._slsqp(model, 1.0, z, conditions))
            flown += model.nfev
        return out, flown

    ended, flown = runs()
    monkeypatch.setattr(local, "SLSQP_FLAT", -1.0)
    full, flown_full = runs()
    for run, reference in zip(ended, full, strict=True):
        assert local.feasible(run) and local.feasible(reference)
        assert abs(run.value - reference.value) <= 1e-10 * abs(reference.value)
    assert flown <= 0.8 * flown_full
    best = max(ended, key=lambda r: r.value)
    assert "keep_out_radius" in [c.name for c in conditions]
    rng = np.random.default_rng(3)
    trials = best.z + rng.normal(size=(4000, 2)) * np.r_[1e-3, 1e-4]
    m = PlanModel(problem).metrics(trials, need_all=True)
    ok = total_violation(conditions, m) <= local.CONSTRAINT_TOLERANCE
    assert ok.sum() > 100 and (~ok).sum() > 100  # the keep-out is active: both sides sampled
    assert m.delta_e[ok].max() <= best.value * (1.0 + 1e-9)


@pytest.mark.parametrize("model", ["paper", "hill"])
def test_condition_table_gives_each_conditions_own_numbers(model):
    """ConditionTable (one operation per metric) against the conditions one by one, to the bit.

    Values, worst violations and (Hill) gradients of random two-arc plans under every kind of
    side condition at once.
    """
    from tether_planner.optimize.model import ConditionTable, PlanModel, side_conditions

    problem = LoftingProblem(
        v0=V0,
        tau_max=5.0,
        t_final=3600.0,
        tension_arcs=2,
        model=model,
        side=SideConditions(
            max_tether_length=2.0e4,
            min_release_separation=500.0,
            zero_release_cable_rate=True,
            release_tangent=True,
            max_reel_speed=300.0,
            reel_at_limit=False,  # exact Hill gradients need plans without reels
            min_tension_separation=50.0,
        ),
    )
    conditions = side_conditions(problem, 2)
    assert {c.name for c in conditions} >= {"release_tangent", "keep_out_radius"}
    table = ConditionTable(conditions)
    rng = np.random.default_rng(1)
    z = np.column_stack([rng.uniform(-3, 3, 7), np.sort(rng.uniform(0.1, 0.95, (7, 4)), axis=1)])
    pm = PlanModel(problem)
    m = pm.metrics(z, need_all=True)
    one_by_one = np.array([c.value(m) / c.scale for c in conditions])
    np.testing.assert_array_equal(table.scaled(m), one_by_one)
    worst = np.max(
        [np.abs(v) if c.kind == "eq" else -v for c, v in zip(conditions, one_by_one, strict=True)],
        axis=0,
    )
    np.testing.assert_array_equal(table.worst_violation(table.scaled(m)), np.maximum(worst, 0.0))
    if model == "hill":
        _, gradients = pm.metrics_gradient(z)
        np.testing.assert_array_equal(
            table.scaled_gradients(gradients),
            np.array([c.gradient(gradients) / c.scale for c in conditions]),
        )


def test_sqp_stops_where_a_stencil_plan_fails_to_fly_instead_of_raising():
    """A NaN among the stencil's plans ends the SQP run with a result, and it is not verified.

    Measured: a Hill reel plan whose hold would need a push flew NaN on a stencil point, the
    step's eigen-decomposition raised LinAlgError, and the whole plan that may reel was lost.
    Here a model that fails every plan with theta0 above the start's stands in for it.
    """
    from dataclasses import replace

    from tether_planner.optimize.local import _sqp, physical_derivatives, verified
    from tether_planner.optimize.model import PlanModel, side_conditions

    problem = _on_sphere_problem()
    z0 = ON_SPHERE.copy()

    class FailsAboveTheStart(PlanModel):
        def metrics(self, z, need_all):
            m = super().metrics(z, need_all)
            fails = np.atleast_2d(z)[:, 0] > z0[0] + 1e-12
            return replace(m, delta_e=np.where(fails, np.nan, m.delta_e))

    result = _sqp(FailsAboveTheStart(problem), 1.0, z0, side_conditions(problem, 1))
    assert not result.success and "non-finite" in result.message
    np.testing.assert_array_equal(result.z, z0)
    assert np.all(np.isnan(physical_derivatives(result, problem.t_final)[1]))
    assert not verified(problem, result)


@pytest.mark.parametrize(
    "tau, t_f, limit, z0",
    [
        (2.0, 5400.0, 1.0e5, [-1.09132991, 0.26731676, 0.26845574, 0.93548938]),
        (10.0, 3600.0, 2.0e4, [0.57553745, 0.12718821, 0.12776243, 0.98237905]),
    ],
)
def test_hill_sqp_flies_backtracking_lengths_only_when_longer_ones_fail(
    monkeypatch, tau, t_f, limit, z0
):
    """A Hill SQP run whose line search flies in rounds is the run of one batch, with fewer plans.

    From the paper-model 2-arc optima under a tether limit (one converges in 12 iterations, one
    runs to the iteration limit with backtracked steps): the staged rounds give the same
    iterates (z to the bit, value, iterations, message) in fewer plans. Measured with the exact
    Hessians (one plan per iteration for the derivatives): 35 against 144 plans and 699 against
    781 (with Hessians from 2n + 1-plan stencils, which both variants fly, 0.7x at most).
    """
    from tether_planner.optimize import local
    from tether_planner.optimize.model import PlanModel, side_conditions

    problem = replace(_problem(tau, t_f, limit, arcs=2), model="hill")
    conditions = side_conditions(problem, 2)
    z0 = np.array(z0)

    def run():
        model = PlanModel(problem)
        return local._sqp(model, 1.0, z0, conditions), model.nfev

    staged, flown = run()
    monkeypatch.setattr(local, "_line_search_rounds", lambda lengths, staged: [lengths])
    batched, flown_batched = run()
    np.testing.assert_array_equal(staged.z, batched.z)
    assert (staged.value, staged.nit, staged.message) == (
        batched.value,
        batched.nit,
        batched.message,
    )
    assert staged.nit >= 10 and local.feasible(staged)
    assert flown < flown_batched


def test_short_arc_sample_is_ordered_reproducible_and_short():
    """decision.short_arc_plans: valid ordered plans, the same every call, tension arcs short.

    In most rows every tension arc lasts within SHORT_ARC_RANGE (the others are rows whose
    sampled arcs overlap, and sorting the switching times merges them).
    """
    from tether_planner.optimize.decision import (
        SHORT_ARC_RANGE,
        arc_fractions,
        ordering_ok,
        short_arc_plans,
    )

    for n_arcs in (2, 3, 5):
        z = short_arc_plans(n_arcs, 512)
        assert z.shape == (512, 2 * n_arcs) and not z.flags.writeable
        assert all(ordering_ok(row) for row in z)
        assert np.all(np.abs(z[:, 0]) <= np.pi)
        np.testing.assert_array_equal(z, short_arc_plans.__wrapped__(n_arcs, 512))
        tension = arc_fractions(z)[:, 1::2]
        low, high = SHORT_ARC_RANGE[0] * (1 - 1e-9), SHORT_ARC_RANGE[1] * (1 + 1e-9)
        assert np.mean(np.all((tension >= low) & (tension <= high), axis=1)) > 0.8
    assert short_arc_plans(1, 0).shape == (0, 2)


def test_hill_plan_under_a_20_km_tether_reaches_the_collocation_peer():
    """Tau 10 / 90 min / 20 km in Eq. 3: at least 98 % of the constrained collocation's plan.

    The reference is independent: bench/peer_constrained.py's multistart IPOPT collocation of
    Eq. 3 with the tension free on every interval, re-simulated (5.08896e6 J/kg, its cached
    result in bench/peer_constrained_results.csv). Its plan is a short pulse, an 80-min coast
    and two late tension arcs; without the short-arc starts the search found no such plan and
    returned 3.46e6 J/kg (0.68 of the peer). Feasibility is checked by solve_ivp with dense
    sampling, independent of the compiled kernels.
    """
    from dataclasses import replace

    from tether_planner.optimize.decision import to_z

    # _problem's budget, far above the 18 s this takes: the result must not depend on the load.
    hill = replace(_problem(10.0, 5400.0, 2.0e4), model="hill")
    sol = plan(hill)
    assert sol.feasible, sol.message
    ev = sol.evaluation
    ok, value = _flown_in_hill(to_z(ev.theta0, ev.switch_times, ev.t_final), hill)
    assert ok
    assert value == pytest.approx(ev.delta_e, rel=1e-6)
    assert value >= 0.98 * 5.08896e6


def test_a_budget_cut_off_early_keeps_its_deadline_and_says_why():
    """The plan that stays under a reel-speed limit stops at its share of the budget.

    Its stages still take their shares of the whole budget (the deadline), and the reason it
    gives is the share's, not a stop request's; a caller's stop still reads as one.
    """
    from tether_planner.optimize.search import Budget

    share = "its share (70%) of the time budget used up"
    cut = Budget(600.0, cutoff=(0.0, share))
    assert cut.deadline - cut.start == pytest.approx(600.0, abs=1e-6)  # rounds: perf_counter grows
    assert cut.spent() and cut.reason == share
    stopped = Budget(600.0, lambda: True, cutoff=(0.0, share))
    assert stopped.spent() and stopped.reason == "stop requested"
    assert not Budget(600.0, cutoff=(300.0, share)).spent()


PEER_PLAN_5_30 = (-1.66558, (629.0, 662.1, 687.9, 696.0, 839.7, 986.4, 1405.7))
"""The constrained collocation peer's bang-bang control at tau 5 / 30 min / unlimited tether
(bench/peer_constrained.py, its cached run): theta0 (rad) and the switching times (s) of its four
tension arcs, read off where its free tension crosses tau_max / 2."""


PEER_PLAN_2_60_100 = (
    1.73080,
    (1030.9, 1156.3, 1602.7, 1951.2, 2047.1, 2346.6, 2410.2, 2475.7, 3267.9),
)
"""The constrained collocation peer's bang-bang control at tau 2 / 60 min / 100 km tether (as
PEER_PLAN_5_30): theta0 (rad) and the switching times (s) of its five tension arcs."""


def test_extra_starts_reach_a_basin_the_standard_search_misses():
    """Tau 2 / 60 min / 100 km: more starts find a 3-arc plan, and the plan only gains.

    The reference is independent of the search: the 5-arc plan the local solver refines from the
    collocation peer's switching times (4.96e6 J/kg; the standard search's plan 4.85e6, the
    thorough one's 5.09e6).
    """
    problem = _problem(2.0, 3600.0, 1.0e5)
    standard = plan(problem)
    thorough = plan(replace(problem, extra_starts=10))
    five = replace(problem, tension_arcs=5)
    z0 = to_z(PEER_PLAN_2_60_100[0], PEER_PLAN_2_60_100[1], 3600.0)[None]
    peer = refine(PlanModel(five), five, z0)
    assert feasible(peer) and thorough.feasible
    assert thorough.evaluation.delta_e >= standard.evaluation.delta_e * (1 - 1e-9)
    assert thorough.evaluation.delta_e >= peer.value
    assert thorough.evaluation.delta_e >= 1.01 * standard.evaluation.delta_e
    r, _ = _dense_separation(thorough.evaluation.plan, problem)
    exit_index = int(np.argmax(r >= DEFAULT_KEEP_OUT_RADIUS))
    assert r[exit_index:].min() >= DEFAULT_KEEP_OUT_RADIUS * (1 - 1e-6)


def test_the_search_opens_arcs_in_another_basin_of_fewer_arcs_too():
    """Tau 5 / 30 min / unlimited tether, paper model: the best 2-arc basin leads nowhere.

    The reference is independent of the search: the 4-arc plan the local solver refines from the
    collocation peer's switching times. Opening arcs only in the best plan with one arc fewer, the
    search's best was the 2-arc plan, 1.1775e7 J/kg, for every N; the second 2-arc basin leads to
    the peer's.
    """
    problem = _problem(5.0, 1800.0, 0.0)
    sol = plan(problem)
    four = replace(problem, tension_arcs=4)
    peer = refine(PlanModel(four), four, to_z(PEER_PLAN_5_30[0], PEER_PLAN_5_30[1], 1800.0)[None])
    assert feasible(peer) and sol.feasible
    assert sol.evaluation.delta_e >= 0.99 * peer.value
    assert sol.extra["two_body_delta_e_j_kg"] >= 0.99 * sol.evaluation.delta_e
    r, _ = _dense_separation(sol.evaluation.plan, problem)
    exit_index = int(np.argmax(r >= DEFAULT_KEEP_OUT_RADIUS))
    assert exit_index > 0 and r[exit_index:].min() >= DEFAULT_KEEP_OUT_RADIUS * (1 - 1e-6)


def test_other_basin_is_the_best_feasible_optimum_outside_the_best_ones_basin():
    """theta0 counts modulo 2 pi, collapsed arcs are dropped, infeasible runs are not taken."""
    from tether_planner.optimize.local import unrefined
    from tether_planner.optimize.search import _other_basin

    problem = _problem(5.0, 1800.0, 0.0, arcs=2)
    model = PlanModel(problem)
    best = np.array([1.3625, 0.4271, 0.4636, 0.8107])
    second = np.array([-1.7102, 0.4179, 0.5214, 0.8247])
    third = np.array([1.5538, 0.4053, 0.5066, 0.5491])
    wrapped_best = best + np.r_[-4.0 * np.pi, 0.0, 0.0, 0.0]
    # 3 arcs, one of them collapsed to the minimum length
    collapsed = np.r_[second[:3], second[3] - 2e-4, second[3] - 1e-4, second[3]]
    # Held feasible whatever the rounded plans' keep-out says: the choice among runs is tested.
    runs = [
        replace(unrefined(model, problem, z, "run"), violation={})
        for z in (best, wrapped_best, second, third)
    ]
    assert runs[2].value > runs[3].value
    model.runs = {i: r for i, r in enumerate(runs)}
    np.testing.assert_array_equal(_other_basin(problem, model, 2, runs[0]), second)
    model.runs = {0: runs[0], 1: runs[1], 3: runs[3]}
    np.testing.assert_array_equal(_other_basin(problem, model, 2, runs[0]), third)
    model.runs = {0: runs[0], 1: runs[1]}
    assert _other_basin(problem, model, 2, runs[0]) is None
    three = replace(problem, tension_arcs=3)
    model.runs = {
        0: runs[0],
        1: replace(unrefined(PlanModel(three), three, collapsed, "run"), violation={}),
    }
    np.testing.assert_allclose(_other_basin(problem, model, 2, runs[0]), second, atol=3e-4)
    model.runs = {0: runs[0], 1: replace(runs[2], violation={"keep_out_radius": 1.0}), 3: runs[3]}
    np.testing.assert_array_equal(_other_basin(problem, model, 2, runs[0]), third)


PEER_PLAN_2_60 = (2.2316, (589.3, 648.5, 968.3, 1225.0, 2348.6))
"""The constrained collocation peer's bang-bang control at tau 2 / 60 min / unlimited tether in the
Hill model (bench/peer_constrained.py, its cached run): theta0 (rad) and the switching times (s) of
its three tension arcs, read off where its free tension crosses tau_max / 2."""


def test_a_hill_plan_is_refined_from_the_paper_models_other_basins_too():
    """Tau 2 / 60 min / unlimited tether, Hill model: the paper model ranks the basins otherwise.

    The reference is independent of the search: the 3-arc plan the local solver refines under
    Eq. 3 from the collocation peer's switching times (KKT conditions met, 1.730e7 J/kg). Refined
    from each structure's best paper-model plan alone, the Hill plan was a 2-arc plan worth
    1.598e7; with the paper-model search's other feasible optima as starts too, 1.753e7.
    """
    problem = replace(_problem(2.0, 3600.0, 0.0), model="hill")
    sol = plan(problem)
    three = replace(problem, tension_arcs=3)
    theta0, switch_times = PEER_PLAN_2_60
    peer = refine(PlanModel(three), three, to_z(theta0, switch_times, 3600.0)[None])
    assert feasible(peer) and sol.feasible
    assert sol.evaluation.delta_e >= 0.99 * peer.value
    r, release = _dense_separation(sol.evaluation.plan, problem, model="hill")
    exit_index = int(np.argmax(r >= DEFAULT_KEEP_OUT_RADIUS))
    assert exit_index > 0 and r[exit_index:].min() >= DEFAULT_KEEP_OUT_RADIUS * (1 - 1e-6)
    assert delta_e(release, problem.orbit) == pytest.approx(sol.evaluation.delta_e, rel=1e-6)


VISITED_2_60 = (3.03750934, 0.16204708, 0.1794123, 0.23287377, 0.29250296, 0.657837)
"""Tau 2 / 60 min / unlimited tether, Hill model, 3 arcs: the best feasible plan a Hill refinement
flew (theta0 rad, switching times / T_f), which no local solver converged at."""


def test_a_feasible_plan_no_solver_converged_at_is_polished_to_a_kkt_point():
    """One SQP run from it meets the KKT conditions, and no small feasible change gains.

    The plan and the perturbations fly in Eq. 3; feasibility is the side conditions' own test.
    """
    from tether_planner.optimize.local import (
        CONSTRAINT_TOLERANCE,
        VALUE_TIE,
        converged,
        polish,
        unrefined,
    )
    from tether_planner.optimize.model import ConditionTable, side_conditions

    problem = replace(_problem(2.0, 3600.0, 0.0, arcs=3), model="hill")
    model = PlanModel(problem)
    start = unrefined(model, problem, np.array(VISITED_2_60), "flown")
    assert feasible(start) and not converged(start)
    result = polish(model, problem, start)
    assert feasible(result) and converged(result) and result.message == "KKT conditions satisfied"
    assert result.value >= start.value - VALUE_TIE * abs(start.value)
    assert all(mu >= 0.0 for mu in result.multipliers.values())
    rng = np.random.default_rng(7)
    steps = rng.normal(size=(2000, 6)) * rng.uniform(1e-7, 1e-4, (2000, 1))
    trial = result.z + steps
    metrics = model.metrics(trial, need_all=True)
    table = ConditionTable(side_conditions(problem, 3))
    ok = table.worst_violation(table.scaled(metrics)) <= CONSTRAINT_TOLERANCE
    assert ok.sum() > 100
    assert metrics.delta_e[ok].max() <= result.value * (1 + 1e-9)


def test_a_choice_the_two_body_flight_judged_is_polished_but_not_moved():
    """The polish of a plan the two-body flight chose stays within VALUE_TIE of it.

    There the model's Delta E is not the payload's, so an SQP run that climbs it would undo the
    two-body choice; elsewhere the climb is kept. The start: VISITED_2_60 with theta0 0.05 rad off,
    flown in Eq. 3 (feasible, no solver converged there).
    """
    from tether_planner.optimize.local import VALUE_TIE, unrefined
    from tether_planner.optimize.planning import _polished
    from tether_planner.optimize.search import Budget, StructureOutcome

    problem = replace(_problem(2.0, 3600.0, 0.0, arcs=3), model="hill")
    model = PlanModel(problem)
    z = np.array(VISITED_2_60) + np.r_[0.05, np.zeros(5)]
    start = StructureOutcome(3, unrefined(model, problem, z, "flown"), "", 0.0)
    assert feasible(start.result)
    climbed = _polished(problem, model, start, Budget(600.0), climb=True)
    assert climbed.result.value > start.result.value * (1 + VALUE_TIE)
    assert _polished(problem, model, start, Budget(600.0), climb=False) is start


def test_extra_starts_never_leave_the_chosen_plan_below_the_standard_search_s():
    """Tau 5 / 60 min / unlimited, paper model, with 10 extra starts.

    The two-body flight judges the choice here (the paper model's best plans fly 9-11 % off). The
    extra starts better the 3-arc plan; the plan chosen is still worth at least the standard
    search's in the model, and as much within 1 % in the two-body flight (the choice is not
    monotone in its candidates there: the model's best plan is kept when the two-body flight
    confirms it).
    """
    problem = _problem(5.0, 3600.0, 0.0)
    standard = plan(problem)
    thorough = plan(replace(problem, extra_starts=10))
    assert standard.feasible and thorough.feasible
    assert thorough.evaluation.delta_e >= standard.evaluation.delta_e * (1 - 1e-9)
    two_body = [s.extra["two_body_delta_e_j_kg"] for s in (standard, thorough)]
    assert two_body[1] >= two_body[0] * 0.99


def test_the_record_of_the_chosen_structure_holds_the_plan_returned():
    """Tau 5 / 60 min / unlimited, paper model: the returned plan is a re-solved 5-arc plan.

    It is the 5-arc plan re-solved without its collapsed arc, a 4-arc plan worth more than the
    4-arc search's own (measured: 3.968e7 J/kg against 3.528e7). ``structures_tried`` reports per
    N the best plan found with N arcs, so the record of the returned plan's structure is worth at
    least the plan, and uses as many arcs.
    """
    sol = plan(_problem(5.0, 3600.0, 0.0))
    record = sol.structures_tried[sol.tension_arcs - 1]
    assert record["tension_arcs"] == sol.tension_arcs
    assert record["delta_e_j_kg"] >= sol.evaluation.delta_e * (1 - 1e-9)
    assert record["tension_arcs_in_use"] == sol.tension_arcs


def test_one_plan_arc_checks_agree_with_the_batched_arc_fractions():
    """ordering_ok and degenerate of one plan (Python floats) against arc_fractions' array."""
    rng = np.random.default_rng(7)
    for _ in range(3000):
        n = 2 * int(rng.integers(1, 6))
        z = np.r_[rng.normal(), np.sort(rng.random(n - 1))]
        if rng.random() < 0.5:
            # On and around the minimum arc length, out of order, and NaN.
            z[1 + rng.integers(n - 1)] = z[1] + rng.choice([0.0, 1e-4, 1.5e-4, -1e-3, np.nan])
        arcs = arc_fractions(z)
        assert ordering_ok(z) == bool((arcs >= MIN_ARC_FRACTION * (1.0 - 1e-6)).all())
        assert degenerate(z) == bool((arcs <= 1.5 * MIN_ARC_FRACTION).any())


@pytest.mark.parametrize("model", ["paper", "hill"])
def test_a_plan_measured_again_is_not_flown_again(model):
    """PlanModel.metrics of one plan asked twice: the same record, one plan flown."""
    problem = LoftingProblem(v0=10.0, tau_max=2.0, t_final=3600.0, model=model)
    pm = PlanModel(problem)
    z = np.array([[1.2, 0.7]])
    first = pm.metrics(z, need_all=True)
    again = pm.metrics(z.copy(), need_all=True)
    assert again is first and pm.nfev == 1
    fresh = PlanModel(problem).metrics(z, need_all=True)
    assert again.delta_e[0] == fresh.delta_e[0]
    other = pm.metrics(np.array([[1.2, 0.71]]), need_all=True)
    assert pm.nfev == 2 and other.delta_e[0] != first.delta_e[0]


def test_hill_structures_with_more_arcs_are_not_worth_less_than_fewer():
    """Hill, tau 2 / 60 min / 100 km: no structure below the best with fewer arcs (within 2e-3).

    Every N-arc plan with an empty arc is the (N-1)-arc plan. Refined from the paper-model plans
    alone, the Hill 3-arc structure ended at 4.916e6 J/kg, 3.3 % below the 2-arc plan's 5.084e6:
    the Hill refinement of N arcs now also starts from its (N-1)-arc plan with an arc opened. An
    opened arc is not empty (at least MIN_ARC_FRACTION of T_f, ``search``'s docstring), so a
    structure can end a little below: the 5-arc one here 3.5e-4 below the 3- and 4-arc plans with
    Hessians from differences of exact gradients, 1.35e-3 with exact Hessians (its plan has an arc
    collapsed; the plan returned is the best structure's, 5.1743e6 J/kg either way).
    """
    problem = replace(_problem(2.0, 3600.0, 1.0e5), model="hill", max_solve_time=60.0)
    sol = plan(problem)
    assert sol.feasible
    records = sorted(sol.structures_tried, key=lambda r: r["tension_arcs"])
    assert [r["model"] for r in records] == ["hill"] * 5
    best_fewer = -np.inf
    for r in records:
        assert r["feasible"]
        assert r["delta_e_j_kg"] >= best_fewer - 2e-3 * abs(best_fewer)
        best_fewer = max(best_fewer, r["delta_e_j_kg"])
    assert sol.evaluation.delta_e >= best_fewer * (1 - 1e-9)


def test_a_budget_share_ending_in_the_inserted_arcs_keeps_the_structures_refinement(monkeypatch):
    """The refinement from the (N-1)-arc plan with an arc opened runs last in a structure's share.

    When the share ends there, the structure keeps the refinement from the paper-model plans (it
    is not reported as cut short, nor replaced by a plan it merely flew).
    """
    import tether_planner.optimize.planning as planning
    from tether_planner.optimize.model import BudgetSpent

    def share_ended(*args, **kwargs):
        raise BudgetSpent()

    # Its screen of the insertions is its first evaluation.
    monkeypatch.setattr(planning, "best_screened", share_ended)
    problem = replace(_problem(2.0, 3600.0, 1.0e5, arcs=2), model="hill", max_solve_time=60.0)
    sol = plan(problem)
    assert sol.feasible and "cut short" not in sol.message, sol.message
    assert planning.VISITED not in sol.message
    two = next(r for r in sol.structures_tried if r["tension_arcs"] == 2)
    assert two["model"] == "hill" and two["converged"]
