"""The lofting optimizer: ejection angle and switching times that maximise Delta E (Eq. 25-26).

The decision vector is z = [theta0 (rad), t_1/T_f, ..., t_k/T_f] with k = 2N - 1
switching times for N tension arcs. Derivatives are central finite differences
of the analytic state solutions, evaluated as one vectorised batch per stencil
(the paper also differentiates numerically; the batch makes it cheap).
Unconstrained problems use a modified Newton method with a backtracking line
search; side conditions use SLSQP with the same finite-difference Jacobians, and
the reduced Hessian of the Lagrangian certifies the result.
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from scipy.optimize import minimize
from scipy.stats import qmc

from .evaluation import build_evaluation, plan_metrics
from .hill_arc import hill_plan_metrics, hill_release_states
from .orbit import delta_e
from .problem import RANGES, LoftingProblem
from .solution import PlanSolution
from .trajectory import cable_rate, release_states, separation

STEP_THETA = 1e-4
"""Finite-difference step in theta0 (rad)."""
STEP_TIME = 1e-5
"""Finite-difference step in t/T_f (dimensionless)."""
MIN_ARC_FRACTION = 1e-4
"""Shortest arc allowed while optimizing, as a fraction of T_f."""
GRADIENT_TOLERANCE = 1e-8
"""Convergence: |grad_z Delta E| <= tol * (|Delta E| + 1 J/kg)."""
NEAR_PASS_FRACTION = 1e-4
NEAR_PASS_DISTANCE = 10.0
"""A tension arc closer to the orbiter than NEAR_PASS_DISTANCE (m) or NEAR_PASS_FRACTION of the
tether length passes through it: Delta E has a ridge there and the Hessian test does not apply."""


def near_pass_distance(max_tether_length: float) -> float:
    """Separation (m) below which a tension arc counts as passing through the orbiter."""
    return max(NEAR_PASS_DISTANCE, NEAR_PASS_FRACTION * max_tether_length)
ROUNDING_GAIN = 1e-13
"""Also converged when a Newton step would gain less than this x |Delta E| (rounding level)."""
CONSTRAINT_TOLERANCE = 1e-6
"""Side conditions hold when violated by at most tol x their scale (m, m/s)."""
MAX_NEWTON_ITERATIONS = 60
LINE_SEARCH_BATCH = 6
LINE_SEARCH_ROUNDS = 2
"""Backtracking tries step lengths 1/2 ... 1/2^12 in two batched rounds of six (the first
round evaluated together with the full step)."""
SLSQP_MAX_ITERATIONS = 40
SQP_MAX_ITERATIONS = 60
ACTIVE_TOLERANCE = 1e-9
"""A constraint (scaled to its limit) within this of its bound joins the working set."""
SLSQP_RESTARTS = 4
MIN_STEP_SCALE = 1e-3
INITIAL_RADIUS = 0.2
GRID_THETA = 16
"""theta0 values of the single-arc start grid (22.5 degree spacing)."""
PRUNE_AFTER = 3
PRUNE_GAP = 0.05
PRUNE_KEEP = 3
"""Multi-start Newton drops, after PRUNE_AFTER iterations, starts whose Delta E trails the
best start's by more than PRUNE_GAP (relative), always keeping the PRUNE_KEEP best, and
every start still below one that has already converged."""
CONTINUATION_START = 900.0
"""T_f (s) at which automatic continuation starts (short enough for the Eq. 29 start)."""
CONTINUATION_STEP = 600.0
"""Largest T_f increment (s) of one continuation step."""


def gravity_free_start(problem: LoftingProblem) -> np.ndarray:
    """Eq. 29: T_sw = T_f - sqrt(2 v0 T_f / tau); theta0 = 0 (loft) or pi (deorbit). Returns z."""
    t_f = problem.t_final
    t_sw = t_f - math.sqrt(2.0 * problem.v0 * t_f / problem.tau_max)
    u = min(max(t_sw / t_f, 0.05), 0.98)
    return np.array([0.0 if problem.objective == "loft" else math.pi, u])


def single_arc_grid(problem: LoftingProblem) -> tuple:
    """Coarse single-arc grid: GRID_THETA theta0 values x 9 tension times log-spaced around Eq. 29's.

    Returns the theta0 values (rad), the tension durations (fractions of T_f) and
    the grid as z vectors, shape (GRID_THETA * 9, 2), theta0-major.
    """
    base = gravity_free_start(problem)
    theta = np.linspace(-math.pi, math.pi, GRID_THETA, endpoint=False)
    duration = np.clip((1.0 - base[1]) * np.geomspace(0.3, 4.0, 9), 2 * MIN_ARC_FRACTION, 0.95)
    tt, dd = np.meshgrid(theta, duration, indexing="ij")
    return theta, duration, np.column_stack([tt.ravel(), 1.0 - dd.ravel()])


def grid_starts(problem: LoftingProblem, model: "_Model", count: int = 2) -> np.ndarray:
    """Single-arc start vectors: the Eq. 29 start and the best points of a coarse grid.

    The Eq. 29 start ignores gravity; for T_f beyond a few minutes the optimum's
    theta0 is far from 0 and Delta E has several local maxima. One vectorised
    evaluation of the grid gives the best point of each of ``count`` theta0 basins.
    """
    theta, duration, z = single_arc_grid(problem)
    values = (problem.sign * model.energy_gain(z)).reshape(theta.size, duration.size)
    best_per_theta = np.nanmax(values, axis=1)
    peaks = [i for i in range(theta.size)
             if best_per_theta[i] >= best_per_theta[i - 1] and best_per_theta[i] >= best_per_theta[(i + 1) % theta.size]]
    peaks = sorted(peaks, key=lambda i: -best_per_theta[i])[:count]
    starts = [gravity_free_start(problem)]
    starts += [np.array([theta[i], 1.0 - duration[int(np.nanargmax(values[i]))]]) for i in peaks]
    return np.array(starts)


def _split(z):
    z = np.atleast_2d(z)
    return z[:, 0], z[:, 1:]


class _Model:
    """Batched evaluation of Delta E and the side-condition quantities for decision vectors z."""

    def __init__(self, problem: LoftingProblem):
        self.problem = problem
        self.orbit = problem.orbit
        self.nfev = 0

    def metrics(self, z, need_all: bool):
        theta0, u = _split(z)
        p, t_f = self.problem, self.problem.t_final
        self.nfev += theta0.size
        hill = p.model == "hill"
        if need_all:
            return (hill_plan_metrics if hill else plan_metrics)(theta0, u * t_f, p.v0, p.tau_max, t_f, self.orbit)
        release = (hill_release_states if hill else release_states)(theta0, u * t_f, p.v0, p.tau_max, t_f,
                                                                     self.orbit.omega)
        return {"release_state": release, "delta_e": delta_e(release, self.orbit),
                "release_cable_rate": cable_rate(release), "release_separation": separation(release)}

    def energy_gain(self, z):
        """Delta E (J/kg, Eq. 25) of every row of z, without the other metrics."""
        p, t_f = self.problem, self.problem.t_final
        if p.model == "hill":
            return self.metrics(z, need_all=False)["delta_e"]
        theta0, u = _split(z)
        self.nfev += theta0.size
        return delta_e(release_states(theta0, u * t_f, p.v0, p.tau_max, t_f, self.orbit.omega), self.orbit)


@dataclass(frozen=True)
class _Condition:
    """One side condition c(metrics) with c >= 0 (or == 0) and its scale for tolerances."""

    name: str
    kind: str
    value: Callable
    scale: float

    @property
    def needs_extremes(self) -> bool:
        """True when the condition depends on more than the release state."""
        return self.name in ("max_tether_length", "max_reel_speed", "min_tension_separation")


def side_conditions(problem: LoftingProblem) -> tuple:
    """The imposed side conditions as functions of the batched metrics."""
    s = problem.side
    out = []
    if s.zero_release_cable_rate:
        out.append(_Condition("zero_release_cable_rate", "eq", lambda m: m["release_cable_rate"], 1.0))
    if s.release_tangent:
        out.append(_Condition("release_tangent", "eq", lambda m: m["release_state"][:, 2], 1.0))
    if s.min_release_separation > 0:
        out.append(_Condition("min_release_separation", "ineq",
                              lambda m: m["release_separation"] - s.min_release_separation, s.min_release_separation))
    if s.max_tether_length > 0:
        out.append(_Condition("max_tether_length", "ineq",
                              lambda m: s.max_tether_length - m["max_tether_length"], s.max_tether_length))
    if s.max_reel_speed > 0:
        out.append(_Condition("max_reel_speed", "ineq",
                              lambda m: s.max_reel_speed - m["max_reel_in_speed"], s.max_reel_speed))
    if s.min_tension_separation > 0:
        out.append(_Condition("min_tension_separation", "ineq",
                              lambda m: m["min_separation_under_tension"] - s.min_tension_separation,
                              s.min_tension_separation))
    return tuple(out)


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
    """Unit offsets of the Hessian stencil (centre, +e_i, -e_i, then the four corners of each
    pair i < j) as an (m, n) array, and the pairs as index arrays (i, j)."""
    eye = np.eye(n)
    i, j = np.triu_indices(n, 1)
    corners = [eye[i] + eye[j], eye[i] - eye[j], -eye[i] + eye[j], -eye[i] - eye[j]]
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
    """
    f0, fp, fm = values[..., :1], values[..., 1:n + 1], values[..., n + 1:2 * n + 1]
    grad = (fp - fm) / (2.0 * h)
    hess = np.zeros(values.shape[:-1] + (n, n))
    diagonal = np.arange(n)
    hess[..., diagonal, diagonal] = (fp - 2.0 * f0 + fm) / h**2
    i, j = pairs
    corners = values[..., 2 * n + 1:].reshape(values.shape[:-1] + (-1, 4))
    mixed = corners @ np.array([1.0, -1.0, -1.0, 1.0]) / (4.0 * h[..., i] * h[..., j])
    hess[..., i, j] = mixed
    hess[..., j, i] = mixed
    return grad, hess


def _arc_fractions(z) -> np.ndarray:
    """Arc durations as fractions of T_f of a decision vector z (n,) or of each row of z (m, n)."""
    u = np.asarray(z, dtype=float)[..., 1:]
    arcs = np.empty(u.shape[:-1] + (u.shape[-1] + 1,))
    arcs[..., 0] = u[..., 0]
    arcs[..., 1:-1] = u[..., 1:] - u[..., :-1]
    arcs[..., -1] = 1.0 - u[..., -1]
    return arcs


def _ordering_ok(z) -> bool:
    """Arcs in order and no shorter than the minimum (with SLSQP's rounding allowance)."""
    return bool((_arc_fractions(z) >= MIN_ARC_FRACTION * (1.0 - 1e-6)).all())


def _project_order(z):
    """Push switching fractions back into 0 < u_1 < ... < u_k < 1 with the minimum arc length."""
    z = np.array(z, dtype=float)
    bounds = [0.0, *z[1:].tolist(), 1.0]
    if all(b - a >= MIN_ARC_FRACTION for a, b in zip(bounds, bounds[1:])):
        return z
    k = z.size - 1
    lo = MIN_ARC_FRACTION * np.arange(1, k + 1)
    hi = 1.0 - MIN_ARC_FRACTION * np.arange(k, 0, -1)
    u = np.clip(z[1:], lo, hi)
    for i in range(1, k):
        u[i] = max(u[i], u[i - 1] + MIN_ARC_FRACTION)
    z[1:] = np.minimum(u, hi)
    return z


def _project_rows(z):
    """:func:`_project_order` of every row of z (m, n); rows already in order are not copied one by one."""
    z = np.array(z, dtype=float, ndmin=2)
    for i in np.flatnonzero((_arc_fractions(z) < MIN_ARC_FRACTION).any(axis=1)):
        z[i] = _project_order(z[i])
    return z


@dataclass(frozen=True)
class _Result:
    """Optimizer outcome in z; ``grad``/``hess`` are of the maximised sign * Delta E (Lagrangian)."""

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


def _newton_steps(grads, hessians, radius):
    """Ascent steps -H^-1 g with H's eigenvalues forced negative (modified Newton), one per row.

    grads (k, n), hessians (k, n, n); step k is capped at radius[k] x (0.5 rad in
    theta0, 0.1 T_f in each switching time).
    """
    w, v = np.linalg.eigh(hessians)
    size = np.abs(w)
    w_mod = -np.maximum(size, 1e-6 * np.maximum(size.max(axis=1, keepdims=True), 1e-12))
    along = np.einsum("kji,kj->ki", v, grads) / w_mod
    steps = -np.einsum("kij,kj->ki", v, along)
    limit = radius[:, None] * _step_caps(grads.shape[1])
    shrink = np.minimum(1.0, np.min(limit / np.maximum(np.abs(steps), 1e-300), axis=1))
    return steps * shrink[:, None]


def _stencil_derivatives(model: _Model, sign: float, z_batch, scales=None, points=None):
    """Values, gradients and Hessians of sign * Delta E at each row of z_batch, one evaluation.

    ``points`` (m, n), optional, are evaluated in the same batch; their values of
    sign * Delta E come back as a fifth output.
    """
    k, n = z_batch.shape
    h = (np.ones(k) if scales is None else np.asarray(scales, dtype=float))[:, None] * _unit_steps(n)
    pattern, pairs = _hessian_pattern(n)
    pts = (z_batch[:, None, :] + pattern[None, :, :] * h[:, None, :]).reshape(-1, n)
    extra = np.zeros((0, n)) if points is None else np.asarray(points).reshape(-1, n)
    values = sign * model.energy_gain(np.vstack([pts, extra]))
    f = values[:pts.shape[0]].reshape(k, -1)
    grads, hessians = _derivatives(f, n, h, pairs)
    peak = f[:, 0] >= f[:, 1:].max(axis=1) - ROUNDING_GAIN * (np.abs(f[:, 0]) + 1.0)
    result = (f[:, 0], grads, hessians, peak)
    return result if points is None else result + (values[pts.shape[0]:],)


def _newton(model: _Model, sign: float, z0, max_iter: int = MAX_NEWTON_ITERATIONS) -> list:
    """Maximise sign * Delta E from each start (rows of z0) by modified Newton steps.

    The starts are iterated together so every finite-difference stencil and
    line-search trial of all of them is one batched evaluation. The full Newton
    step is tried with its whole stencil, so an accepted step (the usual case)
    costs one evaluation; only a rejected one backtracks point by point.
    Returns one _Result per start.
    """
    z = _project_rows(z0)
    k, n = z.shape
    active = np.ones(k, dtype=bool)
    success = np.zeros(k, dtype=bool)
    nit = np.zeros(k, dtype=int)
    message = ["maximum iterations reached"] * k
    # A rejected Newton step means the finite differences do not resolve the
    # curvature (typically a pass within metres of the orbiter): shrink that
    # start's steps, down to MIN_STEP_SCALE of the defaults.
    scales = np.ones(k)
    # Step-cap radius per start, trust-region style: the grid starts lie within a grid
    # spacing of their peak, and Delta E is sharply curved in the switching times.
    radius = np.full(k, INITIAL_RADIUS)
    f0, grads, hessians, peak = _stencil_derivatives(model, sign, z)
    corner = np.zeros(k, dtype=bool)
    for iteration in range(max_iter):
        if iteration >= PRUNE_AFTER and k > 1:
            behind = f0 < f0.max() - PRUNE_GAP * abs(f0.max())
            behind[np.argsort(-f0)[:PRUNE_KEEP]] = False
            if np.any(success):
                done = f0[success].max()
                behind |= f0 < done - 1e-9 * abs(done)
            for i in np.flatnonzero(active & behind):
                active[i], message[i] = False, "abandoned: behind another start"
        finite = np.isfinite(grads).all(axis=1) & np.isfinite(hessians).all(axis=(1, 2))
        flat = np.linalg.norm(grads, axis=1) <= GRADIENT_TOLERANCE * (np.abs(f0) + 1.0)
        for i in np.flatnonzero(active & ~finite):
            active[i], message[i] = False, "non-finite derivatives"
        for i in np.flatnonzero(active & flat):
            active[i], success[i], message[i] = False, True, "gradient below tolerance"
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        nit[idx] += 1
        steps = dict(zip(idx, _newton_steps(grads[idx], hessians[idx], radius[idx])))
        for i in list(idx):
            # The quadratic model's predicted gain is below the rounding of Delta E:
            # the finite-difference gradient is noise, further steps cannot gain.
            if 0.5 * abs(float(grads[i] @ steps[i])) <= ROUNDING_GAIN * (abs(f0[i]) + 1.0):
                _stop_at_noise(i, f0, grads, peak, active, success, corner, message, "predicted gain below rounding")
                del steps[i]
        idx = np.array(sorted(steps), dtype=int)
        if idx.size == 0:
            break
        step_rows = np.array([steps[i] for i in idx])
        trials = _project_rows(z[idx] + step_rows)
        # The first backtracking lengths ride along with the full step's stencil, so a
        # rejected step needs no extra evaluation unless all of them fail too.
        lengths = 0.5 ** np.arange(1, LINE_SEARCH_BATCH + 1)
        shorter = _project_rows((z[idx, None, :] + lengths[None, :, None] * step_rows[:, None, :]).reshape(-1, n))
        ft, gt, ht, pt, f_short = _stencil_derivatives(model, sign, trials, scales[idx], shorter)
        f_short = f_short.reshape(len(idx), lengths.size)
        shorter = shorter.reshape(len(idx), lengths.size, n)
        pending, moved = [], []
        for j, i in enumerate(idx):
            if _armijo(ft[j], f0[i], grads[i], trials[j] - z[i]):
                _accept(z, i, trials[j], active, success, message)
                f0[i], grads[i], hessians[i], peak[i] = ft[j], gt[j], ht[j], pt[j]
                # A full step succeeded: the model resolves the curvature again, and the
                # default steps keep rounding noise out of the reported Hessian.
                scales[i] = min(1.0, 10.0 * scales[i])
                radius[i] = min(1.0, 2.0 * radius[i])
            else:
                scales[i] = max(0.1 * scales[i], MIN_STEP_SCALE)
                radius[i] = max(0.25 * radius[i], 1e-6)
                ok = [q for q in range(lengths.size) if _armijo(f_short[j, q], f0[i], grads[i], shorter[j, q] - z[i])]
                if ok:
                    _accept(z, i, shorter[j, ok[0]], active, success, message)
                    moved.append(i)
                else:
                    steps[i] = lengths[-1] * steps[i]
                    pending.append(i)
        for round_ in range(1, LINE_SEARCH_ROUNDS):
            if not pending:
                break
            # All further backtracking lengths of all pending starts in one batch;
            # the longest step with sufficient ascent wins.
            lengths = 0.5 ** np.arange(1, LINE_SEARCH_BATCH + 1)
            step_rows = np.array([steps[i] for i in pending])
            trials = _project_rows((z[pending, None, :] + lengths[None, :, None] * step_rows[:, None, :]).reshape(-1, n))
            ft = (sign * model.energy_gain(trials)).reshape(len(pending), -1)
            trials = trials.reshape(len(pending), lengths.size, n)
            still = []
            for j, i in enumerate(pending):
                ok = [q for q in range(lengths.size) if _armijo(ft[j, q], f0[i], grads[i], trials[j, q] - z[i])]
                if ok:
                    _accept(z, i, trials[j, ok[0]], active, success, message)
                    moved.append(i)
                else:
                    still.append(i)
            pending = still
        for i in pending:
            _stop_at_noise(i, f0, grads, peak, active, success, corner, message, "line search failed")
        if moved:
            fm, gm, hm, pm = _stencil_derivatives(model, sign, z[moved], scales[moved])
            for j, i in enumerate(moved):
                f0[i], grads[i], hessians[i], peak[i] = fm[j], gm[j], hm[j], pm[j]
    for i in np.flatnonzero(active):
        _stop_at_noise(i, f0, grads, peak, active, success, corner, message, "maximum iterations reached")
    return [_Result(z[i], sign * f0[i], grads[i], hessians[i], int(nit[i]), bool(success[i]), message[i], {},
                    np.zeros((0, n)), float(scales[i]), bool(corner[i])) for i in range(k)]


def _stop_at_noise(i, f0, grads, peak, active, success, corner, message, why):
    """No further ascent is possible: a smooth optimum within noise, a corner, or a stall.

    A corner maximum (every point of the finite-difference stencil lower, with
    a large one-sided gradient) is where the payload reaches the orbiter as the
    tension direction flips; Eq. 29's limit is one.
    """
    active[i] = False
    if np.linalg.norm(grads[i]) <= 1e3 * GRADIENT_TOLERANCE * (abs(f0[i]) + 1.0):
        success[i], message[i] = True, why
    elif peak[i]:
        success[i] = corner[i] = True
        message[i] = "corner maximum: every neighbour on the finite-difference stencil is lower"
    else:
        # Typically a ridge where a tension arc passes through the orbiter (h = 0):
        # no ascent direction is found, but the Hessian test cannot verify it.
        success[i] = True
        message[i] = f"stalled ({why}) with a large gradient: Delta E is not smooth here"


def _armijo(f_trial, f_old, grad, step) -> bool:
    """Sufficient ascent, with an allowance for rounding in Delta E."""
    return bool(np.isfinite(f_trial) and f_trial >= f_old + 1e-4 * float(grad @ step) - 1e-12 * (abs(f_old) + 1.0))


def _accept(z, i, trial, active, success, message):
    moved = np.abs(trial - z[i]).max()
    z[i] = trial
    if moved <= 1e-13:
        active[i], success[i], message[i] = False, True, "step below tolerance"


def _slsqp(model: _Model, sign: float, z0, conditions) -> _Result:
    """Maximise sign * Delta E under the side conditions with SLSQP and FD Jacobians."""
    n = len(z0)
    cache = {}
    extremes = any(c.needs_extremes for c in conditions)

    def evaluate_at(z):
        key = np.asarray(z, dtype=float).tobytes()
        if key not in cache:
            pts, h = _gradient_stencil(np.asarray(z, dtype=float))
            m = model.metrics(pts, need_all=extremes)
            f = -sign * m["delta_e"]
            cons = np.array([c.value(m) / c.scale for c in conditions]).reshape(len(conditions), pts.shape[0])
            cache.clear()
            cache[key] = (f[0], _central(f, n, h), cons[:, 0], np.array([_central(c, n, h) for c in cons]))
        return cache[key]

    # SLSQP starts its quasi-Newton model from the identity: work in y = d * z
    # with d from the objective's curvature so all directions have comparable
    # curvature (theta0 and the switching fractions differ by orders), and
    # restart with a fresh scaling when the curvature has moved on.
    z = np.asarray(z0, dtype=float)
    nit = 0
    for _ in range(SLSQP_RESTARTS):
        _, _, hess, _ = _stencil_derivatives(model, sign, z[None])
        scale = abs(evaluate_at(z)[0]) + 1.0
        d = np.sqrt(np.maximum(np.abs(np.diag(hess[0])) / scale, 1.0))
        constraints = [{"type": "ineq", "fun": lambda y: _order_values(y / d), "jac": lambda y: _order_jac(n) / d}]
        for i, c in enumerate(conditions):
            constraints.append({"type": c.kind, "fun": lambda y, i=i: evaluate_at(y / d)[2][i],
                                "jac": lambda y, i=i: evaluate_at(y / d)[3][i] / d})
        res = minimize(lambda y: evaluate_at(y / d)[0] / scale, z * d,
                       jac=lambda y: evaluate_at(y / d)[1] / scale / d, method="SLSQP", constraints=constraints,
                       options={"maxiter": SLSQP_MAX_ITERATIONS, "ftol": 1e-14})
        moved = np.abs(res.x / d - z).max()
        z, nit = res.x / d, nit + int(res.nit)
        if res.success and moved < 1e-9:
            break
    # SLSQP can end outside the order constraints when it fails; the plan it reports must be ordered.
    z = _project_order(z)
    res.nit = nit
    f0, grad, cons, cjac = evaluate_at(z)
    violation = {c.name: max(0.0, float(-cons[i] if c.kind == "ineq" else abs(cons[i])))
                 for i, c in enumerate(conditions)}
    active = [i for i, c in enumerate(conditions) if c.kind == "eq" or cons[i] <= 1e-6]
    order = _order_values(z)
    order_active = np.flatnonzero(order <= 1e-9)
    jac_active = np.vstack([cjac[active].reshape(-1, n), _order_jac(n)[order_active]])
    hess, grad_l = _lagrangian_hessian(model, sign, z, conditions, active, -grad, jac_active)
    return _Result(z, -sign * f0, grad_l, hess, int(res.nit), bool(res.success), str(res.message), violation,
                   jac_active)


def _constraint_derivatives(model: _Model, sign: float, z, conditions, scale: float = 1.0):
    """F = sign * Delta E and every constraint (side conditions, then arc order) with
    gradients and Hessians, from one batched evaluation of the Hessian stencil."""
    n = z.size
    pts, h, pairs = _hessian_stencil(z, scale)
    m = model.metrics(pts, need_all=any(c.needs_extremes for c in conditions))
    f, g, hess = sign * m["delta_e"][0], *_derivatives(sign * m["delta_e"], n, h, pairs)
    values, grads, hessians = [], [], []
    for c in conditions:
        v = c.value(m) / c.scale
        gc, hc = _derivatives(v, n, h, pairs)
        values.append(v[0]), grads.append(gc), hessians.append(hc)
    order = _order_values(z)
    values += list(order)
    grads += list(_order_jac(n))
    hessians += [np.zeros((n, n))] * order.size
    return f, g, hess, np.array(values), np.array(grads), np.array(hessians)


def _sqp(model: _Model, sign: float, z0, conditions, max_iter: int = SQP_MAX_ITERATIONS) -> _Result:
    """Maximise sign * Delta E under the side conditions by active-set Lagrange-Newton steps.

    Exact (finite-difference) Hessians of the objective and of every constraint
    give Newton convergence on the constraint manifold; the reduced Hessian is
    made negative definite where it is not, and an l1 merit function with
    batched backtracking globalises the steps.
    """
    n = len(z0)
    kinds = [c.kind for c in conditions] + ["ineq"] * n
    is_eq = np.array([k == "eq" for k in kinds])
    z = _project_order(np.asarray(z0, dtype=float))
    f, g, hess, c, a, hc = _constraint_derivatives(model, sign, z, conditions)
    lam = np.zeros(len(kinds))
    working = is_eq | (c <= ACTIVE_TOLERANCE)
    success, message, nit = False, "maximum iterations reached", 0
    for nit in range(1, max_iter + 1):
        lagrangian_hess = hess + np.tensordot(lam, hc, axes=1)
        for _ in range(len(kinds)):
            step, lam_w = _kkt_step(g, lagrangian_hess, a[working], c[working])
            multipliers = np.zeros(len(kinds))
            multipliers[working] = lam_w
            drop = working & ~is_eq & (multipliers < 0.0)
            if not np.any(drop):
                break
            working[np.argmin(np.where(drop, multipliers, np.inf))] = False
        lam = multipliers
        residual = np.linalg.norm(g + a[working].T @ lam[working])
        violation = _violation(c, is_eq)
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
        trials = _project_rows(z + lengths[:, None] * step)
        mt = model.metrics(trials, need_all=any(cd.needs_extremes for cd in conditions))
        ct = np.array([[cd.value(mt)[j] / cd.scale for cd in conditions] + list(_order_values(trials[j]))
                       for j in range(len(trials))])
        merits = sign * mt["delta_e"] - mu * np.array([_violation(row, is_eq) for row in ct])
        ok = np.flatnonzero(merits >= merit - 1e-12 * (abs(f) + 1.0))
        if ok.size == 0:
            message = "line search failed"
            success = violation <= 1e-8 and residual <= 1e3 * GRADIENT_TOLERANCE * (abs(f) + 1.0)
            if violation <= 1e-8 and not success and _passes_orbiter(model, z):
                # As in the unconstrained Newton stall: a ridge, not a failure to converge.
                success, message = True, "stalled (line search failed) with a large gradient: Delta E is not smooth here"
            break
        moved = np.abs(trials[ok[0]] - z).max()
        z = trials[ok[0]]
        f, g, hess, c, a, hc = _constraint_derivatives(model, sign, z, conditions)
        working = working | (is_eq | (c <= ACTIVE_TOLERANCE))
        if moved <= 1e-14:
            success, message = violation <= 1e-8, "step below tolerance"
            break
    names = [cd.name for cd in conditions]
    violation = {name: max(0.0, float(-c[i] if conditions[i].kind == "ineq" else abs(c[i])))
                 for i, name in enumerate(names)}
    lagrangian_hess = hess + np.tensordot(lam, hc, axes=1)
    grad_l = g + a[working].T @ lam[working]
    return _Result(z, sign * f, grad_l, lagrangian_hess, nit, success, message, violation, a[working])


def _passes_orbiter(model: _Model, z) -> bool:
    """A tension arc of plan z comes within :func:`near_pass_distance` of the orbiter (Delta E has a ridge)."""
    m = model.metrics(np.asarray(z)[None], need_all=True)
    return bool(m["min_separation_under_tension"][0] <= near_pass_distance(m["max_tether_length"][0]))


def _violation(c, is_eq) -> float:
    return float(np.sum(np.abs(c[is_eq])) + np.sum(np.maximum(-c[~is_eq], 0.0)))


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
    return (values[1:n + 1] - values[n + 1:2 * n + 1]) / (2.0 * h)


def _order_values(z):
    """Arc lengths minus the minimum, as fractions of T_f (>= 0 keeps the arc order)."""
    return _arc_fractions(z) - MIN_ARC_FRACTION


def _order_jac(n):
    k = n - 1
    jac = np.zeros((k + 1, n))
    for i in range(k + 1):
        if i < k:
            jac[i, 1 + i] = 1.0
        if i > 0:
            jac[i, i] = -1.0
    return jac


def _lagrangian_hessian(model: _Model, sign: float, z, conditions, active, grad_obj, jac_active):
    """Gradient and Hessian of the Lagrangian of sign * Delta E (multipliers by least squares).

    Returns the Lagrangian's gradient and its full Hessian in z; the certificate
    projects the Hessian on the null space of ``jac_active``.
    """
    pts, h, pairs = _hessian_stencil(z)
    m = model.metrics(pts, need_all=any(c.needs_extremes for c in conditions))
    lag = sign * m["delta_e"]
    n = z.size
    if jac_active.size:
        mu, *_ = np.linalg.lstsq(jac_active.T, grad_obj, rcond=None)
        grad_obj = grad_obj - jac_active.T @ mu
        for mu_i, i in zip(mu, active):
            lag = lag - mu_i * conditions[i].value(m) / conditions[i].scale
    return _derivatives(lag, n, h, pairs)[1], grad_obj


def _physical_derivatives(result: _Result, t_final: float):
    """Gradient norm and reduced-Hessian eigenvalues in (rad, s) units of [theta0, t_i].

    The Hessian is projected on the null space of the active constraints, so its
    eigenvalues decide the type of extremum (the congruence with the unit scaling
    keeps their signs).
    """
    n = result.z.size
    d = np.r_[1.0, np.full(n - 1, 1.0 / t_final)]
    grad = result.grad * d
    hess = result.hess * np.outer(d, d)
    jac = result.active_jacobian / d if result.active_jacobian is not None and result.active_jacobian.size else None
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


def _solve(model: _Model, problem: LoftingProblem, z0) -> _Result:
    """Best result from the start(s) z0 (one row per start).

    Without side conditions: batched Newton from every start. With them:
    Lagrange-Newton (SQP) from the two best unconstrained optima and from the
    best penalised sample points, SLSQP as a fallback when none succeeds.
    """
    starts = np.atleast_2d(np.asarray(z0, dtype=float))
    free = _newton(model, problem.sign, starts)
    conditions = side_conditions(problem)
    ranked = sorted(free, key=lambda r: _rank(problem, r), reverse=True)
    if not conditions:
        if _rank(problem, ranked[0])[:2] == (True, True) and _verified(problem, ranked[0]):
            return ranked[0]
        # Newton stalls where an arc wants to vanish (the order bounds become
        # active): the constrained solver handles those bounds.
        return _best(problem, free + [_sqp(model, problem.sign, r.z, ()) for r in ranked[:2]])
    n_arcs = starts.shape[1] // 2
    seeds = [r.z for r in ranked[:2]] + list(constrained_seeds(problem, model, n_arcs))
    results = [_sqp(model, problem.sign, z, conditions) for z in seeds]
    best = _best(problem, results)
    if not (_feasible(best) and best.success):
        results.append(_slsqp(model, problem.sign, best.z, conditions))
    return _best(problem, results)


def _verified(problem: LoftingProblem, result: _Result) -> bool:
    """Reduced Hessian negative definite, or a corner maximum checked on the stencil."""
    return result.corner or _is_local_max(_physical_derivatives(result, problem.t_final)[1], result.value)


def _rank(problem: LoftingProblem, result: _Result) -> tuple:
    """Feasible first, then converged, then the larger sign * Delta E (verification is reported, not ranked)."""
    return (_feasible(result), _acceptable(result), problem.sign * result.value)


def _best(problem: LoftingProblem, results) -> _Result:
    """Prefer feasible, converged, verified local optima, then the larger sign * Delta E."""
    return max(results, key=lambda r: _rank(problem, r))


def _degenerate(z) -> bool:
    """Some arc has shrunk to the minimum length: the structure wants fewer arcs."""
    return bool((_arc_fractions(z) <= 1.5 * MIN_ARC_FRACTION).any())


def _acceptable(result: _Result) -> bool:
    return result.success and _ordering_ok(result.z) and not _degenerate(result.z)


def _feasible(result: _Result) -> bool:
    return not any(v > CONSTRAINT_TOLERANCE for v in result.violation.values()) and _ordering_ok(result.z)


def _continuation_schedule(t_final: float) -> np.ndarray:
    """Release times (s) from a short T_f (Eq. 29 works there) up to t_final."""
    start = max(min(CONTINUATION_START, 0.5 * t_final), min(RANGES["t_final"][0], t_final))
    steps = max(1, int(math.ceil((t_final - start) / CONTINUATION_STEP)))
    return np.linspace(start, t_final, steps + 1)


def _warm_start(z, t_old: float, t_new: float) -> np.ndarray:
    """Move a plan from T_f = t_old to t_new keeping the time from each switch to release."""
    z = np.asarray(z, dtype=float).copy()
    z[1:] = 1.0 - (1.0 - z[1:]) * t_old / t_new
    return _project_order(z)


def _continue(problem: LoftingProblem, z, t_from: float, schedule, counter: _Model) -> _Result:
    """Follow the family from T_f = t_from along ``schedule``; returns the last result."""
    result, t_prev = None, t_from
    for t_f in schedule:
        sub = replace(problem, t_final=float(t_f))
        model = _Model(sub)
        result = _solve(model, sub, _warm_start(z, t_prev, t_f))
        counter.nfev += model.nfev
        z, t_prev = result.z, t_f
    return result


def _one_arc_result(problem: LoftingProblem, model: _Model):
    """Single tension arc: Eq. 29 and grid starts, then continuation in T_f if that fails."""
    direct = _solve(model, problem, grid_starts(problem, model))
    if _acceptable(direct) and _verified(problem, direct):
        return direct, "best of Eq. 29 and grid starts"
    if not _feasible(direct):
        # Continuation helps convergence, not feasibility.
        return direct, "best of Eq. 29 and grid starts"
    schedule = _continuation_schedule(problem.t_final)
    first = replace(problem, t_final=float(schedule[0]))
    first_model = _Model(first)
    seed = _solve(first_model, first, grid_starts(first, first_model))
    model.nfev += first_model.nfev
    cont = _continue(problem, seed.z, float(schedule[0]), schedule[1:], model) if schedule.size > 1 else seed
    best = _best(problem, [direct, cont])
    note = "best of Eq. 29 and grid starts" if best is direct else \
        f"continuation in T_f from {schedule[0]:.0f} s in {schedule.size - 1} steps"
    return best, note


def insert_tension_arc(z, at: float, width: float) -> np.ndarray:
    """Open a tension arc [at, at + width] (fractions of T_f) inside a free arc of plan z."""
    return _insert_pair(z, at, width)


def insert_coast(z, at: float, width: float) -> np.ndarray:
    """Open a free arc [at, at + width] (fractions of T_f) inside a tension arc of plan z."""
    return _insert_pair(z, at, width)


def _insert_pair(z, at, width):
    z = np.asarray(z, dtype=float)
    u = np.sort(np.r_[z[1:], at, at + width])
    return _project_order(np.r_[z[0], u])


def refinement_starts(z) -> list:
    """Plans with one more tension arc: a short tension arc opened in each coast, a coast in each tension arc.

    These are the structure changes the Pontryagin switching function suggests
    where its sign disagrees with the arc; without costates every place is tried.
    """
    bounds = np.r_[0.0, z[1:], 1.0]
    out = []
    for i in range(bounds.size - 1):
        start, length = bounds[i], bounds[i + 1] - bounds[i]
        width = max(min(0.02, 0.1 * length), 4 * MIN_ARC_FRACTION)
        if length <= 2 * width:
            continue
        fractions = (0.25, 0.5, 0.75) if i % 2 == 0 else (0.33, 0.67)
        make = insert_tension_arc if i % 2 == 0 else insert_coast
        out += [make(z, start + f * length - 0.5 * width, width) for f in fractions]
    return out


def sobol_plans(n_arcs: int, samples: int = 2048) -> np.ndarray:
    """Scrambled Sobol sample of N-arc plans z: theta0 uniform, arc durations uniform on the simplex."""
    x = qmc.Sobol(d=2 * n_arcs, scramble=True, seed=n_arcs).random(samples)
    z = np.column_stack([-math.pi + 2.0 * math.pi * x[:, 0], np.sort(x[:, 1:], axis=1)])
    return _project_rows(z)


def _distinct_best(z, scores, count: int, separation: float = 0.05) -> np.ndarray:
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


def sampled_starts(problem: LoftingProblem, model: _Model, n_arcs: int, count: int = 6) -> np.ndarray:
    """Start vectors for N tension arcs: the best distinct points of a Sobol sample, one batch.

    No arc structure is favoured by the sample (see :func:`sobol_plans`).
    """
    z = sobol_plans(n_arcs)
    return _distinct_best(z, problem.sign * model.energy_gain(z), count)


def constrained_seeds(problem: LoftingProblem, model: _Model, n_arcs: int, count: int = 2) -> np.ndarray:
    """Seeds for the constrained solver: best points of the sample scored by Delta E minus a penalty.

    The penalty (the scaled violation times the sample's Delta E spread) ranks
    feasible points first, so at least one seed starts inside or near the
    feasible set even when the unconstrained optimum is far outside it.
    """
    z = single_arc_grid(problem)[2] if n_arcs == 1 else sobol_plans(n_arcs)
    conditions = side_conditions(problem)
    m = model.metrics(z, need_all=any(c.needs_extremes for c in conditions))
    value = problem.sign * m["delta_e"]
    violation = sum(np.abs(c.value(m)) / c.scale if c.kind == "eq" else np.maximum(-c.value(m) / c.scale, 0.0)
                    for c in conditions)
    spread = np.nanmax(value) - np.nanmin(value) + 1.0
    return _distinct_best(z, value - 10.0 * spread * violation, count)


def _multi_arc_result(problem: LoftingProblem, model: _Model, n_arcs: int, z_fewer) -> tuple:
    """N >= 2 tension arcs: sampled starts plus refinements of the (N-1)-arc plan z_fewer."""
    starts = [sampled_starts(problem, model, n_arcs)]
    if z_fewer is not None:
        starts.append(refinement_starts(z_fewer))
    return _solve(model, problem, np.vstack(starts)), f"best of sampled and refined starts for {n_arcs} tension arcs"


def _structure_record(n_arcs: int, result: _Result) -> dict:
    return {"tension_arcs": n_arcs, "delta_e_j_kg": float(result.value), "feasible": _feasible(result),
            "converged": _acceptable(result)}


def _assemble(problem: LoftingProblem, result: _Result, model: _Model, n_arcs: int, note: str,
              tried, t0: float) -> PlanSolution:
    t_f = problem.t_final
    theta0 = float(math.atan2(math.sin(result.z[0]), math.cos(result.z[0])))
    switch = tuple(float(u * t_f) for u in result.z[1:])
    metrics = model.metrics(result.z[None], need_all=True)
    m = {k: v[0] for k, v in metrics.items()}
    evaluation = build_evaluation(theta0, switch, problem.v0, problem.tau_max, t_f, problem.orbit, problem.model, m)
    grad_norm, eig = _physical_derivatives(result, t_f)
    violated = tuple(name for name, v in result.violation.items() if v > CONSTRAINT_TOLERANCE)
    feasible = not violated and _ordering_ok(result.z)
    kind = "maximum" if problem.objective == "loft" else "minimum"
    near_pass = evaluation.min_separation_under_tension < near_pass_distance(evaluation.max_tether_length)
    local = _verified(problem, result) and (result.corner or not near_pass)
    verdict = f"verified local {kind}" if local else f"not a verified local {kind}"
    if near_pass and result.corner:
        verdict += (f" by its neighbours: a corner where the payload passes "
                    f"{evaluation.min_separation_under_tension:.3g} m from the orbiter")
    elif near_pass:
        verdict += (f" (a tension arc passes {evaluation.min_separation_under_tension:.3g} m from the orbiter: "
                    "Delta E is not smooth there; min_tension_separation or min_release_separation avoids it)")
    if not feasible:
        status = "INFEASIBLE"
        message = "infeasible: " + ", ".join(
            f"{name} violated by {result.violation[name]:.3g} of its limit" for name in violated) if violated \
            else "infeasible: switching times out of order"
    elif _degenerate(result.z):
        status = "NOT_CONVERGED"
        message = (f"not converged: an arc of the {n_arcs}-tension-arc plan shrank to zero length "
                   "(a structure with fewer arcs does at least as well)")
    elif not result.success:
        status, message = "NOT_CONVERGED", f"not converged: {result.message}"
    else:
        status = "OK"
        message = f"converged ({note}); {verdict}"
    from .structure_search import certify  # imported here: structure_search builds on this module
    from .two_body import model_validity
    return PlanSolution(
        evaluation=evaluation, objective=problem.objective, success=bool(result.success), feasible=feasible,
        status=status, message=message, violated=violated, nit=result.nit, nfev=model.nfev,
        gradient_norm=grad_norm, hessian_eigenvalues=tuple(problem.sign * float(e) for e in eig),
        local_optimum=local,
        solve_time=time.perf_counter() - t0, tension_arcs=n_arcs, structures_tried=tuple(tried),
        certificate=certify(problem, result.z, metrics), extra=model_validity(evaluation),
    )


def plan(problem: LoftingProblem) -> PlanSolution:
    """Optimal plan for ``problem``: theta0 and the switching times maximising Delta E.

    Parameters
    ----------
    problem : LoftingProblem
        Mission, objective, number of tension arcs (or 'auto') and side conditions.

    Returns
    -------
    PlanSolution
        Never raises for a valid problem: failures come back with ``success=False``
        or ``feasible=False`` and a message naming the cause.
    """
    t0 = time.perf_counter()
    model = _Model(problem)
    try:
        return _plan(problem, model, t0)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        return _failure(problem, model, t0, f"not converged: {type(exc).__name__}: {exc}")


def _failure(problem: LoftingProblem, model: _Model, t0: float, message: str) -> PlanSolution:
    z = gravity_free_start(problem)
    t_f = problem.t_final
    m = {k: v[0] for k, v in plan_metrics(z[:1], z[None, 1:] * t_f, problem.v0, problem.tau_max, t_f,
                                          problem.orbit).items()}
    evaluation = build_evaluation(z[0], (z[1] * t_f,), problem.v0, problem.tau_max, t_f, problem.orbit,
                                  problem.model, m)
    return PlanSolution(evaluation=evaluation, objective=problem.objective, success=False, feasible=False,
                        status="NOT_CONVERGED", message=message, nfev=model.nfev,
                        solve_time=time.perf_counter() - t0)


def _plan(problem: LoftingProblem, model: _Model, t0: float) -> PlanSolution:
    paper_problem = replace(problem, model="paper")
    paper_model = _Model(paper_problem) if problem.model == "hill" else model
    if problem.tension_arcs == "auto":
        from .structure_search import search  # imported here: structure_search builds on this module
        best, best_n, note, tried = search(paper_problem, paper_model)
    else:
        best, note, tried = _fixed_structure(paper_problem, paper_model, problem.tension_arcs)
        best_n = problem.tension_arcs
    if problem.model == "hill":
        model.nfev += paper_model.nfev
        best = _solve(model, problem, best.z)
        note += "; refined under the full Hill model"
    return _assemble(problem, best, model, best_n, note, tried, t0)


def _fixed_structure(problem: LoftingProblem, model: _Model, n_arcs: int) -> tuple:
    """The best plan with exactly n_arcs tension arcs; each (N-1)-arc optimum seeds the N-arc search.

    Returns the result, how it was found, and one record per structure solved on the way.
    """
    tried, z_fewer = [], None
    for n in range(1, n_arcs + 1):
        if n == 1:
            result, why = _one_arc_result(problem, model)
        else:
            result, why = _multi_arc_result(problem, model, n, z_fewer)
        tried.append(_structure_record(n, result))
        z_fewer = result.z if _acceptable(result) else None
    return result, why, tried


def family(problem: LoftingProblem, t_finals, progress: Callable = None) -> list:
    """Solutions along T_f by continuation: each plan warm-starts the next.

    Parameters
    ----------
    problem : LoftingProblem
        Template problem; its ``t_final`` is replaced by each entry of ``t_finals``.
    t_finals : sequence of float
        Release times (s), visited in the given order.
    progress : callable, optional
        Called as ``progress(index, count, solution)`` after each plan.

    Returns
    -------
    list of PlanSolution
    """
    out, previous = [], None
    t_finals = [float(t) for t in t_finals]
    for i, t_f in enumerate(t_finals):
        sub = replace(problem, t_final=t_f)
        sol = plan(sub) if previous is None else _plan_from(sub, previous)
        if not sol.success:
            fresh = plan(sub)
            sol = fresh if fresh.success else sol
        out.append(sol)
        if sol.success:
            previous = sol
        if progress is not None:
            progress(i, len(t_finals), sol)
    return out


def _plan_from(problem: LoftingProblem, previous: PlanSolution) -> PlanSolution:
    """Warm-started plan from a neighbouring family member with the same arc structure."""
    t0 = time.perf_counter()
    model = _Model(problem)
    ev = previous.evaluation
    z_prev = np.r_[ev.theta0, np.asarray(ev.switch_times) / ev.t_final]
    try:
        result = _solve(model, problem, _warm_start(z_prev, ev.t_final, problem.t_final))
        if not _acceptable(result):
            return plan(problem)
        return _assemble(problem, result, model, previous.tension_arcs, "continuation in T_f", (), t0)
    except (ArithmeticError, ValueError, np.linalg.LinAlgError) as exc:
        return _failure(problem, model, t0, f"not converged: {type(exc).__name__}: {exc}")
