"""Numerical models: the full Hill equations (Eq. 3) and the paper's arc models.

Used as the truth model for error estimates and the winch simulator, and as the
independent reference the analytic arcs are tested against.
"""

from __future__ import annotations

import numpy as np

from .free_arc import free_arc_rhs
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
    tau, omega = problem.tau_max, problem.orbit.omega
    state = ejection_state(problem.v0, plan.theta0)
    starts, solutions = [state], []
    for arc in arcs:
        if arc.t_end > arc.t_start:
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
