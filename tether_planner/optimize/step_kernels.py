"""Compiled arithmetic and bookkeeping of the local solvers' steps, one call per batch of plans.

The finite-difference derivatives of a Hessian stencil, the modified Newton steps, and the
per-start bookkeeping of ``local._newton`` (which starts are done and why, Armijo's test of the
trial plans); the projection of plans onto the arc order is ``decision.project_rows``' kernel.
Each is a few lines of array algebra on a handful of plans with n <= 11 variables, which as
numpy expressions and Python loops cost dozens of calls of a few microseconds each: the Newton
iteration of a single-arc plan (2 variables, 3 starts) spent most of its time there, not in its
plans. Measured on this machine (AMD EPYC), the 21 Hill single-arc cases, fastest of 5 calls per
case, median over the cases, three alternations: 10.9 / 11.4 / 11.3 ms in numpy, 8.7 / 9.0 /
9.5 ms with these kernels, the same plans to the bit. The Newton steps of plans with more than
one tension arc can differ in the last bits (the eigen-decomposition is scipy's LAPACK here,
numpy's before), which moves a start that stalls on a ridge of Delta E elsewhere.
"""

from __future__ import annotations

import numpy as np

from ..compiled import jit


@jit
def stencil_derivatives_of(values, h, first, second):
    """Gradients (m, n) and Hessians (m, n, n) from values (m, p) on Hessian stencils.

    Row r of ``values`` holds the centre, the n points +h e_i, the n points -h e_i, then the two
    corners +(h_i e_i + h_j e_j) and -(...) of each pair (first[q], second[q]), q in order;
    h (m, n) are the steps. Central differences, and for a pair
    f(z + h_i + h_j) + f(z - h_i - h_j) - f(z +- h_i) - f(z +- h_j) + 2 f(z) = 2 h_i h_j f_ij.
    """
    m, n = h.shape
    grad = np.empty((m, n))
    hess = np.empty((m, n, n))
    for r in range(m):
        centre = values[r, 0]
        for i in range(n):
            plus, minus = values[r, 1 + i], values[r, 1 + n + i]
            grad[r, i] = (plus - minus) / (2.0 * h[r, i])
            hess[r, i, i] = (plus - 2.0 * centre + minus) / h[r, i] ** 2
        for q in range(first.size):
            i, j = first[q], second[q]
            corners = values[r, 2 * n + 1 + 2 * q] + values[r, 2 * n + 2 + 2 * q]
            # Summed left to right, as numpy summed them (the same plans to the bit).
            axes = values[r, 1 + i] + values[r, 1 + n + i] + values[r, 1 + j]
            axes += values[r, 1 + n + j]
            mixed = (corners - axes + 2.0 * centre) / (2.0 * h[r, i] * h[r, j])
            hess[r, i, j] = mixed
            hess[r, j, i] = mixed
    return grad, hess


@jit
def modified_newton_steps(grads, hessians, radius, caps):
    """Ascent steps -H^-1 g with H's eigenvalues forced negative, one per row (modified Newton).

    grads (m, n), hessians (m, n, n) of the maximised function; each eigenvalue's magnitude is
    kept at least 1e-6 of the largest. Step r is scaled down, direction kept, until no component
    exceeds radius[r] x caps (n,).
    """
    m, n = grads.shape
    steps = np.empty((m, n))
    along = np.empty(n)
    for r in range(m):
        w, v = np.linalg.eigh(hessians[r])
        size = np.abs(w)
        floor = 1e-6 * max(size.max(), 1e-12)
        for a in range(n):
            projection = 0.0
            for b in range(n):
                projection += v[b, a] * grads[r, b]
            along[a] = projection / -max(size[a], floor)
        shrink = 1.0
        for a in range(n):
            step = 0.0
            for b in range(n):
                step += v[a, b] * along[b]
            steps[r, a] = -step
            shrink = min(shrink, radius[r] * caps[a] / max(abs(step), 1e-300))
        for a in range(n):
            steps[r, a] *= shrink
    return steps


# Why a Newton start stopped (``local._newton`` turns them into its messages).
MAX_ITERATIONS, ABANDONED, NON_FINITE, FLAT, NO_GAIN, LINE_SEARCH, NO_STEP = range(7)
# How a start that could not ascend further ended (``stop_at_noise``).
SMOOTH, CORNER, STALLED = range(3)


@jit(inline="always")
def _dot(a, b) -> float:
    """A . b of two vectors, summed in order."""
    total = 0.0
    for i in range(a.size):
        total += a[i] * b[i]
    return total


@jit(inline="always")
def _stop_at_noise(i, why, f0, grads, peak, active, success, corner, reason, outcome, tolerance):
    """Start i can ascend no further: a smooth optimum, a corner maximum or a stall."""
    active[i] = False
    success[i] = True
    reason[i] = why
    if np.sqrt(_dot(grads[i], grads[i])) <= 1e3 * tolerance * (abs(f0[i]) + 1.0):
        outcome[i] = SMOOTH
    elif peak[i]:
        corner[i] = True
        outcome[i] = CORNER
    else:
        outcome[i] = STALLED


@jit(inline="always")
def _sufficient_ascent(f_trial, f_old, grad, step) -> bool:
    """Armijo's test with an allowance for rounding in Delta E."""
    slope = _dot(grad, step)
    return np.isfinite(f_trial) and f_trial >= f_old + 1e-4 * slope - 1e-12 * (abs(f_old) + 1.0)


@jit
def newton_proposals(
    z, f0, grads, hessians, peak, radius, nit, active, success, corner, reason, outcome, prune,
    limits, caps,
):  # fmt: skip
    """One Newton iteration's bookkeeping before its trial plans, for all starts (rows) at once.

    Ends the starts that are done (``reason``/``outcome`` say why): with ``prune``, those behind
    (below the best by more than limits[2] relative, except the limits[3] best, or below one
    already converged); non-finite derivatives; a gradient below limits[0] x (|f| + 1); a step
    whose predicted gain is below limits[1] x (|f| + 1). Returns the indices of the others and
    their modified Newton steps (:func:`modified_newton_steps`, capped at radius x caps).
    """
    k = z.shape[0]
    tolerance, rounding, gap, keep = limits[0], limits[1], limits[2], int(limits[3])
    if prune and k > 1:
        best = np.max(f0)  # NaN when any is, as numpy's max: then no start is behind
        behind = f0 < best - gap * abs(best)
        behind[np.argsort(-f0)[:keep]] = False
        if np.any(success):
            done = np.max(f0[success])
            behind |= f0 < done - 1e-9 * abs(done)
        for i in range(k):
            if active[i] and behind[i]:
                active[i] = False
                reason[i] = ABANDONED
    for i in range(k):
        if not active[i]:
            continue
        if not (np.isfinite(grads[i]).all() and np.isfinite(hessians[i]).all()):
            active[i] = False
            reason[i] = NON_FINITE
        elif np.sqrt(_dot(grads[i], grads[i])) <= tolerance * (abs(f0[i]) + 1.0):
            active[i] = False
            success[i] = True
            reason[i] = FLAT
    idx = np.flatnonzero(active)
    for i in idx:
        nit[i] += 1
    steps = modified_newton_steps(grads[idx], hessians[idx], radius[idx], caps)
    kept = 0
    for j in range(idx.size):
        i = idx[j]
        gain = _dot(grads[i], steps[j])
        # The quadratic model's predicted gain is below the rounding of Delta E: the
        # finite-difference gradient is noise, further steps cannot gain.
        if 0.5 * abs(gain) <= rounding * (abs(f0[i]) + 1.0):
            _stop_at_noise(
                i, NO_GAIN, f0, grads, peak, active, success, corner, reason, outcome, tolerance
            )
        else:
            idx[kept] = i
            steps[kept] = steps[j]
            kept += 1
    return idx[:kept].copy(), steps[:kept].copy()


@jit
def sufficient_ascent(f_trial, f_old, grads, trials, z):
    """Armijo's test of each trial plan (rows of trials, values f_trial) from z (same rows)."""
    ok = np.empty(f_trial.size, dtype=np.bool_)
    for j in range(f_trial.size):
        ok[j] = _sufficient_ascent(f_trial[j], f_old[j], grads[j], trials[j] - z[j])
    return ok


@jit
def stop_at_noise(rows, why, f0, grads, peak, active, success, corner, reason, outcome, tolerance):
    """End the starts ``rows`` (indices) for ``why``: each a smooth optimum, corner or stall.

    Smooth when |grad| <= 1e3 x tolerance x (|f| + 1); else a corner maximum when every point of
    its stencil is lower (``peak``), else a stall.
    """
    for i in rows:
        _stop_at_noise(
            i, why, f0, grads, peak, active, success, corner, reason, outcome, tolerance
        )
