"""Numerical models: the full Hill equations (Eq. 3) and the paper's arc models.

Used as the truth model for error estimates and the winch simulator, and as the
independent reference the analytic arcs are tested against.
"""

from __future__ import annotations

import numpy as np

from .boundary_arc import constant_rate_tension
from .free_arc import free_arc_rhs
from .hill_arc import MAX_STRETCHES
from .problem import LoftingProblem, Plan
from .tension_arc import tension_arc_rhs
from .trajectory import arc_schedule, ejection_state

RTOL = 1e-12
ATOL_POSITION = 1e-9
"""Default integration tolerances (relative; absolute in m and m/s)."""


def hill_rhs(state, tau: float, omega: float):
    """Eq. 3: Hill's equations with the tether tension tau (m/s^2) along -r/|r|.

    Written as the paper's tension-arc model (Coriolis and centrifugal terms) plus the
    gravity-gradient part of the Omega^2 terms, (2 Omega^2 rho, -Omega^2 eta), that the
    paper drops on tension arcs; tau = 0 gives Eq. 7.
    """
    x = np.asarray(state, dtype=float)
    gradient = np.zeros_like(x)
    gradient[..., 2] = 2.0 * omega**2 * x[..., 0]
    gradient[..., 3] = -(omega**2) * x[..., 1]
    return tension_arc_rhs(x, tau, omega) + gradient


def arc_rhs(model: str, tension: bool, tau: float, omega: float):
    """Right-hand side f(t, x) of one arc: 'hill' (Eq. 3) or 'paper' (Eq. 7 / rotating Eq. 11)."""
    if model == "hill":
        level = tau if tension else 0.0
        return lambda t, x: hill_rhs(x, level, omega)
    if tension:
        return lambda t, x: tension_arc_rhs(x, tau, omega)
    return lambda t, x: free_arc_rhs(x, omega)


def integrate_arc(
    state,
    t_start: float,
    t_end: float,
    model: str,
    tension: bool,
    tau: float,
    omega: float,
    rtol: float = RTOL,
    atol: float = ATOL_POSITION,
    dense: bool = False,
):
    """Integrate one arc with DOP853; returns scipy's OdeResult (``sol`` when dense)."""
    # Imported here: scipy.integrate costs about 0.3 s to import, and
    # paper-model plans never integrate.
    from scipy.integrate import solve_ivp

    return solve_ivp(
        arc_rhs(model, tension, tau, omega),
        (t_start, t_end),
        np.asarray(state, dtype=float),
        method="DOP853",
        rtol=rtol,
        atol=atol,
        dense_output=dense,
    )


EVENT_MAX_STEP = 5.0
"""Longest step (s) of :func:`integrate_capped_arc`, so no peak of the reel-in speed above the
cap hides inside one step (the compiled kernel root-finds such peaks on its dense output)."""


def integrate_capped_arc(
    state, t_start: float, t_end: float, model: str, tau: float, omega: float, cap: float,
    rtol: float = RTOL, atol: float = ATOL_POSITION,
):  # fmt: skip
    """A tension arc whose reel-in speed the winch caps at ``cap`` (m/s), by DOP853 with events.

    Full tension until -r_dot reaches the cap (an event), then the tension that holds r_dot,
    within [0, tau], until it reaches tau (an event), then full tension again, at most
    MAX_STRETCHES reels; the independent reference of ``hill_arc.capped_hill_tension_arcs`` and
    ``tension_arc.capped_tension_arcs``. Returns (end state (4,), dense solution sol(t),
    reels ((start, end) (s), ...)).
    """
    from scipy.integrate import solve_ivp

    def full(t, x):
        return arc_rhs(model, True, tau, omega)(t, x)

    def held(t, x):
        return arc_rhs(
            model, True, min(max(float(constant_rate_tension(x, omega, model)), 0.0), tau), omega
        )(t, x)

    def reaches_cap(t, x):
        return -(x[0] * x[2] + x[1] * x[3]) / np.hypot(x[0], x[1]) - cap

    def needs_full(t, x):
        return float(constant_rate_tension(x, omega, model)) - tau

    reaches_cap.terminal, reaches_cap.direction = True, 1.0
    needs_full.terminal, needs_full.direction = True, 1.0
    pieces, reels, t, x = [], [], t_start, np.asarray(state, dtype=float)
    while t < t_end:
        # Full tension, watching for the cap while reels remain and the payload is under it (after
        # a reel it is at the cap to rounding, and full tension slows it: keep watching).
        capping = len(reels) < MAX_STRETCHES and (bool(reels) or reaches_cap(t, x) < 0.0)
        for rhs, event in ((full, reaches_cap if capping else None), (held, needs_full)):
            # max_step while an event is watched: scipy sees one only where its function changes
            # sign between steps, and a reel-in peak above the cap inside one step would hide.
            res = solve_ivp(
                rhs, (t, t_end), x, method="DOP853", rtol=rtol, atol=atol, dense_output=True,
                events=event, max_step=np.inf if event is None else EVENT_MAX_STEP,
            )  # fmt: skip
            pieces.append((t, res.sol))
            if rhs is held:
                reels.append((t, float(res.t[-1])))
            t, x = float(res.t[-1]), res.y[:, -1]
            if res.status != 1:  # t_end reached (or a failure): no event
                break
        if res.status != 1:
            break
    starts = np.array([p[0] for p in pieces])

    def sol(times):
        times = np.asarray(times, dtype=float)
        index = np.clip(np.searchsorted(starts, times, side="right") - 1, 0, len(pieces) - 1)
        out = np.empty((4,) + times.shape)
        for i, (_, piece) in enumerate(pieces):
            sel = index == i
            if np.any(sel):
                out[:, sel] = piece(times[sel])
        return out

    return x, sol, tuple(reels)


def _constant_solution(state):
    """The dense output of a zero-length arc.

    ``state`` at every time, shape (4,) or (4, len(t)).
    """
    return lambda t: np.multiply.outer(state, np.ones_like(np.asarray(t, float)))


def integrate_plan(
    plan: Plan,
    problem: LoftingProblem,
    *,
    model: str = "hill",
    rtol: float = RTOL,
    atol: float = ATOL_POSITION,
):
    """Integrate a whole plan numerically.

    Parameters
    ----------
    plan : Plan
        Ejection angle (rad, Eq. 23) and switching times (s).
    problem : LoftingProblem
        Its ``v0`` (m/s), ``tau_max`` (m/s^2, on the tension arcs), ``t_final`` (s) and orbit.
    model : {'hill', 'paper'}
        The equations integrated: Eq. 3 (the truth model, whatever ``problem.model``), or the
        paper's arc models (Eq. 7 and the rotating Eq. 11).
    rtol, atol : float
        DOP853 tolerances (relative; absolute in m and m/s).

    Returns
    -------
    arcs : tuple of Arc
    starts : ndarray, shape (len(arcs) + 1, 4)
        States at each arc start and at release.
    solutions : list of callables
        Dense output of each arc, ``sol(t)`` -> state (4,) or (4, len(t)).
    """
    arcs = arc_schedule(plan.switch_times, problem.t_final)
    tau, omega, cap = problem.tau_max, problem.orbit.omega, problem.reel_cap
    state = ejection_state(problem.v0, plan.theta0)
    starts, solutions = [state], []
    for arc in arcs:
        if arc.t_end > arc.t_start and arc.tension and cap > 0.0:
            state, sol, _ = integrate_capped_arc(
                state, arc.t_start, arc.t_end, model, tau, omega, cap, rtol, atol
            )
            solutions.append(sol)
        elif arc.t_end > arc.t_start:
            res = integrate_arc(
                state,
                arc.t_start,
                arc.t_end,
                model,
                arc.tension,
                tau,
                omega,
                rtol,
                atol,
                dense=True,
            )
            state = res.y[:, -1]
            solutions.append(res.sol)
        else:
            solutions.append(_constant_solution(state.copy()))
        starts.append(state)
    return arcs, np.array(starts), solutions
