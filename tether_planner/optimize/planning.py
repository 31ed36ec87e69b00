"""``plan`` and ``family``: the public entry points, and the PlanSolution they return.

``plan`` runs the structure search (``search``) in the paper's model, refines
the winner under the full Hill model when asked, and assembles the report: the
plan's evaluation, the local-optimality evidence (reduced Hessian, and for
constrained optima the active conditions with their KKT multipliers), the
Pontryagin certificate, and one record per arc structure tried.
"""

from __future__ import annotations

import math
import time
from collections import Counter
from dataclasses import replace
from typing import Callable

import numpy as np

from .. import pmp
from ..errors import PlanStatus
from ..evaluation import build_evaluation, reel_stretches
from ..problem import MAX_TENSION_ARCS, RANGES, LoftingProblem, Plan
from ..solution import PlanSolution
from ..two_body import LINEAR_MODEL_TOLERANCE, model_validity, plan_validity
from .decision import degenerate, drop_collapsed_arcs, to_z, warm_start
from .local import (
    ACTIVE_TOLERANCE,
    CONSTRAINT_TOLERANCE,
    KKT_GRADIENT_TOLERANCE,
    VALUE_TIE,
    BestFeasibleVisited,
    LocalResult,
    acceptable,
    best_of,
    feasible,
    near_pass_distance,
    physical_derivatives,
    polish,
    rank,
    refine,
    runs_from_starts,
    unrefined,
    verified,
)
from .model import BudgetSpent, PlanModel, side_conditions
from .search import Budget, StructureOutcome, search
from .starts import best_screened, insertion_starts, screened_starts, single_arc_grid


def certify(problem: LoftingProblem, z, metrics) -> dict:
    """Pontryagin certificate of the plan z (see ``pmp``), with the side conditions' activity.

    ``metrics`` are the batched metrics of z (a ``PlanMetrics``, leading axis of length 1).
    """
    plan = Plan(float(z[0]), tuple(float(u) * problem.t_final for u in z[1:]))
    if reel_stretches(plan, problem):
        # A reel at the speed limit is a state-constrained arc: the bang-bang adjoint of pmp
        # does not describe it, and the KKT evidence is the first-order check.
        return {
            "pmp_side_conditions_active": True,
            "pmp_certified": False,
            "pmp_error": "the plan reels at max_reel_speed (a boundary arc): see the KKT check",
        }
    active = any(
        float(np.ravel(c.value(metrics))[0]) <= ACTIVE_TOLERANCE * c.scale
        for c in side_conditions(problem, len(z) // 2)
    )
    try:
        return pmp.certificate(plan, problem, side_conditions_active=active)
    except ArithmeticError as exc:
        # A failed check must not turn a plan into a failure: it is reported as uncertified.
        return {"pmp_certified": False, "pmp_error": str(exc)}


def kkt_evidence(problem: LoftingProblem, result: LocalResult, metrics) -> dict:
    """First-order evidence with the active constraints.

    Which side conditions are active at the plan (by name; a path limit is active when it is
    at its bound on some arc), the KKT multiplier of each active constraint (>= 0 for a limit
    c >= 0 that holds the plan back; per arc for path limits, and ``arc i length`` for an arc
    at its minimum length), and the norm of the projected gradient (the Lagrangian's, J/kg per
    unit of z), which vanishes at a constrained optimum.
    """
    conditions = side_conditions(problem, result.z.size // 2)
    multipliers = result.multipliers or {}
    active = [
        c
        for c in conditions
        if c.kind == "eq"
        or c.label in multipliers
        or float(np.ravel(c.value(metrics))[0]) <= CONSTRAINT_TOLERANCE * c.scale
    ]
    kinds = {c.label: c.kind for c in conditions}
    signs = all(
        mu >= -1e-6 * (abs(result.value) + 1.0)
        for label, mu in multipliers.items()
        if kinds.get(label, "ineq") == "ineq"
    )
    grad = float(np.linalg.norm(result.grad))
    return {
        "kkt_active_conditions": sorted({c.name for c in active}),
        "kkt_multipliers": {label: float(mu) for label, mu in multipliers.items()},
        "kkt_projected_gradient": grad,
        "kkt_satisfied": bool(
            signs and grad <= KKT_GRADIENT_TOLERANCE * (abs(result.value) + 1.0)
        ),
    }


def _record(
    problem: LoftingProblem, model: PlanModel, outcome: StructureOutcome, check: TwoBodyCheck
) -> dict:
    """What ``structures_tried`` reports of one structure, in ``problem``'s model.

    The model, value, feasibility, convergence, certificate, what the winch must do for it, and the
    two-body check: Delta E in the two-body flight (J/kg) and its relative difference from the
    model's (both None when that flight failed).
    """
    r = outcome.result
    m = model.metrics(r.z[None], need_all=True)
    return {
        "model": problem.model,
        "tension_arcs": outcome.tension_arcs,
        "tension_arcs_in_use": drop_collapsed_arcs(r.z).size // 2,
        "delta_e_j_kg": float(r.value),
        "feasible": feasible(r),
        "converged": acceptable(r),
        "certified": bool(check.certificate(r, m).get("pmp_certified", False)),
        "max_tether_length_m": float(m.max_tether_length[0]),
        "max_reel_in_speed_m_s": float(np.maximum(m.max_reel_in_speed[0], 0.0)),
        "two_body_delta_e_j_kg": check(r).get("two_body_delta_e_j_kg"),
        "linear_model_error": check(r).get("linear_model_error"),
        "solve_time_s": float(outcome.solve_time),
    }


def _violation_text(problem: LoftingProblem, n_arcs: int, result: LocalResult, name: str) -> str:
    """How far the plan misses the side condition ``name``, in the condition's unit.

    A limit also gets the miss as a share of the limit (``result.violation`` holds the miss in
    units of the condition's scale, which for a limit is the limit itself).
    """
    condition = next(c for c in side_conditions(problem, n_arcs) if c.name == name)
    miss = result.violation[name]
    text = f"{name} violated by {miss * condition.scale:.3g} {condition.unit}"
    if condition.kind == "ineq" and condition.scale == abs(condition.offset):
        text += f" ({miss:.1%} of its limit {condition.scale:.4g} {condition.unit})"
    return text


def _assemble(
    problem: LoftingProblem,
    result: LocalResult,
    model: PlanModel,
    n_arcs: int,
    note: str,
    tried,
    t0: float,
    check: TwoBodyCheck = None,
) -> PlanSolution:
    """The PlanSolution of ``result``; ``check`` (optional): the two-body checks done so far."""
    t_f = problem.t_final
    theta0 = float(math.atan2(math.sin(result.z[0]), math.cos(result.z[0])))
    switch = tuple(float(u * t_f) for u in result.z[1:])
    metrics = model.metrics(result.z[None], need_all=True)
    evaluation = build_evaluation(Plan(theta0, switch), problem, metrics.row(0))
    grad_norm, eig = physical_derivatives(result, t_f)
    violated = tuple(name for name, v in result.violation.items() if v > CONSTRAINT_TOLERANCE)
    is_feasible = not violated and result.in_order
    kind = "maximum" if problem.objective == "loft" else "minimum"
    near_pass = evaluation.min_separation_under_tension < near_pass_distance(
        evaluation.max_tether_length, problem.side.keep_out_radius
    )
    local = verified(problem, result) and (result.corner or not near_pass)
    kkt = kkt_evidence(problem, result, metrics)
    verdict = f"verified local {kind}" if local else f"not a verified local {kind}"
    if kkt["kkt_active_conditions"]:
        verdict += (
            f" under the active {', '.join(kkt['kkt_active_conditions'])} "
            f"(KKT {'satisfied' if kkt['kkt_satisfied'] else 'not satisfied'})"
        )
    if near_pass and result.corner:
        verdict += (
            f" by its neighbours: a corner where the payload passes "
            f"{evaluation.min_separation_under_tension:.3g} m from the orbiter"
        )
    elif near_pass:
        verdict += (
            f" (a tension arc passes {evaluation.min_separation_under_tension:.3g} m from the "
            "orbiter: "
            "Delta E is not smooth there; keep_out_radius avoids it)"
        )
    # A feasible plan is a plan the winch can fly: it is returned whatever the local solver's
    # convergence, as FEASIBLE when that did not converge (so status and 'converged' agree).
    if not is_feasible:
        status = PlanStatus.INFEASIBLE
        message = (
            "infeasible: "
            + ", ".join(_violation_text(problem, n_arcs, result, n) for n in violated)
            if violated
            else "infeasible: switching times out of order"
        )
        message += f" ({note})"
    elif degenerate(result.z):
        status = PlanStatus.FEASIBLE
        message = (
            f"feasible, not converged: an arc of the {n_arcs}-tension-arc plan shrank to the "
            "minimum "
            f"length (a structure with fewer arcs does about as well) ({note}); {verdict}"
        )
    elif not result.success:
        status = PlanStatus.FEASIBLE
        message = (
            f"feasible, not converged ({result.message}): the best plan found, without a "
            "converged "
            f"local solver's evidence ({note}); {verdict}"
        )
    else:
        status = PlanStatus.OK
        message = f"converged ({note}); {verdict}"
    if check is None:
        pontryagin = certify(problem, result.z, metrics)
    else:
        pontryagin = check.certificate(result, metrics)
    certificate = dict(pontryagin, **kkt)
    return PlanSolution(
        # A collapsed arc is no convergence in this structure, whatever the solver said (status and
        # 'converged' agree).
        evaluation=evaluation,
        objective=problem.objective,
        success=bool(result.success) and status != PlanStatus.FEASIBLE,
        feasible=is_feasible,
        status=status,
        message=message,
        violated=violated,
        nit=result.nit,
        nfev=model.nfev,
        gradient_norm=grad_norm,
        hessian_eigenvalues=tuple(problem.sign * float(e) for e in eig),
        local_optimum=local,
        solve_time=time.perf_counter() - t0,
        tension_arcs=n_arcs,
        structures_tried=tuple(tried),
        certificate=certificate,
        extra=model_validity(evaluation) if check is None else check(result),
    )


def plan(problem: LoftingProblem, should_stop: Callable[[], bool] = None) -> PlanSolution:
    """Optimal plan for ``problem``: theta0 and the switching times maximising Delta E (Eq. 25-26).

    Parameters
    ----------
    problem : LoftingProblem
        Mission, objective, number of tension arcs (N: the best plan with at most N; 'auto':
        at most MAX_TENSION_ARCS), side conditions and the time budget ``max_solve_time`` (s).
    should_stop : callable, optional
        Polled between stages of the search; when it returns True the search ends as if the
        budget were spent (a node shutting down uses it).

    Returns
    -------
    PlanSolution
        Never raises for a valid problem: failures come back with ``success=False``
        or ``feasible=False`` and a message naming the cause.
    """
    if problem.model == "hill" and problem.reel_cap > 0.0:
        return _with_and_without_reels(problem, should_stop)
    return _plan_within(problem, Budget(problem.max_solve_time, should_stop))


def _plan_within(problem: LoftingProblem, budget: Budget) -> PlanSolution:
    """:func:`plan` of ``problem`` within ``budget``; a numerical failure is a failed plan."""
    t0 = time.perf_counter()
    model = PlanModel(problem)
    try:
        return _plan(problem, model, t0, budget)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        return _failure(problem, model, t0, f"not converged: {type(exc).__name__}: {exc}")


UNDER_LIMIT_SHARE = 0.7
"""Share of a Hill plan's budget after which the plan staying under the reel-speed limit stops.

It plans with the whole budget's internal shares (its paper-model search gets HILL_SEARCH_SHARE
of all of it) and is stopped at this share: given half the budget outright, its paper-model
search got half as long, and tau 5 / 30 min / 100 km / 100 m/s auto came out at 1.50e6 J/kg
against 2.07e6 with the whole budget. Stopped at half of it (before 3362e48, when that plan
needed about 4 s of the 10, then 7 s): that cell's plan that may reel came out at 1.50e6 again
and tau 5 / 90 min at 2.87e6 against 3.24e6 staying under, so reeling made the plan worse. At
0.7 neither does; the price is where both searches need the whole budget (tau 10 / 90 min: the
reel search's 3 s find no reel, 2.94e6, where 5 s found 5.60e6)."""


def _with_and_without_reels(problem: LoftingProblem, should_stop) -> PlanSolution:
    """A Hill plan that may reel at the speed limit: the better of two searches.

    Every plan that stays under the limit flies unchanged when the winch may reel at it, so the
    plan that stays under (exact gradients: ``reel_at_limit`` false) is searched first, stopped
    at UNDER_LIMIT_SHARE of the budget, then the plan that may reel (finite differences) in the
    rest; the better feasible one is returned. Measured (bench_reel_at_limit, Hill, 10 s), the
    reel search alone ended below the plan that stays under in 3 of the first 9 rows (tau 5 /
    60 min auto: 1.57e6 against 2.8e6 J/kg): its seeds are paper-model reels, and the paper
    model drops the gravity gradient, as large as a reel's tension.
    """
    under = replace(problem, side=replace(problem.side, reel_at_limit=False))
    t0 = time.perf_counter()
    # The whole budget, so its stages take their shares of all of it, cut off at this share.
    share = f"its share ({UNDER_LIMIT_SHARE:.0%}) of the time budget used up"
    first = _plan_within(
        under,
        Budget(
            problem.max_solve_time,
            should_stop,
            cutoff=(UNDER_LIMIT_SHARE * problem.max_solve_time, share),
        ),
    )
    rest = max(problem.max_solve_time - (time.perf_counter() - t0), RANGES["max_solve_time"][0])
    model = PlanModel(problem)
    try:
        second = _plan(problem, model, time.perf_counter(), Budget(rest, should_stop))
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        second = _failure(problem, model, t0, f"not converged: {type(exc).__name__}: {exc}")

    def key(s: PlanSolution) -> tuple:
        value = problem.sign * s.evaluation.delta_e if s.evaluation is not None else -math.inf
        return (s.evaluation is not None and s.feasible, value)

    best, other = (second, first) if key(second) >= key(first) else (first, second)
    if other.evaluation is not None:
        which = "may reel at max_reel_speed" if best is second else "stays under max_reel_speed"
        best = replace(
            best,
            message=f"{best.message}; the plan that {which} (the other ended at "
            f"{other.evaluation.delta_e:.4g} J/kg, {str(other.status)})",
        )
    return replace(best, solve_time=time.perf_counter() - t0, nfev=first.nfev + second.nfev)


def _failure(problem: LoftingProblem, model: PlanModel, t0: float, message: str) -> PlanSolution:
    # No evaluation: the search has no plan to report, and the Eq. 29 start's numbers
    # would read as a plan to fly.
    return PlanSolution(
        evaluation=None,
        objective=problem.objective,
        success=False,
        feasible=False,
        status=PlanStatus.NOT_CONVERGED,
        message=message,
        nfev=model.nfev,
        solve_time=time.perf_counter() - t0,
    )


STRUCTURE_TIE = 1e-6
"""Relative Delta E within which a structure with fewer tension arcs is preferred.

An N-arc plan with an arc shrunk to nothing is the (N-1)-arc plan, and the simpler plan is the
one to fly."""


def _fewest_arcs_among_best(problem: LoftingProblem, outcomes) -> StructureOutcome:
    """The outcome with the fewest tension arcs among those as good as the best, feasible first."""
    best = best_of(problem, [o.result for o in outcomes])
    if not feasible(best):
        # The plan that comes closest to the side conditions (best_of), whatever its arcs.
        return next(o for o in outcomes if o.result is best)
    floor = problem.sign * best.value - STRUCTURE_TIE * (abs(best.value) + 1.0)
    return next(
        o
        for o in outcomes
        if feasible(o.result) == feasible(best) and problem.sign * o.result.value >= floor
    )


def _flyable(result: LocalResult) -> bool:
    """Feasible, and no collapsed arc left once the collapsed inner arcs are dropped.

    A collapsed last tension arc is a release after a long coast: in free flight the orbital energy
    is conserved, so what Eq. 25 gains along that coast is the linear model's error (thousands of
    km out, with an unlimited tether), not a better plan; the search does not choose such plans.
    """
    return feasible(result) and not degenerate(drop_collapsed_arcs(result.z))


def _choice(problem: LoftingProblem, outcomes) -> StructureOutcome:
    """The best flyable plan over the structures, whatever its optimality evidence says.

    Fewest arcs among equals, a converged one among near-equals; the evidence is reported, not
    ranked.
    """
    return _fewest_arcs_among_best(
        problem, [o for o in outcomes if _flyable(o.result)] or outcomes
    )


class TwoBodyCheck:
    """The two-body check (``two_body.plan_validity``) of candidate plans, each plan once.

    Called with a result of ``problem``'s model, returns the check's record; ``problem`` gives the
    plan's T_f, v0, tau_max and orbit (the two-body flight does not depend on ``problem.model``).
    It also keeps each plan's Pontryagin certificate (:meth:`certificate`): the chosen structure's
    record in ``structures_tried`` and the returned plan are the same plan.
    """

    def __init__(self, problem: LoftingProblem):
        self.problem = problem
        self._done = {}
        self._certificates = {}

    def certificate(self, result: LocalResult, metrics) -> dict:
        """:func:`certify` of the plan ``result.z`` in ``problem``'s model (its ``metrics``)."""
        key = np.asarray(result.z, dtype=float).tobytes()
        if key not in self._certificates:
            self._certificates[key] = certify(self.problem, result.z, metrics)
        return self._certificates[key]

    def __call__(self, result: LocalResult) -> dict:
        """The check's record (``two_body.plan_validity``) of the plan ``result.z``."""
        key = np.asarray(result.z, dtype=float).tobytes()
        if key not in self._done:
            z, t_f = result.z, self.problem.t_final
            plan = Plan(float(z[0]), tuple(float(u) * t_f for u in z[1:]))
            self._done[key] = plan_validity(plan, self.problem, float(result.value))
        return self._done[key]


def _two_body_gain(problem: LoftingProblem, outcome: StructureOutcome, check: TwoBodyCheck):
    """The objective sign * Delta E (J/kg) of the plan in the two-body flight (-inf: it failed)."""
    gain = check(outcome.result).get("two_body_delta_e_j_kg")
    return -math.inf if gain is None else problem.sign * gain


def _describe(problem: LoftingProblem, outcome: StructureOutcome, check: TwoBodyCheck) -> str:
    """The plan of an outcome in words: arcs, Delta E in its model and in the two-body flight."""
    validity = check(outcome.result)
    head = (
        f"{outcome.tension_arcs} tension arcs, {outcome.result.value:.4g} J/kg in the "
        f"{problem.model} model"
    )
    if "linear_model_error" not in validity:
        return f"{head}, its two-body flight failed: {validity['two_body_error']}"
    return (
        f"{head}, {validity['two_body_delta_e_j_kg']:.4g} J/kg in the two-body flight "
        f"({100.0 * validity['linear_model_error']:.3g} % off)"
    )


def _confirmed_choice(
    problem: LoftingProblem, outcomes, check: TwoBodyCheck, alternatives=()
) -> tuple:
    """:func:`_choice`, judged by the two-body flight when that does not confirm it.

    Physics first: when the two-body check does not confirm the model's best plan (its Delta E
    off by more than LINEAR_MODEL_TOLERANCE: unlimited-tether plans thousands of km out, multi-arc
    paper-model plans that accumulate the gravity gradient the paper drops on tension arcs), the
    model's ranking of the plans is not the payload's, and the flyable plan that gains the most in
    the two-body flight is chosen instead, among ``outcomes`` and ``alternatives`` (outcomes that
    are not their structure's best in the model, candidates only there). Returns the outcome and a
    note (empty when the model's choice is confirmed).
    """
    best = _choice(problem, outcomes)
    if not _flyable(best.result) or check(best.result)["linear_model_valid"]:
        return best, ""
    truest = max(
        (o for o in [*outcomes, *alternatives] if _flyable(o.result)),
        key=lambda o: _two_body_gain(problem, o, check),
    )
    note = (
        f"; the best plan in the {problem.model} model ({_describe(problem, best, check)}) fails "
        f"the two-body check (tolerance {100.0 * LINEAR_MODEL_TOLERANCE:g} %)"
    )
    if not np.array_equal(truest.result.z, best.result.z):  # a plan can be two outcomes
        note += (
            ": chosen instead the plan that gains the most there "
            f"({_describe(problem, truest, check)})"
        )
    if not check(truest.result)["linear_model_valid"]:
        note += ": its numbers are the model's, not the payload's"
    return truest, note


def _without_collapsed_arcs(
    problem: LoftingProblem, model: PlanModel, outcome: StructureOutcome, budget: Budget
) -> StructureOutcome:
    """The best plan with an arc collapsed to the minimum length, re-solved without that arc.

    Such a plan is a plan with fewer arcs (up to the collapsed arc's few tenths of a second);
    solved in that structure it converges where the collapsed arc kept the solver at the
    arc-length bound. Kept only when it is worth as much (VALUE_TIE).
    """
    z = drop_collapsed_arcs(outcome.result.z)
    if z.size == outcome.result.z.size:
        return outcome
    t0 = time.perf_counter()
    result = refine(model, problem, z, spent=budget.spent)
    if best_of(problem, [outcome.result, result]) is not result:
        return outcome
    return StructureOutcome(
        z.size // 2,
        result,
        outcome.note + "; its collapsed arcs removed",
        outcome.solve_time + time.perf_counter() - t0,
    )


POLISHED = "; then polished by an SQP run from it"
"""Note of a plan :func:`_polished` converged."""


def _polished(
    problem: LoftingProblem,
    model: PlanModel,
    outcome: StructureOutcome,
    budget: Budget,
    climb: bool,
) -> StructureOutcome:
    """The chosen plan polished (``local.polish``) while the budget lasts; as it was otherwise.

    Without ``climb`` (a choice the two-body flight judged) the polished plan is kept only within
    VALUE_TIE of the chosen one: the SQP run climbs the model's Delta E, which there is not the
    payload's (tau 5 / 90 min / unlimited, Hill model: 2.2x in the model from the plan the
    two-body flight chose). Measured on the 27-cell grid against no polish: Hill model (60-s
    budget), 3 of 20 FEASIBLE plans converge (OK), Delta E the same or up to 0.33 % higher, about
    0.02 s a polish; paper model (10 s), 1 of 12 converges and one gains 0.46 % (tau 10 / 30 min /
    unlimited), about 0.27 s a polish.
    """
    if budget.spent():
        return outcome
    t0 = time.perf_counter()
    model.spent = budget.spent
    try:
        result = polish(model, problem, outcome.result)
    except BudgetSpent:
        return outcome
    finally:
        model.spent = None
    before = outcome.result.value
    moved = abs(result.value - before) > VALUE_TIE * (abs(before) + 1.0)
    if result is outcome.result or (moved and not climb):
        return outcome
    return StructureOutcome(
        outcome.tension_arcs,
        result,
        f"{outcome.note}{POLISHED}",
        outcome.solve_time + time.perf_counter() - t0,
    )


def _collapsed_arcs_removed(
    problem: LoftingProblem, model: PlanModel, outcomes, budget: Budget
) -> list:
    """Each structure's plan with collapsed arcs re-solved without them, once per reduced plan.

    Kept where worth as much (:func:`_without_collapsed_arcs`): more candidates for a choice the
    two-body flight judges (otherwise only the plan chosen is re-solved; re-solving them all took
    the grid's median plan from 4.3 to 5.9 s, every Delta E the same). The two-body flight can rank
    such a plan above every structure's own. Measured, paper model, tau 5 / 60 min / unlimited, 10
    extra starts: the 5-arc plan (3.911e7 J/kg, 3.484e7 in the two-body flight) re-solved with 4
    arcs is worth 3.968e7 (3.601e7), and is chosen; without it the choice was a 3-arc plan, 3.888e7
    (3.575e7).
    """
    out, seen = [], []
    for o in outcomes:
        z = drop_collapsed_arcs(o.result.z)
        if z.size == o.result.z.size or any(np.array_equal(z, s) for s in seen):
            continue
        seen.append(z)
        if budget.spent():
            break
        try:
            resolved = _without_collapsed_arcs(problem, model, o, budget)
        except BudgetSpent:
            break
        if resolved is not o:
            out.append(resolved)
    return out


HILL_NOT_DONE = "Hill refinement not done"
"""Start of the message of a Hill-model plan that is the paper-model plan flown in Hill."""
HILL_SEARCH_SHARE = 0.25
"""Share of the time budget of the paper-model structure search in a Hill-model plan.

The rest is the Hill refinement's (which always gets to start with at least the paper-model
choice). Measured over the 27-cell grid (bench_peer_constrained, 10 s): against 0.6, 0.25 gains
where the budget binds (tau 10 / 90 min / 20 km 1.22e6 -> 3.03e6 J/kg, 5/90/20 km +8.8 %,
2/60/20 km +2.2 %) and loses at most 5.7 % (10/60/unlimited); 0.4 lost 10/90/20 km (7.5e5)."""


HILL_SCREEN_TRIGGER = 0.05
"""Relative difference between a paper-model plan's Delta E and its Delta E flown in Eq. 3
beyond which the paper model's plans are poor Hill starts, and the Hill refinement screens
single-arc plans in Eq. 3 as well (:func:`_hill_screened_single_arcs`); the plans compared are the
paper-model choice and the best single arc (:func:`_paper_misleads`). Where the gravity
gradient the paper model drops on tension arcs adds up (measured: tau 10 / 90 min / 20 km, the
paper single arc 4.29e6 J/kg flies at 1.78e6), its basins are not the Hill model's; on the 21 paper
cases the difference is at most 2.6 % (tau_max 2, T_f 90 and 105 min), and the screen (0.1-1 s)
is not run. With the choice alone (before 2026-12-24) Hill auto at tau 10 / 90 min / 20 km, whose
choice (4 arcs) flies within 5 %, reported its 1-arc structure at 5.1e4 J/kg (3.46e6 now, as
tension_arcs 1 gives), and 10 / 60 min / 20 km at 3.76e6 (4.93e6 now)."""
HILL_SCREEN_STARTS = 3
"""Single-arc plans screened in Eq. 3 that join the Hill refinement's starts."""


def _hill_screened_single_arcs(problem: LoftingProblem, model: PlanModel, budget: Budget) -> list:
    """The best distinct single-arc plans of the grid and the quasi-random sample, in Eq. 3.

    Screened as the paper-model search screens them (``starts.screened_starts``: side conditions
    first, then Delta E), but flown in the Hill model; none when the budget ends the screen.
    """
    model.spent = budget.spent
    try:
        return list(
            screened_starts(
                problem, model, 1, extra=single_arc_grid(problem)[2], count=HILL_SCREEN_STARTS
            )
        )
    except BudgetSpent:
        return []
    finally:
        model.spent = None


HILL_OTHER_BASINS = 2
"""Distinct paper-model local optima per structure, beyond its best, that join the Hill
refinement's starts (:func:`_hill_starts`).

The paper model drops the gravity gradient on tension arcs, so it can rank two basins the other way
round from Eq. 3. Measured over the 27-cell Hill grid (bench_peer_constrained, 10-s budget, against
the constrained collocation peer's cached values, each side run alone): 0 -> 2 with
HILL_CONSTRAINED_STARTS 2 -> 4 took the cells at or above the peer from 9 to 12 and the median ours
/ peer from 0.991 to 0.998 (tau 2 / 60 min / unlimited 0.927 -> 1.017, 2 / 60 min / 20 km 0.978 ->
0.991), none more than 0.04 % lower, median time 5.7 -> 7.0 s. With 1 other basin, or with 2
refined from two starts only, 10 and 11 cells, and one cell up to 17 % lower."""
HILL_CONSTRAINED_STARTS = 4
"""Starts per structure from which the Hill refinement's constrained solver runs (``refine``)."""
BASIN_SEPARATION = 1e-3
"""Two plans whose decision vectors (theta0 rad, switching times / T_f) differ by less than this
in every component are one start of the Hill refinement."""


def _hill_starts(
    problem: LoftingProblem, chosen: StructureOutcome, outcomes, paper_model: PlanModel
) -> dict:
    """Starts of the Hill refinement by number of tension arcs, in the order to refine them.

    The paper-model choice, then each structure's best plan from the best (feasible first, then
    Delta E in the paper model) down, then up to HILL_OTHER_BASINS more feasible local optima of
    each structure among the paper-model search's SLSQP runs (``paper_model.runs``), best first;
    each with arcs collapsed to the minimum length removed (such a plan belongs to the structure
    with fewer arcs), no two within BASIN_SEPARATION.
    """
    starts = {}
    ranked = sorted(outcomes, key=lambda o: rank(problem, o.result), reverse=True)
    for z in [chosen.result.z] + [o.result.z for o in ranked]:
        z = drop_collapsed_arcs(z)
        rows = starts.setdefault(z.size // 2, [])
        if not any(np.array_equal(z, row) for row in rows):
            rows.append(np.asarray(z, dtype=float))
    optima = sorted(
        (r for r in paper_model.runs.values() if feasible(r)),
        key=lambda r: problem.sign * r.value,
        reverse=True,
    )
    taken = Counter()  # other optima added per number of tension arcs
    for r in optima:
        z = drop_collapsed_arcs(r.z)
        n_arcs = z.size // 2
        rows = starts.setdefault(n_arcs, [])
        if taken[n_arcs] < HILL_OTHER_BASINS and not any(
            np.abs(z - row).max() < BASIN_SEPARATION for row in rows
        ):
            rows.append(z)
            taken[n_arcs] += 1
    return starts


FLOWN = "the paper-model plan flown in the Hill model (worth more there than its Hill refinements)"
SCREENED = (
    "a single-arc plan screened in the Hill model (worth more there than its Hill refinements)"
)
VISITED = (
    "the best feasible plan a Hill refinement flew (its solver ended lower, or the time budget "
    "cut it short)"
)


def _paper_misleads(chosen: StructureOutcome, outcomes, flown) -> bool:
    """True when the paper choice or best single arc flies off in Eq. 3 (HILL_SCREEN_TRIGGER).

    ``flown`` are the Hill refinement's starts as flown in the Hill model, the choice first.
    """
    pairs = [(chosen.result, flown[0].result)]
    single = next((o for o in outcomes if o.tension_arcs == 1), None)
    if single is not None:
        z = drop_collapsed_arcs(single.result.z)
        single_flown = next(
            (f for f in flown if f.tension_arcs == 1 and np.array_equal(f.result.z, z)), None
        )
        if single_flown is not None:
            pairs.append((single.result, single_flown.result))
    return any(
        not abs(hill.value - paper.value) <= HILL_SCREEN_TRIGGER * abs(paper.value)
        for paper, hill in pairs
    )


def _hill_refinement(
    problem: LoftingProblem,
    model: PlanModel,
    chosen: StructureOutcome,
    outcomes,
    paper_model: PlanModel,
    budget: Budget,
    check: TwoBodyCheck,
) -> tuple:
    """The best plan under the full Hill model (Eq. 3), refined from the paper-model plans.

    Within the time budget. The paper model drops the gravity gradient on tension arcs, so its
    ranking of arc structures and basins need not be the Hill model's: every structure the search
    solved is refined under Eq. 3 from its best plans (:func:`_hill_starts`), fewest arcs first,
    and the best flyable Hill result is kept as :func:`_choice` keeps it (a better feasible plan is
    not traded for a converged one). Each structure has an equal share of the time left. Every
    start as flown in the Hill model (its side conditions checked there) is a candidate too, so no
    refinement that ends below the best of them is reported; that one is also the plan when the
    budget ends the refinement before the first structure is done (the paper-model choice alone
    can break a limit in Eq. 3 where another structure's plan does not). Where the paper-model
    choice or the best single arc flies more than HILL_SCREEN_TRIGGER off its value in Eq. 3, or
    the plans may reel at the speed limit, single-arc plans screened in Eq. 3 join the single
    arc's starts after the paper-model plans, best in Eq. 3 first (with reels, tau 2 / 90 min /
    100 km / 100 m/s, one arc: 1.27e6 J/kg without the screen, 2.46e6 with it; a dense Hill grid's
    best 2.48e6). Returns the result, its number of tension arcs, a note and the best Hill outcome
    of each structure it has one of ({tension arcs: StructureOutcome}; refined or flown, as
    :func:`_choice` ranks them).
    """
    starts = _hill_starts(problem, chosen, outcomes, paper_model)
    # Every start as flown in the Hill model is a Hill plan too (a few evaluations): the answer
    # when the budget ends the refinement early, and a floor under the refined plans.
    flown = [
        StructureOutcome(n_arcs, unrefined(model, problem, z, FLOWN), "", 0.0)
        for n_arcs, rows in starts.items()
        for z in rows
    ]
    screened = []
    # A plan that reels at the speed limit is screened in Eq. 3 whatever its paper-model value
    # says: the paper model drops the gravity gradient, as large there as the reel's tension.
    if _paper_misleads(chosen, outcomes, flown) or problem.reel_cap > 0.0:
        # After the paper-model plans, best in Eq. 3 first: the constrained solver runs from the
        # first two starts, so the paper model's single arc keeps its refinement (put behind the
        # screened plans, tau 2 / 60 min / 20 km lost 3.7 %) and the best screened plan gets one.
        found = [
            unrefined(model, problem, z, SCREENED)
            for z in _hill_screened_single_arcs(problem, model, budget)
        ]
        found.sort(key=lambda r: rank(problem, r), reverse=True)
        screened = [r.z for r in found]
        starts.setdefault(1, []).extend(screened)
        flown += [StructureOutcome(1, r, "", 0.0) for r in found]
    done, cut, alternatives = [], [], []
    # Fewest arcs first: a structure with few arcs refines in a fraction of its share and leaves
    # the rest to the next ones (the shares are of what is left), while a many-arc structure
    # first could use up its share and leave the cheap ones none.
    for i, n_arcs in enumerate(sorted(starts)):
        if budget.spent():
            break
        # Each structure gets an equal share of what is left (the first all of it when it is the
        # only one): once the share is used its evaluations raise
        # BudgetSpent, so a slow structure cannot starve the next; a structure cut short is dropped
        # (the plan flown below is the safety net).
        share_spent = _share(budget, budget.deadline, len(starts) - i)
        t0 = time.perf_counter()
        runs = []
        fewer = next((o for o in done if o.tension_arcs == n_arcs - 1), None)
        result, visited = _within_share(
            problem,
            model,
            n_arcs,
            share_spent,
            _hill_refined,
            np.array(starts[n_arcs]),
            fewer,
            runs,
        )
        if result is None:
            cut.append(n_arcs)
        if visited.z is not None:
            # A candidate whether or not the refinement finished: it cannot be worse than what the
            # refinement returns by more than the tie that prefers a converged result.
            flown.append(
                StructureOutcome(n_arcs, unrefined(model, problem, visited.z, VISITED), "", 0.0)
            )
        if result is not None and math.isfinite(result.value):  # NaN: the flight in Eq. 3 fails
            done.append(StructureOutcome(n_arcs, result, "", time.perf_counter() - t0))
        # The structure's other local optima: where the two-body flight judges the choice, the
        # best one in Eq. 3 can be a plan that flies far off (a pass near the orbiter that the
        # model difference moves) while another optimum flies as planned (tau 10 / 60 min /
        # 20 km, 3 arcs: 5.084e6 J/kg in Eq. 3, 3.96e6 in the two-body flight; another 5.077e6
        # and 4.99e6).
        alternatives += [
            StructureOutcome(n_arcs, r, "", 0.0)
            for r in runs
            if r is not result and feasible(r) and math.isfinite(r.value)
        ]
    extra = []
    if problem.extra_starts > 0 and not budget.spent():
        extra = _hill_screened_runs(problem, model, sorted(starts), budget)
    if not done and not extra:
        best, validity_note = _confirmed_choice(problem, flown, check)
        why = budget.reason or "no Hill refinement ended with a plan that flies in Eq. 3"
        result = replace(best.result, message=f"{HILL_NOT_DONE}: {why}")
        what = {
            FLOWN: "the best paper-model plan flown in the Hill model",
            SCREENED: "the best single-arc plan screened in the Hill model",
        }.get(best.result.message, "the best feasible plan it flew")
        return (
            result,
            best.tension_arcs,
            f"; the Hill refinement was cut short ({why}): {what}{validity_note}",
            _best_per_structure(problem, flown),
        )
    done.sort(key=lambda o: o.tension_arcs)
    best, validity_note = _confirmed_choice(problem, done + extra + flown, check, alternatives)
    polished = _polished(problem, model, best, budget, climb=not validity_note)
    polish_note = ""
    refined = done + extra  # the records see every refinement of a structure
    if polished is not best:
        refined.append(polished)
        polish_note = POLISHED
    extra_note = ""
    if extra:
        extra_note = (
            f"; {problem.extra_starts} more constrained runs per structure from plans screened in "
            f"the Hill model (extra_starts) for {', '.join(str(o.tension_arcs) for o in extra)} "
            f"tension arcs{' gave the plan' if any(best is o for o in extra) else ''}"
        )
    if any(best is o for o in flown):
        return (
            polished.result,
            polished.tension_arcs,
            f"; its Hill refinements all ended lower: {best.result.message}{extra_note}"
            f"{polish_note}{validity_note}",
            _best_per_structure(problem, refined + flown),
        )
    screened_done = len(screened) if any(o.tension_arcs == 1 for o in done) else 0
    count = sum(len(starts[o.tension_arcs]) for o in done) - screened_done
    note = (
        f"; refined under the full Hill model from {count} paper-model "
        f"plan{'s' if count > 1 else ''}"
    )
    if screened_done:
        note += f" and {screened_done} single-arc plans screened in the Hill model"
    if len(done) > 1:
        note += (
            f" with {', '.join(str(o.tension_arcs) for o in done)} "
            f"tension arcs (best in the Hill model: {best.tension_arcs})"
        )
    if cut:
        note += (
            f"; the Hill refinement of {', '.join(map(str, cut))} tension arcs was cut short by "
            "its share of the "
            "time budget"
        )
    if budget.reason:
        note += f"; the Hill refinement stopped: {budget.reason}"
    return (
        polished.result,
        polished.tension_arcs,
        note + extra_note + polish_note + validity_note,
        _best_per_structure(problem, refined + flown),
    )


def _within_share(
    problem: LoftingProblem,
    model: PlanModel,
    n_arcs: int,
    share_spent: Callable[[], bool],
    stage: Callable[..., LocalResult],
    *args,
) -> tuple:
    """``stage(problem, model, share_spent, *args)`` for one structure of N tension arcs.

    While it runs, ``model``'s evaluations poll ``share_spent`` and a BestFeasibleVisited watches
    every plan they fly. Returns (the stage's result, None when its share ended it; the watcher,
    whose ``z`` is the best feasible plan flown or None).
    """
    visited = BestFeasibleVisited(problem.sign, side_conditions(problem, n_arcs))
    model.spent, model.observer = share_spent, visited
    try:
        return stage(problem, model, share_spent, *args), visited
    except BudgetSpent:
        return None, visited
    finally:
        model.spent, model.observer = None, None


def _hill_refined(
    problem: LoftingProblem,
    model: PlanModel,
    share_spent: Callable[[], bool],
    starts,
    fewer: StructureOutcome,
    runs: list,
) -> LocalResult:
    """The standard Hill refinement of one structure: ``refine`` from its starts (rows).

    Then, for N >= 2 arcs with a Hill (N-1)-arc plan ``fewer`` (or None), the runs from that plan
    with an arc opened (:func:`_hill_inserted`) while the share lasts; the better of the two.
    The constrained runs are appended to ``runs``.
    """
    n_arcs = starts.shape[1] // 2
    result = refine(
        model,
        problem,
        starts,
        constrained_starts=HILL_CONSTRAINED_STARTS,
        spent=share_spent,
        near_optimum=True,
        keep=runs,
    )
    inserted = (
        _hill_inserted(problem, model, n_arcs, fewer, share_spent, runs)
        if fewer is not None and not share_spent()
        else None
    )
    return result if inserted is None else best_of(problem, [result, inserted])


def _screened_runs(
    problem: LoftingProblem, model: PlanModel, share_spent: Callable[[], bool], n_arcs: int
) -> LocalResult:
    """``extra_starts`` constrained runs from the best of the N-arc sample screened in Eq. 3."""
    screened = screened_starts(problem, model, n_arcs, count=problem.extra_starts)
    return runs_from_starts(model, problem, screened, spent=share_spent)


def _share(budget: Budget, end: float, parts: int) -> Callable[[], bool]:
    """A stage's budget poll: an equal share of the time left to ``end`` for each of ``parts``.

    True once ``budget`` is spent or 1/``parts`` of the time from now to ``end`` (perf_counter s)
    has passed.
    """
    share_end = time.perf_counter() + (end - time.perf_counter()) / parts

    def share_spent() -> bool:
        return budget.spent() or time.perf_counter() >= share_end

    return share_spent


HILL_EXTRA_SHARE = 0.8
"""Share of the budget left after the Hill refinement that its extra runs (``extra_starts``) may
use; the rest stays for the chosen plan's polish (:func:`_polished`)."""


def _hill_screened_runs(
    problem: LoftingProblem, model: PlanModel, structures, budget: Budget
) -> list:
    """``extra_starts`` constrained runs per structure from plans screened in Eq. 3.

    The paper-model search seeds the Hill refinement in the paper model's basins, and the gravity
    gradient it drops on tension arcs can make another basin the Hill model's best: measured, tau
    2 / 60 min / 100 km, Hill model, the standard refinement's best 5.084e6 J/kg (2 arcs) against
    5.167e6 for the constrained collocation peer (5 arcs, theta0 1.73 rad); SLSQP (exact Hill
    gradients) from the best distinct 5-arc plan of the quasi-random sample screened in Eq. 3
    reached 5.174e6 (theta0 1.99 rad) in 1.1 s, after a 1.5-s screen at ACCURATE tolerances
    (``local.runs_from_starts``; screens now fly at ``hill_arc.SCREENING``, about 0.5 s). The
    structures (fewest arcs first) share HILL_EXTRA_SHARE of the budget left; a structure the
    budget cuts short keeps the best feasible plan it flew (screened plans are not plans flown).
    Returns one StructureOutcome per structure with a plan.
    """
    out = []
    end = budget.deadline - (1.0 - HILL_EXTRA_SHARE) * (budget.deadline - time.perf_counter())
    for i, n_arcs in enumerate(structures):
        if budget.spent() or time.perf_counter() >= end:
            break
        share_spent = _share(budget, end, len(structures) - i)
        t0 = time.perf_counter()
        result, visited = _within_share(
            problem, model, n_arcs, share_spent, _screened_runs, n_arcs
        )
        if result is None and visited.z is not None:
            result = unrefined(model, problem, visited.z, VISITED)
        if result is not None and math.isfinite(result.value):
            out.append(StructureOutcome(n_arcs, result, "", time.perf_counter() - t0))
    return out


HILL_INSERTIONS = 2
"""Plans of the Hill refinement's (N-1)-arc plan with one arc opened (the best screened in Eq. 3)
from which its N-arc structure is refined too (:func:`_hill_inserted`)."""


def _hill_inserted(
    problem: LoftingProblem,
    model: PlanModel,
    n_arcs: int,
    fewer: StructureOutcome,
    spent: Callable[[], bool],
    runs: list,
) -> LocalResult | None:
    """The N-arc Hill refinement from the (N-1)-arc Hill plan ``fewer`` with one arc opened.

    None when the structure's budget share (``spent``) ends during it: the structure then keeps
    its refinement from the paper-model plans.

    The paper-model plans seed each structure in its own basins, and the paper model drops the
    gravity gradient on tension arcs: measured, Hill tau 2 / 60 min / 100 km, the 3-arc
    refinement from them ended at 4.916e6 J/kg, below the 2-arc plan's 5.084e6, which every
    3-arc plan with an empty arc equals. The insertions (``starts.insertion_starts``) are
    screened in Eq. 3 and the best HILL_INSERTIONS refined, in a refinement of their own
    (constrained runs from each); its runs join ``runs``. Measured over the 27-cell Hill grid
    (10-s budget, each side alone): 5 cells higher (10 / 60 min / 20 km 4.933e6 -> 5.001e6, 5 /
    90 min / 100 km +0.66 %), none lower in the two-body flight, median time 5.6 -> 6.2 s.
    """
    try:
        inserted = best_screened(
            problem, model, n_arcs, insertion_starts(fewer.result.z), count=HILL_INSERTIONS
        )
        return refine(
            model,
            problem,
            inserted,
            constrained_starts=len(inserted),
            spent=spent,
            near_optimum=True,
            keep=runs,
        )
    except BudgetSpent:
        return None


def _best_per_structure(problem: LoftingProblem, outcomes) -> dict:
    """{number of tension arcs: the best of ``outcomes`` with that many (as :func:`_choice`)}."""
    arcs = sorted({o.tension_arcs for o in outcomes})
    return {n: _choice(problem, [o for o in outcomes if o.tension_arcs == n]) for n in arcs}


SEARCH_OPTIMUM = "a local optimum of the search's constrained runs"
"""Note of a plan that is not its structure's best in the model, chosen by the two-body flight."""


def _plan(problem: LoftingProblem, model: PlanModel, t0: float, budget: Budget) -> PlanSolution:
    paper_problem = replace(problem, model="paper")
    # The paper-model search of a Hill plan only seeds the Hill refinement, in a quarter of the
    # budget: its polish runs on single stencils. Extrapolated there, the seeds changed and the
    # 10-s grid (bench_peer_constrained) lost 26 % in tau 10 / 60 min / 20 km (a seed flying
    # more than 5 % off in Eq. 3 set off the Hill screen, and the 2-arc refinement's share ran
    # out), geometric mean 0.99.
    paper_model = (
        PlanModel(paper_problem, extrapolated=False) if problem.model == "hill" else model
    )
    max_arcs = MAX_TENSION_ARCS if problem.tension_arcs == "auto" else problem.tension_arcs
    search_budget = (
        Budget(HILL_SEARCH_SHARE * problem.max_solve_time, budget.should_stop)
        if problem.model == "hill"
        else budget
    )
    outcomes = search(paper_problem, paper_model, max_arcs, search_budget)
    check = TwoBodyCheck(paper_problem)
    final_check = check if problem.model == "paper" else TwoBodyCheck(problem)
    more = []  # plans of a structure found after its search: its plans re-solved with fewer arcs
    if problem.model == "paper":
        chosen, validity_note = _confirmed_choice(paper_problem, outcomes, check)
        if validity_note:
            # The two-body flight judges the choice: the structures' plans re-solved without
            # their collapsed arcs are candidates too, and the plans extra starts bettered in the
            # model (which may gain more in the two-body flight: tau 5 / 60 min / unlimited, the
            # standard 3-arc plan 3.714e7 J/kg there, the one 10 extra starts found 3.601e7).
            more = _collapsed_arcs_removed(paper_problem, paper_model, outcomes, search_budget)
            more += [old for o in outcomes for old in o.superseded]
            # Every feasible local optimum of the search's SLSQP runs is a candidate there too, as
            # in the Hill refinement (:func:`_hill_refinement`).
            optima = [
                StructureOutcome(r.z.size // 2, r, SEARCH_OPTIMUM, 0.0)
                for r in paper_model.runs.values()
                if feasible(r) and math.isfinite(r.value)
            ]
            chosen, validity_note = _confirmed_choice(
                paper_problem, outcomes + more, check, optima
            )
    else:
        # Only the Hill refinement's first start: the Hill choice is the confirmed one.
        chosen, validity_note = _choice(paper_problem, outcomes), ""
    if degenerate(chosen.result.z) and not search_budget.spent():
        chosen = _without_collapsed_arcs(paper_problem, paper_model, chosen, search_budget)
    if problem.model == "paper":
        chosen = _polished(paper_problem, paper_model, chosen, budget, climb=not validity_note)
    best = chosen.result
    note = chosen.note
    if len(outcomes) > 1:
        note = (
            f"best of {len(outcomes)} arc structures: {chosen.tension_arcs} tension arcs, {note}"
        )
    if len(outcomes) < max_arcs:
        note += (
            f"; the search stopped after {len(outcomes)} of {max_arcs} structures: "
            f"{search_budget.reason}"
        )
    elif search_budget.reason:
        note += f"; the last structure's search was cut short: {search_budget.reason}"
    note += validity_note
    n_arcs = chosen.tension_arcs
    in_hill = {}
    if problem.model == "hill":
        model.nfev += paper_model.nfev
        best, n_arcs, how, in_hill = _hill_refinement(
            problem, model, chosen, outcomes, paper_model, budget, final_check
        )
        note += how
    # Each structure in the model the plan is made in where it has a plan there: a Hill plan's
    # records are its Hill outcomes, each with the time of both stages; the structures the Hill
    # refinement did not reach keep the paper model's (and say so), the best plan with that many
    # arcs found (a plan with collapsed arcs re-solved without them is one of the structure it
    # then has), with the structure's search time.
    found = _best_per_structure(paper_problem, outcomes + more + [chosen])
    tried = [
        _record(
            paper_problem,
            paper_model,
            replace(found[o.tension_arcs], solve_time=o.solve_time),
            check,
        )
        if o.tension_arcs not in in_hill
        else _record(
            problem,
            model,
            replace(
                in_hill[o.tension_arcs],
                solve_time=o.solve_time + in_hill[o.tension_arcs].solve_time,
            ),
            final_check,
        )
        for o in outcomes
    ]
    return _assemble(problem, best, model, n_arcs, note, tried, t0, final_check)


def family(problem: LoftingProblem, t_finals, progress: Callable = None) -> list:
    """Solutions along T_f by continuation: each plan warm-starts the next.

    Parameters
    ----------
    problem : LoftingProblem
        Template problem; its ``t_final`` is replaced by each entry of ``t_finals``.
    t_finals : sequence of float
        Release times (s), visited in the given order.
    progress : callable, optional
        Called as ``progress(index, count, solution)`` after each plan.

    Returns
    -------
    list of PlanSolution
    """
    out, previous = [], None
    t_finals = [float(t) for t in t_finals]
    for i, t_f in enumerate(t_finals):
        sub = replace(problem, t_final=t_f)
        sol = plan(sub) if previous is None else _plan_from(sub, previous)
        if not sol.success:
            fresh = plan(sub)
            sol = fresh if fresh.success else sol
        out.append(sol)
        if sol.success:
            previous = sol
        if progress is not None:
            progress(i, len(t_finals), sol)
    return out


def _plan_from(problem: LoftingProblem, previous: PlanSolution) -> PlanSolution:
    """Warm-started plan from a neighbouring family member with the same arc structure."""
    t0 = time.perf_counter()
    model = PlanModel(problem)
    ev = previous.evaluation
    try:
        result = refine(
            model,
            problem,
            warm_start(to_z(ev.theta0, ev.switch_times, ev.t_final), ev.t_final, problem.t_final),
        )
        if not acceptable(result):
            return plan(problem)
        return _assemble(
            problem, result, model, previous.tension_arcs, "continuation in T_f", (), t0
        )
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        return _failure(problem, model, t0, f"not converged: {type(exc).__name__}: {exc}")
