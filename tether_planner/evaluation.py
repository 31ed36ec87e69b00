"""Evaluate a plan: propagate it to release and measure what it asks of the winch."""

from __future__ import annotations

import math

import numpy as np

from .errors import InvalidProblem
from .hill_arc import hill_plan_metrics, hill_reel_stretches
from .metrics import PlanMetrics
from .orbit import (
    ReferenceOrbit,
    delta_e_exact,
    inertial_relative_velocity,
    released_orbit,
)
from .problem import LoftingProblem, Plan, batch_of_one, check_range
from .solution import PlanEvaluation
from .trajectory import (
    EXTREME_COLUMNS,
    arc_schedule,
    fly_to_release,
    paper_reel_stretches,
)


def reel_stretches(plan: Plan, problem: LoftingProblem) -> tuple:
    """The plan's reels at the speed limit in the problem's model: ((start, end) (s), ...).

    Times after ejection, in order; empty unless ``problem.reel_cap`` is set and a tension arc
    reaches it (``trajectory.paper_reel_stretches``, ``hill_arc.hill_reel_stretches``).
    """
    if problem.reel_cap <= 0.0 or problem.model == "paper":
        return paper_reel_stretches(plan, problem)
    rows = hill_reel_stretches(
        *batch_of_one(plan, problem), problem.orbit.omega, problem.reel_cap
    )[0].reshape(-1, 2)
    return tuple((float(a), float(b)) for a, b in rows if np.isfinite(a) and b > a)


def check_switch_times(switch_times: tuple, t_final: float) -> None:
    """Validate a plan's switching times (s): finite, strictly increasing, in (0, t_final]."""
    for i, v in enumerate(switch_times):
        if not (math.isfinite(v) and 0.0 < v <= t_final):
            raise InvalidProblem(
                f"switch_times[{i}] must be in (0, {t_final:g}] s (0 < t <= t_final), got {v!r}"
            )
    for i in range(1, len(switch_times)):
        if switch_times[i] <= switch_times[i - 1]:
            raise InvalidProblem(
                f"switch_times must be strictly increasing, "
                f"got {switch_times[i - 1]!r} then {switch_times[i]!r}"
            )


def plan_metrics(
    theta0,
    switch_times,
    v0: float,
    tau: float,
    t_final: float,
    orbit: ReferenceOrbit,
    max_reel_speed: float = 0.0,
) -> PlanMetrics:
    """Release state and winch demands of a batch of plans under the paper's model.

    Parameters
    ----------
    theta0 : array_like, shape (n,)
        Ejection angles (rad).
    switch_times : array_like, shape (n, k)
        Sorted switching times (s).
    v0, tau, t_final : float
        Ejection speed (m/s), tether acceleration (m/s^2), release time (s).
    orbit : ReferenceOrbit
    max_reel_speed : float
        Reel-in speed cap (m/s; 0 = none) of the tension arcs, see
        ``trajectory.arc_start_states`` (a problem's is ``LoftingProblem.reel_cap``).

    Returns
    -------
    PlanMetrics
        Release state, Delta E (Eq. 25) and winch demands, see :class:`metrics.PlanMetrics`;
        the extremes as :func:`trajectory.plan_extremes` finds them.
    """
    release, gain, rate, sep, ext, per_arc = fly_to_release(
        theta0, switch_times, v0, tau, t_final, orbit, max_reel_speed
    )
    extremes = {name: ext[:, j] for j, name in enumerate(EXTREME_COLUMNS)}
    extremes["max_reel_in_speed"] = np.maximum(extremes["max_reel_in_speed"], 0.0)
    return PlanMetrics(
        release_state=release,
        delta_e=gain,
        release_cable_rate=rate,
        release_separation=sep,
        arc_max_separation=per_arc[..., 0],
        arc_min_separation=per_arc[..., 1],
        arc_max_reel_in_speed=per_arc[..., 2],
        arc_entry_reel_in_speed=per_arc[..., 3],
        arc_least_hold_tension=np.full(per_arc.shape[:2], float(tau)),
        **extremes,
    )


def evaluate(plan: Plan, problem: LoftingProblem) -> PlanEvaluation:
    """Propagate one plan to release and measure it.

    Parameters
    ----------
    plan : Plan
        Ejection angle theta0 (rad, Eq. 23) in [-100, 100] and switching times (s), strictly
        increasing in (0, t_final].
    problem : LoftingProblem
        Its ``v0`` (m/s), ``tau_max`` (m/s^2, the tether acceleration on tension arcs),
        ``t_final`` (s), ``orbit_period`` (s) and ``model``: 'paper' (analytic arcs) or 'hill'
        (Eq. 3 integrated numerically).

    Raises
    ------
    InvalidProblem
        Naming the plan's field, its value and the valid range.
    """
    check_range("theta0", plan.theta0, -100.0, 100.0)
    check_switch_times(plan.switch_times, problem.t_final)
    if problem.model == "paper":
        metrics = plan_metrics(*batch_of_one(plan, problem), problem.orbit, problem.reel_cap)
    else:
        metrics = hill_plan_metrics(*batch_of_one(plan, problem), problem.orbit, problem.reel_cap)
    return build_evaluation(plan, problem, metrics.row(0))


def build_evaluation(plan: Plan, problem: LoftingProblem, m: PlanMetrics) -> PlanEvaluation:
    """Assemble a PlanEvaluation from the metrics ``m`` of one plan (``PlanMetrics.row``)."""
    orbit = problem.orbit
    release = np.asarray(m.release_state, dtype=float)
    released = released_orbit(release, orbit)
    tension_time = sum(
        a.t_end - a.t_start for a in arc_schedule(plan.switch_times, problem.t_final) if a.tension
    )
    w = inertial_relative_velocity(release, orbit.omega)
    return PlanEvaluation(
        theta0=plan.theta0,
        switch_times=plan.switch_times,
        t_final=problem.t_final,
        tau_max=problem.tau_max,
        v0=problem.v0,
        model=problem.model,
        orbit_period=float(orbit.period),
        release_state=tuple(float(v) for v in release),
        delta_e=float(m.delta_e),
        delta_e_exact=float(delta_e_exact(release, orbit)),
        release_speed=float(np.hypot(w[0], w[1])),
        max_reel_in_speed=float(m.max_reel_in_speed),
        peak_reel_in_time=float(m.peak_reel_in_time),
        peak_reel_in_radius=float(m.peak_reel_in_radius),
        release_cable_rate=float(m.release_cable_rate),
        max_tether_length=float(m.max_tether_length),
        release_separation=float(m.release_separation),
        min_separation_under_tension=float(m.min_separation_under_tension),
        min_separation_after_exit=float(m.min_separation_after_exit),
        time_under_tension=float(tension_time),
        apogee_radius=released.apogee_radius,
        perigee_radius=released.perigee_radius,
        reel_cap=float(problem.reel_cap),
        reel_at_limit=reel_stretches(plan, problem),
    )
