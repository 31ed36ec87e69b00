"""Do boundary arcs pay? Holds at the tether-length limit, reels at the speed limit (issue 12, 3).

For each cell (v0 = 10 m/s, paper model, ``tension_arcs='auto'``) the best plan of ``plan`` is
searched for the points where a limit is active (within ACTIVE of it):

- tether length L: a local maximum of r on an arc (an aposhuttle of a full-tension arc, or a
  free arc's tangent maximum), or the release;
- reel speed v: a peak of -r_dot on a full-tension arc (Eq. 30's radius) or its end.

At each point: is a constant-rate stretch (``tether_planner.boundary_arc``: hold at r = L with
r_dot = 0, or reel at r_dot = -v) admissible there (entry r_dot right, paper-model tension
h^2/r^3 within [0, tau_max]; the Hill-model tension is listed too), its first-order gain
p(t*) . (f_stretch - f_current) from the plan's costates (``pmp.costates``), checked against
finite differences of Delta E, and the actual gain of plans optimized WITH the stretch:

- hold: decision variables theta0, the switching fractions and the hold duration d; the hold
  starts at the host arc's local maximum of r nearest the active point (wherever the plan puts
  it), lasts d (its tension h^2/r^3 <= tau_max), and the plan then continues with the arc
  scheduled at its end;
- reel: the host tension arc is flown saturated: full tension until -r_dot reaches v, then
  reeling at v (tension h^2/r^3) until that tension reaches tau_max (Eq. 30's radius) or the arc
  ends, then full tension again.

Both are compared with the same solver (SLSQP, the same constraints: r <= L and the keep-out
sphere per arc, -r_dot <= v on the tension arcs, arc order) run from the same starts without the
stretch, so the gain is the stretch's, not a better local solve.

Usage: .venv/bin/python bench/bench_boundary_arcs.py [--out bench/boundary_arcs.md] [--quick]
"""

from __future__ import annotations

import argparse
import math
import time
from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import brentq, minimize

from tether_planner.boundary_arc import (
    constant_rate_duration,
    constant_rate_tension,
    fly_with_stretch,
    needle_gain_rate,
)
from tether_planner.free_arc import free_arc_rhs
from tether_planner.optimize.decision import MIN_ARC_FRACTION
from tether_planner.optimizer import plan
from tether_planner.orbit import delta_e
from tether_planner.pmp import costates
from tether_planner.problem import LoftingProblem, Plan, SideConditions
from tether_planner.tension_arc import tension_arc_rhs
from tether_planner.trajectory import (
    arc_schedule,
    arc_start_states,
    ejection_state,
    propagate_arc,
)

V0 = 10.0
LENGTH_CELLS = [
    (tau, t_f, length, 0.0)
    for tau in (2.0, 5.0, 10.0)
    for t_f in (1800.0, 3600.0, 5400.0)
    for length in (20e3, 100e3)
]
SPEED_CELLS = [(tau, t_f, 100e3, 100.0) for tau in (2.0, 5.0, 10.0) for t_f in (1800.0, 5400.0)]
ACTIVE = 1e-4
"""A limit is active where its slack is at most this fraction of the limit."""
SAMPLES = 400
"""Samples per arc that bracket the maxima of r and of -r_dot (refined by brentq)."""
FD_STEPS = (0.002, 0.004)
"""Stretch durations (s) of the finite-difference check of the first-order gain (Richardson)."""
START_SHIFTS = (0.0, -0.02, 0.02)
"""Shifts (fractions of T_f) of the host arc's start switch in the starts of the optimizations."""
FEASIBLE = 1e-7
"""Largest scaled constraint violation of a plan counted as feasible."""
PAYS = 1e-3
"""Share of Delta E above which a stretch counts as paying (0.1 %)."""


@dataclass(frozen=True)
class Cell:
    """One grid cell: tau_max (m/s^2), T_f (s), tether limit L (m), speed limit v (m/s; 0 none)."""

    tau: float
    t_final: float
    length: float
    speed: float

    @property
    def label(self) -> str:
        text = f"tau={self.tau:g} T_f={self.t_final / 60:g}min L={self.length / 1e3:g}km"
        return text + (f" v={self.speed:g}m/s" if self.speed else "")

    @property
    def problem(self) -> LoftingProblem:
        side = SideConditions(max_tether_length=self.length, max_reel_speed=self.speed)
        # A budget the search never reaches (it takes < 5 s here): plans independent of the load.
        return LoftingProblem(
            v0=V0,
            tau_max=self.tau,
            t_final=self.t_final,
            tension_arcs="auto",
            side=side,
            max_solve_time=120.0,
        )


@dataclass(frozen=True)
class ActivePoint:
    """Where a limit is active on a plan."""

    limit: str
    """'length' or 'speed'."""
    arc: int
    tension: bool
    time: float
    state: np.ndarray
    where: str


def _radial(x):
    """R (m) and r_dot (m/s) of states (..., 4)."""
    r = np.hypot(x[..., 0], x[..., 1])
    return r, (x[..., 0] * x[..., 2] + x[..., 1] * x[..., 3]) / r


def _crossings(start, t0, t1, tension, tau, omega, rate):
    """Times in (t0, t1) where r_dot falls through ``rate`` on an arc from from ``start`` at t0."""
    dts = np.linspace(0.0, t1 - t0, SAMPLES + 1)[1:]
    _, rdot = _radial(
        propagate_arc(np.broadcast_to(start, (dts.size, 4)), dts, tension, tau, omega)
    )

    def g(dt):
        return (
            _radial(propagate_arc(start[None], np.array([dt]), tension, tau, omega))[1][0] - rate
        )

    k = np.flatnonzero((rdot[:-1] > rate) & (rdot[1:] <= rate))
    return [t0 + brentq(g, dts[i], dts[i + 1], xtol=1e-10) for i in k]


def _radial_acceleration(x, tension, tau, omega):
    a = (tension_arc_rhs(x, tau, omega) if tension else free_arc_rhs(x, omega))[..., 2:]
    r, rdot = _radial(x)
    return (
        x[..., 2] ** 2 + x[..., 3] ** 2 - rdot**2 + x[..., 0] * a[..., 0] + x[..., 1] * a[..., 1]
    ) / r


def active_points(cell: Cell, theta0: float, switch_times) -> list:
    """The points of the plan where the length or the speed limit is active (module doc)."""
    omega = cell.problem.orbit.omega
    starts = arc_start_states([theta0], [list(switch_times)], V0, cell.tau, cell.t_final, omega)[
        :, 0
    ]
    arcs = arc_schedule(switch_times, cell.t_final)
    out = []
    for i, arc in enumerate(arcs):
        if arc.t_end <= arc.t_start:
            continue
        x0 = starts[i]
        for t in _crossings(x0, arc.t_start, arc.t_end, arc.tension, cell.tau, omega, 0.0):
            x = propagate_arc(x0[None], np.array([t - arc.t_start]), arc.tension, cell.tau, omega)[
                0
            ]
            if _radial(x)[0] >= cell.length * (1.0 - ACTIVE):
                where = "aposhuttle" if arc.tension else "free-arc maximum"
                out.append(ActivePoint("length", i, arc.tension, t, x, where))
        end = starts[i + 1]
        if i == len(arcs) - 1 and _radial(end)[0] >= cell.length * (1.0 - ACTIVE):
            out.append(ActivePoint("length", i, arc.tension, arc.t_end, end, "release"))
        if not (cell.speed and arc.tension):
            continue

        def reel_rate(dt, x0=x0):
            x = propagate_arc(x0[None], np.array([dt]), True, cell.tau, omega)
            return _radial_acceleration(x, True, cell.tau, omega)[0]

        dts = np.linspace(0.0, arc.t_end - arc.t_start, SAMPLES + 1)
        xs = propagate_arc(np.broadcast_to(x0, (dts.size, 4)), dts, True, cell.tau, omega)
        acc = _radial_acceleration(xs, True, cell.tau, omega)
        # -r_dot peaks where r_ddot rises through 0 (Eq. 30); the arc's end when it still grows.
        peaks = [
            brentq(reel_rate, dts[k], dts[k + 1], xtol=1e-10)
            for k in np.flatnonzero((acc[:-1] < 0.0) & (acc[1:] >= 0.0))
        ]
        if acc[-1] < 0.0:
            peaks.append(dts[-1])
        for dt in peaks:
            x = propagate_arc(x0[None], np.array([dt]), True, cell.tau, omega)[0]
            if -_radial(x)[1] >= cell.speed * (1.0 - ACTIVE):
                where = "arc end" if dt == dts[-1] else "reel-in peak (Eq. 30)"
                out.append(ActivePoint("speed", i, True, arc.t_start + dt, x, where))
    return out


@dataclass(frozen=True)
class Stretch:
    """How the optimized plans fly their stretch: 'hold' (duration free) or 'reel' (saturated)."""

    kind: str
    arc: int
    near: float
    """The active point's time (s): the stretch starts at the host arc's event nearest it."""


def fly(cell: Cell, y, stretch: Stretch = None):
    """The flight of y = [theta0, u_1..u_k(, d/T_f for a hold)] (u: fractions of T_f)."""
    p = cell.problem
    omega, t_f = p.orbit.omega, cell.t_final
    k = y.size - 1 - (stretch is not None and stretch.kind == "hold")
    theta0, sw = float(y[0]), np.asarray(y[1 : 1 + k]) * t_f
    start, duration = 0.0, 0.0
    if stretch is not None:
        arcs = arc_schedule(sw, t_f)
        host = arcs[stretch.arc]
        if host.t_end > host.t_start:
            x0 = arc_start_states([theta0], [list(sw)], V0, cell.tau, t_f, omega)[stretch.arc, 0]
            rate = 0.0 if stretch.kind == "hold" else -cell.speed
            events = _crossings(x0, host.t_start, host.t_end, host.tension, cell.tau, omega, rate)
            if events:
                start = min(events, key=lambda t: abs(t - stretch.near))
                if stretch.kind == "hold":
                    duration = float(y[-1]) * t_f
                else:
                    entry = propagate_arc(
                        x0[None], np.array([start - host.t_start]), True, cell.tau, omega
                    )
                    duration = min(
                        float(constant_rate_duration(entry[0], cell.tau, omega)),
                        host.t_end - start,
                    )
    flight = fly_with_stretch(
        theta0,
        sw,
        v0=V0,
        tau_max=cell.tau,
        t_final=t_f,
        orbit=p.orbit,
        start=start,
        duration=duration,
    )
    return flight, sw


def constraints(cell: Cell, y, stretch: Stretch = None) -> np.ndarray:
    """Scaled constraints c >= 0 of y: per arc r <= L, keep-out, -r_dot <= v; order; stretch T."""
    flight, sw = fly(cell, y, stretch)
    bounds = np.r_[0.0, sw, cell.t_final]
    n_arcs = bounds.size - 1
    r_max, r_min, reel = np.zeros(n_arcs), np.full(n_arcs, np.inf), np.full(n_arcs, -np.inf)
    for (a, b, _), hi, lo, v in zip(
        flight.pieces,
        flight.max_separation,
        flight.min_separation,
        flight.max_reel_in_speed,
        strict=True,
    ):
        i = min(int(np.searchsorted(bounds, 0.5 * (a + b), side="right")) - 1, n_arcs - 1)
        r_max[i], r_min[i], reel[i] = max(r_max[i], hi), min(r_min[i], lo), max(reel[i], v)
    keep_out = cell.problem.side.keep_out_radius
    out = [(cell.length - r_max) / cell.length, np.minimum((r_min - keep_out) / keep_out, 1e3)]
    if cell.speed:
        out.append(np.minimum((cell.speed - reel) / cell.speed, 1e3))
    u = np.r_[0.0, sw / cell.t_final, 1.0]
    out.append(np.diff(u) - MIN_ARC_FRACTION * (1.0 - 1e-6))
    if flight.end > flight.start:
        out.append([(cell.tau - max(flight.stretch_tension)) / cell.tau])
    elif stretch is not None:
        out.append([1.0])
    return np.concatenate([np.ravel(c) for c in out])


def optimize(cell: Cell, starts, stretch: Stretch = None) -> tuple:
    """Best feasible Delta E (J/kg) and y of SLSQP runs from ``starts`` (a start itself counts)."""
    best_value, best_y = -np.inf, None
    scale = None
    for y0 in starts:
        y0 = np.asarray(y0, dtype=float)
        candidates = [y0]
        scale = scale or abs(fly(cell, y0, stretch)[0].delta_e)
        bounds = [(-2 * math.pi, 2 * math.pi)] + [(0.0, 1.0)] * (y0.size - 1)
        if stretch is not None and stretch.kind == "hold":
            bounds[-1] = (0.0, 0.5)
        res = minimize(
            lambda y, scale=scale: -fly(cell, y, stretch)[0].delta_e / scale,
            y0,
            method="SLSQP",
            bounds=bounds,
            constraints=[{"type": "ineq", "fun": lambda y: constraints(cell, y, stretch)}],
            options={"maxiter": 150, "ftol": 1e-12},
        )
        candidates.append(res.x)
        for y in candidates:
            value = fly(cell, y, stretch)[0].delta_e
            if constraints(cell, y, stretch).min() >= -FEASIBLE and value > best_value:
                best_value, best_y = value, y
    return best_value, best_y


def _starts(cell: Cell, z, stretch: Stretch) -> list:
    """The plan, and the plan with the host arc's start switch moved by START_SHIFTS (in order)."""
    out = []
    for shift in START_SHIFTS:
        y = np.array(z, dtype=float)
        if stretch.arc > 0:
            j = stretch.arc  # y[j] is switching time j - 1, the start of arc j
            lo = y[j - 1] + 2 * MIN_ARC_FRACTION if j > 1 else 2 * MIN_ARC_FRACTION
            hi = y[j + 1] - 2 * MIN_ARC_FRACTION if j + 1 < y.size else 1.0 - 2 * MIN_ARC_FRACTION
            y[j] = min(max(y[j] + shift, lo), hi)
        elif shift:
            continue
        out.append(y)
    return out


def resimulate(cell: Cell, flight, theta0: float) -> tuple:
    """Delta E (J/kg), largest r (m), smallest r after the first piece (m) of a flight by DOP853.

    Independent of the closed forms: each piece integrated with scipy's DOP853 (rtol 1e-12) of
    its equations, Eq. 7 on free arcs, the paper's tension model with tau_max on tension arcs and
    with the tension h^2/r^3 (computed here from the state) on the stretch; r sampled densely.
    """
    omega = cell.problem.orbit.omega

    def stretch_rhs(y):
        vx, vy = y[2] - omega * y[1], y[3] + omega * y[0]
        h = y[0] * vy - y[1] * vx
        return tension_arc_rhs(y, h**2 / np.hypot(y[0], y[1]) ** 3, omega)

    rhs = {
        "free": lambda y: free_arc_rhs(y, omega),
        "tension": lambda y: tension_arc_rhs(y, cell.tau, omega),
        "stretch": stretch_rhs,
    }
    x, r_max, r_min = ejection_state(V0, theta0), 0.0, np.inf
    for i, (a, b, kind) in enumerate(flight.pieces):
        sol = solve_ivp(
            lambda t, y, f=rhs[kind]: f(y),
            (a, b),
            x,
            method="DOP853",
            rtol=1e-12,
            atol=1e-9,
            dense_output=True,
        )
        r = np.hypot(*sol.sol(np.linspace(a, b, 2001))[:2])
        r_max = max(r_max, r.max())
        if i:
            r_min = min(r_min, r.min())
        x = sol.y[:, -1]
    return float(delta_e(x, cell.problem.orbit)), float(r_max), float(r_min)


@dataclass(frozen=True)
class Row:
    """One row of the table."""

    cell: Cell
    point: ActivePoint
    paper_tension: float
    hill_tension: float
    admissible: bool
    gain_rate: float
    gain_rate_fd: float
    baseline: float
    with_stretch: float
    stretch_time: float
    resimulated: tuple
    """Delta E (J/kg), max r and min r (m) of the optimized plan with its stretch, by DOP853."""
    seconds: float


def analyse(cell: Cell, point: ActivePoint, z, sol_value: float) -> Row:
    t0 = time.perf_counter()
    p = cell.problem
    omega = p.orbit.omega
    theta0, sw = float(z[0]), np.asarray(z[1:]) * cell.t_final
    x = point.state
    paper_t = float(constant_rate_tension(x, omega))
    hill_t = float(constant_rate_tension(x, omega, model="hill"))
    at_release = point.time >= cell.t_final
    admissible = (not at_release) and 0.0 <= paper_t <= cell.tau
    rate = fd = math.nan
    stretch_time = 0.0
    mission = {"v0": V0, "tau_max": cell.tau, "t_final": cell.t_final, "orbit": p.orbit}
    if admissible:
        paper = LoftingProblem(
            v0=V0, tau_max=cell.tau, t_final=cell.t_final, orbit_period=p.orbit_period
        )
        c = costates(Plan(theta0, tuple(sw)), paper, times=[point.time])
        # The needle replaces the dynamics after t*: the host arc's (at an arc end the next one's).
        rate = float(needle_gain_rate(x, c.costates[0], bool(c.tension[0]), cell.tau, omega))

        def value(d):
            return fly_with_stretch(theta0, sw, **mission, start=point.time, duration=d).delta_e

        v0 = value(0.0)
        g1, g2 = ((value(d) - v0) / d for d in FD_STEPS)
        fd = 2.0 * g1 - g2
    # Optimized with the stretch wherever the limit is active: a plan that moves may enter it
    # where this one cannot (a reel entered before a release at the limit speed, say).
    kind = "hold" if point.limit == "length" else "reel"
    stretch = Stretch(kind, point.arc, point.time)
    starts = _starts(cell, z, stretch)
    base, y_base = optimize(cell, starts)
    # The optimum without the stretch starts the search with it too (with a zero-length hold).
    starts = starts + ([y_base] if y_base is not None else [])
    hold_starts = [np.r_[y, d] for y in starts for d in (0.0, 1e-2)] if kind == "hold" else starts
    with_stretch, y = optimize(cell, hold_starts, stretch)
    resimulated = (math.nan, math.nan, math.nan)
    if y is not None:
        flight = fly(cell, y, stretch)[0]
        stretch_time = flight.end - flight.start
        if stretch_time > 0.0:
            resimulated = resimulate(cell, flight, float(y[0]))
    return Row(
        cell,
        point,
        paper_t,
        hill_t,
        admissible,
        rate,
        fd,
        base,
        with_stretch,
        stretch_time,
        resimulated,
        time.perf_counter() - t0,
    )


def _g(value, fmt=".4g") -> str:
    return "-" if value is None or not np.isfinite(value) else format(value, fmt)


def markdown(rows, no_active, plans) -> str:
    lines = [
        "# Boundary arcs: do holds at the length limit and reels at the speed limit pay?",
        "",
        "Generated by `.venv/bin/python bench/bench_boundary_arcs.py` (see its docstring); do not "
        "edit by hand. Paper model, v0 = 10 m/s, keep-out 100 m, the best plan of "
        "`tension_arcs='auto'` per cell.",
        "",
        "Columns: the active point (arc index from 0 = the coast from ejection; time; where); the "
        "tension that keeps the cable rate constant there, paper model h^2/r^3 and Hill model "
        "(negative = a push); admissible (paper-model tension in [0, tau_max], not at release); "
        "the first-order gain rate p . (f_stretch - f_current) (J/kg per s of stretch) and its "
        "finite-difference check; the best Delta E of SLSQP from the same starts without and with "
        "the stretch (hold: duration free; reel: host arc saturated at v), their difference "
        "(J/kg and % of the plan's Delta E) and the stretch's duration in the optimized plan.",
        "",
        "| cell | plan Delta E (J/kg) | limit | arc | t* (s) | where | T paper (m/s^2) "
        "| T Hill (m/s^2) | admissible | gain rate (J/kg/s) | FD check (J/kg/s) "
        "| without (J/kg) | with (J/kg) | gain (J/kg) | gain (%) | stretch (s) "
        "| with, DOP853 (J/kg) | max r, DOP853 (m) |",
        "|---|---:|---|---:|---:|---|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        gain = r.with_stretch - r.baseline
        lines.append(
            f"| {r.cell.label} | {plans[r.cell]:.6g} | {r.point.limit} | {r.point.arc} "
            f"| {r.point.time:.1f} | {r.point.where} | {r.paper_tension:.4g} "
            f"| {r.hill_tension:.4g} | {'yes' if r.admissible else 'no'} | {_g(r.gain_rate)} "
            f"| {_g(r.gain_rate_fd)} | {_g(r.baseline, '.7g')} | {_g(r.with_stretch, '.7g')} "
            f"| {_g(gain, '.3g')} | {_g(100.0 * gain / plans[r.cell], '.2g')} "
            f"| {r.stretch_time:.3g} | {_g(r.resimulated[0], '.7g')} "
            f"| {_g(r.resimulated[1], '.7g')} |"
        )
    if no_active:
        lines += ["", "Cells where no limit is active at the best plan: " + ", ".join(no_active)]
    gains = [
        100.0 * (r.with_stretch - r.baseline) / plans[r.cell]
        for r in rows
        if np.isfinite(r.with_stretch - r.baseline)
    ]
    rates = [r for r in rows if np.isfinite(r.gain_rate)]
    if rates:
        worst = max(
            abs(r.gain_rate - r.gain_rate_fd) / max(abs(r.gain_rate_fd), 1e-9) for r in rates
        )
        lines += [
            "",
            f"First-order gains: {sum(r.gain_rate > 0 for r in rates)} of {len(rates)} admissible "
            f"points positive; largest relative difference from the finite differences "
            f"{worst:.2g}.",
        ]
    if gains:
        paying = [
            r
            for r in rows
            if r.with_stretch - r.baseline > PAYS * plans[r.cell] and r.stretch_time
        ]
        lines.append(
            f"Optimized gains: largest {max(gains):.3g} % of the plan's Delta E; "
            f"{len(paying)} of {len(rows)} points gain more than {100 * PAYS:g} %"
            + (
                f", at which the Hill-model tension that would keep the cable rate "
                f"constant is {', '.join(f'{r.hill_tension:.3g}' for r in paying)} m/s^2 "
                "(negative: a push, no tether can hold there in the full dynamics of Eq. 3)."
                if paying
                else "."
            )
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=None, help="write the markdown table here too")
    parser.add_argument("--quick", action="store_true", help="two cells only")
    args = parser.parse_args(argv)
    # r_dot and the tension are 0/0 at the ejection instant (r = 0); those samples are not used.
    np.seterr(invalid="ignore", divide="ignore")
    cells = [Cell(*c) for c in LENGTH_CELLS + SPEED_CELLS]
    if args.quick:
        cells = [cells[3], cells[-2]]
    rows, no_active, plans = [], [], {}
    for cell in cells:
        sol = plan(cell.problem)
        ev = sol.evaluation
        plans[cell] = ev.delta_e
        z = np.r_[ev.theta0, np.asarray(ev.switch_times) / cell.t_final]
        points = active_points(cell, ev.theta0, ev.switch_times)
        if not points:
            no_active.append(cell.label)
        for point in points:
            row = analyse(cell, point, z, ev.delta_e)
            rows.append(row)
            print(
                f"{cell.label}: {point.limit} at {point.where} t={point.time:.1f} "
                f"rate={row.gain_rate:.4g} fd={row.gain_rate_fd:.4g} "
                f"gain={row.with_stretch - row.baseline:.4g} ({row.seconds:.1f} s)",
                flush=True,
            )
    text = markdown(rows, no_active, plans)
    print(text)
    if args.out:
        with open(args.out, "w", encoding="utf-8") as f:
            f.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
