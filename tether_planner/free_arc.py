"""Zero-tension (free) arcs: Clohessy-Wiltshire motion, Eq. 7-9."""

from __future__ import annotations

import math

import numpy as np

from .compiled import contiguous, jit

_MAX_SEPARATION_NEWTON_STEPS = 6
_NEGLIGIBLE_STEP = 1e-6
"""Newton time step (s) below which :func:`free_arc_max_separation` stops refining."""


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
    out[1] = 6.0 * (s - psi) * rho + eta + 2.0 * (c - 1.0) / omega * rho_dot + (4.0 * s - 3.0 * psi) / omega * eta_dot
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
    return np.stack([
        x[..., 2],
        x[..., 3],
        2.0 * omega * x[..., 3] + 3.0 * omega**2 * x[..., 0],
        -2.0 * omega * x[..., 2],
    ], axis=-1)


def free_arc_max_separation(state, dt, omega: float, samples: int = 48):
    """Largest separation r over free arcs (m), shape (n,).

    Coarse samples of r along the arc, then Newton steps on d(r^2/2)/dt =
    rho rho_dot + eta eta_dot from the best sample; the end points count too.
    """
    x = np.atleast_2d(np.asarray(state, dtype=float))
    dt = np.broadcast_to(np.asarray(dt, dtype=float), x.shape[:1])
    u = dt[:, None] * np.linspace(0.0, 1.0, samples)[None, :]
    traj = propagate_free(x[:, None, :], u, omega)
    r2 = traj[..., 0] ** 2 + traj[..., 1] ** 2
    best = np.argmax(r2, axis=1)
    t = u[np.arange(x.shape[0]), best]
    for _ in range(_MAX_SEPARATION_NEWTON_STEPS):
        y = propagate_free(x, t, omega)
        g = y[:, 0] * y[:, 2] + y[:, 1] * y[:, 3]
        # d g/dt = |v|^2 + r . a with the accelerations of Eq. 7.
        gp = (y[:, 2] ** 2 + y[:, 3] ** 2 + y[:, 0] * (2.0 * omega * y[:, 3] + 3.0 * omega**2 * y[:, 0])
              + y[:, 1] * (-2.0 * omega * y[:, 2]))
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(gp < 0.0, g / gp, 0.0)
        t = np.minimum(np.maximum(t - step, 0.0), dt)
        # Newton converges quadratically at a maximum: once the steps are below a microsecond
        # the remaining change of r is far below rounding.
        if (np.abs(step) <= _NEGLIGIBLE_STEP).all():
            break
    y = propagate_free(x, t, omega)
    return np.sqrt(np.maximum(y[:, 0] ** 2 + y[:, 1] ** 2, r2.max(axis=1)))
