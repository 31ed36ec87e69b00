"""Constrained free-control peer.

Multistart collocation under tether-length and keep-out path constraints.

The independent reference of issue 12, deliverable 6 (and the global check its tests
need): the best Delta E a general optimal-control transcription, knowing nothing of arc
structures, finds for the lofting problem with a tether-length limit and a keep-out sphere.

Problem.  **Every number this script writes is under the Hill model (Eq. 3, gravity
gradient kept on every arc)**, the truth model:

* tau(t) in [0, tau_max] free, piecewise constant on every collocation interval after
  t_exit (no bang-bang assumption); tau = 0 before t_exit, while the payload leaves the
  keep-out sphere (the paper: deployment must begin with a free arc; tension near r = 0,
  where its direction is undefined, only pulls the payload back, and a free tau there let
  the collocation exploit its own error: a 10-s interval from r = 0 cannot resolve it);
* theta0 free, ejection speed v0 fixed (Eq. 23); release at the fixed T_f; maximise
  Delta E of Eq. 25 (``tether_planner.orbit.delta_e``);
* tether limit r(t) <= L at every node and interval midpoint (L = inf: unlimited);
* keep-out r(t) >= R_keep at every node and midpoint with t >= t_exit = 2 R_keep / v0
  (the payload leaves the sphere first; 20 s for the defaults R_keep = 100 m, v0 = 10 m/s).

No paper-model variant.  The paper's model (Eq. 7 on free arcs, Eq. 11 with the gravity
gradient dropped on tension arcs) switches the drift on whether tau > 0.  With tau free
that switch is itself a control: an arbitrarily small tension turns the gravity gradient
off at no cost, the reachable set is not closed and its relaxation (a mode fraction
s in [0, 1] with tau in [0, s tau_max]) contains "no gravity gradient, no tension", which
no tether can fly.  So a free-control paper model is not a meaningful problem, and the
comparison with the planner is made under the Hill model (``--model hill`` on its side).

Transcription: separated Hermite-Simpson in two phases (pieces from peer_collocation.py).

1. exit phase, t in [0, t_exit]: N_EXIT uniform intervals, tau = 0;
2. main phase, t in [t_exit, T_f], uniform in a Sundman-type variable sigma in [0, 1]:
   dt/dsigma = K / rate(x, u) with rate = Omega + |v| / r_s + u sqrt(tau_max / r_s),
   r_s = sqrt(r^2 + R_keep^2), |v| = sqrt(rho_dot^2 + eta_dot^2 + 1 m^2/s^2); K free (the
   number of local time units in the phase), time a state with t(1) = T_f.  The grid
   therefore puts its intervals where the motion is fast: a close pass of the orbiter at
   a few hundred m/s lasts a fraction of a second of a 90-min plan, and a uniform time
   grid (peer_collocation.py) cannot resolve it; its re-simulated Delta E shows that.

Multistart: STARTS starts per cell (the Eq. 29 single arc, random bang-bang plans with 1-3
tension arcs, random tension profiles) on a coarse grid, the REFINE best refined on a fine
grid; every converged control is re-simulated and the best feasible re-simulation is the
result.  Each interval's tension is constant, so an exact re-simulation of the returned control
(DOP853, rtol 1e-10, piecewise constant tau between the node times, Eq. 3 without
smoothing) is the honest value; that is what the CSV reports beside the collocated one.

Usage:
  .venv/bin/python bench/peer_constrained.py            # the grid (~15 min on 2 cores), then
  --report .venv/bin/python bench/peer_constrained.py --cell 5 90 100000   # one cell (tau_max, T_f
  min, L m or inf) .venv/bin/python bench/peer_constrained.py --report   #
  bench/peer_constrained.md and the PNGs from the CSVs
Needs casadi (bench-only dependency: ``make bench`` installs it).
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parent))

from peer_collocation import (
    HIGH,
    IPOPT_TOL,
    LOW,
    control_structure,
    hermite_simpson_defects,
    hill_casadi,
    scales,
)

from tether_planner.hill_model import hill_rhs
from tether_planner.orbit import ReferenceOrbit, delta_e
from tether_planner.trajectory import ejection_state

MODEL = "hill (Eq. 3)"
"""The model of every Delta E, length and separation this script reports."""
KEEP_OUT = 100.0
"""Default keep-out radius R_keep (m)."""
N_EXIT = 2
"""Uniform intervals of the exit phase [0, t_exit]."""
N_COARSE, N_FINE = 60, 200
"""Main-phase intervals (uniform in sigma) of the multistart and of the refinement; see ``--n``."""
STARTS = 14
"""Starts per grid cell; see ``--starts``."""
REFINE = 3
"""The best few converged coarse solutions, refined on the fine grid and re-simulated.

The best one wins."""
IPOPT_MAX_ITER = 600
MAX_WALL_S = {"coarse": 4.0, "fine": 10.0}
"""Per-solve caps (with IPOPT_MAX_ITER).

A start that has not converged by then rarely does (starts CSV)."""
MU_STRATEGY = "monotone"
LENGTH_SLACK, KEEP_OUT_SLACK = 1e-3, 1e-2
"""Relative violations of r <= L and r >= R_keep of a re-simulation still counted feasible."""
AT_LIMIT = 1e-3
"""An intermediate-tension stretch 'holds r = L' when r >= (1 - AT_LIMIT) L at all its samples."""
UNITS_PER_INTERVAL = {"coarse": 1.0, "fine": 0.5}
"""Upper bound on K / N, the local time units (integral of local_rate dt) per main-phase interval.
The mesh moves with the solution; unbounded, the optimizer could stretch K (more and more close
passes, each interval spanning more units) until Hermite-Simpson is wrong there and exploit the
error (collocated Delta E far above the re-simulated one).  At 0.5 units per interval the
re-simulations matched the collocation to ~1e-5 in the trials; the coarse stage is a screen.  A
result
with K at the bound is flagged (``units_at_bound``): the bound, not the problem, may limit it."""
CONVERGED = ("Solve_Succeeded", "Solved_To_Acceptable_Level")
GRID_TAU = (2.0, 5.0, 10.0)
GRID_T_FINAL_MIN = (30, 60, 90)
GRID_LENGTH = (20e3, 100e3, math.inf)
BENCH = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Cell:
    """One problem of the grid (SI units); max_tether_length = inf for an unlimited tether."""

    tau_max: float
    t_final: float
    max_tether_length: float = math.inf
    v0: float = 10.0
    orbit_period: float = 5400.0
    keep_out: float = KEEP_OUT

    @property
    def t_exit(self) -> float:
        """Time from which the keep-out is enforced, 2 R_keep / v0 (s)."""
        return 2.0 * self.keep_out / self.v0

    @property
    def label(self) -> str:
        length = (
            "unlimited"
            if math.isinf(self.max_tether_length)
            else f"{self.max_tether_length / 1e3:g} km"
        )
        return f"tau={self.tau_max:g} T_f={self.t_final / 60:g}min L={length}"


@dataclass(frozen=True)
class Seed:
    """A start: ejection angle and a piecewise-constant u = tau / tau_max.

    u[i] on [breaks[i], breaks[i+1]].
    """

    kind: str
    theta0: float
    breaks: np.ndarray
    u: np.ndarray

    def control(self, t):
        """U at time(s) t."""
        k = np.clip(np.searchsorted(self.breaks, t, side="right") - 1, 0, self.u.size - 1)
        return self.u[k]


@dataclass
class Collocated:
    """One IPOPT solve: the control and the collocated trajectory (node and midpoint samples)."""

    status: str
    iterations: int
    solve_time: float
    delta_e: float
    theta0: float
    node_times: np.ndarray
    """Interval boundaries (s), both phases, shape (n + 1,)."""
    u: np.ndarray
    """u = tau / tau_max on each interval, shape (n,)."""
    nodes: np.ndarray
    """States at node_times, shape (n + 1, 4)."""
    mids: np.ndarray
    """States at the interval midpoints, (n, 4).

Midpoint in time for the exit phase, in sigma for the main one.
"""
    mid_times: np.ndarray
    units: float
    """K, the local time units of the main phase."""

    @property
    def converged(self) -> bool:
        return self.status in CONVERGED


@dataclass
class Resimulated:
    """The exact simulation of a piecewise-constant control under Eq. 3."""

    delta_e: float
    max_r: float
    min_r_after_exit: float
    times: np.ndarray = field(repr=False)
    r: np.ndarray = field(repr=False)


def local_rate(rho, eta, rho_dot, eta_dot, u, tau_max, omega, keep_out, sqrt):
    """1/s: how fast the motion is, Omega + |v| / r_s + u sqrt(tau_max / r_s).

    numpy or CasADi (``sqrt``).
    """
    r_s = sqrt(rho**2 + eta**2 + keep_out**2)
    speed = sqrt(rho_dot**2 + eta_dot**2 + 1.0)
    return omega + speed / r_s + u * sqrt(tau_max / r_s)


class Layout:
    """Named blocks of CasADi symbols stacked (column-major) into one decision vector."""

    def __init__(self):
        self._blocks, self._size, self._syms = {}, 0, []

    def add(self, name: str, rows: int, cols: int = 1):
        sym = ca.SX.sym(name, rows, cols)
        self._blocks[name] = (self._size, rows, cols)
        self._size += rows * cols
        self._syms.append(sym)
        return sym

    @property
    def vector(self):
        return ca.vertcat(*(ca.vec(s) for s in self._syms))

    @property
    def size(self) -> int:
        return self._size

    def slice(self, name: str) -> slice:
        start, rows, cols = self._blocks[name]
        return slice(start, start + rows * cols)

    def get(self, w: np.ndarray, name: str) -> np.ndarray:
        """Block ``name`` of the numeric vector w, shape (cols, rows).

        One row per node or interval.
        """
        _, rows, cols = self._blocks[name]
        return np.asarray(w[self.slice(name)]).reshape(cols, rows)

    def put(self, w: np.ndarray, name: str, values) -> None:
        """Write (cols, rows)-shaped values into block ``name`` of w."""
        w[self.slice(name)] = np.asarray(values, dtype=float).ravel()


class ConstrainedPeer:
    """The NLP of one Cell, built once, solved from many starts."""

    def __init__(
        self,
        cell: Cell,
        n_main: int = N_FINE,
        units_per_interval: float = UNITS_PER_INTERVAL["fine"],
        max_wall_s: float = 10.0,
        n_exit: int = N_EXIT,
    ):
        t0 = time.perf_counter()
        self.cell, self.n_main, self.n_exit = cell, int(n_main), int(n_exit)
        self.max_units = units_per_interval * self.n_main
        self.orbit = ReferenceOrbit.from_period(cell.orbit_period)
        om, tau_max, t_f, keep = self.orbit.omega, cell.tau_max, cell.t_final, cell.keep_out
        self.length, self.speed = scales(cell.v0, tau_max, t_f)
        self.scale = np.array([self.length, self.length, self.speed, self.speed])
        sc = ca.DM(self.scale)

        xt, u, k = (
            ca.SX.sym("xt", 5),
            ca.SX.sym("u"),
            ca.SX.sym("K"),
        )  # xt: scaled state, then t / T_f
        x = xt[:4] * sc
        xdot = hill_casadi(x, u * tau_max, om) / sc  # d(scaled state)/dt
        f_exit = ca.Function("f_exit", [xt[:4], u], [cell.t_exit * xdot])
        dt_dsigma = k / local_rate(x[0], x[1], x[2], x[3], u, tau_max, om, keep, ca.sqrt)
        f_main = ca.Function("f_main", [xt, u, k], [ca.vertcat(dt_dsigma * xdot, dt_dsigma / t_f)])

        lay = self.layout = Layout()
        theta0, k_var = lay.add("theta0", 1), lay.add("K", 1)
        ne, nm = self.n_exit, self.n_main
        X1, XM1, U1 = lay.add("X1", 4, ne + 1), lay.add("XM1", 4, ne), lay.add("U1", 1, ne)
        X2, XM2, U2 = lay.add("X2", 5, nm + 1), lay.add("XM2", 5, nm), lay.add("U2", 1, nm)
        w = lay.vector

        F1_start = ca.horzcat(*[f_exit(X1[:, i], U1[i]) for i in range(ne)])
        F1_end = ca.horzcat(*[f_exit(X1[:, i + 1], U1[i]) for i in range(ne)])
        FM1 = ca.horzcat(*[f_exit(XM1[:, i], U1[i]) for i in range(ne)])
        F2_start = ca.horzcat(*[f_main(X2[:, i], U2[i], k_var) for i in range(nm)])
        F2_end = ca.horzcat(*[f_main(X2[:, i + 1], U2[i], k_var) for i in range(nm)])
        FM2 = ca.horzcat(*[f_main(XM2[:, i], U2[i], k_var) for i in range(nm)])

        x_start = ca.vertcat(
            0, 0, -cell.v0 * ca.sin(theta0) / self.speed, -cell.v0 * ca.cos(theta0) / self.speed
        )
        eq = [
            X1[:, 0] - x_start,
            *hermite_simpson_defects(X1, XM1, F1_start, FM1, F1_end, 1.0 / ne),
            X2[:4, 0] - X1[:, ne],
            X2[4, 0] - cell.t_exit / t_f,
            X2[4, nm] - 1.0,
            *hermite_simpson_defects(X2, XM2, F2_start, FM2, F2_end, 1.0 / nm),
        ]
        eq = ca.vertcat(*eq)
        g, lbg, ubg = [eq], [np.zeros(eq.size1())], [np.zeros(eq.size1())]

        def r2(block):  # r^2 (m^2) of every column of a scaled-state block
            return (block[0, :] ** 2 + block[1, :] ** 2) * self.length**2

        if math.isfinite(cell.max_tether_length):
            tether = (
                ca.vec(ca.horzcat(r2(X1), r2(XM1), r2(X2), r2(XM2))) / cell.max_tether_length**2
            )
            g.append(tether)
            lbg.append(np.full(tether.size1(), -np.inf))
            ubg.append(np.ones(tether.size1()))
        keep_out = ca.vec(ca.horzcat(r2(X2), r2(XM2))) / keep**2
        g.append(keep_out)
        lbg.append(np.ones(keep_out.size1()))
        ubg.append(np.full(keep_out.size1(), np.inf))

        xf = X2[:4, nm] * sc
        de = self._delta_e_expr(xf)
        self.energy_scale = self.orbit.speed * self.speed
        nlp = {"x": w, "f": -de / self.energy_scale, "g": ca.vertcat(*g)}
        opts = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": IPOPT_TOL,
            "ipopt.max_iter": IPOPT_MAX_ITER,
            "ipopt.mu_strategy": MU_STRATEGY,
            "ipopt.max_wall_time": max_wall_s,
        }
        self.solver = ca.nlpsol("peer_constrained", "ipopt", nlp, opts)
        self.lbg, self.ubg = np.concatenate(lbg), np.concatenate(ubg)
        self.lbw, self.ubw = np.full(lay.size, -np.inf), np.full(lay.size, np.inf)
        self.lbw[lay.slice("U1")], self.ubw[lay.slice("U1")] = 0.0, 0.0  # no tension before t_exit
        self.lbw[lay.slice("U2")], self.ubw[lay.slice("U2")] = 0.0, 1.0
        self.lbw[lay.slice("K")], self.ubw[lay.slice("K")] = 1e-2, self.max_units
        self.build_time = time.perf_counter() - t0

    def _delta_e_expr(self, xf):
        """Eq. 25 as a CasADi expression (as tether_planner.orbit.delta_e)."""
        om, mu, r0 = self.orbit.omega, self.orbit.mu, self.orbit.radius
        w_rad, w_tan = xf[2] - om * xf[1], xf[3] + om * xf[0]
        return (
            0.5 * w_rad**2
            + self.orbit.speed * w_tan
            + 0.5 * w_tan**2
            + mu * xf[0] / r0**2
            - mu * xf[0] ** 2 / r0**3
        )

    def rate(self, states, u):
        """local_rate of physical states (n, 4) with controls (n,) (1/s)."""
        s = np.asarray(states)
        return local_rate(
            s[:, 0],
            s[:, 1],
            s[:, 2],
            s[:, 3],
            u,
            self.cell.tau_max,
            self.orbit.omega,
            self.cell.keep_out,
            np.sqrt,
        )

    def initial_guess(self, seed: Seed) -> np.ndarray:
        """The decision vector of ``seed`` flown under Eq. 3: states on the sigma grid it sets."""
        cell, lay = self.cell, self.layout
        pieces = simulate(
            cell, seed.theta0, seed.breaks, seed.u, self.orbit.omega, rtol=1e-7, atol=1e-5
        )
        t_main = np.union1d(
            np.linspace(cell.t_exit, cell.t_final, 4001), np.concatenate([p[2] for p in pieces])
        )
        t_main = t_main[(t_main >= cell.t_exit) & (t_main <= cell.t_final)]
        x_main = evaluate_pieces(pieces, t_main)
        rate = self.rate(x_main, seed.control(t_main))
        units = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t_main))])
        k_total = units[-1]
        sigma_nodes = np.linspace(0.0, 1.0, self.n_main + 1)
        t_nodes = np.interp(sigma_nodes * k_total, units, t_main)
        t_mids = np.interp(0.5 * (sigma_nodes[1:] + sigma_nodes[:-1]) * k_total, units, t_main)
        t_exit_nodes = np.linspace(0.0, cell.t_exit, self.n_exit + 1)
        t_exit_mids = 0.5 * (t_exit_nodes[1:] + t_exit_nodes[:-1])

        w = np.zeros(lay.size)
        lay.put(w, "theta0", seed.theta0)
        lay.put(w, "K", min(k_total, self.ubw[lay.slice("K")][0]))
        lay.put(w, "X1", evaluate_pieces(pieces, t_exit_nodes) / self.scale)
        lay.put(w, "XM1", evaluate_pieces(pieces, t_exit_mids) / self.scale)
        lay.put(w, "U1", seed.control(t_exit_mids))
        for name, times in (("X2", t_nodes), ("XM2", t_mids)):
            lay.put(
                w,
                name,
                np.column_stack(
                    [evaluate_pieces(pieces, times) / self.scale, times / cell.t_final]
                ),
            )
        lay.put(w, "U2", seed.control(t_mids))
        return w

    def solve(self, w0: np.ndarray) -> Collocated:
        """One IPOPT solve from w0."""
        t0 = time.perf_counter()
        sol = self.solver(x0=w0, lbx=self.lbw, ubx=self.ubw, lbg=self.lbg, ubg=self.ubg)
        elapsed = time.perf_counter() - t0
        stats = self.solver.stats()
        w, lay, cell = np.asarray(sol["x"]).ravel(), self.layout, self.cell
        x1, xm1 = lay.get(w, "X1") * self.scale, lay.get(w, "XM1") * self.scale
        x2, xm2 = lay.get(w, "X2"), lay.get(w, "XM2")
        t_exit_nodes = np.linspace(0.0, cell.t_exit, self.n_exit + 1)
        node_times = np.concatenate([t_exit_nodes, x2[1:, 4] * cell.t_final])
        mid_times = np.concatenate(
            [0.5 * (t_exit_nodes[1:] + t_exit_nodes[:-1]), xm2[:, 4] * cell.t_final]
        )
        nodes = np.vstack([x1, x2[1:, :4] * self.scale])
        theta0 = float(lay.get(w, "theta0")[0, 0])
        return Collocated(
            status=str(stats.get("return_status", "?")),
            iterations=int(stats.get("iter_count", -1)),
            solve_time=elapsed,
            delta_e=float(delta_e(nodes[-1], self.orbit)),
            theta0=math.atan2(math.sin(theta0), math.cos(theta0)),
            node_times=node_times,
            u=np.concatenate([lay.get(w, "U1")[:, 0], lay.get(w, "U2")[:, 0]]),
            nodes=nodes,
            mids=np.vstack([xm1, xm2[:, :4] * self.scale]),
            mid_times=mid_times,
            units=float(lay.get(w, "K")[0, 0]),
        )


def simulate(cell: Cell, theta0: float, breaks, u, omega: float, rtol: float, atol: float):
    """Eq. 3 (exact, no smoothing) under tau = u[i] tau_max on [breaks[i], breaks[i+1]], by pieces.

    Returns a list of (t_start, t_end, step times, dense solution) per piece of positive length.
    """
    state, pieces = ejection_state(cell.v0, theta0), []
    for t_a, t_b, level in zip(breaks[:-1], breaks[1:], u, strict=False):
        if t_b <= t_a:
            continue
        tau = float(level) * cell.tau_max
        res = solve_ivp(
            lambda t, x, tau=tau: hill_rhs(x, tau, omega),
            (float(t_a), float(t_b)),
            state,
            method="DOP853",
            rtol=rtol,
            atol=atol,
            dense_output=True,
        )
        pieces.append((float(t_a), float(t_b), res.t, res.sol))
        state = res.y[:, -1]
    return pieces


def evaluate_pieces(pieces, times) -> np.ndarray:
    """States (len(times), 4) of a piecewise simulation at ``times`` (within its span)."""
    times = np.asarray(times, dtype=float)
    ends = np.array([p[1] for p in pieces])
    k = np.minimum(np.searchsorted(ends, times, side="left"), len(pieces) - 1)
    out = np.empty((times.size, 4))
    for i in np.unique(k):
        sel = k == i
        out[sel] = pieces[i][3](times[sel]).T
    return out


def resimulate(peer: ConstrainedPeer, result: Collocated) -> Resimulated:
    """DOP853 (rtol 1e-10) of the returned piecewise-constant tension.

    Delta E, max r, min r after t_exit.

    The separation is sampled at every step and at 8 points inside each step (dense output).
    """
    cell = peer.cell
    pieces = simulate(
        cell,
        result.theta0,
        result.node_times,
        np.clip(result.u, 0.0, 1.0),
        peer.orbit.omega,
        rtol=1e-10,
        atol=1e-8,
    )
    times = np.concatenate(
        [
            np.linspace(p[2][j], p[2][j + 1], 9, endpoint=False)
            for p in pieces
            for j in range(p[2].size - 1)
        ]
        + [[cell.t_final]]
    )
    states = evaluate_pieces(pieces, times)
    r = np.hypot(states[:, 0], states[:, 1])
    after = times >= cell.t_exit
    return Resimulated(
        delta_e=float(delta_e(pieces[-1][3](cell.t_final), peer.orbit)),
        max_r=float(r.max()),
        min_r_after_exit=float(r[after].min()),
        times=times,
        r=r,
    )


def feasible(cell: Cell, sim: Resimulated) -> bool:
    """The re-simulation keeps r <= L, r >= R_keep after exit (LENGTH_SLACK, KEEP_OUT_SLACK)."""
    return sim.max_r <= cell.max_tether_length * (
        1 + LENGTH_SLACK
    ) and sim.min_r_after_exit >= cell.keep_out * (1 - KEEP_OUT_SLACK)


def make_seeds(cell: Cell, count: int, rng: np.random.Generator) -> list:
    """``count`` starts: the Eq. 29 single arc, then bang-bang seeds and random profiles in turn.

    The bang-bang seeds have 1-3 tension arcs.

        Bang-bang seeds: theta0 uniform on (-pi, pi], 2N - 1 sorted uniform switching times in
        (t_exit, T_f), tension on the last arc.  Random profiles: theta0 uniform, a free coast of
        20-80 % of the time, then 2-5 pieces of Dirichlet-distributed lengths, each with u
        uniform on [0, 1] (without the coast IPOPT rarely converges from them).
    """
    t_f, t_exit = cell.t_final, cell.t_exit
    t_sw = min(max(t_f - math.sqrt(2.0 * cell.v0 * t_f / cell.tau_max), 0.05 * t_f), 0.98 * t_f)
    seeds = [Seed("eq29", 0.0, np.array([0.0, t_sw, t_f]), np.array([0.0, 1.0]))]
    while len(seeds) < count:
        theta0 = float(rng.uniform(-math.pi, math.pi))
        if len(seeds) % 2:
            arcs = int(rng.integers(1, 4))
            switches = np.sort(rng.uniform(t_exit, t_f, 2 * arcs - 1))
            seeds.append(
                Seed(
                    f"bang-bang {arcs}",
                    theta0,
                    np.concatenate([[0.0, t_exit], switches, [t_f]]),
                    np.concatenate([[0.0], np.arange(2 * arcs) % 2]).astype(float),
                )
            )
        else:
            coast = rng.uniform(0.2, 0.8) * (t_f - t_exit)
            pieces = int(rng.integers(2, 6))
            lengths = rng.dirichlet(np.ones(pieces)) * (t_f - t_exit - coast)
            breaks = np.concatenate([[0.0, t_exit + coast], t_exit + coast + np.cumsum(lengths)])
            seeds.append(
                Seed(
                    "random",
                    theta0,
                    breaks,
                    np.concatenate([[0.0], rng.uniform(0.0, 1.0, pieces)]),
                )
            )
    return seeds[:count]


def tension_stretches(cell: Cell, res: Collocated, omega: float) -> list:
    """Runs of intervals with intermediate tension (LOW < u < HIGH) of a solution, classified.

    kind: 'hold r = L' (r >= (1 - AT_LIMIT) L at all its samples), 'keep-out' (r <= 1.01 R_keep
    somewhere), 'switch' (one or two intervals between a free and a full-tension run: a
    bang-bang switch inside an interval) or 'other'.  hold_tau_m_s2 is the tension that keeps
    r constant at the stretch's samples, (|v|^2 + x . a_drift) / r under Eq. 3, to compare with
    tau (no reel-speed limit is part of this problem, so no stretch can be at one).
    """
    u, times = res.u, res.node_times
    label = np.where(u >= HIGH, "T", np.where(u <= LOW, "F", "I"))
    out, i = [], 0
    while i < u.size:
        if label[i] != "I":
            i += 1
            continue
        j = i
        while j + 1 < u.size and label[j + 1] == "I":
            j += 1
        samples = np.vstack([res.nodes[i : j + 2], res.mids[i : j + 1]])
        r = np.hypot(samples[:, 0], samples[:, 1])
        mids = res.mids[i : j + 1]
        r_mid = np.hypot(mids[:, 0], mids[:, 1])
        r_dot = (mids[:, 0] * mids[:, 2] + mids[:, 1] * mids[:, 3]) / r_mid
        drift = np.column_stack(
            [2 * omega * mids[:, 3] + 3 * omega**2 * mids[:, 0], -2 * omega * mids[:, 2]]
        )
        hold = (mids[:, 2] ** 2 + mids[:, 3] ** 2 + np.sum(mids[:, :2] * drift, axis=1)) / r_mid
        before = label[i - 1] if i > 0 else ""
        after = label[j + 1] if j + 1 < u.size else ""
        if (
            math.isfinite(cell.max_tether_length)
            and r.min() >= (1 - AT_LIMIT) * cell.max_tether_length
        ):
            kind = "hold r = L"
        elif r.min() <= 1.01 * cell.keep_out:
            kind = "keep-out"
        elif j - i <= 1 and {before, after} == {"F", "T"}:
            kind = "switch"
        else:
            kind = "other"
        tau = u[i : j + 1] * cell.tau_max
        out.append(
            {
                "t_start_s": times[i],
                "t_end_s": times[j + 1],
                "intervals": j - i + 1,
                "kind": kind,
                "tau_min_m_s2": tau.min(),
                "tau_max_m_s2": tau.max(),
                "hold_tau_min_m_s2": hold.min(),
                "hold_tau_max_m_s2": hold.max(),
                "r_min_m": r.min(),
                "r_max_m": r.max(),
                "max_abs_r_dot_m_s": np.abs(r_dot).max(),
            }
        )
        i = j + 1
    return out


def structure_summary(cell: Cell, res: Collocated, stretches: list) -> dict:
    """Fractions of T_f at full tension (u >= HIGH), free (u <= LOW), intermediate, and at r = L.

    The last is intermediate tension at r = L.
    """
    dt = np.diff(res.node_times)
    full, free = dt[res.u >= HIGH].sum(), dt[res.u <= LOW].sum()
    inter = cell.t_final - full - free
    held = sum(s["t_end_s"] - s["t_start_s"] for s in stretches if s["kind"] == "hold r = L")
    structure, _ = control_structure(res.u[1:], 0.0)
    r_nodes = np.hypot(res.nodes[:, 0], res.nodes[:, 1])
    r_dot = (res.nodes[:, 0] * res.nodes[:, 2] + res.nodes[:, 1] * res.nodes[:, 3]) / np.maximum(
        r_nodes, 1e-9
    )
    return {
        "frac_full_tension": full / cell.t_final,
        "frac_free": free / cell.t_final,
        "frac_intermediate": inter / cell.t_final,
        "frac_intermediate_at_L": held / cell.t_final,
        "structure": structure,
        "max_reel_in_m_s": float(max(0.0, (-r_dot).max())),
    }


def run_cell(cell: Cell, n_coarse: int, n_fine: int, starts: int, seed: int) -> dict:
    """Multistart on one cell.

    Coarse solves from every start, the best few refined, re-simulated, the best kept.

    Stage 1: each start solved on the coarse grid (n_coarse main intervals).  Stage 2: the
    REFINE best converged coarse solutions, their piecewise-constant control re-simulated as
    the start of the fine grid (n_fine), solved again and re-simulated exactly (DOP853);
    the best re-simulated Delta E among the feasible re-simulations wins.
    """
    t0 = time.perf_counter()
    coarse = ConstrainedPeer(cell, n_coarse, UNITS_PER_INTERVAL["coarse"], MAX_WALL_S["coarse"])
    rng = np.random.default_rng(seed)
    start_rows, runs = [], []
    for i, s in enumerate(make_seeds(cell, starts, rng)):
        res, elapsed, status = _attempt(coarse, s)
        runs.append((s, res, elapsed))
        start_rows.append(_start_row(cell, i, "coarse", n_coarse, s, res, elapsed, status))
    ok = sorted(
        (r for r in runs if r[1] is not None and r[1].converged), key=lambda r: -r[1].delta_e
    )
    fine = ConstrainedPeer(cell, n_fine, UNITS_PER_INTERVAL["fine"], MAX_WALL_S["fine"])
    # Every converged control, re-simulated, is an honest candidate: the coarse ones as well.
    checked = [(s, res, resimulate(coarse, res), coarse) for s, res, _ in ok[:REFINE]]
    for s, res, _ in ok[:REFINE]:
        refine_seed = Seed(f"{s.kind}, refined", res.theta0, res.node_times, res.u)
        fres, elapsed, status = _attempt(fine, refine_seed)
        start_rows.append(
            _start_row(cell, len(start_rows), "fine", n_fine, refine_seed, fres, elapsed, status)
        )
        if fres is not None and fres.converged:
            checked.append((refine_seed, fres, resimulate(fine, fres), fine))
    good = [c for c in checked if feasible(cell, c[2])]
    best = max(good or checked, key=lambda c: c[2].delta_e) if checked else None
    row_checked = "; ".join(
        f"{c[0].kind}: {c[1].delta_e:.4g}/{c[2].delta_e:.4g}{'' if feasible(cell, c[2]) else ' x'}"
        for c in checked
    )
    coarse_times = [r[2] for r in runs]
    row = {
        "tau_max": cell.tau_max,
        "t_final_s": cell.t_final,
        "max_tether_length_m": "inf"
        if math.isinf(cell.max_tether_length)
        else cell.max_tether_length,
        "model": MODEL,
        "starts": starts,
        "converged_starts": len(ok),
        "median_solve_s": statistics.median(coarse_times),
        "max_solve_s": max(coarse_times),
        "best_coarse_delta_e_j_kg": ok[0][1].delta_e if ok else "",
        "n_intervals": f"{n_coarse}+{N_EXIT} / {n_fine}+{N_EXIT}",
        "build_s": coarse.build_time + fine.build_time,
    }
    out = {"cell": cell, "row": row, "starts": start_rows, "stretches": [], "control": None}
    if best is not None:
        s, res, sim, peer = best
        stretches = tension_stretches(cell, res, peer.orbit.omega)
        row.update(
            {
                "best_delta_e_j_kg": res.delta_e,
                "resimulated_delta_e_j_kg": sim.delta_e,
                "max_r_m": sim.max_r,
                "min_r_after_exit_m": sim.min_r_after_exit,
                "feasible_resimulation": feasible(cell, sim),
                "best_seed": s.kind,
                "theta0_rad": res.theta0,
                "ipopt_iterations": res.iterations,
                "best_grid": f"{peer.n_main}+{peer.n_exit}",
                "units_k": res.units,
                "units_at_bound": res.units >= 0.999 * peer.max_units,
                "candidates": row_checked,
                **structure_summary(cell, res, stretches),
            }
        )
        out["stretches"] = [{"cell": cell.label, **st} for st in stretches]
        out["control"] = {
            "cell": cell.label,
            "tau_max": cell.tau_max,
            "t_final_s": cell.t_final,
            "max_tether_length_m": row["max_tether_length_m"],
            "model": MODEL,
            "theta0_rad": res.theta0,
            "node_times_s": res.node_times.tolist(),
            "u": np.clip(res.u, 0.0, 1.0).tolist(),
            "resimulated_delta_e_j_kg": sim.delta_e,
        }
    row["total_s"] = time.perf_counter() - t0
    return out


def _attempt(peer: ConstrainedPeer, seed: Seed):
    """(result or None, wall time of guess + solve, status) of one start."""
    t0 = time.perf_counter()
    try:
        res = peer.solve(peer.initial_guess(seed))
    except (
        RuntimeError,
        ValueError,
        FloatingPointError,
    ) as exc:  # a start IPOPT cannot even begin from
        return None, time.perf_counter() - t0, f"error: {exc}"[:80]
    return res, time.perf_counter() - t0, res.status


def _start_row(cell, index, stage, n, seed, res, elapsed, status) -> dict:
    return {
        "cell": cell.label,
        "model": MODEL,
        "start": index,
        "stage": stage,
        "n_main": n,
        "kind": seed.kind,
        "theta0_seed_rad": seed.theta0,
        "status": status,
        "iterations": res.iterations if res else "",
        "ipopt_s": res.solve_time if res else "",
        "start_s": elapsed,
        "collocated_delta_e_j_kg": res.delta_e if res else "",
    }


def _run_cell_args(args):
    return run_cell(*args)


CSV_COLUMNS = [
    "tau_max",
    "t_final_s",
    "max_tether_length_m",
    "model",
    "best_delta_e_j_kg",
    "resimulated_delta_e_j_kg",
    "starts",
    "median_solve_s",
    "total_s",
    "max_r_m",
    "min_r_after_exit_m",
    "frac_full_tension",
    "frac_free",
    "frac_intermediate",
    "frac_intermediate_at_L",
    "structure",
    "converged_starts",
    "feasible_resimulation",
    "best_seed",
    "best_coarse_delta_e_j_kg",
    "theta0_rad",
    "max_reel_in_m_s",
    "ipopt_iterations",
    "best_grid",
    "units_k",
    "units_at_bound",
    "max_solve_s",
    "n_intervals",
    "build_s",
    "candidates",
]


def write_csv(path: Path, rows: list, columns=None) -> None:
    columns = columns or (list(rows[0]) if rows else [])
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})


def plot_controls(controls: list, path: Path) -> None:
    """Tension (the control, steps) and separation r (exactly re-simulated) over time.

    One panel per control.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(controls), 1, figsize=(9, 3.2 * len(controls)), squeeze=False)
    for ax, c in zip(axes[:, 0], controls, strict=True):
        length = float(c["max_tether_length_m"])
        cell = Cell(c["tau_max"], c["t_final_s"], length)
        times, u = np.array(c["node_times_s"]), np.array(c["u"])
        peer_orbit = ReferenceOrbit.from_period(cell.orbit_period)
        pieces = simulate(cell, c["theta0_rad"], times, u, peer_orbit.omega, rtol=1e-10, atol=1e-8)
        t_dense = np.unique(
            np.concatenate([np.linspace(0, cell.t_final, 4000)] + [p[2] for p in pieces])
        )
        x = evaluate_pieces(pieces, t_dense)
        ax.step(
            times / 60.0, np.append(u, u[-1]) * cell.tau_max, where="post", color="tab:red", lw=1.2
        )
        ax.set_ylabel("tau (m/s^2)", color="tab:red")
        ax.set_ylim(-0.05 * cell.tau_max, 1.1 * cell.tau_max)
        ax.set_xlabel("t (min)")
        twin = ax.twinx()
        twin.plot(t_dense / 60.0, np.hypot(x[:, 0], x[:, 1]) / 1e3, color="tab:blue", lw=1.0)
        if math.isfinite(length):
            twin.axhline(length / 1e3, color="tab:blue", ls=":", lw=0.8)
        twin.set_ylabel("r (km), re-simulated", color="tab:blue")
        ax.set_title(
            f"{c['cell']}: Delta E {c['resimulated_delta_e_j_kg']:.4g} J/kg (re-simulated, "
            f"{MODEL})",
            fontsize=9,
        )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


PLOT_CELLS = (
    {
        "stem": "peer_constrained_tension",
        "cells": (
            "tau=2 T_f=60min L=20 km",
            "tau=2 T_f=90min L=100 km",
            "tau=10 T_f=90min L=20 km",
        ),
    },
)
"""The cells plotted by --report (tension and r over time of the best control).

The two with the most intermediate tension and a bang-bang one whose tension arcs turn at r = L.
"""


def _read_csv(path: Path) -> list:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def report(out: Path) -> None:
    """peer_constrained.md (tables) and the PNGs (PLOT_CELLS) from a grid run's CSVs and JSON."""
    rows = _read_csv(out / "peer_constrained_results.csv")
    starts = _read_csv(out / "peer_constrained_starts.csv")
    stretch_path = out / "peer_constrained_stretches.csv"
    stretches = _read_csv(stretch_path) if stretch_path.exists() else []
    controls = json.loads((out / "peer_constrained_controls.json").read_text())

    def label(r):
        length = (
            "unlimited"
            if r["max_tether_length_m"] == "inf"
            else f"{float(r['max_tether_length_m']) / 1e3:g} km"
        )
        return f"tau={float(r['tau_max']):g} T_f={float(r['t_final_s']) / 60:g}min L={length}"

    def pct(x):
        return f"{100 * float(x):.1f}" if x != "" else ""

    lines = [
        f"# Constrained free-control peer ({MODEL})",
        "",
        "Generated by `.venv/bin/python bench/peer_constrained.py` (see its docstring); do not "
        "edit by hand.",
        f"Every Delta E, length and separation below is under the **{MODEL}** model; the "
        "free-control",
        "paper model is not a meaningful problem (the docstring says why).",
        "",
        (
            "| cell | Delta E collocated (J/kg) | Delta E re-simulated (J/kg) | feasible | max r "
            "(m) | "
            "min r after exit (m) | structure | % T_f at tau_max | % at 0 | % intermediate | "
            "% intermediate at r = L | starts (converged) | median start (s) | cell total (s) | "
            "best from grid | "
            "K at bound |"
        ),
        "|---|---:|---:|---|---:|---:|---|---:|---:|---:|---:|---|---:|---:|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {label(r)} | {float(r['best_delta_e_j_kg']):.5e} | "
            f"{float(r['resimulated_delta_e_j_kg']):.5e} "
            f"| {r['feasible_resimulation']} | {float(r['max_r_m']):.6g} | "
            f"{float(r['min_r_after_exit_m']):.4g} "
            f"| {r['structure']} | {pct(r['frac_full_tension'])} | {pct(r['frac_free'])} | "
            f"{pct(r['frac_intermediate'])} | {pct(r['frac_intermediate_at_L'])} | {r['starts']} "
            f"({r['converged_starts']}) | {float(r['median_solve_s']):.2f} | "
            f"{float(r['total_s']):.1f} "
            f"| {r['best_grid']} | {r['units_at_bound']} |"
        )
    fine = [s for s in starts if s["stage"] == "fine"]
    coarse = [s for s in starts if s["stage"] == "coarse"]
    conv = sum(s["status"] in CONVERGED for s in coarse)
    lines += [
        "",
        f"Starts: {len(coarse)} coarse ({conv} converged), {len(fine)} refinements "
        f"({sum(s['status'] in CONVERGED for s in fine)} converged); statuses of the rest: "
        + ", ".join(
            f"{k} {v}"
            for k, v in sorted(
                _count(s["status"] for s in starts if s["status"] not in CONVERGED).items()
            )
        )
        + ".",
        (
            f"Sum of the cells' times: {sum(float(r['total_s']) for r in rows):.0f} s (two cells "
            "at a time on "
            "2 shared cores). 'best from grid' 60+2 is a coarse-stage control: its re-simulated "
            "Delta E is exact "
            "and valid, but its collocated value (and its fine structure) is less accurate."
        ),
        "",
        "## Intermediate tension of the best solutions",
        "",
        (
            "Runs of intervals with LOW < tau / tau_max < HIGH (0.05, 0.95). kind: 'hold r = L' "
            "(r within 0.1 % of "
            "L at all its samples), 'keep-out' (r within 1 % of R_keep somewhere), 'switch' (one "
            "or two intervals "
            "between a free and a full-tension run: a bang-bang switch inside an interval), "
            "'other'. "
            "hold tau: the tension that keeps r constant there, (|v|^2 + x . a_drift) / r. This "
            "peer has no "
            "reel-speed limit, so no stretch can sit on one."
        ),
        "",
        "| cell | kind | t (s) | intervals | tau (m/s^2) | hold tau (m/s^2) | r (m) | max abs "
        "r_dot (m/s) |",
        "|---|---|---|---:|---|---|---|---:|",
    ]
    for st in stretches:
        lines.append(
            f"| {st['cell']} | {st['kind']} | "
            f"{float(st['t_start_s']):.1f}..{float(st['t_end_s']):.1f} | "
            f"{st['intervals']} | "
            f"{float(st['tau_min_m_s2']):.3g}..{float(st['tau_max_m_s2']):.3g} | "
            f"{float(st['hold_tau_min_m_s2']):.3g}..{float(st['hold_tau_max_m_s2']):.3g} | "
            f"{float(st['r_min_m']):.6g}..{float(st['r_max_m']):.6g} | "
            f"{float(st['max_abs_r_dot_m_s']):.3g} |"
        )
    by_cell = {c["cell"]: c for c in controls}
    for group in PLOT_CELLS:
        chosen = [by_cell[c] for c in group["cells"] if c in by_cell]
        if chosen:
            plot_controls(chosen, out / f"{group['stem']}.png")
            lines += ["", f"![{group['stem']}]({group['stem']}.png)"]
    (out / "peer_constrained.md").write_text("\n".join(lines) + "\n")


def _count(items) -> dict:
    counts = {}
    for item in items:
        counts[item] = counts.get(item, 0) + 1
    return counts


def grid_cells() -> list:
    """The grid, slowest (long T_f, long tether) first so two workers finish together."""
    cells = [
        Cell(tau, 60.0 * minutes, length)
        for tau in GRID_TAU
        for minutes in GRID_T_FINAL_MIN
        for length in GRID_LENGTH
    ]
    return sorted(cells, key=lambda c: (-c.t_final, -min(c.max_tether_length, 1e9), c.tau_max))


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--n",
        type=int,
        nargs=2,
        default=(N_COARSE, N_FINE),
        metavar=("COARSE", "FINE"),
        help="main-phase intervals of the multistart and of the refinement",
    )
    parser.add_argument("--starts", type=int, default=STARTS, help="starts per cell")
    parser.add_argument(
        "--workers", type=int, default=min(2, os.cpu_count() or 1), help="cells solved in parallel"
    )
    parser.add_argument("--seed", type=int, default=12, help="random seed of the starts")
    parser.add_argument(
        "--cell",
        nargs=3,
        metavar=("TAU", "TF_MIN", "L_M"),
        help="one cell only (L_M = inf for unlimited); prints instead of writing the CSVs",
    )
    parser.add_argument(
        "--report", action="store_true", help="only write peer_constrained.md and the PNGs"
    )
    parser.add_argument(
        "--quick", action="store_true", help="two short-T_f cells only (checks the script)"
    )
    parser.add_argument("--out", type=Path, default=BENCH, help="directory of the CSVs and PNGs")
    args = parser.parse_args()
    if args.report:
        report(args.out)
        return
    if args.cell:
        cells = [Cell(float(args.cell[0]), 60.0 * float(args.cell[1]), float(args.cell[2]))]
    else:
        cells = grid_cells()[-2:] if args.quick else grid_cells()
    t0 = time.perf_counter()
    jobs = [(c, *args.n, args.starts, args.seed) for c in cells]
    results = []
    with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
        for res in pool.map(_run_cell_args, jobs):
            row = res["row"]
            print(
                f"{res['cell'].label}: best {row.get('resimulated_delta_e_j_kg', '')} J/kg "
                "re-simulated "
                f"(collocated {row.get('best_delta_e_j_kg', '')}; {MODEL}), "
                f"{row['converged_starts']}/"
                f"{row['starts']} converged, {row['total_s']:.1f} s, structure "
                f"{row.get('structure', '')}, "
                f"max r {row.get('max_r_m', 0):.4g} m, min r after exit "
                f"{row.get('min_r_after_exit_m', 0):.4g} m, "
                f"intermediate {row.get('frac_intermediate', 0):.3f} (at L "
                f"{row.get('frac_intermediate_at_L', 0):.3f})",
                flush=True,
            )
            for st in res["stretches"]:
                print(
                    f"    {st['kind']:10s} t {st['t_start_s']:8.1f}..{st['t_end_s']:8.1f} s  tau "
                    f"{st['tau_min_m_s2']:.3g}..{st['tau_max_m_s2']:.3g} (hold tau "
                    f"{st['hold_tau_min_m_s2']:.3g}.."
                    f"{st['hold_tau_max_m_s2']:.3g})  r {st['r_min_m']:.5g}..{st['r_max_m']:.5g} "
                    "m  "
                    f"|r_dot| <= {st['max_abs_r_dot_m_s']:.3g} m/s",
                    flush=True,
                )
            results.append(res)
    wall = time.perf_counter() - t0
    print(
        f"{len(results)} cells in {wall:.0f} s wall ({args.workers} workers, N = {args.n} (+ "
        f"{N_EXIT}), "
        f"{args.starts} starts per cell)"
    )
    if args.cell:
        return
    order = {
        c: i
        for i, c in enumerate(
            sorted(cells, key=lambda c: (c.tau_max, c.t_final, c.max_tether_length))
        )
    }
    results.sort(key=lambda r: order[r["cell"]])
    args.out.mkdir(parents=True, exist_ok=True)
    write_csv(args.out / "peer_constrained_results.csv", [r["row"] for r in results], CSV_COLUMNS)
    write_csv(args.out / "peer_constrained_starts.csv", [s for r in results for s in r["starts"]])
    stretches = [s for r in results for s in r["stretches"]]
    if stretches:
        write_csv(args.out / "peer_constrained_stretches.csv", stretches)
    controls = [r["control"] for r in results if r["control"] is not None]
    (args.out / "peer_constrained_controls.json").write_text(json.dumps(controls, indent=1) + "\n")
    report(args.out)
    print(f"whole grid: {wall:.0f} s wall")


if __name__ == "__main__":
    main()
