"""The optimised, vectorised arc propagators against plain scalar references.

The references below restate the formulas of Eq. 9 and Eq. 12-22 one state at
a time with Python floats and scipy's scalar Carlson integrals, with a plain
bisection-safeguarded Newton solve of Eq. 16 over the whole [0, pi] and no
shared intermediates, reduced half periods, Halley steps or polar shortcuts.
The fast paths must agree with them to 1e-12 of the state's scale (position
over the aposhuttle radius alpha, velocity over sqrt(2 epsilon) + Omega alpha,
as in test_tension_arc.py), for a few hundred random states.
"""

import math

import numpy as np
import pytest
from scipy.special import elliprd, elliprf, elliprj

from tether_planner.evaluation import plan_metrics
from tether_planner.free_arc import free_arc_extremes, propagate_free
from tether_planner.orbit import ReferenceOrbit
from tether_planner.tension_arc import propagate_tension, tension_arc_extremes

TOL = 1e-12
"""Required agreement, relative to the scales of the module docstring."""
N_STATES = 300


# --- scalar references (no code under test) ------------------------------------------------


def ref_elements(r, rdot, h, tau):
    """(epsilon, alpha, beta, delta, m, 1 - m) of Eq. 12-14, trigonometric cubic roots."""
    eps = 0.5 * (rdot**2 + (h / r) ** 2) + tau * r
    p, q = eps / tau, h * h / (2.0 * tau)
    angle = 2.0 * math.asin(math.sqrt(min(max(27.0 * q / (4.0 * p**3), 0.0), 1.0)))
    sum_rest = (4.0 * p / 3.0) * math.sin(angle / 6.0) ** 2
    alpha = p - sum_rest
    beta = 0.5 * (sum_rest + math.sqrt(sum_rest**2 + 4.0 * q / alpha))
    delta = -q / (alpha * beta)
    span = alpha - delta
    return eps, alpha, beta, delta, (alpha - beta) / span, (beta - delta) / span


def ref_time(phi, el, tau):
    """T - T_o (s) at phi in [0, pi].

    Beta F + m (beta - delta) s^3 R_D / 3 on [0, pi/2], mirrored.
    """
    _, alpha, beta, delta, m, mc = el
    scale = math.sqrt(2.0) / math.sqrt(tau * (alpha - delta))

    def half(x):
        s, c2 = math.sin(x), math.cos(x) ** 2
        d2 = c2 + mc * s * s
        return scale * (
            beta * s * elliprf(c2, d2, 1.0)
            + m * (beta - delta) * s**3 * elliprd(c2, 1.0, d2) / 3.0
        )

    period = 2.0 * half(0.5 * math.pi)
    return (period - half(math.pi - phi)) if phi > 0.5 * math.pi else half(phi), period


def ref_rate(phi, el, tau):
    """dt/dphi = sqrt(2) r / (sqrt(tau (alpha - delta)) Delta), Eq. 22 (s/rad)."""
    _, alpha, beta, delta, m, mc = el
    d2 = math.cos(phi) ** 2 + mc * math.sin(phi) ** 2
    radius = (beta - m * delta * math.sin(phi) ** 2) / d2
    return math.sqrt(2.0) * radius / (math.sqrt(tau * (alpha - delta)) * math.sqrt(d2))


def ref_phase(r, rdot, el, tau):
    """Phi in [0, pi) of a state, from the distances to both apses."""
    _, alpha, beta, delta, _, _ = el
    width = alpha - beta
    product = min(max(rdot**2 * r**2 / (2.0 * tau * (r - delta)), 0.0), 0.25 * width**2)
    small = (
        2.0 * product / (width + math.sqrt(max(width**2 - 4.0 * product, 0.0)))
        if width > 0.0
        else 0.0
    )
    d_peri, d_apo = (small, width - small) if r <= 0.5 * (alpha + beta) else (width - small, small)
    phi = math.atan2(math.sqrt(d_peri * (alpha - delta)), math.sqrt(d_apo * (beta - delta)))
    return math.pi - phi if rdot < 0.0 else phi


def ref_solve(target, el, tau):
    """Phi in [0, pi] with t(phi) = target: Newton inside a bisection bracket, to rounding."""
    lo, hi = 0.0, math.pi
    period = ref_time(math.pi, el, tau)[1]
    phi = math.pi * target / period
    for _ in range(200):
        residual = ref_time(phi, el, tau)[0] - target
        if residual <= 0.0:
            lo = phi
        if residual >= 0.0:
            hi = phi
        trial = phi - residual / ref_rate(phi, el, tau)
        new = trial if lo <= trial <= hi else 0.5 * (lo + hi)
        if abs(new - phi) <= 4e-15 or abs(residual) <= 1e-15 * period or hi - lo <= 4e-15:
            return new
        phi = new
    raise AssertionError("reference phase solve did not converge")


def ref_angle(phi, el, h, tau):
    """Theta - theta_o at phi in [0, pi], Eq. 20 with the factor h (rad)."""
    _, alpha, beta, delta, m, mc = el
    n = delta * m / beta
    coef = math.sqrt(2.0) / (math.sqrt(tau * (alpha - delta)) * beta * delta)

    def combo(x):
        s, c2 = math.sin(x), math.cos(x) ** 2
        d2 = c2 + mc * s * s
        f = s * elliprf(c2, d2, 1.0)
        return beta * f + (delta - beta) * (
            f + n / 3.0 * s**3 * elliprj(c2, d2, 1.0, 1.0 - n * s * s)
        )

    k = elliprf(0.0, mc, 1.0)
    complete = beta * k + (delta - beta) * (k + n / 3.0 * elliprj(0.0, mc, 1.0, 1.0 - n))
    value = (2.0 * complete - combo(math.pi - phi)) if phi > 0.5 * math.pi else combo(phi)
    return h * coef * value


def ref_tension(x, dt, tau, omega):
    """One rotating-frame state over a full-tension arc: inertial axes, elements, phases, back."""
    px, py = x[0], x[1]
    vx, vy = x[2] - omega * x[1], x[3] + omega * x[0]
    r = math.hypot(px, py)
    h = px * vy - py * vx
    rdot = (px * vx + py * vy) / r
    el = ref_elements(r, rdot, h, tau)
    _, alpha, beta, delta, m, mc = el
    phi0 = ref_phase(r, rdot, el, tau)
    t0, period = ref_time(phi0, el, tau)
    revolutions = math.floor((t0 + dt) / period)
    target = min(max(t0 + dt - revolutions * period, 0.0), period)
    phi = ref_solve(target, el, tau)
    theta = (
        math.atan2(py, px)
        - ref_angle(phi0, el, h, tau)
        + revolutions * ref_angle(math.pi, el, h, tau)
        + ref_angle(phi, el, h, tau)
    )
    d2 = math.cos(phi) ** 2 + mc * math.sin(phi) ** 2
    radius = (beta - m * delta * math.sin(phi) ** 2) / d2
    radial_speed = m * (beta - delta) * math.sin(2.0 * phi) / d2**2 / ref_rate(phi, el, tau)
    transverse = h / radius
    pos = np.array([radius * math.cos(theta), radius * math.sin(theta)])
    vel = np.array(
        [
            radial_speed * math.cos(theta) - transverse * math.sin(theta),
            radial_speed * math.sin(theta) + transverse * math.cos(theta),
        ]
    )
    c, s = math.cos(-omega * dt), math.sin(-omega * dt)
    rot = np.array([[c, -s], [s, c]])
    p, v = rot @ pos, rot @ vel
    return np.array([p[0], p[1], v[0] + omega * p[1], v[1] - omega * p[0]]), el, period


def ref_cw(x, dt, omega):
    """Eq. 9's transition matrix times the state."""
    psi = omega * dt
    s, c = math.sin(psi), math.cos(psi)
    phi = np.array(
        [
            [4.0 - 3.0 * c, 0.0, s / omega, 2.0 * (1.0 - c) / omega],
            [6.0 * (s - psi), 1.0, 2.0 * (c - 1.0) / omega, (4.0 * s - 3.0 * psi) / omega],
            [3.0 * omega * s, 0.0, c, 2.0 * s],
            [6.0 * omega * (c - 1.0), 0.0, -2.0 * s, 4.0 * c - 3.0],
        ]
    )
    return phi @ np.asarray(x, dtype=float)


# --- random cases --------------------------------------------------------------------------


def random_states(seed, n=N_STATES):
    """Rotating-frame states, tau and omega over the planner's range (as test_tension_arc's)."""
    rng = np.random.default_rng(seed)
    r = 10.0 ** rng.uniform(-1.0, 5.0, n)
    v = 10.0 ** rng.uniform(-2.0, 2.7, n)
    a, b = rng.uniform(-math.pi, math.pi, (2, n))
    x = np.stack([r * np.cos(a), r * np.sin(a), v * np.cos(b), v * np.sin(b)], axis=-1)
    return x, rng


@pytest.mark.parametrize("tau", [0.3, 2.0, 10.0])
def test_tension_propagation_matches_scalar_reference(tau):
    omega = 2.0 * math.pi / 5400.0
    x, rng = random_states(int(tau * 10))
    refs = [ref_tension(xi, 0.0, tau, omega) for xi in x]
    periods = np.array([p for _, _, p in refs])
    dt = periods * rng.uniform(0.0, 5.0, x.shape[0])
    got = propagate_tension(x, dt, tau, omega)
    worst = 0.0
    for xi, dti, gi in zip(x, dt, got, strict=True):
        want, el, _ = ref_tension(xi, float(dti), tau, omega)
        length, speed = el[1], math.sqrt(2.0 * el[0]) + omega * el[1]
        err = max(
            np.abs(gi[:2] - want[:2]).max() / length, np.abs(gi[2:] - want[2:]).max() / speed
        )
        worst = max(worst, err)
    assert worst < TOL, worst


def test_tension_extremes_match_reference_apses():
    """r_max/r_min are alpha/beta once the arc passes the apsis.

    r_dot extremes at the end points otherwise.
    """
    tau, omega = 2.0, 2.0 * math.pi / 5400.0
    x, rng = random_states(7)
    refs = [ref_tension(xi, 0.0, tau, omega) for xi in x]
    periods = np.array([p for _, _, p in refs])
    dt = periods * rng.uniform(1.0, 3.0, x.shape[0])  # at least one period: both apses are passed
    ext = tension_arc_extremes(x, dt, tau, omega)
    alpha = np.array([el[1] for _, el, _ in refs])
    beta = np.array([el[2] for _, el, _ in refs])
    np.testing.assert_allclose(ext["r_max"], alpha, rtol=TOL)
    np.testing.assert_allclose(ext["r_min"], beta, rtol=1e-12, atol=TOL * alpha.max())


def test_free_propagation_matches_transition_matrix():
    omega = 2.0 * math.pi / 5400.0
    x, rng = random_states(3)
    dt = rng.uniform(0.0, 20000.0, x.shape[0])
    got = propagate_free(x, dt, omega)
    want = np.array([ref_cw(xi, ti, omega) for xi, ti in zip(x, dt, strict=True)])
    scale = np.abs(x).max(axis=1)[:, None] * (1.0 + omega * dt[:, None]) * 10.0
    assert np.all(np.abs(got - want) <= 1e-13 * scale)


def test_free_arc_max_separation_matches_dense_sampling():
    """The sampled-then-Newton maximum is that of 20001 samples refined by golden section."""
    omega = 2.0 * math.pi / 5400.0
    x, rng = random_states(5, n=40)
    dt = rng.uniform(0.0, 7000.0, x.shape[0])
    got = free_arc_extremes(x, dt, omega)[0]
    for xi, ti, gi in zip(x, dt, got, strict=True):
        t = np.linspace(0.0, ti, 20001)
        r = np.array([math.hypot(*ref_cw(xi, tt, omega)[:2]) for tt in t])
        j = int(np.argmax(r))
        lo, hi = t[max(j - 1, 0)], t[min(j + 1, t.size - 1)]
        ratio = (math.sqrt(5.0) - 1.0) / 2.0
        for _ in range(80):
            a, b = hi - ratio * (hi - lo), lo + ratio * (hi - lo)
            if math.hypot(*ref_cw(xi, a, omega)[:2]) > math.hypot(*ref_cw(xi, b, omega)[:2]):
                hi = b
            else:
                lo = a
        best = max(r[j], math.hypot(*ref_cw(xi, 0.5 * (lo + hi), omega)[:2]))
        assert gi == pytest.approx(best, rel=1e-12)


def test_plan_metrics_release_state_matches_scalar_composition():
    """Free arc, tension arc, free arc, tension arc: the batch equals the scalar chain.

    A chain starting at the orbiter is worse conditioned than one arc (the first
    tension arc is nearly radial, and later free arcs stretch errors along track),
    so rounding-level differences grow: the tolerance is 1e-10 of the release
    state's scale (the implementation before the fast path differed from this
    reference by up to 2e-11 on the same cases).
    """
    orbit = ReferenceOrbit.from_period(5400.0)
    rng = np.random.default_rng(11)
    n, v0, tau, t_final = 30, 10.0, 5.0, 3600.0
    theta0 = rng.uniform(-math.pi, math.pi, n)
    switches = np.sort(rng.uniform(0.0, t_final, (n, 3)), axis=1)
    got = plan_metrics(theta0, switches, v0, tau, t_final, orbit).release_state
    for th, sw, gi in zip(theta0, switches, got, strict=True):
        x = np.array([0.0, 0.0, -v0 * math.sin(th), -v0 * math.cos(th)])
        bounds = [0.0, *sw, t_final]
        for i in range(4):
            dt = bounds[i + 1] - bounds[i]
            x = ref_tension(x, dt, tau, orbit.omega)[0] if i % 2 else ref_cw(x, dt, orbit.omega)
        length = max(np.abs(x[:2]).max(), 1.0)
        speed = max(np.abs(x[2:]).max(), v0)
        assert np.abs(gi[:2] - x[:2]).max() <= 1e-10 * length
        assert np.abs(gi[2:] - x[2:]).max() <= 1e-10 * speed
