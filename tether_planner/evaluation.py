"""Evaluate a plan: propagate it to release and measure what it asks of the winch."""

from __future__ import annotations

import math
import numbers

import numpy as np

from .errors import InvalidProblem
from .hill_arc import hill_plan_metrics
from .orbit import (
    ReferenceOrbit,
    delta_e,
    delta_e_exact,
    inertial_relative_velocity,
    released_orbit,
)
from .problem import MODELS, RANGES, check_choice, check_range
from .solution import PlanEvaluation
from .trajectory import EXTREME_COLUMNS, arc_schedule, cable_rate, plan_extremes, separation


def check_switch_times(switch_times, t_final: float) -> tuple:
    """Validate switching times: finite, strictly increasing, in (0, t_final] (s)."""
    # A string or bytes is iterable and float() accepts its characters ("12" -> 1, 2; b"1" -> 49):
    # only a sequence of real numbers (not bools) is a list of times.
    try:
        items = (
            None
            if isinstance(switch_times, (str, bytes, bytearray, dict))
            else tuple(switch_times)
        )
    except TypeError:
        items = None
    if items is None or not all(
        isinstance(v, numbers.Real) and not isinstance(v, bool) for v in items
    ):
        raise InvalidProblem(
            f"switch_times must be a sequence of numbers in (0, {t_final:g}] s, got {switch_times!r}"
        )
    values = tuple(float(v) for v in items)
    for i, v in enumerate(values):
        if not (math.isfinite(v) and 0.0 < v <= t_final):
            raise InvalidProblem(
                f"switch_times[{i}] must be in (0, {t_final:g}] s (0 < t <= t_final), got {v!r}"
            )
    for i in range(1, len(values)):
        if values[i] <= values[i - 1]:
            raise InvalidProblem(
                f"switch_times must be strictly increasing, got {values[i - 1]!r} then {values[i]!r}"
            )
    return values


def plan_metrics(
    theta0, switch_times, v0: float, tau: float, t_final: float, orbit: ReferenceOrbit
):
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

    Returns
    -------
    dict of ndarray, shape (n,) unless stated
        ``release_state`` (n, 4); ``delta_e`` (J/kg, Eq. 25); ``max_tether_length`` (m);
        ``max_reel_in_speed`` (m/s), ``peak_reel_in_time`` (s), ``peak_reel_in_radius`` (m);
        ``min_separation_under_tension`` (m); ``min_separation_after_exit`` (m, the smallest r
        once the payload has left the orbiter, see :func:`trajectory.plan_extremes`);
        ``release_cable_rate`` (m/s); ``release_separation`` (m);
        per arc, shape (n, k + 1): ``arc_max_separation``, ``arc_min_separation`` (m) and
        ``arc_max_reel_in_speed`` (m/s, -inf on free arcs), see :func:`trajectory.plan_extremes`.
    """
    release, ext, per_arc = plan_extremes(theta0, switch_times, v0, tau, t_final, orbit.omega)
    m = {name: ext[:, j] for j, name in enumerate(EXTREME_COLUMNS)}
    m.update(
        arc_max_separation=per_arc[..., 0],
        arc_min_separation=per_arc[..., 1],
        arc_max_reel_in_speed=per_arc[..., 2],
    )
    m["max_reel_in_speed"] = np.maximum(m["max_reel_in_speed"], 0.0)
    m.update(
        release_state=release,
        delta_e=delta_e(release, orbit),
        release_cable_rate=cable_rate(release),
        release_separation=separation(release),
    )
    return m


def _numeric_metrics(theta0, switch_times, v0, tau, t_final, orbit, model):
    """:func:`plan_metrics` of one plan under the Hill model (Eq. 3; model must be 'hill'), compiled
    (``hill_arc.hill_plan_metrics``): a dict of floats, the release state (4,) and per-arc entries arrays.
    """
    if model != "hill":
        raise ValueError(f"numerical metrics are for model 'hill', got {model!r}")
    batch = hill_plan_metrics([theta0], [list(switch_times)], v0, tau, t_final, orbit)
    return {k: v[0] if np.ndim(v) > 1 else float(v[0]) for k, v in batch.items()}


def evaluate(
    theta0: float,
    switch_times,
    *,
    v0: float,
    tau_max: float,
    t_final: float,
    orbit_period: float = 5400.0,
    model: str = "paper",
) -> PlanEvaluation:
    """Propagate one plan to release and measure it.

    Parameters
    ----------
    theta0 : float
        Ejection angle (rad), Eq. 23.
    switch_times : sequence of float
        Switching times (s), strictly increasing in (0, t_final].
    v0 : float
        Ejection speed (m/s).
    tau_max : float
        Tether acceleration on tension arcs (m/s^2).
    t_final : float
        Release time (s).
    orbit_period : float
        Reference orbit period (s).
    model : {'paper', 'hill'}
        Analytic arcs of the paper, or Eq. 3 integrated numerically.

    Raises
    ------
    ValueError
        Naming the parameter, its value and the valid range.
    """
    v0 = check_range("v0", v0, *RANGES["v0"])
    tau_max = check_range("tau_max", tau_max, *RANGES["tau_max"])
    t_final = check_range("t_final", t_final, *RANGES["t_final"])
    orbit_period = check_range("orbit_period", orbit_period, *RANGES["orbit_period"])
    theta0 = check_range("theta0", theta0, -100.0, 100.0)
    check_choice("model", model, MODELS)
    switch_times = check_switch_times(switch_times, t_final)
    orbit = ReferenceOrbit.from_period(orbit_period)
    if model == "paper":
        m = {
            k: v[0]
            for k, v in plan_metrics(
                [theta0], [list(switch_times)], v0, tau_max, t_final, orbit
            ).items()
        }
    else:
        m = _numeric_metrics(theta0, switch_times, v0, tau_max, t_final, orbit, model)
    return build_evaluation(theta0, switch_times, v0, tau_max, t_final, orbit, model, m)


def build_evaluation(
    theta0, switch_times, v0, tau_max, t_final, orbit: ReferenceOrbit, model, m
) -> PlanEvaluation:
    """Assemble a PlanEvaluation from the metrics of one plan."""
    release = np.asarray(m["release_state"], dtype=float)
    released = released_orbit(release, orbit)
    tension_time = sum(
        a.t_end - a.t_start for a in arc_schedule(switch_times, t_final) if a.tension
    )
    w = inertial_relative_velocity(release, orbit.omega)
    return PlanEvaluation(
        theta0=float(theta0),
        switch_times=tuple(float(s) for s in switch_times),
        t_final=float(t_final),
        tau_max=float(tau_max),
        v0=float(v0),
        model=model,
        orbit_period=float(orbit.period),
        release_state=tuple(float(v) for v in release),
        delta_e=float(m["delta_e"]),
        delta_e_exact=float(delta_e_exact(release, orbit)),
        release_speed=float(np.hypot(w[0], w[1])),
        max_reel_in_speed=float(m["max_reel_in_speed"]),
        peak_reel_in_time=float(m["peak_reel_in_time"]),
        peak_reel_in_radius=float(m["peak_reel_in_radius"]),
        release_cable_rate=float(m["release_cable_rate"]),
        max_tether_length=float(m["max_tether_length"]),
        release_separation=float(m["release_separation"]),
        min_separation_under_tension=float(m["min_separation_under_tension"]),
        min_separation_after_exit=float(m["min_separation_after_exit"]),
        time_under_tension=float(tension_time),
        apogee_radius=released.apogee_radius,
        perigee_radius=released.perigee_radius,
    )
