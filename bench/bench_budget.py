"""What a time budget buys: `auto` under max_solve_time 0.05 .. 1 s against the full search.

The structure search stops at ``max_solve_time`` with the best plan found (issue 12, item 4), so a
caller that needs a plan in 50 ms can have one; this measures how good it is. Grid as in
bench_structures.py (v0 = 10 m/s, tau_max 2/5/10 m/s^2, T_f 30/60/90 min, tether 20 km / 100 km /
unlimited, default keep-out, paper model). For each cell the full search (budget 600 s, which it
never reaches) is the reference; each budget's plan is reported as a fraction of its Delta E, in
the model and in the two-body flight (the plan the payload would fly), with its wall time.

Usage:  .venv/bin/python bench/bench_budget.py
"""

from __future__ import annotations

import statistics
import time
from dataclasses import replace

from bench_structures import GRID

from tether_planner.optimizer import plan
from tether_planner.problem import LoftingProblem, SideConditions

BUDGETS = (0.05, 0.25, 1.0)
"""Time budgets (s) compared with the full search."""
FULL = 600.0
AUTO = LoftingProblem(v0=10.0, tension_arcs="auto")
"""The grid's common settings: v0 (m/s), tension_arcs, the rest per cell."""


def solve_cell(tau: float, t_f: float, limit: float, **fields) -> tuple:
    """(solution, wall time s) of auto in one grid cell, with LoftingProblem ``fields`` set."""
    problem = replace(
        AUTO,
        tau_max=tau,
        t_final=t_f,
        side=SideConditions(max_tether_length=limit),
        **fields,
    )
    t0 = time.perf_counter()
    sol = plan(problem)
    return sol, time.perf_counter() - t0


def two_body(sol) -> float:
    """The plan's Delta E in the two-body flight (J/kg; NaN when it has none)."""
    return (sol.extra or {}).get("two_body_delta_e_j_kg", float("nan"))


def main():
    plan(LoftingProblem(v0=10.0, tau_max=2.0, t_final=1800.0))  # loads the kernels
    print(
        "| tau_max | T_f (min) | tether | full search Delta E (J/kg) | two-body (J/kg) | "
        "time (s) | "
        + " | ".join(f"{b:g} s: Delta E / full, two-body / full, time (s)" for b in BUDGETS)
        + " |"
    )
    print("|" + "---:|" * (6 + len(BUDGETS)))
    fractions = {b: [] for b in BUDGETS}
    truths = {b: [] for b in BUDGETS}
    walls = {b: [] for b in BUDGETS}
    for tau, t_f, limit in GRID:
        full, full_time = solve_cell(tau, t_f, limit, max_solve_time=FULL)
        cells = []
        for budget in BUDGETS:
            sol, wall = solve_cell(tau, t_f, limit, max_solve_time=budget)
            fraction = sol.evaluation.delta_e / full.evaluation.delta_e if sol.feasible else 0.0
            truth = two_body(sol) / two_body(full) if sol.feasible else 0.0
            fractions[budget].append(fraction)
            truths[budget].append(truth)
            walls[budget].append(wall)
            cells.append(f"{fraction:.3f}, {truth:.3f}, {wall:.3f}")
        print(
            f"| {tau:g} | {t_f / 60:.0f} | {'%g km' % (limit / 1e3) if limit else 'unlimited'} | "
            f"{full.evaluation.delta_e:.4e} | {two_body(full):.4e} | {full_time:.2f} | "
            + " | ".join(cells)
            + " |",
            flush=True,
        )
    print()
    for budget in BUDGETS:
        median = statistics.median
        print(
            f"budget {budget:g} s: Delta E / full search median {median(fractions[budget]):.3f}, "
            f"min {min(fractions[budget]):.3f}; two-body / full median "
            f"{median(truths[budget]):.3f}, min {min(truths[budget]):.3f}; wall time median "
            f"{median(walls[budget]):.3f} s, max {max(walls[budget]):.3f} s "
            "(infeasible counts as 0)"
        )


if __name__ == "__main__":
    main()
