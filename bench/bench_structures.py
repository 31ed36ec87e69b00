"""The arc-structure search on the issue-12 grid, against a baseline revision in the same run.

Grid: v0 = 10 m/s, 90-min orbit, tau_max in {2, 5, 10} m/s^2, T_f in {30, 60, 90} min, tether
limit in {20 km, 100 km, unlimited}, tension_arcs 'auto', default keep-out (100 m). For each
cell: our Delta E, status, number of tension arcs, wall time, and the best Delta E per N from
``structures_tried``; the baseline revision's auto (default 90cabc4, before the global search,
with no keep-out sphere: its closest approach after ejection is shown) solved in a subprocess
from a temporary git worktree, so both run on this machine in this run. Paper model throughout;
each plan's Delta E in the two-body flight (``extra.two_body_delta_e_j_kg``) next to it.

Usage:  .venv/bin/python bench/bench_structures.py [--baseline REV] [--quick]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
GRID = [
    (tau, minutes * 60.0, limit)
    for tau in (2.0, 5.0, 10.0)
    for minutes in (30, 60, 90)
    for limit in (2.0e4, 1.0e5, 0.0)
]
BASELINE = "90cabc4"

_SOLVE = r"""
import json, sys, time
from tether_planner.optimizer import plan
from tether_planner.problem import LoftingProblem, SideConditions
plan(LoftingProblem(v0=10.0, tau_max=2.0, t_final=1800.0))  # first call loads the kernels
for tau, t_f, limit in json.loads(sys.argv[1]):
    t0 = time.perf_counter()
    s = plan(LoftingProblem(v0=10.0, tau_max=tau, t_final=t_f, tension_arcs="auto",
                            side=SideConditions(max_tether_length=limit)))
    e = s.evaluation
    r_min = getattr(e, "min_separation_after_exit", e.min_separation_under_tension)
    per_n = {str(r["tension_arcs"]): r["delta_e_j_kg"] for r in s.structures_tried}
    two_body = (s.extra or {}).get("two_body_delta_e_j_kg")
    print(json.dumps({"delta_e": e.delta_e, "two_body": two_body, "status": s.status,
                      "arcs": s.tension_arcs,
                      "nfev": s.nfev, "time": time.perf_counter() - t0,
                      "tether": e.max_tether_length, "r_min": r_min, "per_n": per_n}),
          flush=True)
"""


def solve_grid(cases, cwd: Path) -> list:
    """Run the grid with the tether_planner found in ``cwd`` (one subprocess, JSON lines back)."""
    env = dict(os.environ, PYTHONPATH=str(cwd))
    out = subprocess.run(
        [sys.executable, "-c", _SOLVE, json.dumps(cases)],
        cwd=cwd,
        env=env,
        check=True,
        capture_output=True,
        text=True,
        timeout=3600,
    ).stdout
    return [json.loads(line) for line in out.splitlines() if line.startswith("{")]


def baseline_grid(rev: str, cases) -> list:
    """The grid solved by revision ``rev`` in a temporary worktree (its kernels compile first)."""
    with tempfile.TemporaryDirectory() as tmp:
        tree = Path(tmp) / "baseline"
        subprocess.run(
            ["git", "worktree", "add", "--detach", str(tree), rev],
            cwd=ROOT,
            check=True,
            capture_output=True,
        )
        try:
            return solve_grid(cases, tree)
        finally:
            subprocess.run(
                ["git", "worktree", "remove", "--force", str(tree)], cwd=ROOT, capture_output=True
            )


def _number(value) -> str:
    return "failed" if value is None else f"{value:.4e}"


def _ratio(ours, base) -> str:
    return "-" if ours is None or base is None or base <= 0.0 else f"{ours / base:.2f}x"


def markdown(cases, ours, base, rev) -> str:
    lines = [
        "| tau_max | T_f (min) | tether | auto Delta E (J/kg) | two-body Delta E (J/kg) | "
        "status | N | time (s) | best Delta E for N = 1 .. 5 (J/kg) | "
        f"{rev} auto Delta E | {rev} two-body Delta E | {rev} closest approach (m) | "
        f"{rev} time (s) | gain | two-body gain |",
        "|" + "---:|" * 15,
    ]
    for (tau, t_f, limit), o, b in zip(cases, ours, base, strict=True):
        per_n = " / ".join(f"{o['per_n'][k]:.3e}" for k in sorted(o["per_n"], key=int))
        lines.append(
            f"| {tau:g} | {t_f / 60:.0f} | {'%g km' % (limit / 1e3) if limit else 'unlimited'} | "
            f"{o['delta_e']:.4e} | {_number(o['two_body'])} | {o['status']} | {o['arcs']} | "
            f"{o['time']:.3f} | {per_n} | {b['delta_e']:.4e} | {_number(b['two_body'])} | "
            f"{b['r_min']:.3g} | {b['time']:.3f} | {o['delta_e'] / b['delta_e']:.2f}x | "
            f"{_ratio(o['two_body'], b['two_body'])} |"
        )
    times = [o["time"] for o in ours]
    base_times = [b["time"] for b in base]
    lines += [
        "",
        f"auto wall time per plan: median {statistics.median(times):.3f} s, max {max(times):.3f} "
        "s "
        f"(baseline {rev}: median {statistics.median(base_times):.3f} s, max "
        f"{max(base_times):.3f} s); "
        f"{sum(o['status'] in ('OK', 'FEASIBLE') for o in ours)}/{len(ours)} feasible plans "
        "returned "
        f"({sum(o['status'] == 'OK' for o in ours)} OK: converged, "
        f"{sum(o['status'] == 'FEASIBLE' for o in ours)} FEASIBLE: the best found, solver not "
        "converged); "
        f"baseline {sum(b['status'] == 'OK' for b in base)}/{len(base)} OK.",
        "auto evaluations (plans) per cell: median "
        f"{statistics.median(o['nfev'] for o in ours):.0f}, "
        f"max {max(o['nfev'] for o in ours)}.",
    ]
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--baseline", default=BASELINE, help="git revision to compare with (default %(default)s)"
    )
    parser.add_argument("--quick", action="store_true", help="three cells only")
    args = parser.parse_args()
    cases = GRID[:3] if args.quick else GRID
    start = time.perf_counter()
    ours = solve_grid(cases, ROOT)
    base = baseline_grid(args.baseline, cases)
    print(markdown(cases, ours, base, args.baseline))
    print(f"\n(bench_structures: {time.perf_counter() - start:.0f} s)")


if __name__ == "__main__":
    main()
