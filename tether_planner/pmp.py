"""Pontryagin check of a plan: costates, the switching quantity and the optimality certificate.

Costates
--------
For a plan with arcs of dynamics x_dot = f_k(x), the adjoint equations are
lambda_dot = -(df_k/dx)^T lambda, integrated backward from the transversality
condition lambda(T_f) = sign * dDeltaE/dx (Eq. 25, ``orbit.delta_e_gradient``;
sign = +1 loft, -1 deorbit, so the maximised quantity is always sign * DeltaE).
The state is continuous at a switch and the switch map is the identity, so the
costate is continuous too. Units: lambda_1, lambda_2 in J/kg/m; lambda_3,
lambda_4 in J/kg/(m/s) = m/s.

- Free arcs (both models: Eq. 7, the Clohessy-Wiltshire system) are linear with
  constant coefficients, so lambda(t) = Phi(t_end - t)^T lambda(t_end) with the
  transition matrix of Eq. 9: exact and vectorised.
- Paper-model tension arcs have an analytic flow (``tension_arc.propagate_tension``)
  but no closed-form adjoint. The adjoint of a flow is its transposed
  state-transition matrix, lambda(t)^T = lambda(t_end)^T Phi(t_end, t), and
  Phi(t_end, t) = dx(t_end)/dx(t) is taken by central differences of the analytic
  propagation from x(t) to t_end, with relative steps FD_RELATIVE_STEP (see there).
  All samples of all tension arcs and all 8 perturbed states go through one
  vectorised call, which is far cheaper than an ODE solve. ``state_closure`` is
  then the mismatch between each sample state propagated to the arc's end and
  the arc's known end state: it checks that the analytic solution composes.
- Hill-model tension arcs (Eq. 3) have no analytic solution. The same transposed
  transition matrices come from the compiled DOP853 with the variational equations
  (``hill_arc.hill_tension_sample_maps``): each arc integrated forward once, restarted
  at its samples, Phi(t_end, t) the product of the segments' matrices. That
  integration must land on the arc's end state from the plan's own integration, and
  that closure error (``state_closure``) is the accuracy check.

Switching quantity
------------------
Full Hill model (Eq. 3): x_dot = f(x) + g(x) tau with g = [0, 0, -rho/r, -eta/r],
H = lambda^T (f + g tau) and the switching function of Eq. 6 divided by r,
S = -(rho lambda_3 + eta lambda_4)/r (m/s): full tension maximises H when S > 0.

Paper model: free arcs follow Eq. 7 but tension arcs drop the gravity gradient,
so the two arcs differ in their drift as well as in the tension. The choice
between them is a choice between two vector fields, and the maximum principle
for such switched systems compares their Hamiltonians with the same costate:

    H_tension - H_free = lambda^T (f_tension_drift - f_free) + tau S
                       = Omega^2 (eta lambda_4 - 2 rho lambda_3) + tau S,

because f_tension_drift - f_free = [0, 0, -2 Omega^2 rho, Omega^2 eta]. The
switching quantity used here is D = (H_tension - H_free)/tau (m/s), which is S
for the Hill model and S plus the drift term for the paper model. D > 0 means a
tension arc does better than a free arc at that instant *within the model the
plan was computed in*; it says nothing about the modelling error of dropping
the gravity gradient (``two_body`` and the Hill re-evaluation assess that).
At an optimal switching time t_i, dDeltaE/dt_i = -/+ tau D(t_i) = 0, so D's
zero crossings must coincide with the switches.

Certificate
-----------
``pmp_consistent_fraction``: share of the horizon, sampled on CERTIFICATE_SAMPLES
midpoints and leaving out windows of total width SWITCH_WINDOW x T_f centred on
each switch, where sign(D) agrees with the arc (D > 0 on tension arcs, D < 0 on
free arcs). ``pmp_switch_offsets_s``: for each switch, the nearest zero crossing
of D minus the switching time (s), None when D never crosses zero.
``theta0_transversality_residual``: dDeltaE/dtheta0 = lambda(0)^T dx0/dtheta0
with dx0/dtheta0 = [0, 0, -v0 cos theta0, v0 sin theta0] (Eq. 23), divided by
its largest possible magnitude over theta0, v0 |(lambda_3, lambda_4)(0)|: the
sine of the angle between the ejection velocity and the velocity costate.
``pmp_certified``: agreement complete (fraction 1), |residual| at most
THETA0_TOLERANCE, every switch offset at most SWITCH_OFFSET_TOLERANCE x T_f,
and no side condition active (with an active one the unconstrained adjoint used
here lacks the constraint multipliers, so the check does not apply;
``pmp_side_conditions_active`` says so).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np

from .errors import NumericalFailure
from .evaluation import reel_stretches
from .free_arc import cw_transition_matrix
from .hill_arc import hill_arc_start_states, hill_tension_sample_maps
from .orbit import delta_e_gradient
from .problem import LoftingProblem, Plan, batch_of_one
from .tension_arc import propagate_tension
from .trajectory import arc_schedule, arc_start_states

FD_RELATIVE_STEP = 1e-5
"""Central-difference step for Phi on paper-model tension arcs, relative to |position|, |velocity|.

A central difference errs by ~ C h^2 (truncation) plus ~ e/h (rounding), with
e ~ 3e-14 the relative noise of the analytic propagation (elliptic integrals and
a phase solved to an ulp or two) and C between ~2 (short arcs) and ~60 (a long
3-arc plan), both measured against an adjoint integration at RTOL 1e-12 by
varying h. The error is least near h = (e / (2 C))^(1/3), 2e-5 to 6e-6; h = 1e-5
keeps it at most ~5e-9 relative to the largest costate component on all those
plans (2e-5 gives 2.4e-8 on the long one, 5e-6 turns noisy), inside the 1e-8 wanted.
"""
FD_MIN_SCALE = (1.0, 1.0)
"""Smallest position (m) and velocity (m/s) the relative step is taken of (states near rest)."""
CERTIFICATE_SAMPLES = 400
"""Midpoint samples of the horizon on which the sign of D is checked."""
SWITCH_WINDOW = 0.01
"""Total width, as a fraction of T_f, of the window around a switch left out of the sign check."""
THETA0_TOLERANCE = 1e-4
"""Largest |theta0_transversality_residual| (sine of an angle) a certified plan may have."""
SWITCH_OFFSET_TOLERANCE = 2e-3
"""Largest |zero crossing of D - switching time| of a certified plan, as a fraction of T_f."""
ACTIVE_TOLERANCE = 1e-6
"""A side condition is active when its slack is at most this fraction of its scale."""


@dataclass(frozen=True)
class Costates:
    """States, costates and the switching quantity of one plan on a time grid.

    Attributes
    ----------
    times : ndarray, shape (m,)
        Sample times (s after ejection).
    states : ndarray, shape (m, 4)
        [rho, eta, rho_dot, eta_dot] (m, m, m/s, m/s).
    costates : ndarray, shape (m, 4)
        lambda (J/kg/m, J/kg/m, m/s, m/s) of sign * Delta E.
    tension : ndarray of bool, shape (m,)
        The plan's tether is at full tension at the sample.
    switching : ndarray, shape (m,)
        D = (H_tension - H_free)/tau (m/s); positive means full tension pays.
    initial_costate : ndarray, shape (4,)
        lambda(0).
    state_closure : float
        Accuracy check of the tension arcs, relative to the state's norm (dimensionless):
        'hill', largest mismatch between an arc's end state integrated through its samples and
        integrated in one go; 'paper', largest mismatch between a sample state propagated to its
        arc's end and the known end state.
    """

    times: np.ndarray
    states: np.ndarray
    costates: np.ndarray
    tension: np.ndarray
    switching: np.ndarray
    initial_costate: np.ndarray
    state_closure: float


def switching_quantity(states, costates, tau: float, omega: float, model: str = "paper"):
    """D = (H_tension - H_free)/tau (m/s).

    S of Eq. 6 divided by r, plus the drift term for 'paper'.

    Parameters
    ----------
    states, costates : array_like, shape (..., 4)
        x (m, m, m/s, m/s) and lambda (J/kg/m, J/kg/m, m/s, m/s).
    tau : float
        Tether acceleration (m/s^2).
    omega : float
        Orbit rate (rad/s).
    model : {'paper', 'hill'}

    Returns
    -------
    ndarray, shape (...)
        D (m/s); NaN where r = 0 (at ejection), where the tether direction is undefined.
    """
    x, lam = np.asarray(states, dtype=float), np.asarray(costates, dtype=float)
    r = np.hypot(x[..., 0], x[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        s = -(x[..., 0] * lam[..., 2] + x[..., 1] * lam[..., 3]) / r
    if model == "hill":
        return s
    return s + omega**2 * (x[..., 1] * lam[..., 3] - 2.0 * x[..., 0] * lam[..., 2]) / tau


def _paper_tension_maps(arcs, starts, t, index, tau: float, omega: float) -> tuple:
    """Sample states and transition matrices of all paper-model tension arcs, in two calls.

    Returns
    -------
    states : dict
        Arc index -> states (m, m, m/s, m/s) at that arc's samples, shape (n_i, 4).
    maps : dict
        Arc index -> Phi(t_end, t) at that arc's samples followed by the arc start
        (last entry), shape (n_i + 1, 4, 4) (dimensionless blocks, s, 1/s).
    closure : float
        Largest |x(t) propagated to t_end - x(t_end)| / max(|x(t_end)|, 1) (dimensionless).
    """
    arcs_in = [i for i, a in enumerate(arcs) if a.tension and a.t_end > a.t_start]
    if not arcs_in:
        return {}, {}, 0.0
    sels = [index == i for i in arcs_in]
    # First call: the states at the samples, each propagated from its arc's start.
    first = propagate_tension(
        np.concatenate(
            [
                np.broadcast_to(starts[i], (np.count_nonzero(q), 4))
                for i, q in zip(arcs_in, sels, strict=True)
            ]
        ),
        np.concatenate([t[q] - arcs[i].t_start for i, q in zip(arcs_in, sels, strict=True)]),
        tau,
        omega,
    )
    counts = np.cumsum([0] + [np.count_nonzero(q) for q in sels])
    states = {i: first[counts[k] : counts[k + 1]] for k, i in enumerate(arcs_in)}
    # Second call: from every sample and every arc start, the point itself
    # and its 8 perturbations to t_end.
    base = np.concatenate([np.vstack([states[i], starts[i]]) for i in arcs_in])
    to_end = np.concatenate(
        [
            np.r_[arcs[i].t_end - t[q], arcs[i].t_end - arcs[i].t_start]
            for i, q in zip(arcs_in, sels, strict=True)
        ]
    )
    size = np.maximum(
        np.stack(
            [np.linalg.norm(base[:, :2], axis=1), np.linalg.norm(base[:, 2:], axis=1)], axis=1
        ),
        FD_MIN_SCALE,
    )
    step = FD_RELATIVE_STEP * np.repeat(size, 2, axis=1)
    offsets = np.concatenate([np.zeros((1, 4)), np.eye(4), -np.eye(4)])
    perturbed = base[:, None, :] + offsets[None, :, :] * step[:, None, :]
    ends = propagate_tension(perturbed.reshape(-1, 4), np.repeat(to_end, 9), tau, omega).reshape(
        -1, 9, 4
    )
    # phi[n, :, j] = dx(t_end)/dx_j(t).
    phi = np.swapaxes((ends[:, 1:5] - ends[:, 5:]) / (2.0 * step[:, :, None]), 1, 2)
    if not np.isfinite(phi).all():
        # E.g. a tension arc starting at r = 0, where the tether direction is undefined.
        raise NumericalFailure("transition matrix of a paper-model tension arc is not finite")
    bounds = np.cumsum([0] + [np.count_nonzero(q) + 1 for q in sels])
    maps, closure = {}, 0.0
    for k, i in enumerate(arcs_in):
        maps[i] = phi[bounds[k] : bounds[k + 1]]
        miss = np.linalg.norm(ends[bounds[k] : bounds[k + 1], 0] - starts[i + 1], axis=1)
        closure = max(closure, float(miss.max() / max(np.linalg.norm(starts[i + 1]), 1.0)))
    return states, maps, closure


def _hill_tension_maps(arcs, starts, t, index, tau: float, omega: float) -> tuple:
    """As :func:`_paper_tension_maps` for Hill-model tension arcs (Eq. 3).

    Each arc integrated once through its samples with the variational equations
    (``hill_arc.hill_tension_sample_maps``); ``closure`` is the largest mismatch between that
    integration's end and the arc's end from the plan's own integration.
    """
    states, maps, closure = {}, {}, 0.0
    for i, arc in enumerate(arcs):
        if not arc.tension or arc.t_end <= arc.t_start:
            continue
        states[i], maps[i], end = hill_tension_sample_maps(
            starts[i], arc.t_start, arc.t_end, t[index == i], tau, omega
        )
        closure = max(
            closure,
            float(np.linalg.norm(end - starts[i + 1]) / max(np.linalg.norm(starts[i + 1]), 1.0)),
        )
    return states, maps, closure


def _arc_starts(plan: Plan, problem: LoftingProblem):
    if reel_stretches(plan, problem):
        raise NumericalFailure(
            "the plan reels at max_reel_speed (a boundary arc): the bang-bang adjoint equations "
            "do not apply to it"
        )
    starts = (arc_start_states if problem.model == "paper" else hill_arc_start_states)(
        *batch_of_one(plan, problem), problem.orbit.omega
    )[:, 0, :]
    if not np.isfinite(starts).all():
        raise NumericalFailure("a Hill-model tension arc of the plan runs into the orbiter")
    return starts


def costates(plan: Plan, problem: LoftingProblem, *, times=None) -> Costates:
    """Solve the adjoint equations of a plan backward from release, arc by arc.

    Parameters
    ----------
    plan : Plan
        Ejection angle (rad, Eq. 23) and switching times (s), tension on at the first.
    problem : LoftingProblem
        Its ``v0`` (m/s), ``tau_max`` (m/s^2), ``t_final`` (s) and orbit; its ``model``, the
        model the plan is propagated in (the adjoint is that model's); its ``sign``, +1 for
        sign * Delta E = Delta E (loft), -1 for deorbit.
    times : array_like, optional
        Sample times (s) in [0, t_final]; default CERTIFICATE_SAMPLES midpoints.

    Returns
    -------
    Costates
    """
    orbit, t_final, tau_max, model = problem.orbit, problem.t_final, problem.tau_max, problem.model
    omega = orbit.omega
    t = (
        (np.arange(CERTIFICATE_SAMPLES) + 0.5) * t_final / CERTIFICATE_SAMPLES
        if times is None
        else np.asarray(times, dtype=float)
    )
    arcs = arc_schedule(plan.switch_times, t_final)
    starts = _arc_starts(plan, problem)
    edges = np.array([a.t_start for a in arcs])
    index = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(arcs) - 1)
    x_out, lam_out = np.empty((t.size, 4)), np.empty((t.size, 4))
    lam_end = problem.sign * delta_e_gradient(starts[-1], orbit)
    tension_states, tension_maps, closure = (
        _paper_tension_maps if model == "paper" else _hill_tension_maps
    )(arcs, starts, t, index, tau_max, omega)
    for i in range(len(arcs) - 1, -1, -1):
        arc = arcs[i]
        sel = index == i
        if not arc.tension:
            if np.any(sel):
                x_out[sel] = np.einsum(
                    "nij,j->ni", cw_transition_matrix(omega, t[sel] - arc.t_start), starts[i]
                )
                lam_out[sel] = np.einsum(
                    "nji,j->ni", cw_transition_matrix(omega, arc.t_end - t[sel]), lam_end
                )
            lam_end = cw_transition_matrix(omega, arc.t_end - arc.t_start).T @ lam_end
            continue
        if arc.t_end <= arc.t_start:
            continue
        maps = tension_maps[i]
        x_out[sel] = tension_states[i]
        lam_out[sel] = np.einsum("nji,j->ni", maps[:-1], lam_end)
        lam_end = maps[-1].T @ lam_end
    tension = np.array([arcs[j].tension for j in index], dtype=bool)
    return Costates(
        times=t,
        states=x_out,
        costates=lam_out,
        tension=tension,
        switching=switching_quantity(x_out, lam_out, tau_max, omega, model),
        initial_costate=lam_end,
        state_closure=closure,
    )


def _zero_crossings(t, d) -> np.ndarray:
    """Times (s) where the sampled D changes sign, by linear interpolation."""
    k = np.flatnonzero(np.signbit(d[:-1]) != np.signbit(d[1:]))
    return t[k] - d[k] * (t[k + 1] - t[k]) / (d[k + 1] - d[k])


def _near_switch(times, switch_times, t_final: float):
    """Samples inside the left-out windows (total width SWITCH_WINDOW x T_f) around switches."""
    if switch_times.size == 0:
        return np.zeros(times.size, dtype=bool)
    return np.any(
        np.abs(times[:, None] - switch_times[None, :]) < 0.5 * SWITCH_WINDOW * t_final, axis=1
    )


def theta0_residual(theta0: float, v0: float, initial_costate) -> float:
    """lambda(0)^T dx0/dtheta0 / (v0 |lambda_v(0)|): the sine of the ejection-vs-costate angle."""
    lam = np.asarray(initial_costate, dtype=float)
    dx0 = np.array([0.0, 0.0, -v0 * math.cos(theta0), v0 * math.sin(theta0)])
    scale = v0 * math.hypot(lam[2], lam[3])
    return float(lam @ dx0 / scale) if scale > 0.0 else 0.0


def certificate(
    plan: Plan, problem: LoftingProblem, *, side_conditions_active: bool = False
) -> dict:
    """The Pontryagin certificate of one plan (keys as in the JSON; see the module docstring).

    ``plan`` and ``problem`` as in :func:`costates`; ``side_conditions_active`` says that a side
    condition holds the plan at its limit (the certificate then does not apply).

    Returns
    -------
    dict
        ``pmp_consistent_fraction`` (dimensionless, 0-1), ``pmp_switch_offsets_s`` (list of
        float or None, s), ``theta0_transversality_residual`` (dimensionless),
        ``pmp_side_conditions_active`` (bool), ``pmp_certified`` (bool).
    """
    c = costates(plan, problem)
    t_final = problem.t_final
    sw = np.asarray(plan.switch_times, dtype=float)
    excluded = _near_switch(c.times, sw, t_final)
    agree = (c.switching > 0.0) == c.tension
    kept = ~excluded
    fraction = float(np.mean(agree[kept])) if np.any(kept) else 1.0
    crossings = _zero_crossings(c.times, c.switching)
    offsets = [
        float(crossings[np.argmin(np.abs(crossings - s))] - s) if crossings.size else None
        for s in sw
    ]
    residual = theta0_residual(plan.theta0, problem.v0, c.initial_costate)
    certified = (
        fraction == 1.0
        and abs(residual) <= THETA0_TOLERANCE
        and not side_conditions_active
        and all(o is not None and abs(o) <= SWITCH_OFFSET_TOLERANCE * t_final for o in offsets)
    )
    return {
        "pmp_consistent_fraction": fraction,
        "pmp_switch_offsets_s": offsets,
        "theta0_transversality_residual": residual,
        "pmp_side_conditions_active": bool(side_conditions_active),
        "pmp_certified": bool(certified),
    }


def disagreements(plan: Plan, problem: LoftingProblem) -> list:
    """Intervals where sign(D) disagrees with the arc, outside the switch windows.

    ``plan`` and ``problem`` as in :func:`costates`.

    Returns
    -------
    list of (float, float, bool)
        (start, end, inside_tension_arc) in seconds; a tension arc inside a free
        arc pays where ``inside_tension_arc`` is False, a coast inside a tension
        arc where it is True.
    """
    c = costates(plan, problem)
    t_final = problem.t_final
    sw = np.asarray(plan.switch_times, dtype=float)
    excluded = _near_switch(c.times, sw, t_final)
    bad = ((c.switching > 0.0) != c.tension) & ~excluded
    half = 0.5 * t_final / c.times.size
    # Runs of consecutive disagreeing samples on the same kind of arc.
    key = np.where(bad, 1 + c.tension.astype(int), 0)
    edges = np.flatnonzero(np.diff(np.r_[0, key, 0]) != 0)
    return [
        (float(c.times[a] - half), float(c.times[b - 1] + half), bool(c.tension[a]))
        for a, b in itertools.pairwise(edges)
        if key[a]
    ]
