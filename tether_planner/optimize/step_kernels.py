"""Compiled arithmetic of the local solvers' steps, one call per batch of plans.

The finite-difference derivatives of a Hessian stencil and the modified Newton steps (the
projection of plans onto the arc order is ``decision.project_rows``' kernel). Each is a few lines
of array algebra on a handful of plans with n <= 11 variables, which as numpy expressions cost
dozens of calls of a few microseconds each: the Newton iteration of a single-arc plan (2
variables, 3 starts) spent most of its time there, not in its plans. Measured on the 18
single-arc paper-model cases from their grid starts: 4.5-5.1 ms per Newton run in numpy,
3.2-3.4 ms with these kernels, the same plans to the bit.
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
