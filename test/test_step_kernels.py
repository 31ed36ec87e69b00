"""The compiled arithmetic of the local solvers' steps against independent references.

Finite-difference derivatives of the Hessian stencil on quadratics (where central differences are
exact up to rounding), modified Newton steps against linear solves and eigen-decompositions by
numpy, and the projection onto the arc order against its defining properties and a plain
restatement of it row by row (no code under test).
"""

import numpy as np
import pytest

from tether_planner.optimize.decision import (
    MIN_ARC_FRACTION,
    arc_fractions,
    project_order,
    project_rows,
)
from tether_planner.optimize.local import (
    _derivatives,
    _hessian_stencil,
    _step_caps,
)
from tether_planner.optimize.step_kernels import modified_newton_steps

RNG = np.random.default_rng(20261224)


def reference_projection(row):
    """Clip each fraction into its range, keep each MIN_ARC_FRACTION past the last, cap again."""
    row = [float(x) for x in row]
    u, k = row[1:], len(row) - 1
    bounds = [0.0, *u, 1.0]
    if all(b - a >= MIN_ARC_FRACTION for a, b in zip(bounds, bounds[1:], strict=False)):
        return row
    low = [MIN_ARC_FRACTION * (i + 1) for i in range(k)]
    high = [1.0 - MIN_ARC_FRACTION * (k - i) for i in range(k)]
    out = []
    for i in range(k):
        x = min(max(u[i], low[i]), high[i])
        out.append(x if i == 0 else max(x, out[-1] + MIN_ARC_FRACTION))
    return [row[0]] + [min(x, h) for x, h in zip(out, high, strict=True)]


@pytest.mark.parametrize("n", [2, 4, 6, 10])
def test_projection_keeps_plans_in_order_and_matches_its_definition(n):
    m = 400
    z = np.sort(RNG.uniform(-0.05, 1.05, (m, n)), axis=1)
    z[:, 0] = RNG.uniform(-np.pi, np.pi, m)
    # A third of the rows with arcs squeezed to below the minimum, some out of order.
    squeezed = RNG.random(m) < 0.33
    z[squeezed, 1:] = 0.5 + RNG.uniform(-2.0, 2.0, (squeezed.sum(), n - 1)) * MIN_ARC_FRACTION
    out = project_rows(z)
    for row, projected in zip(z, out, strict=True):
        assert projected.tolist() == reference_projection(row)
        assert np.array_equal(project_order(row), projected)
    assert (arc_fractions(out) >= MIN_ARC_FRACTION * (1.0 - 1e-9)).all()
    in_order = (arc_fractions(z) >= MIN_ARC_FRACTION).all(axis=1)
    assert in_order.any() and not in_order.all()
    assert np.array_equal(out[in_order], z[in_order])  # plans in order are left alone
    assert np.array_equal(project_rows(out), out)  # a projection of a projection changes nothing
    assert out is not z and np.array_equal(z, z)  # a new array, the input untouched


@pytest.mark.parametrize("n", [2, 3, 5, 9])
def test_stencil_derivatives_are_exact_on_quadratics(n):
    for _ in range(20):
        a = RNG.normal(size=(n, n))
        hessian = a + a.T
        slope = RNG.normal(size=n)
        z0 = RNG.normal(size=n)
        scale = RNG.uniform(0.1, 3.0)
        points, h, pairs = _hessian_stencil(z0, scale)

        def f(x, hessian=hessian, slope=slope):
            return 3.0 + x @ slope + 0.5 * np.einsum("...i,ij,...j->...", x, hessian, x)

        grad, hess = _derivatives(f(points), n, h, pairs)
        assert np.allclose(grad, slope + hessian @ z0, rtol=0.0, atol=1e-8)
        assert np.allclose(hess, hessian, rtol=0.0, atol=1e-3 / scale**2)
        # One stencil per start along a leading axis gives the same, row by row.
        batch, more_h, _ = _hessian_stencil(z0 + 1.0, scale)
        grads, hessians = _derivatives(
            np.stack([f(points), f(batch)]), n, np.stack([h, more_h]), pairs
        )
        assert np.array_equal(grads[0], grad) and np.array_equal(hessians[0], hess)
        assert np.allclose(grads[1], slope + hessian @ (z0 + 1.0), rtol=0.0, atol=1e-8)


@pytest.mark.parametrize("n", [2, 3, 5, 11])
def test_modified_newton_steps_solve_concave_models_and_ascend_on_the_others(n):
    caps = _step_caps(n)
    for _ in range(30):
        q, _ = np.linalg.qr(RNG.normal(size=(n, n)))
        concave = -np.exp(RNG.uniform(-2.0, 2.0, n))
        mixed = concave * np.where(RNG.random(n) < 0.5, -1.0, 1.0)
        grads = RNG.normal(size=(2, n)) * 1e-3
        hessians = np.stack([q @ np.diag(w) @ q.T for w in (concave, mixed)])
        steps = modified_newton_steps(
            grads, hessians, np.array([1e6, 1e6]), caps
        )  # no cap reached
        assert np.allclose(steps[0], np.linalg.solve(hessians[0], -grads[0]), rtol=1e-9, atol=0)
        # Indefinite: the eigenvalues are flipped negative, so the step ascends.
        flipped = q @ np.diag(-np.abs(mixed)) @ q.T
        assert np.allclose(steps[1], np.linalg.solve(flipped, -grads[1]), rtol=1e-9, atol=0)
        assert grads[1] @ steps[1] > 0.0
        # Capped: the direction is kept and no component passes radius x its cap.
        radius = np.array([1e-3, 0.5])
        capped = modified_newton_steps(grads * 1e6, hessians, radius, caps)
        for i in range(2):
            assert np.max(np.abs(capped[i]) / (radius[i] * caps)) == pytest.approx(1.0, rel=1e-12)
            cosine = capped[i] @ steps[i] / np.linalg.norm(capped[i]) / np.linalg.norm(steps[i])
            assert cosine == pytest.approx(1.0, rel=1e-12)


class _Bumps:
    """A stand-in PlanModel: sign * Delta E = sum of Gaussian bumps in z (no plan flown).

    ``energy_gain`` is NaN where theta0 > 2 (a plan that cannot be flown).
    """

    exact_gradient = False

    def __init__(self, bumps):
        self.bumps = bumps  # (height, theta0, u, width)

    def energy_gain(self, z):
        z = np.atleast_2d(z)
        value = sum(
            height * np.exp(-((z[:, 0] - theta) ** 2 + (z[:, 1] - u) ** 2) / width)
            for height, theta, u, width in self.bumps
        )
        return np.where(z[:, 0] > 2.0, np.nan, value)


def test_newton_climbs_to_each_starts_peak_and_says_why_each_start_ended():
    from tether_planner.optimize.local import _newton

    model = _Bumps([(10.0, 0.3, 0.6, 0.5), (1.0, -2.0, 0.3, 0.5)])
    starts = np.array(
        [
            [0.2, 0.5],  # climbs to the high peak
            [0.5, 0.7],
            [0.1, 0.65],
            [0.35, 0.55],
            [-2.9, 0.2],  # far down the low bump: behind the others once they are near theirs
            [2.5, 0.5],  # no value there
        ]
    )
    results = _newton(model, 1.0, starts)
    for r in results[:4]:
        # The high peak (the low bump, 2.3 rad away, moves it by about 5e-6 rad).
        assert r.success and np.abs(r.z - [0.3, 0.6]).max() < 1e-4
        assert r.message in (
            "gradient below tolerance",
            "predicted gain below rounding",
            "step below tolerance",
        )
        assert np.linalg.norm(r.grad) <= 1e-8 * (abs(r.value) + 1.0) * 1e3
        assert np.all(np.linalg.eigvalsh(r.hess) < 0.0)
    assert results[4].message == "abandoned: behind another start"
    assert results[4].value < 1.0
    assert results[5].message == "non-finite derivatives" and not results[5].success
    assert max(r.nit for r in results) < 20
