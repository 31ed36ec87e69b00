"""Zero-tension (free) arcs: Clohessy-Wiltshire motion, Eq. 7-9."""

from __future__ import annotations

import math

import numpy as np

from .compiled import contiguous, jit

_MAX_SEPARATION_NEWTON_STEPS = 6
_NEGLIGIBLE_STEP = 1e-6
"""Newton time step (s) below which :func:`free_arc_extremes_step` stops refining."""


def cw_transition_matrix(omega: float, dt):
    """State transition matrix Phi(t0 + dt, t0) of Eq. 9.

    Parameters
    ----------
    omega : float
        Orbital rate Omega (rad/s).
    dt : float or array_like, shape (n,)
        Propagation time t - t0 (s).

    Returns
    -------
    ndarray, shape (4, 4) or (n, 4, 4)
        Maps [rho, eta, rho_dot, eta_dot] (m, m, m/s, m/s) at t0 to t.
    """
    psi = omega * np.asarray(dt, dtype=float)
    s, c = np.sin(psi), np.cos(psi)
    phi = np.zeros(psi.shape + (4, 4))
    phi[..., 0, 0] = 4.0 - 3.0 * c
    phi[..., 0, 2] = s / omega
    phi[..., 0, 3] = 2.0 * (1.0 - c) / omega
    phi[..., 1, 0] = 6.0 * (s - psi)
    phi[..., 1, 1] = 1.0
    phi[..., 1, 2] = 2.0 * (c - 1.0) / omega
    phi[..., 1, 3] = (4.0 * s - 3.0 * psi) / omega
    phi[..., 2, 0] = 3.0 * omega * s
    phi[..., 2, 2] = c
    phi[..., 2, 3] = 2.0 * s
    phi[..., 3, 0] = 6.0 * omega * (c - 1.0)
    phi[..., 3, 2] = -2.0 * s
    phi[..., 3, 3] = 4.0 * c - 3.0
    return phi


@jit
def free_arc_step(x, dt, omega, out):
    """One free arc: the rotating-frame state x (4,) after dt (s) into ``out`` (4,), Eq. 8.

    The rows of Eq. 9 written out: cheaper than building the 4 x 4 matrix.
    """
    psi = omega * dt
    s, c = math.sin(psi), math.cos(psi)
    rho, eta, rho_dot, eta_dot = x[0], x[1], x[2], x[3]
    out[0] = (4.0 - 3.0 * c) * rho + s / omega * rho_dot + 2.0 * (1.0 - c) / omega * eta_dot
    out[1] = (
        6.0 * (s - psi) * rho
        + eta
        + 2.0 * (c - 1.0) / omega * rho_dot
        + (4.0 * s - 3.0 * psi) / omega * eta_dot
    )
    out[2] = 3.0 * omega * s * rho + c * rho_dot + 2.0 * s * eta_dot
    out[3] = 6.0 * omega * (c - 1.0) * rho - 2.0 * s * rho_dot + (4.0 * c - 3.0) * eta_dot


@jit
def _free_arcs(states, dts, omega):
    out = np.empty_like(states)
    for i in range(states.shape[0]):
        free_arc_step(states[i], dts[i], omega, out[i])
    return out


def propagate_free(state, dt, omega: float):
    """Propagate states over free arcs of duration ``dt`` (Eq. 8).

    Parameters
    ----------
    state : array_like, shape (..., 4)
        [rho, eta, rho_dot, eta_dot] (m, m, m/s, m/s).
    dt : float or array_like
        Arc duration (s), broadcast against ``state``'s leading axes.
    omega : float
        Orbital rate (rad/s).

    Returns
    -------
    ndarray, shape (broadcast of state's leading axes and dt) + (4,).
    """
    x = np.asarray(state, dtype=float)
    dt = np.asarray(dt, dtype=float)
    shape = np.broadcast_shapes(x.shape[:-1], dt.shape)
    flat_x = contiguous(np.broadcast_to(x, shape + (4,))).reshape(-1, 4)
    flat_dt = contiguous(np.broadcast_to(dt, shape)).ravel()
    return _free_arcs(flat_x, flat_dt, float(omega)).reshape(shape + (4,))


def free_arc_rhs(state, omega: float):
    """Right-hand side of Eq. 7 as a first-order system, shape like ``state``."""
    x = np.asarray(state, dtype=float)
    return np.stack(
        [
            x[..., 2],
            x[..., 3],
            2.0 * omega * x[..., 3] + 3.0 * omega**2 * x[..., 0],
            -2.0 * omega * x[..., 2],
        ],
        axis=-1,
    )


def free_arc_extremes(state, dt, omega: float, from_ejection: bool = False):
    """Largest and smallest separation r over free arcs (m), each shape (n,).

    Samples of r along the arc bracket the extremes, Newton steps on d(r^2/2)/dt =
    rho rho_dot + eta eta_dot refine them (:func:`free_arc_extremes_step`); the end
    points count too, the start point only when not ``from_ejection``.
    """
    x = contiguous(np.atleast_2d(np.asarray(state, dtype=float)))
    dt = contiguous(np.broadcast_to(np.asarray(dt, dtype=float), x.shape[:1]))
    out = _free_arc_extremes(x, dt, float(omega), bool(from_ejection))
    return out[:, 0], out[:, 1]


@jit
def _free_arc_extremes(states, dts, omega, from_ejection):
    out = np.empty((states.shape[0], 4))
    for i in range(states.shape[0]):
        free_arc_extremes_step(states[i], dts[i], omega, from_ejection, out[i])
    return out


_SAMPLES_PER_ORBIT = 24
"""Samples of g = d(r^2/2)/dt per orbit period (at least _MIN_EXTREME_SAMPLES per arc) that bracket
the extremes of a free arc. Along a Clohessy-Wiltshire arc g changes sign at most a few times per
orbit (r^2 is a trigonometric polynomial of degree 2 plus secular terms), and a close pass, however
brief, is one sign change of g from - to +, which the samples see."""
_MIN_EXTREME_SAMPLES = 5
"""Fewest samples of one free arc: a short arc has at most one extremum between two samples."""
_MAX_ORBITS = 1000.0
"""Orbits of one free arc beyond which the sampling stops growing.

A plan lasts at most 144 orbits of the shortest reference orbit; longer arcs only come from an
optimizer's wild trial point."""


@jit
def _radial_rate(x, t, omega, y):
    """G = d(r^2/2)/dt = rho rho_dot + eta eta_dot (m^2/s) at time t (s) of the arc from x.

    State into y.
    """
    free_arc_step(x, t, omega, y)
    return y[0] * y[2] + y[1] * y[3]


@jit
def _bracketed_extremum(x, a, b, omega, y):
    """r^2 (m^2) and the time (s) where g = d(r^2/2)/dt changes sign in [a, b] (s).

    Safeguarded Newton on g: the steps use dg/dt = |v|^2 + r . a with the accelerations of
    Eq. 7; a step that leaves the bracket is replaced by bisection, so the root is never lost.
    """
    g_a = _radial_rate(x, a, omega, y)
    t = 0.5 * (a + b)
    for _ in range(4 * _MAX_SEPARATION_NEWTON_STEPS):
        g = _radial_rate(x, t, omega, y)
        if (g < 0.0) == (g_a < 0.0):
            a, g_a = t, g
        else:
            b = t
        gp = (
            y[2] * y[2]
            + y[3] * y[3]
            + y[0] * (2.0 * omega * y[3] + 3.0 * omega * omega * y[0])
            - 2.0 * omega * y[1] * y[2]
        )
        t_new = t - g / gp if gp != 0.0 else 0.5 * (a + b)
        if not (a < t_new < b):
            t_new = 0.5 * (a + b)
        step = abs(t_new - t)
        t = t_new
        if step <= _NEGLIGIBLE_STEP:
            break
    free_arc_step(x, t, omega, y)
    return y[0] * y[0] + y[1] * y[1], t


@jit
def free_arc_extremes_step(x, dt, omega, from_ejection, out):
    """Extremes of r over one free arc from state x (4,) over dt (s), into ``out`` (4,).

    out = [largest r (m), smallest r (m), time of the largest, time of the smallest (s from the
    arc start)]. Samples of g = d(r^2/2)/dt bracket every interior extremum (a sign change of g
    between two samples), refined by :func:`_bracketed_extremum`; the end points count too, the
    start point only unless ``from_ejection`` (the first arc starts at the orbiter, r = 0,
    and the keep-out sphere counts from the payload's first exit of it). The times let
    ``hill_arc`` take the extremes' gradients (an extreme at an arc end moves with it).
    """
    orbits = (
        min(omega * dt / (2.0 * math.pi), _MAX_ORBITS) if dt > 0.0 else 0.0
    )  # False for NaN too
    samples = max(_MIN_EXTREME_SAMPLES, int(math.ceil(_SAMPLES_PER_ORBIT * orbits)) + 1)
    y = np.empty(4)
    free_arc_step(x, dt, omega, y)
    r2_end = y[0] * y[0] + y[1] * y[1]
    r2_start = x[0] * x[0] + x[1] * x[1]
    r2_max, t_max = (r2_end, dt) if r2_end > r2_start else (r2_start, 0.0)
    r2_min, t_min = (r2_end, dt) if from_ejection or r2_end < r2_start else (r2_start, 0.0)
    t_prev = 0.0
    g_prev = x[0] * x[2] + x[1] * x[3]
    for j in range(1, samples):
        t = dt * j / (samples - 1)
        g = _radial_rate(x, t, omega, y)
        if g_prev > 0.0 and g <= 0.0:
            r2, t_root = _bracketed_extremum(x, t_prev, t, omega, y)
            if r2 > r2_max:
                r2_max, t_max = r2, t_root
        elif g_prev < 0.0 and g >= 0.0:
            r2, t_root = _bracketed_extremum(x, t_prev, t, omega, y)
            if r2 < r2_min:
                r2_min, t_min = r2, t_root
        t_prev, g_prev = t, g
    out[0], out[1] = math.sqrt(r2_max), math.sqrt(r2_min)
    out[2], out[3] = t_max, t_min
