"""What more starts buy: `auto` with extra_starts 0 and 10, the same code in the same run.

The structure search refines a few screened starts per arc structure; ``extra_starts`` runs the
local solver from that many more points of each structure's quasi-random sample once every
structure is solved, keeping what is better (issue 12: how far the search is from the best plan
is measured by how much more multistart finds). Grid as in bench_structures.py (v0 = 10 m/s,
tau_max 2/5/10 m/s^2, T_f 30/60/90 min, tether 20 km / 100 km / unlimited, default keep-out,
paper model): the default search in the default 10-s budget, and 10 extra starts in 600 s (which
they never reach: the default budget ends some of them, measured at 10 s: the same Delta E in 25
of 27 cells, at most 0.04 % lower in the other two). Each plan's Delta E in the two-body flight
(``extra.two_body_delta_e_j_kg``) next to it.

``--peer``: the Hill model instead, against the constrained collocation peer's cached results
(bench/peer_constrained_results.csv, as bench_peer_constrained.py reads them): the default search
in the default 10-s budget, and 10 extra starts in 40 s (a Hill plan's paper-model search has a
quarter of the budget, so 10 s leaves the extra runs almost none).

Usage:  .venv/bin/python bench/bench_extra_starts.py [--peer]
"""

from __future__ import annotations

import argparse
import csv
import statistics

from bench_budget import solve_cell, two_body
from bench_peer_constrained import PEER_CSV
from bench_structures import GRID

from tether_planner.optimizer import plan
from tether_planner.problem import DEFAULT_MAX_SOLVE_TIME, LoftingProblem

EXTRA = 10
"""extra_starts of the compared search."""
RUNS = ((0, DEFAULT_MAX_SOLVE_TIME), (EXTRA, 600.0))
"""(extra_starts, max_solve_time s) of each column group; the first is the reference."""


PEER_RUNS = ((0, DEFAULT_MAX_SOLVE_TIME), (EXTRA, 40.0))
"""(extra_starts, max_solve_time s) of the Hill-model runs against the peer."""


def against_peer():
    """The Hill-model table against the peer's cached re-simulated Delta E."""
    rows = list(csv.DictReader(PEER_CSV.open()))
    plan(LoftingProblem(v0=10.0, tau_max=2.0, t_final=1800.0, model="hill"))  # loads the kernels
    print(
        "| tau_max | T_f (min) | tether | peer re-simulated Delta E (J/kg) | "
        + " | ".join(
            f"extra {e}, {b:g} s: Delta E (J/kg), N, time (s), / peer" for e, b in PEER_RUNS
        )
        + " |"
    )
    print("|" + "---:|" * (4 + len(PEER_RUNS)))
    ratios = {run: [] for run in PEER_RUNS}
    walls = {run: [] for run in PEER_RUNS}
    for row in rows:
        tau, t_f = float(row["tau_max"]), float(row["t_final_s"])
        limit = float(row["max_tether_length_m"])
        limit = 0.0 if limit == float("inf") else limit  # the peer writes unlimited as inf
        peer = float(row["resimulated_delta_e_j_kg"])
        cells = []
        for extra, budget in PEER_RUNS:
            sol, wall = solve_cell(
                tau, t_f, limit, model="hill", extra_starts=extra, max_solve_time=budget
            )
            ratio = sol.evaluation.delta_e / peer
            ratios[(extra, budget)].append(ratio)
            walls[(extra, budget)].append(wall)
            cells.append(
                f"{sol.evaluation.delta_e:.4e}, {sol.tension_arcs}, {wall:.2f}, {ratio:.3f}"
            )
        print(
            f"| {tau:g} | {t_f / 60:.0f} | {'%g km' % (limit / 1e3) if limit else 'unlimited'} | "
            f"{peer:.4e} | " + " | ".join(cells) + " |",
            flush=True,
        )
    print()
    for run in PEER_RUNS:
        r = ratios[run]
        print(
            f"extra {run[0]}, {run[1]:g} s: ours / peer median {statistics.median(r):.3f}, "
            f"min {min(r):.3f}, {sum(x >= 1.0 for x in r)} of {len(r)} cells at or above the "
            f"peer; wall time median {statistics.median(walls[run]):.2f} s, "
            f"max {max(walls[run]):.2f} s"
        )


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--peer", action="store_true", help="Hill model against the peer")
    if parser.parse_args().peer:
        against_peer()
        return
    plan(LoftingProblem(v0=10.0, tau_max=2.0, t_final=1800.0))  # loads the kernels
    print(
        "| tau_max | T_f (min) | tether | "
        + " | ".join(
            f"extra {e}, {b:g} s: Delta E (J/kg), N, two-body (J/kg), time (s)"
            + ("" if i == 0 else ", / extra 0")
            for i, (e, b) in enumerate(RUNS)
        )
        + " |"
    )
    print("|" + "---:|" * (3 + len(RUNS)))
    ratios = {run: [] for run in RUNS[1:]}
    walls = {run: [] for run in RUNS}
    for tau, t_f, limit in GRID:
        cells, reference = [], None
        for run in RUNS:
            sol, wall = solve_cell(tau, t_f, limit, extra_starts=run[0], max_solve_time=run[1])
            walls[run].append(wall)
            text = (
                f"{sol.evaluation.delta_e:.4e}, {sol.tension_arcs}, {two_body(sol):.4e}, "
                f"{wall:.2f}"
            )
            if reference is None:
                reference = sol.evaluation.delta_e
            else:
                ratio = sol.evaluation.delta_e / reference
                ratios[run].append(ratio)
                text += f", {ratio:.4f}"
            cells.append(text)
        print(
            f"| {tau:g} | {t_f / 60:.0f} | {'%g km' % (limit / 1e3) if limit else 'unlimited'} | "
            + " | ".join(cells)
            + " |",
            flush=True,
        )
    print()
    median = statistics.median
    print(
        f"extra 0, {RUNS[0][1]:g} s: wall time median {median(walls[RUNS[0]]):.2f} s, "
        f"max {max(walls[RUNS[0]]):.2f} s"
    )
    for run in RUNS[1:]:
        r = ratios[run]
        print(
            f"extra {run[0]}, {run[1]:g} s: Delta E / extra 0 median {median(r):.4f}, "
            f"min {min(r):.4f}, max {max(r):.4f}, {sum(x > 1.001 for x in r)} of {len(r)} cells "
            f"above by > 0.1 %, {sum(x < 0.999 for x in r)} below; wall time median "
            f"{median(walls[run]):.2f} s, max {max(walls[run]):.2f} s"
        )


if __name__ == "__main__":
    main()
