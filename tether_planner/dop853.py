"""Dormand-Prince 8(5,3), compiled once, shared by every system the planner integrates numerically.

One implementation of the method, the step-size control and the dense output of
scipy's ``solve_ivp(method='DOP853')`` (Hairer, Norsett and Wanner, Solving ODEs I,
Sec. II.4-II.6 and II.10), generic over the right-hand side: the two-body check
(``two_body.py``) and the Hill-model tension arcs (``hill_arc.py``) pass their own
compiled right-hand side and, optionally, a compiled monitor that sees every
accepted step (the Hill arcs root-find their extremes on its dense output).

Conventions of the compiled functions:

* ``rhs(y, params, out)``: writes dy/dt (autonomous systems only) into ``out``;
  ``params`` is whatever the system needs (a float array here).
* ``monitor(params, t_old, h, y_old, y_new, k, tableau, work)``: called after
  each accepted step from t_old to t_old + h (s) with the step's stages ``k``
  (16, n): rows 0-12 filled (row 12 = f(y_new)), rows 13-15 free for
  :func:`dense_coefficients`; ``work`` is the monitor's own scratch and results. It returns
  True to stop the integration at the end of that step (an event inside it), else False.
* ``tableau``: the tuple from :func:`tableau`, the public class attributes of
  ``scipy.integrate.DOP853``, copied in ``dop853_tableau.py`` (importing scipy.integrate
  costs about 0.3 s, which a planner that never integrates should not pay).

A caller compiles its kernel (with ``compiled.jit``) around :func:`integrate`; the
functions here are inlined into it, and numba caches the result with the caller's
module. numba checks only that module's file for staleness: after an edit of this
file, touch ``two_body.py`` and ``hill_arc.py`` (or delete their ``__pycache__``
entries) so that their kernels recompile.
"""

from __future__ import annotations

import functools
import math

import numpy as np

from . import dop853_tableau
from .compiled import contiguous, jit

generic = functools.partial(jit, cache=False, inline="always")
"""Options of the functions that take the right-hand side and the monitor as arguments: compiled
inline into each caller, so the functions passed are compile-time constants there (passed as
runtime values, numba would embed their addresses and refuse to cache the caller). Through
``compiled.jit``,
so that a process running the ahead-of-time kernels does not import numba for them."""

SUCCESS, STEP_TOO_SMALL, TOO_MANY_STEPS = 0, 1, 2
"""Status codes of :func:`integrate`."""
MAX_STEPS = 10**7
"""Step limit of one integration: effectively none, as with ``solve_ivp``."""
N_STAGES = 12
"""Stages of one step; the 13th (first same as last) is f at the step's end."""
N_STAGES_EXTENDED = 16
"""Stages including the three extra ones of the 7th-order dense output."""
INTERPOLATOR_POWER = 7
"""Rows of the dense-output coefficients (scipy's ``Dop853DenseOutput.F``)."""
_SAFETY, _MIN_FACTOR, _MAX_FACTOR = 0.9, 0.2, 10.0
"""Step-size control of scipy's RungeKutta: safety factor and bounds of the step ratio."""
_ERROR_EXPONENT = -1.0 / 8.0
"""-1/(error estimator order + 1)."""


@functools.cache
def tableau() -> tuple:
    """The Dormand-Prince 8(5,3) coefficients (a, b, e3, e5, a_extra, d) as C-contiguous arrays.

    Shapes (12, 12), (12,), (13,), (13,), (3, 16), (4, 16): ``scipy.integrate.DOP853``'s
    A, B, E3, E5, A_EXTRA and D, as copied in ``dop853_tableau.py`` (checked against the class
    by the tests). The nodes C are not needed: the systems are autonomous.
    """
    c = dop853_tableau
    return tuple(
        contiguous(np.array(a, dtype=float)) for a in (c.A, c.B, c.E3, c.E5, c.A_EXTRA, c.D)
    )


@generic
def no_monitor(params, t_old, h, y_old, y_new, k, tableau, work):
    """A monitor that does nothing (for :func:`integrate` without per-step work)."""
    return False


@generic
def _rms(x, scale, n):
    """Root mean square of x[:n]/scale[:n]."""
    total = 0.0
    for i in range(n):
        total += (x[i] / scale[i]) ** 2
    return math.sqrt(total / n)


@generic
def _initial_step(rhs, params, y, f0, span, direction, rtol, atol, n_err, stage, f1, scale):
    """First step size (s): Hairer, Norsett and Wanner, Sec.

    II.4 (scipy's ``select_initial_step``), with the norm taken over the first n_err components.
    """
    for i in range(n_err):
        scale[i] = atol + abs(y[i]) * rtol
    d0, d1 = _rms(y, scale, n_err), _rms(f0, scale, n_err)
    h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
    h0 = min(h0, span)
    for i in range(y.size):
        stage[i] = y[i] + h0 * direction * f0[i]
    rhs(stage, params, f1)
    for i in range(n_err):
        stage[i] = f1[i] - f0[i]
    d2 = _rms(stage, scale, n_err) / h0
    h1 = (
        max(1e-6, h0 * 1e-3)
        if d1 <= 1e-15 and d2 <= 1e-15
        else (0.01 / max(d1, d2)) ** (1.0 / 8.0)
    )
    return min(100.0 * h0, h1, span)


@generic
def _error_norm(y, y_new, k, h_abs, rtol, atol, n_err, e3, e5):
    """Scipy's DOP853 error norm of a step over the first n_err components (< 1 accepts)."""
    err5, err3 = 0.0, 0.0
    for i in range(n_err):
        sc = atol + max(abs(y[i]), abs(y_new[i])) * rtol
        acc5, acc3 = 0.0, 0.0
        for j in range(N_STAGES + 1):
            acc5 += e5[j] * k[j, i]
            acc3 += e3[j] * k[j, i]
        err5 += (acc5 / sc) ** 2
        err3 += (acc3 / sc) ** 2
    if err5 == 0.0 and err3 == 0.0:
        return 0.0
    return h_abs * err5 / math.sqrt((err5 + 0.01 * err3) * n_err)


@generic
def integrate(
    rhs, monitor, params, work, y0, t_start, t_end, rtol, atol, n_err, max_steps, tableau
):
    """Integrate dy/dt = rhs(y) from t_start to t_end (s) with DOP853.

    Parameters
    ----------
    rhs, monitor, params, work, tableau
        As in the module docstring.
    y0 : ndarray, shape (n,)
        State at t_start.
    rtol, atol : float
        Tolerances of the local error estimate, atol + rtol |y_i| per component (units of y).
    n_err : int
        The error norm (and the initial-step norm) runs over the first n_err components only:
        variational equations appended after the state then follow the state's steps, so they
        are the exact derivative of the step sequence the state takes.
    max_steps : int
        Accepted steps allowed.

    Returns
    -------
    y : ndarray, shape (n,)
        State at t_end, or where the integration stopped (a failure, or the end of the step in
        which the monitor returned True).
    status : int
        SUCCESS, STEP_TOO_SMALL (the step fell below 10 ulp of t, or is NaN from a
        non-finite right-hand side) or TOO_MANY_STEPS.
    t : float
        Time reached (s).
    """
    a, b, e3, e5 = tableau[0], tableau[1], tableau[2], tableau[3]
    n = y0.size
    k = np.empty((N_STAGES_EXTENDED, n))
    y, y_new, stage, scale = y0.copy(), np.empty(n), np.empty(n), np.empty(n)
    direction = 1.0 if t_end >= t_start else -1.0
    span = abs(t_end - t_start)
    if span == 0.0:  # (the initial step would be 0/0)
        return y, SUCCESS, t_start
    rhs(y, params, k[0])
    h_abs = _initial_step(
        rhs, params, y, k[0], span, direction, rtol, atol, n_err, stage, k[1], scale
    )

    t, steps = t_start, 0
    while direction * (t - t_end) < 0.0:
        if steps == max_steps:
            return y, TOO_MANY_STEPS, t
        steps += 1
        min_step = 10.0 * abs(np.nextafter(t, direction * np.inf) - t)
        rejected = False
        while True:
            if not h_abs >= min_step:  # also for NaN (from a non-finite right-hand side)
                return y, STEP_TOO_SMALL, t
            t_new = t + h_abs * direction
            if direction * (t_new - t_end) > 0.0:
                t_new = t_end
            h = t_new - t
            h_abs = abs(h)
            for s in range(1, N_STAGES):
                for i in range(n):
                    acc = 0.0
                    for j in range(s):
                        acc += a[s, j] * k[j, i]
                    stage[i] = y[i] + h * acc
                rhs(stage, params, k[s])
            for i in range(n):
                acc = 0.0
                for j in range(N_STAGES):
                    acc += b[j] * k[j, i]
                y_new[i] = y[i] + h * acc
            rhs(y_new, params, k[N_STAGES])
            error = _error_norm(y, y_new, k, h_abs, rtol, atol, n_err, e3, e5)
            if error < 1.0:  # accepted (never for NaN)
                factor = (
                    _MAX_FACTOR
                    if error == 0.0
                    else min(_MAX_FACTOR, _SAFETY * error**_ERROR_EXPONENT)
                )
                h_abs *= min(1.0, factor) if rejected else factor
                break
            factor = _SAFETY * error**_ERROR_EXPONENT
            h_abs *= (
                _MIN_FACTOR if not factor > _MIN_FACTOR else factor
            )  # the minimum also for NaN
            rejected = True
        stop = monitor(params, t, h, y, y_new, k, tableau, work)
        t = t_new
        y[:] = y_new
        k[0, :] = k[N_STAGES]  # first same as last
        if stop:
            break
    return y, SUCCESS, t


@generic
def dense_coefficients(rhs, params, h, y_old, y_new, k, tableau, n, out):
    """Coefficients (7, n) of the 7th-order interpolant of the step just accepted, into ``out``.

    The first n components only (``rhs`` is called on n-component states for the three
    extra stages, which go to k[13:16, :n]); scipy's ``DOP853._dense_output_impl``.
    """
    a_extra, d = tableau[4], tableau[5]
    stage = np.empty(n)
    for s in range(N_STAGES_EXTENDED - N_STAGES - 1):
        row = N_STAGES + 1 + s
        for i in range(n):
            acc = 0.0
            for j in range(row):
                acc += a_extra[s, j] * k[j, i]
            stage[i] = y_old[i] + h * acc
        rhs(stage, params, k[row, :n])
    for i in range(n):
        delta = y_new[i] - y_old[i]
        out[0, i] = delta
        out[1, i] = h * k[0, i] - delta
        out[2, i] = 2.0 * delta - h * (k[N_STAGES, i] + k[0, i])
        for p in range(INTERPOLATOR_POWER - 3):
            acc = 0.0
            for j in range(N_STAGES_EXTENDED):
                acc += d[p, j] * k[j, i]
            out[3 + p, i] = h * acc


@generic
def dense_value(coefficients, y_old, x, out):
    """Interpolated state at the fraction x in [0, 1] of the step, into ``out``.

    As scipy's ``Dop853DenseOutput``.
    """
    for i in range(out.size):
        acc = 0.0
        for p in range(INTERPOLATOR_POWER - 1, -1, -1):
            acc += coefficients[p, i]
            acc *= x if (INTERPOLATOR_POWER - 1 - p) % 2 == 0 else 1.0 - x
        out[i] = y_old[i] + acc
