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
Applications, Algorithm 8), compiled. Tension arcs are integrated by the
compiled Dormand-Prince 8(5,3) of ``dop853.py`` (the method and step-size
control of scipy's ``solve_ivp(method='DOP853')``) at RTOL, ATOL, which keep
Delta E within ~1e-10 (relative) of the tightest DOP853 scipy allows.

Cost: about 50 us for a single-arc optimum (v0 = 10 m/s, T_f = 1-1.5 h;
scipy's ``ode('dop853')`` with a Python right-hand side took 0.6 ms, DOP853 on
every arc 4 ms; tension arcs passing within ~40 m of the orbiter need many
small steps: ~1 ms, formerly 12 ms), so ``optimizer.plan`` runs it
(small-payload limit) on every plan, after its ``solve_time`` is taken
(:func:`model_validity` also takes a finite mass ratio). The kernels
compile on first use (~1.5 s, then cached on disk).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import dop853
from .compiled import jit
from .errors import InvalidProblem, NumericalFailure
from .evaluation import reel_stretches
from .orbit import ReferenceOrbit
from .problem import LoftingProblem, Plan
from .trajectory import arc_schedule, ejection_state

LINEAR_MODEL_TOLERANCE = 0.05
"""Largest relative Delta E error (two-body vs Eq. 25) of a plan flagged as valid."""
RTOL = 1e-13
ATOL = 1e-10
"""DOP853 tolerances: relative; absolute in m and m/s.

On Earth-centred coordinates of ~7e6 m ATOL bounds the velocities' error, RTOL the positions'."""
_MAX_STEPS = dop853.MAX_STEPS
"""DOP853 step limit on one tension arc."""
KEPLER_MAX_ITERATIONS = 50
"""Newton iterations allowed for the universal anomaly (from Vallado's guess it takes < 10)."""


@jit
def _stumpff(psi):
    """Stumpff functions c2(psi), c3(psi) (dimensionless).

    |psi| < 0.01 uses the Taylor series (truncation < 1e-20) where the closed forms cancel.
    """
    if abs(psi) < 1e-2:
        return (
            0.5 + psi * (-1 / 24 + psi * (1 / 720 + psi * (-1 / 40320 + psi / 3628800))),
            1 / 6 + psi * (-1 / 120 + psi * (1 / 5040 + psi * (-1 / 362880 + psi / 39916800))),
        )
    s = math.sqrt(abs(psi))
    if psi > 0.0:
        # Elliptic: 2 sin^2(s/2) is 1 - cos s without its cancellation.
        return 2.0 * math.sin(0.5 * s) ** 2 / psi, (s - math.sin(s)) / (psi * s)
    # Hyperbolic: 2 sinh^2(s/2) = cosh s - 1.
    return -2.0 * math.sinh(0.5 * s) ** 2 / psi, (math.sinh(s) - s) / (-psi * s)


@jit
def _kepler_bodies(r0, v0, dt, mu, max_iterations, r_out, v_out):
    """:func:`kepler_propagate` into r_out, v_out (n, 2).

    The index of the first body whose Newton solve did not converge in max_iterations, or -1.
    """
    sqrt_mu = math.sqrt(mu)
    for body in range(r0.shape[0]):
        x, y, vx, vy = r0[body, 0], r0[body, 1], v0[body, 0], v0[body, 1]
        r0n = math.hypot(x, y)
        sigma0 = (x * vx + y * vy) / sqrt_mu
        alpha = 2.0 / r0n - (vx * vx + vy * vy) / mu  # 1/a (1/m)
        # Vallado's guesses: mean motion for ellipses; for the rest, the slope d chi/dt =
        # sqrt(mu)/r at t = 0.
        chi = sqrt_mu * dt * alpha if alpha * r0n > 1e-6 else sqrt_mu * dt / r0n
        for _ in range(max_iterations):
            psi = chi * chi * alpha
            c2, c3 = _stumpff(psi)
            chi2 = chi * chi
            r = (
                chi2 * c2 + sigma0 * chi * (1.0 - psi * c3) + r0n * (1.0 - psi * c2)
            )  # = |r(t)| (m)
            t_chi = (
                chi2 * chi * c3 + sigma0 * chi2 * c2 + r0n * chi * (1.0 - psi * c3)
            )  # = sqrt(mu) t(chi)
            step = (sqrt_mu * dt - t_chi) / r
            chi += step
            if abs(step) <= 1e-13 * max(abs(chi), 1e-300):  # False for NaN
                break
        else:
            return body
        psi = chi * chi * alpha
        c2, c3 = _stumpff(psi)
        chi2 = chi * chi
        r = chi2 * c2 + sigma0 * chi * (1.0 - psi * c3) + r0n * (1.0 - psi * c2)
        f = 1.0 - chi2 * c2 / r0n
        g = dt - chi2 * chi * c3 / sqrt_mu
        g_dot = 1.0 - chi2 * c2 / r
        f_dot = sqrt_mu * chi * (psi * c3 - 1.0) / (r * r0n)
        r_out[body, 0], r_out[body, 1] = f * x + g * vx, f * y + g * vy
        v_out[body, 0], v_out[body, 1] = f_dot * x + g_dot * vx, f_dot * y + g_dot * vy
    return -1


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
    NumericalFailure
        When Newton does not converge in KEPLER_MAX_ITERATIONS iterations.
    """
    r0, v0 = np.ascontiguousarray(r0, dtype=float), np.ascontiguousarray(v0, dtype=float)
    r, v = np.empty_like(r0), np.empty_like(v0)
    failed = _kepler_bodies(r0, v0, float(dt), float(mu), KEPLER_MAX_ITERATIONS, r, v)
    if failed >= 0:
        alpha = 2.0 / math.hypot(*r0[failed]) - float(v0[failed] @ v0[failed]) / mu
        raise NumericalFailure(
            f"Kepler solve over dt = {dt:g} s did not converge in {KEPLER_MAX_ITERATIONS} "
            f"iterations (body {failed}, alpha = {alpha:g} 1/m)"
        )
    return r, v


@jit
def _accelerations(y, params, out):
    """Out = d/dt [r_p, v_p, r_o, v_o].

    Inverse-square gravity (params[0] = mu, m^3/s^2) on both bodies, and the tether pulling them
    towards each other (no pull when they coincide) with the tension per reduced mass T/M =
    params[1] (m/s^2; the payload feels params[2] of it, the orbiter params[3]). With params[4]
    set, the winch holds the cable rate instead (the reel at the speed limit): T/M is the tension
    that keeps r_ddot = 0, (|w|^2 - r_dot^2 + d . (g_p - g_o)) / r, within [0, params[1]].
    """
    mu, tension, payload_share, orbiter_share = params[0], params[1], params[2], params[3]
    xp, yp, xo, yo = y[0], y[1], y[4], y[5]
    gp = mu / math.hypot(xp, yp) ** 3
    go = mu / math.hypot(xo, yo) ** 3
    dx, dy = xp - xo, yp - yo
    r = math.hypot(dx, dy)
    ux, uy = (dx / r, dy / r) if r > 0.0 else (0.0, 0.0)
    if params[4] != 0.0 and r > 0.0:
        wx, wy = y[2] - y[6], y[3] - y[7]
        rdot = ux * wx + uy * wy
        pull = (
            wx * wx + wy * wy - rdot * rdot - dx * (gp * xp - go * xo) - dy * (gp * yp - go * yo)
        )
        tension = min(max(pull / r, 0.0), tension)
    payload_acc, orbiter_acc = tension * payload_share, tension * orbiter_share
    out[0], out[1] = y[2], y[3]
    out[2], out[3] = -gp * xp - payload_acc * ux, -gp * yp - payload_acc * uy
    out[4], out[5] = y[6], y[7]
    out[6], out[7] = -go * xo + orbiter_acc * ux, -go * yo + orbiter_acc * uy


@jit
def _dop853_arc(y0, t_start, t_end, params, rtol, atol, max_steps, tableau):
    """[r_p, v_p, r_o, v_o] (m, m/s) under _accelerations from t_start to t_end (s).

    By the shared DOP853 (error norm over all 8 components, as ``solve_ivp``); returns (y, status,
    t reached) of ``dop853.integrate``.
    """
    return dop853.integrate(
        _accelerations,
        dop853.no_monitor,
        params,
        0.0,
        y0,
        t_start,
        t_end,
        rtol,
        atol,
        y0.size,
        max_steps,
        tableau,
    )


def _integrate_tension(
    y, arc, mu: float, tau: float, payload_share: float, orbiter_share: float, hold: bool = False
):
    """State [r_p, v_p, r_o, v_o] (m, m/s) at the end of a tension arc, by DOP853 from its start y.

    ``hold``: the winch holds the cable rate with the tension that takes, up to tau (a reel at
    the speed limit). Raises NumericalFailure when the step size collapses (a singular or
    non-finite right-hand side) or the arc needs more than _MAX_STEPS steps.
    """
    params = np.array([mu, tau, payload_share, orbiter_share, float(hold)])
    y_end, status, t_fail = _dop853_arc(
        np.ascontiguousarray(y, dtype=float),
        arc.t_start,
        arc.t_end,
        params,
        RTOL,
        ATOL,
        _MAX_STEPS,
        dop853.tableau(),
    )
    if status != dop853.SUCCESS:
        reason = (
            "the step size fell below the spacing of t or is NaN (singular or non-finite "
            "right-hand side)"
            if status == dop853.STEP_TOO_SMALL
            else f"more than {_MAX_STEPS} steps needed"
        )
        raise NumericalFailure(
            f"two-body integration failed on arc [{arc.t_start:g}, {arc.t_end:g}] s "
            f"at t = {t_fail:g} s: {reason}"
        )
    return y_end


@dataclass(frozen=True)
class _Piece:
    """A stretch of a plan flown one way: free, full tension, or the cable rate held (s)."""

    t_start: float
    t_end: float
    tension: bool
    hold: bool = False


def _pieces(plan: Plan, problem: LoftingProblem) -> list:
    """The plan's arcs with its reels at the speed limit (``evaluation.reel_stretches``) cut out.

    The stretches are flown where the problem's model puts them, holding the cable rate the
    two-body flight has when it gets there.
    """
    out = []
    stretches = reel_stretches(plan, problem)
    for arc in arc_schedule(plan.switch_times, problem.t_final):
        t = arc.t_start
        for a, b in stretches if arc.tension else ():
            if arc.t_start <= a < arc.t_end:
                out += [_Piece(t, a, True), _Piece(a, b, True, hold=True)]
                t = b
        out.append(_Piece(t, arc.t_end, arc.tension))
    return out


def propagate(
    plan: Plan, problem: LoftingProblem, *, mass_ratio: float = 0.0, orbit: ReferenceOrbit = None
) -> dict:
    """Fly a plan in the two-body problem and return the payload at release.

    Parameters
    ----------
    plan : Plan
        Ejection angle (rad, Eq. 23) and switching times (s).
    problem : LoftingProblem
        Its ``v0`` (m/s), ``tau_max`` (m/s^2 = T/M), ``t_final`` (s) and ``orbit``.
    mass_ratio : float
        m1/m2 (payload/orbiter), >= 0; 0 is the small-payload limit.
    orbit : ReferenceOrbit, optional
        Circular orbit of the centre of mass at t = 0 (radius m, mu m^3/s^2); default the
        problem's (Earth's mu). Another mu (mu -> 0: the straight-line limit) checks the model.

    Returns
    -------
    dict
        ``payload`` and ``orbiter`` (4,) Earth-centred [x, y, vx, vy] (m, m/s) at release;
        ``release_state`` (4,) the separation in the rotating frame (m, m/s), same mapping
        as at t = 0; ``delta_e`` (J/kg) the payload's exact energy gain.
    """
    if not (math.isfinite(mass_ratio) and 0.0 <= mass_ratio <= 1.0e6):
        raise InvalidProblem(f"mass_ratio must be in [0, 1e6], got {mass_ratio!r}")
    payload_share, orbiter_share = 1.0 / (1.0 + mass_ratio), mass_ratio / (1.0 + mass_ratio)
    orbit, t_final = orbit or problem.orbit, problem.t_final
    rel_v = ejection_state(problem.v0, plan.theta0)[2:]
    vc = orbit.speed
    y = np.array(
        [
            orbit.radius,
            0.0,
            payload_share * rel_v[0],
            vc + payload_share * rel_v[1],
            orbit.radius,
            0.0,
            -orbiter_share * rel_v[0],
            vc - orbiter_share * rel_v[1],
        ]
    )
    for arc in _pieces(plan, problem):
        if arc.t_end <= arc.t_start:
            continue
        if arc.tension:
            y = _integrate_tension(
                y, arc, orbit.mu, problem.tau_max, payload_share, orbiter_share, arc.hold
            )
        else:
            r, v = kepler_propagate(
                y.reshape(2, 2, 2)[:, 0],
                y.reshape(2, 2, 2)[:, 1],
                arc.t_end - arc.t_start,
                orbit.mu,
            )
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
    return {
        "payload": payload,
        "orbiter": orbiter,
        "release_state": release,
        "delta_e": energy - orbit.energy,
    }


def model_validity(evaluation, mass_ratio: float = 0.0) -> dict:
    """Two-body check of an evaluated plan (a ``PlanEvaluation``), see :func:`plan_validity`."""
    return plan_validity(evaluation.plan, evaluation.problem, evaluation.delta_e, mass_ratio)


def plan_validity(plan: Plan, problem: LoftingProblem, delta_e: float, mass_ratio: float = 0.0):
    """Two-body check of a plan whose model (``problem.model``) gives it ``delta_e`` (J/kg).

    Returns
    -------
    dict
        ``two_body_delta_e_j_kg`` (J/kg), ``two_body_release_separation_m`` (m),
        ``linear_model_error`` (dimensionless, relative to |Eq. 25|),
        ``linear_model_valid`` (bool, error <= LINEAR_MODEL_TOLERANCE); when the
        integration fails, only ``linear_model_valid`` = False and ``two_body_error``.
    """
    try:
        out = propagate(plan, problem, mass_ratio=mass_ratio)
    except ArithmeticError as exc:
        # A failed check must not turn a plan into a failure: it is reported as unchecked.
        return {"linear_model_valid": False, "two_body_error": str(exc)}
    error = abs(out["delta_e"] - delta_e) / max(abs(delta_e), 1e-12)
    return {
        "two_body_delta_e_j_kg": float(out["delta_e"]),
        "two_body_release_separation_m": float(math.hypot(*out["release_state"][:2])),
        "linear_model_error": float(error),
        "linear_model_valid": bool(error <= LINEAR_MODEL_TOLERANCE),
    }
