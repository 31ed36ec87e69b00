"""Reel at the speed limit (issue 12, deliverable 3): plans that may, against plans that do not.

Grid: v0 = 10 m/s, 90-min orbit, tau_max in {2, 5, 10} m/s^2, T_f in {30, 60, 90} min, tether
limit 100 km, reel-in speed limit 100 m/s, default keep-out (100 m), default budget (10 s), in the
paper model and in the Hill model (Eq. 3, the model the winch flies). Per cell, the
same code in the same run plans twice: ``reel_at_limit`` false (every tension arc at full
tension, held under the limit as a side condition: what main did before) and true (the winch
reels at the limit where full tension would reel faster). For each: Delta E, status, tension arcs
(``auto`` and N = 1), wall time, the seconds spent reeling at the limit, and Delta E in the
two-body flight (``extra.two_body_delta_e_j_kg``; the stretches flown there with the cable rate
held by the tension that takes, within [0, tau_max]).

Usage:  .venv/bin/python bench/bench_reel_at_limit.py [--quick]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from tether_planner.optimizer import plan  # noqa: E402
from tether_planner.problem import LoftingProblem, SideConditions  # noqa: E402

TETHER, SPEED = 1.0e5, 100.0
GRID = [(tau, minutes * 60.0) for tau in (2.0, 5.0, 10.0) for minutes in (30, 60, 90)]


def solve(tau: float, t_final: float, arcs, reel_at_limit: bool, model: str) -> dict:
    side = SideConditions(
        max_tether_length=TETHER, max_reel_speed=SPEED, reel_at_limit=reel_at_limit
    )
    t0 = time.perf_counter()
    s = plan(
        LoftingProblem(
            v0=10.0, tau_max=tau, t_final=t_final, tension_arcs=arcs, side=side, model=model
        )
    )
    seconds = time.perf_counter() - t0
    e = s.evaluation
    return {
        "delta_e": e.delta_e,
        "status": str(s.status),
        "arcs": s.tension_arcs,
        "time": seconds,
        "reel": sum(b - a for a, b in e.reel_at_limit),
        "two_body": (s.extra or {}).get("two_body_delta_e_j_kg"),
        "feasible": s.feasible,
    }


def _g(v, fmt=".4g") -> str:
    return "-" if v is None else format(v, fmt)


def markdown(rows) -> str:
    lines = [
        "| cell | N | under: Delta E (J/kg) | status | arcs | s | two-body | "
        "reel: Delta E (J/kg) | status | arcs | s | reeling (s) | two-body | ratio |",
        "|---|---|---:|---|---:|---:|---:|---:|---|---:|---:|---:|---:|---:|",
    ]
    for (tau, t_f, arcs), under, reel in rows:
        lines.append(
            f"| tau={tau:g} T_f={t_f / 60:g}min | {arcs} | {under['delta_e']:.4e} | "
            f"{under['status']} | {under['arcs']} | {under['time']:.2f} | "
            f"{_g(under['two_body'])} | "
            f"{reel['delta_e']:.4e} | {reel['status']} | {reel['arcs']} | {reel['time']:.2f} | "
            f"{reel['reel']:.0f} | {_g(reel['two_body'])} | "
            f"{reel['delta_e'] / under['delta_e']:.3f} |"
        )
    ratios = [
        reel["delta_e"] / under["delta_e"]
        for _, under, reel in rows
        if under["feasible"] and reel["feasible"] and under["delta_e"] > 0
    ]
    if not ratios:
        return "\n".join(lines + ["", "No row where both are feasible."])
    lines += [
        "",
        f"Ratio reel / under where both are feasible: median {statistics.median(ratios):.3f}, "
        f"min {min(ratios):.3f}, max {max(ratios):.3f} over {len(ratios)} of {len(rows)} rows; "
        f"feasible: under {sum(u['feasible'] for _, u, _ in rows)}, "
        f"reel {sum(r['feasible'] for _, _, r in rows)}.",
    ]
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="two cells only")
    args = parser.parse_args(argv)
    # Load the kernels (and let a JIT process compile the reels) before timing.
    for model in ("paper", "hill"):
        side = SideConditions(max_tether_length=TETHER, max_reel_speed=SPEED)
        plan(LoftingProblem(t_final=5400.0, model=model, side=side))
    grid = GRID[-1:] + GRID[1:2] if args.quick else GRID
    print(
        f"Tether 100 km, reel-in speed limit {SPEED:g} m/s, v0 = 10 m/s; 'under': reel_at_limit "
        "false, 'reel': true (the same code, this run)."
    )
    for model in ("paper", "hill"):
        rows = []
        for tau, t_f in grid:
            for arcs in (1, "auto"):
                under = solve(tau, t_f, arcs, False, model)
                reel = solve(tau, t_f, arcs, True, model)
                rows.append(((tau, t_f, arcs), under, reel))
                print(
                    f"{model} tau {tau:g} T_f {t_f:g} N {arcs}: under {under['delta_e']:.4e}, "
                    f"reel {reel['delta_e']:.4e}",
                    file=sys.stderr,
                    flush=True,
                )
        print(f"\n#### {model} model\n")
        print(markdown(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
