"""Global search over arc structures: the best plan with 1, 2, ... N tension arcs in a time budget.

For each number of tension arcs N the search screens a quasi-random sample of
N-arc plans together with the best (N-1)-arc plan with one more arc opened at
several places, and a sample of plans whose tension arcs are all short (``starts``), refines the
best distinct candidates with the local solvers under every side condition (``local.refine``),
and keeps the best. An (N-1)-arc plan is an N-arc
plan with an arc of the minimum length (MIN_ARC_FRACTION of T_f) inserted, and the
insertion starts begin there, but that arc is not empty: it changes the ejection
velocity by up to tau_max x MIN_ARC_FRACTION x T_f (3.6 m/s at tau_max = 10 m/s^2 and
T_f = 1 h, against v0 = 10 m/s), so the best N-arc plan can be worth less than the
best (N-1)-arc plan (measured: tau_max 10, T_f 60 min, 20 km tether, N = 2 at 0.88x
N = 1). ``tension_arcs = N`` therefore means at most N arcs: the plan is the best
over the structures 1..N.

The Pontryagin certificate of a single arc is a local, necessary condition, so
the search never stops because a plan is certified: ``auto`` tries every N up to
MAX_TENSION_ARCS, and stops early only when the time budget is spent (or the
caller asks it to stop), returning the best plan found so far.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from ..problem import RANGES, LoftingProblem
from .decision import drop_collapsed_arcs, warm_start
from .local import (
    BestFeasibleVisited,
    LocalResult,
    best_of,
    feasible,
    refine,
    settled,
    unrefined,
)
from .model import BudgetSpent, PlanModel, side_conditions
from .starts import (
    best_screened,
    grid_starts,
    insertion_starts,
    insertion_starts_by_arc,
    screened_starts,
    short_arc_starts,
    single_arc_grid,
)

CONTINUATION_START = 900.0
"""T_f (s) at which automatic continuation starts (short enough for the Eq. 29 start)."""
CONTINUATION_STEP = 600.0
"""Largest T_f increment (s) of one continuation step."""


CONSTRAINED_STARTS = {1: 6, 2: 6, 3: 4, 4: 3, 5: 3}
"""Screened starts (of six) from which the constrained solver (SLSQP) runs, per number of tension
arcs: the penalty ranks feasible points first but not always the best basin first (an equality such
as release_tangent is met by few samples), so one and two arcs try them all; with more arcs each
run costs more (its gradients take 2n plans in n = 2N dimensions, and it needs more iterations) and
the insertion starts already begin at the best plan with one arc fewer. Measured on the issue-12
grid: 6 starts for two arcs instead of 3 found better two-arc plans in 3 of 27 cells."""


class Budget:
    """The planning time budget (s, wall clock from creation) and an optional external stop.

    ``cutoff`` (optional): (s, reason), an earlier end of the search that leaves ``deadline``, from
    which the stages take their shares, where it is.
    """

    def __init__(
        self, seconds: float, should_stop: Callable[[], bool] = None, cutoff: tuple = None
    ):
        self.start = time.perf_counter()
        self.deadline = self.start + seconds
        self.should_stop = should_stop
        self.cutoff = cutoff
        self.reason = ""

    def spent(self) -> bool:
        """True (and ``reason`` set) once the budget is used up or a stop was requested."""
        if not self.reason:
            now = time.perf_counter()
            if self.should_stop is not None and self.should_stop():
                self.reason = "stop requested"
            elif self.cutoff is not None and now >= self.start + self.cutoff[0]:
                self.reason = self.cutoff[1]
            elif now >= self.deadline:
                self.reason = f"time budget of {self.deadline - self.start:.3g} s used up"
        return bool(self.reason)


@dataclass(frozen=True)
class StructureOutcome:
    """The best plan found with exactly ``tension_arcs`` tension arcs, and what finding it cost."""

    tension_arcs: int
    result: LocalResult
    note: str
    solve_time: float
    """Wall time of this structure's search (s)."""
    superseded: tuple = ()
    """The outcomes of this structure this one replaced (the standard search's, when extra starts
    bettered it): still candidates where the two-body flight judges the choice."""


def _continuation_schedule(t_final: float) -> np.ndarray:
    """Release times (s) from a short T_f (Eq. 29 works there) up to t_final."""
    start = max(min(CONTINUATION_START, 0.5 * t_final), min(RANGES["t_final"][0], t_final))
    steps = max(1, int(math.ceil((t_final - start) / CONTINUATION_STEP)))
    return np.linspace(start, t_final, steps + 1)


def continue_family(
    problem: LoftingProblem, z, t_from: float, schedule, counter: PlanModel
) -> LocalResult:
    """Follow the family from T_f = t_from (s) along ``schedule`` (s); returns the last result."""
    result, t_prev = None, t_from
    for t_f in schedule:
        sub = replace(problem, t_final=float(t_f))
        model = counter.for_problem(sub)
        try:
            result = refine(model, sub, warm_start(z, t_prev, t_f))
        finally:
            counter.nfev += model.nfev
        z, t_prev = result.z, t_f
    return result


def _one_arc(problem: LoftingProblem, model: PlanModel, budget: Budget) -> tuple:
    """Single tension arc: Eq. 29 and grid starts, then screening and continuation if needed.

    Under side conditions that the best of those violates, also the whole grid and a
    quasi-random sample screened for feasibility; then continuation in T_f if that fails.

    An unconstrained optimum that satisfies every side condition is the constrained optimum
    too (no feasible plan can beat it), so the screening only runs when it does not.
    """
    direct = refine(model, problem, grid_starts(problem, model), spent=budget.spent)
    why = "best of Eq. 29 and grid starts"
    # The plan above is the one the search always has; from here on every evaluation polls the
    # budget.
    model.spent = budget.spent
    try:
        return _improve_one_arc(problem, model, budget, direct, why)
    except BudgetSpent:
        return direct, f"{why} (the time budget ended the rest of the single-arc search)"


def _improve_one_arc(
    problem: LoftingProblem, model: PlanModel, budget: Budget, direct: LocalResult, why: str
) -> tuple:
    """The screening and continuation of :func:`_one_arc` from its first result ``direct``."""
    unconstrained_optimum = settled(problem, direct) and direct.solver == "newton"
    if not unconstrained_optimum and side_conditions(problem, 1):
        screened = refine(
            model,
            problem,
            screened_starts(problem, model, 1, extra=single_arc_grid(problem)[2]),
            constrained_starts=CONSTRAINED_STARTS[1],
            spent=budget.spent,
        )
        if best_of(problem, [direct, screened]) is screened:
            direct, why = (
                screened,
                "best of Eq. 29, grid and sampled starts screened for the side conditions",
            )
    if settled(problem, direct) or not feasible(direct) or budget.spent():
        # Continuation helps convergence, not feasibility.
        return direct, why
    schedule = _continuation_schedule(problem.t_final)
    first = replace(problem, t_final=float(schedule[0]))
    # The continuation's problems poll the same budget (measured: unpolled, its 8 steps took a
    # 0.25-s plan of tau 10 / 90 min / 20 km to 0.5 s).
    first_model = model.for_problem(first)
    try:
        seed = refine(first_model, first, grid_starts(first, first_model))
        cont = (
            continue_family(problem, seed.z, float(schedule[0]), schedule[1:], model)
            if schedule.size > 1
            else seed
        )
    except BudgetSpent:
        return direct, f"{why} (the time budget ended the continuation in T_f)"
    finally:
        model.nfev += first_model.nfev
    best = best_of(problem, [direct, cont])
    note = (
        why
        if best is direct
        else f"continuation in T_f from {schedule[0]:.0f} s in {schedule.size - 1} steps"
    )
    return best, note


OTHER_BASIN_SEPARATION = 0.05
"""Two local optima whose decision vectors (theta0 rad modulo 2 pi, switching times / T_f) differ
by less than this in every component are one basin (:func:`_other_basin`)."""


def _same_basin(z, other) -> bool:
    """Plans z and other (one structure) lie within OTHER_BASIN_SEPARATION of each other."""
    return (
        abs(math.remainder(z[0] - other[0], 2.0 * math.pi)) < OTHER_BASIN_SEPARATION
        and np.abs(z[1:] - other[1:]).max(initial=0.0) < OTHER_BASIN_SEPARATION
    )


def _other_basin(problem: LoftingProblem, model: PlanModel, n_arcs: int, best: LocalResult):
    """The best feasible ``n_arcs``-arc local optimum outside ``best``'s basin, or None.

    Taken from the search's SLSQP runs (``model.runs``), collapsed arcs dropped.

    The N-arc search opens arcs in it too: the basin worth most with N - 1 arcs need not be the
    one that leads to the best N-arc plan. Measured, tau 5 / 30 min / unlimited, paper model: the
    best 2-arc plan (1.1775e7 J/kg, theta0 1.36 rad) gains nothing from more arcs, the second
    (1.0784e7, theta0 -1.71) leads to 1.2194e7 with 3 arcs and 1.2644e7 with 4.
    """
    best_z = drop_collapsed_arcs(best.z)
    others = []
    for run in model.runs.values():
        z = drop_collapsed_arcs(run.z)
        elsewhere = z.size != best_z.size or not _same_basin(z, best_z)
        if z.size == 2 * n_arcs and feasible(run) and elsewhere:
            others.append((problem.sign * run.value, z))
    return max(others, key=lambda pair: pair[0], default=(None, None))[1]


OTHER_BASIN_MAX_ARCS = 3
"""Largest number of tension arcs whose search also opens an arc in another basin of the plans
with one arc fewer (:func:`_other_basin_starts`): each arc of that plan costs a constrained run."""


def _other_basin_starts(
    problem: LoftingProblem, model: PlanModel, n_arcs: int, fewer: LocalResult
) -> np.ndarray:
    """Starts that open one arc in the best (N-1)-arc plan of another basin (:func:`_other_basin`).

    The best-screened insertion in each of its arcs, each for a constrained run: which arc the new
    one must open in is not what the screen ranks (measured, tau 5 / 30 min / unlimited: a coast
    opened in the first tension arc of the second 2-arc basin leads to the 3-arc plan worth
    1.2194e7 J/kg, the fifth of its 20 insertions by the screen). None beyond OTHER_BASIN_MAX_ARCS.
    """
    other = (
        _other_basin(problem, model, n_arcs - 1, fewer)
        if fewer is not None and n_arcs <= OTHER_BASIN_MAX_ARCS
        else None
    )
    if other is None:
        return np.empty((0, 2 * n_arcs))
    return np.vstack(
        [best_screened(problem, model, n_arcs, rows) for rows in insertion_starts_by_arc(other)]
    )


def _more_arcs(
    problem: LoftingProblem, model: PlanModel, n_arcs: int, fewer: LocalResult, budget: Budget
) -> tuple:
    """N >= 2 tension arcs: sampled, short-arc and inserted starts (the (N-1)-arc plan + 1 arc).

    The arcs are opened in the best (N-1)-arc plan and, up to OTHER_BASIN_MAX_ARCS, in the best
    plan of another (N-1)-arc basin (:func:`_other_basin_starts`).
    """
    extra = insertion_starts(fewer.z) if fewer is not None else ()
    starts = screened_starts(problem, model, n_arcs, extra=extra)
    # The best short-arc plan gets a constrained run of its own, after the ones the screened
    # starts get: put among them, it took the place of a start that other cells needed (issue-12
    # grid, the best of the 3 arcs 1.9953e7 J/kg instead of 2.1416e7 at tau 10 / 30 min).
    runs = CONSTRAINED_STARTS[n_arcs]
    short = short_arc_starts(problem, model, n_arcs)
    starts = np.vstack([starts[:runs], short, starts[runs:]])
    result = refine(
        model, problem, starts, constrained_starts=runs + len(short), spent=budget.spent
    )
    note = f"best of sampled, short-arc and inserted starts for {n_arcs} tension arcs"
    # A refinement of their own: added to the one above, they would change which of its runs end
    # where (which result gets polished), not only add runs (measured, tau 10 / 90 min / 100 km,
    # 2 arcs: 1.1840e7 -> 1.1762e7 J/kg).
    other_basin = _other_basin_starts(problem, model, n_arcs, fewer)
    if not len(other_basin) or budget.spent():
        return result, note
    try:
        other = refine(
            model, problem, other_basin, constrained_starts=len(other_basin), spent=budget.spent
        )
    except BudgetSpent:
        return result, note
    if best_of(problem, [result, other]) is result:
        return result, note
    return other, f"{note}, best of those opening an arc in another {n_arcs - 1}-arc basin"


def _with_visited(
    problem: LoftingProblem,
    model: PlanModel,
    n_arcs: int,
    visited: BestFeasibleVisited,
    result: LocalResult,
    note: str,
    budget: Budget,
) -> tuple:
    """(result, note) of a structure the budget ended, with the best feasible plan it evaluated.

    The better of ``result`` (None: the structure has none) and ``visited``'s plan; ``result``
    and ``note`` unchanged when ``visited`` saw no feasible plan. Detaches the budget and the
    observer from ``model`` first, so the candidate can be evaluated.
    """
    model.spent, model.observer = None, None
    if visited.z is None:
        return result, note
    why = budget.reason or "the search was stopped"
    cut = f"the best feasible {n_arcs}-tension-arc plan evaluated before {why}"
    candidate = unrefined(model, problem, visited.z, cut)
    if result is None:
        return candidate, cut
    best = best_of(problem, [result, candidate])
    return best, note if best is result else f"{note}; {cut}"


def _with_extra_starts(
    problem: LoftingProblem, model: PlanModel, outcome: StructureOutcome, budget: Budget
) -> StructureOutcome:
    """``outcome`` or, when better, the best of ``extra_starts`` more constrained runs for it.

    The runs start from the best distinct points of the structure's quasi-random sample (a point
    the search already ran from costs nothing again: ``local._slsqp`` remembers its runs). They
    come after every structure is solved, so they cannot change the (N-1)-arc plans that seed the
    N-arc search (run inside it, with 16 starts, they did: tau 5 / 60 min / unlimited, 3.97e7 ->
    3.90e7 J/kg); the budget ends them like any run, keeping the best feasible plan they flew.
    Measured, tau 5 / 30 min / unlimited, paper model: 10 more starts reach the basin of the
    constrained collocation peer's plan (1.2474e7 J/kg, 3 arcs; the search alone 1.1775e7).
    """
    if problem.extra_starts <= 0 or budget.spent():
        return outcome
    n = outcome.tension_arcs
    count = problem.extra_starts + CONSTRAINED_STARTS[n]
    t0 = time.perf_counter()
    visited = BestFeasibleVisited(problem.sign, side_conditions(problem, n))
    model.observer = visited
    try:
        starts = screened_starts(problem, model, n, count=count)
        result = refine(model, problem, starts, constrained_starts=count, spent=budget.spent)
    except BudgetSpent:
        # The budget is spent, so the structures after this one return at once.
        result, _ = _with_visited(problem, model, n, visited, None, "", budget)
    finally:
        model.observer = None
    if result is None or best_of(problem, [outcome.result, result]) is outcome.result:
        return replace(outcome, solve_time=outcome.solve_time + time.perf_counter() - t0)
    return StructureOutcome(
        n,
        result,
        f"{outcome.note}; bettered by up to {count} more sampled starts",
        outcome.solve_time + time.perf_counter() - t0,
        superseded=(outcome,),
    )


def search(problem: LoftingProblem, model: PlanModel, max_arcs: int, budget: Budget) -> list:
    """Best plan for each number of tension arcs 1..max_arcs, in order, until the budget is spent.

    The single arc is always solved; each later structure starts from the best plan with
    one arc fewer found so far. A structure still being solved when the budget is spent ends
    with the best feasible plan it evaluated (screened samples and solver iterates alike), if
    any: its solver's state is lost, its plans are not. Then, with ``problem.extra_starts``, each
    structure's plan is bettered where more starts can (:func:`_with_extra_starts`). Returns one
    StructureOutcome per N solved or cut short.
    """
    outcomes, fewer = [], None
    try:
        for n in range(1, max_arcs + 1):
            if n > 1 and budget.spent():
                break
            t0 = time.perf_counter()
            visited = BestFeasibleVisited(problem.sign, side_conditions(problem, n))
            model.observer = visited
            try:
                if n == 1:
                    # Sets model.spent: from then on every evaluation polls the budget.
                    result, note = _one_arc(problem, model, budget)
                    if budget.reason:
                        # _one_arc returns its first plan when the budget ends the rest.
                        result, note = _with_visited(
                            problem, model, n, visited, result, note, budget
                        )
                else:
                    result, note = _more_arcs(problem, model, n, fewer, budget)
            except BudgetSpent:
                result, note = _with_visited(problem, model, n, visited, None, "", budget)
                if result is not None:
                    outcomes.append(StructureOutcome(n, result, note, time.perf_counter() - t0))
                break
            outcomes.append(StructureOutcome(n, result, note, time.perf_counter() - t0))
            fewer = result
        outcomes = [_with_extra_starts(problem, model, o, budget) for o in outcomes]
    finally:
        model.spent, model.observer = None, None
    return outcomes
