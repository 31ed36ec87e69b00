"""Time of one optimal plan over the paper's 21 cases, the families, and a Nelder-Mead baseline.

Cases: v0 = 10 m/s, 90-min orbit, tau_max in (2, 5, 10) m/s^2 x T_f in (15, 30, ..., 105) min,
one tension arc, objective 'loft'. Rows:

* ``plan()`` cold (no warm start): per case the median of REPEAT calls (time.perf_counter,
  after one warm-up call of the whole set), then the median and 95th percentile over the
  21 cases, and the mean number of state evaluations per plan (``solution.nfev``);
* ``family()``: the three families (7 T_f each, continuation) end to end, total time;
* baseline, same run: scipy.optimize.minimize(method='Nelder-Mead') on the same objective
  (-Delta E of Eq. 25 from the analytic release state, one state evaluation per call) over
  (theta0, T_sw / T_f), started from the Eq. 29 solution (theta0 = 0); its time, evaluations
  and the Delta E it reaches relative to plan()'s (Nelder-Mead from Eq. 29 can stop in
  another local maximum for long T_f: the ratio column says how often).

Usage:  .venv/bin/python bench/bench_plan.py [--repeat 5]
"""

import argparse
import math
import platform
import time

import numpy as np
import scipy
from scipy.optimize import minimize

from tether_planner.optimizer import family, plan
from tether_planner.orbit import ReferenceOrbit, delta_e
from tether_planner.problem import LoftingProblem
from tether_planner.trajectory import release_states

V0 = 10.0
TAUS = (2.0, 5.0, 10.0)
T_FINALS = tuple(900.0 * k for k in range(1, 8))
ORBIT = ReferenceOrbit.from_period(5400.0)


def cases():
    return [LoftingProblem(v0=V0, tau_max=tau, t_final=t_f) for tau in TAUS for t_f in T_FINALS]


def timed(call):
    start = time.perf_counter()
    out = call()
    return time.perf_counter() - start, out


def nelder_mead(problem):
    """Maximise Delta E over (theta0, T_sw/T_f) with Nelder-Mead from Eq. 29.

    Returns (Delta E, nfev).
    """
    t_f, tau = problem.t_final, problem.tau_max

    def objective(z):
        if not 0.0 < z[1] < 1.0:
            return math.inf
        x = release_states([z[0]], [[z[1] * t_f]], V0, tau, t_f, ORBIT.omega)
        return -float(delta_e(x, ORBIT)[0])

    u0 = 1.0 - math.sqrt(2.0 * V0 * t_f / tau) / t_f
    res = minimize(
        objective,
        [0.0, u0],
        method="Nelder-Mead",
        options={"xatol": 1e-9, "fatol": 1e-6, "maxfev": 20000},
    )
    return -res.fun, res.nfev


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--repeat", type=int, default=5, help="calls per case (median taken), default 5"
    )
    args = parser.parse_args()
    problems = cases()
    for p in problems:  # warm-up: imports, caches
        plan(p)
    per_case, nfev, values = [], [], []
    for p in problems:
        times = []
        for _ in range(args.repeat):
            dt, sol = timed(lambda p=p: plan(p))
            times.append(dt)
        per_case.append(float(np.median(times)))
        nfev.append(sol.nfev)
        values.append(sol.evaluation.delta_e)
    fam_time, _ = timed(
        lambda: [
            family(LoftingProblem(v0=V0, tau_max=tau, t_final=T_FINALS[0]), T_FINALS)
            for tau in TAUS
        ]
    )
    nm_times, nm_nfev, nm_ratio = [], [], []
    for p, best in zip(problems, values, strict=True):
        dt, (value, n) = timed(lambda p=p: nelder_mead(p))
        nm_times.append(dt)
        nm_nfev.append(n)
        nm_ratio.append(value / best)
    nm_ratio = np.array(nm_ratio)
    t_plan, t_nm = np.array(per_case), np.array(nm_times)
    print(
        f"machine: {platform.machine()} {platform.python_version()}  numpy {np.__version__}  "
        f"scipy {scipy.__version__}"
    )
    print(
        f"21 cases: v0 = {V0:g} m/s, tau_max = {TAUS}, T_f = 15..105 min, one tension arc, repeat "
        f"{args.repeat}"
    )
    print(f"{'method':<34}{'median ms':>10}{'p95 ms':>10}{'mean nfev':>11}{'total s':>9}")
    print(
        f"{'plan() cold':<34}{1e3 * np.median(t_plan):>10.2f}"
        f"{1e3 * np.percentile(t_plan, 95):>10.2f}"
        f"{np.mean(nfev):>11.0f}{t_plan.sum():>9.3f}"
    )
    print(f"{'family() x 3 (21 plans)':<34}{'':>10}{'':>10}{'':>11}{fam_time:>9.3f}")
    print(
        f"{'baseline Nelder-Mead from Eq. 29':<34}{1e3 * np.median(t_nm):>10.2f}"
        f"{1e3 * np.percentile(t_nm, 95):>10.2f}"
        f"{np.mean(nm_nfev):>11.0f}{t_nm.sum():>9.3f}"
    )
    print(
        f"ratio baseline / plan(): median time {np.median(t_nm) / np.median(t_plan):.2f}, "
        f"total time {t_nm.sum() / t_plan.sum():.2f}"
    )
    print(
        f"Nelder-Mead Delta E / plan() Delta E: min {nm_ratio.min():.4f}, median "
        f"{np.median(nm_ratio):.6f}; "
        f"{int(np.sum(nm_ratio >= 1 - 1e-6))}/21 cases within 1e-6, "
        f"{int(np.sum(nm_ratio < 0.99))}/21 more than 1 % short"
    )
    print(f"per case plan() ms: {' '.join(f'{1e3 * t:.1f}' for t in t_plan)}")


if __name__ == "__main__":
    main()
