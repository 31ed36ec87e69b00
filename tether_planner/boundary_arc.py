"""Boundary arcs: the winch keeps the cable rate constant (hold at full length, reel at the limit).

Issue 12 (deliverable 3) asks for the arcs a winch flies where a limit is active:

- **hold** at the tether-length limit L: drum braked, r = L, r_dot = 0, the tension
  whatever keeps r = L;
- **reel** at the reel-speed limit v: r_dot = -v, the tension whatever keeps r_dot constant.

Both are one arc, the *constant-rate arc* r_ddot = 0 with r_dot = c fixed at its entry
(c = 0 for the hold, c = -v for the reel), flown with the tension that keeps r_ddot = 0.
This module has that arc in the paper's tension model (Eq. 11: in nonrotating axes a
central attraction, here of the magnitude T(t) <= tau_max that the winch applies, the
gravity gradient dropped as on the paper's full-tension arcs), in closed form, and the
first-order (needle-variation) gain of inserting such an arc into a plan.

Paper model, nonrotating axes (as in Eq. 11-13): the force is central, so the angular
momentum h = r^2 theta_dot (Eq. 13) is conserved, and the radial equation is

    r_ddot - h^2 / r^3 = -T.

With r_dot = c constant:

    r(t) = r_o + c t,                                     (B1)
    theta(t) = theta_o + h t / (r_o r(t)),                (B2)  [h integral of dt / r^2]
    T(t) = h^2 / r(t)^3.                                  (B3)

(B2) holds for c = 0 as well: the hold is uniform circular motion at the rate h / L^2
with the tension h^2 / L^3. The arc is admissible while 0 <= T <= tau_max, i.e. while
r >= r* = (h^2 / tau_max)^(1/3), the radius of Eq. 30 at which a full-tension arc's
reel-in speed peaks: a reel at the limit speed entered before that peak ends there
(T = tau_max), and a hold at L is admissible when r* <= L. Entry needs r_dot = c at the
entry: no finite tension stops a nonzero r_dot at once, so a hold is entered where the
plan has r = L with r_dot = 0 (an aposhuttle, or a free arc's tangent maximum), a reel
where the plan's -r_dot reaches v.

The rotating (rho, eta) frame of the rest of the code turns at Omega: as in
``tension_arc``, nonrotating axes are taken to coincide with it at the arc's start, the
rotating-frame polar angle is theta(t) - Omega t and the transverse speed h / r - Omega r.

In the full Hill model (Eq. 3) the tension that keeps r_ddot = 0 is
(|v|^2 - r_dot^2 + x . a_drift) / r with the Clohessy-Wiltshire drift a_drift (Eq. 7): at
a free arc's tangent maximum (r_dot = 0, r_ddot <= 0) it is <= 0, a push a tether cannot
give; the paper model's (B3) is positive there because it drops the gravity gradient.
:func:`constant_rate_tension` gives both.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .free_arc import free_arc_extremes, free_arc_rhs, propagate_free
from .orbit import ReferenceOrbit, delta_e
from .tension_arc import (
    propagate_constant_rate,
    propagate_tension,
    tension_arc_extremes,
    tension_arc_rhs,
)
from .trajectory import arc_schedule, ejection_state

MODELS = ("paper", "hill")


def _polar(state, omega: float) -> tuple:
    """Separation r (m), r_dot (m/s), h (m^2/s, Eq. 13), polar angle (rad) of states (..., 4)."""
    x = np.asarray(state, dtype=float)
    rho, eta = x[..., 0], x[..., 1]
    # Inertial velocity in axes that coincide with the rotating ones at this instant.
    vx, vy = x[..., 2] - omega * eta, x[..., 3] + omega * rho
    r = np.hypot(rho, eta)
    with np.errstate(divide="ignore", invalid="ignore"):
        rdot = np.where(r > 0.0, (rho * vx + eta * vy) / r, 0.0)
    return r, rdot, rho * vy - eta * vx, np.arctan2(eta, rho)


def constant_rate_tension(state, omega: float, model: str = "paper"):
    """Tension (m/s^2) that keeps r_ddot = 0 at rotating-frame states (..., 4), Eq. B3.

    'paper': h^2 / r^3 (Eq. 11 with the gravity gradient dropped, as on the paper's tension
    arcs); 'hill': (|v|^2 - r_dot^2 + x . a_drift) / r with the Clohessy-Wiltshire drift of
    Eq. 3/7, which can be negative (a push). Both from r_ddot = (|v|^2 - r_dot^2 + x . a) / r
    with a = a_drift - T x / r.
    """
    if model not in MODELS:
        raise ValueError(f"model must be one of {', '.join(MODELS)}, got {model!r}")
    x = np.asarray(state, dtype=float)
    drift = (free_arc_rhs(x, omega) if model == "hill" else tension_arc_rhs(x, 0.0, omega))[
        ..., 2:
    ]
    r = np.hypot(x[..., 0], x[..., 1])
    rdot = (x[..., 0] * x[..., 2] + x[..., 1] * x[..., 3]) / r
    speed2 = x[..., 2] ** 2 + x[..., 3] ** 2
    return (speed2 - rdot**2 + x[..., 0] * drift[..., 0] + x[..., 1] * drift[..., 1]) / r


def constant_rate_duration(state, tau_max: float, omega: float):
    """Longest duration (s) of a constant-rate arc from ``state`` with T <= tau_max (Eq. B3).

    T = h^2 / r^3 grows while r shrinks: reeling in (r_dot < 0) the arc ends at the Eq. 30 radius
    r* = (h^2 / tau_max)^(1/3), after (r_o - r*) / (-r_dot); a hold or a reel-out keeps
    T <= tau_max for ever once it starts within it. 0 where T > tau_max at the entry (the arc is
    not admissible there).
    """
    r0, c, h, _ = _polar(state, omega)
    r_star = np.cbrt(h**2 / tau_max)
    with np.errstate(divide="ignore", invalid="ignore"):
        reel = np.where(c < 0.0, (r0 - r_star) / -c, np.inf)
    return np.where(r0 >= r_star, reel, 0.0)


def needle_gain_rate(state, costate, tension: float, tau_max: float, omega: float):
    """First-order gain rate p . (f_stretch - f_current) (J/kg per s) of a constant-rate stretch.

    Replacing the plan's own dynamics on [t*, t* + d] by a constant-rate arc (the needle
    variation of the maximum principle) changes sign * Delta E by d p(t*) . (f_stretch(x*) -
    f_current(x*)) + o(d), with p the costate of the plan (``pmp.costates``) and f the paper
    model's vector fields: Eq. 7 on a free arc (``tension`` False), the tension model with
    tau_max on a full-tension arc, and the tension model with the tension of Eq. B3 on the stretch.
    The state x* must have the stretch's r_dot (0 for a hold) for the stretch to be flyable.
    """
    x = np.asarray(state, dtype=float)
    f_current = tension_arc_rhs(x, tau_max, omega) if tension else free_arc_rhs(x, omega)
    f_stretch = tension_arc_rhs(x, constant_rate_tension(x, omega), omega)
    return np.sum(np.asarray(costate, dtype=float) * (f_stretch - f_current), axis=-1)


@dataclass(frozen=True)
class StretchFlight:
    """The plan with a constant-rate stretch (paper model) in place of its arcs on [start, end].

    Attributes
    ----------
    release_state : ndarray, shape (4,)
        x(T_f) (m, m, m/s, m/s).
    delta_e : float
        Eq. 25 (J/kg).
    entry_state : ndarray, shape (4,)
        x(start), where the stretch begins.
    start, end : float
        The stretch (s after ejection); end = start when there is none.
    stretch_tension : tuple of float
        Tension (m/s^2) at the stretch's entry and exit (Eq. B3).
    max_separation : ndarray, shape (pieces,)
        Largest r (m) of each piece flown (the plan's arcs cut at the stretch, and the stretch).
    min_separation : ndarray, shape (pieces,)
        Smallest r (m) of each piece, the ejection instant excluded.
    max_reel_in_speed : ndarray, shape (pieces,)
        Largest -r_dot (m/s) of each piece under tension (the stretch's own); -inf on free arcs.
    pieces : tuple of (float, float, str)
        (start (s), end (s), kind) of each piece: 'free', 'tension' or 'stretch'.
    """

    release_state: np.ndarray
    delta_e: float
    entry_state: np.ndarray
    start: float
    end: float
    stretch_tension: tuple
    max_separation: np.ndarray
    min_separation: np.ndarray
    max_reel_in_speed: np.ndarray
    pieces: tuple


def _pieces(switch_times, t_final: float, start: float, end: float) -> list:
    """The plan's arcs with [start, end] cut out and flown as the stretch, in time order."""
    out = []
    for arc in arc_schedule(switch_times, t_final):
        kind = "tension" if arc.tension else "free"
        for a, b in ((arc.t_start, min(arc.t_end, start)), (max(arc.t_start, end), arc.t_end)):
            if b > a:
                out.append((a, b, kind))
    if end > start:
        out.append((start, end, "stretch"))
    return sorted(out)


def fly_with_stretch(
    theta0: float,
    switch_times,
    *,
    v0: float,
    tau_max: float,
    t_final: float,
    orbit: ReferenceOrbit,
    start: float,
    duration: float,
) -> StretchFlight:
    """A plan flown with a constant-rate stretch in place of its own dynamics.

    The plan (Eq. 23 ejection, free and full-tension arcs) has a constant-rate stretch on
    [start, start + duration] (s) in place of the plan's own dynamics; the plan's switching times
    stay where they are, so after the stretch the plan continues with the arc scheduled then.

    Extremes of r per piece: free arcs by ``free_arc_extremes``, full-tension arcs by
    ``tension_arc_extremes``; on the stretch r is linear in t (Eq. B1), so its ends.
    """
    omega = orbit.omega
    end = min(start + max(duration, 0.0), t_final)
    x = ejection_state(v0, theta0)
    entry, tension = x, (np.nan, np.nan)
    r_max, r_min, reel, pieces = [], [], [], _pieces(switch_times, t_final, start, end)
    for a, b, kind in pieces:
        dt = b - a
        if kind == "stretch":
            entry = x
            y = propagate_constant_rate(x, dt, omega)
            tension = tuple(float(t) for t in constant_rate_tension(np.stack([x, y]), omega))
            r_ends = np.hypot([x[0], y[0]], [x[1], y[1]])
            hi, lo = r_ends.max(), r_ends.min()
            reel.append(float(-(x[:2] @ x[2:]) / r_ends[0]))
        elif kind == "tension":
            y = propagate_tension(x, dt, tau_max, omega)
            ext = tension_arc_extremes(x[None], [dt], tau_max, omega)
            hi, lo = ext["r_max"][0], ext["r_min"][0]
            reel.append(float(ext["reel_max"][0]))
        else:
            y = propagate_free(x, dt, omega)
            reel.append(-np.inf)
            hi, lo = (
                e[0] for e in free_arc_extremes(x[None], [dt], omega, from_ejection=a == 0.0)
            )
        r_max.append(float(hi))
        r_min.append(float(lo))
        x = y
    return StretchFlight(
        release_state=x,
        delta_e=float(delta_e(x, orbit)),
        entry_state=np.asarray(entry),
        start=float(start),
        end=float(end),
        stretch_tension=tension,
        max_separation=np.array(r_max),
        min_separation=np.array(r_min),
        max_reel_in_speed=np.array(reel),
        pieces=tuple(pieces),
    )
