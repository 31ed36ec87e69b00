"""Time of one free + tension plan evaluation with the analytic arcs, and a numerical baseline.

Plan: the paper's case v0 = 10 m/s, tau = 2 m/s^2, T_f = 3600 s, theta0 = 0 and the
gravity-free switching time of Eq. 29 (one free arc, one tension arc). Rows:

* ``release_states`` for one plan per call;
* ``evaluate()`` for one plan (release state plus the winch metrics and the JSON-ready result);
* ``release_states`` batched, 9 and 73 plans per call (a finite-difference stencil and
  a larger sweep), reported per plan;
* baseline, measured in the same run: the same plan propagated numerically with
  scipy solve_ivp (DOP853, rtol 1e-12) of the same arc models (``integrate_plan(model='paper')``).

Each row is the mean over REPEAT calls after one warm-up call, with time.perf_counter.
Usage:  .venv/bin/python bench/bench_arcs.py [--repeat 200]
"""

import argparse
import math
import os
import platform
import time

import numpy as np
import scipy

from tether_planner.evaluation import evaluate
from tether_planner.hill_model import integrate_plan
from tether_planner.orbit import ReferenceOrbit
from tether_planner.trajectory import release_states

V0, TAU, T_F = 10.0, 2.0, 3600.0
T_SW = T_F - math.sqrt(2.0 * V0 * T_F / TAU)
OMEGA = ReferenceOrbit.from_period(5400.0).omega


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


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=200, help="timed calls per row (default 200)")
    args = parser.parse_args()
    repeat = max(1, args.repeat)
    print(f"python {platform.python_version()}, numpy {np.__version__}, scipy {scipy.__version__}")
    print(f"CPU: {cpu_model()}, {os.cpu_count()} logical CPUs, load average {os.getloadavg()[0]:.2f} "
          "(other processes on the machine inflate every row)")
    print(f"plan: v0={V0:g} m/s, tau={TAU:g} m/s^2, T_f={T_F:g} s, theta0=0, T_sw={T_SW:.3f} s (Eq. 29)")
    baseline_repeat = max(1, repeat // 20)
    baseline = mean_time(lambda: integrate_plan(0.0, [T_SW], V0, TAU, T_F, OMEGA, model="paper"), baseline_repeat)
    rows = [
        ("release_states, 1 plan/call", mean_time(lambda: release_states([0.0], [[T_SW]], V0, TAU, T_F, OMEGA),
                                                  repeat), 1, repeat),
        ("evaluate(), 1 plan", mean_time(lambda: evaluate(0.0, [T_SW], v0=V0, tau_max=TAU, t_final=T_F), repeat),
         1, repeat),
        ("release_states, 9 plans/call", mean_time(batch(9), repeat), 9, repeat),
        ("release_states, 73 plans/call", mean_time(batch(73), repeat), 73, repeat),
    ]
    print(f"\n{'case':<38} {'repeat':>7} {'per plan (us)':>14} {'baseline/this':>14}")
    for name, seconds, plans, reps in rows:
        per_plan = seconds / plans
        print(f"{name:<38} {reps:>7d} {per_plan * 1e6:>14.1f} {baseline / per_plan:>14.0f}")
    print(f"{'baseline: solve_ivp DOP853 rtol 1e-12':<38} {baseline_repeat:>7d} {baseline * 1e6:>14.1f} {1:>14d}")


if __name__ == "__main__":
    main()
