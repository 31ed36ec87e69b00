"""The optimizer against independent checks.

Perturbations, Hessians, Eq. 29, side conditions, ranges.

Every reference here is computed independently of the optimizer: Delta E comes
from the public ``evaluate`` (or the batched ``plan_metrics``), Hessians and
gradients from our own Richardson-extrapolated central differences in physical
units (rad, s), tether length and reel speed from densely sampled trajectories.
"""

import functools
import itertools
import math

import numpy as np
import pytest
from scipy.optimize import brentq

from tether_planner.evaluation import evaluate
from tether_planner.optimize.model import PlanModel
from tether_planner.optimizer import near_pass_distance, plan
from tether_planner.orbit import ReferenceOrbit
from tether_planner.problem import LoftingProblem, Plan, SideConditions
from tether_planner.trajectory import arc_schedule, cable_rate, sample_states, separation

OMEGA = ReferenceOrbit.from_period(5400.0).omega
ROUNDING = 1e-12
"""Relative allowance for rounding in Delta E (the analytic arcs are accurate to ~1e-14)."""


@functools.lru_cache(maxsize=None)
def solve(v0, tau, t_final, objective="loft", **side):
    """The plan of the paper's problem (no keep-out sphere unless asked) under these conditions."""
    side.setdefault("keep_out_radius", 0.0)
    return plan(
        LoftingProblem(
            v0=v0, tau_max=tau, t_final=t_final, objective=objective, side=SideConditions(**side)
        )
    )


def delta_e_at(sol, params):
    """Delta E (J/kg) of the plan [theta0 (rad), t_1 (s), ...] in the paper's model (evaluate)."""
    e = sol.evaluation
    problem = LoftingProblem(v0=e.v0, tau_max=e.tau_max, t_final=e.t_final)
    return evaluate(Plan(params[0], params[1:]), problem).delta_e


def optimum_params(sol):
    return np.r_[sol.evaluation.theta0, sol.evaluation.switch_times]


def steps(sol):
    """Independent perturbation sizes.

    1 mrad in theta0, 1 % of the time under tension in each t_i.
    """
    return np.r_[
        1e-3, np.full(len(sol.evaluation.switch_times), 1e-2 * sol.evaluation.time_under_tension)
    ]


def fd_steps(sol):
    """Difference steps, a tenth of the perturbations.

    Near the perishuttle pass Delta E's curvature changes within a second of T_sw, so larger steps
    bias the cross derivative.
    """
    return 0.1 * steps(sol)


def central_hessian(f, x, h):
    n = x.size
    hess = np.empty((n, n))
    eye = np.diag(h)
    f0 = f(x)
    for i in range(n):
        hess[i, i] = (f(x + eye[i]) - 2 * f0 + f(x - eye[i])) / h[i] ** 2
        for j in range(i + 1, n):
            hess[i, j] = hess[j, i] = (
                f(x + eye[i] + eye[j])
                - f(x + eye[i] - eye[j])
                - f(x - eye[i] + eye[j])
                + f(x - eye[i] - eye[j])
            ) / (4 * h[i] * h[j])
    return hess


def richardson_hessian(f, x, h):
    """Central-difference Hessian at steps h and h/2, Richardson-extrapolated (error O(h^4))."""
    return (4.0 * central_hessian(f, x, 0.5 * h) - central_hessian(f, x, h)) / 3.0


def richardson_gradient(f, x, h):
    def central(step):
        return np.array([(f(x + e) - f(x - e)) / (2 * e[i]) for i, e in enumerate(np.diag(step))])

    return (4.0 * central(0.5 * h) - central(h)) / 3.0


OPTIMA = [
    (10.0, 2.0, 900.0, "loft"),
    (10.0, 2.0, 3600.0, "loft"),
    (10.0, 5.0, 5400.0, "loft"),
    (10.0, 2.0, 3600.0, "deorbit"),
    (10.0, 10.0, 2700.0, "deorbit"),
]
"""Smooth optima. The gravity-free limit (v0 = 1, tau = 20, T_f = 60 s) is not among them:
there the payload is released as it reaches the orbiter, where the tension direction flips
and Delta E has a ridge, so Hessian checks do not apply (see the Eq. 29 test)."""


@pytest.mark.parametrize(
    "case", OPTIMA, ids=lambda c: f"v0={c[0]:g}-tau={c[1]:g}-Tf={c[2]:g}-{c[3]}"
)
def test_no_small_perturbation_improves_the_optimum(case):
    sol = solve(*case)
    assert sol.status == "OK", sol.message
    sign = 1.0 if case[3] == "loft" else -1.0
    x, h = optimum_params(sol), steps(sol)
    best = sign * delta_e_at(sol, x)
    directions = [np.eye(x.size)[i] * s for i in range(x.size) for s in (1, -1)]
    directions += [np.array(d) for d in itertools.product((1, -1), repeat=x.size)]
    for d in directions:
        value = sign * delta_e_at(sol, x + d * h)
        assert value <= best + ROUNDING * abs(best), f"direction {d}: {value - best:+.3e} J/kg"


@pytest.mark.parametrize(
    "case",
    [c for c in OPTIMA if c[3] == "loft"],
    ids=lambda c: f"v0={c[0]:g}-tau={c[1]:g}-Tf={c[2]:g}",
)
def test_reported_hessian_matches_an_independent_richardson_hessian(case):
    sol = solve(*case)
    x = optimum_params(sol)
    hess = richardson_hessian(functools.partial(delta_e_at, sol), x, fd_steps(sol))
    ours = np.linalg.eigvalsh(hess)
    reported = np.sort(sol.hessian_eigenvalues)
    assert np.all(ours < 0) and np.all(reported < 0)
    # Eigenvalues differ by orders of magnitude (rad vs s units): compare each relatively; the
    # optimizer's own stencil is coarser than ours, hence 5 %.
    np.testing.assert_allclose(reported, ours, rtol=5e-2)
    assert sol.local_optimum


@pytest.mark.parametrize(
    "case",
    [c for c in OPTIMA if c[3] == "deorbit"],
    ids=lambda c: f"v0={c[0]:g}-tau={c[1]:g}-Tf={c[2]:g}",
)
def test_deorbit_optimum_is_an_independently_verified_local_minimum(case):
    sol = solve(*case)
    hess = richardson_hessian(
        functools.partial(delta_e_at, sol), optimum_params(sol), fd_steps(sol)
    )
    assert np.all(np.linalg.eigvalsh(hess) > 0)
    assert sol.local_optimum


def test_deorbit_reported_eigenvalues_are_those_of_delta_e():
    sol = solve(10.0, 2.0, 3600.0, "deorbit")
    hess = richardson_hessian(
        functools.partial(delta_e_at, sol), optimum_params(sol), fd_steps(sol)
    )
    np.testing.assert_allclose(
        np.sort(sol.hessian_eigenvalues), np.linalg.eigvalsh(hess), rtol=5e-2
    )


@pytest.mark.parametrize(
    "case", OPTIMA, ids=lambda c: f"v0={c[0]:g}-tau={c[1]:g}-Tf={c[2]:g}-{c[3]}"
)
def test_result_is_stationary_by_an_independent_newton_step(case):
    """Our Newton step -H^-1 g to the stationary point is below 1e-5 rad and 1e-6 T_f.

    It would gain less than 1e-10 of Delta E; the reported gradient norm is below 1e-6 |Delta E|
    per rad or s.
    """
    sol = solve(*case)
    e = sol.evaluation
    f, x = functools.partial(delta_e_at, sol), optimum_params(sol)
    grad = richardson_gradient(f, x, fd_steps(sol))
    hess = richardson_hessian(f, x, fd_steps(sol))
    step = -np.linalg.solve(hess, grad)
    assert abs(step[0]) <= 1e-5 and np.all(np.abs(step[1:]) <= 1e-6 * e.t_final), step
    assert abs(0.5 * grad @ step) <= 1e-10 * abs(e.delta_e)
    assert sol.gradient_norm <= 1e-6 * abs(e.delta_e)


def test_short_stiff_limit_matches_the_gravity_free_eq_29():
    """T_f = 60 s, tau = 20 m/s^2, v0 = 1 m/s: Omega T_f = 0.07, so gravity barely acts.

    Tolerance: the neglected terms (Coriolis, gravity gradient) change the along-track
    motion at second order in Omega T_f, so T_f - T_sw moves by at most
    (Omega T_f)^2 (T_f - T_sw); theta0 absorbs the frame rotation at first order, so
    |theta0| <= 2 Omega T_f.
    """
    v0, tau, t_f = 1.0, 20.0, 60.0
    sol = solve(v0, tau, t_f)
    t_under = math.sqrt(2 * v0 * t_f / tau)
    t_sw = t_f - t_under  # Eq. 29
    assert sol.status == "OK" and len(sol.evaluation.switch_times) == 1
    assert sol.evaluation.switch_times[0] == pytest.approx(t_sw, abs=(OMEGA * t_f) ** 2 * t_under)
    # Released at the orbiter, Delta E is not smooth: the planner must
    # not claim a Hessian verification.
    assert not sol.local_optimum and "passes" in sol.message
    assert abs(sol.evaluation.theta0) <= 2 * OMEGA * t_f
    # The payload is released as it comes back through the orbiter (r = 0 in Eq. 28).
    assert sol.evaluation.release_separation <= (OMEGA * t_f) * v0 * t_f


def sampled_extremes(ev, samples=20001):
    """Max separation (m), max reel-in speed (m/s), min separation under tension (m), sampled."""
    times = np.linspace(0.0, ev.t_final, samples)
    states = sample_states(ev.plan, ev.problem, times)
    tension = np.zeros(times.size, dtype=bool)
    for arc in arc_schedule(ev.switch_times, ev.t_final):
        if arc.tension:
            tension |= (times >= arc.t_start) & (times <= arc.t_end)
    r = separation(states)
    return r.max(), max(0.0, float((-cable_rate(states[tension])).max())), r[tension].min()


SIDE_CASES = [
    (900.0, {"zero_release_cable_rate": True}),
    (900.0, {"release_tangent": True}),
    (5400.0, {"zero_release_cable_rate": True}),
    (3600.0, {"min_release_separation": 40000.0}),
    (3600.0, {"max_tether_length": 80000.0}),
    (3600.0, {"max_reel_speed": 400.0}),
    (3600.0, {"min_tension_separation": 5000.0}),
]


@pytest.mark.parametrize("t_final, side", SIDE_CASES, ids=lambda v: str(v))
def test_side_conditions_hold_at_the_result(t_final, side):
    sol = solve(10.0, 2.0, t_final, **side)
    assert sol.status == "OK" and sol.feasible, sol.message
    ev = sol.evaluation
    # Flown as the winch flies it: a plan may reel at max_reel_speed (ev.problem.reel_cap).
    again = evaluate(ev.plan, ev.problem)
    rho, eta, rho_dot, eta_dot = again.release_state
    r_max, reel_max, r_min_tension = sampled_extremes(again)
    slack = 1e-6  # the optimizer's constraint tolerance, relative to each limit (m or m/s scale 1)
    checks = {
        "zero_release_cable_rate": lambda v: (
            abs((rho * rho_dot + eta * eta_dot) / math.hypot(rho, eta)) <= slack
        ),
        "release_tangent": lambda v: abs(rho_dot) <= slack,
        "min_release_separation": lambda v: math.hypot(rho, eta) >= v * (1 - slack),
        "max_tether_length": lambda v: r_max <= v * (1 + slack),
        "max_reel_speed": lambda v: reel_max <= v * (1 + slack),
        "min_tension_separation": lambda v: r_min_tension >= v * (1 - slack),
    }
    for name, value in side.items():
        assert checks[name](value), (name, value, again)
    free = solve(10.0, 2.0, t_final)
    assert ev.delta_e <= free.evaluation.delta_e * (1 + ROUNDING)


def _tangent_witness():
    """A single-arc plan with rho_dot(T_f) = 0 found by a grid search.

    theta0 = 98.5 deg, T_sw root near 5230 s.
    """
    theta0, problem = math.radians(98.5), LoftingProblem(v0=10.0, tau_max=2.0, t_final=5400.0)

    def rho_dot(t):
        return evaluate(Plan(theta0, [t]), problem).release_state[2]

    return evaluate(Plan(theta0, [brentq(rho_dot, 5225.0, 5235.0, xtol=1e-9)]), problem)


PROBLEM_1H = LoftingProblem(v0=10.0, tau_max=2.0, t_final=3600.0)
WITNESSES = [
    # (T_f, side, feasible witness plan found by a 721 x 1000 grid search over (theta0, T_sw))
    pytest.param(
        3600.0,
        {"max_tether_length": 80000.0},
        lambda: evaluate(Plan(math.radians(141.0), [3291.5935]), PROBLEM_1H),
        id="tether80km",
    ),
    pytest.param(
        3600.0,
        {"max_reel_speed": 400.0},
        lambda: evaluate(Plan(math.radians(-114.0), [3307.8065]), PROBLEM_1H),
        id="reel400",
    ),
    pytest.param(5400.0, {"release_tangent": True}, _tangent_witness, id="tangent90min"),
]


@pytest.mark.parametrize("t_final, side, witness", WITNESSES)
def test_constrained_plan_is_no_worse_than_a_feasible_grid_witness(t_final, side, witness):
    ref = witness()
    r_max, reel_max, _ = sampled_extremes(ref)
    assert r_max <= side.get("max_tether_length", math.inf) and reel_max <= side.get(
        "max_reel_speed", math.inf
    )
    assert abs(ref.release_state[2]) <= 1e-6 or not side.get("release_tangent")
    sol = solve(10.0, 2.0, t_final, **side)
    assert sol.evaluation.delta_e >= ref.delta_e * (1 - 1e-6)


def test_infeasible_request_is_flagged_not_raised():
    """A 1000 km release separation cannot be reached in 15 min at 10 m/s plus 2 m/s^2 reel-in."""
    sol = solve(10.0, 2.0, 900.0, min_release_separation=1.0e6)
    assert not sol.feasible and sol.status == "INFEASIBLE"
    assert sol.violated == ("min_release_separation",)
    # The miss in metres (from the returned plan's own release separation) and the limit.
    miss = 1.0e6 - sol.evaluation.release_separation
    assert f"min_release_separation violated by {miss:.3g} m" in sol.message, sol.message
    assert f"of its limit {1.0e6:.4g} m" in sol.message, sol.message
    assert sol.to_json_dict()["feasible"] is False


def test_an_infeasible_request_returns_the_plan_that_comes_closest():
    """1000 km release separation in 60 min, one arc: out of reach, the plan reaches farthest.

    The unconstrained optimum releases at 22 km; among the plans the search found, the one
    reported comes closest to the limit, so its miss says what the limit would have to be. Checked
    against a dense grid of single-arc plans: none gets more than 2 % farther.
    """
    sol = solve(10.0, 2.0, 3600.0, min_release_separation=1.0e6)
    free = solve(10.0, 2.0, 3600.0)
    assert sol.status == "INFEASIBLE" and sol.violated == ("min_release_separation",)
    assert sol.evaluation.release_separation > 5.0 * free.evaluation.release_separation
    problem = LoftingProblem(v0=10.0, tau_max=2.0, t_final=3600.0)
    model = PlanModel(problem)
    theta0, t1 = np.meshgrid(np.linspace(-np.pi, np.pi, 181), np.linspace(0.005, 0.995, 199))
    grid = model.metrics(np.column_stack([theta0.ravel(), t1.ravel()]), need_all=False)
    assert grid.release_separation.max() <= 1.02 * sol.evaluation.release_separation


GRID = list(itertools.product((300.0, 3600.0, 7200.0), (0.5, 3.0, 20.0), (1.0, 7.0, 50.0)))
"""T_f 5-120 min, tau_max 0.5-20 m/s^2, v0 1-50 m/s: the stated ranges' corners and midpoints."""


@pytest.mark.parametrize("t_final, tau, v0", GRID, ids=lambda v: f"{v:g}")
def test_converges_to_a_verified_local_maximum_over_the_stated_ranges(t_final, tau, v0):
    """Converged everywhere; verified by the Hessian unless the optimum is the gravity-free corner.

    For short T_f with a slow ejection the optimum releases the payload as it reaches
    the orbiter (Eq. 28-29), where Delta E has a ridge or a corner: the plan must then
    say so, verified only when every stencil neighbour is lower (a corner), and the
    optimizer may stop on a ridge short
    of its top (v0 = 1, tau = 20, T_f = 300 s stops 0.2 % below a point Newton reaches
    in 60 more iterations), so the perturbation check applies to verified plans only.
    """
    sol = solve(v0, tau, t_final)
    assert sol.status == "OK" and sol.success, sol.message
    at_orbiter = sol.evaluation.min_separation_under_tension < near_pass_distance(
        sol.evaluation.max_tether_length
    )
    if at_orbiter:
        # Either verified as a corner by its stencil neighbours, or honestly not verified.
        assert "passes" in sol.message and (sol.local_optimum == ("corner" in sol.message)), (
            sol.message
        )
        if not sol.local_optimum:
            return
    else:
        assert sol.local_optimum, sol.message
    x, h = optimum_params(sol), steps(sol)
    best = delta_e_at(sol, x)
    for i, s in itertools.product(range(x.size), (1, -1)):
        assert delta_e_at(sol, x + s * h * np.eye(x.size)[i]) <= best + ROUNDING * abs(best)


# State evaluations at the time of writing, with a 30 % allowance (scipy-style pins):
# exceeding them is a performance regression to look at, not noise.
NFEV_LIMITS = [
    ((10.0, 2.0, 3600.0, "loft"), 750),
    ((10.0, 2.0, 900.0, "loft"), 1250),
    ((10.0, 2.0, 3600.0, "deorbit"), 720),
    ((1.0, 20.0, 60.0, "loft"), 11400),
]


@pytest.mark.parametrize("case, limit", NFEV_LIMITS, ids=lambda v: str(v))
def test_evaluation_counts_are_pinned(case, limit):
    sol = solve(*case)
    assert 0 < sol.nfev <= limit
    assert 0 < sol.nit <= 60


class _Quadratic:
    """A PlanModel stand-in: a known cubic-plus-quadratic function of z, evaluated in batches."""

    exact_gradient = False

    def __init__(self, n, seed=3):
        rng = np.random.default_rng(seed)
        a = rng.normal(size=(n, n))
        self.hess = a + a.T
        self.cubic = rng.normal(size=n)

    def energy_gain(self, z):
        z = np.atleast_2d(z)
        return 0.5 * np.einsum("ki,ij,kj->k", z, self.hess, z) + (z**3) @ self.cubic

    def exact(self, z):
        return self.hess @ z + 3.0 * self.cubic * z**2, self.hess + np.diag(6.0 * self.cubic * z)


@pytest.mark.parametrize("n", [2, 4, 10])
def test_hessian_stencil_matches_the_exact_derivatives(n):
    """The two-corner Hessian stencil (1 + 2n + n(n - 1) plans) against a cubic's derivatives."""
    from tether_planner.optimize.local import _hessian_pattern, stencil_derivatives

    model = _Quadratic(n)
    z = np.linspace(0.2, 0.8, n)
    f, grad, hess, _ = stencil_derivatives(model, 1.0, z[None])
    g_exact, h_exact = model.exact(z)
    assert _hessian_pattern(n)[0].shape[0] == 1 + 2 * n + n * (n - 1)
    assert f[0] == pytest.approx(model.energy_gain(z)[0], rel=1e-15)
    # Steps 1e-4 (theta0) and 1e-5: truncation O(h^2) of a cubic, rounding ~1e-16 / h^2.
    np.testing.assert_allclose(grad[0], g_exact, rtol=0, atol=1e-7)
    np.testing.assert_allclose(hess[0], h_exact, rtol=0, atol=1e-4 * np.abs(h_exact).max())


class _Wave:
    """A PlanModel stand-in whose curvature varies on the scale of the difference steps.

    F(z) = cos(k . z) + sum sin(k_i z_i), k h = 0.01 in every direction, as where a pass near the
    orbiter makes Delta E vary on that scale: the h^2 error of central differences is then 1e-5
    of the curvature.
    """

    exact_gradient = False
    extrapolated = True

    def __init__(self, n):
        from tether_planner.optimize.local import _unit_steps

        self.k = 0.01 / _unit_steps(n)

    def metrics(self, z, need_all):
        from types import SimpleNamespace

        phase = np.atleast_2d(z) * self.k
        return SimpleNamespace(delta_e=np.cos(phase.sum(axis=1)) + np.sin(phase).sum(axis=1))

    def exact(self, z):
        phase = z * self.k
        s, c = np.sin(phase.sum()), np.cos(phase.sum())
        grad = -s * self.k + np.cos(phase) * self.k
        hess = -c * np.outer(self.k, self.k) - np.diag(np.sin(phase) * self.k**2)
        return grad, hess


@pytest.mark.parametrize("n", [2, 4])
def test_sqp_derivatives_cancel_the_h2_error_of_central_differences(n):
    """The SQP's finite-difference derivatives, Richardson-extrapolated from steps h and h/2.

    Against the exact derivatives of :class:`_Wave`: within 1e-8 of the largest curvature, where
    one stencil of steps h is 1e-5 off (checked too, so the comparison can tell them apart).
    """
    from tether_planner.optimize.local import _constraint_derivatives, _value_stencil_derivatives

    model = _Wave(n)
    z = np.linspace(0.3, 0.7, n) * 1e-3
    f, g, hess, *_ = _constraint_derivatives(model, 1.0, z, ())
    g_exact, h_exact = model.exact(z)
    scale = np.abs(h_exact).max()
    assert f == pytest.approx(model.metrics(z, False).delta_e[0], rel=1e-15)
    np.testing.assert_allclose(hess, h_exact, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(g, g_exact, rtol=0, atol=1e-8 * np.abs(g_exact).max())
    _, _, single = _value_stencil_derivatives(model, 1.0, z, (), 1.0)
    assert np.abs(single[0] - h_exact).max() > 1e-6 * scale


def test_runs_from_starts_keep_the_best_run_and_stop_when_spent():
    """``local.runs_from_starts``: one SLSQP run per start, the best kept; ``spent`` ends them.

    Paper model, tau 5 / 60 min / 20 km, 2 arcs, the three best screened starts. The reference is
    each start's own SLSQP run: the result is the best of them (a feasible plan inside the tether
    limit by the dense samples of ``sample_states``), and with a budget spent from the start only
    the first start runs.
    """
    from tether_planner.optimize.local import _slsqp, feasible, runs_from_starts
    from tether_planner.optimize.model import side_conditions
    from tether_planner.optimize.starts import screened_starts

    problem = LoftingProblem(
        v0=10.0,
        tau_max=5.0,
        t_final=3600.0,
        tension_arcs=2,
        side=SideConditions(max_tether_length=2.0e4),
    )
    model = PlanModel(problem)
    starts = screened_starts(problem, model, 2, count=3)
    singles = [_slsqp(PlanModel(problem), 1.0, z, side_conditions(problem, 2)) for z in starts]
    best = runs_from_starts(model, problem, starts)
    assert feasible(best)
    assert best.value == max(r.value for r in singles if feasible(r))
    first = runs_from_starts(PlanModel(problem), problem, starts, spent=lambda: True)
    assert first.value == singles[0].value
    z = best.z
    plan_ = Plan(float(z[0]), tuple(float(u) * problem.t_final for u in z[1:]))
    r = separation(sample_states(plan_, problem, np.linspace(0.0, problem.t_final, 20001)))
    assert r.max() <= 2.0e4 * (1 + 1e-6)


# Starts of SQP runs captured from `auto` (paper model, v0 10 m/s, default 100-m keep-out, no
# tether limit, 4 tension arcs): z = theta0 (rad), then the 7 switching times as fractions of T_f.
KEEP_OUT_SQP_STARTS = {
    # auto's plan, not at a KKT point: a pass on the keep-out sphere on the second tension arc
    "tau 10 / 30 min": (
        10.0,
        1800.0,
        [-1.6537526765163835, 0.3880226972964625, 0.39901072531615034, 0.4148900898857057,
         0.41897758529998563, 0.501655388455132, 0.5648704849209152, 0.7972794788707331],
    ),
    "tau 5 / 30 min": (
        5.0,
        1800.0,
        [-7.9776595024229, 0.37052340842134696, 0.3873839215340893, 0.4035110909819489,
         0.4109180069563501, 0.4802523141096288, 0.5612673987366121, 0.7763276264622386],
    ),
}  # fmt: skip


@pytest.mark.parametrize(
    "tau, t_final, z0", KEEP_OUT_SQP_STARTS.values(), ids=list(KEEP_OUT_SQP_STARTS)
)
def test_sqp_on_the_keep_out_sphere_ends_inside_it_at_a_kkt_point(tau, t_final, z0):
    """The SQP from starts on the keep-out sphere ends above them, feasible, at a KKT point.

    A pass at the sphere curves Delta E and the distance on the scale of the default
    finite-difference steps. The sphere's multiplier is >= 0; checked independently, no small
    random perturbation that keeps out of the sphere (``plan_metrics``, the plan flown densely)
    gains.
    """
    from tether_planner.evaluation import plan_metrics
    from tether_planner.optimize.local import KKT_GRADIENT_TOLERANCE, _sqp, feasible
    from tether_planner.optimize.model import side_conditions

    problem = LoftingProblem(v0=10.0, tau_max=tau, t_final=t_final, tension_arcs=4)
    model = PlanModel(problem)
    z0 = np.array(z0)
    result = _sqp(model, problem.sign, z0, side_conditions(problem, 4))
    assert feasible(result) and result.value > model.energy_gain(z0[None])[0]
    assert np.linalg.norm(result.grad) <= KKT_GRADIENT_TOLERANCE * (abs(result.value) + 1.0)
    sphere = {k: mu for k, mu in result.multipliers.items() if k.startswith("keep_out_radius")}
    assert sphere and all(mu >= 0.0 for mu in sphere.values())

    rng = np.random.default_rng(5)
    steps = rng.normal(size=(4000, z0.size)) * np.logspace(-7, -5, 4000)[:, None]
    trial = result.z + steps
    m = plan_metrics(trial[:, 0], trial[:, 1:] * t_final, 10.0, tau, t_final, problem.orbit)
    kept_out = m.min_separation_after_exit >= problem.side.keep_out_radius
    assert kept_out.sum() > 100
    assert m.delta_e[kept_out].max() <= result.value * (1.0 + 1e-9)
