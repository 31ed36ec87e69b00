"""Plans under the full Hill model (Eq. 3), compiled.

What ``evaluation.plan_metrics`` is for the paper's model.

Free arcs are Clohessy-Wiltshire motion (Eq. 8), exact in the Hill model, so they
stay closed form (``free_arc.free_arc_step``). Full-tension arcs follow Eq. 3 with
the tension tau along -r/|r|,

    rho''  =  2 Omega eta_dot + 3 Omega^2 rho - tau rho/r,
    eta''  = -2 Omega rho_dot             - tau eta/r,

which has no closed form (the gravity gradient breaks the central-force integrals
that Eq. 11-22 rest on). They are integrated by the shared compiled DOP853
(``dop853.py``, scipy's method and step control) at RTOL, ATOL (``ACCURATE``; a screen that
only ranks quasi-random plans uses the looser ``SCREENING``), optionally with the
variational equations appended: the 4 x 4 transition matrix Phi' = A(x) Phi,
Phi(t_start) = I, and the tension sensitivity s' = A(x) s + df/dtau, s(t_start) = 0
(A = df/dx of Eq. 3). The error norm runs over the state only, so the state takes
the same steps with or without them and the sensitivities are the derivatives of
that step sequence.

Extremes on tension arcs come from root-finding on DOP853's 7th-order dense
output of each accepted step (Illinois regula falsi on the step's interpolant):
r extremes where d(r^2/2)/dt = rho rho_dot + eta eta_dot = 0, the reel-in peak
(the Hill-model counterpart of Eq. 30) where d(r_dot)/dt = 0, i.e.
|v|^2 + r.a - r_dot^2 = 0 with the accelerations a of Eq. 3. A sign change of
these functions is looked for between the two ends of each step (as scipy's event
location does): two roots inside one step would be missed, which the steps that
RTOL imposes (a small fraction of an orbit and of the arc's own oscillation)
exclude in practice. The ends of each arc count as candidates too.

Release Jacobian with respect to z = [theta0, t_1..t_k]: the arc transition
matrices chained from dx(0)/dtheta0 (Eq. 23); a switching time t_i adds the jump
of the vector field, f_before(x(t_i)) - f_after(x(t_i)) = +/- tau (0, 0, rho/r,
eta/r) (tension on / off), propagated to release by the later arcs (the
derivative of an autonomous flow with respect to a switching instant).

Gradients of the per-arc extremes (``hill_plan_metrics_gradient``), from the same
integration: an extreme G = g(x(t*)) over an arc of g = r or of the reel-in speed -r_dot has,
by the envelope theorem, d G/d z = grad g(x*) . S(t*) (Eq. G1), S(t) = d x(t)/d z at fixed t,
plus grad g(x*) . f(x*) when t* is the arc's start or end switching time, which moves it
(Eq. G2; inside the arc grad g . f = dg/dt = 0). S(t*) = Phi(t*, t_start) S(t_start+), the
release Jacobian's rows chained to the arc start: on tension arcs Phi(t*, t_start) is
interpolated with the state at the root (the dense output then spans the augmented state),
on free arcs it is the Clohessy-Wiltshire transition at the time ``free_arc_extremes_step``
reports. grad r and grad (-r_dot) are Eq. G3-G4 (:func:`_quantity_gradient`).

Second derivatives (``hill_release_hessian``, ``hill_plan_metrics_hessian``: the optimizer's
Hessians, one plan each instead of a stencil of gradients): the tension arcs also integrate the
second-order transition tensor, Phi2' = A Phi2 + f''[Phi, Phi], and the chain over the arcs
(:func:`_chain_into`) carries T = d^2 x/d z^2 with S; an extreme inside an arc moves with z, so
d^2 G/d z^2 = G_zz - G_tz G_tz^T / G_tt (:func:`_extreme_second_order`), one at an arc end is g's
Hessian at that end's state.

Cost (``bench/bench_hill.py``, the tension arcs of the 21 paper-model optima, 42-441 s):
about 25 us per arc in a batch, 45 us as a single-arc call, 76 us with the variational
equations, against 13 ms for scipy's solve_ivp DOP853 with a Python right-hand side. A
90-min plan with two tension arcs: 1.1 ms for its metrics, 2.4 ms with their gradients, 10 ms
for the 2n = 10 plans of central differences.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import dop853
from .compiled import contiguous, jit
from .errors import NumericalFailure
from .free_arc import free_arc_extremes_step, free_arc_step
from .metrics import PlanMetrics, PlanMetricsGradient, PlanMetricsHessian
from .orbit import ReferenceOrbit, delta_e_gradient, delta_e_hessian_in
from .trajectory import cable_rate, ejection_state, release_quantities

RTOL = 1e-13
ATOL = 1e-10
"""DOP853 tolerances on tension arcs: relative, and absolute in m and m/s.

With them Delta E agrees with ``solve_ivp(method='DOP853', rtol=1e-12)`` to about 1e-11 relative
(``test/test_hill_arc.py``)."""


@dataclass(frozen=True)
class Tolerances:
    """DOP853 tolerances of a flight's tension arcs: relative (1), absolute (m and m/s)."""

    relative: float
    absolute: float

    def as_array(self) -> np.ndarray:
        """[relative, absolute], as the kernels take them."""
        return np.array([self.relative, self.absolute])


ACCURATE = Tolerances(RTOL, ATOL)
"""The tolerances of every plan the planner reports or refines."""
SCREENING = Tolerances(1e-8, 1e-5)
"""Tolerances for ranking a quasi-random sample of starts (``optimize.starts``), not for a plan.

A screen only orders plans, and DOP853's steps grow as the tolerance to the power -1/8.
Measured, 1024 quasi-random plans: 5 arcs, tau 2 / 60 min 0.80 s at ACCURATE, 0.26 s here; 5 arcs,
tau 10 / 90 min 2.47 s and 0.97 s; the 8 best of 256 in the same order (``test_hill_arc``), the
typical plan's release state within 1e-4 of ACCURATE's (a plan that grazes the orbiter can differ
by its own size: it is chaotic at any tolerance)."""
_STATE = 4
_AUGMENTED = _STATE + 4 * _STATE + _STATE
"""State, then the transition matrix by columns (y[4 + 4 c + r] = Phi[r, c]), then d x/d tau."""
_TAU_COLUMN = _STATE + 4 * _STATE
_PAIRS = _STATE * (_STATE + 1) // 2
_SECOND_ORDER = _STATE + 4 * _STATE + _STATE * _PAIRS
"""State, the transition matrix by columns, then the second-order transition tensor
Phi2[:, a, b] = d^2 x / d x0_a d x0_b for the pairs a <= b in row order (a = 0: b = 0..3, ...)."""
_R_MAX, _R_MIN, _REEL, _REEL_TIME, _REEL_RADIUS = range(5)
_EXTREMES = ("r_max", "r_min", "reel_max", "reel_time", "reel_radius")
_R_EXTREME, _REEL_PEAK, _CAP_REACHED = 0, 1, 2
"""Kinds of :func:`_residual`."""
MAX_STRETCHES = 6
"""Most reels at the speed cap per tension arc (``capped_hill_tension_arcs``); after them the arc
keeps full tension, and its speed beyond the cap counts against the plan (measured with 3: tau 5
/ 90 min / 100 km / 100 m/s auto reached 156.7 m/s after its third reel)."""
_EXTREME_QUANTITIES = 3
"""The per-arc extremes whose gradients are taken: largest r, smallest r, largest reel-in speed
(indexed _R_MAX, _R_MIN, _REEL, as in the extremes record)."""
_ROOT_MAX_ITERATIONS = 100
_ROOT_TOLERANCE = 1e-14
"""Bracket width (fraction of the step) at which the root search on a step's interpolant stops."""
MAX_STEPS = 20_000
"""Accepted DOP853 steps allowed per tension arc.

A tension arc takes 30-40 steps on the paper's optima and
about 130 on a radial pass within 1 cm of the orbiter; one that collapses onto the orbiter (the
tension pulls the payload back through r = 0 again and again, where its direction flips) takes
steps without end.
Such a plan fails like a plan through the orbiter (NaN), after about 10 ms instead of seconds."""
_FAILED = (
    "DOP853 failed on a tension arc (the step size fell below the spacing of t, or more than "
    "MAX_STEPS "
    "steps: a plan through or onto the orbiter)"
)


@jit
def _hill_rhs(y, params, out):
    """Eq. 3 under full tension tau = params[0] (m/s^2), Omega = params[1] (rad/s), into ``out``.

    For y of _AUGMENTED components also the variational equations: each transition-matrix column
    p obeys p' = A p, the tau sensitivity s' = A s - (0, 0, rho/r, eta/r). At r = 0 the tension has
    no direction and is taken as zero, as in ``hill_model.hill_rhs``.
    """
    tau, omega = params[0], params[1]
    rho, eta, rho_dot, eta_dot = y[0], y[1], y[2], y[3]
    r = math.hypot(rho, eta)
    inv_r = 1.0 / r if r > 0.0 else 0.0
    ur, ue = rho * inv_r, eta * inv_r
    out[0], out[1] = rho_dot, eta_dot
    out[2] = 2.0 * omega * eta_dot + 3.0 * omega * omega * rho - tau * ur
    out[3] = -2.0 * omega * rho_dot - tau * ue
    if y.size > _STATE:
        a20, a21, a31 = _tension_jacobian(tau, omega, ur, ue, inv_r)
        for b in range(_STATE, _AUGMENTED, _STATE):
            _variation(y, b, a20, a21, a31, omega, out)
        out[_TAU_COLUMN + 2] -= ur
        out[_TAU_COLUMN + 3] -= ue


@jit(inline="always")
def _tension_jacobian(tau, omega, ur, ue, inv_r):
    """The entries A[2, 0], A[2, 1] = A[3, 0], A[3, 1] of A = df/dx of Eq. 3 under tension tau.

    The tension's gradient is -tau (I - u u^T)/r (u = (ur, ue), the unit vector to the payload).
    """
    return (
        3.0 * omega * omega - tau * ue * ue * inv_r,
        tau * ur * ue * inv_r,
        -tau * ur * ur * inv_r,
    )


@jit(inline="always")
def _variation(y, b, a20, a21, a31, omega, out):
    """out[b:b + 4] = A y[b:b + 4], A from :func:`_tension_jacobian`."""
    p0, p1, p2, p3 = y[b], y[b + 1], y[b + 2], y[b + 3]
    out[b], out[b + 1] = p2, p3
    out[b + 2] = a20 * p0 + a21 * p1 + 2.0 * omega * p3
    out[b + 3] = a21 * p0 + a31 * p1 - 2.0 * omega * p2


@jit(inline="always")
def _jacobian_into(x, params, out):
    """A = df/dx (4, 4) of Eq. 3 under tension params[0] (m/s^2; 0: a free arc) at x, into out."""
    tau, omega = params[0], params[1]
    r = math.hypot(x[0], x[1])
    inv_r = 1.0 / r if r > 0.0 else 0.0
    a20, a21, a31 = _tension_jacobian(tau, omega, x[0] * inv_r, x[1] * inv_r, inv_r)
    out[:] = 0.0
    out[0, 2], out[1, 3] = 1.0, 1.0
    out[2, 0], out[2, 1], out[2, 3] = a20, a21, 2.0 * omega
    out[3, 0], out[3, 1], out[3, 2] = a21, a31, -2.0 * omega


@jit
def _hill_rhs_second_order(y, params, out):
    """Eq. 3 under full tension with its first- and second-order variational equations.

    y has _SECOND_ORDER components: Phi' = A Phi and, per pair a <= b,
    Phi2[:, a, b]' = A Phi2[:, a, b] + f''[Phi[:, a], Phi[:, b]]. The second derivative of f is
    the tension's alone, -tau times the third derivatives of r in (rho, eta) (rho/r and eta/r are
    r's gradient): r_rrr = -3 ur ue^2 / r^2, r_rre = ue (2 ur^2 - ue^2) / r^2,
    r_ree = ur (2 ue^2 - ur^2) / r^2, r_eee = -3 ur^2 ue / r^2 (u = (ur, ue) = (rho, eta)/r; the
    variables below carry the factor tau).
    """
    tau, omega = params[0], params[1]
    _hill_rhs(y[:_STATE], params, out[:_STATE])
    r = math.hypot(y[0], y[1])
    inv_r = 1.0 / r if r > 0.0 else 0.0
    ur, ue = y[0] * inv_r, y[1] * inv_r
    a20, a21, a31 = _tension_jacobian(tau, omega, ur, ue, inv_r)
    for b in range(_STATE, _STATE + 4 * _STATE, _STATE):
        _variation(y, b, a20, a21, a31, omega, out)
    w = tau * inv_r * inv_r
    r_rrr, r_rre = -3.0 * w * ur * ue * ue, w * ue * (2.0 * ur * ur - ue * ue)
    r_ree, r_eee = w * ur * (2.0 * ue * ue - ur * ur), -3.0 * w * ur * ur * ue
    q = _STATE + 4 * _STATE
    for a in range(_STATE):
        pa0, pa1 = y[_STATE + 4 * a], y[_STATE + 4 * a + 1]
        for b in range(a, _STATE):
            pb0, pb1 = y[_STATE + 4 * b], y[_STATE + 4 * b + 1]
            _variation(y, q, a20, a21, a31, omega, out)
            s00, s01, s11 = pa0 * pb0, pa0 * pb1 + pa1 * pb0, pa1 * pb1
            out[q + 2] -= r_rrr * s00 + r_rre * s01 + r_ree * s11
            out[q + 3] -= r_rre * s00 + r_ree * s01 + r_eee * s11
            q += _STATE


@jit
def _residual(kind, x, params):
    """The function whose zeros are the extremes and the events of a capped arc.

    r r_dot (m^2/s) for r; r r_ddot under full tension params[0] (m^2/s^2) for the reel peak,
    which is also r (T_hold - tau) (T_hold: the tension that keeps r_ddot = 0, see
    :func:`_hill_hold_rhs`), zero where a reel at the cap needs full tension again; and for
    _CAP_REACHED r (-r_dot - cap) (m^2/s), cap = params[2], zero where the reel-in speed
    reaches the cap.
    """
    tau, omega = params[0], params[1]
    rho, eta, rho_dot, eta_dot = x[0], x[1], x[2], x[3]
    radial = rho * rho_dot + eta * eta_dot
    if kind == _R_EXTREME:
        return radial
    r2 = rho * rho + eta * eta
    if kind == _CAP_REACHED:
        return -radial - params[2] * math.sqrt(r2)
    # r r_ddot = |v|^2 + r.a - r_dot^2, with r.a from Eq. 3.
    r_dot_a = (
        2.0 * omega * (rho * eta_dot - eta * rho_dot)
        + 3.0 * omega * omega * rho * rho
        - tau * math.sqrt(r2)
    )
    return (
        rho_dot * rho_dot
        + eta_dot * eta_dot
        + r_dot_a
        - (radial * radial / r2 if r2 > 0.0 else 0.0)
    )


@jit
def _keep(at, quantity, t, y):
    """Remember where an extreme is: its time t (s) and augmented state y, into at[quantity].

    Nothing without the variational equations (``at`` empty).
    """
    if at.shape[0]:
        at[quantity, 0] = t
        at[quantity, 1:] = y


@jit
def _record(kind, t, y, ext, at):
    """Take the state y[:4] at time t (s) as a candidate extreme of its kind; see :func:`_keep`."""
    r = math.hypot(y[0], y[1])
    if kind == _R_EXTREME:
        if r > ext[_R_MAX]:
            ext[_R_MAX] = r
            _keep(at, _R_MAX, t, y)
        if r < ext[_R_MIN]:
            ext[_R_MIN] = r
            _keep(at, _R_MIN, t, y)
        return
    # At r = 0 the cable rate is the speed (the payload leaves the orbiter).
    speed = -(y[0] * y[2] + y[1] * y[3]) / r if r > 0.0 else -math.hypot(y[2], y[3])
    if speed > ext[_REEL]:
        ext[_REEL], ext[_REEL_TIME], ext[_REEL_RADIUS] = speed, t, r
        _keep(at, _REEL, t, y)


@jit
def _root(kind, coefficients, y_old, g_lo, g_hi, params, point, lo=0.0, hi=1.0):
    """Fraction x in (lo, hi) of the step where the interpolated residual changes sign (Illinois).

    g_lo and g_hi are the residual at the fractions lo and hi (default the whole step).
    ``point`` is left holding the interpolated state there.
    """
    side, x = 0, 0.5 * (lo + hi)
    for _ in range(_ROOT_MAX_ITERATIONS):
        x = (lo * g_hi - hi * g_lo) / (g_hi - g_lo)
        if not lo < x < hi:
            x = 0.5 * (lo + hi)
        dop853.dense_value(coefficients, y_old, x, point)
        g = _residual(kind, point, params)
        if g == 0.0:
            break
        if (g < 0.0) == (g_lo < 0.0):
            lo, g_lo = x, g
            if side == 1:
                g_hi *= 0.5
            side = 1
        else:
            hi, g_hi = x, g
            if side == -1:
                g_lo *= 0.5
            side = -1
        if hi - lo <= _ROOT_TOLERANCE:
            break
    return x


@jit
def _extremes_monitor(params, t_old, h, y_old, y_new, k, tableau, work):
    """DOP853 monitor: the extremes inside one accepted step, into work[0] (if it is not empty).

    With the variational equations (work[4] not empty) the dense output covers the augmented
    state, so that an extreme's transition matrix Phi(t*, t_start) is interpolated with it; the
    root itself is searched on the state alone.
    """
    ext, coefficients, point, interpolated, at = work
    if ext.size == 0:
        return False
    dense = False
    for kind in range(2):
        g_old, g_new = _residual(kind, y_old, params), _residual(kind, y_new, params)
        if g_new == 0.0:
            _record(kind, t_old + h, y_new, ext, at)
        elif g_old != 0.0 and (g_old < 0.0) != (g_new < 0.0):
            if not dense:
                # The interpolant spans the augmented state of the kernel that integrates it.
                if coefficients.shape[1] == _SECOND_ORDER:
                    dop853.dense_coefficients(
                        _hill_rhs_second_order,
                        params,
                        h,
                        y_old,
                        y_new,
                        k,
                        tableau,
                        _SECOND_ORDER,
                        coefficients,
                    )
                else:
                    dop853.dense_coefficients(
                        _hill_rhs,
                        params,
                        h,
                        y_old,
                        y_new,
                        k,
                        tableau,
                        coefficients.shape[1],
                        coefficients,
                    )
                dense = True
            x = _root(kind, coefficients, y_old, g_old, g_new, params, point)
            dop853.dense_value(coefficients, y_old, x, interpolated)
            _record(kind, t_old + x * h, interpolated, ext, at)
    return False


@jit
def _tension_arc(x, t_start, t_end, params, variations, tableau, work, tolerance):
    """One tension arc of Eq. 3 from the state x (4,) at t_start to t_end (s).

    ``tolerance``: DOP853's [relative, absolute] (``Tolerances.as_array``).

    Returns (y, status): y (4,) or, with ``variations``, (_AUGMENTED,) with Phi and d x/d tau;
    status from ``dop853.integrate``. Extremes (absolute times) are merged into work[0] unless it
    is empty, and where they are into work[4] (see :func:`_workspace`).
    """
    y0 = np.zeros(_AUGMENTED if variations else _STATE)
    y0[:_STATE] = x
    if variations:
        for c in range(_STATE):
            y0[_STATE + 5 * c] = 1.0  # Phi(t_start) = I
    ext, at = work[0], work[4]
    if ext.size:
        for kind in range(2):
            _record(kind, t_start, y0, ext, at)
    y, status, _ = dop853.integrate(
        _hill_rhs,
        _extremes_monitor,
        params,
        work,
        y0,
        t_start,
        t_end,
        tolerance[0],
        tolerance[1],
        _STATE,
        MAX_STEPS,
        tableau,
    )
    if ext.size and status == dop853.SUCCESS:
        for kind in range(2):
            _record(kind, t_end, y, ext, at)
    return y, status


@jit
def _hill_hold_rhs(y, params, out):
    """Eq. 3 with the tension that holds r_dot (r_ddot = 0), within [0, tau = params[0]].

    T_hold = (|v|^2 - r_dot^2 + x . a_drift) / r with the Clohessy-Wiltshire drift a_drift of Eq.
    3 (``boundary_arc.constant_rate_tension``, 'hill'); below 0 (a push) the tether goes slack
    and T = 0, above tau the winch gives tau.
    """
    tau, omega = params[0], params[1]
    rho, eta, rho_dot, eta_dot = y[0], y[1], y[2], y[3]
    r = math.hypot(rho, eta)
    inv_r = 1.0 / r if r > 0.0 else 0.0
    tension = min(max(_residual(_REEL_PEAK, y, params) * inv_r + tau, 0.0), tau)
    out[0], out[1] = rho_dot, eta_dot
    out[2] = 2.0 * omega * eta_dot + 3.0 * omega * omega * rho - tension * rho * inv_r
    out[3] = -2.0 * omega * rho_dot - tension * eta * inv_r


_EVENT_FOUND, _EVENT_TIME, _EVENT_STATE, _LEAST_HOLD = 0, 1, 2, 6
"""Slots of the event record of :func:`_event_monitor`: found (1.0), time (s), state (4,), and the
least hold tension seen on a stretch (m/s^2)."""


@jit
def _event_monitor(params, t_old, h, y_old, y_new, k, tableau, work):
    """DOP853 monitor of a capped arc: stops in the step where its event happens.

    params[3] = 0: full tension, the event is the reel-in speed reaching the cap params[2];
    params[3] = 1: a stretch (:func:`_hill_hold_rhs`), the event is its hold tension reaching
    tau, and the least hold tension at the steps' ends is kept (below 0: the tether went slack).
    The event (time and interpolated state) goes into work[0].
    """
    event, coefficients, point = work
    stretch = params[3] != 0.0
    kind = _REEL_PEAK if stretch else _CAP_REACHED
    g_old, g_new = _residual(kind, y_old, params), _residual(kind, y_new, params)
    if stretch:
        r = math.hypot(y_new[0], y_new[1])
        hold = g_new / r + params[0] if r > 0.0 else params[0]
        event[_LEAST_HOLD] = min(event[_LEAST_HOLD], hold)
    if not g_old < 0.0:
        return False
    hi, g_hi = 1.0, g_new
    if not g_new >= 0.0:
        if stretch:
            return False
        # The reel-in speed can peak inside the step, above the cap, and fall back below it by
        # the step's end (measured: a 109.7 m/s peak at a 100 m/s cap went unseen): where -r_dot
        # peaks inside the step (r r_ddot rises through 0), its value there decides.
        p_old, p_new = _residual(_REEL_PEAK, y_old, params), _residual(_REEL_PEAK, y_new, params)
        if not (p_old < 0.0 <= p_new):
            return False
        dop853.dense_coefficients(
            _hill_rhs, params, h, y_old, y_new, k, tableau, _STATE, coefficients
        )
        hi = _root(_REEL_PEAK, coefficients, y_old, p_old, p_new, params, point)
        g_hi = _residual(_CAP_REACHED, point, params)
        if not g_hi >= 0.0:
            return False
    elif stretch:
        dop853.dense_coefficients(
            _hill_hold_rhs, params, h, y_old, y_new, k, tableau, _STATE, coefficients
        )
    else:
        dop853.dense_coefficients(
            _hill_rhs, params, h, y_old, y_new, k, tableau, _STATE, coefficients
        )
    x = _root(kind, coefficients, y_old, g_old, g_hi, params, point, 0.0, hi) if g_hi > 0.0 else hi
    dop853.dense_value(coefficients, y_old, x, point)
    event[_EVENT_FOUND], event[_EVENT_TIME] = 1.0, t_old + x * h
    event[_EVENT_STATE : _EVENT_STATE + _STATE] = point
    return True


@jit
def _until_event(rhs_is_hold, y, t_start, t_end, params, tableau, scratch, tolerance):
    """Integrate from y at t_start until the event of :func:`_event_monitor` or t_end.

    Returns (end time (s), state there (4,), status): the event's time and interpolated state,
    or t_end and the state there.
    """
    event = scratch[0]
    event[_EVENT_FOUND] = 0.0
    params[3] = 1.0 if rhs_is_hold else 0.0
    if rhs_is_hold:
        y_end, status, _ = dop853.integrate(
            _hill_hold_rhs, _event_monitor, params, scratch, y, t_start, t_end,
            tolerance[0], tolerance[1], _STATE, MAX_STEPS, tableau,
        )  # fmt: skip
    else:
        y_end, status, _ = dop853.integrate(
            _hill_rhs, _event_monitor, params, scratch, y, t_start, t_end,
            tolerance[0], tolerance[1], _STATE, MAX_STEPS, tableau,
        )  # fmt: skip
    if event[_EVENT_FOUND] != 0.0:
        return event[_EVENT_TIME], event[_EVENT_STATE : _EVENT_STATE + _STATE].copy(), status
    return t_end, y_end, status


@jit
def _capped_tension_arc(x, t_start, t_end, params, tableau, work, stretches, tolerance):
    """A tension arc of Eq. 3 whose reel-in speed the winch caps at params[2] (m/s).

    Full tension until -r_dot reaches the cap, then the reel at the cap (:func:`_hill_hold_rhs`)
    until its tension reaches tau, then full tension again, up to MAX_STRETCHES reels; an arc
    entered at or above the cap keeps full tension. ``params`` (4,): tau, Omega, cap, scratch.
    Extremes (absolute times) are merged into work[0] unless it is empty, as in
    :func:`_tension_arc`; ``stretches`` (MAX_STRETCHES, 2) receives each reel's (start, end)
    (s), NaN after the last. Returns (state (4,), status, least hold tension on a reel (m/s^2;
    inf with none; below 0: the tether would have had to push)).
    """
    cap = params[2]
    ext = work[0]
    scratch = (
        np.full(_LEAST_HOLD + 1, np.inf),
        np.empty((dop853.INTERPOLATOR_POWER, _STATE)),
        np.empty(_STATE),
    )
    stretches[:] = np.nan
    t, y = t_start, x.copy()
    least_hold = np.inf
    for count in range(MAX_STRETCHES + 1):
        r = math.hypot(y[0], y[1])
        reel = -(y[0] * y[2] + y[1] * y[3]) / r if r > 0.0 else -math.hypot(y[2], y[3])
        # After a reel -r_dot is at the cap (to rounding) and full tension slows it: keep
        # watching (taken for an entry at the cap, the rest of the arc went uncapped: measured,
        # 109.7 m/s at a 100 m/s cap). Only an arc entered at or above the cap is not capped.
        if count == MAX_STRETCHES or (count == 0 and not reel < cap):
            y_end, status = _tension_arc(y, t, t_end, params, False, tableau, work, tolerance)
            return y_end[:_STATE], status, least_hold
        seg_end, y_next, status = _until_event(
            False, y, t, t_end, params, tableau, scratch, tolerance
        )
        if status != dop853.SUCCESS:
            return y_next, status, least_hold
        if ext.size:
            # The extremes of the full-tension stretch, to its end exactly.
            _tension_arc(y, t, seg_end, params, False, tableau, work, tolerance)
        if seg_end >= t_end:
            return y_next, status, least_hold
        scratch[0][_LEAST_HOLD] = np.inf
        exit_time, y_exit, status = _until_event(
            True, y_next, seg_end, t_end, params, tableau, scratch, tolerance
        )
        if status != dop853.SUCCESS:
            return y_exit, status, least_hold
        least_hold = min(least_hold, scratch[0][_LEAST_HOLD])
        stretches[count, 0], stretches[count, 1] = seg_end, exit_time
        if ext.size:
            for kind in range(2):
                _record(kind, seg_end, y_next, ext, work[4])
                _record(kind, exit_time, y_exit, ext, work[4])
        t, y = exit_time, y_exit
        if t >= t_end:
            return y, status, least_hold
    return y, dop853.SUCCESS, least_hold


@jit
def _capped_arcs(states, dts, params, tableau):
    """Capped tension arcs from states (n, 4) over dts (n,) (s), params [tau, Omega, cap, 0].

    Ends (n, 4), extremes (n, 5) (times from the arc start), stretches (n, MAX_STRETCHES, 2),
    least hold tension (n,), status (n,).
    """
    n = states.shape[0]
    ends, extremes = np.empty((n, _STATE)), np.zeros((n, 5))
    stretches = np.full((n, MAX_STRETCHES, 2), np.nan)
    least_hold, status = np.full(n, np.inf), np.zeros(n, dtype=np.int64)
    tolerance = np.array([RTOL, ATOL])
    for j in range(n):
        work = _workspace(True, False)
        y, status[j], least_hold[j] = _capped_tension_arc(
            states[j], 0.0, max(dts[j], 0.0), params.copy(), tableau, work, stretches[j], tolerance
        )
        ends[j] = y
        extremes[j] = work[0]
    return ends, extremes, stretches, least_hold, status


@jit
def _workspace(with_extremes, variations):
    """Scratch of _tension_arc.

    (extremes (5,) or (0,), interpolant coefficients (7, m), interpolated state (4,) and (m,),
    where the extremes are (3, 1 + _AUGMENTED) or (0, 1 + _AUGMENTED)), m = _AUGMENTED when
    both flags are set, else 4. A row of the last: the time (s) and the augmented state at the
    extreme _R_MAX, _R_MIN or _REEL (NaN until one is recorded).
    """
    ext = np.array([0.0, np.inf, -np.inf, 0.0, 0.0]) if with_extremes else np.empty(0)
    located = with_extremes and variations
    m = _AUGMENTED if located else _STATE
    at = np.full((_EXTREME_QUANTITIES if located else 0, 1 + _AUGMENTED), np.nan)
    return ext, np.empty((dop853.INTERPOLATOR_POWER, m)), np.empty(_STATE), np.empty(m), at


@jit
def _arcs(states, dts, params, variations, with_extremes, tableau):
    """Tension arcs from states (n, 4) over dts (n,) (s).

    Ends (n, 4), Phi (n, 4, 4), d x/d tau (n, 4), extremes (n, 5) (times from the arc start),
    status (n,).
    """
    n = states.shape[0]
    ends, phi, d_tau = np.empty((n, _STATE)), np.zeros((n, _STATE, _STATE)), np.zeros((n, _STATE))
    extremes, status = np.zeros((n, 5)), np.zeros(n, dtype=np.int64)
    tolerance = np.array([RTOL, ATOL])
    for j in range(n):
        work = _workspace(with_extremes, False)
        y, status[j] = _tension_arc(
            states[j], 0.0, max(dts[j], 0.0), params, variations, tableau, work, tolerance
        )
        ends[j] = y[:_STATE]
        if variations:
            for c in range(_STATE):
                phi[j, :, c] = y[_STATE + 4 * c : _STATE + 4 * c + 4]
            d_tau[j] = y[_TAU_COLUMN:]
        if with_extremes:
            extremes[j] = work[0]
    return ends, phi, d_tau, extremes, status


@jit
def _quantity_gradient(quantity, x, out):
    """Gradient in x of an extreme's quantity at the state x (4,), into ``out`` (4,).

    r (_R_MAX, _R_MIN): (rho/r, eta/r, 0, 0) (Eq. G3). The reel-in speed v = -r_dot (_REEL),
    r_dot = (rho rho_dot + eta eta_dot)/r: -((rho_dot - rho r_dot/r)/r, (eta_dot - eta r_dot/r)/r,
    rho/r, eta/r) (Eq. G4). Zero at r = 0, where neither is differentiable.
    """
    rho, eta, rho_dot, eta_dot = x[0], x[1], x[2], x[3]
    r = math.hypot(rho, eta)
    out[:] = 0.0
    if r == 0.0:
        return
    if quantity == _REEL:
        r_dot = (rho * rho_dot + eta * eta_dot) / r
        out[0] = -(rho_dot - rho * r_dot / r) / r
        out[1] = -(eta_dot - eta * r_dot / r) / r
        out[2], out[3] = -rho / r, -eta / r
    else:
        out[0], out[1] = rho / r, eta / r


@jit
def _extreme_gradient(quantity, x, columns, f, moving, slope, out):
    """Gradient of one arc's extreme in z = [theta0, t_1..t_k], into ``out`` (k + 1,).

    Envelope theorem (Eq. G1): d G / d z_m = grad g(x*) . S(t*)[:, m], with x* the state at the
    extreme and S(t*) = d x(t*)/d z at fixed t*, given as ``columns`` (i + 1, 4), one row per
    variable the arc i depends on (the later switching times do not move it). An extreme that
    sits at an arc end moves with that end's switching time ``moving`` (-1: none, or an end at
    t = 0 or T_f), which adds grad g . f(x*) with the arc's vector field f (Eq. G2); inside the
    arc grad g . f = dg/dt = 0. ``slope`` (4,) is scratch.
    """
    _quantity_gradient(quantity, x, slope)
    out[:] = 0.0
    for m in range(columns.shape[0]):
        out[m] = (
            slope[0] * columns[m, 0]
            + slope[1] * columns[m, 1]
            + slope[2] * columns[m, 2]
            + slope[3] * columns[m, 3]
        )
    if moving >= 0:
        out[moving] += slope[0] * f[0] + slope[1] * f[1] + slope[2] * f[2] + slope[3] * f[3]


@jit
def _moving_end(t, t_start, t_end, i, k):
    """The switching variable an extreme at time t of arc i (from t_start to t_end) sits at.

    Arc i starts at switching time i (variable i of z, for i > 0) and ends at switching time
    i + 1 (for i < k); -1 inside the arc or at t = 0 and T_f, which do not move.
    """
    if t == t_start and i > 0:
        return i
    if t == t_end and i < k:
        return i + 1
    return -1


@jit
def _plans(
    start,
    d_start,
    switch_times,
    t_final,
    params,
    with_extremes,
    with_jacobian,
    tableau,
    cap,
    tolerance,
):
    """Plans from their ejection states (n, 4), tension arcs at ``tolerance`` (relative, absolute).

    See :func:`hill_release_sensitivity`, :func:`hill_plan_metrics` and
    :func:`hill_plan_metrics_gradient`.

    Returns the arc start states and release (k + 2, n, 4); the extremes of each arc (n, k + 1, 5)
    (absolute times; on free arcs r_max, r_min, -inf, 0, 0; empty without ``with_extremes``);
    the Jacobian rows d x(T_f)/d [theta0, t_1..t_k, tau] (n, k + 2, 4); with both flags the
    gradients of each arc's r_max, r_min and reel-in peak in [theta0, t_1..t_k] (n, k + 1, 3,
    k + 1) (zero for a free arc's reel-in peak); with the Jacobian the gradients of r and r_dot at
    release (n, 2, k + 1); the status (n,); and, with a reel-in speed cap ``cap`` > 0 (m/s;
    not with the Jacobian), each tension arc's reels at the cap (n, k + 1, MAX_STRETCHES, 2)
    (absolute times, NaN: none) and their least hold tension (n, k + 1) (m/s^2, inf: none), see
    :func:`_capped_tension_arc`. A failed plan's states from the failing arc on are NaN, and so
    are its extremes and derivatives. Arc lengths as in ``trajectory.arc_durations``.
    """
    n, k = switch_times.shape
    tau, omega = params[0], params[1]
    free_params = np.array([0.0, omega])  # a free arc is Eq. 3 without tension
    states = np.full((k + 2, n, _STATE), np.nan)
    extremes = np.zeros((n, k + 1 if with_extremes else 0, 5))
    jac = np.zeros((n, k + 2, _STATE) if with_jacobian else (n, 0, _STATE))
    located = with_extremes and with_jacobian
    arc_grads = np.zeros((n, k + 1 if located else 0, _EXTREME_QUANTITIES, k + 1))
    release_grads = np.zeros((n, 2 if with_jacobian else 0, k + 1))
    status = np.zeros(n, dtype=np.int64)
    stretches = np.full((n, k + 1, MAX_STRETCHES, 2), np.nan)
    least_hold = np.full((n, k + 1), np.inf)
    capped = np.array([tau, omega, cap, 0.0])
    free_end, free_ext = np.empty(_STATE), np.empty(4)
    columns, x_star, f, slope = (
        np.empty((k + 1, _STATE)),
        np.empty(_STATE),
        np.empty(_STATE),
        np.empty(_STATE),
    )
    for j in range(n):
        states[0, j] = start[j]
        if with_jacobian:
            jac[j, 0] = d_start[j]
        arc_start = 0.0
        for i in range(k + 1):
            arc_end = switch_times[j, i] if i < k else t_final
            dt = max(arc_end - arc_start, 0.0)
            x = states[i, j]
            if with_jacobian and i > 0:
                # Switching time t_i: f_before - f_after = +tau u when tension turns on (odd i),
                # -tau u when off.
                r = math.hypot(x[0], x[1])
                jump = (tau if i % 2 else -tau) / r if r > 0.0 else 0.0
                jac[j, i, 2], jac[j, i, 3] = jump * x[0], jump * x[1]
            # jac[j, :i + 1] now holds S(t_start+) = d x(t_start+)/d z for the arc's variables.
            if i % 2:
                work = _workspace(with_extremes, with_jacobian)
                if cap > 0.0:
                    y, status[j], least_hold[j, i] = _capped_tension_arc(
                        x,
                        arc_start,
                        arc_start + dt,
                        capped,
                        tableau,
                        work,
                        stretches[j, i],
                        tolerance,
                    )
                else:
                    y, status[j] = _tension_arc(
                        x,
                        arc_start,
                        arc_start + dt,
                        params,
                        with_jacobian,
                        tableau,
                        work,
                        tolerance,
                    )
                if status[j] != dop853.SUCCESS:
                    break
                states[i + 1, j] = y[:_STATE]
                if with_extremes:
                    extremes[j, i] = work[0]
                if located:
                    # S(t*) = Phi(t*, t_start) S(t_start+), Phi from the augmented state at t*.
                    at = work[4]
                    for q in range(_EXTREME_QUANTITIES):
                        for m in range(i + 1):
                            for row in range(_STATE):
                                acc = 0.0
                                for c in range(_STATE):
                                    acc += at[q, 1 + _STATE + 4 * c + row] * jac[j, m, c]
                                columns[m, row] = acc
                        x_star[:] = at[q, 1 : 1 + _STATE]
                        _hill_rhs(x_star, params, f)
                        moving = _moving_end(at[q, 0], arc_start, arc_start + dt, i, k)
                        _extreme_gradient(
                            q, x_star, columns[: i + 1], f, moving, slope, arc_grads[j, i, q]
                        )
                if with_jacobian:
                    # Rows 0..i and the tau row (the later switching rows are still zero).
                    for row_index in range(i + 2):
                        m = row_index if row_index <= i else k + 1
                        p = jac[j, m].copy()
                        for row in range(_STATE):
                            acc = y[_TAU_COLUMN + row] if m == k + 1 else 0.0
                            for c in range(_STATE):
                                acc += y[_STATE + 4 * c + row] * p[c]
                            jac[j, m, row] = acc
            else:
                free_arc_step(x, dt, omega, states[i + 1, j])
                if with_extremes:
                    free_arc_extremes_step(x, dt, omega, i == 0, free_ext)
                    extremes[j, i, _R_MAX], extremes[j, i, _R_MIN] = free_ext[0], free_ext[1]
                    extremes[j, i, _REEL] = -np.inf
                if located:
                    # Eq. 8 is linear: S(t*) column by column is the free-arc step of S(t_start+).
                    for q in (_R_MAX, _R_MIN):
                        t_star = free_ext[2 + q]
                        for m in range(i + 1):
                            free_arc_step(jac[j, m], t_star, omega, columns[m])
                        free_arc_step(x, t_star, omega, x_star)
                        _hill_rhs(x_star, free_params, f)
                        moving = _moving_end(t_star, 0.0, dt, i, k)
                        _extreme_gradient(
                            q, x_star, columns[: i + 1], f, moving, slope, arc_grads[j, i, q]
                        )
                if with_jacobian:
                    # Rows 0..i and the tau row: Phi_CW p is the free-arc step of p.
                    for row_index in range(i + 2):
                        m = row_index if row_index <= i else k + 1
                        free_arc_step(jac[j, m], dt, omega, free_end)
                        jac[j, m] = free_end
            arc_start = arc_end
        if status[j] != dop853.SUCCESS:
            extremes[j], jac[j], arc_grads[j], release_grads[j] = np.nan, np.nan, np.nan, np.nan
        elif with_jacobian:
            # At release, t = T_f is fixed: r and r_dot = -(reel-in speed) move with x alone.
            release = states[k + 1, j]
            for row in range(2):
                _quantity_gradient(_R_MAX if row == 0 else _REEL, release, slope)
                sign = 1.0 if row == 0 else -1.0
                for m in range(k + 1):
                    acc = 0.0
                    for c in range(_STATE):
                        acc += slope[c] * jac[j, m, c]
                    release_grads[j, row, m] = sign * acc
    return states, extremes, jac, arc_grads, release_grads, status, stretches, least_hold


@jit(inline="always")
def _product_into(a, b, out):
    """The product a @ b of small 2-D arrays into ``out``, as loops (the kernels call no BLAS)."""
    for i in range(a.shape[0]):
        for j in range(b.shape[1]):
            acc = 0.0
            for k in range(a.shape[1]):
                acc += a[i, k] * b[k, j]
            out[i, j] = acc


@jit(inline="always")
def _chain_into(phi, phi2, s, t, f, a_mat, c, scratch, s_out, t_out):
    """First and second derivatives S, T in z of a state carried over an arc, x' = phi(x, d).

    S_out = Phi S + f c^T,
    T_out[r] = Phi2[r](S, S) + sum_a Phi[r, a] T[a] + M[r] c^T + c M[r]^T + (A f)[r] c c^T,

    with M = A Phi S, f and A = df/dx at the carried state, c = d d/d z (the duration's
    derivative). ``scratch``: (Phi S (4, m), M (4, m), Phi2 S (4, 4, m), A f (4, 1)).
    """
    ps, mixed, w, af = scratch
    m = c.size
    _product_into(a_mat, f.reshape((_STATE, 1)), af)
    _product_into(phi, s, ps)
    _product_into(a_mat, ps, mixed)
    for r in range(_STATE):
        _product_into(phi2[r], s, w[r])
    for r in range(_STATE):
        for p in range(m):
            for q in range(p, m):
                acc = mixed[r, p] * c[q] + c[p] * mixed[r, q] + af[r, 0] * c[p] * c[q]
                for a in range(_STATE):
                    acc += phi[r, a] * t[a, p, q] + w[r, a, q] * s[a, p]
                t_out[r, p, q] = acc
                t_out[r, q, p] = acc
        for p in range(m):
            s_out[r, p] = ps[r, p] + f[r] * c[p]


@jit(inline="always")
def _quantity_hessian(quantity, x, out):
    """Hessian in x of an extreme's quantity at the state x (4,), into ``out`` (4, 4).

    r (_R_MAX, _R_MIN): (I - u u^T)/r in (rho, eta). The reel-in speed -r_dot (_REEL): minus the
    Hessian of r_dot = p.v/r (p = (rho, eta), v = (rho_dot, eta_dot)), whose blocks are
    d^2 r_dot/dp^2 = -(v p^T + p v^T)/r^3 - (p.v)(I - 3 u u^T)/r^3, d^2 r_dot/dp dv = (I - u u^T)/r
    and d^2 r_dot/dv^2 = 0. Zero at r = 0.
    """
    out[:] = 0.0
    r = math.hypot(x[0], x[1])
    if r == 0.0:
        return
    u0, u1 = x[0] / r, x[1] / r
    projector = ((1.0 - u0 * u0) / r, -u0 * u1 / r, (1.0 - u1 * u1) / r)
    if quantity != _REEL:
        out[0, 0], out[0, 1], out[1, 0], out[1, 1] = (
            projector[0],
            projector[1],
            projector[1],
            projector[2],
        )
        return
    pv = (x[0] * x[2] + x[1] * x[3]) / r**3
    r3 = r**3
    for i in range(2):
        for j in range(2):
            delta = 1.0 if i == j else 0.0
            u_i, u_j = (u0, u1)[i], (u0, u1)[j]
            pp = -(x[2 + i] * x[j] + x[i] * x[2 + j]) / r3 - pv * (delta - 3.0 * u_i * u_j)
            out[i, j] = -pp
    out[0, 2], out[0, 3], out[1, 2], out[1, 3] = (
        -projector[0],
        -projector[1],
        -projector[1],
        -projector[2],
    )
    for i in range(2):
        for j in range(2):
            out[2 + j, i] = out[i, 2 + j]


@jit(inline="always")
def _extreme_second_order(quantity, x, s, t, f, a_mat, interior, slope, curvature, grad, hess):
    """Gradient and Hessian in z of an extreme G = g(x(t*)) of g = r or -r_dot, into grad, hess.

    ``s``, ``t``: d x(t*)/d z and d^2 x(t*)/d z^2, at fixed t* for an ``interior`` extreme (where
    dG/dt = grad g . f = 0), else the total derivatives of the arc-end state the extreme sits at.
    An interior extreme moves with z (t*' = -G_tz / G_tt), whence
    d^2 G/d z^2 = G_zz - G_tz G_tz^T / G_tt with G_zz = S^T g'' S + g' . T,
    G_tz = (g'' f + A^T g')^T S and G_tt = f^T g'' f + g' . A f. ``slope`` (4,), ``curvature``
    (4, 4) are scratch.
    """
    _quantity_gradient(quantity, x, slope)
    _quantity_hessian(quantity, x, curvature)
    m = grad.size
    for p in range(m):
        acc = 0.0
        for a in range(_STATE):
            acc += slope[a] * s[a, p]
        grad[p] = acc
        for q in range(p, m):
            acc = 0.0
            for a in range(_STATE):
                acc += slope[a] * t[a, p, q]
                for b in range(_STATE):
                    acc += s[a, p] * curvature[a, b] * s[b, q]
            hess[p, q] = acc
            hess[q, p] = acc
    if not interior:
        return
    g_tt = 0.0
    direction = np.zeros(_STATE)  # g'' f + A^T g'
    for a in range(_STATE):
        acc = 0.0
        for b in range(_STATE):
            acc += curvature[a, b] * f[b] + a_mat[b, a] * slope[b]
            g_tt += f[a] * curvature[a, b] * f[b] + slope[a] * a_mat[a, b] * f[b]
        direction[a] = acc
    if g_tt == 0.0:
        return
    g_tz = np.zeros(m)
    for p in range(m):
        for a in range(_STATE):
            g_tz[p] += direction[a] * s[a, p]
    for p in range(m):
        for q in range(m):
            hess[p, q] -= g_tz[p] * g_tz[q] / g_tt


@jit
def _second_order_plans(
    start, d_start, d2_start, switch_times, t_final, params, with_extremes, tableau, tolerance
):
    """Plans with their first and second derivatives in z = [theta0, t_1..t_k].

    ``start``, ``d_start``, ``d2_start`` (n, 4): x(0) (Eq. 23) and its first and second
    derivatives in theta0. Arc i maps its start state x_i over its duration d_i = t_{i+1} - t_i
    (t_0 = 0, t_{k+1} = T_f) as x_{i+1} = phi(x_i, d_i), and an autonomous flow has
    d phi/d d = f(x_{i+1}), so the state's derivatives S, T chain as :func:`_chain_into` says with
    c = d d_i / d z (+1 at t_{i+1}, -1 at t_i): the jumps of the vector field at the switching
    times come out of the chain by themselves, as f of one arc and of the next. Tension arcs
    integrate Phi and Phi2 (:func:`_hill_rhs_second_order`; the error norm over the state, so the
    derivatives are those of the state's step sequence, and the state is _plans' to the bit);
    free arcs are linear (Eq. 8): Phi is Eq. 9, Phi2 = 0.

    With ``with_extremes`` also each arc's extremes (as :func:`_plans` finds them, to the bit)
    with their gradients and Hessians (:func:`_extreme_second_order`; a state inside an arc at
    t* is the arc start's carried over t* - t_i, so the same chain with c = -e_i gives its S and
    T, Phi and Phi2 interpolated at t* on tension arcs), and those of r and r_dot at release.

    Returns the arc start states and release (k + 2, n, 4), jacobian (n, 4, k + 1), hessian
    (n, 4, k + 1, k + 1), the extremes (n, k + 1, 5), their gradients (n, k + 1, 3, k + 1) and
    Hessians (n, k + 1, 3, k + 1, k + 1), the gradients (n, 2, k + 1) and Hessians
    (n, 2, k + 1, k + 1) of r and r_dot at release (the extremes' arrays empty without
    ``with_extremes``), and status (n,); NaN for a plan whose tension arc fails.
    """
    n, k = switch_times.shape
    m = k + 1
    omega = params[1]
    free_params = np.array([0.0, omega])
    states = np.full((k + 2, n, _STATE), np.nan)
    jacobian = np.full((n, _STATE, m), np.nan)
    hessian = np.full((n, _STATE, m, m), np.nan)
    e = m if with_extremes else 0
    extremes = np.full((n, k + 1 if with_extremes else 0, 5), np.nan)
    arc_grads = np.full((n, k + 1 if with_extremes else 0, _EXTREME_QUANTITIES, e), np.nan)
    arc_hess = np.full((n, k + 1 if with_extremes else 0, _EXTREME_QUANTITIES, e, e), np.nan)
    release_grads = np.full((n, 2 if with_extremes else 0, m), np.nan)
    release_hess = np.full((n, 2 if with_extremes else 0, m, m), np.nan)
    status = np.zeros(n, dtype=np.int64)
    phi, phi2 = np.empty((_STATE, _STATE)), np.zeros((_STATE, _STATE, _STATE))
    a_mat, f, unit = np.empty((_STATE, _STATE)), np.empty(_STATE), np.empty(_STATE)
    slope, curvature = np.empty(_STATE), np.empty((_STATE, _STATE))
    c, c_star = np.empty(m), np.zeros(m)
    scratch = (
        np.empty((_STATE, m)),
        np.empty((_STATE, m)),
        np.empty((_STATE, _STATE, m)),
        np.empty((_STATE, 1)),
    )
    s_star, t_star = np.empty((_STATE, m)), np.empty((_STATE, m, m))
    free_ext, x_star = np.empty(4), np.empty(_STATE)
    y0 = np.zeros(_SECOND_ORDER)
    for j in range(n):
        x = start[j].copy()
        states[0, j] = x
        s = np.zeros((_STATE, m))
        t = np.zeros((_STATE, m, m))
        s[:, 0], t[:, 0, 0] = d_start[j], d2_start[j]
        arc_start = 0.0
        for i in range(k + 1):
            arc_end = switch_times[j, i] if i < k else t_final
            dt = max(arc_end - arc_start, 0.0)
            c[:] = 0.0
            c_star[:] = 0.0
            if i > 0:
                c[i] = -1.0
                c_star[i] = -1.0  # a state inside the arc at fixed t: d(t - t_i)/d z
            if i < k:
                c[i + 1] = 1.0
            s_start, t_start_arc = s.copy(), t.copy()
            x_start = x.copy()
            tension = i % 2 == 1
            level = params if tension else free_params
            if tension:
                work = (
                    np.array([0.0, np.inf, -np.inf, 0.0, 0.0]) if with_extremes else np.empty(0),
                    np.empty((dop853.INTERPOLATOR_POWER, _SECOND_ORDER)),
                    np.empty(_STATE),
                    np.empty(_SECOND_ORDER),
                    np.full((_EXTREME_QUANTITIES, 1 + _SECOND_ORDER), np.nan),
                )
                y0[:] = 0.0
                y0[:_STATE] = x
                for col in range(_STATE):
                    y0[_STATE + 5 * col] = 1.0
                if with_extremes:
                    for kind in range(2):
                        _record(kind, arc_start, y0, work[0], work[4])
                y, status[j], _ = dop853.integrate(
                    _hill_rhs_second_order,
                    _extremes_monitor,
                    params,
                    work,
                    y0,
                    arc_start,
                    arc_start + dt,  # absolute times, as _plans: the same steps to the bit
                    tolerance[0],
                    tolerance[1],
                    _STATE,
                    MAX_STEPS,
                    tableau,
                )
                if status[j] != dop853.SUCCESS:
                    break
                if with_extremes:
                    for kind in range(2):
                        _record(kind, arc_start + dt, y, work[0], work[4])
                x = y[:_STATE].copy()
                _unpack_second_order(y, phi, phi2)
            else:
                _free_flow(x_start, dt, omega, unit, x, phi, phi2)
            _carry(x, level, phi, phi2, s_start, t_start_arc, c, f, a_mat, scratch, s, t)
            states[i + 1, j] = x
            if not with_extremes:
                arc_start = arc_end
                continue
            ext = extremes[j, i]
            if tension:
                ext[:] = work[0]
                at = work[4]
            else:
                free_arc_extremes_step(x_start, dt, omega, i == 0, free_ext)
                ext[_R_MAX], ext[_R_MIN] = free_ext[0], free_ext[1]
                ext[_REEL], ext[_REEL_TIME], ext[_REEL_RADIUS] = -np.inf, 0.0, 0.0
            for q in range(_EXTREME_QUANTITIES):
                if not tension and q == _REEL:
                    arc_grads[j, i, q] = 0.0
                    arc_hess[j, i, q] = 0.0
                    continue
                # Where the extreme is: its time after the arc start, or which end it sits at
                # (the ends are recorded at exactly arc_start and arc_start + dt).
                if tension:
                    when = at[q, 0] - arc_start
                    at_start, at_end = at[q, 0] == arc_start, at[q, 0] == arc_start + dt
                else:
                    when = free_ext[2 + q]
                    at_start, at_end = when == 0.0, when == dt
                if at_start or at_end:
                    # At an arc end the extreme is g of that end's state, moving with it.
                    end_x, end_s, end_t = (
                        (x_start, s_start, t_start_arc) if at_start else (x, s, t)
                    )
                    _extreme_second_order(
                        q, end_x, end_s, end_t, f, a_mat, False, slope, curvature,
                        arc_grads[j, i, q], arc_hess[j, i, q],
                    )  # fmt: skip
                    continue
                if tension:
                    x_star[:] = at[q, 1 : 1 + _STATE]
                    _unpack_second_order(at[q, 1:], phi, phi2)
                else:
                    _free_flow(x_start, when, omega, unit, x_star, phi, phi2)
                _carry(
                    x_star, level, phi, phi2, s_start, t_start_arc, c_star, f, a_mat, scratch,
                    s_star, t_star,
                )  # fmt: skip
                _extreme_second_order(
                    q, x_star, s_star, t_star, f, a_mat, True, slope, curvature,
                    arc_grads[j, i, q], arc_hess[j, i, q],
                )  # fmt: skip
            arc_start = arc_end
        if status[j] != dop853.SUCCESS:
            states[:, j] = np.nan
            continue
        jacobian[j], hessian[j] = s, t
        if with_extremes:
            # At release, t = T_f is fixed: r and r_dot = -(reel-in speed) move with x alone.
            for row in range(2):
                _extreme_second_order(
                    _R_MAX if row == 0 else _REEL, x, s, t, f, a_mat, False, slope, curvature,
                    release_grads[j, row], release_hess[j, row],
                )  # fmt: skip
            release_grads[j, 1] *= -1.0
            release_hess[j, 1] *= -1.0
    return (
        states,
        jacobian,
        hessian,
        extremes,
        arc_grads,
        arc_hess,
        release_grads,
        release_hess,
        status,
    )


@jit(inline="always")
def _unpack_second_order(y, phi, phi2):
    """Phi (4, 4) and the symmetric Phi2 (4, 4, 4) from an augmented state of _SECOND_ORDER."""
    for col in range(_STATE):
        phi[:, col] = y[_STATE + 4 * col : _STATE + 4 * col + 4]
    q = _STATE + 4 * _STATE
    for a in range(_STATE):
        for b in range(a, _STATE):
            phi2[:, a, b] = y[q : q + _STATE]
            phi2[:, b, a] = y[q : q + _STATE]
            q += _STATE


@jit(inline="always")
def _free_flow(x, dt, omega, unit, x_out, phi, phi2):
    """A free arc over dt (s) from x: its state, transition matrix and second-order tensor.

    The state (Eq. 8) into x_out, Eq. 9's transition matrix into phi (4, 4), column by column
    (unit: scratch), and Phi2 = 0 into phi2 (the flow is linear).
    """
    free_arc_step(x, dt, omega, x_out)
    for col in range(_STATE):
        unit[:] = 0.0
        unit[col] = 1.0
        free_arc_step(unit, dt, omega, phi[:, col])
    phi2[:] = 0.0


@jit(inline="always")
def _carry(x, level, phi, phi2, s, t, c, f, a_mat, scratch, s_out, t_out):
    """S and T at the state x that an arc under tension level[0] carried from S, T over Phi, Phi2.

    f and A = df/dx at x into f and a_mat (scratch the callers read again), then
    :func:`_chain_into` with the duration's derivative c.
    """
    _hill_rhs(x, level, f)
    _jacobian_into(x, level, a_mat)
    _chain_into(phi, phi2, s, t, f, a_mat, c, scratch, s_out, t_out)


@jit
def _sampled_arc(x, t_start, t_end, times, params, tableau):
    """One tension arc from x (4,) at t_start to t_end (s), restarted at the sorted samples (m,).

    Returns the states at the samples (m, 4), the transition matrices Phi(t_end, t) to the arc end
    from each sample and, last, from the arc start (m + 1, 4, 4), the end state (4,) and the
    status: each segment between samples is one integration with the variational equations, and the
    maps are their products, composed backward from t_end.
    """
    m = times.size
    states, maps = np.empty((m, _STATE)), np.empty((m + 1, _STATE, _STATE))
    segments = np.empty((m + 1, _STATE, _STATE))
    work = _workspace(False, False)
    tolerance = np.array([RTOL, ATOL])
    y, t0, status = x.copy(), t_start, dop853.SUCCESS
    for s in range(m + 1):
        t1 = times[s] if s < m else t_end
        out, status = _tension_arc(y, t0, t1, params, True, tableau, work, tolerance)
        if status != dop853.SUCCESS:
            return states, maps, y, status
        for c in range(_STATE):
            segments[s, :, c] = out[_STATE + 4 * c : _STATE + 4 * c + 4]
        y = out[:_STATE].copy()
        if s < m:
            states[s] = y
        t0 = t1
    # Phi(t_end, times[s - 1]) = Phi(t_end, times[s]) segments[s]: maps[s - 1]
    # for s >= 1, maps[m] for s = 0.
    product, left = segments[m].copy(), np.empty((_STATE, _STATE))
    for s in range(m, -1, -1):
        if s < m:
            left[:] = product
            for r in range(_STATE):
                for c in range(_STATE):
                    acc = 0.0
                    for q in range(_STATE):
                        acc += left[r, q] * segments[s, q, c]
                    product[r, c] = acc
        maps[s - 1 if s > 0 else m] = product
    return states, maps, y, status


@dataclass(frozen=True)
class TensionArcSensitivity:
    """End states of Hill-model tension arcs and their derivatives (batch of n arcs).

    Attributes
    ----------
    end : ndarray, shape (n, 4)
        [rho, eta, rho_dot, eta_dot] at the arc end (m, m, m/s, m/s).
    transition : ndarray, shape (n, 4, 4)
        Phi = d end / d start (dimensionless, s, 1/s blocks).
    tau_derivative : ndarray, shape (n, 4)
        d end / d tau (s^2, s^2, s, s).
    """

    end: np.ndarray
    transition: np.ndarray
    tau_derivative: np.ndarray


@dataclass(frozen=True)
class ReleaseSensitivity:
    """Release states of Hill-model plans and their Jacobian (n plans, k switching times each).

    Attributes
    ----------
    release_state : ndarray, shape (n, 4)
        x(T_f) (m, m, m/s, m/s).
    jacobian : ndarray, shape (n, 4, k + 1)
        d x(T_f) / d [theta0, t_1..t_k]: column 0 per rad, the others per s.
    tau_derivative : ndarray, shape (n, 4)
        d x(T_f) / d tau (s^2, s^2, s, s).
    """

    release_state: np.ndarray
    jacobian: np.ndarray
    tau_derivative: np.ndarray


def _batch_arcs(state, dt, tau: float, omega: float, variations: bool, with_extremes: bool):
    x = contiguous(np.atleast_2d(np.asarray(state, dtype=float)))
    dts = contiguous(np.broadcast_to(np.asarray(dt, dtype=float), x.shape[:1]))
    out = _arcs(
        x, dts, np.array([float(tau), float(omega)]), variations, with_extremes, dop853.tableau()
    )
    if (out[-1] != dop853.SUCCESS).any():
        raise NumericalFailure(_FAILED)
    return out


def propagate_hill_tension(state, dt, tau: float, omega: float):
    """Propagate rotating-frame states over Hill-model (Eq. 3) full-tension arcs.

    Parameters
    ----------
    state : array_like, shape (n, 4)
        [rho, eta, rho_dot, eta_dot] (m, m, m/s, m/s).
    dt : array_like, shape (n,)
        Arc durations (s), >= 0.
    tau, omega : float
        Tether acceleration (m/s^2) and orbit rate (rad/s).

    Returns
    -------
    ndarray, shape (n, 4)

    Raises
    ------
    NumericalFailure
        When an arc runs into the orbiter (r = 0, where Eq. 3 is singular).
    """
    return _batch_arcs(state, dt, tau, omega, False, False)[0]


def hill_tension_transition(state, dt, tau: float, omega: float) -> TensionArcSensitivity:
    """End states, transition matrices and tau derivatives of Hill-model tension arcs.

    Arguments as :func:`propagate_hill_tension`; one integration of Eq. 3 with its variational
    equations.
    """
    ends, phi, d_tau, _, _ = _batch_arcs(state, dt, tau, omega, True, False)
    return TensionArcSensitivity(ends, phi, d_tau)


def hill_tension_arc_extremes(state, dt, tau: float, omega: float) -> dict:
    """Extremes of r and of the reel-in speed -r_dot over Hill-model tension arcs.

    Arguments as :func:`propagate_hill_tension`.

    Returns
    -------
    dict of ndarray, shape (n,)
        As ``tension_arc.tension_arc_extremes``: ``r_max``, ``r_min`` (m), ``reel_max`` (m/s),
        ``reel_time`` (s after the arc start), ``reel_radius`` (m).
    """
    extremes = _batch_arcs(state, dt, tau, omega, False, True)[3]
    return {name: extremes[:, j] for j, name in enumerate(_EXTREMES)}


def _run_plans(
    theta0,
    switch_times,
    v0: float,
    tau: float,
    t_final: float,
    omega: float,
    with_extremes: bool,
    with_jacobian: bool,
    cap: float = 0.0,
    tolerances: Tolerances = ACCURATE,
):
    if cap > 0.0 and with_jacobian:
        raise ValueError("the variational equations are not integrated on reels at the speed cap")
    th = np.atleast_1d(np.asarray(theta0, dtype=float))
    switches = contiguous(np.asarray(switch_times, dtype=float).reshape(th.size, -1))
    d_start = np.zeros((th.size, _STATE))
    d_start[:, 2], d_start[:, 3] = -v0 * np.cos(th), v0 * np.sin(th)  # d(Eq. 23)/d theta0
    return _plans(
        contiguous(ejection_state(v0, th)),
        d_start,
        switches,
        float(t_final),
        np.array([float(tau), float(omega)]),
        with_extremes,
        with_jacobian,
        dop853.tableau(),
        float(cap),
        tolerances.as_array(),
    )


def hill_arc_start_states(
    theta0,
    switch_times,
    v0: float,
    tau: float,
    t_final: float,
    omega: float,
    max_reel_speed: float = 0.0,
):
    """States at the start of every arc and at release of plans flown in the Hill model.

    Arguments as :func:`hill_release_states`; shape (k + 2, n, 4), as
    ``trajectory.arc_start_states`` for the paper's model; NaN from the failing arc on for a plan
    through the orbiter.
    """
    return _run_plans(theta0, switch_times, v0, tau, t_final, omega, False, False, max_reel_speed)[
        0
    ]


def hill_reel_stretches(
    theta0, switch_times, v0: float, tau: float, t_final: float, omega: float, cap: float
):
    """Each plan's reels at the speed cap (m/s) in Eq. 3: (n, k + 1, MAX_STRETCHES, 2) (s).

    (start, end) after ejection per tension arc, NaN where there is none; see
    :func:`_capped_tension_arc`.
    """
    return _run_plans(theta0, switch_times, v0, tau, t_final, omega, False, False, cap)[6]


def capped_hill_tension_arcs(state, dt, tau: float, omega: float, cap: float):
    """Tension arcs of Eq. 3 whose reel-in speed the winch caps at ``cap`` (m/s).

    Full tension until -r_dot reaches the cap, the reel at the cap with the tension that holds
    r_dot until that tension reaches tau, full tension again (at most MAX_STRETCHES reels).

    Parameters
    ----------
    state : array_like, shape (n, 4)
        States at the arcs' start (m, m, m/s, m/s).
    dt : array_like, shape (n,)
        Durations (s).
    tau, omega, cap : float
        Tether acceleration (m/s^2), orbit rate (rad/s), reel-in speed cap (m/s).

    Returns
    -------
    end : ndarray, shape (n, 4)
    extremes : dict of ndarray, shape (n,)
        As :func:`hill_tension_arc_extremes`, of the arcs flown (times from their start).
    stretches : ndarray, shape (n, MAX_STRETCHES, 2)
        (start, end) of each reel (s after the arc's start), NaN after the last.
    least_hold : ndarray, shape (n,)
        Least tension the reels needed (m/s^2; inf with none; below 0: a push, the tether slack).

    Raises
    ------
    NumericalFailure
        When an arc runs into the orbiter.
    """
    x = contiguous(np.atleast_2d(np.asarray(state, dtype=float)))
    dt = contiguous(np.broadcast_to(np.asarray(dt, dtype=float), x.shape[:1]))
    ends, extremes, stretches, least_hold, status = _capped_arcs(
        x, dt, np.array([float(tau), float(omega), float(cap), 0.0]), dop853.tableau()
    )
    if np.any(status != dop853.SUCCESS):
        raise NumericalFailure(_FAILED)
    return ends, {n: extremes[:, j] for j, n in enumerate(_EXTREMES)}, stretches, least_hold


def hill_tension_sample_maps(
    state, t_start: float, t_end: float, times, tau: float, omega: float
) -> tuple:
    """States and transition matrices to the arc end at samples inside one Hill-model tension arc.

    Parameters
    ----------
    state : array_like, shape (4,)
        [rho, eta, rho_dot, eta_dot] at t_start (m, m, m/s, m/s).
    t_start, t_end : float
        Arc start and end (s).
    times : array_like, shape (m,)
        Sample times (s) in [t_start, t_end], any order.
    tau, omega : float
        Tether acceleration (m/s^2) and orbit rate (rad/s).

    Returns
    -------
    states : ndarray, shape (m, 4)
        x(times).
    maps : ndarray, shape (m + 1, 4, 4)
        Phi(t_end, t) = d x(t_end) / d x(t) at each sample, then at t_start (last entry): the
        adjoint of the arc is lambda(t) = Phi(t_end, t)^T lambda(t_end).
    end : ndarray, shape (4,)
        x(t_end), integrated through the samples.

    Raises
    ------
    NumericalFailure
        When the arc runs into the orbiter.
    """
    t = np.asarray(times, dtype=float).ravel()
    order = np.argsort(t, kind="stable")
    states, maps, end, status = _sampled_arc(
        contiguous(np.asarray(state, dtype=float)),
        float(t_start),
        float(t_end),
        contiguous(t[order]),
        np.array([float(tau), float(omega)]),
        dop853.tableau(),
    )
    if status != dop853.SUCCESS:
        raise NumericalFailure(_FAILED)
    back = np.empty_like(order)
    back[order] = np.arange(order.size)
    return states[back], np.concatenate([maps[:-1][back], maps[-1:]]), end


def hill_release_states(
    theta0,
    switch_times,
    v0: float,
    tau: float,
    t_final: float,
    omega: float,
    max_reel_speed: float = 0.0,
    tolerances: Tolerances = ACCURATE,
):
    """Release states x(T_f) of plans flown in the Hill model, shape (n, 4).

    Parameters
    ----------
    theta0 : array_like, shape (n,)
        Ejection angles (rad), Eq. 23.
    switch_times : array_like, shape (n, k)
        Switching times (s), sorted in each row, within [0, t_final]; tension is on from
        the first to the second, and so on (``trajectory.arc_schedule``).
    v0, tau, t_final, omega : float
        Ejection speed (m/s), tether acceleration (m/s^2), release time (s), orbit rate (rad/s).
    max_reel_speed : float
        Reel-in speed cap (m/s; 0 = none) of the tension arcs (:func:`capped_hill_tension_arcs`;
        a problem's is ``LoftingProblem.reel_cap``).
    tolerances : Tolerances
        DOP853's on the tension arcs (SCREENING only to rank plans).

    Returns
    -------
    ndarray, shape (n, 4)
        NaN rows for plans whose tension arc runs into the orbiter (r = 0).
    """
    return _run_plans(
        theta0, switch_times, v0, tau, t_final, omega, False, False, max_reel_speed, tolerances
    )[0][-1]


def hill_release_sensitivity(
    theta0, switch_times, v0: float, tau: float, t_final: float, omega: float
) -> ReleaseSensitivity:
    """Release states and their Jacobian with respect to z = [theta0, t_1..t_k] (and tau).

    One integration per tension arc (arguments as :func:`hill_release_states`); NaN for a plan
    through the orbiter.
    """
    states, _, jac, *_ = _run_plans(theta0, switch_times, v0, tau, t_final, omega, False, True)
    return ReleaseSensitivity(
        states[-1], np.ascontiguousarray(jac[:, :-1].transpose(0, 2, 1)), jac[:, -1]
    )


@dataclass(frozen=True)
class ReleaseHessian:
    """Release states of Hill-model plans and their first and second derivatives in z.

    z = [theta0, t_1..t_k] (rad, s); n plans, k switching times each.

    Attributes
    ----------
    release_state : ndarray, shape (n, 4)
        x(T_f) (m, m, m/s, m/s).
    jacobian : ndarray, shape (n, 4, k + 1)
        d x(T_f) / d z: column 0 per rad, the others per s.
    hessian : ndarray, shape (n, 4, k + 1, k + 1)
        d^2 x(T_f) / d z^2 (per rad^2, rad s and s^2).
    """

    release_state: np.ndarray
    jacobian: np.ndarray
    hessian: np.ndarray


def _run_second_order(
    theta0, switch_times, v0: float, tau: float, t_final: float, omega: float, with_extremes: bool
):
    """:func:`_second_order_plans` of plans given as in :func:`hill_release_states`."""
    th = np.atleast_1d(np.asarray(theta0, dtype=float))
    switches = contiguous(np.asarray(switch_times, dtype=float).reshape(th.size, -1))
    start = contiguous(ejection_state(v0, th))
    d_start, d2_start = np.zeros_like(start), -start  # d(Eq. 23)/d theta0, and the second
    d_start[:, 2], d_start[:, 3] = -v0 * np.cos(th), v0 * np.sin(th)
    return _second_order_plans(
        start,
        d_start,
        contiguous(d2_start),
        switches,
        float(t_final),
        np.array([float(tau), float(omega)]),
        with_extremes,
        dop853.tableau(),
        ACCURATE.as_array(),
    )


def hill_release_hessian(
    theta0, switch_times, v0: float, tau: float, t_final: float, omega: float
) -> ReleaseHessian:
    """Release states with their Jacobian and second derivatives in z = [theta0, t_1..t_k].

    One integration per tension arc with the first- and second-order variational equations
    (:func:`_second_order_plans`; arguments as :func:`hill_release_states`, no reel-in speed cap);
    NaN for a plan through the orbiter.
    """
    states, jacobian, hessian, *_ = _run_second_order(
        theta0, switch_times, v0, tau, t_final, omega, False
    )
    return ReleaseHessian(states[-1], jacobian, hessian)


def _metrics_record(
    states, extremes, orbit: ReferenceOrbit, least_hold=None, tau: float = 1.0, cap: float = 0.0
) -> PlanMetrics:
    """The PlanMetrics of plans from their arc states and per-arc extremes (see :func:`_plans`).

    ``least_hold`` (n, k + 1): the least tension each arc's reels at the speed cap needed (inf
    without a reel), reported within tau. With a cap (m/s), an arc that outran it all the same
    (after its MAX_STRETCHES reels) reports that speed as its entry reel-in speed, so the limit
    on entry speeds rejects it.
    """
    entry = np.where(np.arange(extremes.shape[1]) % 2, -cable_rate(states[:-1]).T, -np.inf)
    if cap > 0.0:
        reel = extremes[..., _REEL]
        entry = np.where(reel > cap * (1.0 + 1e-6), np.maximum(entry, reel), entry)
    hold = np.full(entry.shape, tau) if least_hold is None else np.minimum(least_hold, tau)
    # Per arc, as trajectory.plan_extremes gives them: largest r, smallest r (the first arc's
    # without the ejection instant) and largest -r_dot (-inf on free arcs).
    per_arc = extremes[..., [_R_MAX, _R_MIN, _REEL]]
    tension = extremes[:, 1::2]
    rows = np.arange(tension.shape[0])
    peak = tension[rows, np.argmax(np.nan_to_num(tension[:, :, _REEL], nan=-np.inf), axis=1)]
    release = states[-1]
    gain, rate, sep = release_quantities(release, orbit)
    return PlanMetrics(
        release_state=release,
        delta_e=gain,
        max_tether_length=per_arc[..., 0].max(axis=1),
        max_reel_in_speed=np.maximum(peak[:, _REEL], 0.0),
        peak_reel_in_time=peak[:, _REEL_TIME],
        peak_reel_in_radius=peak[:, _REEL_RADIUS],
        min_separation_under_tension=tension[:, :, _R_MIN].min(axis=1),
        min_separation_after_exit=per_arc[..., 1].min(axis=1),
        arc_max_separation=per_arc[..., 0],
        arc_min_separation=per_arc[..., 1],
        arc_max_reel_in_speed=per_arc[..., 2],
        arc_entry_reel_in_speed=entry,
        arc_least_hold_tension=hold,
        release_cable_rate=rate,
        release_separation=sep,
    )


def hill_plan_metrics(
    theta0,
    switch_times,
    v0: float,
    tau: float,
    t_final: float,
    orbit: ReferenceOrbit,
    max_reel_speed: float = 0.0,
    tolerances: Tolerances = ACCURATE,
) -> PlanMetrics:
    """Release state and winch demands of a batch of plans under the Hill model (Eq. 3).

    The same arguments and record (``metrics.PlanMetrics``) as ``evaluation.plan_metrics``
    (the paper's model). Extremes on tension arcs are root-found on the dense output, on free
    arcs as in the paper's model (the same Clohessy-Wiltshire motion). A plan whose tension
    arc runs into the orbiter has NaN entries. ``max_reel_speed`` and ``tolerances`` as in
    :func:`hill_release_states` (at SCREENING the steps are long enough to miss an extreme
    between two roots of one step: a screen's ranking, not a plan's limits).
    """
    states, extremes, *_, least_hold = _run_plans(
        theta0,
        switch_times,
        v0,
        tau,
        t_final,
        orbit.omega,
        True,
        False,
        max_reel_speed,
        tolerances,
    )
    return _metrics_record(states, extremes, orbit, least_hold, tau, max_reel_speed)


def hill_plan_metrics_gradient(
    theta0, switch_times, v0: float, tau: float, t_final: float, orbit: ReferenceOrbit
) -> tuple:
    """The metrics of :func:`hill_plan_metrics` and their gradients in [theta0, t_1..t_k].

    One integration per tension arc with the variational equations (arguments and values as
    :func:`hill_plan_metrics`, to the bit). Each per-arc extreme G of a quantity g (r, or the
    reel-in speed -r_dot) at t* has, by the envelope theorem,

        d G / d z_m = grad g(x*) . S(t*)[:, m]  (+ grad g(x*) . f(x*) when t* = t_m)   (G1, G2)

    with S(t*) = d x(t*)/d z at fixed t* = Phi(t*, t_start) S(t_start+): Phi from the augmented
    state interpolated at t* on tension arcs, the Clohessy-Wiltshire transition (Eq. 9) on free
    arcs; S(t_start+) are the release Jacobian's rows chained to the arc start, jump of the
    vector field included. The second term is the motion of an extreme that sits at the arc's
    start or end switching time t_m (ejection and release are fixed).

    Returns
    -------
    metrics : PlanMetrics
    gradient : PlanMetricsGradient
        NaN for a plan through the orbiter.
    """
    states, extremes, jac, arc_grads, release_grads, *_ = _run_plans(
        theta0, switch_times, v0, tau, t_final, orbit.omega, True, True
    )
    metrics = _metrics_record(states, extremes, orbit, tau=tau)
    jacobian = np.ascontiguousarray(jac[:, :-1].transpose(0, 2, 1))
    gradient = PlanMetricsGradient(
        release_state=jacobian,
        delta_e=np.einsum("ni,nij->nj", delta_e_gradient(metrics.release_state, orbit), jacobian),
        release_cable_rate=release_grads[:, 1],
        release_separation=release_grads[:, 0],
        arc_max_separation=arc_grads[:, :, _R_MAX],
        arc_min_separation=arc_grads[:, :, _R_MIN],
        arc_max_reel_in_speed=arc_grads[:, :, _REEL],
    )
    return metrics, gradient


def hill_plan_metrics_hessian(
    theta0, switch_times, v0: float, tau: float, t_final: float, orbit: ReferenceOrbit
) -> tuple:
    """The metrics and gradients of :func:`hill_plan_metrics_gradient`, and their Hessians.

    One integration per tension arc with the first- and second-order variational equations
    (:func:`_second_order_plans`; the metrics are :func:`hill_plan_metrics`' to the bit). An
    extreme G = g(x(t*)) inside an arc has d^2 G/d z^2 = G_zz - G_tz G_tz^T / G_tt (t* moves
    with z), one at an arc end the Hessian of g at that end's state; Delta E's is
    S^T E'' S + sum_r E'_r T[r] (``orbit.delta_e_hessian_in``).

    Returns
    -------
    metrics : PlanMetrics
    gradient : PlanMetricsGradient
    hessian : PlanMetricsHessian
        NaN for a plan through the orbiter.
    """
    states, jac, hess, extremes, arc_grads, arc_hess, release_grads, release_hess, _ = (
        _run_second_order(theta0, switch_times, v0, tau, t_final, orbit.omega, True)
    )
    metrics = _metrics_record(states, extremes, orbit, tau=tau)
    slope = delta_e_gradient(metrics.release_state, orbit)
    gradient = PlanMetricsGradient(
        release_state=jac,
        delta_e=np.einsum("ni,nij->nj", slope, jac),
        release_cable_rate=release_grads[:, 1],
        release_separation=release_grads[:, 0],
        arc_max_separation=arc_grads[:, :, _R_MAX],
        arc_min_separation=arc_grads[:, :, _R_MIN],
        arc_max_reel_in_speed=arc_grads[:, :, _REEL],
    )
    hessian = PlanMetricsHessian(
        release_state=hess,
        delta_e=delta_e_hessian_in(metrics.release_state, jac, hess, orbit),
        release_cable_rate=release_hess[:, 1],
        release_separation=release_hess[:, 0],
        arc_max_separation=arc_hess[:, :, _R_MAX],
        arc_min_separation=arc_hess[:, :, _R_MIN],
        arc_max_reel_in_speed=arc_hess[:, :, _REEL],
    )
    return metrics, gradient, hessian
