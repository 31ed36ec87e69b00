"""Time the analytic arcs' hot path now and at an earlier revision, plus a numerical baseline.

Plan: the paper's case v0 = 10 m/s, tau = 2 m/s^2, T_f = 3600 s, theta0 = 0 and the
gravity-free switching time of Eq. 29 (one free arc, one tension arc). Rows, in
microseconds per call:

* ``release_states`` with 1, 9 and 45 plans per call (the optimizer's stencils
  are batches of 1-50 plans);
* ``plan_metrics`` for one plan (release state and winch demands);
* ``evaluate()`` for one plan (plus the JSON-ready result);
* ``plan()``: the median solve_time over the 21 paper cases (v0 = 10 m/s,
  tau in {2, 5, 10} m/s^2, T_f in {15, 30, ..., 105} min), best of 3 per case;
* baseline, measured in the same run: the same plan propagated numerically with
  scipy solve_ivp (DOP853, rtol 1e-12) of the same arc models (``integrate_plan(model='paper')``).

The "before" columns time the same rows on the package as it was at each ``--before``
revision (default: the last revision before the numpy hot-path work, 8c190df, and the
last before the compiled kernels, ea9074d), extracted with ``git archive`` and run in a
subprocess in the same run, so all columns share the machine's load. Each row is the mean over
REPEAT calls after one warm-up call, with time.perf_counter. Usage:  .venv/bin/python
bench/bench_arcs.py [--repeat 200] [--before REV [REV ...]]
"""

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy

from tether_planner.evaluation import evaluate, plan_metrics
from tether_planner.hill_model import integrate_plan
from tether_planner.optimizer import plan
from tether_planner.orbit import ReferenceOrbit
from tether_planner.problem import LoftingProblem, Plan
from tether_planner.trajectory import release_states

V0, TAU, T_F = 10.0, 2.0, 3600.0
T_SW = T_F - math.sqrt(2.0 * V0 * T_F / TAU)
ORBIT = ReferenceOrbit.from_period(5400.0)
OMEGA = ORBIT.omega
ROOT = Path(__file__).resolve().parent.parent
BEFORE_REVS = ("8c190df", "ea9074d")
"""The default ``--before`` revisions: the last before the numpy hot-path work, and the last
before the compiled (numba) kernels."""
PAPER_TAUS = (2.0, 5.0, 10.0)
PAPER_T_FINALS_MIN = (15, 30, 45, 60, 75, 90, 105)


def mean_time(call, repeat: int) -> float:
    """Mean wall time of ``call()`` over ``repeat`` calls after one warm-up call (s)."""
    call()
    start = time.perf_counter()
    for _ in range(repeat):
        call()
    return (time.perf_counter() - start) / repeat


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def batch(n: int):
    thetas = np.linspace(-0.01, 0.01, n)
    switches = np.linspace(T_SW - 1.0, T_SW + 1.0, n)[:, None]
    return lambda: release_states(thetas, switches, V0, TAU, T_F, OMEGA)


def median_plan_time() -> float:
    """Median over the 21 paper cases of the best of 3 plan() solve times (s)."""
    times = [
        min(
            plan(LoftingProblem(v0=V0, tau_max=tau, t_final=60.0 * t_f)).solve_time
            for _ in range(3)
        )
        for tau in PAPER_TAUS
        for t_f in PAPER_T_FINALS_MIN
    ]
    return statistics.median(times)


def evaluate_one():
    """evaluate() of the Eq. 29 plan in the API of the tether_planner imported.

    A Plan and its LoftingProblem since issue 15; loose arguments at the revisions before.
    """
    try:
        from tether_planner.problem import Plan
    except ImportError:
        return lambda: evaluate(0.0, [T_SW], v0=V0, tau_max=TAU, t_final=T_F)
    problem = LoftingProblem(v0=V0, tau_max=TAU, t_final=T_F)
    return lambda: evaluate(Plan(0.0, (T_SW,)), problem)


def measure_rows(repeat: int) -> dict:
    """Seconds per call of every row, measured with the tether_planner that is imported."""
    return {
        "release_states, 1 plan/call": mean_time(batch(1), repeat),
        "release_states, 9 plans/call": mean_time(batch(9), repeat),
        "release_states, 45 plans/call": mean_time(batch(45), repeat),
        "plan_metrics, 1 plan": mean_time(
            lambda: plan_metrics([0.0], [[T_SW]], V0, TAU, T_F, ORBIT), repeat
        ),
        "evaluate(), 1 plan": mean_time(evaluate_one(), repeat),
        "plan(), median of 21 paper cases": median_plan_time(),
    }


def measure_before(rev: str, repeat: int):
    """The rows at revision ``rev``, timed in a subprocess on its extracted package.

    None if unavailable.
    """
    with tempfile.TemporaryDirectory() as tmp:
        try:
            archive = subprocess.run(
                ["git", "archive", rev, "tether_planner"],
                cwd=ROOT,
                capture_output=True,
                timeout=60,
                check=True,
            ).stdout
            subprocess.run(
                ["tar", "-x", "-C", tmp],
                input=archive,
                capture_output=True,
                timeout=60,
                check=True,
            )
            env = dict(os.environ, PYTHONPATH=tmp)
            out = subprocess.run(
                [sys.executable, __file__, "--rows-json", "--repeat", str(repeat)],
                env=env,
                capture_output=True,
                text=True,
                timeout=600,
                check=True,
            ).stdout
        except (OSError, subprocess.SubprocessError) as exc:
            print(f"before ({rev}): not measured ({type(exc).__name__})")
            return None
    return json.loads(out.strip().splitlines()[-1])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--repeat", type=int, default=200, help="timed calls per row (default 200)"
    )
    parser.add_argument(
        "--before",
        nargs="*",
        default=list(BEFORE_REVS),
        help=f"revisions of the 'before' columns (default {' '.join(BEFORE_REVS)})",
    )
    parser.add_argument("--rows-json", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    repeat = max(1, args.repeat)
    if args.rows_json:
        # The subprocess of measure_before: one JSON line of seconds per call.
        print(json.dumps(measure_rows(repeat)))
        return
    print(f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}")
    print(
        f"CPU: {cpu_model()}, {os.cpu_count()} logical CPUs, load average "
        f"{os.getloadavg()[0]:.2f} "
        "(other processes on the machine inflate every row)"
    )
    print(
        f"plan: v0={V0:g} m/s, tau={TAU:g} m/s^2, T_f={T_F:g} s, theta0=0, T_sw={T_SW:.3f} s "
        "(Eq. 29)"
    )
    baseline_repeat = max(1, repeat // 20)
    baseline = mean_time(
        lambda: integrate_plan(
            Plan(0.0, (T_SW,)), LoftingProblem(v0=V0, tau_max=TAU, t_final=T_F), model="paper"
        ),
        baseline_repeat,
    )
    befores = [(rev, measure_before(rev, repeat)) for rev in args.before]
    after = measure_rows(repeat)
    head = "".join(f" {rev:>10} {rev + '/now':>12}" for rev, _ in befores)
    print(f"\n{'case (us per call)':<34} {'repeat':>7}{head} {'now':>10} {'baseline/now':>13}")
    for name, seconds in after.items():
        cells = ""
        for _, before in befores:
            old = before.get(name) if before else None
            cells += (
                f" {old * 1e6:10.1f} {old / seconds:12.2f}" if old else f" {'n/a':>10} {'n/a':>12}"
            )
        print(f"{name:<34} {repeat:>7d}{cells} {seconds * 1e6:10.1f} {baseline / seconds:13.1f}")
    blank = " " * (24 * len(befores))
    print(
        f"{'baseline: solve_ivp DOP853 1e-12':<34} {baseline_repeat:>7d}{blank} "
        f"{baseline * 1e6:10.1f} {1.0:13.1f}"
    )
    print("(plan() row: repeat does not apply, best of 3 per case)")


if __name__ == "__main__":
    main()
