"""Hill-model single-arc plans against a CasADi + IPOPT two-phase collocation (issue 13, item 3).

The peer is what a user with a generic tool and our arc structure would write: Eq. 3 (full Hill
equations) in two phases, a coast [0, t_s] (tau = 0) and a full-tension arc [t_s, T_f] (tau =
tau_max), each on N uniform Hermite-Simpson intervals in its own scaled time (pieces from
peer_collocation.py); decision variables theta0 (Eq. 23), t_s and the collocated states; maximise
Delta E (Eq. 25) at T_f. It is given the start we use: the paper-model optimum (theta0, t_s) and
its flight under Eq. 3 as the state guess. Its (theta0, t_s) is re-simulated by
``hill_arc.hill_release_states`` (compiled DOP853), so both sides' Delta E are of the same flight
model.

Per case, measured in this run: ours, the median wall time of ``plan(model='hill')`` (the whole
plan: paper-model search, Hill refinement, certificate) over REPEAT calls; the peer, the median
IPOPT solve time (building the NLP excluded) over PEER_REPEAT solves at the smallest N of GRID
whose re-simulated Delta E is within EQUAL of ours ("equal Delta E"); the ratio of the two; and,
for reference, the peer at REFERENCE_N intervals per phase.

Usage:  .venv/bin/python bench/bench_hill_peer.py [--repeat 5] [--cases paper|all]
Needs casadi (``make bench`` installs it).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from peer_collocation import IPOPT_TOL, hermite_simpson_defects, hill_casadi, scales  # noqa: E402

from tether_planner.hill_arc import hill_release_states  # noqa: E402
from tether_planner.hill_model import integrate_plan  # noqa: E402
from tether_planner.optimizer import plan  # noqa: E402
from tether_planner.orbit import ReferenceOrbit, delta_e  # noqa: E402
from tether_planner.problem import LoftingProblem, Plan  # noqa: E402

V0 = 10.0
ORBIT = ReferenceOrbit.from_period(5400.0)
ALL_CASES = tuple(
    (tau, 60.0 * minutes) for tau in (2.0, 5.0, 10.0) for minutes in (15, 30, 45, 60, 75, 90, 105)
)
"""The 21 paper cases (tau_max m/s^2, T_f s)."""
GRID = (10, 20, 40, 80)
"""Intervals per phase tried, coarse first."""
REFERENCE_N = 100
"""Intervals per phase of a reference peer solve, reported whatever its Delta E (a fine grid)."""
EQUAL = 1e-4
"""'Equal Delta E': the peer's re-simulated Delta E is within this fraction of ours."""
PEER_REPEAT = 3


class TwoPhasePeer:
    """The two-phase NLP of one (tau_max, T_f, N): coast then full tension, switch time free."""

    def __init__(self, tau_max: float, t_final: float, n: int):
        self.tau_max, self.t_final, self.n = tau_max, t_final, n
        om = ORBIT.omega
        self.length, self.speed = scales(V0, tau_max, t_final)
        scale = ca.DM([self.length, self.length, self.speed, self.speed])
        xs, level = ca.SX.sym("x", 4), ca.SX.sym("tau")
        f = ca.Function(
            "f", [xs, level], [hill_casadi(xs * scale, level, om) / scale]
        )  # d(scaled x)/dt
        theta0, u_s = ca.SX.sym("theta0"), ca.SX.sym("u_s")  # u_s = t_s / T_f
        h = 1.0 / n
        x_start = ca.vertcat(
            0, 0, -V0 * ca.sin(theta0) / self.speed, -V0 * ca.cos(theta0) / self.speed
        )
        g, w = [], [theta0, u_s]
        previous_end = x_start
        for duration, tau in ((u_s * t_final, 0.0), ((1 - u_s) * t_final, tau_max)):
            X, XM = ca.SX.sym("X", 4, n + 1), ca.SX.sym("XM", 4, n)
            F = duration * f.map(n + 1)(
                X, ca.DM.ones(1, n + 1) * tau
            )  # d/ds, s = phase time / duration
            FM = duration * f.map(n)(XM, ca.DM.ones(1, n) * tau)
            g += [
                X[:, 0] - previous_end,
                *hermite_simpson_defects(X, XM, F[:, :-1], FM, F[:, 1:], h),
            ]
            w += [ca.vec(X), ca.vec(XM)]
            previous_end = X[:, -1]
        xf = previous_end * scale
        rho, eta, rd, ed = xf[0], xf[1], xf[2], xf[3]
        w_rad, w_tan = rd - om * eta, ed + om * rho  # Eq. 25, as tether_planner.orbit.delta_e
        mu, r0 = ORBIT.mu, ORBIT.radius
        de = (
            0.5 * w_rad**2
            + ORBIT.speed * w_tan
            + 0.5 * w_tan**2
            + mu * rho / r0**2
            - mu * rho**2 / r0**3
        )
        nlp = {"x": ca.vertcat(*w), "f": -de / (ORBIT.speed * self.speed), "g": ca.vertcat(*g)}
        self.solver = ca.nlpsol(
            "two_phase",
            "ipopt",
            nlp,
            {
                "ipopt.print_level": 0,
                "print_time": False,
                "ipopt.sb": "yes",
                "ipopt.tol": IPOPT_TOL,
            },
        )
        n_w = nlp["x"].size1()
        self.lbw, self.ubw = -np.inf * np.ones(n_w), np.inf * np.ones(n_w)
        self.lbw[1], self.ubw[1] = 1e-4, 1.0 - 1e-4
        self.n_g = nlp["g"].size1()

    def guess(self, theta0: float, t_s: float) -> np.ndarray:
        """The plan (theta0, t_s) flown under Eq. 3 at both phases' nodes and midpoints, scaled."""
        arcs, _, solutions = integrate_plan(
            Plan(theta0, (t_s,)),
            LoftingProblem(v0=V0, tau_max=self.tau_max, t_final=self.t_final),
            model="hill",
            rtol=1e-10,
            atol=1e-8,
        )
        scale = np.array([self.length, self.length, self.speed, self.speed])
        out = [[theta0, t_s / self.t_final]]
        for arc, sol in zip(arcs, solutions, strict=True):
            s = np.linspace(0.0, 1.0, 2 * self.n + 1)
            y = np.asarray(sol(arc.t_start + s * (arc.t_end - arc.t_start))).T / scale
            out += [y[0::2].ravel(), y[1::2].ravel()]
        return np.concatenate(out)

    def solve(self, w0) -> tuple:
        """(theta0, t_s (s), IPOPT status, IPOPT wall time (s)) from the guess w0."""
        t0 = time.perf_counter()
        sol = self.solver(
            x0=w0, lbx=self.lbw, ubx=self.ubw, lbg=np.zeros(self.n_g), ubg=np.zeros(self.n_g)
        )
        elapsed = time.perf_counter() - t0
        w = np.asarray(sol["x"]).ravel()
        return (
            float(w[0]),
            float(w[1] * self.t_final),
            str(self.solver.stats()["return_status"]),
            elapsed,
        )


def resimulated(tau: float, t_final: float, theta0: float, t_s: float) -> float:
    return float(
        delta_e(hill_release_states([theta0], [[t_s]], V0, tau, t_final, ORBIT.omega)[0], ORBIT)
    )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument(
        "--cases",
        choices=("paper", "all"),
        default="all",
        help="paper: the 9 cases of the paper's grid (T_f 30, 60, 90 min); all: the 21",
    )
    args = parser.parse_args()
    cases = (
        ALL_CASES
        if args.cases == "all"
        else [c for c in ALL_CASES if c[1] in (1800.0, 3600.0, 5400.0)]
    )
    plan(LoftingProblem(v0=V0, tau_max=2.0, t_final=1800.0, model="hill"))  # loads the kernels
    print(
        "| tau_max | T_f (min) | ours Delta E (J/kg) | ours median (ms) | peer N | peer "
        "re-simulated Delta E (J/kg) "
        "| peer / ours - 1 | peer IPOPT median (ms) | peer status | peer time / ours "
        f"| peer N = {REFERENCE_N}: IPOPT median (ms) | its peer / ours - 1 | its time / ours |"
    )
    print("|" + "---:|" * 13)
    ratios, ours_times, reference_ratios = [], [], []
    for tau, t_final in cases:
        problem = LoftingProblem(v0=V0, tau_max=tau, t_final=t_final, model="hill")
        solutions = [plan(problem) for _ in range(args.repeat)]
        ours = solutions[-1].evaluation.delta_e
        ours_time = statistics.median(s.solve_time for s in solutions)
        ours_times.append(ours_time)
        paper = plan(LoftingProblem(v0=V0, tau_max=tau, t_final=t_final)).evaluation
        row = None
        for n in GRID:
            peer = TwoPhasePeer(tau, t_final, n)
            w0 = peer.guess(paper.theta0, paper.switch_times[0])
            runs = [peer.solve(w0) for _ in range(PEER_REPEAT)]
            theta0, t_s, status, _ = runs[-1]
            value = resimulated(tau, t_final, theta0, t_s)
            row = (n, value, status, statistics.median(r[3] for r in runs))
            if abs(value / ours - 1.0) <= EQUAL:
                break
        n, value, status, peer_time = row
        equal = abs(value / ours - 1.0) <= EQUAL
        ratio = peer_time / ours_time
        if equal:
            ratios.append(ratio)
        fine = TwoPhasePeer(tau, t_final, REFERENCE_N)
        w0 = fine.guess(paper.theta0, paper.switch_times[0])
        runs = [fine.solve(w0) for _ in range(PEER_REPEAT)]
        fine_value = resimulated(tau, t_final, runs[-1][0], runs[-1][1])
        fine_time = statistics.median(r[3] for r in runs)
        reference_ratios.append(fine_time / ours_time)
        print(
            f"| {tau:g} | {t_final / 60:.0f} | {ours:.6e} | {ours_time * 1e3:.2f} | {n} | "
            f"{value:.6e} | "
            f"{value / ours - 1.0:+.1e} | {peer_time * 1e3:.1f} | {status} | "
            f"{ratio:.1f}x{'' if equal else ' (not equal)'} | {fine_time * 1e3:.1f} | "
            f"{fine_value / ours - 1.0:+.1e} "
            f"| {fine_time / ours_time:.1f}x |",
            flush=True,
        )
    print(
        f"\nours: median {statistics.median(ours_times) * 1e3:.2f} ms per plan over {len(cases)} "
        "cases; "
        f"peer time / ours at equal Delta E (within {EQUAL:g}): "
        + (
            f"median {statistics.median(ratios):.1f}x, min {min(ratios):.1f}x over {len(ratios)} "
            "cases"
            if ratios
            else "no case reached equal Delta E"
        )
        + f"; at N = {REFERENCE_N} per phase: median {statistics.median(reference_ratios):.1f}x, "
        f"min {min(reference_ratios):.1f}x"
    )


if __name__ == "__main__":
    main()
