"""Time the compiled Hill-model arcs (tether_planner.hill_arc) against the solve_ivp they replace.

Cases: the tension arcs of the 21 paper-model optima (v0 = 10 m/s, tau in {2, 5, 10} m/s^2,
T_f in {15, 30, ..., 105} min, 90-min orbit), each flown in the Hill model from the state
where its tension arc starts. Rows, in microseconds, all measured in this run:

* one tension arc: compiled (state only; with the transition matrix and d/dtau; with the
  root-found extremes), per arc in a batch of the 21 arcs and as a single-arc call, against
  scipy ``solve_ivp`` DOP853 (rtol 1e-12, atol 1e-9, Python right-hand side:
  ``hill_model.integrate_arc``, what the Hill evaluation used);
* one plan's metrics: ``hill_plan_metrics`` (1 plan per call, and per plan in a batch of 9,
  an optimizer stencil) against the solve_ivp path it replaces (``integrate_plan`` and 2001
  samples per arc, reproduced below as ``evaluate(model='hill')`` computed them before);
* release state and its Jacobian: ``hill_release_sensitivity`` against central differences
  of ``hill_release_states`` (2 (k + 1) + 1 plans in one call);
* the metrics with their gradients (``hill_plan_metrics_gradient``) and Hessians
  (``hill_plan_metrics_hessian``, the second-order variational equations), against the Hessians
  the optimizer took before: central differences of the exact gradients (2 (k + 1) + 1 plans);
* ``plan(model='hill')``: median solve_time over the 21 cases (it starts from the paper-model
  optimum).

Each row is the median over the cases of the mean over REPEAT calls after one warm-up call
(time.perf_counter). Usage:  .venv/bin/python bench/bench_hill.py [--repeat 20]
"""

import argparse
import math
import statistics

import numpy as np
from bench_arcs import mean_time

from tether_planner.hill_arc import (
    hill_plan_metrics,
    hill_plan_metrics_gradient,
    hill_plan_metrics_hessian,
    hill_release_sensitivity,
    hill_release_states,
    hill_tension_arc_extremes,
    hill_tension_transition,
    propagate_hill_tension,
)
from tether_planner.hill_model import integrate_arc, integrate_plan
from tether_planner.optimizer import plan
from tether_planner.orbit import ReferenceOrbit, delta_e
from tether_planner.problem import LoftingProblem, Plan
from tether_planner.trajectory import arc_start_states, cable_rate, separation

ORBIT = ReferenceOrbit.from_period(5400.0)
OMEGA = ORBIT.omega
V0 = 10.0
CASES = tuple(
    (tau, 60.0 * minutes) for tau in (2.0, 5.0, 10.0) for minutes in (15, 30, 45, 60, 75, 90, 105)
)
SAMPLES_PER_ARC = 2001


def solve_ivp_metrics(theta0, switch_times, tau, t_final):
    """The Hill metrics as ``evaluate(model='hill')`` computed them before hill_arc.

    solve_ivp, then the extremes sampled at 2001 points per arc.
    """
    arcs, starts, solutions = integrate_plan(
        Plan(theta0, switch_times),
        LoftingProblem(v0=V0, tau_max=tau, t_final=t_final),
        model="hill",
    )
    r_max, reel, reel_time, reel_radius, r_min_tension = 0.0, 0.0, 0.0, 0.0, math.inf
    for arc, sol in zip(arcs, solutions, strict=True):
        t = np.linspace(arc.t_start, arc.t_end, SAMPLES_PER_ARC)
        y = np.asarray(sol(t)).T
        r = separation(y)
        r_max = max(r_max, float(r.max()))
        if arc.tension:
            r_min_tension = min(r_min_tension, float(r.min()))
            speed = -cable_rate(y)
            j = int(np.argmax(speed))
            if speed[j] > reel:
                reel, reel_time, reel_radius = float(speed[j]), float(t[j]), float(r[j])
    release = starts[-1]
    return {
        "release_state": release,
        "delta_e": float(delta_e(release, ORBIT)),
        "max_tether_length": r_max,
        "max_reel_in_speed": reel,
        "peak_reel_in_time": reel_time,
        "peak_reel_in_radius": reel_radius,
        "min_separation_under_tension": r_min_tension,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=20)
    repeat = parser.parse_args().repeat

    optima = [
        plan(LoftingProblem(v0=V0, tau_max=tau, t_final=t_f)).evaluation for tau, t_f in CASES
    ]
    starts = [
        arc_start_states([ev.theta0], [list(ev.switch_times)], V0, ev.tau_max, ev.t_final, OMEGA)[
            1, 0
        ]
        for ev in optima
    ]
    durations = [ev.t_final - ev.switch_times[0] for ev in optima]
    rows = {}

    def per_case(name, call):
        rows[name] = (
            statistics.median(mean_time(lambda i=i: call(i), repeat) for i in range(len(optima)))
            * 1e6
        )

    per_case(
        "arc: compiled, single call",
        lambda i: propagate_hill_tension(
            starts[i][None], [durations[i]], optima[i].tau_max, OMEGA
        ),
    )
    per_case(
        "arc: compiled + transition matrix + d/dtau, single call",
        lambda i: hill_tension_transition(
            starts[i][None], [durations[i]], optima[i].tau_max, OMEGA
        ),
    )
    per_case(
        "arc: compiled + root-found extremes, single call",
        lambda i: hill_tension_arc_extremes(
            starts[i][None], [durations[i]], optima[i].tau_max, OMEGA
        ),
    )
    per_case(
        "arc: solve_ivp DOP853 (before)",
        lambda i: integrate_arc(
            starts[i], 0.0, durations[i], "hill", True, optima[i].tau_max, OMEGA
        ),
    )
    # One batch per tau (the batch functions take one tau).
    batch_times = []
    for tau in (2.0, 5.0, 10.0):
        sel = [i for i, ev in enumerate(optima) if ev.tau_max == tau]
        x, dt = np.array([starts[i] for i in sel]), np.array([durations[i] for i in sel])
        batch_times.append(
            mean_time(
                lambda x=x, dt=dt, tau=tau: propagate_hill_tension(x, dt, tau, OMEGA), repeat
            )
            / len(sel)
        )
    rows["arc: compiled, per arc in a batch of 7"] = statistics.median(batch_times) * 1e6

    def plan_args(i):
        ev = optima[i]
        return ev.theta0, list(ev.switch_times), ev.tau_max, ev.t_final

    def compiled_metrics(i):
        th, sw, tau, t_f = plan_args(i)
        return hill_plan_metrics([th], [sw], V0, tau, t_f, ORBIT)

    def stencil_metrics(i):
        th, sw, tau, t_f = plan_args(i)
        thetas = th + np.linspace(-1e-4, 1e-4, 9)
        return hill_plan_metrics(thetas, np.tile(sw, (9, 1)), V0, tau, t_f, ORBIT)

    per_case("plan metrics: hill_plan_metrics, 1 plan", compiled_metrics)
    per_case("plan metrics: hill_plan_metrics, batch of 9 (per call)", stencil_metrics)
    per_case(
        "plan metrics: solve_ivp + 2001 samples per arc (before)",
        lambda i: solve_ivp_metrics(*plan_args(i)),
    )

    def sensitivity(i):
        th, sw, tau, t_f = plan_args(i)
        return hill_release_sensitivity([th], [sw], V0, tau, t_f, OMEGA)

    def central_differences(i):
        th, sw, tau, t_f = plan_args(i)
        z = np.r_[th, sw]
        zs = np.vstack(
            [z]
            + [z + s * h for h in np.diag(np.r_[1e-6, np.full(len(sw), 1e-3)]) for s in (1, -1)]
        )
        return hill_release_states(zs[:, 0], zs[:, 1:], V0, tau, t_f, OMEGA)

    per_case("release + Jacobian: hill_release_sensitivity", sensitivity)
    per_case(
        "release + Jacobian: central differences, one batch of 2(k+1)+1 plans", central_differences
    )

    def metrics_gradient(i, steps=False):
        th, sw, tau, t_f = plan_args(i)
        z = np.r_[th, sw]
        shifts = np.diag(np.r_[1e-4, np.full(len(sw), 1e-2)]) if steps else np.zeros((0, z.size))
        zs = np.vstack([z, z + shifts, z - shifts])
        return hill_plan_metrics_gradient(zs[:, 0], zs[:, 1:], V0, tau, t_f, ORBIT)

    def metrics_hessian(i):
        th, sw, tau, t_f = plan_args(i)
        return hill_plan_metrics_hessian([th], [sw], V0, tau, t_f, ORBIT)

    per_case("metrics + gradients: hill_plan_metrics_gradient, 1 plan", metrics_gradient)
    per_case("metrics + gradients + Hessians: hill_plan_metrics_hessian, 1 plan", metrics_hessian)
    per_case(
        "metrics + gradients + Hessians: differences of exact gradients, 2(k+1)+1 plans (before)",
        lambda i: metrics_gradient(i, steps=True),
    )

    # Accuracy of the replaced path's extremes, for the record (relative to the root-found ones).
    reel_error = max(
        abs(
            solve_ivp_metrics(*plan_args(i))["max_reel_in_speed"]
            / compiled_metrics(i).max_reel_in_speed[0]
            - 1.0
        )
        for i in range(len(optima))
    )

    solve_times = []
    for tau, t_f in CASES:
        solve_times.append(
            plan(LoftingProblem(v0=V0, tau_max=tau, t_final=t_f, model="hill")).solve_time
        )
    rows["plan(model='hill'): median solve_time over the 21 cases"] = (
        statistics.median(solve_times) * 1e6
    )

    print(
        f"bench_hill: {len(optima)} paper-model optima (v0 {V0:g} m/s), their tension arcs of "
        f"{min(durations):.0f}-{max(durations):.0f} s flown in the Hill model; mean of {repeat} "
        "calls, "
        "median over the cases\n"
    )
    print("| what | us |\n|---|---|")
    for name, us in rows.items():
        print(f"| {name} | {us:.1f} |")
    arc_ratio = rows["arc: solve_ivp DOP853 (before)"] / rows["arc: compiled, single call"]
    metrics_ratio = (
        rows["plan metrics: solve_ivp + 2001 samples per arc (before)"]
        / rows["plan metrics: hill_plan_metrics, 1 plan"]
    )
    print(
        f"\nsame-run ratios: one arc {arc_ratio:.0f}x, one plan's metrics {metrics_ratio:.0f}x "
        "faster than solve_ivp; "
        f"the sampled reel-in speed was off by up to {reel_error:.1e} relative on these cases"
    )


if __name__ == "__main__":
    main()
