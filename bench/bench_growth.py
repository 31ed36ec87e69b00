"""How the planner's cost grows: with the number of tension arcs, with T_f, and over families.

Rows (each the median wall time of REPEATS calls, time.perf_counter; evaluations = solution.nfev,
one per propagated plan):

* one plan, v0 = 10 m/s, tau = 2 m/s^2, T_f = 60 min, with tension_arcs = 1, 2, 3;
* one single-arc plan for T_f = 15, 30, ..., 120 min;
* a 50-point family (``family()``, continuation in T_f) over T_f = 10..120 min;
* the paper's 21-case family: tau in {2, 5, 10} m/s^2 x T_f = 15..105 min in 15-min
  steps, one ``family()`` per tau (the work behind Figs. 5 and 6).

Usage:  .venv/bin/python bench/bench_growth.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from tether_planner.figures import PAPER_T_FINALS, PAPER_TAUS, PAPER_V0
from tether_planner.optimizer import family, plan
from tether_planner.problem import LoftingProblem

BASE = LoftingProblem(v0=10.0, tau_max=2.0, t_final=3600.0)


def median_time(call, repeat: int):
    """Median wall time of ``call()`` over ``repeat`` calls (s) and the last call's result."""
    times, out = [], None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        out = call()
        times.append(time.perf_counter() - t0)
    return statistics.median(times), out


def _plan_row(label: str, problem: LoftingProblem, repeat: int) -> dict:
    elapsed, sol = median_time(lambda: plan(problem), repeat)
    return {
        "section": "growth",
        "case": label,
        "method": f"plan(tension_arcs={problem.tension_arcs})",
        "v0_m_s": problem.v0,
        "tau_max_m_s2": problem.tau_max,
        "t_final_s": problem.t_final,
        "plans": 1,
        "tension_arcs": sol.tension_arcs,
        "delta_e_j_kg": sol.evaluation.delta_e,
        "time_median_s": elapsed,
        "time_per_plan_s": elapsed,
        "repeats": repeat,
        "nfev": sol.nfev,
        "status": sol.status,
    }


def _family_row(label: str, problems_and_times, repeat: int) -> dict:
    def run():
        return [
            sol for problem, t_finals in problems_and_times for sol in family(problem, t_finals)
        ]

    elapsed, sols = median_time(run, repeat)
    n = len(sols)
    return {
        "section": "growth",
        "case": label,
        "method": "family()",
        "v0_m_s": problems_and_times[0][0].v0,
        "tau_max_m_s2": "/".join(f"{p.tau_max:g}" for p, _ in problems_and_times),
        "t_final_s": "",
        "plans": n,
        "tension_arcs": 1,
        "delta_e_j_kg": "",
        "time_median_s": elapsed,
        "time_per_plan_s": elapsed / n,
        "repeats": repeat,
        "nfev": sum(s.nfev for s in sols),
        "status": f"{sum(s.status == 'OK' for s in sols)}/{n} OK",
    }


def growth_rows(repeat: int = 3, quick: bool = False) -> list:
    """All growth rows (dicts with the CSV columns)."""
    rows = [
        _plan_row(
            f"N = {k} tension arcs",
            LoftingProblem(v0=10.0, tau_max=2.0, t_final=3600.0, tension_arcs=k),
            repeat,
        )
        for k in ((1, 2) if quick else (1, 2, 3))
    ]
    minutes = (15, 60, 120) if quick else tuple(range(15, 121, 15))
    rows += [
        _plan_row(f"T_f = {m} min", LoftingProblem(v0=10.0, tau_max=2.0, t_final=60.0 * m), repeat)
        for m in minutes
    ]
    count = 10 if quick else 50
    rows.append(
        _family_row(
            f"{count}-point family, T_f = 10..120 min",
            [(BASE, np.linspace(600.0, 7200.0, count))],
            repeat,
        )
    )
    paper = [
        (LoftingProblem(v0=PAPER_V0, tau_max=tau, t_final=PAPER_T_FINALS[0]), PAPER_T_FINALS)
        for tau in PAPER_TAUS
    ]
    rows.append(
        _family_row(f"paper family, {len(PAPER_TAUS) * len(PAPER_T_FINALS)} cases", paper, repeat)
    )
    return rows


def markdown(rows) -> str:
    """The growth rows as a markdown table."""
    lines = [
        "| case | plans | arcs | Delta E (J/kg) | median time (s) | per plan (ms) | evaluations | "
        "status |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        de = f"{r['delta_e_j_kg']:.6e}" if r["delta_e_j_kg"] != "" else ""
        lines.append(
            f"| {r['case']} | {r['plans']} | {r['tension_arcs']} | {de} | "
            f"{r['time_median_s']:.4f} | "
            f"{1e3 * r['time_per_plan_s']:.2f} | {r['nfev']} | {r['status']} |"
        )
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3, help="timed calls per row (default 3)")
    parser.add_argument("--quick", action="store_true", help="fewer rows, for a smoke run")
    args = parser.parse_args()
    print(markdown(growth_rows(args.repeat, args.quick)))


if __name__ == "__main__":
    main()
