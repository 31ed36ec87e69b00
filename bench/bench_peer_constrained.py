"""Our Hill-model auto plans against the constrained free-control peer (issue 12, item 6).

The peer (bench/peer_constrained.py: CasADi + IPOPT, Hill model, tension free in [0, tau_max]
on every interval, tether-length and 100-m keep-out path constraints, 14 starts per cell, each
result re-simulated by DOP853) takes about 13 minutes for the grid, so its results are read
from bench/peer_constrained_results.csv (its own run; rerun it with
``.venv/bin/python bench/peer_constrained.py``); our side is solved here. Ours: tension_arcs
'auto' with model 'hill' (the paper-model structure search, then the winner refined under
Eq. 3), default keep-out; its Delta E is under Eq. 3 as the peer's re-simulation is, and next to
it the same plan flown in the two-body problem (``extra``; the peer's free-control tension is not
flown there). Unlimited-tether plans thousands of km out are the Hill model's, not the payload's.

Usage:  .venv/bin/python bench/bench_peer_constrained.py
"""

from __future__ import annotations

import csv
import statistics
import time
from pathlib import Path

from tether_planner.optimizer import plan
from tether_planner.problem import LoftingProblem, SideConditions

PEER_CSV = Path(__file__).resolve().parent / "peer_constrained_results.csv"


def _two_body(extra: dict) -> str:
    """Our plan's Delta E in the two-body flight, with its difference from the Hill model's."""
    if "linear_model_error" not in extra:
        return "failed"
    return (
        f"{extra['two_body_delta_e_j_kg']:.4e} ({100.0 * extra['linear_model_error']:.2g} % off)"
    )


def main():
    rows = list(csv.DictReader(PEER_CSV.open()))
    plan(LoftingProblem(v0=10.0, tau_max=2.0, t_final=1800.0, model="hill"))  # loads the kernels
    print(
        "| tau_max | T_f (min) | tether | ours (Hill) Delta E (J/kg) | ours two-body Delta E "
        "(J/kg) | status | N | ours time (s) "
        "| "
        "peer re-simulated Delta E (J/kg) | peer feasible | peer time per cell (s) | ours / peer "
        "Delta E | "
        "peer time / ours |"
    )
    print("|" + "---:|" * 13)
    ratios, speed = [], []
    for row in rows:
        tau, t_f, limit = (
            float(row["tau_max"]),
            float(row["t_final_s"]),
            float(row["max_tether_length_m"]),
        )
        limit = (
            0.0 if limit == float("inf") else limit
        )  # the peer writes an unlimited tether as inf
        t0 = time.perf_counter()
        sol = plan(
            LoftingProblem(
                v0=10.0,
                tau_max=tau,
                t_final=t_f,
                tension_arcs="auto",
                model="hill",
                side=SideConditions(max_tether_length=limit),
            )
        )
        ours_time = time.perf_counter() - t0
        peer, peer_time = float(row["resimulated_delta_e_j_kg"]), float(row["total_s"])
        ratio = sol.evaluation.delta_e / peer
        ratios.append(ratio)
        speed.append(peer_time / ours_time)
        print(
            f"| {tau:g} | {t_f / 60:.0f} | {'%g km' % (limit / 1e3) if limit else 'unlimited'} | "
            f"{sol.evaluation.delta_e:.4e} | {_two_body(sol.extra)} | {sol.status} | "
            f"{sol.tension_arcs} | {ours_time:.2f} "
            f"| {peer:.4e} | "
            f"{row['feasible_resimulation']} | {peer_time:.0f} | {ratio:.3f} | "
            f"{peer_time / ours_time:.0f}x |",
            flush=True,
        )
    print(
        f"\nours / peer Delta E: median {statistics.median(ratios):.3f}, min {min(ratios):.3f}, "
        f"{sum(r >= 1.0 for r in ratios)}/{len(ratios)} cells at or above the peer; "
        f"peer time / ours: median {statistics.median(speed):.0f}x, min {min(speed):.0f}x."
    )


if __name__ == "__main__":
    main()
