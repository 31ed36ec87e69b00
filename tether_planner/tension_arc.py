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


def cubic_roots(epsilon, h, tau: float):
    """Roots alpha >= beta >= 0 >= delta of -2 tau r^3 + 2 epsilon r^2 - h^2 (m).

    The largest root comes from the trigonometric formula; beta and delta from
    the exact relations beta + delta = epsilon/tau - alpha and
    alpha*beta*delta = -h^2/(2 tau), each chosen to avoid cancellation.
    """
    p = np.asarray(epsilon, dtype=float) / tau
    q = np.asarray(h, dtype=float) ** 2 / (2.0 * tau)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = 27.0 * q / (2.0 * p**3)
        angle = 2.0 * np.arcsin(np.sqrt(np.clip(0.5 * x, 0.0, 1.0)))
        sum_rest = (4.0 * p / 3.0) * np.sin(angle / 6.0) ** 2
        alpha = p - sum_rest
        disc = np.sqrt(sum_rest**2 + 4.0 * q / alpha)
        big = 0.5 * (sum_rest + disc)
        beta = big
        delta = np.where(big > 0.0, -q / (alpha * big), 0.0)
    zero = p <= 0.0
    return (np.where(zero, 0.0, alpha), np.where(zero, 0.0, beta), np.where(zero, 0.0, delta))


def _carlson_parts(phi, m, m_complement, n=None):
    """F(phi|m), E(phi|m) and, if n is given, Pi(n; phi|m) for phi in [0, pi/2]."""
    s = np.sin(phi)
    c2 = np.cos(phi) ** 2
    s2 = s * s
    d2 = c2 + m_complement * s2
    rf = elliprf(c2, d2, 1.0)
    f = s * rf
    e = f - (m / 3.0) * s * s2 * elliprd(c2, d2, 1.0)
    if n is None:
        return f, e, None
    pi3 = f + (n / 3.0) * s * s2 * elliprj(c2, d2, 1.0, 1.0 - n * s2)
    return f, e, pi3


def _complete(m, m_complement, n=None):
    """K(m), E(m) and, if n is given, Pi(n|m)."""
    k = elliprf(0.0, m_complement, 1.0)
    e = k - (m / 3.0) * elliprd(0.0, m_complement, 1.0)
    if n is None:
        return k, e, None
    return k, e, k + (n / 3.0) * elliprj(0.0, m_complement, 1.0, 1.0 - n)


def _half_period_integrals(phi, m, m_complement, n=None):
    """Incomplete integrals for phi in [0, pi], using F(pi - x) = 2K - F(x) etc."""
    upper = phi > 0.5 * np.pi
    x = np.where(upper, np.pi - phi, phi)
    f, e, p = _carlson_parts(x, m, m_complement, n)
    k, ek, pk = _complete(m, m_complement, n)
    f = np.where(upper, 2.0 * k - f, f)
    e = np.where(upper, 2.0 * ek - e, e)
    if n is not None:
        p = np.where(upper, 2.0 * pk - p, p)
    return f, e, p


def shuttle_elements(radius, radial_speed, h, tau: float) -> ShuttleElements:
    """Elements of full-tension arcs from r (m), r_dot (m/s) and h (m^2/s), Eq. 12-19."""
    r = np.asarray(radius, dtype=float)
    rdot = np.asarray(radial_speed, dtype=float)
    h = np.asarray(h, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        epsilon = 0.5 * (rdot**2 + (h / r) ** 2) + tau * r
        epsilon = np.where(r > 0.0, epsilon, 0.5 * rdot**2)
    alpha, beta, delta = cubic_roots(epsilon, h, tau)
    with np.errstate(divide="ignore", invalid="ignore"):
        span = alpha - delta
        m = (alpha - beta) / span
        mc = (beta - delta) / span
        c1 = math.sqrt(2.0) * np.sqrt(span / tau)
        c2 = -0.5 * m * c1
        c3 = math.sqrt(2.0) * delta / np.sqrt(tau * span)
        k, e, _ = _complete(m, mc)
        period = 2.0 * c1 * e + 2.0 * c3 * k
    return ShuttleElements(tau, epsilon, h, alpha, beta, delta, m, mc, c1, c2, c3, period)


def _time_integral(phi, el: ShuttleElements):
    """t - T_o for phi in [0, pi/2] in a cancellation-free form of Eq. 16 (s).

    Eq. 16's terms c1 E and c2 sin(2 phi)/Delta nearly cancel when 1 - m is small
    (small h), which costs a relative precision alpha/beta in t and in the
    velocities near perishuttle. Integrating dt/dphi = sqrt(2) r / (sqrt(tau (alpha
    - delta)) Delta) with r/Delta = beta/Delta + m (beta - delta) sin^2/Delta^3 gives
    the same function as a sum of positive terms,
    sqrt(2)/sqrt(tau (alpha - delta)) [beta F(phi|m) + m (beta - delta) s^3 R_D(c^2, 1, Delta^2)/3].
    """
    s = np.sin(phi)
    c2 = np.cos(phi) ** 2
    d2 = c2 + el.m_complement * s * s
    f = s * elliprf(c2, d2, 1.0)
    j3 = s**3 * elliprd(c2, 1.0, d2) / 3.0
    return math.sqrt(2.0) * (el.beta * f + el.m * (el.beta - el.delta) * j3) / np.sqrt(el.tau * (el.alpha - el.delta))


def time_since_perishuttle(phi, el: ShuttleElements):
    """t - T_o as a function of the auxiliary angle phi in [0, pi], Eq. 16 (s).

    Evaluated as :func:`_time_integral` on [0, pi/2] and by the symmetry
    t(pi - phi) = T - t(phi) beyond, with T the period of Eq. 19.
    """
    phi = np.asarray(phi, dtype=float)
    upper = phi > 0.5 * np.pi
    t = _time_integral(np.where(upper, np.pi - phi, phi), el)
    return np.where(upper, el.period - t, t)


def dt_dphi(phi, el: ShuttleElements):
    """Derivative of Eq. 16 with respect to phi, Eq. 22 (s/rad).

    Eq. 22 simplifies to sqrt(2) r(phi) / (sqrt(tau (alpha - delta)) Delta(phi)); this
    form has no cancellation near perishuttle when 1 - m is small.
    """
    d = np.sqrt(np.cos(phi) ** 2 + el.m_complement * np.sin(phi) ** 2)
    return math.sqrt(2.0) * radius_of_phi(phi, el) / (np.sqrt(el.tau * (el.alpha - el.delta)) * d)


def radius_of_phi(phi, el: ShuttleElements):
    """Separation r(phi), Eq. 15 (m)."""
    s2 = np.sin(phi) ** 2
    return (el.beta - el.m * el.delta * s2) / (np.cos(phi) ** 2 + el.m_complement * s2)


def angle_since_perishuttle(phi, el: ShuttleElements):
    """theta - theta_o for phi in [0, pi], Eq. 20 (rad).

    Eq. 20 as printed omits the factor h that comes from theta_dot = h/r^2; with it
    the angle is signed like h (counterclockwise positive).
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        n = el.delta * el.m / el.beta
        f, _, p = _half_period_integrals(phi, el.m, el.m_complement, n)
        coef = math.sqrt(2.0) / (np.sqrt(el.tau * (el.alpha - el.delta)) * el.beta * el.delta)
        return el.h * coef * (el.beta * f + (el.delta - el.beta) * p)


def phase_of_state(radius, radial_speed, el: ShuttleElements):
    """Auxiliary angle phi in [0, pi) of a state on the arc, inverse of Eq. 15.

    Near an apsis r(phi) is flat, so phi is taken from the distances to both apses,
    the smaller one obtained from r_dot^2 r^2 = 2 tau (alpha - r)(r - beta)(r - delta)
    rather than by subtraction.
    """
    r = np.asarray(radius, dtype=float)
    rdot = np.asarray(radial_speed, dtype=float)
    width = el.alpha - el.beta
    with np.errstate(divide="ignore", invalid="ignore"):
        product = np.clip(rdot**2 * r**2 / (2.0 * el.tau * (r - el.delta)), 0.0, 0.25 * width**2)
        small = 2.0 * product / (width + np.sqrt(np.maximum(width**2 - 4.0 * product, 0.0)))
        small = np.where(width > 0.0, small, 0.0)
        near_peri = r <= 0.5 * (el.alpha + el.beta)
        d_peri = np.where(near_peri, small, width - small)
        d_apo = np.where(near_peri, width - small, small)
        phi = np.arctan2(np.sqrt(d_peri * (el.alpha - el.delta)), np.sqrt(d_apo * (el.beta - el.delta)))
    return np.where(rdot < 0.0, np.pi - phi, phi)


_PHASE_TABLE = np.linspace(0.0, np.pi, 9)


_ELEMENT_ARRAYS = ("epsilon", "h", "alpha", "beta", "delta", "m", "m_complement", "c1", "c2", "c3", "period")


def _column(el: ShuttleElements) -> ShuttleElements:
    """The same elements as (n, 1) arrays, to broadcast against a table of phases."""
    return ShuttleElements(el.tau, *(np.asarray(getattr(el, f))[:, None] for f in _ELEMENT_ARRAYS))


def solve_phase(t_reduced, el: ShuttleElements):
    """Solve Eq. 16 for phi in [0, pi] given t - T_o in [0, period) (s).

    t(phi) is strictly increasing. A 9-point table of t(phi) per element brackets
    the root (eccentric arcs make t(phi) far from linear, which would cost a
    plain Newton start many bisections); safeguarded Newton with Eq. 22 then
    converges in a few steps inside that bracket.
    """
    target = np.asarray(t_reduced, dtype=float)
    table = time_since_perishuttle(_PHASE_TABLE[None, :], _column(el))
    j = np.clip(np.sum(table <= target[:, None], axis=1) - 1, 0, _PHASE_TABLE.size - 2)
    rows = np.arange(target.size)
    t_lo, t_hi = table[rows, j], table[rows, j + 1]
    lo, hi = _PHASE_TABLE[j], _PHASE_TABLE[j + 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = np.clip(np.where(t_hi > t_lo, (target - t_lo) / (t_hi - t_lo), 0.5), 0.0, 1.0)
    phi = lo + frac * (hi - lo)
    for _ in range(_NEWTON_MAX_ITER):
        residual = time_since_perishuttle(phi, el) - target
        lo = np.where(residual <= 0.0, phi, lo)
        hi = np.where(residual >= 0.0, phi, hi)
        step = residual / dt_dphi(phi, el)
        trial = phi - step
        outside = ~((trial >= lo) & (trial <= hi))
        new_phi = np.where(outside, 0.5 * (lo + hi), trial)
        # Rounding makes the last Newton steps dither by an ulp or two: stop there.
        converged = (np.abs(new_phi - phi) <= 4e-15) | (np.abs(residual) <= 1e-15 * el.period)
        phi = new_phi
        if np.all(converged | (hi - lo <= 4e-15)):
            break
    return phi


def _polar(position, velocity):
    r = np.hypot(position[..., 0], position[..., 1])
    h = position[..., 0] * velocity[..., 1] - position[..., 1] * velocity[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        rdot = np.where(r > 0.0, (position[..., 0] * velocity[..., 0] + position[..., 1] * velocity[..., 1]) / r,
                        np.hypot(velocity[..., 0], velocity[..., 1]))
    return r, rdot, h


def _take(el: ShuttleElements, mask) -> ShuttleElements:
    """The elements of the arcs selected by a boolean mask."""
    return ShuttleElements(el.tau, *(np.asarray(getattr(el, f))[mask] for f in _ELEMENT_ARRAYS))


def _propagate_elliptic(position, velocity, dt, el: ShuttleElements):
    r, rdot, h = _polar(position, velocity)
    phi0 = phase_of_state(r, rdot, el)
    t0 = time_since_perishuttle(phi0, el)
    elapsed = t0 + dt
    revolutions = np.floor(elapsed / el.period)
    t_reduced = np.clip(elapsed - revolutions * el.period, 0.0, el.period)
    phi = solve_phase(t_reduced, el)
    # One evaluation of Eq. 20 for the start phase, the end phase and a whole turn.
    angles = angle_since_perishuttle(np.stack([phi0, phi, np.full_like(phi, np.pi)]), el)
    theta_start = np.arctan2(position[..., 1], position[..., 0])
    theta = theta_start - angles[0] + revolutions * angles[2] + angles[1]
    radius = radius_of_phi(phi, el)
    d2 = np.cos(phi) ** 2 + el.m_complement * np.sin(phi) ** 2
    radial_speed = el.m * (el.beta - el.delta) * np.sin(2.0 * phi) / d2**2 / dt_dphi(phi, el)
    tangential_speed = h / radius
    ct, st = np.cos(theta), np.sin(theta)
    pos = np.stack([radius * ct, radius * st], axis=-1)
    vel = np.stack([radial_speed * ct - tangential_speed * st, radial_speed * st + tangential_speed * ct], axis=-1)
    return pos, vel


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
    dt = np.broadcast_to(np.asarray(dt, dtype=float), pos.shape[:1]).copy()
    r, rdot, h = _polar(pos, vel)
    el = shuttle_elements(r, rdot, h, tau)
    radial = el.beta <= RADIAL_BETA_RATIO * el.alpha
    if not np.any(radial):
        return _propagate_elliptic(pos, vel, dt, el)
    out_pos = np.empty_like(pos)
    out_vel = np.empty_like(vel)
    out_pos[radial], out_vel[radial] = _propagate_radial(pos[radial], vel[radial], dt[radial], tau)
    if np.any(~radial):
        ell = ~radial
        out_pos[ell], out_vel[ell] = _propagate_elliptic(pos[ell], vel[ell], dt[ell], _take(el, ell))
    return out_pos, out_vel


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
    n = max(np.atleast_2d(x).shape[0], dt_arr.size)
    x2 = np.broadcast_to(np.atleast_2d(x), (n, 4))
    dt_b = np.broadcast_to(dt_arr.reshape(-1), (n,))
    pos, vel = rotating_to_inertial(x2, omega)
    pos, vel = propagate_tension_inertial(pos, vel, dt_b, tau)
    out = inertial_to_rotating(pos, vel, dt_b, omega)
    # The frame round trip is not exact in floating point; a zero-length arc must be.
    out = np.where((dt_b == 0.0)[:, None], x2, out)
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
    pos, vel = rotating_to_inertial(x, omega)
    end_pos, end_vel = propagate_tension_inertial(pos, vel, dt, tau)
    r0, rdot0, h = _polar(pos, vel)
    r1, rdot1, _ = _polar(end_pos, end_vel)
    el = shuttle_elements(r0, rdot0, h, tau)
    radial = el.beta <= RADIAL_BETA_RATIO * el.alpha
    with np.errstate(divide="ignore", invalid="ignore"):
        # Elliptic arcs: perishuttle at reduced time 0, aposhuttle at T/2, peak inward at t(phi*).
        phi0 = phase_of_state(r0, rdot0, el)
        t0 = time_since_perishuttle(phi0, el)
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
    return {"r_max": r_max, "r_min": r_min, "reel_max": reel_max, "reel_time": reel_time,
            "reel_radius": reel_radius}
