"""Search for the best arc structure, guided by the Pontryagin switching quantity (issue 8).

Start from the optimal single-tension-arc plan. Where the switching quantity D
of ``pmp`` disagrees with the plan (D > 0 on a free arc: tension would pay
there; D < 0 on a tension arc: a coast would), open a tension arc or a coast in
that interval, re-optimize theta0 and all the switching times from those
starts, and keep the new structure while it is feasible, converged and gains
Delta E (sign * Delta E for deorbit) by more than MIN_GAIN. The side conditions
of the problem (tether length, reel speed, release separation, separation under
tension, ...) are imposed on every re-optimization by the optimizer itself.
"""

from __future__ import annotations

import numpy as np

from . import optimizer as opt
from . import pmp
from .problem import MAX_TENSION_ARCS, LoftingProblem

MIN_GAIN = 1e-6
"""Smallest relative gain in sign * Delta E that makes the search keep a new structure."""
NARROW_FRACTIONS = (1.0, 0.5, 0.2)
"""Widths of the arcs opened in a disagreement interval, as fractions of it (centred)."""


def certify(problem: LoftingProblem, z, metrics) -> dict:
    """Pontryagin certificate of the plan z (see ``pmp``), with the side conditions' activity.

    Parameters
    ----------
    problem : LoftingProblem
    z : ndarray
        Decision vector [theta0 (rad), t_1/T_f, ...].
    metrics : dict
        Batched metrics of z (``plan_metrics`` keys, leading axis of length 1).
    """
    active = any(float(np.ravel(c.value(metrics))[0]) <= pmp.ACTIVE_TOLERANCE * c.scale
                 for c in opt.side_conditions(problem))
    try:
        return pmp.certificate(float(z[0]), tuple(float(u) * problem.t_final for u in z[1:]), v0=problem.v0,
                               tau_max=problem.tau_max, t_final=problem.t_final, orbit=problem.orbit,
                               model=problem.model, sign=problem.sign, side_conditions_active=active)
    except ArithmeticError as exc:
        # A failed check must not turn a plan into a failure: it is reported as uncertified.
        return {"pmp_certified": False, "pmp_error": str(exc)}


def insertion_starts(problem: LoftingProblem, z) -> list:
    """Starts with one more tension arc, opened where the switching quantity disagrees with plan z."""
    t_f = problem.t_final
    intervals = pmp.disagreements(float(z[0]), tuple(float(u) * t_f for u in z[1:]), v0=problem.v0,
                                  tau_max=problem.tau_max, t_final=t_f, orbit=problem.orbit, model=problem.model,
                                  sign=problem.sign)
    out = []
    for start, end, inside_tension in intervals:
        make = opt.insert_coast if inside_tension else opt.insert_tension_arc
        centre, length = 0.5 * (start + end) / t_f, (end - start) / t_f
        for fraction in NARROW_FRACTIONS:
            width = max(fraction * length, 4.0 * opt.MIN_ARC_FRACTION)
            out.append(make(z, centre - 0.5 * width, width))
    return out


def _record(problem: LoftingProblem, model, n_arcs: int, result) -> tuple:
    metrics = model.metrics(result.z[None], need_all=True)
    cert = certify(problem, result.z, metrics)
    return cert, {"tension_arcs": n_arcs, "delta_e_j_kg": float(result.value), "feasible": opt._feasible(result),
                  "converged": opt._acceptable(result), "certified": cert["pmp_certified"]}


def search(problem: LoftingProblem, model) -> tuple:
    """Best arc structure for ``problem`` by switching-function-guided insertion.

    Parameters
    ----------
    problem : LoftingProblem
        Its ``tension_arcs`` is ignored; at most MAX_TENSION_ARCS are tried.
    model : optimizer._Model
        Evaluation model of ``problem`` (its evaluation counter accumulates).

    Returns
    -------
    result : optimizer._Result
        The best plan found.
    n_arcs : int
        Its number of tension arcs.
    note : str
        How it was found.
    tried : list of dict
        One record per structure tried: ``tension_arcs``, ``delta_e_j_kg``, ``feasible``,
        ``converged``, ``certified``.
    """
    best, why = opt._one_arc_result(problem, model)
    cert, record = _record(problem, model, 1, best)
    tried, n_arcs = [record], 1
    note = f"{why}; switching function agrees" if cert["pmp_certified"] else why
    while n_arcs < MAX_TENSION_ARCS and opt._acceptable(best) and not cert["pmp_certified"]:
        starts = insertion_starts(problem, best.z)
        if not starts:
            break
        trial = opt._solve(model, problem, np.array(starts))
        trial_cert, record = _record(problem, model, n_arcs + 1, trial)
        tried.append(record)
        gain = problem.sign * (trial.value - best.value)
        if not (opt._feasible(trial) and opt._acceptable(trial) and gain > MIN_GAIN * (abs(best.value) + 1.0)):
            break
        best, cert, n_arcs = trial, trial_cert, n_arcs + 1
        note = f"structure search: {n_arcs} tension arcs opened where the switching function disagreed"
    return best, n_arcs, note, tried
