"""Local solvers: the nearest local optimum of sign * Delta E from a start, under side conditions.

Derivatives are central finite differences of the analytic state solutions,
evaluated as one vectorised batch per stencil (the paper also differentiates
numerically, Eq. 26; the batch makes it cheap). Unconstrained problems use a
modified Newton method with a backtracking line search, all starts iterated
together. Under side conditions SLSQP runs from each start (quasi-Newton, the
gradients by central differences): from the same starts it reaches the feasible
set and better optima far more often than Newton-type steps do, since the keep-out
and tether-length constraints are strongly curved where a tension arc passes near
the orbiter. Active-set Lagrange-Newton steps (SQP) with exact finite-difference
Hessians then polish the best result (quadratic convergence, KKT multipliers). The
reduced Hessian of the Lagrangian and the signs of the multipliers certify the
result (KKT).

Under the Hill model (``PlanModel.exact_gradient``) the first derivatives are exact instead:
the variational equations of the tension arcs give Delta E's gradient and, by the envelope
theorem, those of the arcs' extremes that the side conditions limit
(``PlanModel.metrics_gradient``), one plan per gradient instead of a 2n-plan stencil; the
Hessians are exact too (the second-order variational equations: ``PlanModel.energy_hessian``
for the Newton method, ``PlanModel.metrics_hessian`` for the SQP polish and the KKT check), one
plan per Hessian instead of a stencil.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from ..compiled import contiguous
from ..problem import LoftingProblem
from .decision import (
    MIN_ARC_FRACTION,
    arc_fractions,
    degenerate,
    ordering_ok,
    project_order,
    project_rows,
)
from .model import ConditionTable, PlanModel, needs_extremes, side_conditions, violations
from .step_kernels import (
    ABANDONED,
    CORNER,
    FLAT,
    LINE_SEARCH,
    MAX_ITERATIONS,
    NO_GAIN,
    NO_STEP,
    NON_FINITE,
    SMOOTH,
    STALLED,
    newton_proposals,
    stencil_derivatives_of,
    stop_at_noise,
    sufficient_ascent,
)

STEP_THETA = 1e-4
"""Finite-difference step in theta0 (rad)."""
STEP_TIME = 1e-5
"""Finite-difference step in t/T_f (dimensionless)."""
GRADIENT_TOLERANCE = 1e-8
"""Convergence: |grad_z Delta E| <= tol * (|Delta E| + 1 J/kg)."""
NEAR_PASS_FRACTION = 1e-4
NEAR_PASS_DISTANCE = 10.0
"""A tension arc closer to the orbiter than NEAR_PASS_DISTANCE (m) or NEAR_PASS_FRACTION of the
tether length passes through it: Delta E has a ridge there and the Hessian test does not apply."""


def near_pass_distance(max_tether_length: float, keep_out_radius: float = 0.0) -> float:
    """Separation (m) below which a tension arc counts as passing through the orbiter.

    NEAR_PASS_DISTANCE or NEAR_PASS_FRACTION of the tether length (m), whichever is larger, but
    never more than a keep-out radius (m, 0: none) the plan holds: the ridge of Delta E is at
    r -> 0, and a plan kept outside the sphere is smooth there however long its tether (a 100-m
    pass on a 10,000-km tether would otherwise count as one through the orbiter).
    """
    distance = max(NEAR_PASS_DISTANCE, NEAR_PASS_FRACTION * max_tether_length)
    if keep_out_radius > 0.0:
        # Held when violated by at most CONSTRAINT_TOLERANCE of the radius (as feasible() holds).
        distance = min(distance, (1.0 - CONSTRAINT_TOLERANCE) * keep_out_radius)
    return distance


ROUNDING_GAIN = 1e-13
"""Also converged when a Newton step would gain less than this x |Delta E| (rounding level)."""
KKT_GRADIENT_TOLERANCE = 1e-6
"""KKT evidence: the projected gradient is ~0 when |grad L| <= tol * (|Delta E| + 1 J/kg) (looser
than the solver's GRADIENT_TOLERANCE, which a stall on a constraint boundary need not reach)."""
CONSTRAINT_TOLERANCE = 1e-6
"""Side conditions hold when violated by at most tol x their scale (m, m/s)."""
MAX_NEWTON_ITERATIONS = 60
NEAR_OPTIMUM_NEWTON = 12
"""Newton steps from the optimum of a nearby problem under side conditions (``refine``)."""
LINE_SEARCH_BATCH = 6
LINE_SEARCH_ROUNDS = 2
"""Backtracking tries step lengths 1/2 ... 1/2^12 in two batched rounds of six (the first
round evaluated together with the full step)."""
SLSQP_MAX_ITERATIONS = 40
SQP_MAX_ITERATIONS = 60
ACTIVE_TOLERANCE = 1e-9
"""A constraint (scaled to its limit) within this of its bound joins the working set."""
SLSQP_RESTARTS = 4
SLSQP_STALL = 1e-6
SLSQP_STUCK_PLANS = 10
SLSQP_STUCK_ITERATIONS = 3
"""An SLSQP run ends after SLSQP_STUCK_ITERATIONS iterations in a row whose line searches each
flew SLSQP_STUCK_PLANS plans or more (10 of its at most 11: it found no step), and is restarted
(up to SLSQP_RESTARTS) only when it improved on the best feasible plan seen before it. Such a run
rarely recovers before its iteration limit: on 8 cells of the issue-12 grid a third of the 1,051
runs went stuck, and with their 11-plan line searches they flew over half of all plans. Same-run
A/B over the 27-cell grid (auto), against runs kept to their iteration limit: paper model median
3.13 -> 2.16 s, max 6.20 -> 3.10 s, auto Delta E median 1.000, min 0.961 (5 / 60 min / unlimited,
5 arcs); Hill model (10-s budget) median 1.000, min 0.982 (2 / 90 min / 100 km), max 1.19 (5 / 90
min / 20 km: the paper search leaves the Hill refinement more of the budget). 5 and 8 iterations
were slower and no better; restarting every stuck run took 1.2x the time for the same Delta E
(within 0.2 %), and never restarting one lost 5 % in 5 / 60 min / unlimited. Not with reels at
the speed limit (see ``_run_slsqp``)."""
SLSQP_FLAT = 1e-12
SLSQP_FLAT_ITERATIONS = 3
"""An SLSQP run whose objective (scaled to about 1) moved by at most SLSQP_FLAT over its last
SLSQP_FLAT_ITERATIONS iterations, at a feasible iterate, has converged as far as its gradients
resolve it: it ends there. SLSQP's own test (ftol 1e-14) is below the noise of a
central-difference gradient, and such runs wandered at that level until the stuck test or the
iteration limit ended them."""
SLSQP_GRADIENT_STEP = 0.1
"""SLSQP's central-difference gradients take steps of this x the default ones (STEP_THETA,
STEP_TIME). On a plan at the keep-out sphere Delta E curves so sharply that the default steps
misjudged its gradient by 10 % (tau 5 / 60 min / 20 km, one arc on the sphere: 7.64e6 against
8.45e6 J/kg per rad; 0.1 x: 0.12 %); SLSQP then took the plan for a KKT point, and its line
searches failed for the rest of its 40 iterations (11 evaluations each). Rounding stays far
below: Delta E is exact to ~1e-13 relative. Measured on the issue-12 grid (paper model, auto):
best Delta E over N = 1..5 never lower (median +0.04 %, max +17 %), wall time median 3.8 -> 2.9
s; 0.01 x and 0.03 x were faster (2.5, 2.6 s) but ended lower in one or two cells (-1.3 %,
-0.1 %). Only where the differences are the model's gradient: SLSQP's retry of a Hill run with
exact gradients keeps the default steps, whose smoothing is what the retry is for (``refine``)."""
MIN_STEP_SCALE = 1e-3
INITIAL_RADIUS = 0.2
PRUNE_AFTER = 3
PRUNE_GAP = 0.05
PRUNE_KEEP = 3
"""Multi-start Newton drops, after PRUNE_AFTER iterations, starts whose Delta E trails the
best start's by more than PRUNE_GAP (relative), always keeping the PRUNE_KEEP best, and
every start still below one that has already converged."""


@functools.lru_cache(maxsize=None)
def _unit_steps(n: int) -> np.ndarray:
    """Default finite-difference steps of [theta0, u_1..u_k] (rad, fractions of T_f)."""
    return np.r_[STEP_THETA, np.full(n - 1, STEP_TIME)]


@functools.lru_cache(maxsize=None)
def _step_caps(n: int) -> np.ndarray:
    """Largest Newton step at radius 1: 0.5 rad in theta0, 0.1 T_f in each switching time."""
    return np.r_[0.5, np.full(n - 1, 0.1)]


def _steps(n: int, scale: float = 1.0) -> np.ndarray:
    return scale * _unit_steps(n)


def _gradient_stencil(z, scale: float = 1.0):
    n = z.size
    h = _steps(n, scale)
    eye = np.eye(n) * h
    return np.vstack([z, z + eye, z - eye]), h


@functools.lru_cache(maxsize=None)
def _hessian_pattern(n: int):
    """Unit offsets (m, n) of the Hessian stencil, and its pairs as index arrays (i, j).

    The offsets are the centre, +e_i, -e_i, then the corners +(e_i + e_j) and -(e_i + e_j) of
    each pair i < j.

    Two corners per pair, not four: with the axis points already in the stencil they give the
    mixed derivative to the same second order (``_derivatives``) at 1 + 2n + n(n - 1) plans
    instead of 1 + 2n^2 (111 instead of 201 for five tension arcs).
    """
    eye = np.eye(n)
    i, j = np.triu_indices(n, 1)
    corners = [eye[i] + eye[j], -eye[i] - eye[j]]
    rows = np.vstack([np.zeros((1, n)), eye, -eye, np.stack(corners, axis=1).reshape(-1, n)])
    return rows, (i, j)


def _hessian_stencil(z, scale: float = 1.0):
    n = z.size
    h = _steps(n, scale)
    pattern, pairs = _hessian_pattern(n)
    return z + pattern * h, h, pairs


def _derivatives(values, n, h, pairs):
    """Gradient and Hessian from function values on the Hessian stencil.

    ``values`` (..., m) and the steps ``h`` (..., n) may carry leading batch axes
    (one stencil per start); the outputs then have them too: (..., n) and (..., n, n).
    The arithmetic is ``step_kernels.stencil_derivatives_of``.
    """
    values = np.asarray(values, dtype=float)
    lead = values.shape[:-1]
    first, second = pairs
    grads, hessians = stencil_derivatives_of(
        contiguous(values.reshape(-1, values.shape[-1])),
        contiguous(np.broadcast_to(h, lead + (n,)).reshape(-1, n)),
        first,
        second,
    )
    return grads.reshape(lead + (n,)), hessians.reshape(lead + (n, n))


@dataclass(frozen=True)
class LocalResult:
    """Optimizer outcome in z; ``grad``/``hess`` of the maximised sign * Delta E (Lagrangian)."""

    z: np.ndarray
    value: float
    grad: np.ndarray
    hess: np.ndarray
    nit: int
    success: bool
    message: str
    violation: dict
    active_jacobian: np.ndarray = None
    step_scale: float = 1.0
    corner: bool = False
    solver: str = "newton"
    """Which solver produced it: 'newton' (unconstrained), 'sqp' or 'slsqp' (side conditions)."""
    multipliers: dict = None
    """KKT multipliers of the active constraints by name (side conditions, and ``arc i`` for an arc
    at its minimum length): grad F + sum(mu grad c) = 0 with mu >= 0 for an inequality c >= 0."""

    @functools.cached_property
    def in_order(self) -> bool:
        """``ordering_ok(z)``, computed once: a ranking asks it of each result dozens of times."""
        return ordering_ok(self.z)

    @functools.cached_property
    def physical(self) -> dict:
        """:func:`physical_derivatives` of this result by T_f (s), each computed once."""
        return {}


def stencil_derivatives(model: PlanModel, sign: float, z_batch, scales=None, points=None):
    """Values, gradients and Hessians of sign * Delta E at each row of z_batch, one evaluation.

    ``points`` (m, n), optional, are evaluated in the same batch; their values of
    sign * Delta E come back as a fifth output.
    """
    if getattr(model, "exact_gradient", False):
        return _exact_derivatives_of_energy(model, sign, z_batch, points)
    k, n = z_batch.shape
    h = (np.ones(k) if scales is None else np.asarray(scales, dtype=float))[:, None] * _unit_steps(
        n
    )
    pattern, pairs = _hessian_pattern(n)
    pts = (z_batch[:, None, :] + pattern[None, :, :] * h[:, None, :]).reshape(-1, n)
    extra = np.zeros((0, n)) if points is None else np.asarray(points).reshape(-1, n)
    values = sign * model.energy_gain(np.vstack([pts, extra]))
    f = values[: pts.shape[0]].reshape(k, -1)
    grads, hessians = _derivatives(f, n, h, pairs)
    peak = f[:, 0] >= f[:, 1:].max(axis=1) - ROUNDING_GAIN * (np.abs(f[:, 0]) + 1.0)
    result = (f[:, 0], grads, hessians, peak)
    return result if points is None else result + (values[pts.shape[0] :],)


def _exact_derivatives_of_energy(model: PlanModel, sign: float, z_batch, points=None):
    """:func:`stencil_derivatives` from exact Hessians (``PlanModel.energy_hessian``).

    One plan per row (the second-order variational equations) instead of a stencil. ``peak`` is
    True for every row: whether a start's neighbours are all lower matters only once it stops
    with a large gradient, and :func:`_confirm_corners` flies them then.
    """
    values, grads, hessians = model.energy_hessian(z_batch)
    result = (sign * values, sign * grads, sign * hessians, np.ones(len(z_batch), dtype=bool))
    if points is None:
        return result
    extra = np.asarray(points).reshape(-1, z_batch.shape[1])
    return result + (sign * model.energy_gain(extra) if extra.size else np.zeros(0),)


def _confirm_corners(model: PlanModel, sign: float, z, f0, scales, corner, outcome) -> None:
    """Keep a start's corner maximum only if its 2n stencil neighbours are all lower (in place).

    For :func:`_newton` with exact Hessians, whose ``peak`` flags assumed it; a start whose
    neighbours are not all lower is a stall, as the stencil would have said.
    """
    rows = np.flatnonzero(corner)
    if rows.size == 0:
        return
    n = z.shape[1]
    offsets = np.vstack([np.eye(n), -np.eye(n)])
    h = scales[rows, None] * _unit_steps(n)
    points = (z[rows, None, :] + offsets[None, :, :] * h[:, None, :]).reshape(-1, n)
    neighbours = (sign * model.energy_gain(points)).reshape(rows.size, 2 * n)
    lower = f0[rows] >= neighbours.max(axis=1) - ROUNDING_GAIN * (np.abs(f0[rows]) + 1.0)
    corner[rows[~lower]] = False
    outcome[rows[~lower]] = STALLED


def _newton(model: PlanModel, sign: float, z0, max_iter: int = MAX_NEWTON_ITERATIONS) -> list:
    """Maximise sign * Delta E from each start (rows of z0) by modified Newton steps.

    The starts are iterated together so every finite-difference stencil and
    line-search trial of all of them is one batched evaluation. The full Newton
    step is tried with its whole stencil, so an accepted step (the usual case)
    costs one evaluation; only a rejected one backtracks point by point.
    The per-start arithmetic and bookkeeping (steps, which starts are done and why, Armijo's
    test) are compiled (``step_kernels``); the model is called from here, so the budget poll,
    the evaluation count and the plans' memo are the model's as everywhere else.
    Returns one LocalResult per start.
    """
    z = project_rows(z0)
    k, n = z.shape
    active = np.ones(k, dtype=bool)
    success = np.zeros(k, dtype=bool)
    corner = np.zeros(k, dtype=bool)
    nit = np.zeros(k, dtype=np.int64)
    reason = np.full(k, MAX_ITERATIONS, dtype=np.int64)
    outcome = np.full(k, SMOOTH, dtype=np.int64)
    state = (active, success, corner, reason, outcome)
    # A rejected Newton step means the finite differences do not resolve the
    # curvature (typically a pass within metres of the orbiter): shrink that
    # start's steps, down to MIN_STEP_SCALE of the defaults.
    scales = np.ones(k)
    # Step-cap radius per start, trust-region style: the grid starts lie within a grid
    # spacing of their peak, and Delta E is sharply curved in the switching times.
    radius = np.full(k, INITIAL_RADIUS)
    # The kernels update these in place: contiguous copies (a stencil's values are strided views).
    *values, peak = stencil_derivatives(model, sign, z)
    f0, grads, hessians = map(contiguous, values)
    peak = np.ascontiguousarray(peak, dtype=bool)
    limits = np.array([GRADIENT_TOLERANCE, ROUNDING_GAIN, PRUNE_GAP, PRUNE_KEEP], dtype=float)
    lengths = 0.5 ** np.arange(1, LINE_SEARCH_BATCH + 1)
    # A Hill plan costs a compiled integration: there the backtracking lengths are flown only
    # for the steps that fail (near an optimum, none do). Elsewhere the first lengths ride
    # along with the full step's stencil, so a rejected step needs no extra evaluation unless
    # all of them fail too.
    exact = getattr(model, "exact_gradient", False)
    for iteration in range(max_iter):
        idx, step_rows = newton_proposals(
            z, f0, grads, hessians, peak, radius, nit, *state, iteration >= PRUNE_AFTER, limits,
            _step_caps(n),
        )  # fmt: skip
        if idx.size == 0:
            break
        trials = project_rows(z[idx] + step_rows)
        shorter = project_rows(
            (z[idx, None, :] + lengths[None, :, None] * step_rows[:, None, :]).reshape(-1, n)
        )
        if exact:
            ft, gt, ht, pt = stencil_derivatives(model, sign, trials, scales[idx])
        else:
            ft, gt, ht, pt, f_short = stencil_derivatives(
                model, sign, trials, scales[idx], shorter
            )
        accepted = sufficient_ascent(contiguous(ft), f0[idx], grads[idx], trials, z[idx])
        if exact:
            f_short = np.full(shorter.shape[0], -np.inf)
            failed = np.repeat(~accepted, lengths.size)
            if failed.any():
                f_short[failed] = sign * model.energy_gain(shorter[failed])
        short_ok = _ascents(f_short, f0, grads, z, idx, shorter).reshape(idx.size, lengths.size)
        shorter = shorter.reshape(idx.size, lengths.size, n)
        pending, moved = [], []
        for j, i in enumerate(idx):
            if accepted[j]:
                _accept(z, i, trials[j], state)
                f0[i], grads[i], hessians[i], peak[i] = ft[j], gt[j], ht[j], pt[j]
                # A full step succeeded: the model resolves the curvature again, and the
                # default steps keep rounding noise out of the reported Hessian.
                scales[i] = min(1.0, 10.0 * scales[i])
                radius[i] = min(1.0, 2.0 * radius[i])
                continue
            scales[i] = max(0.1 * scales[i], MIN_STEP_SCALE)
            radius[i] = max(0.25 * radius[i], 1e-6)
            if short_ok[j].any():
                _accept(z, i, shorter[j, np.argmax(short_ok[j])], state)
                moved.append(i)
            else:
                step_rows[j] *= lengths[-1]
                pending.append((i, step_rows[j]))
        for _ in range(1, LINE_SEARCH_ROUNDS):
            if not pending:
                break
            # All further backtracking lengths of all pending starts in one batch;
            # the longest step with sufficient ascent wins.
            rows = np.array([i for i, _ in pending])
            steps = np.array([step for _, step in pending])
            trials = project_rows(
                (z[rows, None, :] + lengths[None, :, None] * steps[:, None, :]).reshape(-1, n)
            )
            ft = sign * model.energy_gain(trials)
            ok = _ascents(ft, f0, grads, z, rows, trials).reshape(rows.size, lengths.size)
            trials = trials.reshape(rows.size, lengths.size, n)
            still = []
            for j, (i, step) in enumerate(pending):
                if ok[j].any():
                    _accept(z, i, trials[j, np.argmax(ok[j])], state)
                    moved.append(i)
                else:
                    still.append((i, step))
            pending = still
        if pending:
            rows = np.array([i for i, _ in pending], dtype=np.int64)
            stop_at_noise(rows, LINE_SEARCH, f0, grads, peak, *state, GRADIENT_TOLERANCE)
        if moved:
            fm, gm, hm, pm = stencil_derivatives(model, sign, z[moved], scales[moved])
            for j, i in enumerate(moved):
                f0[i], grads[i], hessians[i], peak[i] = fm[j], gm[j], hm[j], pm[j]
    stop_at_noise(
        np.flatnonzero(active), MAX_ITERATIONS, f0, grads, peak, *state, GRADIENT_TOLERANCE
    )
    if exact:
        _confirm_corners(model, sign, z, f0, scales, corner, outcome)
    return [
        LocalResult(
            z[i],
            sign * f0[i],
            grads[i],
            hessians[i],
            int(nit[i]),
            bool(success[i]),
            _newton_message(reason[i], outcome[i]),
            {},
            np.zeros((0, n)),
            float(scales[i]),
            bool(corner[i]),
        )
        for i in range(k)
    ]


NEWTON_REASONS = {
    MAX_ITERATIONS: "maximum iterations reached",
    ABANDONED: "abandoned: behind another start",
    NON_FINITE: "non-finite derivatives",
    FLAT: "gradient below tolerance",
    NO_GAIN: "predicted gain below rounding",
    LINE_SEARCH: "line search failed",
    NO_STEP: "step below tolerance",
}
"""The message of each reason a Newton start stopped (``step_kernels``)."""


def _newton_message(reason: int, outcome: int) -> str:
    """A Newton start's message: why it stopped, and how when it could ascend no further.

    A corner maximum (every point of the finite-difference stencil lower, with a large one-sided
    gradient) is where the payload reaches the orbiter as the tension direction flips; Eq. 29's
    limit is one. A stall with a large gradient is typically a ridge where a tension arc passes
    through the orbiter (h = 0): no ascent direction is found, but the Hessian test cannot
    verify it.
    """
    why = NEWTON_REASONS[int(reason)]
    if outcome == CORNER:
        return "corner maximum: every neighbour on the finite-difference stencil is lower"
    if outcome == STALLED:
        return f"stalled ({why}) with a large gradient: Delta E is not smooth here"
    return why


def _ascents(values, f0, grads, z, rows, trials):
    """Armijo's test of the trial plans of starts ``rows``, an equal number per start, in order."""
    per = trials.shape[0] // max(rows.size, 1)
    return sufficient_ascent(
        contiguous(values),
        np.repeat(f0[rows], per),
        np.repeat(grads[rows], per, axis=0),
        trials,
        np.repeat(z[rows], per, axis=0),
    )


def _accept(z, i, trial, state) -> None:
    """Move start i to ``trial``; a move below 1e-13 ends it (converged)."""
    active, success, _, reason, _ = state
    moved = np.abs(trial - z[i]).max()
    z[i] = trial
    if moved <= 1e-13:
        active[i], success[i], reason[i] = False, True, NO_STEP


def _slsqp(model: PlanModel, sign: float, z0, conditions, exact: bool = True) -> LocalResult:
    """Maximise sign * Delta E under the side conditions with SLSQP.

    The Jacobians are exact when the model has them and ``exact`` (the Hill model: one plan with
    the variational equations, ``PlanModel.metrics_gradient``), else central differences (2n
    plans).

    A run is a function of its start, conditions and gradients alone, so a run repeated on the
    same model returns the first one's result (``PlanModel.runs``) without flying a plan: one
    plan's search starts SLSQP from the same plan more than once (a grid start that is also a
    screened start, a Newton optimum that two refinements find). Measured: Hill single arc, tau 5 /
    15 min, 3 of the paper-model search's 12 runs repeated an earlier one.
    """
    exact = exact and model.exact_gradient
    key = (sign, exact, tuple(conditions), np.asarray(z0, dtype=float).tobytes())
    if key not in model.runs:
        model.runs[key] = _run_slsqp(model, sign, z0, conditions, exact)
    return model.runs[key]


def _run_slsqp(model: PlanModel, sign: float, z0, conditions, exact: bool) -> LocalResult:
    """One SLSQP run of :func:`_slsqp`; ``exact``: the model has exact gradients and uses them."""
    # Without exact gradients the central differences are the gradient and must be accurate; as a
    # retry of a run with exact gradients they stand in for a smoothed one (see ``refine``).
    step_scale = SLSQP_GRADIENT_STEP if not model.exact_gradient else 1.0
    # Imported here: scipy.optimize costs a quarter of a second of start-up, which a plan without
    # side conditions never needs.
    from scipy.optimize import minimize

    n = len(z0)
    extremes = needs_extremes(conditions)
    table = ConditionTable(conditions)
    eq, ineq = np.flatnonzero(table.is_eq), np.flatnonzero(~table.is_eq)
    values, slopes = {}, {}

    def holds(z, cons) -> bool:
        """Plan z with scaled constraint values cons is feasible (as :func:`feasible` decides)."""
        return table.worst_violation(cons[:, None])[0] <= CONSTRAINT_TOLERANCE and ordering_ok(z)

    # SLSQP trades objective for feasibility along its way and need not end at the best feasible
    # plan it visited (the start included): that one is kept, so a run never ends below a feasible
    # start.
    best_feasible = {"f": np.inf, "z": None}

    def remember(z, m):
        """Keep the objective and constraint values of plan z from its metrics m (one row)."""
        f = -sign * m.delta_e[0]
        cons = table.scaled(m)[:, 0]
        if f < best_feasible["f"] and holds(z, cons):
            best_feasible.update(f=f, z=np.array(z, dtype=float))
        values.clear()
        values[np.asarray(z, dtype=float).tobytes()] = (f, cons)

    flown = [0, 0]  # plans flown in this run; and when the last iteration ended

    def evaluate_at(z):
        """Objective and constraint values at z: one plan (SLSQP's line search asks for many)."""
        key = np.asarray(z, dtype=float).tobytes()
        if key not in values:
            flown[0] += 1
            remember(z, model.metrics(np.asarray(z, dtype=float)[None], need_all=extremes))
        return values[key]

    def slopes_at(z):
        """Gradients of the objective and the constraints at z.

        Exact from one plan when the model has them (its values are kept too: SLSQP asks for
        both at each iterate), else central differences (2n plans).
        """
        key = np.asarray(z, dtype=float).tobytes()
        if key not in slopes:
            slopes.clear()
            if exact:
                m, grad = model.metrics_gradient(np.asarray(z, dtype=float)[None])
                remember(z, m)
                slopes[key] = (
                    -sign * grad.delta_e[0],
                    table.scaled_gradients(grad)[:, 0].reshape(-1, n),
                )
                return slopes[key]
            slopes[key] = central_gradients(
                model, -sign, np.asarray(z, dtype=float), table, step_scale
            )
        return slopes[key]

    # SLSQP starts its quasi-Newton model from the identity: work in y = d * z
    # with d from the objective's curvature so all directions have comparable
    # curvature (theta0 and the switching fractions differ by orders), and
    # restart with a fresh scaling when the curvature has moved on.
    def scaled(d, scale):
        """SLSQP's objective (over scale), its gradient and the constraints in y = d * z."""
        # One vector constraint per kind, not one per condition: SLSQP's per-constraint Python
        # calls cost far more than the evaluations themselves.
        constraints = [
            {
                "type": "ineq",
                "fun": lambda y: np.concatenate(
                    [_order_values(y / d), evaluate_at(y / d)[1][ineq]]
                ),
                "jac": lambda y: np.vstack([_order_jac(n), slopes_at(y / d)[1][ineq]]) / d,
            }
        ]
        if eq.size:
            constraints.append(
                {
                    "type": "eq",
                    "fun": lambda y: evaluate_at(y / d)[1][eq],
                    "jac": lambda y: slopes_at(y / d)[1][eq] / d,
                }
            )
        return (
            lambda y: evaluate_at(y / d)[0] / scale,
            lambda y: slopes_at(y / d)[0] / scale / d,
            constraints,
        )

    stuck = [0]  # iterations in a row whose line search found no step
    # Reels at the speed limit begin and end where a tension arc reaches the limit, so Delta E is
    # only piecewise smooth in the plan; there SLSQP's line searches fail and recover (paper model,
    # 100 km, 100 m/s, tau 10 / 30 min auto: stuck runs stopped, 4.70e6 J/kg; run on, 1.08e7).
    patience = SLSQP_STUCK_ITERATIONS if model.problem.reel_cap == 0.0 else math.inf

    recent = []  # the scaled objective at this restart's iterates

    def stop_when_stuck(y):
        """SLSQP's per-iteration callback: ends the run when it is stuck or flat.

        Stuck: its line searches keep failing. Flat: a feasible iterate's objective has stopped
        moving (:data:`SLSQP_FLAT`).
        """
        plans, flown[1] = flown[0] - flown[1], flown[0]
        stuck[0] = stuck[0] + 1 if plans >= SLSQP_STUCK_PLANS else 0
        if stuck[0] >= patience:
            raise StopIteration
        # d and scale are this restart's (y = d * z, the objective over scale).
        iterate = y / d
        f, cons = evaluate_at(iterate)
        flown[1] = flown[0]  # a plan flown here is not the line search's
        recent.append(f / scale)
        window = recent[-SLSQP_FLAT_ITERATIONS - 1 :]
        if len(window) > SLSQP_FLAT_ITERATIONS and max(window) - min(window) <= SLSQP_FLAT:
            if holds(iterate, cons):
                flat[0] = True
                raise StopIteration

    z = np.asarray(z0, dtype=float)
    nit = 0
    flat = [False]
    for _ in range(SLSQP_RESTARTS):
        stuck[0], flown[1], flat[0] = 0, flown[0], False
        f_start = evaluate_at(z)[0]
        best_before = best_feasible["f"]
        scale = abs(f_start) + 1.0
        d = np.sqrt(np.maximum(np.abs(_diagonal_curvature(model, sign, z)) / scale, 1.0))
        recent.clear()
        objective, gradient, constraints = scaled(d, scale)
        res = minimize(
            objective,
            z * d,
            jac=gradient,
            method="SLSQP",
            constraints=constraints,
            callback=stop_when_stuck,
            options={"maxiter": SLSQP_MAX_ITERATIONS, "ftol": 1e-14},
        )
        stopped = stuck[0] >= patience
        if stopped:
            res.message = f"no step found {SLSQP_STUCK_ITERATIONS} iterations in a row"
        elif flat[0]:
            res.success = True
            res.message = (
                f"objective flat to {SLSQP_FLAT:g} over {SLSQP_FLAT_ITERATIONS} iterations"
            )
        moved = np.abs(res.x / d - z).max()
        z, nit = res.x / d, nit + int(res.nit)
        if stopped and not _improves(best_feasible["f"], best_before):
            break
        # A restart that changed Delta E by less than SLSQP_STALL (relative) will not be followed
        # by one that does (measured: the later restarts then end within 1e-7 too).
        if (res.success and moved < 1e-9) or abs(res.fun - f_start / scale) < SLSQP_STALL:
            break
    # SLSQP can end outside the order constraints when it fails; the plan it reports must be
    # ordered.
    z = project_order(z)
    res.nit = nit
    f0, cons = evaluate_at(z)
    if best_feasible["z"] is not None and (not holds(z, cons) or best_feasible["f"] < f0):
        z = best_feasible["z"]
        f0, cons = evaluate_at(z)
        res.success = False
        res.message = f"{res.message}; ended at the best feasible plan it visited"
    grad, cjac = slopes_at(z)
    violation = violations(conditions, cons)
    active = [i for i, c in enumerate(conditions) if c.kind == "eq" or cons[i] <= 1e-6]
    order = _order_values(z)
    order_active = np.flatnonzero(order <= 1e-9)
    jac_active = np.vstack([cjac[active].reshape(-1, n), _order_jac(n)[order_active]])
    hess, grad_l = _lagrangian_hessian(model, sign, z, conditions, active, -grad, jac_active)
    return LocalResult(
        z,
        -sign * f0,
        grad_l,
        hess,
        int(res.nit),
        bool(res.success),
        str(res.message),
        violation,
        jac_active,
        solver="slsqp",
    )


def _improves(f: float, before: float) -> bool:
    """True when the value f is below ``before`` (inf: none yet) by more than 1e-9 of it."""
    return f < before and (not math.isfinite(before) or before - f > 1e-9 * abs(before))


def central_gradients(
    model: PlanModel,
    sign: float,
    z,
    table: ConditionTable,
    step_scale: float = SLSQP_GRADIENT_STEP,
) -> tuple:
    """Gradients of sign * Delta E and of the conditions of ``table`` (over their scales) at z.

    Central differences of steps ``step_scale`` x the default ones (2n plans, one batch).
    Returns the objective's gradient (n,) and the conditions' Jacobian (q, n), per unit of z.
    """
    n = z.size
    pts, h = _gradient_stencil(z, step_scale)
    m = model.metrics(pts[1:], need_all=needs_extremes(table.conditions))
    f = sign * m.delta_e
    cons = table.scaled(m)
    # A stencil plan that fails to fly is NaN, and so is its difference: SLSQP's run ends there
    # (its results are ranked without NaN plans); numpy's warning would only reach the user.
    with np.errstate(invalid="ignore"):
        return (f[:n] - f[n:]) / (2.0 * h), (cons[:, :n] - cons[:, n:]) / (2.0 * h)


def _diagonal_curvature(model: PlanModel, sign: float, z):
    """Second derivatives d^2 (sign * Delta E) / dz_i^2 at z by central differences (2n + 1)."""
    pts, h = _gradient_stencil(z)
    f = sign * model.energy_gain(pts)
    n = z.size
    return (f[1 : n + 1] - 2.0 * f[0] + f[n + 1 :]) / h**2


def _exact_derivatives(model: PlanModel, sign: float, z, conditions):
    """F = sign * Delta E and the side conditions (over their scales) at z, exact to second order.

    One plan (``PlanModel.metrics_hessian``: the first- and second-order variational
    equations) instead of a stencil. Returns values (1 + q,), gradients (1 + q, n) and Hessians
    (1 + q, n, n), F first, then the q conditions.
    """
    m, grad, hess = model.metrics_hessian(np.asarray(z, dtype=float)[None])
    table = ConditionTable(conditions)
    values = np.concatenate([sign * m.delta_e, table.scaled(m)[:, 0]])
    grads = np.vstack([sign * grad.delta_e, table.scaled_gradients(grad)[:, 0]])
    hessians = np.concatenate([sign * hess.delta_e, table.scaled_gradients(hess)[:, 0]])
    return values, grads, hessians


def _value_stencil_derivatives(model: PlanModel, sign: float, z, conditions, scale: float):
    """F = sign * Delta E and the side conditions (over their scales) at z from one value stencil.

    Values (1 + q,), gradients (1 + q, n) and Hessians (1 + q, n, n) by central differences of
    steps ``scale`` x the default ones, F first, as :func:`_exact_derivatives` returns them.
    """
    pts, h, pairs = _hessian_stencil(z, scale)
    m = model.metrics(pts, need_all=needs_extremes(conditions))
    rows = [sign * m.delta_e, *ConditionTable(conditions).scaled(m)]
    derivatives = [_derivatives(v, z.size, h, pairs) for v in rows]
    return (
        np.array([v[0] for v in rows]),
        np.array([d[0] for d in derivatives]),
        np.array([d[1] for d in derivatives]),
    )


def _constraint_derivatives(model: PlanModel, sign: float, z, conditions, scale: float = 1.0):
    """F = sign * Delta E and every constraint, with gradients and Hessians.

    The constraints are the side conditions, then the arc order. With exact gradients
    (:func:`_exact_derivatives`) the Hessians are exact too, else all come from
    the value stencils of steps h and h/2, Richardson-extrapolated (from the stencil of steps h
    alone when ``model.extrapolated`` is False). Returns F, its gradient (n,) and Hessian (n, n),
    the constraints' values (m,), gradients (m, n) and Hessians (m, n, n), and, after an
    extrapolation, the Hessians' spread: (the objective's, the constraints') stencil of h/2 minus
    stencil of h (else None; :func:`_resolves` reads it).
    """
    n = z.size
    spread = None
    if model.exact_gradient:
        derivatives = _exact_derivatives(model, sign, z, conditions)
    elif not model.extrapolated:
        derivatives = _value_stencil_derivatives(model, sign, z, conditions, scale)
    else:
        # Richardson extrapolation of the stencils of steps h and h/2 cancels the h^2 term of the
        # central differences. Where a plan's pass near the orbiter makes Delta E vary on the scale
        # of the steps, that term swamps the small curvatures along the constraints (measured:
        # tau 5 / 60 min / 100 km, two arcs, reduced-Hessian eigenvalues -7.8e9 at h, -7e7 as
        # h -> 0), the Newton steps come out tens of times too short and the polish stops at its
        # iteration limit; extrapolated, it converges (the 27-cell grid: 16 plans OK instead of 11,
        # at 4 % more time).
        (values, coarse_g, coarse_h), (_, fine_g, fine_h) = (
            _value_stencil_derivatives(model, sign, z, conditions, s) for s in (scale, 0.5 * scale)
        )
        derivatives = values, (4.0 * fine_g - coarse_g) / 3.0, (4.0 * fine_h - coarse_h) / 3.0
        spread = fine_h - coarse_h
    (f, *values), (g, *grads), (hess, *hessians) = (list(a) for a in derivatives)
    order = _order_values(z)
    values += list(order)
    grads += list(_order_jac(n))
    hessians += [np.zeros((n, n))] * order.size
    if spread is not None:
        spread = (spread[0], np.concatenate([spread[1:], np.zeros((order.size, n, n))]))
    return f, g, hess, np.array(values), np.array(grads), np.array(hessians), spread


def _sqp(
    model: PlanModel, sign: float, z0, conditions, max_iter: int = SQP_MAX_ITERATIONS
) -> LocalResult:
    """Maximise sign * Delta E under the side conditions by active-set Lagrange-Newton steps.

    Exact (finite-difference) Hessians of the objective and of every constraint
    give Newton convergence on the constraint manifold; the reduced Hessian is
    made negative definite where it is not, and an l1 merit function with
    batched backtracking globalises the steps.
    """
    n = len(z0)
    table = ConditionTable(conditions)
    # The conditions, then the n order constraints (inequalities).
    is_eq = np.r_[table.is_eq, np.zeros(n, dtype=bool)]
    z = project_order(np.asarray(z0, dtype=float))
    # The stencils' scale, and the largest one that resolved the curvature so far in this run.
    fd_scale = ceiling = 1.0
    f, g, hess, c, a, hc, spread = _constraint_derivatives(model, sign, z, conditions)
    lam = np.zeros(is_eq.size)
    best_feasible = None
    working = is_eq | (c <= ACTIVE_TOLERANCE)
    success, message, nit = False, "maximum iterations reached", 0
    for iteration in range(1, max_iter + 1):
        nit = iteration
        lagrangian_hess = hess + np.tensordot(lam, hc, axes=1)
        if not all(np.all(np.isfinite(x)) for x in (g, lagrangian_hess, a, c)):
            # A plan of the stencil failed to fly (NaN; measured: a Hill reel whose hold would
            # need a push): no step can be computed here, and the eigen-decomposition of the
            # step raised, which ended the whole plan. The run stops where it is.
            message = "stopped: non-finite derivatives (a stencil plan failed to fly)"
            break
        for _ in range(is_eq.size):
            step, lam_w = _kkt_step(g, lagrangian_hess, a[working], c[working])
            multipliers = np.zeros(is_eq.size)
            multipliers[working] = lam_w
            drop = working & ~is_eq & (multipliers < 0.0)
            if not np.any(drop):
                break
            working[np.argmin(np.where(drop, multipliers, np.inf))] = False
        if (
            spread is not None
            and fd_scale > RESOLVED_MIN_SCALE
            and not _resolves(g, lagrangian_hess, spread, lam, a[working], c[working], step)
        ):
            # The step changes with the stencil: a pass near the orbiter curves Delta E and the
            # distance on the scale of the steps (see RESOLVED_STEP); shorter stencils, for the
            # rest of the run too.
            fd_scale = ceiling = max(0.1 * fd_scale, RESOLVED_MIN_SCALE)
            f, g, hess, c, a, hc, spread = _constraint_derivatives(
                model, sign, z, conditions, fd_scale
            )
            continue
        lam = multipliers
        residual = np.linalg.norm(g + a[working].T @ lam[working])
        violation = float(_violation(c, is_eq))
        if violation <= CONSTRAINT_TOLERANCE and (best_feasible is None or f > best_feasible[0]):
            # The merit function lets iterates leave the feasible set on the way: a run that
            # ends outside it returns its best feasible iterate (with its derivatives).
            best_feasible = (f, z, g, hess, c, a, hc, lam, working.copy())
        if residual <= GRADIENT_TOLERANCE * (abs(f) + 1.0) and violation <= 1e-10:
            success, message = True, "KKT conditions satisfied"
            break
        blocking = ~working & (a @ step < 0.0)
        with np.errstate(divide="ignore", invalid="ignore"):
            ratios = np.where(blocking, -np.maximum(c, 0.0) / (a @ step), np.inf)
        alpha_max = min(1.0, float(np.min(ratios))) if np.any(blocking) else 1.0
        mu = 2.0 * max(np.abs(lam).max(), 1.0)
        merit = f - mu * violation
        lengths = alpha_max * 0.5 ** np.arange(LINE_SEARCH_BATCH * LINE_SEARCH_ROUNDS)
        accepted = None  # the longest length whose merit does not fall
        for part in _line_search_rounds(lengths, model.exact_gradient):
            trials = project_rows(z + part[:, None] * step)
            mt = model.metrics(trials, need_all=needs_extremes(conditions))
            ct = np.column_stack([*table.scaled(mt), _order_values(trials)])
            merits = sign * mt.delta_e - mu * _violation(ct, is_eq)
            ok = np.flatnonzero(merits >= merit - 1e-12 * (abs(f) + 1.0))
            if ok.size:
                accepted = trials[ok[0]]
                break
        if accepted is None and fd_scale > MIN_STEP_SCALE:
            # As in the Newton iteration: a step the model predicts but the plan does not follow
            # means the finite differences do not resolve the curvature; retry with shorter
            # stencils.
            fd_scale = max(0.1 * fd_scale, MIN_STEP_SCALE)
            f, g, hess, c, a, hc, spread = _constraint_derivatives(
                model, sign, z, conditions, fd_scale
            )
            continue
        if accepted is None:
            message = "line search failed"
            success = violation <= 1e-8 and residual <= 1e3 * GRADIENT_TOLERANCE * (abs(f) + 1.0)
            if violation <= 1e-8 and not success and _passes_orbiter(model, z):
                # As in the unconstrained Newton stall: a ridge, not a failure to converge.
                success = True
                message = (
                    "stalled (line search failed) with a large gradient: "
                    "Delta E is not smooth here"
                )
            break
        moved = np.abs(accepted - z).max()
        z = accepted
        fd_scale = min(ceiling, 10.0 * fd_scale)
        f, g, hess, c, a, hc, spread = _constraint_derivatives(
            model, sign, z, conditions, fd_scale
        )
        working = working | (is_eq | (c <= ACTIVE_TOLERANCE))
        if moved <= 1e-14:
            success, message = violation <= 1e-8, "step below tolerance"
            break
    if best_feasible is not None and float(_violation(c, is_eq)) > CONSTRAINT_TOLERANCE:
        f, z, g, hess, c, a, hc, lam, working = best_feasible
        success, message = False, f"{message}; ended at the best feasible iterate"
    names = [cd.label for cd in conditions] + [f"arc {i} length" for i in range(n)]
    violation = violations(conditions, c[: len(conditions)])
    lagrangian_hess = hess + np.tensordot(lam, hc, axes=1)
    grad_l = g + a[working].T @ lam[working]
    multipliers = {names[i]: float(lam[i]) for i in np.flatnonzero(working)}
    return LocalResult(
        z,
        sign * f,
        grad_l,
        lagrangian_hess,
        nit,
        success,
        message,
        violation,
        a[working],
        solver="sqp",
        multipliers=multipliers,
    )


RESOLVED_STEP = 0.25
"""An SQP step is resolved by its stencils when the step with the stencil of h/2's Hessians differs
from the extrapolated one's by at most this fraction of it (:func:`_resolves`).

Else a pass near the orbiter curves Delta E and the distance on the scale of the steps: measured,
paper model, tau 10 / 30 min / unlimited, 4 arcs on the keep-out sphere, the reduced Hessian of
the Lagrangian had a positive eigenvalue (2e9) with the default steps, where 0.01 x them gives
-3e7; the made-definite step came out 300x too short, and the polish climbed 0.5 % in 1200
iterations without converging (fine and extrapolated steps differ by 84 % at the default steps,
94 % at 0.1 x, 17 % at 0.01 x)."""


RESOLVED_MIN_SCALE = 0.03
"""Shortest stencils (x the default steps) that :func:`_sqp` shrinks to for an unresolved step.

Shorter ones resolve the curvature no better and add rounding noise to the Hessians: measured on
172 replayed paper-model SQP runs (the first 12 of each cell of the issue-12 grid), 0.01 x left
more runs lower than 0.03 x (7 against 4) and fewer at a KKT point (75 against 80 of 172); at
0.001 x the iterates wandered without converging (tau 10 / 30 min / unlimited)."""


def _resolves(g, lagrangian_hess, spread, lam, a, c, step) -> bool:
    """True when the stencil of h/2 alone would give nearly the same step (RESOLVED_STEP).

    ``spread`` is :func:`_constraint_derivatives`' Hessian spread, ``lam`` the multipliers the
    Lagrangian's Hessian was formed with, ``a`` and ``c`` the working constraints.
    """
    objective, constraints = spread
    # The extrapolation is fine + (fine - coarse) / 3: the fine stencil's Lagrangian Hessian.
    fine = lagrangian_hess - (objective + np.tensordot(lam, constraints, axes=1)) / 3.0
    fine_step = _kkt_step(g, fine, a, c)[0]
    return bool(np.linalg.norm(fine_step - step) <= RESOLVED_STEP * np.linalg.norm(step))


def _line_search_rounds(lengths, staged: bool) -> list:
    """The batches, longest first, in which :func:`_sqp` flies its backtracking ``lengths``.

    ``staged`` (a Hill model: each plan a compiled integration): as in the Newton iteration, the
    full step alone, then LINE_SEARCH_BATCH lengths, then the rest, each batch only when the one
    before has no acceptable length; the longest acceptable one wins either way, so the run is the
    one a single batch gives (measured: the 180 Hill SQP runs of the 18 limited grid cells'
    refinements, the same iterates, 0.65x the plans). Otherwise (a paper-model plan costs less
    than a model call) one batch.
    """
    return np.split(lengths, [1, 1 + LINE_SEARCH_BATCH]) if staged else [lengths]


def _passes_orbiter(model: PlanModel, z) -> bool:
    """A tension arc of plan z passes within :func:`near_pass_distance` of the orbiter.

    Delta E has a ridge there.
    """
    m = model.metrics(np.asarray(z)[None], need_all=True)
    limit = near_pass_distance(m.max_tether_length[0], model.problem.side.keep_out_radius)
    return bool(m.min_separation_under_tension[0] < limit)


def _violation(c, is_eq):
    """l1 violation of constraint values c (..., k), equalities where ``is_eq``, per row."""
    return np.sum(np.abs(c[..., is_eq]), axis=-1) + np.sum(
        np.maximum(-c[..., ~is_eq], 0.0), axis=-1
    )


def _kkt_step(g, hess, a, c):
    """Newton step of max F s.t. a p = -c, by the null-space method.

    The range part restores the linearised constraints (minimum norm), the
    null-space part is a Newton step on the constraint manifold with the reduced
    Hessian made negative definite. Returns the step and the multipliers lambda
    of grad F + H p + a^T lambda = 0 (least squares).
    """
    n = g.size
    if a.shape[0]:
        _, sv, vt = np.linalg.svd(a)
        rank = int(np.sum(sv > 1e-12 * max(sv.max(), 1e-300)))
        null = vt[rank:].T
        p_range = np.linalg.lstsq(a, -c, rcond=None)[0]
    else:
        null, p_range = np.eye(n), np.zeros(n)
    step = p_range
    if null.size:
        reduced = null.T @ hess @ null
        w, v = np.linalg.eigh(reduced)
        w_mod = -np.maximum(np.abs(w), 1e-8 * max(np.abs(w).max(), 1e-12))
        rhs = null.T @ (g + hess @ p_range)
        step = p_range - null @ (v @ ((v.T @ rhs) / w_mod))
    lam = np.linalg.lstsq(a.T, -(g + hess @ step), rcond=None)[0] if a.shape[0] else np.zeros(0)
    return step, lam


def _central(values, n, h):
    return (values[1 : n + 1] - values[n + 1 : 2 * n + 1]) / (2.0 * h)


def _order_values(z):
    """Arc lengths minus the minimum, as fractions of T_f (>= 0 keeps the arc order)."""
    return arc_fractions(z) - MIN_ARC_FRACTION


@functools.lru_cache(maxsize=None)
def _order_jac(n):
    """Jacobian (n, n) of :func:`_order_values` (constant; cached, read-only)."""
    k = n - 1
    jac = np.zeros((k + 1, n))
    for i in range(k + 1):
        if i < k:
            jac[i, 1 + i] = 1.0
        if i > 0:
            jac[i, i] = -1.0
    jac.flags.writeable = False
    return jac


def _lagrangian_hessian(
    model: PlanModel, sign: float, z, conditions, active, grad_obj, jac_active
):
    """Gradient and Hessian of the Lagrangian of sign * Delta E (multipliers by least squares).

    Returns the Lagrangian's gradient and its full Hessian in z; the certificate
    projects the Hessian on the null space of ``jac_active``. With exact gradients the Hessians
    are exact too (:func:`_exact_derivatives`).
    """
    if model.exact_gradient:
        mu = np.zeros(0)
        if jac_active.size:
            mu, *_ = np.linalg.lstsq(jac_active.T, grad_obj, rcond=None)
            grad_obj = grad_obj - jac_active.T @ mu
        hessians = _exact_derivatives(model, sign, z, [conditions[i] for i in active])[2]
        # As below: the arc order rows' multipliers (after the side conditions') add nothing.
        return hessians[0] - np.tensordot(mu[: len(active)], hessians[1:], axes=1), grad_obj
    pts, h, pairs = _hessian_stencil(z)
    m = model.metrics(pts, need_all=needs_extremes(conditions))
    lag = sign * m.delta_e
    n = z.size
    if jac_active.size:
        mu, *_ = np.linalg.lstsq(jac_active.T, grad_obj, rcond=None)
        grad_obj = grad_obj - jac_active.T @ mu
        # The first len(active) multipliers are the side conditions'; the rest, of the arc order
        # rows of jac_active, are linear in z and add nothing to the Hessian.
        for mu_i, i in zip(mu[: len(active)], active, strict=True):
            lag = lag - mu_i * conditions[i].value(m) / conditions[i].scale
    return _derivatives(lag, n, h, pairs)[1], grad_obj


def physical_derivatives(result: LocalResult, t_final: float):
    """Gradient norm and reduced-Hessian eigenvalues in (rad, s) units of [theta0, t_i].

    The Hessian is projected on the null space of the active constraints, so its
    eigenvalues decide the type of extremum (the congruence with the unit scaling
    keeps their signs). Computed once per result and T_f (``LocalResult.physical``): the
    search judges each result several times.
    """
    if t_final not in result.physical:
        result.physical[t_final] = _physical_derivatives(result, t_final)
    return result.physical[t_final]


def _physical_derivatives(result: LocalResult, t_final: float):
    n = result.z.size
    d = np.r_[1.0, np.full(n - 1, 1.0 / t_final)]
    grad = result.grad * d
    hess = result.hess * np.outer(d, d)
    jac = (
        result.active_jacobian / d
        if result.active_jacobian is not None and result.active_jacobian.size
        else None
    )
    if not np.all(np.isfinite(hess)) or (jac is not None and not np.all(np.isfinite(jac))):
        # A stencil plan that failed to fly (NaN): no curvature to judge, so not verified.
        return float(np.linalg.norm(grad)), np.full(n, np.nan)
    if jac is not None:
        _, sv, vt = np.linalg.svd(jac)
        rank = int(np.sum(sv > 1e-10 * sv.max()))
        null = vt[rank:].T
        hess = null.T @ hess @ null
    eig = np.linalg.eigvalsh(hess) if hess.size else np.zeros(0)
    return float(np.linalg.norm(grad)), eig


def _is_local_max(eig, value) -> bool:
    """All reduced-Hessian eigenvalues of sign*Delta E negative beyond FD noise."""
    return bool(eig.size == 0 or np.all(eig < -1e-9 * (abs(value) + 1.0)))


def refine(
    model: PlanModel,
    problem: LoftingProblem,
    z0,
    constrained_starts: int = 2,
    spent: Callable[[], bool] = None,
    near_optimum: bool = False,
    keep: list = None,
) -> LocalResult:
    """Best local optimum reached from the start(s) z0 (one row per start, most promising first).

    Batched Newton from every start first. Without side conditions that is the answer
    (SQP only where Newton stalls at the arc-order bounds). With them, a Newton optimum
    that satisfies every condition is a constrained local optimum too (the conditions are
    inactive there) and, when no infeasible Newton optimum is worth more, the answer; otherwise
    SLSQP runs from the best ``constrained_starts`` infeasible Newton optima worth more and from
    the first ``constrained_starts`` starts themselves (the caller ranks them feasible-first);
    SLSQP runs again from the best result when none is feasible, and Lagrange-Newton (SQP) steps
    polish the best result when it is feasible but not converged (SLSQP once more when they do not
    converge either). With ``near_optimum`` the starts are optima of a nearby problem (the paper
    model's plans refined under the Hill model): SQP runs from them instead of SLSQP, since Newton
    steps converge there in a few iterations while SLSQP's quasi-Newton model needs tens of them,
    each costing a compiled Hill integration per line-search point (SLSQP then only runs when no
    result is feasible). ``spent`` (optional) is polled
    before each constrained run after the first: once it returns True no further run starts.
    ``keep`` (optional): a list every run's result is appended to, Newton's included (for a caller
    that judges the candidates otherwise too, like the two-body flight).
    """

    def may_run(results) -> bool:
        return not (spent is not None and len(results) > len(free) and spent())

    starts = np.atleast_2d(np.asarray(z0, dtype=float))
    conditions = side_conditions(problem, starts.shape[1] // 2)
    # From an optimum of a nearby problem, Newton converges in a few steps when the optimum has not
    # moved onto a limit; when it has, the unconstrained steps only run away from the limit.
    newton_steps = NEAR_OPTIMUM_NEWTON if near_optimum and conditions else MAX_NEWTON_ITERATIONS
    free = _newton(model, problem.sign, starts, max_iter=newton_steps)
    if not conditions:
        ranked = sorted(free, key=lambda r: rank(problem, r), reverse=True)
        if settled(problem, ranked[0]):
            return _kept(keep, free, ranked[0])
        # Newton stalls where an arc wants to vanish (the order bounds become
        # active): the constrained solver handles those bounds.
        results = free + [_sqp(model, problem.sign, r.z, ()) for r in ranked[:constrained_starts]]
        return _kept(keep, results, best_of(problem, results))
    free = with_violations(model, conditions, free)
    ranked = sorted(free, key=lambda r: rank(problem, r), reverse=True)
    # A feasible Newton optimum settles it only when no infeasible one is worth more: otherwise the
    # best feasible plan may lie on the boundary next to that better one.
    outside = [
        r.z
        for r in sorted(free, key=lambda r: problem.sign * r.value, reverse=True)
        if not feasible(r) and problem.sign * r.value > problem.sign * ranked[0].value
    ][:constrained_starts]
    if settled(problem, ranked[0]) and not outside:
        return _kept(keep, free, ranked[0])
    results = list(free)
    retried = []  # the runs an SLSQP retry replaced: for ``keep`` only

    def slsqp(z):
        return _slsqp_retried(model, problem, z, conditions, retried)

    def sqp(z):
        return _sqp(model, problem.sign, z, conditions)

    solver = sqp if near_optimum else slsqp
    for z in outside + list(starts[:constrained_starts]):
        if may_run(results):
            results.append(solver(z))
    best = best_of(problem, results)
    if not feasible(best) and may_run(results):
        # A second SLSQP run from where the best one stopped often reaches the feasible set.
        results.append(slsqp(best.z))
        best = best_of(problem, results)
    if feasible(best) and not converged(best) and may_run(results):
        # An SQP run that stalls (a stale working set, or a line search on a plan a Newton run left
        # on a ridge) usually converges when restarted from where it stopped; SLSQP's quasi-Newton
        # model is the last resort. Neither can end below the plan it starts from and be chosen.
        results.append(_sqp(model, problem.sign, best.z, conditions))
        if not converged(results[-1]) and not near_optimum:
            results.append(slsqp(best.z))
    return _kept(keep, results + retried, best_of(problem, results))


def _slsqp_retried(
    model: PlanModel, problem: LoftingProblem, z, conditions, retried: list
) -> LocalResult:
    """One SLSQP run from z (``_slsqp``), retried with central differences when exact fails.

    Where a tension arc passes tens of metres from the orbiter, Delta E and the arcs' extremes
    curve sharply; exact gradients follow that into stalls that the central differences' steps
    (~1e-5 T_f) smooth over (measured: 4 of 12 Hill cells lower with exact gradients alone, 2 with
    this retry). The run the better one replaced is appended to ``retried``.
    """
    result = _slsqp(model, problem.sign, z, conditions)
    if model.exact_gradient and not result.success:
        retry = _slsqp(model, problem.sign, z, conditions, exact=False)
        better = best_of(problem, [result, retry])
        retried.append(retry if better is result else result)
        result = better
    return result


def runs_from_starts(
    model: PlanModel, problem: LoftingProblem, z0, spent: Callable[[], bool] = None
) -> LocalResult:
    """The best of constrained runs from each start z0 (rows) in turn, without Newton first.

    For starts far from any optimum, such as the best points of a quasi-random sample: with side
    conditions SLSQP runs from each (``_slsqp_retried``), without them :func:`refine`'s path.
    ``spent`` as in :func:`refine`. Measured, Hill model, tau 2 / 60 min / 100 km, 5 arcs, the 4
    best screened plans: :func:`refine` (Newton from each, then SLSQP from the Newton optima
    worth more and from the starts) 9.1 s; SLSQP from the starts alone 2.1 s, the same best plan
    (5.174e6 J/kg).
    """
    starts = np.atleast_2d(np.asarray(z0, dtype=float))
    conditions = side_conditions(problem, starts.shape[1] // 2)
    if not conditions:
        return refine(model, problem, starts, constrained_starts=len(starts), spent=spent)
    results = []
    for z in starts:
        if results and spent is not None and spent():
            break
        results.append(_slsqp_retried(model, problem, z, conditions, []))
    return best_of(problem, results)


def _kept(keep: list, results, best: LocalResult) -> LocalResult:
    """``best``, after appending ``results`` to ``keep`` (when it is a list: ``refine``'s)."""
    if keep is not None:
        keep.extend(results)
    return best


def polish(model: PlanModel, problem: LoftingProblem, result: LocalResult) -> LocalResult:
    """``result`` or, when :func:`best_of` prefers it, one SQP run from it.

    For a feasible plan whose local solver did not succeed (a FEASIBLE plan): the best feasible
    plan a solver flew, or a structure's plan chosen over the converged plans of the others. From
    there Lagrange-Newton steps usually converge in a few iterations (measured, Hill model, tau 2 /
    60 min / unlimited, 3 arcs: KKT conditions met in 0.02 s, Delta E 1.6e-8 lower), and a plan
    within VALUE_TIE that converged is the better evidence. Other results come back as they are
    (a successful run that stalled on a ridge too: an SQP run there climbs on without converging,
    v0 1 / tau 20 / 300 s, and would trade the plan's success for a few digits).
    """
    if not feasible(result) or acceptable(result):
        return result
    conditions = side_conditions(problem, result.z.size // 2)
    return best_of(problem, [result, _sqp(model, problem.sign, result.z, conditions)])


def converged(result: LocalResult) -> bool:
    """Converged in the strict sense: success, no collapsed arc, and not a stall on a ridge."""
    return acceptable(result) and not result.message.startswith("stalled")


def settled(problem: LoftingProblem, result: LocalResult) -> bool:
    """Feasible, converged and a verified local optimum: no other solver needs to run."""
    return feasible(result) and acceptable(result) and verified(problem, result)


def with_violations(model: PlanModel, conditions, results) -> list:
    """The results with the side conditions' violations at their plans (one batched evaluation)."""
    _, found = _violations_at(model, conditions, np.array([r.z for r in results]))
    return [replace(r, violation=v) for r, v in zip(results, found, strict=True)]


def _violations_at(model: PlanModel, conditions, z) -> tuple:
    """The metrics of the rows of z and each row's side-condition violations (one evaluation)."""
    m = model.metrics(z, need_all=needs_extremes(conditions))
    values = ConditionTable(conditions).scaled(m)
    return m, [violations(conditions, values[:, j]) for j in range(values.shape[1])]


def verified(problem: LoftingProblem, result: LocalResult) -> bool:
    """Reduced Hessian negative definite, or a corner maximum checked on the stencil."""
    return result.corner or _is_local_max(
        physical_derivatives(result, problem.t_final)[1], result.value
    )


def rank(problem: LoftingProblem, result: LocalResult) -> tuple:
    """Feasible first, then the larger sign * Delta E, then converged.

    A feasible plan worth more is a better plan whatever the optimality evidence says (that is
    reported, not ranked).
    """
    return (feasible(result), problem.sign * result.value, acceptable(result))


VALUE_TIE = 1e-4
"""Relative Delta E within which a converged result is preferred to a better unconverged one: the
last digits an unconverged run claims are not evidence, a converged plan is (KKT, reduced
Hessian)."""


def best_of(problem: LoftingProblem, results) -> LocalResult:
    """The best result by :func:`rank`; among those within VALUE_TIE of it, a converged one.

    When none is feasible, the one with the smallest worst violation (:func:`worst_violation`).

    A result whose Delta E is NaN (its plan flies into the orbiter) counts only when every one
    does: NaN compares false with everything, so it would win the ranking by accident.
    """
    results = [r for r in results if math.isfinite(r.value)] or list(results)
    top = max(results, key=lambda r: rank(problem, r))
    if not feasible(top):
        # None holds the side conditions: the plan that comes closest (its worst violation, in
        # units of the conditions' scales) tells what the limits allow, the unconstrained optimum
        # does not (a 1,000-km min_release_separation: that one releases at 22 km).
        return min(results, key=lambda r: (worst_violation(r), -problem.sign * r.value))
    floor = problem.sign * top.value - VALUE_TIE * (abs(top.value) + 1.0)
    ties = [r for r in results if feasible(r) == feasible(top) and problem.sign * r.value >= floor]
    return max(ties, key=lambda r: (converged(r), problem.sign * r.value)) if ties else top


def acceptable(result: LocalResult) -> bool:
    """Successful, with the arcs in order and none collapsed."""
    return result.success and result.in_order and not degenerate(result.z)


def worst_violation(result: LocalResult) -> float:
    """The largest violation of a side condition (units of its scale; inf: arcs out of order)."""
    if not result.in_order:
        return math.inf
    return max(result.violation.values(), default=0.0)


def feasible(result: LocalResult) -> bool:
    """No side condition violated by more than CONSTRAINT_TOLERANCE, and the arcs in order."""
    return result.in_order and not any(v > CONSTRAINT_TOLERANCE for v in result.violation.values())


def unrefined(model: PlanModel, problem: LoftingProblem, z, message: str) -> LocalResult:
    """Plan z as a result without a solver's evidence (``success`` False, zero derivatives).

    Its Delta E and side-condition violations in ``model`` (a plan flown in another model, or
    one a solver visited before the time budget ended it); ``message`` says which.
    """
    z = np.asarray(z, dtype=float)
    n = z.size
    m, (violation,) = _violations_at(model, side_conditions(problem, n // 2), z[None])
    return LocalResult(
        z, float(m.delta_e[0]), np.zeros(n), np.zeros((n, n)), 0, False, message, violation
    )


class BestFeasibleVisited:
    """The best feasible plan among every plan a PlanModel evaluated with all its metrics.

    Installed as ``PlanModel.observer`` around a refinement the time budget may cut short: the
    solver's state is lost then, the plans it flew are not (every row a solver evaluates, stencil
    points included, is a plan), and the best of them that holds the side conditions (as
    :func:`feasible` decides) is the refinement's answer so far. ``z`` is None until one is seen;
    ``value`` is its sign * Delta E (J/kg).
    """

    def __init__(self, sign: float, conditions):
        self.sign = sign
        self.table = ConditionTable(conditions)
        self.z = None
        self.value = -np.inf

    def __call__(self, z, metrics) -> None:
        """Take the rows of z (evaluated as ``metrics``, a PlanMetrics) as candidates."""
        score = self.sign * np.asarray(metrics.delta_e, dtype=float)
        # Most plans a solver evaluates are worth less than the best feasible one so far: they
        # cost one comparison, not the side conditions (which would add a third to a search).
        if not np.any(score > self.value):
            return
        worst = self.table.worst_violation(self.table.scaled(metrics))
        score = np.where((worst <= CONSTRAINT_TOLERANCE) & np.isfinite(score), score, -np.inf)
        for j in np.argsort(score)[::-1]:
            if score[j] <= self.value:
                break
            if ordering_ok(z[j]):
                self.z, self.value = np.array(z[j], dtype=float), float(score[j])
                break
