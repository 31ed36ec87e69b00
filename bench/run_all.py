"""All benchmarks in one run (``make bench``): writes BENCHMARKS.md and bench/results.csv.

Sections:

1. the CasADi + IPOPT collocation peer (bench/peer_collocation.py): grid convergence
   and the control structure it finds;
2. same-run comparison of our planner and the peer on the paper's grid and two
   off-paper cases: Delta E, tether length, reel speed, median wall time, ratio;
2b. equal Delta E: the bounded peer refined (N = 200, 400) until its control, re-simulated
   under Eq. 3, reaches our plan's Delta E under Eq. 3; its solve time there against ours;
3. growth of our planner's cost (bench/bench_growth.py);
3b. cold start (bench/bench_cold_start.py): the CLI's wall time and its first plan against
   ``python -c "import numpy"``, and a warm plan;
4. a cProfile of one plan;
5. the other bench scripts (bench_arcs.py, bench_plan.py, bench_service.py, bench_hill.py,
   bench_hill_peer.py, bench_structures.py, bench_budget.py, bench_peer_constrained.py,
   bench_reel_at_limit.py, bench_extra_starts.py, bench_sweep.py) when present.

It then copies the headline sections of the new BENCHMARKS.md into README.md
(bench/readme_numbers.py).

Usage:  .venv/bin/python bench/run_all.py [--quick]
(--quick: fewer cases and repeats, for checking the script; prints instead of writing BENCHMARKS.md
and the CSV.)
"""

from __future__ import annotations

import argparse
import cProfile
import csv
import datetime
import io
import math
import os
import platform
import pstats
import statistics
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import casadi
import numpy as np
import scipy

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bench_arcs import cpu_model  # noqa: E402
from bench_cold_start import cold_start_rows  # noqa: E402
from bench_cold_start import markdown as cold_start_markdown  # noqa: E402
from bench_growth import growth_rows, median_time  # noqa: E402
from bench_growth import markdown as growth_markdown  # noqa: E402
from peer_collocation import (
    EPS_SMOOTH,
    HIGH,
    IPOPT_TOL,
    LOW,
    CollocationPeer,
    cold_guess,
    resimulate,
)  # noqa: E402
from readme_numbers import update_readme  # noqa: E402

from tether_planner.evaluation import evaluate  # noqa: E402
from tether_planner.optimizer import plan  # noqa: E402
from tether_planner.problem import LoftingProblem  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent
PAPER_CASES = tuple(
    (10.0, tau, 60.0 * minutes) for minutes in (30, 60, 90) for tau in (2.0, 5.0, 10.0)
)
"""(v0 m/s, tau_max m/s^2, T_f s): the paper's grid, 90-min orbit."""
OFF_PAPER_CASES = ((3.0, 1.0, 2700.0), (30.0, 20.0, 1200.0))
OURS_REPEAT = 20
AUTO_REPEAT = 3
PEER_REPEAT = 3
PEER_N = 100
"""Collocation intervals of the peer in the comparison (section 2)."""
EQUAL_N = (200, 400)
"""Finer peer grids tried, after N = PEER_N, until the peer reaches our Delta E (section 2b)."""
EQUAL_TOLERANCE = 1e-3
"""'Equal Delta E': the peer's re-simulated Delta E is at least ours under Eq. 3 less this."""
GRID_N = (50, 100, 200, 400)
GRID_CASE = (10.0, 2.0, 3600.0)
OTHER_SCRIPTS = (
    "bench_arcs.py",
    "bench_plan.py",
    "bench_service.py",
    "bench_hill.py",
    "bench_hill_peer.py",
    "bench_structures.py",
    "bench_budget.py",
    "bench_peer_constrained.py",
    "bench_reel_at_limit.py",
    "bench_extra_starts.py",
    "bench_extra_starts.py --peer",
    "bench_sweep.py",
)
OTHER_TIMEOUT = 600.0
"""Seconds each of the other bench scripts may run."""
COLD_REPEAT = 7
"""Fresh processes per cold-start row."""
CLI_WALL_TARGET, FIRST_PLAN_TARGET = 1.0, 0.05
"""Cold start targets (s): ``tether-plan optimize`` wall and its plan's solve_time_s (issue 14)."""


def git_commit() -> str:
    """HEAD's short hash, with '+local changes' when the tree differs from it."""
    try:
        head = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        # The files this script writes do not count as local changes.
        dirty = subprocess.run(
            [
                "git",
                "status",
                "--porcelain",
                "--untracked-files=no",
                "--",
                ".",
                ":!BENCHMARKS.md",
                ":!bench/results.csv",
            ],
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=10,
        ).stdout.strip()
        return head + (" + local changes" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def machine() -> dict:
    """The facts printed at the top of BENCHMARKS.md."""
    load = os.getloadavg()
    return {
        "date": datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "load": f"{load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f} (1/5/15 min)",
        "versions": (
            f"python {platform.python_version()}, numpy {np.__version__}, scipy "
            f"{scipy.__version__}, "
            f"casadi {casadi.__version__} (IPOPT, MUMPS)"
        ),
        "commit": git_commit(),
    }


def ours(v0: float, tau: float, t_f: float, arcs, repeat: int) -> dict:
    """Our plan: median time, Delta E under the paper model and re-evaluated under Eq. 3."""
    problem = LoftingProblem(v0=v0, tau_max=tau, t_final=t_f, tension_arcs=arcs)
    elapsed, sol = median_time(lambda: plan(problem), repeat)
    ev = sol.evaluation
    hill = evaluate(ev.plan, replace(problem, model="hill"))
    return {
        "method": f"ours, tension_arcs={arcs}",
        "n_intervals": "",
        "tension_arcs": sol.tension_arcs,
        "delta_e_j_kg": ev.delta_e,
        "delta_e_eq3_j_kg": hill.delta_e,
        "time_median_s": elapsed,
        "repeats": repeat,
        "evaluations_or_iterations": sol.nfev,
        "theta0_rad": ev.theta0,
        "max_tether_length_m": hill.max_tether_length,
        "max_reel_in_speed_m_s": hill.max_reel_in_speed,
        "structure": "F" + "TF" * (sol.tension_arcs - 1) + "T",
        "status": sol.status,
        "_solution": sol,
        "_hill": hill,
    }


def peer_row(peer: CollocationPeer, w0, label: str, repeat: int) -> dict:
    """Median of ``repeat`` IPOPT solves from ``w0``; the last solve's solution is reported."""
    times, res = [], None
    for _ in range(max(1, repeat)):
        res = peer.solve(w0)
        times.append(res.solve_time)
    return {
        "method": label,
        "n_intervals": peer.n,
        "tension_arcs": res.tension_arcs,
        "delta_e_j_kg": res.delta_e,
        "delta_e_eq3_j_kg": resimulate(peer, res),
        "time_median_s": statistics.median(times),
        "build_time_s": peer.build_time,
        "repeats": repeat,
        "evaluations_or_iterations": res.iterations,
        "theta0_rad": res.theta0,
        "max_tether_length_m": res.max_tether_length,
        "max_reel_in_speed_m_s": res.max_reel_in_speed,
        "structure": res.structure,
        "intermediate_fraction": res.intermediate_fraction,
        "status": res.status,
    }


def peers(v0, tau, t_f, n, our: dict, repeat: int) -> list:
    """The three peer variants: cold unbounded; tether bounded by ours, warm from ours and cold."""
    free = CollocationPeer(v0, tau, t_f, n)
    bounded = CollocationPeer(v0, tau, t_f, n, max_tether_length=our["max_tether_length_m"])
    ev = our["_solution"].evaluation
    warm = bounded.guess(ev.theta0, ev.switch_times)
    return [
        peer_row(free, cold_guess(free), "peer cold, r free", repeat),
        peer_row(bounded, warm, "peer warm, r <= ours", repeat),
        peer_row(bounded, cold_guess(bounded), "peer cold, r <= ours", repeat),
    ]


def case_label(v0, tau, t_f) -> str:
    return f"v0={v0:g} tau={tau:g} T_f={t_f / 60:g}min"


def comparison(cases, repeat_ours, repeat_auto, repeat_peer, n, with_auto=True) -> list:
    """Section 2 rows: ours (1 arc, auto) and the three peer variants per case, with ratios."""
    rows = []
    for v0, tau, t_f in cases:
        base = {
            "section": "comparison",
            "case": case_label(v0, tau, t_f),
            "v0_m_s": v0,
            "tau_max_m_s2": tau,
            "t_final_s": t_f,
        }
        one = ours(v0, tau, t_f, 1, repeat_ours)
        group = (
            [one]
            + ([ours(v0, tau, t_f, "auto", repeat_auto)] if with_auto else [])
            + peers(v0, tau, t_f, n, one, repeat_peer)
        )
        for row in group:
            row.update(base)
            row["ratio_to_ours"] = row["time_median_s"] / one["time_median_s"]
            row["vs_ours_eq3_percent"] = 100.0 * (
                row["delta_e_j_kg"] / one["delta_e_eq3_j_kg"] - 1.0
            )
            rows.append(row)
        print(f"  {base['case']}: done", flush=True)
    return rows


def reaches(row: dict, ours_eq3: float) -> bool:
    """The peer row's control, re-simulated under Eq. 3, gains at least our Delta E under Eq. 3.

    Within the tolerance.
    """
    return row["delta_e_eq3_j_kg"] >= ours_eq3 - EQUAL_TOLERANCE * abs(ours_eq3)


def equal_delta_e(rows, ns=EQUAL_N) -> list:
    """Section 2b: per case and peer variant, the coarsest N whose re-simulated Delta E meets ours.

    Starts from the comparison's N = PEER_N row and refines through ``ns`` (one solve per N);
    the row kept is the first that reaches, else the finest tried (the ratio is then a lower
    bound).
    """
    out = []
    for one in (r for r in rows if r["method"] == "ours, tension_arcs=1"):
        v0, tau, t_f = one["v0_m_s"], one["tau_max_m_s2"], one["t_final_s"]
        target = one["delta_e_eq3_j_kg"]
        for label in ("peer warm, r <= ours", "peer cold, r <= ours"):
            row = next(r for r in rows if r["case"] == one["case"] and r["method"] == label)
            for n in ns:
                if reaches(row, target):
                    break
                peer = CollocationPeer(
                    v0, tau, t_f, n, max_tether_length=one["max_tether_length_m"]
                )
                ev = one["_solution"].evaluation
                start = (
                    peer.guess(ev.theta0, ev.switch_times)
                    if label.startswith("peer warm")
                    else cold_guess(peer)
                )
                row = peer_row(peer, start, label, 1)
            reached = reaches(row, target)
            out.append(
                {
                    **row,
                    "section": "equal_delta_e",
                    "case": one["case"],
                    "v0_m_s": v0,
                    "tau_max_m_s2": tau,
                    "t_final_s": t_f,
                    "ours_delta_e_eq3_j_kg": target,
                    "ours_time_s": one["time_median_s"],
                    "reached": reached,
                    "ratio_to_ours": row["time_median_s"] / one["time_median_s"],
                    "ratio_text": ("" if reached else "> ")
                    + f"{row['time_median_s'] / one['time_median_s']:.0f}",
                    "reached_text": "yes" if reached else f"no (N <= {max(ns)})",
                }
            )
        print(f"  {one['case']}: done", flush=True)
    return out


def grid_convergence(repeat: int, ns=GRID_N) -> list:
    """Section 1 rows: the peer on GRID_CASE for each N, cold (r free) and warm (r <= ours)."""
    v0, tau, t_f = GRID_CASE
    one = ours(v0, tau, t_f, 1, 1)
    rows = []
    for n in ns:
        for row in peers(v0, tau, t_f, n, one, repeat):
            row.update(
                {
                    "section": "grid",
                    "case": case_label(v0, tau, t_f),
                    "v0_m_s": v0,
                    "tau_max_m_s2": tau,
                    "t_final_s": t_f,
                }
            )
            rows.append(row)
        print(f"  N = {n}: done", flush=True)
    return rows, one


def profile_text(problem: LoftingProblem, top: int = 15) -> str:
    """CProfile of one plan after a warm-up call: the top entries by cumulative time."""
    plan(problem)
    prof = cProfile.Profile()
    prof.enable()
    plan(problem)
    prof.disable()
    out = io.StringIO()
    pstats.Stats(prof, stream=out).strip_dirs().sort_stats("cumulative").print_stats(top)
    text = out.getvalue().strip().splitlines()
    start = next((i for i, line in enumerate(text) if "function calls" in line), 0)
    return "\n".join(line.rstrip() for line in text[start:])


def other_scripts() -> list:
    """(name, command, output) of each other bench script; a note when absent or failing."""
    out = []
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    for name in OTHER_SCRIPTS:
        script, *options = name.split()
        path = ROOT / "bench" / script
        command = f".venv/bin/python bench/{name}"
        if not path.exists():
            out.append((name, command, f"(skipped: bench/{name} is not in the tree yet)"))
            continue
        print(f"  {name} ...", flush=True)
        try:
            proc = subprocess.run(
                [sys.executable, str(path), *options],
                cwd=ROOT,
                env=env,
                capture_output=True,
                text=True,
                timeout=OTHER_TIMEOUT,
            )
            text = proc.stdout.strip() + (
                f"\n(exit {proc.returncode}: {proc.stderr.strip()[-800:]})"
                if proc.returncode
                else ""
            )
        except subprocess.TimeoutExpired:
            text = f"(stopped after {OTHER_TIMEOUT:g} s)"
        out.append((name, command, text))
    return out


def _fmt(value, spec: str) -> str:
    if value == "" or value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""
    return str(value) if spec == "s" else format(value, spec)


def table(rows, columns) -> str:
    """Markdown table of ``rows`` with (header, key, format) ``columns``."""
    lines = [
        "| " + " | ".join(h for h, _, _ in columns) + " |",
        "|" + "|".join("---" if f == "s" else "---:" for _, _, f in columns) + "|",
    ]
    for r in rows:
        lines.append("| " + " | ".join(_fmt(r.get(k, ""), f) for _, k, f in columns) + " |")
    return "\n".join(lines)


COMPARISON_COLUMNS = [
    ("case", "case", "s"),
    ("method", "method", "s"),
    ("N", "n_intervals", "s"),
    ("Delta E (J/kg)", "delta_e_j_kg", ".5e"),
    ("Delta E, Eq. 3 (J/kg)", "delta_e_eq3_j_kg", ".5e"),
    ("vs ours Eq. 3 (%)", "vs_ours_eq3_percent", "+.2f"),
    ("structure", "structure", "s"),
    ("max r (km)", "max_tether_length_km", ".1f"),
    ("max reel-in (m/s)", "max_reel_in_speed_m_s", ".0f"),
    ("median time (s)", "time_median_s", ".4f"),
    ("repeats", "repeats", "d"),
    ("evals / IPOPT it", "evaluations_or_iterations", "d"),
    ("time ratio to ours", "ratio_to_ours", ".0f"),
    ("status", "status", "s"),
]
GRID_COLUMNS = [
    c for c in COMPARISON_COLUMNS if c[1] not in ("case", "ratio_to_ours", "vs_ours_eq3_percent")
] + [
    ("intermediate tau (% of T_f)", "intermediate_percent", ".1f"),
    ("build time (s)", "build_time_s", ".3f"),
]


EQUAL_COLUMNS = [
    ("case", "case", "s"),
    ("peer variant", "method", "s"),
    ("N", "n_intervals", "s"),
    ("peer Delta E, Eq. 3 (J/kg)", "delta_e_eq3_j_kg", ".5e"),
    ("ours, Eq. 3 (J/kg)", "ours_delta_e_eq3_j_kg", ".5e"),
    ("reached", "reached_text", "s"),
    ("peer time (s)", "time_median_s", ".3f"),
    ("our time (s)", "ours_time_s", ".4f"),
    ("time ratio", "ratio_text", "s"),
    ("IPOPT it", "evaluations_or_iterations", "d"),
    ("status", "status", "s"),
]


def summary(rows, growth, equal_rows, cold_start=()) -> str:
    """The targets of issue 6 against the measured numbers (reported, not asserted)."""
    ours1 = [r for r in rows if r["method"] == "ours, tension_arcs=1"]
    warm = [r for r in rows if r["method"] == "peer warm, r <= ours"]
    cold = [r for r in rows if r["method"] == "peer cold, r <= ours"]
    median_plan = statistics.median(r["time_median_s"] for r in ours1)
    paper_family = next((g for g in growth if g["case"].startswith("paper family")), None)

    def ratios(group):
        values = [r["ratio_to_ours"] for r in group]
        return (
            f"min {min(values):.0f}x, median {statistics.median(values):.0f}x, max "
            f"{max(values):.0f}x"
        )

    def equal(group, key):
        hits = [r for r in group if r[key] >= r["_ours_eq3"] * (1 - 1e-3)]
        return f"{len(hits)}/{len(group)}"

    for r in warm + cold:
        r["_ours_eq3"] = next(o["delta_e_eq3_j_kg"] for o in ours1 if o["case"] == r["case"])
    reached = [r for r in equal_rows if r["reached"]]
    bounds = [r for r in equal_rows if not r["reached"]]
    equal_text = (
        f"reached in {len(reached)}/{len(equal_rows)} (case, variant) pairs"
        + (f": {ratios(reached)}" if reached else "")
        + (
            f"; not reached at N <= {max(r['n_intervals'] for r in bounds)} in {len(bounds)} "
            f"(lower bounds: {ratios(bounds)})"
            if bounds
            else ""
        )
    )
    equal_met = bool(equal_rows) and min(r["ratio_to_ours"] for r in equal_rows) >= 100
    if not equal_met:
        equal_met_text = "no"
    elif not bounds:
        equal_met_text = "yes"
    else:
        equal_met_text = (
            f"yes, {'all' if not reached else f'{len(bounds)} of {len(equal_rows)}'} as lower "
            "bounds: "
            "the peer's time to reach our Delta E exceeds its time at the finest N tried"
        )
    lines = [
        "| target | measured | met |",
        "|---|---|---|",
        f"| median single plan <= 5 ms | {1e3 * median_plan:.1f} ms (median over the {len(ours1)} "
        "cases of each "
        f"case's median of {OURS_REPEAT}) | {'yes' if median_plan <= 5e-3 else 'no'} |",
        "| >= 100x faster than the peer at equal Delta E (section 'Equal Delta E': the bounded "
        "peer refined "
        "until its control, re-simulated under Eq. 3, gains our Delta E under Eq. 3) | "
        f"{equal_text} | "
        f"{equal_met_text} |",
        f"| (for reference) time ratio at the same grid, N = {PEER_N}, whatever Delta E the peer "
        "reaches | "
        f"warm, r <= ours: {ratios(warm)}; cold, r <= ours: {ratios(cold)} | "
        f"{'yes' if min(r['ratio_to_ours'] for r in warm + cold) >= 100 else 'no'} |",
    ]
    if paper_family is not None:
        lines.append(
            f"| 21-case paper family <= 0.2 s | {paper_family['time_median_s']:.3f} s "
            f"({paper_family['status']}) | "
            f"{'yes' if paper_family['time_median_s'] <= 0.2 else 'no'} |"
        )
    cli = next((r for r in cold_start if r["case"].startswith("tether-plan optimize")), None)
    if cli is not None:
        numpy_floor = next(r for r in cold_start if "import numpy" in r["case"])["time_median_s"]
        lines += [
            (
                f"| `{cli['case'].split(' (')[0]}` <= {CLI_WALL_TARGET:g} s wall | "
                f"{cli['time_median_s']:.2f} s "
                f"(`python -c 'import numpy'`: {numpy_floor:.2f} s, same run) | "
                f"{'yes' if cli['time_median_s'] <= CLI_WALL_TARGET else 'no'} |"
            ),
            (
                f"| its first plan's solve_time_s <= {1e3 * FIRST_PLAN_TARGET:g} ms | "
                f"{1e3 * cli['first_solve_time_s']:.1f} ms | "
                f"{'yes' if cli['first_solve_time_s'] <= FIRST_PLAN_TARGET else 'no'} |"
            ),
        ]
    lines += [
        "",
        "Equal Delta E: the peer's collocated Delta E is at least ours under Eq. 3 (-0.1 %) in "
        f"{equal(warm, 'delta_e_j_kg')} warm and {equal(cold, 'delta_e_j_kg')} cold bounded "
        "cases; its "
        "control, re-simulated exactly under Eq. 3, in "
        f"{equal(warm, 'delta_e_eq3_j_kg')} warm and {equal(cold, 'delta_e_eq3_j_kg')}. "
        "The peer's 'Delta E' minus its 'Delta E, Eq. 3' is its discretization error.",
    ]
    return "\n".join(lines)


def structures(rows) -> str:
    """What control structure the peer found, per variant (counted from the comparison rows)."""
    lines = [
        "| peer variant | full-tension arcs (min..max) | cases with > 5 % of T_f at intermediate "
        "tau | "
        "max r (km, min..max) | max reel-in (m/s, min..max) |",
        "|---|---|---|---|---|",
    ]
    for label in ("peer cold, r free", "peer warm, r <= ours", "peer cold, r <= ours"):
        group = [r for r in rows if r["method"] == label]
        if not group:
            continue
        arcs = [r["tension_arcs"] for r in group]
        inter = sum(r["intermediate_fraction"] > 0.05 for r in group)
        length = [r["max_tether_length_m"] / 1e3 for r in group]
        reel = [r["max_reel_in_speed_m_s"] for r in group]
        lines.append(
            f"| {label} | {min(arcs)}..{max(arcs)} | {inter}/{len(group)} | "
            f"{min(length):.0f}..{max(length):.0f} | {min(reel):.0f}..{max(reel):.0f} |"
        )
    return "\n".join(lines)


def write_csv(path: Path, rows) -> None:
    keys = ["section", "case", "method"]
    for r in rows:
        keys += [k for k in r if not k.startswith("_") and k not in keys]
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=keys, restval="", extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)


def _prepare(rows) -> None:
    for r in rows:
        r["max_tether_length_km"] = r["max_tether_length_m"] / 1e3
        if "intermediate_fraction" in r:
            r["intermediate_percent"] = 100.0 * r["intermediate_fraction"]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="few cases and repeats; print, write no files"
    )
    args = parser.parse_args()
    start = time.perf_counter()
    facts = machine()
    print(f"machine: {facts}", flush=True)
    quick = args.quick
    print("1. peer grid convergence", flush=True)
    grid, grid_ours = grid_convergence(1, GRID_N[:2] if quick else GRID_N)
    print("2. comparison", flush=True)
    cases = (PAPER_CASES[:1] + OFF_PAPER_CASES[:1]) if quick else PAPER_CASES + OFF_PAPER_CASES
    rows = comparison(
        cases,
        3 if quick else OURS_REPEAT,
        1 if quick else AUTO_REPEAT,
        1 if quick else PEER_REPEAT,
        PEER_N,
    )
    print("2b. equal Delta E", flush=True)
    equal_rows = equal_delta_e(rows, EQUAL_N[:1] if quick else EQUAL_N)
    print("3. growth", flush=True)
    growth = growth_rows(1 if quick else 3, quick)
    print("3b. cold start", flush=True)
    cold = cold_start_rows(2 if quick else COLD_REPEAT)
    print("4. profile", flush=True)
    profile = profile_text(
        LoftingProblem(v0=GRID_CASE[0], tau_max=GRID_CASE[1], t_final=GRID_CASE[2])
    )
    print("5. other bench scripts", flush=True)
    others = [] if quick else other_scripts()
    facts["load_end"] = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    facts["elapsed"] = time.perf_counter() - start
    _prepare(grid + rows + equal_rows)
    for r in growth:
        r["section"] = "growth"
    text = document(facts, grid, grid_ours, rows, equal_rows, growth, profile, others, cold)
    if quick:
        print(text)
    else:
        write_csv(ROOT / "bench" / "results.csv", grid + rows + equal_rows + growth + cold)
        (ROOT / "BENCHMARKS.md").write_text(text)
        update_readme()
        print(
            "wrote BENCHMARKS.md, bench/results.csv and README.md's numbers in "
            f"{facts['elapsed']:.0f} s"
        )


def document(
    facts, grid, grid_ours, rows, equal_rows, growth, profile, others, cold_start=()
) -> str:
    """BENCHMARKS.md."""
    v0, tau, t_f = GRID_CASE
    out = [
        "# Benchmarks",
        "",
        "Generated by `make bench` (= `.venv/bin/python bench/run_all.py`, which first installs "
        "the optional "
        "dependency casadi into the venv); do not edit by hand. Every number below comes from "
        "that one run; "
        "the raw rows are in `bench/results.csv`.",
        "",
        "## Machine",
        "",
        f"- date: {facts['date']}; tree: {facts['commit']}",
        f"- CPU: {facts['cpu']}, {facts['cores']} logical CPUs",
        f"- {facts['versions']}",
        f"- load average at start: {facts['load']}; at end: {facts['load_end']}. Other sessions "
        "may share "
        "this machine: a load above the core count inflates every time below.",
        f"- whole run: {facts['elapsed']:.0f} s",
        "",
        "## Targets (reported, not asserted)",
        "",
        summary(rows, growth, equal_rows, cold_start),
        "",
        "## Cold start",
        "",
        (
            "`bench/bench_cold_start.py`: wall time of fresh processes (median of "
            f"{cold_start[0]['repeats'] if cold_start else COLD_REPEAT}, after one unmeasured "
            "run), with the kernels' caches warm as `make` leaves them. A cold "
            "plan (a new process) costs the CLI wall below; a warm one (a process that has "
            "planned before, e.g. the "
            "planner node) the last row."
        ),
        "",
        cold_start_markdown(cold_start),
        "",
        "## The peer",
        "",
        "`bench/peer_collocation.py`: CasADi + IPOPT direct collocation of the same problem with "
        "no assumed arc "
        "structure: tau(t) in [0, tau_max] free at every node and interval midpoint, theta0 free "
        "with the "
        "ejection speed fixed (rho_dot(0) = -v0 sin theta0, eta_dot(0) = -v0 cos theta0), fixed "
        "T_f, maximise "
        "Delta E of Eq. 25.",
        "",
        "- **Model: Eq. 3 (full Hill equations, gravity gradient kept on every arc).** The "
        "paper's model switches "
        "the drift between the free arc (Eq. 7) and the tension arc (Eq. 11, gravity gradient "
        "dropped), which has "
        "no single meaning for a continuous tau. So the peer solves Eq. 3, and our plans "
        "(optimized under the "
        "paper's model, as shipped) are compared after re-evaluation under Eq. 3 with "
        "`evaluate` with `model='hill'` (column 'Delta E, Eq. 3' of our rows).",
        f"- Tether direction smoothed: r = sqrt(rho^2 + eta^2 + eps^2), eps = {EPS_SMOOTH:g} m "
        "(the payload "
        "starts at the orbiter, r = 0).",
        "- Transcription: separated Hermite-Simpson on N uniform intervals; IPOPT (tol "
        f"{IPOPT_TOL:g}, exact "
        "Hessian by CasADi AD, MUMPS). States scaled by v0 T_f and sqrt(tau_max v0 T_f). Times "
        "are IPOPT's solve "
        "call only; building the NLP ('build time') is excluded.",
        "- Starts: *cold* = the Eq. 29 guess (theta0 = 0, one switch at T_f - sqrt(2 v0 T_f / "
        "tau_max)), "
        "simulated under Eq. 3 for the states; *warm* = our single-arc plan simulated under "
        "Eq. 3.",
        "- Variants: *r free* (the problem as posed) and *r <= ours* (path constraint r <= our "
        "plan's largest "
        "separation under Eq. 3, at every node and midpoint) so that plans needing the same "
        "tether are compared.",
        f"- Control structure: each sample labelled F (tau <= {LOW:g} tau_max), T (>= {HIGH:g} "
        "tau_max) or I "
        "(between); the string lists the runs. A run of at most two I samples between an F and a "
        "T run is the "
        "switch falling inside an interval and is not listed; the t = 0 sample is ignored (no "
        "effect at r = 0).",
        "- 'Delta E, Eq. 3' of a peer row: the peer's control integrated under Eq. 3 "
        "by DOP853 (rtol 1e-10), the control between samples being the quadratic Hermite-Simpson "
        "assumes; its gap to "
        "the collocated 'Delta E' is the transcription's discretization error. The gap is large "
        "because the "
        "single-arc optimum ends with the payload passing (nearly) through the orbiter, where the "
        "direction of "
        "tau r/|r| flips within a fraction of one interval: a state error there is amplified, and "
        "the NLP can "
        "exploit the coarse grid near r = 0 (e.g. 'FTF': stop pulling just before the passage).",
        "",
        f"### Grid convergence (v0 = {v0:g} m/s, tau_max = {tau:g} m/s^2, T_f = {t_f / 60:g} min, "
        "one solve per row)",
        "",
        f"Ours (tension_arcs=1): Delta E {grid_ours['delta_e_j_kg']:.5e} J/kg (paper model), "
        f"{grid_ours['delta_e_eq3_j_kg']:.5e} J/kg under Eq. 3, max r "
        f"{grid_ours['max_tether_length_m'] / 1e3:.1f} km, "
        f"max reel-in {grid_ours['max_reel_in_speed_m_s']:.0f} m/s.",
        "",
        table(grid, GRID_COLUMNS),
        "",
        "## Same-run comparison",
        "",
        "Paper grid (v0 = 10 m/s, 90-min orbit) and two off-paper cases. Ours: median of "
        f"{OURS_REPEAT} plans "
        f"(tension_arcs=1) and of {AUTO_REPEAT} (tension_arcs='auto'); peer: median of "
        f"{PEER_REPEAT} IPOPT solves "
        f"with N = {PEER_N}. 'vs ours Eq. 3' compares the row's Delta E with our single-arc "
        "plan's Delta E under "
        "Eq. 3. 'time ratio to ours' = the row's median time / our single-arc median time.",
        "",
        table(rows, COMPARISON_COLUMNS),
        "",
        "Control structure the peer found (N = {}, all comparison cases; our tension_arcs=1 plan "
        "is F then T):".format(PEER_N),
        "",
        structures(rows),
        "",
        "## Equal Delta E",
        "",
        f"The comparison above times the peer at N = {PEER_N}, where its control, re-simulated "
        "under Eq. 3, "
        "mostly gains far less than ours. Here each bounded variant (r <= ours) is refined, one "
        "solve per N, "
        f"through N = {', '.join(str(n) for n in EQUAL_N)} until that re-simulated Delta E "
        "reaches our plan's "
        f"Delta E under Eq. 3 (within {100 * EQUAL_TOLERANCE:g} %); the row is the first N that "
        "reaches (its "
        "single solve time, not the sum over the refinement), else the finest N tried, whose time "
        "is then a "
        "lower bound ('> x'). Our time: the comparison's median of our single-arc plan, optimized "
        "under the "
        "paper's model (our Delta E under Eq. 3 is that plan re-evaluated, not re-optimized).",
        "",
        table(equal_rows, EQUAL_COLUMNS),
        "",
        "## Growth of our planner's cost",
        "",
        "`bench/bench_growth.py` (median of 3 runs per row; evaluations = `solution.nfev`, one "
        "per propagated "
        "plan, summed over a family).",
        "",
        growth_markdown(growth),
        "",
        f"## Profile of one plan (v0 = {v0:g}, tau_max = {tau:g}, T_f = {t_f / 60:g} min, "
        "tension_arcs=1; "
        "cProfile, top 15 by cumulative time)",
        "",
        "```",
        profile,
        "```",
        "",
        "## Other bench scripts (same run)",
        "",
    ]
    for _name, command, text in others:
        out += [f"### `{command}`", "", "```", text, "```", ""]
    out += [
        "## Commands",
        "",
        "```",
        "make bench                       # everything below, then this file",
        ".venv/bin/python bench/run_all.py",
        ".venv/bin/python bench/peer_collocation.py --v0 10 --tau 2 --tf 3600 --n 100 "
        "[--max-length M]",
        ".venv/bin/python bench/bench_growth.py --repeat 3",
        ".venv/bin/python bench/bench_cold_start.py --repeat 7",
    ]
    out += [command for _, command, _ in others] + ["```", ""]
    return "\n".join(out)


if __name__ == "__main__":
    main()
