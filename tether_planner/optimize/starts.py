"""Starting points for the local solvers.

Eq. 29, a single-arc grid, quasi-random samples, insertions.

Delta E has many local maxima in theta0 and the switching times, so the local
solvers (``local``) run from several starts: for one tension arc the gravity-free
solution of Eq. 29 and the best point of each theta0 basin of a coarse grid; for
any number of arcs the best distinct points of a quasi-random sample
(``decision.sample_plans``), scored by Delta E minus a penalty on the side
conditions' violation so that feasible points rank first; the best of a sample of plans
whose tension arcs are all short (``decision.short_arc_plans``); and the best plan with
one tension arc fewer, with one more arc opened at several places, so the search
for N arcs starts at least as high as the best (N-1)-arc plan.
"""

from __future__ import annotations

import math
from itertools import zip_longest

import numpy as np

from ..problem import LoftingProblem
from .decision import (
    MIN_ARC_FRACTION,
    arc_fractions,
    insert_arc_pair,
    sample_plans,
    short_arc_plans,
)
from .model import PlanModel, needs_extremes, side_conditions, total_violation

GRID_THETA = 16
"""theta0 values of the single-arc start grid (22.5 degree spacing)."""
SAMPLES = {1: 512, 2: 1024, 3: 2048, 4: 2048, 5: 2048}
"""Quasi-random plans screened per number of tension arcs (the dimension is 2N)."""
SHORT_ARC_SAMPLES = {1: 0, 2: 512, 3: 1024, 4: 1024, 5: 1024}
"""Quasi-random plans with short tension arcs only (``decision.short_arc_plans``) screened per
number of tension arcs; none for one arc, whose grid spans the tension times."""
PENALTY = 10.0
"""Weight of the scaled violation in the screening score, in units of the sample's Delta E spread:
any violation of a whole limit ranks a point below every feasible one."""
INSERTION_POSITIONS = {True: (0.25, 0.5, 0.75), False: (0.33, 0.67)}
"""Where (fractions of the host arc) a new arc is opened in a coast (True) or in a tension arc."""
INSERTION_WIDTHS = (0.1, 2.5 * MIN_ARC_FRACTION)
"""Widths of a new arc as fractions of its host arc, and (the second) an almost empty arc: the
(N-1)-arc plan itself, so the N-arc search starts where the (N-1)-arc one ended."""


def gravity_free_start(problem: LoftingProblem) -> np.ndarray:
    """Eq. 29: T_sw = T_f - sqrt(2 v0 T_f / tau); theta0 = 0 (loft) or pi (deorbit). Returns z."""
    t_f = problem.t_final
    t_sw = t_f - math.sqrt(2.0 * problem.v0 * t_f / problem.tau_max)
    u = min(max(t_sw / t_f, 0.05), 0.98)
    return np.array([0.0 if problem.objective == "loft" else math.pi, u])


def single_arc_grid(problem: LoftingProblem) -> tuple:
    """Coarse single-arc grid.

    GRID_THETA theta0 values x 9 tension times log-spaced around Eq. 29's.

    Returns the theta0 values (rad), the tension durations (fractions of T_f) and
    the grid as z vectors, shape (GRID_THETA * 9, 2), theta0-major.
    """
    base = gravity_free_start(problem)
    theta = np.linspace(-math.pi, math.pi, GRID_THETA, endpoint=False)
    duration = np.clip((1.0 - base[1]) * np.geomspace(0.3, 4.0, 9), 2 * MIN_ARC_FRACTION, 0.95)
    tt, dd = np.meshgrid(theta, duration, indexing="ij")
    return theta, duration, np.column_stack([tt.ravel(), 1.0 - dd.ravel()])


def grid_starts(problem: LoftingProblem, model: PlanModel, count: int = 2) -> np.ndarray:
    """Single-arc start vectors: the Eq. 29 start and the best points of a coarse grid.

    The Eq. 29 start ignores gravity; for T_f beyond a few minutes the optimum's
    theta0 is far from 0 and Delta E has several local maxima. One vectorised
    evaluation of the grid gives the best point of each of ``count`` theta0 basins.
    """
    theta, duration, z = single_arc_grid(problem)
    values = (problem.sign * model.energy_gain(z)).reshape(theta.size, duration.size)
    best_per_theta = np.nanmax(values, axis=1)
    peaks = [
        i
        for i in range(theta.size)
        if best_per_theta[i] >= best_per_theta[i - 1]
        and best_per_theta[i] >= best_per_theta[(i + 1) % theta.size]
    ]
    peaks = sorted(peaks, key=lambda i: -best_per_theta[i])[:count]
    starts = [gravity_free_start(problem)]
    starts += [np.array([theta[i], 1.0 - duration[int(np.nanargmax(values[i]))]]) for i in peaks]
    return np.array(starts)


def distinct_best(z, scores, count: int, separation: float = 0.05) -> np.ndarray:
    """The ``count`` best-scoring rows of z that are mutually apart by more than ``separation``."""
    chosen = []
    for i in np.argsort(-scores):
        if not np.isfinite(scores[i]):
            continue
        if all(np.abs(z[i] - z[j]).max() > separation for j in chosen):
            chosen.append(i)
        if len(chosen) == count:
            break
    return z[chosen]


def insertion_starts(z_fewer) -> np.ndarray:
    """Plans with one more tension arc than z_fewer.

    A tension arc opened in each coast, a coast in each tension arc, at INSERTION_POSITIONS and
    INSERTION_WIDTHS (the narrowest is z_fewer itself, nearly).
    """
    return np.vstack(insertion_starts_by_arc(z_fewer))


def insertion_starts_by_arc(z_fewer) -> list:
    """:func:`insertion_starts`, one array (possibly empty) per arc of z_fewer they open in."""
    z_fewer = np.asarray(z_fewer, dtype=float)
    bounds = np.r_[0.0, z_fewer[1:], 1.0]
    per_arc = []
    for i, length in enumerate(arc_fractions(z_fewer)):
        out = []
        for width in INSERTION_WIDTHS:
            w = max(width * length, 2.5 * MIN_ARC_FRACTION)
            if length <= w + 2.0 * MIN_ARC_FRACTION:
                continue
            out += [
                insert_arc_pair(z_fewer, bounds[i] + f * (length - w), w)
                for f in INSERTION_POSITIONS[i % 2 == 0]
            ]
        per_arc.append(np.array(out).reshape(-1, z_fewer.size + 2))
    return per_arc


def _screen_scores(problem: LoftingProblem, model: PlanModel, n_arcs: int, z) -> np.ndarray:
    """Screening score of the plans z: sign * Delta E minus PENALTY x spread x violation.

    The spread is the batch's Delta E spread; -inf where a plan fails to fly. The plans are flown
    for ranking only (``PlanModel.metrics``'s ``screening``).
    """
    conditions = side_conditions(problem, n_arcs)
    if conditions:
        m = model.metrics(z, need_all=needs_extremes(conditions), screening=True)
        value = problem.sign * m.delta_e
        spread = np.nanmax(value) - np.nanmin(value) + 1.0
        score = value - PENALTY * spread * total_violation(conditions, m)
    else:
        score = problem.sign * model.energy_gain(z, screening=True)
    return np.where(np.isfinite(score), score, -np.inf)


def screened_starts(
    problem: LoftingProblem, model: PlanModel, n_arcs: int, extra=(), count: int = 6
) -> np.ndarray:
    """The ``count`` best distinct starts for N tension arcs, feasible first, half of them sampled.

    The quasi-random sample of N-arc plans and the ``extra`` candidates (grid or insertion
    starts) are evaluated in one batch and scored by sign * Delta E minus PENALTY x the
    sample's Delta E spread x the scaled violation of the side conditions. The best of the
    extra candidates and the best of the sample alternate (extra first), so the first few
    starts, the ones the constrained solver runs from, hold both: the insertion starts all
    lie at the (N-1)-arc plan, and when they are all taken the search for N arcs only finds
    that plan again (measured: tau_max 10, T_f 60 min, unlimited tether, N = 3..5).
    """
    z = sample_plans(n_arcs, SAMPLES[n_arcs])
    extra = np.asarray(extra, dtype=float).reshape(-1, z.shape[1])
    z = np.vstack([extra, z])
    score = _screen_scores(problem, model, n_arcs, z)
    k = len(extra)
    from_extra = distinct_best(z[:k], score[:k], count)
    from_sample = distinct_best(z[k:], score[k:], count)
    alternating = [
        row for pair in zip_longest(from_extra, from_sample) for row in pair if row is not None
    ]
    # Scored by their place in that order, so distinct_best keeps the order and drops a row of one
    # list that coincides with an earlier row of the other.
    return distinct_best(np.array(alternating), -np.arange(len(alternating), dtype=float), count)


def short_arc_starts(
    problem: LoftingProblem, model: PlanModel, n_arcs: int, count: int = 1
) -> np.ndarray:
    """The ``count`` best distinct plans of the short-arc sample (``decision.short_arc_plans``).

    Screened as :func:`best_screened` screens them; none for one tension arc.
    """
    return best_screened(
        problem, model, n_arcs, short_arc_plans(n_arcs, SHORT_ARC_SAMPLES[n_arcs]), count
    )


def best_screened(
    problem: LoftingProblem, model: PlanModel, n_arcs: int, z, count: int = 1
) -> np.ndarray:
    """The ``count`` best distinct of the N-arc plans z, scored as :func:`screened_starts` scores.

    Side conditions first, then Delta E; none when z has no rows.
    """
    z = np.asarray(z, dtype=float).reshape(-1, 2 * n_arcs)
    if not len(z):
        return z
    return distinct_best(z, _screen_scores(problem, model, n_arcs, z), count)
