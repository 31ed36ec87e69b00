"""Exact second derivatives of Hill-model plans (hill_arc.hill_release_hessian, energy_hessian).

Checked against independent paths: central differences of the first-order release Jacobian
(``hill_release_sensitivity``, the first-order variational equations only), second differences of
the plain release states (no variational equations at all), and second differences of Delta E;
on the non-optimal plans of test_hill_gradients (1-3 tension arcs, extremes inside and at the ends
of arcs, a long oscillating tension arc, a 3-s tension arc), random plans and a pass a few hundred
metres from the orbiter.
"""

import dataclasses

import numpy as np
import pytest
from test_hill_gradients import NEAR_PASS, ORBIT, PLANS, V0, random_plans

from tether_planner import hill_arc
from tether_planner.optimize.local import _newton, stencil_derivatives
from tether_planner.optimize.model import PlanModel
from tether_planner.orbit import delta_e, delta_e_gradient, delta_e_hessian
from tether_planner.problem import LoftingProblem

STEP_THETA = 1e-4
STEP_TIME = 1e-2
"""Central-difference steps (rad, s) of the Jacobian, Richardson-extrapolated from h and h/2.

Plain central differences err as h^2 here: on test_hill_gradients' second plan, 1.6e-2, 1.5e-4
and 5.7e-6 of the (theta0, theta0) entries at 1e-3, 1e-4 and 1e-5 rad (and shorter steps meet
the rounding the Jacobian carries, its step sequence moving with z: 3e-5 at 1e-6 rad)."""
RELATIVE_TOLERANCE = 1e-5
"""Each second derivative against the extrapolated differences of the Jacobian, relative to the
largest entry of its state component; a missing term of the chain (the mixed A Phi S c^T terms,
the A f c c^T term, Phi2 on a tension arc, the jump of the vector field) is off by orders of
magnitude."""


def jacobian_differences(theta0, switches, tau, t_final):
    """d/dz of the release Jacobian, (4, n, n).

    Central differences of hill_release_sensitivity, Richardson-extrapolated (4 D(h/2) - D(h)) / 3.
    """
    z = np.r_[theta0, switches]
    n = z.size
    estimates = []
    for scale in (1.0, 0.5):
        steps = scale * np.r_[STEP_THETA, np.full(len(switches), STEP_TIME)]
        shifted = np.vstack([z + np.diag(steps), z - np.diag(steps)])
        jac = hill_arc.hill_release_sensitivity(
            shifted[:, 0], shifted[:, 1:], V0, tau, t_final, ORBIT.omega
        ).jacobian
        estimates.append(np.moveaxis((jac[:n] - jac[n:]) / (2.0 * steps[:, None, None]), 0, -1))
    return (4.0 * estimates[1] - estimates[0]) / 3.0


@pytest.mark.parametrize(
    "theta0, switches, tau, t_final", PLANS + [NEAR_PASS] + random_plans(11, 4)
)
def test_release_hessian_matches_differences_of_the_jacobian(theta0, switches, tau, t_final):
    second = hill_arc.hill_release_hessian([theta0], [switches], V0, tau, t_final, ORBIT.omega)
    first = hill_arc.hill_release_sensitivity([theta0], [switches], V0, tau, t_final, ORBIT.omega)
    # The same steps as the first-order integration: the same state, the Jacobian but for rounding.
    np.testing.assert_array_equal(second.release_state, first.release_state)
    np.testing.assert_allclose(
        second.jacobian, first.jacobian, rtol=0, atol=1e-10 * np.abs(first.jacobian).max()
    )
    want = jacobian_differences(theta0, switches, tau, t_final)
    got = second.hessian[0]
    np.testing.assert_array_equal(got, np.swapaxes(got, 1, 2))
    for r in range(4):
        error = np.abs(got[r] - want[r]).max() / np.abs(want[r]).max()
        assert error <= RELATIVE_TOLERANCE, (r, error)


def second_differences(values_of, z, h):
    """4-point second differences of values_of (rows of z -> (m, ...)), (n, n, ...).

    At steps h and h/2, Richardson-extrapolated.
    """
    n = z.size
    estimates = []
    for scale in (1.0, 0.5):
        step = scale * h
        points = []
        for i in range(n):
            for j in range(n):
                ei, ej = np.eye(n)[i] * step[i], np.eye(n)[j] * step[j]
                points += [z + ei + ej, z + ei - ej, z - ei + ej, z - ei - ej]
        v = values_of(np.array(points))
        v = v.reshape((n, n, 4) + v.shape[1:])
        d = v[:, :, 0] - v[:, :, 1] - v[:, :, 2] + v[:, :, 3]
        estimates.append(d / (4.0 * np.outer(step, step)).reshape((n, n) + (1,) * (d.ndim - 2)))
    return (4.0 * estimates[1] - estimates[0]) / 3.0


@pytest.mark.parametrize("theta0, switches, tau, t_final", PLANS[:3])
def test_release_hessian_matches_second_differences_of_plain_flights(
    theta0, switches, tau, t_final
):
    """Against the plain integration alone (no variational equations)."""
    want = second_differences(
        lambda zs: hill_arc.hill_release_states(
            zs[:, 0], zs[:, 1:], V0, tau, t_final, ORBIT.omega
        ),
        np.r_[theta0, switches],
        np.r_[1e-4, np.full(len(switches), 0.01)],  # rad, s
    )
    # The extrapolated differences converge to the exact Hessian as the steps shrink (1e-3 rad:
    # 3e-2; 1e-4 rad: up to 8e-6) until the flights' rounding over h^2 takes over (3e-5 rad: up
    # to 5e-5 on the second plan, 8e-8 on the third).
    got = hill_arc.hill_release_hessian([theta0], [switches], V0, tau, t_final, ORBIT.omega)
    got = got.hessian[0]
    for r in range(4):
        error = np.abs(got[r] - want[:, :, r]).max() / np.abs(want[:, :, r]).max()
        assert error <= 5e-5, (r, error)


EXTREME_TOLERANCE = 5e-4
"""The per-arc extremes' Hessians against differences of their exact gradients (relative to the
largest entry of the arc's): those gradients carry the root searches' and the step sequence's
noise, which on some arcs the differences never get below over four decades of steps (test
plan 2's middle arcs: 1.1e-4 to 3.4e-4 at 1e-3 to 1e-6 rad, while its other arcs agree to 1e-9,
and most random plans' to 1e-8); a wrong term of G_zz - G_tz G_tz^T / G_tt is off by O(1)."""
STEP_SIZES = ((1e-3, 0.1), (1e-4, 1e-2), (1e-5, 1e-3), (1e-6, 1e-4))
"""(rad, s) pairs of the differences: the best agreement counts (see the energy test below)."""


@pytest.mark.parametrize(
    "theta0, switches, tau, t_final", PLANS + [NEAR_PASS] + random_plans(7, 4)
)
def test_metrics_hessians_match_differences_of_the_exact_gradients(theta0, switches, tau, t_final):
    """hill_plan_metrics_hessian against the first-order kernel.

    Its metrics and gradients are the first-order kernel's; the Hessians of every metric the side
    conditions limit match central differences of its exact gradient
    (hill_plan_metrics_gradient), extrapolated, at the best of STEP_SIZES.
    """
    m1, g1 = hill_arc.hill_plan_metrics_gradient([theta0], [switches], V0, tau, t_final, ORBIT)
    m2, g2, h2 = hill_arc.hill_plan_metrics_hessian([theta0], [switches], V0, tau, t_final, ORBIT)
    for f in dataclasses.fields(m1):
        np.testing.assert_array_equal(getattr(m2, f.name), getattr(m1, f.name), err_msg=f.name)
    for f in dataclasses.fields(g1):
        want = getattr(g1, f.name)
        np.testing.assert_allclose(
            getattr(g2, f.name), want, rtol=0, atol=1e-9 * np.abs(want).max(), err_msg=f.name
        )
    z = np.r_[theta0, switches]
    n = z.size
    best = {}
    for theta_step, time_step in STEP_SIZES:
        estimates = []
        for scale in (1.0, 0.5):
            steps = scale * np.r_[theta_step, np.full(n - 1, time_step)]
            shifted = np.vstack([z + np.diag(steps), z - np.diag(steps)])
            _, g = hill_arc.hill_plan_metrics_gradient(
                shifted[:, 0], shifted[:, 1:], V0, tau, t_final, ORBIT
            )
            estimates.append(
                {
                    f.name: np.moveaxis(
                        (getattr(g, f.name)[:n] - getattr(g, f.name)[n:])
                        / (2.0 * steps.reshape((n,) + (1,) * (getattr(g, f.name).ndim - 1))),
                        0,
                        -1,
                    )
                    for f in dataclasses.fields(g)
                }
            )
        for f in dataclasses.fields(h2):
            want = (4.0 * estimates[1][f.name] - estimates[0][f.name]) / 3.0
            got = getattr(h2, f.name)[0]
            per_arc = f.name.startswith("arc_")
            scale = (
                np.abs(want).max(axis=(-1, -2), keepdims=True) if per_arc else np.abs(want).max()
            )
            error = np.abs(got - want) / np.maximum(scale, 1e-300)
            # Per arc (each arc's extreme has its own size); a free arc's reel-in peak is -inf,
            # with zero derivatives.
            error = error.max(axis=(-1, -2)) if per_arc else np.array([error.max()])
            best[f.name] = np.minimum(best.get(f.name, np.inf), error)
    for name, error in best.items():
        tolerance = EXTREME_TOLERANCE if name.startswith("arc_") else RELATIVE_TOLERANCE
        assert error.max() <= tolerance, (name, error)
    # Symmetric by construction.
    for f in dataclasses.fields(h2):
        x = getattr(h2, f.name)
        np.testing.assert_array_equal(x, np.swapaxes(x, -1, -2))


def test_delta_e_hessian_is_that_of_eq_25():
    """Eq. 25 is quadratic: its gradient changes by exactly H dx over any step."""
    rng = np.random.default_rng(3)
    x = rng.normal(size=4) * [1e4, 1e4, 10.0, 10.0]
    dx = rng.normal(size=4) * [1e3, 1e3, 1.0, 1.0]
    h = delta_e_hessian(ORBIT)
    np.testing.assert_allclose(
        delta_e_gradient(x + dx, ORBIT) - delta_e_gradient(x, ORBIT), h @ dx, rtol=1e-9
    )
    second = delta_e(x + dx, ORBIT) - delta_e(x, ORBIT) - delta_e_gradient(x, ORBIT) @ dx
    np.testing.assert_allclose(second, 0.5 * dx @ h @ dx, rtol=1e-6)


@pytest.mark.parametrize("theta0, switches, tau, t_final", PLANS[:3] + [NEAR_PASS])
def test_energy_hessian_matches_differences_of_the_exact_gradient(theta0, switches, tau, t_final):
    """PlanModel.energy_hessian (z in fractions of T_f), one plan per call.

    Against extrapolated central differences of PlanModel.energy_gradient (the first-order
    variational equations).
    """
    model = PlanModel(
        LoftingProblem(
            v0=V0, tau_max=tau, t_final=t_final, model="hill", tension_arcs=len(switches) // 2
        )
    )
    z = np.r_[theta0, np.array(switches) / t_final]
    n = z.size
    count = model.nfev
    value, grad, hess = model.energy_hessian(z[None])
    assert model.nfev == count + 1
    errors = []
    # The gradient carries the integration's rounding (its step sequence moves with z), which
    # over 2h dominates at short steps on some plans (the first: 8.5e-6 at 1e-3 rad / 0.1 s,
    # 1.1e-4 at 1e-4 rad / 0.01 s) while truncation dominates at long steps on others (the third:
    # 0.24 at 1e-3 rad, 2.6e-9 at 1e-5 rad): the best of three step sizes must agree.
    for theta_step, time_step in ((1e-3, 0.1), (1e-4, 1e-2), (1e-5, 1e-3)):
        estimates = []
        for scale in (1.0, 0.5):
            steps = scale * np.r_[theta_step, np.full(n - 1, time_step / t_final)]
            grads = model.energy_gradient(np.vstack([z + np.diag(steps), z - np.diag(steps)]))[1]
            estimates.append((grads[:n] - grads[n:]) / (2.0 * steps[:, None]))
        ref = (4.0 * estimates[1] - estimates[0]) / 3.0
        errors.append(np.abs(hess[0] - ref).max() / np.abs(ref).max())
    assert min(errors) <= RELATIVE_TOLERANCE, errors
    exact_value, exact_grad = model.energy_gradient(z[None])
    np.testing.assert_allclose(
        grad[0], exact_grad[0], rtol=0, atol=1e-9 * np.abs(exact_grad).max()
    )
    np.testing.assert_array_equal(value, exact_value)
    # The Newton solver takes them as they are: sign * (value, gradient, Hessian), one plan.
    f, g, h, _ = stencil_derivatives(model, -1.0, z[None])
    np.testing.assert_array_equal(h[0], -hess[0])


def test_newton_with_exact_hessians_ends_at_a_verified_hill_optimum():
    """From a perturbed start Newton ends where the gradient is ~0 and no plan nearby is higher."""
    problem = LoftingProblem(v0=V0, tau_max=2.0, t_final=3600.0, model="hill")
    model = PlanModel(problem)
    start = np.array([[-1.9, 0.52]])
    (result,) = _newton(model, 1.0, start)
    assert result.success, result.message
    value, grad, hess = model.energy_hessian(result.z[None])
    assert np.abs(grad[0]).max() <= 1e-6 * abs(value[0])
    assert np.linalg.eigvalsh(hess[0]).max() < 0.0
    rng = np.random.default_rng(5)
    nearby = result.z + rng.normal(size=(400, 2)) * [1e-3, 1e-4]
    assert model.energy_gain(nearby).max() <= value[0] * (1.0 + 1e-12)


def test_confirm_corners_keeps_a_kink_and_turns_a_slope_into_a_stall():
    """Under exact Hessians a large-gradient stop is a corner only if its neighbours are lower.

    Delta E = -|theta0 - 0.3| - |u - 0.5| (J/kg, scaled): the kink's 2n stencil neighbours are all
    lower, so it stays a corner maximum; a point on the slope has a higher neighbour: a stall.
    """
    from tether_planner.optimize.local import _confirm_corners
    from tether_planner.optimize.step_kernels import CORNER, STALLED

    class Kink:
        def energy_gain(self, z):
            z = np.atleast_2d(z)
            return -1e6 * (np.abs(z[:, 0] - 0.3) + np.abs(z[:, 1] - 0.5))

    z = np.array([[0.3, 0.5], [0.3, 0.6]])
    model = Kink()
    f0 = model.energy_gain(z)
    corner = np.ones(2, dtype=bool)
    outcome = np.full(2, CORNER, dtype=np.int64)
    _confirm_corners(model, 1.0, z, f0, np.ones(2), corner, outcome)
    assert corner.tolist() == [True, False]
    assert outcome.tolist() == [CORNER, STALLED]
