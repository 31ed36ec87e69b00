"""Arc sequences: ejection (Eq. 23), free and full-tension arcs in turn, up to release.

The first switching time turns tension on, the next turns it off, and so on; a
plan with N tension arcs ending at release has 2N - 1 switching times. Every
function is vectorised over a batch of plans (leading axis n) that share the
arc structure, so a finite-difference stencil is one call.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .compiled import contiguous, jit
from .free_arc import free_arc_extremes_step, free_arc_step, propagate_free
from .problem import LoftingProblem, Plan, batch_of_one
from .tension_arc import (
    ELEMENT_SCRATCH,
    capped_tension_arc_step,
    capped_tension_arcs,
    propagate_tension,
)


@dataclass(frozen=True)
class Arc:
    """One arc of a plan: [t_start, t_end] (s) with the tether slack or at full tension."""

    t_start: float
    t_end: float
    tension: bool


def ejection_state(v0: float, theta0):
    """Initial state [0, 0, -v0 sin(theta0), -v0 cos(theta0)], Eq. 23; shape (..., 4).

    theta0 = 0 ejects rearward (-eta); theta0 = -pi/2 ejects upward (+rho).
    """
    th = np.asarray(theta0, dtype=float)
    state = np.zeros(th.shape + (4,))
    state[..., 2] = -v0 * np.sin(th)
    state[..., 3] = -v0 * np.cos(th)
    return state


def arc_schedule(switch_times, t_final: float) -> tuple:
    """The arcs of one plan, starting with a free arc at t = 0 (s)."""
    bounds = [0.0, *map(float, switch_times), float(t_final)]
    return tuple(
        Arc(bounds[i], bounds[i + 1], tension=bool(i % 2)) for i in range(len(bounds) - 1)
    )


def propagate_arc(state, dt, tension: bool, tau: float, omega: float, cap: float = 0.0):
    """Propagate states (n, 4) over arcs of duration dt (n,) (s) of one kind.

    ``cap`` (m/s, 0 = none): the tension arcs' reel-in speed cap (see :func:`arc_start_states`).
    """
    if tension and cap > 0.0:
        x = np.asarray(state, dtype=float)
        n = max(np.atleast_2d(x).shape[0], np.size(dt))
        return capped_tension_arcs(
            np.broadcast_to(np.atleast_2d(x), (n, 4)),
            np.broadcast_to(np.asarray(dt, dtype=float).reshape(-1), (n,)),
            tau,
            omega,
            cap,
        )[0]
    if tension:
        return propagate_tension(state, dt, tau, omega)
    return propagate_free(state, dt, omega)


def paper_reel_stretches(plan: Plan, problem: LoftingProblem) -> tuple:
    """The plan's reels at the speed limit in the paper model: ((start, end) (s), ...) in order.

    Times after ejection; empty unless ``problem.reel_cap`` is set and a tension arc reaches it.
    ``evaluation.reel_stretches`` gives them in the problem's model.
    """
    if problem.reel_cap <= 0.0:
        return ()
    per_arc = plan_extremes(*batch_of_one(plan, problem), problem.orbit.omega, problem.reel_cap)[2]
    rows = per_arc[0, :, 4:6]
    return tuple((float(a), float(b)) for a, b in rows if np.isfinite(a) and b > a)


def arc_start_states(
    theta0,
    switch_times,
    v0: float,
    tau: float,
    t_final: float,
    omega: float,
    max_reel_speed: float = 0.0,
):
    """States at the start of every arc and at release.

    Parameters
    ----------
    theta0 : array_like, shape (n,)
        Ejection angles (rad).
    switch_times : array_like, shape (n, k)
        Switching times (s), sorted in each row, within [0, t_final].
    v0, tau, t_final, omega : float
        Ejection speed (m/s), tether acceleration (m/s^2), release time (s), orbit rate (rad/s).
    max_reel_speed : float
        The winch's reel-in speed cap (m/s; 0 = none): a tension arc whose -r_dot reaches it
        reels at it until full tension is needed again (``tension_arc.capped_tension_arc_step``);
        ``LoftingProblem.reel_cap`` says when a problem's plans fly it.

    Returns
    -------
    ndarray, shape (k + 2, n, 4)
        Entry i is the state at the start of arc i; the last entry is the release state.
    """
    return _arc_states(
        *_kernel_inputs(theta0, switch_times, v0),
        float(t_final),
        float(tau),
        float(omega),
        float(max_reel_speed),
    )


def _kernel_inputs(theta0, switch_times, v0: float) -> tuple:
    """Ejection states (n, 4) and switching times (n, k) (s) in the layout the kernels take."""
    th = np.atleast_1d(np.asarray(theta0, dtype=float))
    switches = contiguous(np.asarray(switch_times, dtype=float).reshape(th.size, -1))
    return contiguous(ejection_state(v0, th)), switches


@jit
def _arc_end(switch_times, j, i, arc_start, t_final):
    """End (s) of arc i of plan j: its switching time, or T_f for the last arc.

    An optimizer's trial point may hold times outside [0, T_f] (or NaN): the arcs stay within
    the plan and never run backwards, so a wild trial costs no more than a plan.
    """
    arc_end = min(switch_times[j, i], t_final) if i < switch_times.shape[1] else t_final
    return arc_end if arc_end >= arc_start else arc_start


@jit
def _arc_states(start, switch_times, t_final, tau, omega, cap):
    """:func:`arc_start_states` from the ejection states (n, 4).

    Arc lengths as in :func:`arc_durations`.
    """
    n, k = switch_times.shape
    states = np.empty((k + 2, n, 4))
    el, no_extremes, stretch = np.empty(ELEMENT_SCRATCH), np.empty(0), np.empty(2)
    for j in range(n):
        states[0, j] = start[j]
        arc_start = 0.0
        for i in range(k + 1):
            arc_end = _arc_end(switch_times, j, i, arc_start, t_final)
            dt = arc_end - arc_start
            arc_start = arc_end
            if i % 2:
                capped_tension_arc_step(
                    states[i, j], dt, tau, omega, cap, states[i + 1, j], el, no_extremes, stretch
                )
            else:
                free_arc_step(states[i, j], dt, omega, states[i + 1, j])
    return states


# Columns of the rows that :func:`plan_extremes` returns.
EXTREME_COLUMNS = (
    "max_tether_length",
    "max_reel_in_speed",
    "peak_reel_in_time",
    "peak_reel_in_radius",
    "min_separation_under_tension",
    "min_separation_after_exit",
)


def plan_extremes(
    theta0,
    switch_times,
    v0: float,
    tau: float,
    t_final: float,
    omega: float,
    max_reel_speed: float = 0.0,
):
    """Release states and what each plan asks of the winch and of the keep-out sphere, in one pass.

    Parameters and arc lengths as in :func:`arc_start_states`.

    Returns
    -------
    release : ndarray, shape (n, 4)
        x(T_f).
    extremes : ndarray, shape (n, 6)
        Columns :data:`EXTREME_COLUMNS`: largest r over the plan (m); largest -r_dot on the
        tension arcs (m/s, -inf with none), its time (s after ejection) and radius (m);
        smallest r on the tension arcs (m, inf with none); smallest r after the payload
        first leaves the orbiter (m: every point of the plan but the ejection instant; the
        interior local minima and ends of each arc).
    per_arc : ndarray, shape (n, k + 1, 6)
        For each arc, columns :data:`ARC_COLUMNS`: its largest r (m), its smallest r (m; the
        first arc's without the ejection instant), its largest -r_dot (m/s; -inf on free
        arcs), -r_dot at its start (m/s; -inf on free arcs), and the start and end (s after
        ejection) of its reel at the speed cap (NaN with none). Each of the first four is a
        smooth function of the plan where the whole-plan extremes (their maxima and minima
        over the arcs) have kinks, so the optimizer constrains the arcs one by one.
    """
    return _plan_extremes(
        *_kernel_inputs(theta0, switch_times, v0),
        float(t_final),
        float(tau),
        float(omega),
        float(max_reel_speed),
    )


ARC_COLUMNS = (
    "max_separation",
    "min_separation",
    "max_reel_in_speed",
    "entry_reel_in_speed",
    "stretch_start",
    "stretch_end",
)
"""Columns of the per-arc rows of :func:`plan_extremes`."""


@jit
def _plan_extremes(start, switch_times, t_final, tau, omega, cap):
    n, k = switch_times.shape
    release = np.empty((n, 4))
    out = np.empty((n, 6))
    per_arc = np.full((n, k + 1, 6), np.nan)
    el, tension_ext, free_ext = np.empty(ELEMENT_SCRATCH), np.empty(5), np.empty(4)
    stretch = np.empty(2)
    state, end = np.empty(4), np.empty(4)
    for j in range(n):
        state[:] = start[j]
        r_max, reel, reel_time, reel_radius, r_min_tension, r_min = (
            0.0,
            -np.inf,
            0.0,
            0.0,
            np.inf,
            np.inf,
        )
        arc_start = 0.0
        for i in range(k + 1):
            arc_end = _arc_end(switch_times, j, i, arc_start, t_final)
            dt = arc_end - arc_start
            if i % 2:
                capped_tension_arc_step(state, dt, tau, omega, cap, end, el, tension_ext, stretch)
                per_arc[j, i, 0], per_arc[j, i, 1], per_arc[j, i, 2] = (
                    tension_ext[0],
                    tension_ext[1],
                    tension_ext[2],
                )
                r = math.hypot(state[0], state[1])
                # r_dot is the same in rotating and nonrotating axes.
                per_arc[j, i, 3] = (
                    -(state[0] * state[2] + state[1] * state[3]) / r if r > 0.0 else 0.0
                )
                per_arc[j, i, 4] = arc_start + stretch[0]
                per_arc[j, i, 5] = arc_start + stretch[1]
                r_max = max(r_max, tension_ext[0])
                r_min_tension = min(r_min_tension, tension_ext[1])
                r_min = min(r_min, tension_ext[1])
                if tension_ext[2] > reel:
                    # Tension arc i starts at switching time i - 1.
                    reel, reel_time, reel_radius = (
                        tension_ext[2],
                        arc_start + tension_ext[3],
                        tension_ext[4],
                    )
            else:
                free_arc_step(state, dt, omega, end)
                free_arc_extremes_step(state, dt, omega, i == 0, free_ext)
                per_arc[j, i, 0], per_arc[j, i, 1], per_arc[j, i, 2] = (
                    free_ext[0],
                    free_ext[1],
                    -np.inf,
                )
                per_arc[j, i, 3] = -np.inf
                r_max = max(r_max, free_ext[0])
                r_min = min(r_min, free_ext[1])
            state[:] = end
            arc_start = arc_end
        release[j] = state
        out[j, 0], out[j, 1], out[j, 2], out[j, 3] = r_max, reel, reel_time, reel_radius
        out[j, 4], out[j, 5] = r_min_tension, r_min
    return release, out, per_arc


def arc_durations(theta0, switch_times, t_final: float):
    """Ejection angles as an array (n,) (rad) and the arc durations, shape (k + 1, n) (s).

    Arc i lasts from switching time i - 1 (0 for the first) to switching time i
    (t_final for the last); as in the kernels (:func:`_arc_end`), times are clipped to T_f
    and an unsorted time gives a zero-length arc, never a negative one or a step back.
    """
    th = np.atleast_1d(np.asarray(theta0, dtype=float))
    sw = np.minimum(np.asarray(switch_times, dtype=float).reshape(th.size, -1), float(t_final))
    bounds = np.concatenate(
        [np.zeros((th.size, 1)), sw, np.full((th.size, 1), float(t_final))], axis=1
    )
    bounds = np.maximum.accumulate(np.nan_to_num(bounds, nan=-np.inf), axis=1)
    # Rows are contiguous per arc, as the propagators take them.
    return th, np.ascontiguousarray(np.maximum(np.diff(bounds, axis=1), 0.0).T)


def _energy_constants(orbit) -> tuple:
    """(Omega (rad/s), V0 (m/s), mu (m^3/s^2), R0^2 (m^2), R0^3 (m^3)) of a ReferenceOrbit.

    What the compiled Eq. 25 (:func:`fly_to_release`) takes, the powers computed as
    ``orbit.delta_e`` computes them.
    """
    return orbit.omega, orbit.speed, orbit.mu, orbit.radius**2, orbit.radius**3


def fly_to_release(
    theta0,
    switch_times,
    v0: float,
    tau: float,
    t_final: float,
    orbit,
    max_reel_speed: float = 0.0,
    extremes: bool = True,
) -> tuple:
    """A batch of plans flown to release in one compiled call, with Eq. 25 and r, r_dot there.

    Parameters as in :func:`arc_start_states`, with the ReferenceOrbit ``orbit``. Returns
    (release (n, 4), Delta E (n,) J/kg, release r_dot (n,) m/s, release r (n,) m) and, with
    ``extremes``, the ``extremes`` (n, 6) and ``per_arc`` (n, k + 1, 6) of :func:`plan_extremes`
    after them. The same numbers, bit for bit, as ``orbit.delta_e``, :func:`cable_rate` and
    :func:`separation` of :func:`release_states` or :func:`plan_extremes`: the optimizer's line
    searches fly one plan at a time, and the dozen numpy calls those take on one state cost
    three times the plan.
    """
    # The ejection states from numpy's sin and cos, as the numpy path has them: numpy may take
    # them from SIMD routines (SVML on AVX-512) whose last bit is not libm's.
    args = (
        *_kernel_inputs(theta0, switch_times, v0),
        float(t_final),
        float(tau),
        float(max_reel_speed),
    )
    if extremes:
        return _released_with_extremes(*args, *_energy_constants(orbit))
    return _released(*args, *_energy_constants(orbit))


def release_quantities(release, orbit) -> tuple:
    """Delta E (Eq. 25, J/kg), r_dot (m/s) and r (m) of release states (n, 4), compiled.

    The numbers of ``orbit.delta_e``, :func:`cable_rate` and :func:`separation`, to the bit, in
    one call instead of a dozen numpy calls (the Hill model's release states come from its own
    kernels).
    """
    return _release_quantities(contiguous(release), *_energy_constants(orbit))


@jit
def _release_quantities(release, omega, speed, mu, r0_2, r0_3):
    """Delta E (Eq. 25, as ``orbit.delta_e``), r_dot and r of each release state (n, 4).

    Operation for operation as the numpy functions compute them, so the results are the same
    to the bit.
    """
    n = release.shape[0]
    gain, rate, sep = np.empty(n), np.empty(n), np.empty(n)
    for j in range(n):
        x0, x1, x2, x3 = release[j, 0], release[j, 1], release[j, 2], release[j, 3]
        w0 = x2 - omega * x1
        w1 = x3 + omega * x0
        gain[j] = (
            0.5 * (w0 * w0) + speed * w1 + 0.5 * (w1 * w1) + mu * x0 / r0_2 - mu * (x0 * x0) / r0_3
        )
        r = math.hypot(x0, x1)
        rate[j] = (x0 * x2 + x1 * x3) / r if r > 0.0 else 0.0
        sep[j] = r
    return gain, rate, sep


@jit
def _released(start, switch_times, t_final, tau, cap, omega, speed, mu, r0_2, r0_3):
    """:func:`fly_to_release` without the extremes, from the ejection states (n, 4)."""
    release = _arc_states(start, switch_times, t_final, tau, omega, cap)[-1]
    gain, rate, sep = _release_quantities(release, omega, speed, mu, r0_2, r0_3)
    return release, gain, rate, sep


@jit
def _released_with_extremes(start, switch_times, t_final, tau, cap, omega, speed, mu, r0_2, r0_3):
    """:func:`fly_to_release` with the extremes, from the ejection states (n, 4)."""
    release, ext, per_arc = _plan_extremes(start, switch_times, t_final, tau, omega, cap)
    gain, rate, sep = _release_quantities(release, omega, speed, mu, r0_2, r0_3)
    return release, gain, rate, sep, ext, per_arc


def release_states(
    theta0,
    switch_times,
    v0: float,
    tau: float,
    t_final: float,
    omega: float,
    max_reel_speed: float = 0.0,
):
    """Release states x(T_f), shape (n, 4); see :func:`arc_start_states`."""
    return arc_start_states(theta0, switch_times, v0, tau, t_final, omega, max_reel_speed)[-1]


def sample_states(plan: Plan, problem: LoftingProblem, times):
    """States of one plan at the given times (s), shape (len(times), 4).

    ``problem`` gives ``v0`` (m/s), ``tau_max`` (m/s^2), ``t_final`` (s) and the orbit; the
    arcs are the paper's (Eq. 9 and 11-22).

    Each sample is propagated from the start of its own arc, so the error does
    not accumulate along the samples. A time equal to a switching instant
    belongs to the arc that starts there.
    """
    t = np.asarray(times, dtype=float)
    tau, omega, cap = problem.tau_max, problem.orbit.omega, problem.reel_cap
    starts = arc_start_states(*batch_of_one(plan, problem), omega, cap)[:, 0, :]
    arcs = arc_schedule(plan.switch_times, problem.t_final)
    edges = np.array([a.t_start for a in arcs])
    index = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(arcs) - 1)
    out = np.empty((t.size, 4))
    for i, arc in enumerate(arcs):
        sel = index == i
        if np.any(sel):
            out[sel] = propagate_arc(starts[i], t[sel] - arc.t_start, arc.tension, tau, omega, cap)
    return out


def cable_rate(state):
    """r_dot = (rho rho_dot + eta eta_dot)/r (m/s); the frame rotation does not change it."""
    x = np.asarray(state, dtype=float)
    r = np.hypot(x[..., 0], x[..., 1])
    radial = x[..., 0] * x[..., 2] + x[..., 1] * x[..., 3]
    return np.divide(radial, r, out=np.zeros_like(r), where=r > 0.0)


def separation(state):
    """Payload-orbiter distance r (m)."""
    x = np.asarray(state, dtype=float)
    return np.hypot(x[..., 0], x[..., 1])
