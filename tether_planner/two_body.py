"""Model validity: a plan flown in the full nonlinear two-body problem (issue 8, item 4).

The payload (mass m1) and the orbiter (m2) are point masses around the Earth
(mu = ``orbit.mu``, 3.986004418e14 m^3/s^2 by default), each under exact
inverse-square gravity, joined by the tether on tension arcs: tension
T = M tau (M = m1 m2/(m1 + m2), the reduced mass, as in Eq. 3) along the line
between them, so the payload accelerates by -T/m1 and the orbiter by +T/m2
along the unit vector from orbiter to payload, and their separation by -tau.
The default is the paper's small-payload limit (mass_ratio = m1/m2 = 0): the
orbiter is the centre of mass and stays on the circular reference orbit.

Frame mapping. The planar Earth-centred inertial axes coincide at t = 0 with
the rotating frame of the paper: X radial (rho), Y along-track (eta). The centre
of mass starts at (R0, 0) with the circular velocity (0, V0), and the payload
and orbiter start at the centre of mass (rho = eta = 0) with the ejection
velocity of Eq. 23 shared in the inverse mass ratio. At time t the rotating
axes are e_rho = (cos Omega t, sin Omega t), e_eta = (-sin Omega t, cos Omega t),
and a separation vector d maps to rho = d.e_rho, eta = d.e_eta: the rectilinear
(Cartesian) form of "rho is altitude, eta is along-track" of Eq. 24, which is
what the straight tether acts along. Eq. 24 itself replaces the payload's radius
|R0 e_rho + d| by R0 + rho, a second-order difference that Eq. 25 shares.

Compared quantity. ``two_body_delta_e_j_kg`` is the payload's exact specific
energy at release, |v|^2/2 - mu/|r|, minus that of the circular orbit
(-mu/(2 R0)); ``linear_model_error`` is |that - Eq. 25 of the plan| / |Eq. 25|.
It measures the plan's model as a whole: the Hill linearisation, the
second-order energy of Eq. 25 and, for the paper's model, the gravity gradient
dropped on tension arcs. ``linear_model_valid`` is that error at most
LINEAR_MODEL_TOLERANCE.

Propagation. On free arcs the tether is slack and each body flies its own
Kepler orbit, propagated in closed form (:func:`kepler_propagate`: universal
variable, Lagrange f and g; Vallado, Fundamentals of Astrodynamics and
Applications, Algorithm 8). Tension arcs are integrated with DOP853 (Hairer's
compiled code through ``scipy.integrate.ode``, whose per-step overhead is a
fraction of ``solve_ivp``'s) at RTOL, ATOL.

Cost: about 0.6 ms for the single-arc optima of the paper's grid (the
DOP853-everywhere version took 4 ms), so ``optimizer.plan`` runs it
(small-payload limit) on every plan, after its ``solve_time`` is taken;
:func:`with_model_validity` re-runs it for a finite mass ratio.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.integrate import ode

from .orbit import ReferenceOrbit
from .trajectory import arc_schedule, ejection_state

LINEAR_MODEL_TOLERANCE = 0.05
"""Largest relative Delta E error (two-body vs Eq. 25) of a plan flagged as valid."""
RTOL = 1e-12
ATOL = 1e-6
"""DOP853 tolerances (relative; absolute in m and m/s on Earth-centred coordinates of ~7e6 m)."""
KEPLER_MAX_ITERATIONS = 50
"""Newton iterations allowed for the universal anomaly (from Vallado's guess it converges in < 10)."""
_MAX_STEPS = 10**7
"""DOP853 step limit on one tension arc: effectively none, as with ``solve_ivp``."""


def _stumpff(psi):
    """Stumpff functions c2(psi), c3(psi) (dimensionless), elementwise.

    |psi| < 0.01 uses the Taylor series (truncation < 1e-20) where the closed forms cancel.
    """
    psi = np.asarray(psi, dtype=float)
    small = np.abs(psi) < 1e-2
    c2 = 0.5 + psi * (-1 / 24 + psi * (1 / 720 + psi * (-1 / 40320 + psi / 3628800)))
    c3 = 1 / 6 + psi * (-1 / 120 + psi * (1 / 5040 + psi * (-1 / 362880 + psi / 39916800)))
    if small.all():
        return c2, c3
    big = np.where(small, 1.0, psi)
    s = np.sqrt(np.abs(big))
    # Elliptic (psi > 0): 2 sin^2(s/2) is 1 - cos s without its cancellation; hyperbolic: cosh s - 1.
    c2_big = np.where(big > 0, 2.0 * np.sin(0.5 * s) ** 2, -2.0 * np.sinh(0.5 * s) ** 2) / big
    c3_big = np.where(big > 0, s - np.sin(s), np.sinh(s) - s) / (np.abs(big) * s)
    return np.where(small, c2, c2_big), np.where(small, c3, c3_big)


def kepler_propagate(r0, v0, dt: float, mu: float):
    """Keplerian (two-body, point-mass Earth) propagation of one or more bodies over dt.

    Universal-variable formulation: Newton on the universal anomaly chi, then the
    Lagrange coefficients f, g, f_dot, g_dot (Vallado, Algorithm 8). Valid for
    elliptic, parabolic and hyperbolic orbits and dt of either sign.

    Parameters
    ----------
    r0, v0 : array_like, shape (n, 2)
        Earth-centred positions (m) and velocities (m/s).
    dt : float
        Duration (s).
    mu : float
        Gravitational parameter (m^3/s^2), > 0.

    Returns
    -------
    r, v : ndarray, shape (n, 2)
        Positions (m) and velocities (m/s) after dt.

    Raises
    ------
    ArithmeticError
        When Newton does not converge in KEPLER_MAX_ITERATIONS iterations.
    """
    r0, v0 = np.asarray(r0, dtype=float), np.asarray(v0, dtype=float)
    sqrt_mu = math.sqrt(mu)
    r0n = np.hypot(r0[:, 0], r0[:, 1])
    sigma0 = np.einsum("ij,ij->i", r0, v0) / sqrt_mu
    alpha = 2.0 / r0n - np.einsum("ij,ij->i", v0, v0) / mu   # 1/a (1/m)
    # Vallado's guesses: mean motion for ellipses; for the rest, the slope d chi/dt = sqrt(mu)/r at t = 0.
    chi = np.where(alpha * r0n > 1e-6, sqrt_mu * dt * alpha, sqrt_mu * dt / r0n)
    for _ in range(KEPLER_MAX_ITERATIONS):
        psi = chi * chi * alpha
        c2, c3 = _stumpff(psi)
        chi2 = chi * chi
        r = chi2 * c2 + sigma0 * chi * (1.0 - psi * c3) + r0n * (1.0 - psi * c2)   # = |r(t)| (m)
        t_chi = chi2 * chi * c3 + sigma0 * chi2 * c2 + r0n * chi * (1.0 - psi * c3)   # = sqrt(mu) t(chi)
        step = (sqrt_mu * dt - t_chi) / r
        chi = chi + step
        if np.all(np.abs(step) <= 1e-13 * np.maximum(np.abs(chi), 1e-300)):
            break
    else:
        raise ArithmeticError(f"Kepler solve over dt = {dt:g} s did not converge in {KEPLER_MAX_ITERATIONS} "
                              f"iterations (alpha = {alpha} 1/m)")
    psi = chi * chi * alpha
    c2, c3 = _stumpff(psi)
    chi2 = chi * chi
    r = chi2 * c2 + sigma0 * chi * (1.0 - psi * c3) + r0n * (1.0 - psi * c2)
    f = 1.0 - chi2 * c2 / r0n
    g = dt - chi2 * chi * c3 / sqrt_mu
    g_dot = 1.0 - chi2 * c2 / r
    f_dot = sqrt_mu * chi * (psi * c3 - 1.0) / (r * r0n)
    return f[:, None] * r0 + g[:, None] * v0, f_dot[:, None] * r0 + g_dot[:, None] * v0


def _rhs(mu: float, tau: float, payload_share: float, orbiter_share: float):
    """[r_p, v_p, r_o, v_o]_dot: gravity on both bodies, tether tension tau M along their line."""
    def rhs(t, y):
        # Python floats: unpacking and scalar arithmetic on numpy scalars would double the cost of a call.
        xp, yp, vxp, vyp, xo, yo, vxo, vyo = y.tolist()
        gp = mu / math.hypot(xp, yp) ** 3
        go = mu / math.hypot(xo, yo) ** 3
        dx, dy = xp - xo, yp - yo
        r = math.hypot(dx, dy)
        ux, uy = (dx / r, dy / r) if r > 0.0 else (0.0, 0.0)
        # T/m1 = tau M/m1 = tau m2/(m1+m2); T/m2 = tau m1/(m1+m2).
        ap, ao = tau * payload_share, tau * orbiter_share
        return [vxp, vyp, -gp * xp - ap * ux, -gp * yp - ap * uy,
                vxo, vyo, -go * xo + ao * ux, -go * yo + ao * uy]
    return rhs


def _integrate_tension(y, arc, mu: float, tau: float, payload_share: float, orbiter_share: float):
    """State [r_p, v_p, r_o, v_o] (m, m/s) at the end of a tension arc, by DOP853 from y at its start."""
    solver = ode(_rhs(mu, tau, payload_share, orbiter_share)).set_integrator(
        "dop853", rtol=RTOL, atol=ATOL, nsteps=_MAX_STEPS)
    solver.set_initial_value(y, arc.t_start)
    y_end = solver.integrate(arc.t_end)
    if not solver.successful():
        raise ArithmeticError(f"two-body integration failed on arc [{arc.t_start:g}, {arc.t_end:g}] s: "
                              f"DOP853 return code {solver.get_return_code()}")
    return y_end


def propagate(theta0: float, switch_times, *, v0: float, tau_max: float, t_final: float, orbit: ReferenceOrbit,
              mass_ratio: float = 0.0) -> dict:
    """Fly a plan in the two-body problem and return the payload at release.

    Parameters
    ----------
    theta0, switch_times, v0, tau_max, t_final
        The plan, as in ``evaluation.evaluate`` (rad, s, m/s, m/s^2 = T/M, s).
    orbit : ReferenceOrbit
        Circular orbit of the centre of mass at t = 0 (radius m, mu m^3/s^2).
    mass_ratio : float
        m1/m2 (payload/orbiter), >= 0; 0 is the small-payload limit.

    Returns
    -------
    dict
        ``payload`` and ``orbiter`` (4,) Earth-centred [x, y, vx, vy] (m, m/s) at release;
        ``release_state`` (4,) the separation in the rotating frame (m, m/s), same mapping
        as at t = 0; ``delta_e`` (J/kg) the payload's exact energy gain.
    """
    if not (math.isfinite(mass_ratio) and 0.0 <= mass_ratio <= 1.0e6):
        raise ValueError(f"mass_ratio must be in [0, 1e6], got {mass_ratio!r}")
    payload_share, orbiter_share = 1.0 / (1.0 + mass_ratio), mass_ratio / (1.0 + mass_ratio)
    rel_v = ejection_state(v0, float(theta0))[2:]
    vc = orbit.speed
    y = np.array([orbit.radius, 0.0, payload_share * rel_v[0], vc + payload_share * rel_v[1],
                  orbit.radius, 0.0, -orbiter_share * rel_v[0], vc - orbiter_share * rel_v[1]])
    for arc in arc_schedule(switch_times, t_final):
        if arc.t_end <= arc.t_start:
            continue
        if arc.tension:
            y = _integrate_tension(y, arc, orbit.mu, tau_max, payload_share, orbiter_share)
        else:
            r, v = kepler_propagate(y.reshape(2, 2, 2)[:, 0], y.reshape(2, 2, 2)[:, 1], arc.t_end - arc.t_start,
                                    orbit.mu)
            y = np.stack([r, v], axis=1).ravel()
    payload, orbiter = y[:4], y[4:]
    omega = orbit.omega
    c, s = math.cos(omega * t_final), math.sin(omega * t_final)
    e_rho, e_eta = np.array([c, s]), np.array([-s, c])
    d, w = payload[:2] - orbiter[:2], payload[2:] - orbiter[2:]
    rho, eta = float(d @ e_rho), float(d @ e_eta)
    # Rotating-frame rates: inertial relative velocity minus Omega x d.
    release = np.array([rho, eta, float(w @ e_rho) + omega * eta, float(w @ e_eta) - omega * rho])
    energy = 0.5 * float(payload[2:] @ payload[2:]) - orbit.mu / math.hypot(payload[0], payload[1])
    return {"payload": payload, "orbiter": orbiter, "release_state": release, "delta_e": energy - orbit.energy}


def model_validity(evaluation, mass_ratio: float = 0.0) -> dict:
    """Two-body check of an evaluated plan (a ``PlanEvaluation``).

    Returns
    -------
    dict
        ``two_body_delta_e_j_kg`` (J/kg), ``two_body_release_separation_m`` (m),
        ``linear_model_error`` (dimensionless, relative to |Eq. 25|),
        ``linear_model_valid`` (bool, error <= LINEAR_MODEL_TOLERANCE); when the
        integration fails, only ``linear_model_valid`` = False and ``two_body_error``.
    """
    orbit = ReferenceOrbit.from_period(evaluation.orbit_period)
    try:
        out = propagate(evaluation.theta0, evaluation.switch_times, v0=evaluation.v0, tau_max=evaluation.tau_max,
                        t_final=evaluation.t_final, orbit=orbit, mass_ratio=mass_ratio)
    except ArithmeticError as exc:
        # A failed check must not turn a plan into a failure: it is reported as unchecked.
        return {"linear_model_valid": False, "two_body_error": str(exc)}
    error = abs(out["delta_e"] - evaluation.delta_e) / max(abs(evaluation.delta_e), 1e-12)
    return {
        "two_body_delta_e_j_kg": float(out["delta_e"]),
        "two_body_release_separation_m": float(math.hypot(*out["release_state"][:2])),
        "linear_model_error": float(error),
        "linear_model_valid": bool(error <= LINEAR_MODEL_TOLERANCE),
    }


def with_model_validity(solution, mass_ratio: float = 0.0):
    """The PlanSolution with :func:`model_validity`'s fields added to its ``extra``."""
    return dataclasses.replace(solution, extra={**solution.extra, **model_validity(solution.evaluation, mass_ratio)})
