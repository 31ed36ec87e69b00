"""Full-tension arcs: the analytic solution of Eq. 11-22.

Under full tension the payload moves, in nonrotating axes centred on the orbiter,
under a central attraction of constant magnitude tau (Eq. 11); the gravity-gradient
part of the Omega^2 terms is neglected, as in the paper. The motion has the energy
and angular-momentum integrals epsilon (Eq. 12) and h (Eq. 13); r oscillates between
the perishuttle radius beta and the aposhuttle radius alpha, roots of the cubic
-2 tau r^3 + 2 epsilon r^2 - h^2 (Eq. 14). Time and polar angle are elliptic
integrals of the auxiliary angle phi (Eq. 15, 16, 20).

The solution is written one arc at a time in compiled (numba) functions; the
public functions loop them over a leading batch axis so the optimizer evaluates
a whole finite-difference stencil in one call at a few microseconds per arc.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .carlson import elliprd, elliprf, elliprj
from .compiled import contiguous, jit

RADIAL_BETA_RATIO = 4e-15
"""Below this perishuttle/aposhuttle ratio beta/alpha the arc is treated as radial.

For h -> 0 the elliptic parametrisation degenerates (m -> 1); the payload then
passes straight through the orbiter, which the exact radial solution reproduces with an
error that grows linearly in beta/alpha. Measured against DOP853 (r = 1 m, r_dot = 501 m/s,
tau 1, two periods; errors relative to the arc's size): radial 1.2e-6 at beta/alpha = 1e-11,
2.5e-7 at 2e-12, so about 1.2e5 beta/alpha; elliptic 1.3e-11 at 1e-11, 8e-11 at 1.5e-13, up
to 8e-10 near 3e-15. The old threshold, 1e-11, gave 1.2e-6 (found by the hypothesis test); at
4e-15 both sides stay under 5e-10 for that state.
"""

_NEWTON_MAX_ITER = 60
_SQRT2 = math.sqrt(2.0)
_HALF_PI = 0.5 * math.pi
_TABLE_STEP = math.pi / 8.0
"""Spacing (rad) of the starter table of :func:`_solve_reduced`: nodes 0, pi/8, ..., pi/2."""

# Columns of the per-arc element rows that the compiled functions return.
_EPSILON, _H, _ALPHA, _BETA, _DELTA, _M, _MC, _C1, _C2, _C3, _PERIOD, _K = range(12)
_N_ELEMENTS = 12
# Columns of the extremes rows.
_EXTREMES = ("r_max", "r_min", "reel_max", "reel_time", "reel_radius")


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
    rows: np.ndarray = field(repr=False, compare=False)
    """The same elements and K(m) per arc, shape (n, 12), as the compiled functions take them."""


# --- one arc at a time (compiled) -------------------------------------------------------------


@jit
def _cubic_roots(p, q):
    """Roots alpha >= beta >= 0 >= delta (m) of -2 tau r^3 + 2 epsilon r^2 - h^2.

    From p = epsilon/tau (m) and q = h^2/(2 tau) (m^3).

    The largest root comes from the trigonometric formula; beta and delta from
    the exact relations beta + delta = epsilon/tau - alpha and
    alpha*beta*delta = -h^2/(2 tau), each chosen to avoid cancellation.
    """
    if not p > 0.0:
        return 0.0, 0.0, 0.0
    x = 27.0 * q / (2.0 * p**3)
    angle = 2.0 * math.asin(math.sqrt(min(max(0.5 * x, 0.0), 1.0)))
    sum_rest = (4.0 * p / 3.0) * math.sin(angle / 6.0) ** 2
    alpha = p - sum_rest
    beta = 0.5 * (sum_rest + math.sqrt(sum_rest**2 + 4.0 * q / alpha))
    delta = -q / (alpha * beta) if beta > 0.0 else 0.0
    return alpha, beta, delta


@jit
def _elements(r, rdot, h, tau, out):
    """Elements of Eq. 12-19 and K(m) of an arc from r (m), r_dot (m/s), h (m^2/s) into out."""
    epsilon = 0.5 * (rdot**2 + (h / r) ** 2) + tau * r if r > 0.0 else 0.5 * rdot**2
    alpha, beta, delta = _cubic_roots(epsilon / tau, h * h / (2.0 * tau))
    span = alpha - delta
    m = (alpha - beta) / span
    mc = (beta - delta) / span
    c1 = _SQRT2 * math.sqrt(span / tau)
    k = elliprf(0.0, mc, 1.0)
    e = k - (m / 3.0) * elliprd(0.0, mc, 1.0)
    c3 = _SQRT2 * delta / math.sqrt(tau * span)
    out[_EPSILON], out[_H], out[_ALPHA], out[_BETA], out[_DELTA] = epsilon, h, alpha, beta, delta
    out[_M], out[_MC], out[_C1], out[_C2], out[_C3] = m, mc, c1, -0.5 * m * c1, c3
    out[_PERIOD] = 2.0 * c1 * e + 2.0 * c3 * k
    out[_K] = k


@jit
def _time_scale(el, tau):
    """sqrt(2) / sqrt(tau (alpha - delta)) (s/m), the factor shared by Eq. 16, 20 and 22."""
    return _SQRT2 / math.sqrt(tau * (el[_ALPHA] - el[_DELTA]))


@jit
def _time_integral(x, el, scale):
    """T - T_o (s) at phi = x in [0, pi/2] in a cancellation-free form of Eq. 16.

    Eq. 16's terms c1 E and c2 sin(2 phi)/Delta nearly cancel when 1 - m is small
    (small h), which costs a relative precision alpha/beta in t and in the
    velocities near perishuttle. Integrating dt/dphi = sqrt(2) r / (sqrt(tau (alpha
    - delta)) Delta) with r/Delta = beta/Delta + m (beta - delta) sin^2/Delta^3 gives
    the same function as a sum of positive terms,
    sqrt(2)/sqrt(tau (alpha - delta)) [beta F(phi|m) + m (beta - delta) s^3 R_D(c^2, 1,
    Delta^2)/3].
    """
    s = math.sin(x)
    s2 = s * s
    c2 = math.cos(x) ** 2
    d2 = c2 + el[_MC] * s2
    beta = el[_BETA]
    rd_coef = el[_M] * (beta - el[_DELTA]) / 3.0
    return scale * (beta * s * elliprf(c2, d2, 1.0) + rd_coef * (s * s2) * elliprd(c2, 1.0, d2))


@jit
def _time_of_phase(phi, el, scale):
    """T - T_o (s) for phi in [0, pi]: Eq. 16 on [0, pi/2] and t(pi - phi) = T - t(phi) beyond."""
    if phi > _HALF_PI:
        return el[_PERIOD] - _time_integral(math.pi - phi, el, scale)
    return _time_integral(phi, el, scale)


@jit
def _solve_reduced(target, el, scale):
    """Phi in [0, pi/2] (rad) with t(phi) = target in [0, period/2] (s), Eq. 16.

    t(phi) is strictly increasing. A 5-point table of t(phi) brackets the root
    (eccentric arcs make t(phi) far from linear, which would cost a plain Newton
    start many bisections); safeguarded Halley steps, whose first and second
    derivatives come without further elliptic integrals, then converge in two
    or three steps inside that bracket.
    """
    beta, delta, m, mc = el[_BETA], el[_DELTA], el[_M], el[_MC]
    lo, t_lo = 0.0, 0.0
    hi, t_hi = _HALF_PI, 0.5 * el[_PERIOD]
    for j in range(1, 4):
        node = j * _TABLE_STEP
        t_node = _time_integral(node, el, scale)
        if t_node <= target:
            lo, t_lo = node, t_node
        else:
            hi, t_hi = node, t_node
            break
    frac = (target - t_lo) / (t_hi - t_lo) if t_hi > t_lo else 0.5
    x = lo + min(max(frac, 0.0), 1.0) * (hi - lo)
    tolerance = 1e-15 * el[_PERIOD]
    for _ in range(_NEWTON_MAX_ITER):
        s, c = math.sin(x), math.cos(x)
        s2 = s * s
        d2 = c * c + mc * s2
        residual = _time_integral(x, el, scale) - target
        if residual <= 0.0:
            lo = x
        if residual >= 0.0:
            hi = x
        # dt/dphi = scale N / Delta^3 with N = r Delta^2 = beta - m delta s^2 (Eq. 15 and 22);
        # ratio = (d2t/dphi2) / (dt/dphi) = m s c (3 N - 2 delta Delta^2) / (Delta^2 N).
        numerator = beta - m * delta * s2
        rate = scale * numerator / (d2 * math.sqrt(d2))
        ratio = m * s * c * (3.0 * numerator - 2.0 * delta * d2) / (d2 * numerator)
        newton = residual / rate
        # Halley's correction, bounded so that a poor start degrades to a damped Newton step.
        trial = x - newton / min(max(1.0 - 0.5 * newton * ratio, 0.5), 2.0)
        new_x = trial if lo <= trial <= hi else 0.5 * (lo + hi)
        # Rounding makes the last steps dither by an ulp or two: stop there.
        done = abs(new_x - x) <= 4e-15 or abs(residual) <= tolerance or hi - lo <= 4e-15
        x = new_x
        if done:
            break
    return x


@jit
def _angle_per_h(x, el, scale):
    """(theta - theta_o)/h of Eq. 20 at phi = x in [0, pi/2] (rad s/m^2).

    Only F and Pi enter Eq. 20, so E is not computed.
    """
    beta, delta = el[_BETA], el[_DELTA]
    n = delta * el[_M] / beta
    s = math.sin(x)
    s2 = s * s
    c2 = math.cos(x) ** 2
    d2 = c2 + el[_MC] * s2
    f = s * elliprf(c2, d2, 1.0)
    p = f + (n / 3.0) * s * s2 * elliprj(c2, d2, 1.0, 1.0 - n * s2)
    return scale / (beta * delta) * (beta * f + (delta - beta) * p)


@jit
def _half_turn_per_h(el, scale):
    """(theta - theta_o)/h of Eq. 20 from perishuttle to aposhuttle, phi = pi/2 (rad s/m^2)."""
    beta, delta, k = el[_BETA], el[_DELTA], el[_K]
    n = delta * el[_M] / beta
    p_complete = k + (n / 3.0) * elliprj(0.0, el[_MC], 1.0, 1.0 - n)
    return scale / (beta * delta) * (beta * k + (delta - beta) * p_complete)


@jit
def _angle_of_phase(phi, el, scale, half_turn):
    """(theta - theta_o)/h for phi in [0, pi].

    Beyond pi/2 by symmetry A(pi - x) = 2 A(pi/2) - A(x).
    """
    if phi > _HALF_PI:
        return 2.0 * half_turn - _angle_per_h(math.pi - phi, el, scale)
    return _angle_per_h(phi, el, scale)


@jit
def _phase(r, rdot, el, tau):
    """Auxiliary angle phi in [0, pi) of a state on the arc, inverse of Eq. 15.

    Near an apsis r(phi) is flat, so phi is taken from the distances to both apses,
    the smaller one obtained from r_dot^2 r^2 = 2 tau (alpha - r)(r - beta)(r - delta)
    rather than by subtraction.
    """
    alpha, beta, delta = el[_ALPHA], el[_BETA], el[_DELTA]
    width = alpha - beta
    product = min(max(rdot**2 * r**2 / (2.0 * tau * (r - delta)), 0.0), 0.25 * width**2)
    small = (
        2.0 * product / (width + math.sqrt(max(width**2 - 4.0 * product, 0.0)))
        if width > 0.0
        else 0.0
    )
    if r <= 0.5 * (alpha + beta):
        d_peri, d_apo = small, width - small
    else:
        d_peri, d_apo = width - small, small
    phi = math.atan2(math.sqrt(d_peri * (alpha - delta)), math.sqrt(d_apo * (beta - delta)))
    return math.pi - phi if rdot < 0.0 else phi


@jit
def _first_after(event_time, start_time, period):
    """Delay (s) from start_time to the next occurrence of an event of the given period."""
    return (event_time - start_time) % period if period > 0.0 else math.inf


@jit
def _elliptic_end(theta, dt, el, tau, omega, phi0, t0, out):
    """Rotating-frame end state of an elliptic arc started at polar angle theta (rad) into ``out``.

    Works in polar form throughout: the end's r, r_dot and r theta_dot are
    turned into rotating-frame components in one step, without the Cartesian
    nonrotating state in between.
    """
    scale = _time_scale(el, tau)
    period = el[_PERIOD]
    elapsed = t0 + dt
    revolutions = math.floor(elapsed / period)
    t_reduced = min(max(elapsed - revolutions * period, 0.0), period)
    upper = t_reduced > 0.5 * period
    x = _solve_reduced(period - t_reduced if upper else t_reduced, el, scale)
    half_turn = _half_turn_per_h(el, scale)
    a0 = _angle_of_phase(phi0, el, scale, half_turn)
    a1 = _angle_of_phase(math.pi - x if upper else x, el, scale, half_turn)
    h = el[_H]
    theta_rot = theta + h * (a1 - a0 + revolutions * (2.0 * half_turn)) - omega * dt
    s = math.sin(x)
    c = -math.cos(x) if upper else math.cos(x)  # cos(phi), phi = pi - x on the upper half
    s2 = s * s
    d2 = c * c + el[_MC] * s2
    numerator = el[_BETA] - el[_M] * el[_DELTA] * s2
    radius = numerator / d2
    # r_dot = (dr/dphi) / (dt/dphi) with Eq. 15 and Eq. 22.
    radial_speed = (
        2.0 * el[_M] * (el[_BETA] - el[_DELTA]) * s * c / (scale * numerator * math.sqrt(d2))
    )
    # The frame turns at omega: the rotating-frame transverse speed is h/r - omega r.
    transverse = h / radius - omega * radius
    ct, st = math.cos(theta_rot), math.sin(theta_rot)
    out[0], out[1] = radius * ct, radius * st
    out[2], out[3] = radial_speed * ct - transverse * st, radial_speed * st + transverse * ct


@jit
def _radial_end(x, vx, vy, r, rdot, dt, tau, omega, out):
    """Rotating-frame end state of a radial (h = 0) arc: s_ddot = -tau sign(s) along a line."""
    if r > 0.0:
        ux, uy = x[0] / r, x[1] / r
    else:
        speed = math.hypot(vx, vy)
        ux, uy = (vx / speed, vy / speed) if speed > 0.0 else (0.0, 0.0)
    v_center = math.sqrt(rdot**2 + 2.0 * tau * r)
    half = 2.0 * v_center / tau
    phase = ((v_center - rdot) / tau + dt) % (2.0 * half) if half > 0.0 else 0.0
    sign = 1.0
    if phase > half:
        phase, sign = phase - half, -1.0
    s = sign * (v_center * phase - 0.5 * tau * phase**2)
    sdot = sign * (v_center - tau * phase)
    # Nonrotating axes coincided with the rotating ones at the start; they have turned by omega dt.
    c, sn = math.cos(omega * dt), math.sin(omega * dt)
    rho, eta = c * s * ux + sn * s * uy, -sn * s * ux + c * s * uy
    out[0], out[1] = rho, eta
    out[2] = c * sdot * ux + sn * sdot * uy + omega * eta
    out[3] = -sn * sdot * ux + c * sdot * uy - omega * rho


@jit
def _extremes(x0, end, dt, el, tau, r0, rdot0, t0, radial, out):
    """r_max, r_min (m), reel_max (m/s), reel_time (s), reel_radius (m) of one arc into ``out``.

    Elliptic arcs: perishuttle at reduced time 0, aposhuttle at T/2, the inward
    reel-in peak of Eq. 30 at t(phi*). Radial arcs bounce through the orbiter.
    """
    r1 = math.hypot(end[0], end[1])
    # r_dot is the same in rotating and nonrotating axes (at r = 0 it is the speed).
    rdot1 = (end[0] * end[2] + end[1] * end[3]) / r1 if r1 > 0.0 else math.hypot(end[2], end[3])
    if radial:
        v_c = math.sqrt(rdot0**2 + 2.0 * tau * r0)
        bounce = 4.0 * v_c / tau
        tp0 = (v_c - rdot0) / tau
        to_peri = min(_first_after(0.0, tp0, bounce), _first_after(0.5 * bounce, tp0, bounce))
        to_apo = min(
            _first_after(0.25 * bounce, tp0, bounce), _first_after(0.75 * bounce, tp0, bounce)
        )
        # A radial arc starting at the orbiter leaves it outbound: its
        # reel-in peak is the next arrival.
        to_peak = to_peri if to_peri > 0.0 else 0.5 * bounce
        r_star, v_star, apo, peri = 0.0, v_c, el[_EPSILON] / tau, 0.0
    else:
        h = el[_H]
        r_star = (h * h / tau) ** (1.0 / 3.0)  # Eq. 30
        v_star = math.sqrt(max(2.0 * el[_EPSILON] - 2.0 * tau * r_star - (h / r_star) ** 2, 0.0))
        period = el[_PERIOD]
        t_star = _time_of_phase(_phase(r_star, -v_star, el, tau), el, _time_scale(el, tau))
        to_peri = _first_after(0.0, t0, period)
        to_apo = _first_after(0.5 * period, t0, period)
        to_peak = _first_after(t_star, t0, period)
        apo, peri = el[_ALPHA], el[_BETA]
    out[0] = apo if to_apo <= dt else max(r0, r1)
    out[1] = peri if to_peri <= dt else min(r0, r1)
    if to_peak <= dt:
        out[2], out[3], out[4] = v_star, to_peak, r_star
    elif -rdot1 > -rdot0:
        out[2], out[3], out[4] = -rdot1, dt, r1
    else:
        out[2], out[3], out[4] = -rdot0, 0.0, r0


@jit
def tension_arc_step(x, dt, tau, omega, end, el, extremes):
    """One full-tension arc from the rotating-frame state x over dt (s) into ``end`` (4,).

    ``el`` (12,) is scratch space for the elements; ``extremes`` (5,), unless
    empty, receives r_max, r_min (m), reel_max (m/s), reel_time (s), reel_radius (m).
    Nonrotating axes are taken to coincide with the rotating ones at the start,
    so position is shared and only the velocity gains omega x r.
    """
    rho, eta = x[0], x[1]
    vx, vy = x[2] - omega * eta, x[3] + omega * rho
    r = math.hypot(rho, eta)
    h = rho * vy - eta * vx
    rdot = (rho * vx + eta * vy) / r if r > 0.0 else math.hypot(vx, vy)
    _elements(r, rdot, h, tau, el)
    radial = el[_BETA] <= RADIAL_BETA_RATIO * el[_ALPHA]
    phi0, t0 = 0.0, 0.0
    if not radial:
        phi0 = _phase(r, rdot, el, tau)
        t0 = _time_of_phase(phi0, el, _time_scale(el, tau))
    if dt == 0.0:
        end[:] = (
            x  # the frame round trip is not exact in floating point; a zero-length arc must be
        )
    elif radial:
        _radial_end(x, vx, vy, r, rdot, dt, tau, omega, end)
    else:
        _elliptic_end(math.atan2(eta, rho), dt, el, tau, omega, phi0, t0, end)
    if extremes.size:
        _extremes(x, end, dt, el, tau, r, rdot, t0, radial, extremes)


ELEMENT_SCRATCH = _N_ELEMENTS
"""Length of the scratch array ``el`` that :func:`tension_arc_step` takes."""

_CROSSING_MAX_ITER = 60


@jit
def constant_rate_step(x, dt, omega, end):
    """The constant-rate arc r_ddot = 0 from the rotating-frame state x over dt (s) into ``end``.

    The winch holds r_dot at its entry value with the tension h^2 / r^3 (paper model, the gravity
    gradient dropped as on full-tension arcs; ``boundary_arc`` derives it): in nonrotating axes
    that coincide with the rotating ones at the start, r = r_o + r_dot t (B1) and
    theta = theta_o + h t / (r_o r) (B2). The arc must not reach r = 0.
    """
    rho, eta = x[0], x[1]
    vx, vy = x[2] - omega * eta, x[3] + omega * rho
    r0 = math.hypot(rho, eta)
    c = (rho * vx + eta * vy) / r0
    h = rho * vy - eta * vx
    r = r0 + c * dt
    if not r > 0.0:
        end[:] = np.nan
        return
    theta = math.atan2(eta, rho) + h * dt / (r0 * r) - omega * dt
    transverse = h / r - omega * r
    ct, st = math.cos(theta), math.sin(theta)
    end[0], end[1] = r * ct, r * st
    end[2], end[3] = c * ct - transverse * st, c * st + transverse * ct


@jit
def _crossing_radius(el, tau, speed):
    """The r in (r*, alpha) where an arc's inward -r_dot first reaches ``speed`` (m/s) (m).

    r_dot^2 = 2 epsilon - 2 tau r - h^2 / r^2 (Eq. 12) is concave in r and peaks at the Eq. 30
    radius r*, so f(r) = r_dot^2 - speed^2 falls on (r*, alpha] from f(r*) > 0 to
    f(alpha) = -speed^2: Newton from alpha approaches the root from above, monotonically.
    """
    epsilon, h = el[_EPSILON], el[_H]
    r = el[_ALPHA]
    for _ in range(_CROSSING_MAX_ITER):
        f = 2.0 * epsilon - 2.0 * tau * r - (h / r) ** 2 - speed**2
        slope = -2.0 * tau + 2.0 * h * h / r**3
        if slope >= 0.0:
            break
        step = f / slope
        r -= step
        if abs(step) <= 1e-15 * r:
            break
    return r


@jit
def capped_tension_arc_step(x, dt, tau, omega, cap, end, el, extremes, stretch):
    """A full-tension arc whose reel-in speed the winch caps at ``cap`` (m/s), into ``end`` (4,).

    Full tension until -r_dot reaches cap, then the reel at the limit (a constant-rate arc,
    :func:`constant_rate_step`, its tension h^2 / r^3 below tau) until that tension reaches tau
    at the Eq. 30 radius r* = (h^2 / tau)^(1/3), then full tension again: from r* at -r_dot =
    cap, the arc's own peak (at r*, on every inward pass) is cap itself, so one stretch per arc.
    ``cap`` 0, a peak at or under it, a radial arc (h = 0: r* = 0), or an entry already at or
    above it (no finite tension slows an inward payload at once) fly the plain arc of
    :func:`tension_arc_step`. ``extremes`` (5,) as there, of the arc flown; ``stretch`` (2,)
    receives the stretch's start and end (s after the arc's start), NaN with none.
    """
    tension_arc_step(x, dt, tau, omega, end, el, extremes)
    stretch[0], stretch[1] = np.nan, np.nan
    if cap <= 0.0 or dt <= 0.0 or el[_BETA] <= RADIAL_BETA_RATIO * el[_ALPHA]:
        return
    rho, eta = x[0], x[1]
    vx, vy = x[2] - omega * eta, x[3] + omega * rho
    r = math.hypot(rho, eta)
    rdot = (rho * vx + eta * vy) / r if r > 0.0 else math.hypot(vx, vy)
    h = el[_H]
    r_star = (h * h / tau) ** (1.0 / 3.0)
    peak = 2.0 * el[_EPSILON] - 2.0 * tau * r_star - (h / r_star) ** 2
    if -rdot >= cap or peak <= cap * cap:
        return
    scale = _time_scale(el, tau)
    period = el[_PERIOD]
    t0 = _time_of_phase(_phase(r, rdot, el, tau), el, scale)
    r_cross = _crossing_radius(el, tau, cap)
    to_cross = _first_after(_time_of_phase(_phase(r_cross, -cap, el, tau), el, scale), t0, period)
    if to_cross >= dt:
        return
    entry, full = np.empty(4), np.empty(5)
    tension_arc_step(x, to_cross, tau, omega, entry, el, full)
    r_max, r_min = full[0], full[1]
    # The stretch, from the state the arc reached (its own r_dot and h, rounding included).
    r_a = math.hypot(entry[0], entry[1])
    vx, vy = entry[2] - omega * entry[1], entry[3] + omega * entry[0]
    rdot_a = (entry[0] * vx + entry[1] * vy) / r_a
    h_a = entry[0] * vy - entry[1] * vx
    duration = min(max((r_a - (h_a * h_a / tau) ** (1.0 / 3.0)) / -rdot_a, 0.0), dt - to_cross)
    constant_rate_step(entry, duration, omega, end)
    r_exit = math.hypot(end[0], end[1])
    r_min = min(r_min, r_exit)
    rest = dt - to_cross - duration
    if rest > 0.0:
        exit_state = end.copy()
        tension_arc_step(exit_state, rest, tau, omega, end, el, full)
        r_max, r_min = max(r_max, full[0]), min(r_min, full[1])
    stretch[0], stretch[1] = to_cross, to_cross + duration
    if extremes.size:
        extremes[0], extremes[1] = r_max, r_min
        extremes[2], extremes[3], extremes[4] = -rdot_a, to_cross, r_a


@jit
def _tension_arcs(states, dts, tau, omega, with_extremes):
    """End states (n, 4) and, if asked, extremes (n, 5) of full-tension arcs from frame states."""
    n = states.shape[0]
    ends = np.empty((n, 4))
    extremes = np.zeros((n, 5) if with_extremes else (n, 0))
    el = np.empty(_N_ELEMENTS)
    for i in range(n):
        tension_arc_step(states[i], dts[i], tau, omega, ends[i], el, extremes[i])
    return ends, extremes


@jit
def _capped_tension_arcs(states, dts, tau, omega, cap):
    """End states (n, 4), extremes (n, 5) and stretches (n, 2) of capped full-tension arcs."""
    n = states.shape[0]
    ends, extremes, stretches = np.empty((n, 4)), np.empty((n, 5)), np.empty((n, 2))
    el = np.empty(_N_ELEMENTS)
    for i in range(n):
        capped_tension_arc_step(
            states[i], dts[i], tau, omega, cap, ends[i], el, extremes[i], stretches[i]
        )
    return ends, extremes, stretches


@jit
def _constant_rate_arcs(states, dts, omega):
    """End states (n, 4) of constant-rate arcs (:func:`constant_rate_step`)."""
    ends = np.empty((states.shape[0], 4))
    for i in range(states.shape[0]):
        constant_rate_step(states[i], dts[i], omega, ends[i])
    return ends


# --- batches (public) -------------------------------------------------------------------------


@jit
def _element_rows(r, rdot, h, tau):
    out = np.empty((r.size, _N_ELEMENTS))
    for i in range(r.size):
        _elements(r[i], rdot[i], h[i], tau, out[i])
    return out


_TIME, _ANGLE, _PHASE, _SOLVE = range(4)


@jit
def _per_arc_loop(kind, values, rdot, rows, tau):
    """Loop behind the public phase functions.

    ``kind`` picks the function, row i is arc i's elements.
    """
    out = np.empty(values.size)
    for i in range(values.size):
        el = rows[i]
        scale = _time_scale(el, tau)
        if kind == _TIME:
            out[i] = _time_of_phase(values[i], el, scale)
        elif kind == _ANGLE:
            out[i] = el[_H] * _angle_of_phase(values[i], el, scale, _half_turn_per_h(el, scale))
        elif kind == _PHASE:
            out[i] = _phase(values[i], rdot[i], el, tau)
        elif values[i] > 0.5 * el[_PERIOD]:
            out[i] = math.pi - _solve_reduced(el[_PERIOD] - values[i], el, scale)
        else:
            out[i] = _solve_reduced(values[i], el, scale)
    return out


def _flat(*arrays):
    """Float arrays broadcast together and flattened, and their common shape."""
    shape = np.broadcast_shapes(*(np.shape(a) for a in arrays))
    return [
        contiguous(np.broadcast_to(np.asarray(a, dtype=float), shape)).ravel() for a in arrays
    ], shape


def shuttle_elements(radius, radial_speed, h, tau: float) -> ShuttleElements:
    """Elements of full-tension arcs from r (m), r_dot (m/s) and h (m^2/s), Eq. 12-19."""
    (r, rdot, hh), shape = _flat(radius, radial_speed, h)
    rows = _element_rows(r, rdot, hh, float(tau))
    columns = (rows[:, j].reshape(shape) for j in range(_K))
    return ShuttleElements(float(tau), *columns, rows=rows)


def _per_arc(kind: int, values, el: ShuttleElements, rdot=0.0):
    (flat, rdot_flat), shape = _flat(values, rdot)
    rows = contiguous(np.broadcast_to(el.rows, (flat.size, _N_ELEMENTS)))
    return _per_arc_loop(kind, flat, rdot_flat, rows, el.tau).reshape(shape)


def time_since_perishuttle(phi, el: ShuttleElements):
    """T - T_o as a function of the auxiliary angle phi in [0, pi], Eq. 16 (s).

    Evaluated in a cancellation-free form on [0, pi/2] and by the symmetry
    t(pi - phi) = T - t(phi) beyond, with T the period of Eq. 19.
    """
    return _per_arc(_TIME, phi, el)


def angle_since_perishuttle(phi, el: ShuttleElements):
    """Theta - theta_o for phi in [0, pi], Eq. 20 (rad).

    Eq. 20 as printed omits the factor h that comes from theta_dot = h/r^2; with it
    the angle is signed like h (counterclockwise positive).
    """
    return _per_arc(_ANGLE, phi, el)


def phase_of_state(radius, radial_speed, el: ShuttleElements):
    """Auxiliary angle phi in [0, pi) (rad) of r (m), r_dot (m/s) on the arc: Eq. 15 inverted."""
    return _per_arc(_PHASE, radius, el, radial_speed)


def solve_phase(t_reduced, el: ShuttleElements):
    """Solve Eq. 16 for phi in [0, pi] (rad) given t - T_o in [0, period) (s).

    By the symmetry t(pi - phi) = T - t(phi) the root is found on [0, pi/2] and reflected.
    """
    return _per_arc(_SOLVE, t_reduced, el)


def dt_dphi(phi, el: ShuttleElements):
    """Derivative of Eq. 16 with respect to phi, Eq. 22 (s/rad).

    Eq. 22 simplifies to sqrt(2) r(phi) / (sqrt(tau (alpha - delta)) Delta(phi)); this
    form has no cancellation near perishuttle when 1 - m is small.
    """
    d = np.sqrt(np.cos(phi) ** 2 + el.m_complement * np.sin(phi) ** 2)
    return _SQRT2 / np.sqrt(el.tau * (el.alpha - el.delta)) * radius_of_phi(phi, el) / d


def radius_of_phi(phi, el: ShuttleElements):
    """Separation r(phi), Eq. 15 (m)."""
    s2 = np.sin(phi) ** 2
    return (el.beta - el.m * el.delta * s2) / (np.cos(phi) ** 2 + el.m_complement * s2)


def _run(state, dt, tau: float, omega: float, with_extremes: bool):
    return _tension_arcs(
        contiguous(state), contiguous(dt), float(tau), float(omega), with_extremes
    )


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
    end = _run(np.concatenate([pos, vel], axis=1), dt, tau, 0.0, False)[0]
    return end[:, :2], end[:, 2:]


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
        return _run(x, dt_arr, tau, omega, False)[0]
    n = max(np.atleast_2d(x).shape[0], dt_arr.size)
    out = _run(
        np.broadcast_to(np.atleast_2d(x), (n, 4)),
        np.broadcast_to(dt_arr.reshape(-1), (n,)),
        tau,
        omega,
        False,
    )[0]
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
    return np.stack(
        [
            x[..., 2],
            x[..., 3],
            2.0 * omega * x[..., 3] + omega**2 * x[..., 0] - tau * ux,
            -2.0 * omega * x[..., 2] + omega**2 * x[..., 1] - tau * uy,
        ],
        axis=-1,
    )


def peak_reel_in_radius(h, tau: float):
    """Separation at which the reel-in speed -r_dot peaks, r = (h^2/tau)^(1/3), Eq. 30 (m)."""
    return np.cbrt(np.asarray(h, dtype=float) ** 2 / tau)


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
    end, extremes = _run(state, dt, tau, omega, True)
    return end, {name: extremes[:, j] for j, name in enumerate(_EXTREMES)}


def capped_tension_arcs(state, dt, tau: float, omega: float, cap: float):
    """Full-tension arcs with the reel-in speed capped at ``cap`` (m/s), in one propagation.

    See :func:`capped_tension_arc_step`: full tension until -r_dot reaches the cap, the reel at
    the cap (tension h^2 / r^3 <= tau) until the Eq. 30 radius, full tension again.

    Parameters
    ----------
    state : array_like, shape (n, 4)
        Rotating-frame states at the start of the arcs (m, m, m/s, m/s).
    dt : array_like, shape (n,)
        Arc durations (s), >= 0.
    tau, omega, cap : float
        Tether acceleration (m/s^2), orbit rate (rad/s), reel-in speed cap (m/s; 0 = none).

    Returns
    -------
    end : ndarray, shape (n, 4)
    extremes : dict of ndarray, shape (n,)
        As :func:`tension_arc_extremes`, of the arcs flown.
    stretch : ndarray, shape (n, 2)
        Start and end of each arc's reel at the cap (s after the arc's start), NaN with none.
    """
    x = contiguous(np.atleast_2d(np.asarray(state, dtype=float)))
    dt = contiguous(np.broadcast_to(np.asarray(dt, dtype=float), x.shape[:1]))
    end, extremes, stretch = _capped_tension_arcs(x, dt, float(tau), float(omega), float(cap))
    return end, {name: extremes[:, j] for j, name in enumerate(_EXTREMES)}, stretch


def propagate_constant_rate(state, dt, omega: float):
    """Rotating-frame states after constant-rate arcs of duration ``dt`` (s), Eq. B1-B2 (paper).

    Parameters
    ----------
    state : array_like, shape (..., 4)
        Entry states [rho, eta, rho_dot, eta_dot] (m, m, m/s, m/s); the arc keeps their r_dot
        with the tension h^2 / r^3 (see :func:`constant_rate_step`).
    dt : array_like, broadcastable against state[..., 0]
        Durations (s), >= 0.
    omega : float
        Orbital rate Omega (rad/s).

    Returns
    -------
    ndarray, shape (..., 4)
        NaN where the arc would reach r = 0 (r_o + r_dot dt <= 0).
    """
    x = np.asarray(state, dtype=float)
    shape = np.broadcast_shapes(x.shape[:-1], np.shape(dt))
    flat = contiguous(np.broadcast_to(x, shape + (4,)).reshape(-1, 4))
    dts = contiguous(np.broadcast_to(np.asarray(dt, dtype=float), shape).reshape(-1))
    return _constant_rate_arcs(flat, dts, float(omega)).reshape(shape + (4,))
