"""Full-tension arcs: the analytic solution of Eq. 11-22.

Under full tension the payload moves, in nonrotating axes centred on the orbiter,
under a central attraction of constant magnitude tau (Eq. 11); the gravity-gradient
part of the Omega^2 terms is neglected, as in the paper. The motion has the energy
and angular-momentum integrals epsilon (Eq. 12) and h (Eq. 13); r oscillates between
the perishuttle radius beta and the aposhuttle radius alpha, roots of the cubic
-2 tau r^3 + 2 epsilon r^2 - h^2 (Eq. 14). Time and polar angle are elliptic
integrals of the auxiliary angle phi (Eq. 15, 16, 20).

Everything here is vectorised over a leading batch axis so the optimizer can
evaluate a whole finite-difference stencil in one call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.special import elliprd, elliprf, elliprj

RADIAL_BETA_RATIO = 1e-11
"""Below this perishuttle/aposhuttle ratio beta/alpha the arc is treated as radial.

For h -> 0 the elliptic parametrisation degenerates (m -> 1); the payload then
passes straight through the orbiter (deflection ~ beta/alpha), which the exact
radial solution reproduces to O(beta) in position.
"""

_NEWTON_MAX_ITER = 60


@dataclass(frozen=True)
class ShuttleElements:
    """The "orbital elements" of a full-tension arc (arrays of shape (n,)).

    Attributes
    ----------
    tau : float
        Tether acceleration tau+ (m/s^2).
    epsilon : ndarray
        Energy integral, Eq. 12 (m^2/s^2).
    h : ndarray
        Angular momentum r^2 theta_dot, Eq. 13 (m^2/s); positive counterclockwise
        in the (rho, eta) plane.
    alpha, beta, delta : ndarray
        Roots of the cubic of Eq. 14: aposhuttle, perishuttle (m) and the negative root (m).
    m : ndarray
        Elliptic parameter (alpha - beta)/(alpha - delta), dimensionless.
    m_complement : ndarray
        1 - m = (beta - delta)/(alpha - delta), computed without cancellation.
    c1, c2, c3 : ndarray
        Coefficients of Eq. 18 (s).
    period : ndarray
        Perishuttle-to-perishuttle period, Eq. 19 (s).
    """

    tau: float
    epsilon: np.ndarray
    h: np.ndarray
    alpha: np.ndarray
    beta: np.ndarray
    delta: np.ndarray
    m: np.ndarray
    m_complement: np.ndarray
    c1: np.ndarray
    c2: np.ndarray
    c3: np.ndarray
    period: np.ndarray


_SQRT2 = math.sqrt(2.0)


def cubic_roots(epsilon, h, tau: float):
    """Roots alpha >= beta >= 0 >= delta of -2 tau r^3 + 2 epsilon r^2 - h^2 (m).

    The largest root comes from the trigonometric formula; beta and delta from
    the exact relations beta + delta = epsilon/tau - alpha and
    alpha*beta*delta = -h^2/(2 tau), each chosen to avoid cancellation.
    """
    p = np.asarray(epsilon, dtype=float) / tau
    q = np.asarray(h, dtype=float) ** 2 / (2.0 * tau)
    with np.errstate(divide="ignore", invalid="ignore"):
        return _cubic_roots(p, q)


def _cubic_roots(p, q):
    """:func:`cubic_roots` from p = epsilon/tau (m) and q = h^2/(2 tau) (m^3).

    The caller silences floating-point warnings (p = 0 divides by zero).
    """
    x = 27.0 * q / (2.0 * p**3)
    # np.clip costs several times np.minimum(np.maximum()) on small arrays.
    angle = 2.0 * np.arcsin(np.sqrt(np.minimum(np.maximum(0.5 * x, 0.0), 1.0)))
    sum_rest = (4.0 * p / 3.0) * np.sin(angle / 6.0) ** 2
    alpha = p - sum_rest
    beta = 0.5 * (sum_rest + np.sqrt(sum_rest**2 + 4.0 * q / alpha))
    delta = np.where(beta > 0.0, -q / (alpha * beta), 0.0)
    at_rest = p <= 0.0
    if at_rest.any():  # ndarray methods skip np.any's dispatch, which costs as much as the test
        alpha, beta, delta = (np.where(at_rest, 0.0, v) for v in (alpha, beta, delta))
    return alpha, beta, delta


def _complete(m, m_complement):
    """Complete integrals K(m) and E(m)."""
    k = elliprf(0.0, m_complement, 1.0)
    return k, k - (m / 3.0) * elliprd(0.0, m_complement, 1.0)


def shuttle_elements(radius, radial_speed, h, tau: float) -> ShuttleElements:
    """Elements of full-tension arcs from r (m), r_dot (m/s) and h (m^2/s), Eq. 12-19."""
    with np.errstate(divide="ignore", invalid="ignore"):
        return _elements(np.asarray(radius, dtype=float), np.asarray(radial_speed, dtype=float),
                         np.asarray(h, dtype=float), tau)[0]


def _elements(r, rdot, h, tau: float):
    """:func:`shuttle_elements` and K(m) (dimensionless), which Eq. 20 needs again.

    Takes float arrays; the caller silences floating-point warnings (r = 0, h = 0).
    """
    rdot2 = rdot**2
    epsilon = np.where(r > 0.0, 0.5 * (rdot2 + (h / r) ** 2) + tau * r, 0.5 * rdot2)
    alpha, beta, delta = _cubic_roots(epsilon / tau, h**2 / (2.0 * tau))
    span = alpha - delta
    m = (alpha - beta) / span
    mc = (beta - delta) / span
    c1 = _SQRT2 * np.sqrt(span / tau)
    c2 = -0.5 * m * c1
    c3 = _SQRT2 * delta / np.sqrt(tau * span)
    k, e = _complete(m, mc)
    period = 2.0 * c1 * e + 2.0 * c3 * k
    return ShuttleElements(tau, epsilon, h, alpha, beta, delta, m, mc, c1, c2, c3, period), k


def _time_scale(el: ShuttleElements):
    """sqrt(2) / sqrt(tau (alpha - delta)) (s/m), the factor shared by Eq. 16, 20 and 22."""
    return _SQRT2 / np.sqrt(el.tau * (el.alpha - el.delta))


def _reduce(phi):
    """(x, upper): x = min(phi, pi - phi) in [0, pi/2] (rad) and whether phi > pi/2."""
    upper = phi > 0.5 * np.pi
    return np.where(upper, np.pi - phi, phi), upper


def _time_integral(s, s2, c2, d2, beta, rd_coef, scale):
    """t - T_o for phi in [0, pi/2] in a cancellation-free form of Eq. 16 (s).

    Takes s = sin(phi), s2 = s^2, c2 = cos(phi)^2, d2 = Delta^2 = c2 + (1 - m) s2,
    rd_coef = m (beta - delta)/3 (m) and scale = sqrt(2)/sqrt(tau (alpha - delta)) (s/m).

    Eq. 16's terms c1 E and c2 sin(2 phi)/Delta nearly cancel when 1 - m is small
    (small h), which costs a relative precision alpha/beta in t and in the
    velocities near perishuttle. Integrating dt/dphi = sqrt(2) r / (sqrt(tau (alpha
    - delta)) Delta) with r/Delta = beta/Delta + m (beta - delta) sin^2/Delta^3 gives
    the same function as a sum of positive terms,
    sqrt(2)/sqrt(tau (alpha - delta)) [beta F(phi|m) + m (beta - delta) s^3 R_D(c^2, 1, Delta^2)/3].
    """
    return scale * (beta * s * elliprf(c2, d2, 1.0) + rd_coef * (s * s2) * elliprd(c2, 1.0, d2))


def _time_of_reduced(x, upper, el: ShuttleElements, scale):
    """t - T_o (s) at phi = x (upper False) or pi - x (upper True), x in [0, pi/2]."""
    s = np.sin(x)
    s2, c2 = s * s, np.cos(x) ** 2
    t = _time_integral(s, s2, c2, c2 + el.m_complement * s2, el.beta, el.m * (el.beta - el.delta) / 3.0, scale)
    return np.where(upper, el.period - t, t)


def time_since_perishuttle(phi, el: ShuttleElements):
    """t - T_o as a function of the auxiliary angle phi in [0, pi], Eq. 16 (s).

    Evaluated as :func:`_time_integral` on [0, pi/2] and by the symmetry
    t(pi - phi) = T - t(phi) beyond, with T the period of Eq. 19.
    """
    x, upper = _reduce(np.asarray(phi, dtype=float))
    return _time_of_reduced(x, upper, el, _time_scale(el))


def dt_dphi(phi, el: ShuttleElements):
    """Derivative of Eq. 16 with respect to phi, Eq. 22 (s/rad).

    Eq. 22 simplifies to sqrt(2) r(phi) / (sqrt(tau (alpha - delta)) Delta(phi)); this
    form has no cancellation near perishuttle when 1 - m is small.
    """
    d = np.sqrt(np.cos(phi) ** 2 + el.m_complement * np.sin(phi) ** 2)
    return _time_scale(el) * radius_of_phi(phi, el) / d


def radius_of_phi(phi, el: ShuttleElements):
    """Separation r(phi), Eq. 15 (m)."""
    s2 = np.sin(phi) ** 2
    return (el.beta - el.m * el.delta * s2) / (np.cos(phi) ** 2 + el.m_complement * s2)


def _angle_per_h(x, el: ShuttleElements, scale, k):
    """(theta - theta_o)/h of Eq. 20 at phi = x in [0, pi/2] and at phi = pi/2 (rad s/m^2).

    Only F and Pi enter Eq. 20, so E is not computed; K comes from the elements.
    Beyond pi/2 the angle follows by symmetry: A(pi - x) = 2 A(pi/2) - A(x).
    """
    n = el.delta * el.m / el.beta
    s = np.sin(x)
    s2 = s * s
    c2 = np.cos(x) ** 2
    d2 = c2 + el.m_complement * s2
    f = s * elliprf(c2, d2, 1.0)
    p = f + (n / 3.0) * s * s2 * elliprj(c2, d2, 1.0, 1.0 - n * s2)
    p_complete = k + (n / 3.0) * elliprj(0.0, el.m_complement, 1.0, 1.0 - n)
    coef = scale / (el.beta * el.delta)
    return (coef * (el.beta * f + (el.delta - el.beta) * p),
            coef * (el.beta * k + (el.delta - el.beta) * p_complete))


def angle_since_perishuttle(phi, el: ShuttleElements):
    """theta - theta_o for phi in [0, pi], Eq. 20 (rad).

    Eq. 20 as printed omits the factor h that comes from theta_dot = h/r^2; with it
    the angle is signed like h (counterclockwise positive).
    """
    x, upper = _reduce(np.asarray(phi, dtype=float))
    with np.errstate(divide="ignore", invalid="ignore"):
        a, a_half = _angle_per_h(x, el, _time_scale(el), _complete(el.m, el.m_complement)[0])
        return el.h * np.where(upper, 2.0 * a_half - a, a)


def phase_of_state(radius, radial_speed, el: ShuttleElements):
    """Auxiliary angle phi in [0, pi) of a state on the arc, inverse of Eq. 15.

    Near an apsis r(phi) is flat, so phi is taken from the distances to both apses,
    the smaller one obtained from r_dot^2 r^2 = 2 tau (alpha - r)(r - beta)(r - delta)
    rather than by subtraction.
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        return _phase(np.asarray(radius, dtype=float), np.asarray(radial_speed, dtype=float), el)


def _phase(r, rdot, el: ShuttleElements):
    """:func:`phase_of_state` for float arrays; the caller silences floating-point warnings."""
    width = el.alpha - el.beta
    product = np.minimum(np.maximum(rdot**2 * r**2 / (2.0 * el.tau * (r - el.delta)), 0.0), 0.25 * width**2)
    small = 2.0 * product / (width + np.sqrt(np.maximum(width**2 - 4.0 * product, 0.0)))
    small = np.where(width > 0.0, small, 0.0)
    near_peri = r <= 0.5 * (el.alpha + el.beta)
    d_peri = np.where(near_peri, small, width - small)
    d_apo = np.where(near_peri, width - small, small)
    phi = np.arctan2(np.sqrt(d_peri * (el.alpha - el.delta)), np.sqrt(d_apo * (el.beta - el.delta)))
    return np.where(rdot < 0.0, np.pi - phi, phi)


_TABLE_NODES = np.linspace(0.0, 0.5 * np.pi, 5)
"""Phases (rad) of the starter table of :func:`_solve_reduced`; t is known at both ends."""


def solve_phase(t_reduced, el: ShuttleElements):
    """Solve Eq. 16 for phi in [0, pi] given t - T_o in [0, period) (s).

    By the symmetry t(pi - phi) = T - t(phi) the root is found on [0, pi/2]
    (:func:`_solve_reduced`) and reflected.
    """
    target = np.asarray(t_reduced, dtype=float)
    upper = target > 0.5 * el.period
    with np.errstate(divide="ignore", invalid="ignore"):
        x = _solve_reduced(np.where(upper, el.period - target, target), el, _time_scale(el))
    return np.where(upper, np.pi - x, x)


def _solve_reduced(target, el: ShuttleElements, scale):
    """phi in [0, pi/2] (rad) with t(phi) = target in [0, period/2] (s), Eq. 16.

    t(phi) is strictly increasing. A 5-point table of t(phi) per element brackets
    the root (eccentric arcs make t(phi) far from linear, which would cost a
    plain Newton start many bisections); safeguarded Halley steps, whose first and
    second derivatives come without further elliptic integrals, then converge
    in two or three steps inside that bracket.
    """
    beta, delta, m, mc = el.beta, el.delta, el.m, el.m_complement
    rd_coef = m * (beta - delta) / 3.0
    inner = _TABLE_NODES[1:-1]
    s_in, c2_in = np.sin(inner), np.cos(inner) ** 2
    col = (slice(None), None)
    table = _time_integral(s_in, s_in * s_in, c2_in, c2_in + mc[col] * (s_in * s_in), beta[col], rd_coef[col],
                           scale[col])
    j = np.count_nonzero(table <= target[:, None], axis=1)
    table = np.concatenate([np.zeros_like(target)[:, None], table, 0.5 * el.period[:, None]], axis=1)
    rows = np.arange(target.size)
    t_lo, t_hi = table[rows, j], table[rows, np.minimum(j + 1, 4)]
    lo, hi = _TABLE_NODES[j], _TABLE_NODES[np.minimum(j + 1, 4)]
    frac = np.where(t_hi > t_lo, (target - t_lo) / (t_hi - t_lo), 0.5)
    x = lo + np.minimum(np.maximum(frac, 0.0), 1.0) * (hi - lo)
    tolerance = 1e-15 * el.period
    m_delta, two_delta = m * delta, 2.0 * delta
    for _ in range(_NEWTON_MAX_ITER):
        s, c = np.sin(x), np.cos(x)
        s2, c2 = s * s, c * c
        d2 = c2 + mc * s2
        residual = _time_integral(s, s2, c2, d2, beta, rd_coef, scale) - target
        lo = np.where(residual <= 0.0, x, lo)
        hi = np.where(residual >= 0.0, x, hi)
        # dt/dphi = scale N / Delta^3 with N = r Delta^2 = beta - m delta s^2 (Eq. 15 and 22);
        # ratio = (d2t/dphi2) / (dt/dphi) = m s c (3 N - 2 delta Delta^2) / (Delta^2 N).
        numerator = beta - m_delta * s2
        rate = scale * numerator / (d2 * np.sqrt(d2))
        ratio = m * s * c * (3.0 * numerator - two_delta * d2) / (d2 * numerator)
        newton = residual / rate
        # Halley's correction, bounded so that a poor start degrades to a damped Newton step.
        trial = x - newton / np.minimum(np.maximum(1.0 - 0.5 * newton * ratio, 0.5), 2.0)
        new_x = np.where((trial >= lo) & (trial <= hi), trial, 0.5 * (lo + hi))
        # Rounding makes the last steps dither by an ulp or two: stop there.
        done = (np.abs(new_x - x) <= 4e-15) | (np.abs(residual) <= tolerance) | (hi - lo <= 4e-15)
        x = new_x
        if done.all():
            break
    return x


class _ArcRun(NamedTuple):
    """One batch of full-tension arcs: end states and what the start determines."""

    end: np.ndarray
    """Rotating-frame states at the arc ends, shape (n, 4)."""
    el: ShuttleElements
    r0: np.ndarray
    """Start separation (m)."""
    rdot0: np.ndarray
    """Start radial speed (m/s)."""
    phi0: np.ndarray
    """Start phase of Eq. 15 (rad); meaningless where ``radial``."""
    t0: np.ndarray
    """Start time since perishuttle, Eq. 16 (s); meaningless where ``radial``."""
    radial: np.ndarray
    """Arcs treated as straight lines through the orbiter (bool)."""


def _polar(position, velocity):
    r = np.hypot(position[..., 0], position[..., 1])
    h = position[..., 0] * velocity[..., 1] - position[..., 1] * velocity[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        rdot = np.where(r > 0.0, (position[..., 0] * velocity[..., 0] + position[..., 1] * velocity[..., 1]) / r,
                        np.hypot(velocity[..., 0], velocity[..., 1]))
    return r, rdot, h


def _elliptic_end(theta, dt, el: ShuttleElements, k, phi0, t0, omega: float):
    """Rotating-frame end states (n, 4) of elliptic arcs started at polar angle theta (rad).

    Works in polar form throughout: the end's r, r_dot and r theta_dot are
    turned into rotating-frame components in one step, without the Cartesian
    nonrotating state in between.
    """
    scale = _time_scale(el)
    elapsed = t0 + dt
    revolutions = np.floor(elapsed / el.period)
    t_reduced = np.minimum(np.maximum(elapsed - revolutions * el.period, 0.0), el.period)
    upper = t_reduced > 0.5 * el.period
    x = _solve_reduced(np.where(upper, el.period - t_reduced, t_reduced), el, scale)
    x0, upper0 = _reduce(phi0)
    # One evaluation of Eq. 20 for the start and end phases; the half turn comes with it.
    a, a_half = _angle_per_h(np.stack([x0, x]), el, scale, k)
    a0 = np.where(upper0, 2.0 * a_half - a[0], a[0])
    a1 = np.where(upper, 2.0 * a_half - a[1], a[1])
    theta_rot = theta + el.h * (a1 - a0 + revolutions * (2.0 * a_half)) - omega * dt
    s = np.sin(x)
    c = np.where(upper, -1.0, 1.0) * np.cos(x)  # cos(phi), phi = pi - x on the upper half
    s2 = s * s
    d2 = c * c + el.m_complement * s2
    numerator = el.beta - el.m * el.delta * s2
    radius = numerator / d2
    # r_dot = (dr/dphi) / (dt/dphi) with Eq. 15 and Eq. 22.
    radial_speed = 2.0 * el.m * (el.beta - el.delta) * s * c / (scale * numerator * np.sqrt(d2))
    # The frame turns at omega: the rotating-frame transverse speed is h/r - omega r.
    transverse = el.h / radius - omega * radius
    ct, st = np.cos(theta_rot), np.sin(theta_rot)
    return np.stack([radius * ct, radius * st, radial_speed * ct - transverse * st,
                     radial_speed * st + transverse * ct], axis=-1)


def _radial_end(x, dt, tau: float, omega: float):
    """Rotating-frame end states of radial (h = 0) arcs, via the nonrotating axes."""
    pos, vel = rotating_to_inertial(x, omega)
    pos, vel = _propagate_radial(pos, vel, dt, tau)
    return inertial_to_rotating(pos, vel, dt, omega)


def _tension_arc(x, dt, tau: float, omega: float) -> _ArcRun:
    """Full-tension arcs from rotating-frame states x (n, 4) over dt (n,) (s).

    Nonrotating axes are taken to coincide with the rotating ones at the start,
    so position is shared and only the velocity gains omega x r.
    """
    rho, eta = x[:, 0], x[:, 1]
    vx, vy = x[:, 2] - omega * eta, x[:, 3] + omega * rho
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.hypot(rho, eta)
        h = rho * vy - eta * vx
        rdot = (rho * vx + eta * vy) / r
        if not (r > 0.0).all():
            rdot = np.where(r > 0.0, rdot, np.hypot(vx, vy))
        el, k = _elements(r, rdot, h, tau)
        radial = el.beta <= RADIAL_BETA_RATIO * el.alpha
        phi0 = _phase(r, rdot, el)
        x0, upper0 = _reduce(phi0)
        t0 = _time_of_reduced(x0, upper0, el, _time_scale(el))
        theta = np.arctan2(eta, rho)
        if not radial.any():
            end = _elliptic_end(theta, dt, el, k, phi0, t0, omega)
        else:
            end = np.empty_like(x)
            end[radial] = _radial_end(x[radial], dt[radial], tau, omega)
            ell = ~radial
            if np.any(ell):
                end[ell] = _elliptic_end(theta[ell], dt[ell], _take(el, ell), k[ell], phi0[ell], t0[ell], omega)
    # The frame round trip is not exact in floating point; a zero-length arc must be.
    end = np.where((dt == 0.0)[:, None], x, end)
    return _ArcRun(end, el, r, rdot, phi0, t0, radial)


_ELEMENT_ARRAYS = ("epsilon", "h", "alpha", "beta", "delta", "m", "m_complement", "c1", "c2", "c3", "period")


def _take(el: ShuttleElements, mask) -> ShuttleElements:
    """The elements of the arcs selected by a boolean mask."""
    return ShuttleElements(el.tau, *(np.asarray(getattr(el, f))[mask] for f in _ELEMENT_ARRAYS))


def _propagate_radial(position, velocity, dt, tau):
    """Exact motion along a line through the orbiter (h = 0): s_ddot = -tau sign(s)."""
    r, rdot, _ = _polar(position, velocity)
    speed = np.hypot(velocity[..., 0], velocity[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        direction = np.where((r > 0.0)[..., None], position / r[..., None], velocity / speed[..., None])
    direction = np.where(np.isfinite(direction), direction, 0.0)
    v_center = np.sqrt(rdot**2 + 2.0 * tau * r)
    half = 2.0 * v_center / tau
    phase = np.mod((v_center - rdot) / tau + dt, 2.0 * half) if np.any(half > 0) else np.zeros_like(r)
    with np.errstate(invalid="ignore"):
        phase = np.where(half > 0.0, phase, 0.0)
    second = phase > half
    tp = np.where(second, phase - half, phase)
    sign = np.where(second, -1.0, 1.0)
    s = sign * (v_center * tp - 0.5 * tau * tp**2)
    sdot = sign * (v_center - tau * tp)
    return s[..., None] * direction, sdot[..., None] * direction


def propagate_tension_inertial(position, velocity, dt, tau: float):
    """Propagate full-tension arcs in nonrotating axes (Eq. 11).

    Parameters
    ----------
    position, velocity : array_like, shape (n, 2)
        Payload relative to the orbiter (m, m/s), nonrotating axes.
    dt : array_like, shape (n,)
        Arc duration (s), >= 0.
    tau : float
        Tether acceleration tau+ (m/s^2), > 0.

    Returns
    -------
    position, velocity : ndarray, shape (n, 2)
    """
    pos = np.atleast_2d(np.asarray(position, dtype=float))
    vel = np.atleast_2d(np.asarray(velocity, dtype=float))
    dt = np.broadcast_to(np.asarray(dt, dtype=float), pos.shape[:1])
    # Axes that do not rotate are the rotating frame with omega = 0.
    end = _tension_arc(np.concatenate([pos, vel], axis=1), dt, tau, 0.0).end
    return end[:, :2], end[:, 2:]


def rotating_to_inertial(state, omega: float):
    """[rho, eta, rho_dot, eta_dot] -> nonrotating position and velocity at the same instant."""
    x = np.atleast_2d(np.asarray(state, dtype=float))
    pos = x[:, :2].copy()
    vel = np.stack([x[:, 2] - omega * x[:, 1], x[:, 3] + omega * x[:, 0]], axis=-1)
    return pos, vel


def inertial_to_rotating(position, velocity, elapsed, omega: float):
    """Nonrotating position/velocity, ``elapsed`` (s) after the axes coincided, -> rotating state."""
    angle = -omega * np.asarray(elapsed, dtype=float)
    c, s = np.cos(angle), np.sin(angle)
    rho = c * position[:, 0] - s * position[:, 1]
    eta = s * position[:, 0] + c * position[:, 1]
    v_rho = c * velocity[:, 0] - s * velocity[:, 1]
    v_eta = s * velocity[:, 0] + c * velocity[:, 1]
    return np.stack([rho, eta, v_rho + omega * eta, v_eta - omega * rho], axis=-1)


def propagate_tension(state, dt, tau: float, omega: float):
    """Propagate rotating-frame states over full-tension arcs of duration ``dt``.

    Parameters
    ----------
    state : array_like, shape (4,) or (n, 4)
        [rho, eta, rho_dot, eta_dot] (m, m, m/s, m/s).
    dt : float or array_like, shape (n,)
        Arc duration (s), >= 0.
    tau : float
        Tether acceleration tau+ (m/s^2).
    omega : float
        Orbital rate Omega (rad/s).

    Returns
    -------
    ndarray, shape (n, 4), or (4,) when both inputs are single.
    """
    x = np.asarray(state, dtype=float)
    dt_arr = np.asarray(dt, dtype=float)
    if x.ndim == 2 and dt_arr.shape == x.shape[:1]:
        return _tension_arc(x, dt_arr, tau, omega).end
    n = max(np.atleast_2d(x).shape[0], dt_arr.size)
    x2 = np.broadcast_to(np.atleast_2d(x), (n, 4))
    dt_b = np.broadcast_to(dt_arr.reshape(-1), (n,))
    out = _tension_arc(x2, dt_b, tau, omega).end
    return out[0] if (x.ndim == 1 and dt_arr.ndim == 0) else out


def tension_arc_rhs(state, tau: float, omega: float):
    """The paper's tension-arc model in the rotating frame (Eq. 3 without gravity gradient).

    Coriolis and centrifugal terms are kept, the gravity-gradient part of the
    Omega^2 terms is dropped: this is the rotating-frame form of Eq. 11.
    """
    x = np.asarray(state, dtype=float)
    r = np.hypot(x[..., 0], x[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        ux = np.where(r > 0, x[..., 0] / r, 0.0)
        uy = np.where(r > 0, x[..., 1] / r, 0.0)
    return np.stack([
        x[..., 2],
        x[..., 3],
        2.0 * omega * x[..., 3] + omega**2 * x[..., 0] - tau * ux,
        -2.0 * omega * x[..., 2] + omega**2 * x[..., 1] - tau * uy,
    ], axis=-1)


def peak_reel_in_radius(h, tau: float):
    """Separation at which the reel-in speed -r_dot peaks, r = (h^2/tau)^(1/3), Eq. 30 (m)."""
    return np.cbrt(np.asarray(h, dtype=float) ** 2 / tau)


def _first_after(event_time, start_time, period):
    """Delay from start_time to the next occurrence of a periodic event (s)."""
    with np.errstate(invalid="ignore"):
        return np.where(period > 0.0, np.mod(event_time - start_time, period), np.inf)


def tension_arc_extremes(state, dt, tau: float, omega: float):
    """Extremes of r and of the reel-in speed -r_dot over full-tension arcs.

    Parameters
    ----------
    state : array_like, shape (n, 4)
        Rotating-frame states at the start of the arcs.
    dt : array_like, shape (n,)
        Arc durations (s).
    tau, omega : float
        Tether acceleration (m/s^2) and orbit rate (rad/s).

    Returns
    -------
    dict of ndarray, shape (n,)
        ``r_max``, ``r_min`` (m); ``reel_max`` (m/s, the largest -r_dot, which is
        the interior peak of Eq. 30 when the arc passes it inward), ``reel_time``
        (s after the arc start) and ``reel_radius`` (m) of that peak.
    """
    x = np.atleast_2d(np.asarray(state, dtype=float))
    dt = np.broadcast_to(np.asarray(dt, dtype=float), x.shape[:1])
    return tension_arc_end_and_extremes(x, dt, tau, omega)[1]


def tension_arc_end_and_extremes(state, dt, tau: float, omega: float):
    """End states and extremes of full-tension arcs from one propagation.

    Parameters
    ----------
    state : ndarray, shape (n, 4)
        Rotating-frame states at the start of the arcs (m, m, m/s, m/s).
    dt : ndarray, shape (n,)
        Arc durations (s), >= 0.
    tau, omega : float
        Tether acceleration (m/s^2) and orbit rate (rad/s).

    Returns
    -------
    end : ndarray, shape (n, 4)
        As :func:`propagate_tension`.
    extremes : dict of ndarray, shape (n,)
        As :func:`tension_arc_extremes`.
    """
    run = _tension_arc(state, dt, tau, omega)
    end, el, r0, rdot0, _, t0, radial = run
    h = el.h
    r1 = np.hypot(end[:, 0], end[:, 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        # r_dot is the same in rotating and nonrotating axes (at r = 0 it is the speed).
        rdot1 = np.where(r1 > 0.0, (end[:, 0] * end[:, 2] + end[:, 1] * end[:, 3]) / r1,
                         np.hypot(end[:, 2], end[:, 3]))
        # Elliptic arcs: perishuttle at reduced time 0, aposhuttle at T/2, peak inward at t(phi*).
        r_star = peak_reel_in_radius(h, tau)
        v_star = np.sqrt(np.maximum(2.0 * el.epsilon - 2.0 * tau * r_star - (h / r_star) ** 2, 0.0))
        t_star = time_since_perishuttle(phase_of_state(r_star, -v_star, el), el)
        to_peri = _first_after(0.0, t0, el.period)
        to_apo = _first_after(0.5 * el.period, t0, el.period)
        to_peak = _first_after(t_star, t0, el.period)
        # Radial arcs: the bounce phase, origin passages at 0 and half a period.
        v_c = np.sqrt(rdot0**2 + 2.0 * tau * r0)
        bounce = 4.0 * v_c / tau
        tp0 = (v_c - rdot0) / tau
        rad_to_origin = np.minimum(_first_after(0.0, tp0, bounce), _first_after(0.5 * bounce, tp0, bounce))
        rad_to_apex = np.minimum(_first_after(0.25 * bounce, tp0, bounce), _first_after(0.75 * bounce, tp0, bounce))
    to_peri = np.where(radial, rad_to_origin, to_peri)
    to_apo = np.where(radial, rad_to_apex, to_apo)
    # A radial arc starting at the orbiter leaves it outbound: its reel-in peak is the next arrival.
    rad_to_arrival = np.where(rad_to_origin > 0.0, rad_to_origin, 0.5 * bounce)
    to_peak = np.where(radial, rad_to_arrival, to_peak)
    r_star = np.where(radial, 0.0, r_star)
    v_star = np.where(radial, v_c, v_star)
    apo = np.where(radial, el.epsilon / tau, el.alpha)
    peri = np.where(radial, 0.0, el.beta)
    r_max = np.where(to_apo <= dt, apo, np.maximum(r0, r1))
    r_min = np.where(to_peri <= dt, peri, np.minimum(r0, r1))
    interior = to_peak <= dt
    end_is_faster = -rdot1 > -rdot0
    reel_max = np.where(interior, v_star, np.maximum(-rdot0, -rdot1))
    reel_time = np.where(interior, to_peak, np.where(end_is_faster, dt, 0.0))
    reel_radius = np.where(interior, r_star, np.where(end_is_faster, r1, r0))
    return end, {"r_max": r_max, "r_min": r_min, "reel_max": reel_max, "reel_time": reel_time,
                 "reel_radius": reel_radius}
