"""Peer solver: the lofting problem by direct collocation with CasADi + IPOPT.

This is what a user without tether_planner would write: a general transcription of
the optimal-control problem with no assumed arc structure.

* Dynamics: Eq. 3 of the paper (full Hill equations, gravity gradient kept on every
  arc) with the tether acceleration tau(t) in [0, tau_max] a free control. The
  paper's arc models switch the drift between free (Eq. 7) and tension (Eq. 11) arcs,
  which has no meaning for a continuous tau, so the peer solves Eq. 3 and our plans
  are compared with it after re-evaluation under Eq. 3 (``evaluate`` with ``model='hill'``).
* The direction r/|r| is smoothed as r = sqrt(rho^2 + eta^2 + eps^2), eps = EPS_SMOOTH,
  because the payload starts at the orbiter (r = 0).
* Ejection angle theta0 free, speed fixed: rho_dot(0) = -v0 sin theta0,
  eta_dot(0) = -v0 cos theta0 (Eq. 23); T_f fixed; maximise Delta E of Eq. 25.
* Transcription: separated Hermite-Simpson on N uniform intervals (states and the
  control at the nodes and the interval midpoints), solved by IPOPT with exact
  Hessians from CasADi's algorithmic differentiation and MUMPS.

Usage (one case):  .venv/bin/python bench/peer_collocation.py --v0 10 --tau 2 --tf 3600 --n 100
Needs the optional dependency casadi (``make bench`` installs it into the venv).
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

from tether_planner.hill_model import hill_rhs, integrate_plan
from tether_planner.orbit import ReferenceOrbit, delta_e
from tether_planner.problem import LoftingProblem, Plan
from tether_planner.trajectory import ejection_state

EPS_SMOOTH = 1.0
"""Smoothing length of the tether direction, r = sqrt(rho^2 + eta^2 + eps^2) (m)."""
IPOPT_TOL = 1e-8
"""IPOPT's relative convergence tolerance (scaled NLP)."""
IPOPT_MAX_ITER = 3000
HIGH, LOW = 0.95, 0.05
"""Control samples with tau >= HIGH tau_max count as full tension, <= LOW tau_max as free."""


@dataclass(frozen=True)
class PeerResult:
    """One collocation solve.

    Attributes
    ----------
    delta_e : float
        Delta E (Eq. 25) of the collocated final state (J/kg).
    theta0 : float
        Ejection angle (rad), wrapped to (-pi, pi].
    solve_time : float
        Wall time of the IPOPT call alone (s); building the NLP is ``build_time``.
    build_time : float
        Wall time to build the symbolic NLP and the IPOPT instance (s).
    iterations : int
        IPOPT iterations.
    status : str
        IPOPT's return status.
    times : ndarray
        Sample times of the control and the state, nodes and midpoints in order (s).
    tau : ndarray
        Tether acceleration at ``times`` (m/s^2).
    states : ndarray, shape (len(times), 4)
        [rho, eta, rho_dot, eta_dot] at ``times`` (m, m/s).
    max_tether_length : float
        Largest separation r over the samples (m).
    max_reel_in_speed : float
        Largest reel-in speed -r_dot over the samples with tau > LOW tau_max (m/s).
    structure : str
        Control sequence as runs of 'F' (free), 'T' (full tension), 'I' (intermediate).
    intermediate_fraction : float
        Fraction of T_f spent at intermediate tension (dimensionless).
    """

    delta_e: float
    theta0: float
    solve_time: float
    build_time: float
    iterations: int
    status: str
    times: np.ndarray
    tau: np.ndarray
    states: np.ndarray
    max_tether_length: float
    max_reel_in_speed: float
    structure: str
    intermediate_fraction: float

    @property
    def tension_arcs(self) -> int:
        """Number of runs of full tension."""
        return self.structure.count("T")


def scales(v0: float, tau_max: float, t_final: float):
    """Position (m), velocity (m/s) scales.

    The free drift v0 T_f and the speed it gives under tau.
    """
    length = max(v0 * t_final, 1.0)
    return length, max(math.sqrt(tau_max * length), v0)


def hill_casadi(x, tau, omega):
    """Eq. 3 as a CasADi expression: d/dt of the physical state x = [rho, eta, rho_dot, eta_dot].

    The tether direction is smoothed, r = sqrt(rho^2 + eta^2 + EPS_SMOOTH^2), so the
    expression is defined at the orbiter (r = 0); tau is the tether acceleration (m/s^2).
    """
    r = ca.sqrt(x[0] ** 2 + x[1] ** 2 + EPS_SMOOTH**2)
    return ca.vertcat(
        x[2],
        x[3],
        2 * omega * x[3] + 3 * omega**2 * x[0] - tau * x[0] / r,
        -2 * omega * x[2] - tau * x[1] / r,
    )


def hermite_simpson_defects(X, XM, F_start, FM, F_end, h):
    """Separated Hermite-Simpson defects of a phase: two column-stacked vectors (0 if collocated).

    X: states at the n + 1 nodes (columns); XM: at the n interval midpoints; F_start, FM,
    F_end: the state derivatives at each interval's start, midpoint and end (n columns each;
    F_start[:, i + 1] differs from F_end[:, i] when the control jumps at node i + 1);
    h: the interval length in the phase's independent variable.
    """
    return [
        ca.vec(XM - 0.5 * (X[:, :-1] + X[:, 1:]) - h / 8 * (F_start - F_end)),
        ca.vec(X[:, 1:] - X[:, :-1] - h / 6 * (F_start + 4 * FM + F_end)),
    ]


class CollocationPeer:
    """The NLP for one (v0, tau_max, t_final, N); build once, solve from several guesses.

    Parameters
    ----------
    v0 : float
        Ejection speed (m/s).
    tau_max : float
        Largest tether acceleration (m/s^2).
    t_final : float
        Release time (s).
    n_intervals : int
        Number N of uniform collocation intervals.
    orbit_period : float
        Reference orbit period (s).
    max_tether_length : float
        Upper bound on r at every node and midpoint (m); 0 = unbounded. Used to
        compare with our plans like with like (same tether length).
    """

    def __init__(
        self,
        v0: float,
        tau_max: float,
        t_final: float,
        n_intervals: int,
        orbit_period: float = 5400.0,
        max_tether_length: float = 0.0,
    ):
        t0 = time.perf_counter()
        self.v0, self.tau_max, self.t_final, self.n = (
            float(v0),
            float(tau_max),
            float(t_final),
            int(n_intervals),
        )
        self.orbit_period = float(orbit_period)
        self.orbit = ReferenceOrbit.from_period(orbit_period)
        om = self.orbit.omega
        self.length, self.speed = scales(v0, tau_max, t_final)
        scale = ca.DM([self.length, self.length, self.speed, self.speed])

        xs, u = ca.SX.sym("x", 4), ca.SX.sym("u")
        xdot = hill_casadi(xs * scale, u * self.tau_max, om)
        f = ca.Function("f", [xs, u], [self.t_final * xdot / scale])  # d(scaled x)/d(t/T_f)

        n, h = self.n, 1.0 / self.n
        theta0 = ca.SX.sym("theta0")
        X, XM = ca.SX.sym("X", 4, n + 1), ca.SX.sym("XM", 4, n)
        U, UM = ca.SX.sym("U", 1, n + 1), ca.SX.sym("UM", 1, n)
        fmap = f.map(n + 1)
        fmid = f.map(n)
        F, FM = fmap(X, U), fmid(XM, UM)
        x_start = ca.vertcat(
            0, 0, -v0 * ca.sin(theta0) / self.speed, -v0 * ca.cos(theta0) / self.speed
        )
        g = [X[:, 0] - x_start, *hermite_simpson_defects(X, XM, F[:, :-1], FM, F[:, 1:], h)]
        if max_tether_length > 0:
            allowed = (max_tether_length / self.length) ** 2
            g.append(ca.vec(ca.sum1(ca.horzcat(X, XM)[:2, :] ** 2) - allowed))
        xf = X[:, -1] * scale
        rho, eta, rd, ed = xf[0], xf[1], xf[2], xf[3]
        w_rad, w_tan = rd - om * eta, ed + om * rho  # Eq. 25, as tether_planner.orbit.delta_e
        mu, r0 = self.orbit.mu, self.orbit.radius
        de = (
            0.5 * w_rad**2
            + self.orbit.speed * w_tan
            + 0.5 * w_tan**2
            + mu * rho / r0**2
            - mu * rho**2 / r0**3
        )
        self.energy_scale = self.orbit.speed * self.speed
        w = ca.vertcat(theta0, ca.vec(X), ca.vec(XM), ca.vec(U), ca.vec(UM))
        self._n_x = 4 * (n + 1)
        self._n_xm = 4 * n
        nlp = {"x": w, "f": -de / self.energy_scale, "g": ca.vertcat(*g)}
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": IPOPT_TOL,
            "ipopt.max_iter": IPOPT_MAX_ITER,
        }
        self.solver = ca.nlpsol("peer", "ipopt", nlp, opts)
        n_w = w.size1()
        self.lbw = -np.inf * np.ones(n_w)
        self.ubw = np.inf * np.ones(n_w)
        first_u = 1 + self._n_x + self._n_xm
        self.lbw[first_u:] = 0.0
        self.ubw[first_u:] = 1.0
        n_eq = 4 * (2 * n + 1)
        n_g = ca.vertcat(*g).size1()
        self.lbg, self.ubg = np.zeros(n_g), np.zeros(n_g)
        self.lbg[n_eq:] = -np.inf
        self.build_time = time.perf_counter() - t0

    @property
    def node_times(self) -> np.ndarray:
        """Node times (s), shape (N + 1,)."""
        return np.linspace(0.0, self.t_final, self.n + 1)

    @property
    def mid_times(self) -> np.ndarray:
        """Interval midpoint times (s), shape (N,)."""
        t = self.node_times
        return 0.5 * (t[:-1] + t[1:])

    def guess(self, theta0: float, switch_times) -> np.ndarray:
        """Initial guess: the bang-bang plan (theta0, switch_times) simulated under Eq. 3."""
        arcs, _, solutions = integrate_plan(
            Plan(theta0, switch_times),
            LoftingProblem(
                v0=self.v0,
                tau_max=self.tau_max,
                t_final=self.t_final,
                orbit_period=self.orbit_period,
            ),
            model="hill",
            rtol=1e-8,
            atol=1e-6,
        )
        scale = np.array([self.length, self.length, self.speed, self.speed])

        def sample(times):
            states, controls = np.empty((times.size, 4)), np.empty(times.size)
            for i, t in enumerate(times):
                k = next(j for j, a in enumerate(arcs) if t <= a.t_end or j == len(arcs) - 1)
                states[i] = np.asarray(solutions[k](t)).reshape(4)
                controls[i] = 1.0 if arcs[k].tension else 0.0
            return states / scale, controls

        xn, un = sample(self.node_times)
        xm, um = sample(self.mid_times)
        return np.concatenate([[theta0], xn.T.ravel(order="F"), xm.T.ravel(order="F"), un, um])

    def solve(self, w0: np.ndarray) -> PeerResult:
        """Solve the NLP from the initial guess ``w0`` (from :meth:`guess`)."""
        t0 = time.perf_counter()
        sol = self.solver(x0=w0, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg, ubg=self.ubg)
        elapsed = time.perf_counter() - t0
        stats = self.solver.stats()
        w = np.asarray(sol["x"]).ravel()
        n = self.n
        scale = np.array([self.length, self.length, self.speed, self.speed])
        xn = w[1 : 1 + self._n_x].reshape(n + 1, 4) * scale
        xm = w[1 + self._n_x : 1 + self._n_x + self._n_xm].reshape(n, 4) * scale
        un = w[1 + self._n_x + self._n_xm : 2 + self._n_x + self._n_xm + n]
        um = w[2 + self._n_x + self._n_xm + n :]
        times = np.empty(2 * n + 1)
        times[0::2], times[1::2] = self.node_times, self.mid_times
        states = np.empty((2 * n + 1, 4))
        states[0::2], states[1::2] = xn, xm
        u = np.empty(2 * n + 1)
        u[0::2], u[1::2] = un, um
        r = np.sqrt(states[:, 0] ** 2 + states[:, 1] ** 2 + EPS_SMOOTH**2)
        r_dot = (states[:, 0] * states[:, 2] + states[:, 1] * states[:, 3]) / r
        pulling = u > LOW
        # The sample at t = 0 is dropped: at r = 0 the tension has no effect.
        structure, inter = control_structure(u[1:], self.t_final / (2 * n))
        return PeerResult(
            delta_e=float(delta_e(xn[-1], self.orbit)),
            theta0=float(math.atan2(math.sin(w[0]), math.cos(w[0]))),
            solve_time=elapsed,
            build_time=self.build_time,
            iterations=int(stats.get("iter_count", -1)),
            status=str(stats.get("return_status", "?")),
            times=times,
            tau=u * self.tau_max,
            states=states,
            max_tether_length=float(r.max()),
            max_reel_in_speed=float(max(0.0, (-r_dot[pulling]).max())) if pulling.any() else 0.0,
            structure=structure,
            intermediate_fraction=inter / self.t_final,
        )


def hs_control(times: np.ndarray, tau: np.ndarray, t: float) -> float:
    """The Hermite-Simpson control at time t (s).

    The quadratic through node, midpoint, node of its interval.
    """
    k = min(int(np.searchsorted(times[0::2], t, side="right")) - 1, (times.size - 1) // 2 - 1)
    k = max(k, 0)
    t0, t1 = times[2 * k], times[2 * k + 2]
    s = (t - t0) / (t1 - t0)
    a, m, b = tau[2 * k], tau[2 * k + 1], tau[2 * k + 2]
    return float(a * (2 * s - 1) * (s - 1) + 4 * m * s * (1 - s) + b * s * (2 * s - 1))


def resimulate(peer: CollocationPeer, result: PeerResult) -> float:
    """Delta E (J/kg) of the peer's control, integrated exactly (DOP853, rtol 1e-10) under Eq. 3.

    The control between samples is the quadratic Hermite-Simpson assumes. The gap
    to ``result.delta_e`` is the transcription's discretization error as seen by
    an exact simulation of the control it returns (no smoothing: Eq. 3 as is).
    """
    omega = peer.orbit.omega
    times, tau = result.times, np.clip(result.tau, 0.0, peer.tau_max)
    x0 = ejection_state(peer.v0, result.theta0)
    sol = solve_ivp(
        lambda t, x: hill_rhs(x, hs_control(times, tau, t), omega),
        (0.0, peer.t_final),
        x0,
        method="DOP853",
        rtol=1e-10,
        atol=1e-8,
        max_step=float(times[1] - times[0]),
    )
    return float(delta_e(sol.y[:, -1], peer.orbit))


def control_structure(u: np.ndarray, dt: float):
    """Runs of free ('F'), full-tension ('T') and intermediate ('I') samples of u = tau/tau_max.

    An isolated intermediate sample between a free and a tension run is the switch
    falling inside a collocation interval, not an intermediate-tension arc, and is
    dropped from the sequence (but counted in the returned intermediate time).

    Returns
    -------
    structure : str
        e.g. 'FT' for one free arc then one full-tension arc.
    intermediate_time : float
        Time at intermediate tension, ``dt`` per sample (s).
    """
    labels = np.where(u >= HIGH, "T", np.where(u <= LOW, "F", "I"))
    runs = []
    for lab in labels:
        if runs and runs[-1][0] == lab:
            runs[-1][1] += 1
        else:
            runs.append([lab, 1])
    kept = [
        lab
        for i, (lab, count) in enumerate(runs)
        if not (
            lab == "I"
            and count <= 2
            and 0 < i < len(runs) - 1
            and runs[i - 1][0] != runs[i + 1][0]
        )
    ]
    merged = "".join(lab for i, lab in enumerate(kept) if i == 0 or lab != kept[i - 1])
    return merged, float(np.count_nonzero(labels == "I") * dt)


def cold_guess(peer: CollocationPeer) -> np.ndarray:
    """The Eq. 29 start: theta0 = 0 and the gravity-free switching time."""
    t_f = peer.t_final
    t_sw = min(max(t_f - math.sqrt(2.0 * peer.v0 * t_f / peer.tau_max), 0.05 * t_f), 0.98 * t_f)
    return peer.guess(0.0, [t_sw])


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--v0", type=float, default=10.0, help="ejection speed (m/s)")
    parser.add_argument("--tau", type=float, default=2.0, help="tau_max (m/s^2)")
    parser.add_argument("--tf", type=float, default=3600.0, help="release time T_f (s)")
    parser.add_argument("--n", type=int, default=100, help="collocation intervals")
    parser.add_argument(
        "--max-length", type=float, default=0.0, help="tether length bound (m); 0 = none"
    )
    args = parser.parse_args()
    peer = CollocationPeer(args.v0, args.tau, args.tf, args.n, max_tether_length=args.max_length)
    res = peer.solve(cold_guess(peer))
    print(
        f"Delta E {res.delta_e:.6e} J/kg, theta0 {res.theta0:.4f} rad, {res.status}, "
        f"{res.iterations} it, "
        f"solve {res.solve_time:.3f} s (build {res.build_time:.3f} s), structure {res.structure}, "
        f"intermediate {100 * res.intermediate_fraction:.1f}% of T_f, max r "
        f"{res.max_tether_length:.4g} m, "
        f"max reel-in {res.max_reel_in_speed:.4g} m/s; control re-simulated under Eq. 3: "
        f"Delta E {resimulate(peer, res):.6e} J/kg"
    )


if __name__ == "__main__":
    main()
