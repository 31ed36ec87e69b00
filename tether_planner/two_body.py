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

Cost: one DOP853 integration per arc, 3-7 ms for the single-arc optima of the
paper's grid, so ``optimizer.plan`` runs it (small-payload limit) on every plan,
after its ``solve_time`` is taken; :func:`with_model_validity` re-runs it for a
finite mass ratio.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from scipy.integrate import solve_ivp

from .orbit import ReferenceOrbit
from .trajectory import arc_schedule, ejection_state

LINEAR_MODEL_TOLERANCE = 0.05
"""Largest relative Delta E error (two-body vs Eq. 25) of a plan flagged as valid."""
RTOL = 1e-12
ATOL = 1e-6
"""DOP853 tolerances (relative; absolute in m and m/s on Earth-centred coordinates of ~7e6 m)."""


def _rhs(mu: float, tau: float, payload_share: float, orbiter_share: float):
    """[r_p, v_p, r_o, v_o]_dot: gravity on both bodies, tether tension tau M along their line."""
    def rhs(t, y):
        xp, yp, vxp, vyp, xo, yo, vxo, vyo = y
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
        tau = tau_max if arc.tension else 0.0
        res = solve_ivp(_rhs(orbit.mu, tau, payload_share, orbiter_share), (arc.t_start, arc.t_end), y,
                        method="DOP853", rtol=RTOL, atol=ATOL)
        if not res.success:
            raise ArithmeticError(f"two-body integration failed on arc [{arc.t_start:g}, {arc.t_end:g}] s: "
                                  f"{res.message}")
        y = res.y[:, -1]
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
