"""Exact gradients of Hill-model plan metrics (hill_arc.hill_plan_metrics_gradient).

Every gradient is checked against central differences of ``hill_plan_metrics`` (the plain
integration, no variational equations: an independent path), on non-optimal plans chosen so
that the per-arc extremes lie inside arcs and at their ends, on free and tension arcs, on the
first arc from ejection, and on a tension arc passing a few hundred metres from the orbiter.
"""

import dataclasses
import math

import numpy as np
import pytest

from tether_planner import hill_arc
from tether_planner.metrics import PlanMetricsGradient
from tether_planner.optimize.decision import to_z
from tether_planner.optimize.model import PlanModel, side_conditions
from tether_planner.orbit import ReferenceOrbit
from tether_planner.problem import LoftingProblem, SideConditions
from tether_planner.trajectory import cable_rate, separation

ORBIT = ReferenceOrbit.from_period(5400.0)
V0 = 10.0
STEP_THETA = 1e-6
STEP_TIME = 1e-3
"""Central-difference steps (rad, s): truncation (h^2 times the third derivative) and the
integration's rounding (~1e-13 relative, over 2h) keep the differences within about 2e-7 of the
largest gradient entry on these plans."""
RELATIVE_TOLERANCE = 1e-5
"""Each gradient entry against central differences, relative to the largest entry of its
quantity (per arc for the per-arc extremes): fifty times the differences' own error, and far
below what a missing term costs (dropping the motion of an end extreme, grad g . f of Eq. G2,
the transition matrix on either kind of arc or a term of Eq. G4 each fails most of these tests
by orders of magnitude)."""

PLANS = [
    # (theta0 rad, switching times s, tau m/s^2, T_f s): non-optimal plans of 1-3 tension arcs.
    (0.3, [900.0, 2800.0], 2.0, 3600.0),
    (-2.9, [900.0, 1700.0, 2100.0, 3300.0], 2.0, 3600.0),
    (2.0, [400.0, 1900.0, 2600.0, 3500.0, 3900.0, 4700.0], 5.0, 5400.0),
    (-1.2, [6000.0, 6500.0], 2.0, 7200.0),  # past one orbit: the first coast's minimum inside
    (-1.5, [3000.0, 3100.0], 2.0, 3600.0),  # tension on while falling back: r_max at its start
    (-3.0, [1500.0, 5300.0], 5.0, 5400.0),  # a long tension arc: several oscillations
    (-1.5, [600.0, 603.0, 2000.0, 3000.0], 2.0, 3600.0),  # a 3-s tension arc, still moving out
]
NEAR_PASS = (1.86186, [735.42, 1223.89], 2.0, 5400.0)
"""A tension arc whose smallest separation (about 200 m) is inside it."""
CLEAR_OF_THE_ORBITER = 200.0
"""Smallest separation (m) of the random plans: closer passes make the metrics too sharply curved
for central differences at these steps (within a metre, d x/d t_i changes sign between steps of
0.01 s); :data:`NEAR_PASS` is the close pass checked."""


def random_plans(seed, count):
    """Plans of 1-3 tension arcs with sorted random switching times, clear of the orbiter."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        n_arcs = int(rng.integers(1, 4))
        t_final = float(rng.uniform(3600.0, 5400.0))
        times = list(np.sort(rng.uniform(0.02, 0.98, 2 * n_arcs)) * t_final)
        plan = (float(rng.uniform(-np.pi, np.pi)), times, float(rng.uniform(1.0, 10.0)), t_final)
        m = hill_arc.hill_plan_metrics([plan[0]], [times], V0, plan[2], t_final, ORBIT)
        if m.min_separation_after_exit[0] > CLEAR_OF_THE_ORBITER:
            out.append(plan)
    return out


def central_differences(theta0, switches, tau, t_final):
    """PlanMetricsGradient-shaped central differences of hill_plan_metrics (one batch)."""
    z = np.r_[theta0, switches]
    steps = np.r_[STEP_THETA, np.full(len(switches), STEP_TIME)]
    shifted = np.vstack([z + np.diag(steps), z - np.diag(steps)])
    m = hill_arc.hill_plan_metrics(shifted[:, 0], shifted[:, 1:], V0, tau, t_final, ORBIT)
    n = z.size

    def derivative(values):
        # (2n, ...) -> (..., n); a free arc's -inf reel-in speed has a zero derivative.
        values = np.where(np.isfinite(values), values, 0.0)
        return np.moveaxis(
            (values[:n] - values[n:]) / (2.0 * steps.reshape((n,) + (1,) * (values.ndim - 1))),
            0,
            -1,
        )

    return PlanMetricsGradient(
        **{f.name: derivative(getattr(m, f.name)) for f in dataclasses.fields(PlanMetricsGradient)}
    )


def assert_gradients_match(theta0, switches, tau, t_final):
    metrics, exact = hill_arc.hill_plan_metrics_gradient(
        [theta0], [switches], V0, tau, t_final, ORBIT
    )
    fd = central_differences(theta0, switches, tau, t_final)
    for f in dataclasses.fields(PlanMetricsGradient):
        got, want = getattr(exact, f.name)[0], getattr(fd, f.name)
        # Per arc for the per-arc fields (an arc's extremes have their own size), per field else.
        scale = (
            np.abs(want).max(axis=-1, keepdims=True)
            if f.name.startswith("arc_")
            else np.abs(want).max()
        )
        error = np.abs(got - want) / np.maximum(scale, 1e-300)
        assert error.max() <= RELATIVE_TOLERANCE, (f.name, error.max(), got, want)
    return metrics


def extreme_positions(theta0, switches, tau, t_final):
    """Where each arc's extremes are: 'start', 'end' or 'inside', per (arc, quantity)."""
    m = hill_arc.hill_plan_metrics([theta0], [switches], V0, tau, t_final, ORBIT)
    states = hill_arc.hill_arc_start_states([theta0], [switches], V0, tau, t_final, ORBIT.omega)
    states = states[:, 0]
    out = {}
    for i in range(len(switches) + 1):
        ends = {"start": states[i], "end": states[i + 1]}
        quantities = {"r_max": m.arc_max_separation[0, i], "r_min": m.arc_min_separation[0, i]}
        if i % 2:
            quantities["reel"] = m.arc_max_reel_in_speed[0, i]
        for name, value in quantities.items():
            g = (lambda x: -cable_rate(x)) if name == "reel" else separation
            at = [
                where
                for where, x in ends.items()
                if math.isclose(g(x), value, rel_tol=1e-13)
                and not (i == 0 and where == "start" and name == "r_min")  # ejection excluded
            ]
            out[i, name] = at[0] if at else "inside"
    return out


@pytest.mark.parametrize("theta0, switches, tau, t_final", PLANS + random_plans(7, 6))
def test_gradients_match_central_differences(theta0, switches, tau, t_final):
    assert_gradients_match(theta0, switches, tau, t_final)


def test_the_plans_put_extremes_inside_arcs_and_at_their_ends():
    """The plans above exercise both terms of Eq. G1-G2 on both kinds of arcs."""
    seen = set()  # (tension arc?, quantity, where)
    first_coast = set()
    for plan in PLANS:
        for (arc, name), where in extreme_positions(*plan).items():
            seen.add((bool(arc % 2), name, where))
            if arc == 0:
                first_coast.add((name, where))
    for tension in (False, True):
        for name in ("r_max", "r_min", "reel") if tension else ("r_max", "r_min"):
            for where in ("inside", "end"):
                assert (tension, name, where) in seen, (tension, name, where)
        assert (tension, "r_max", "start") in seen or (tension, "r_min", "start") in seen
    assert {("r_min", "inside"), ("r_min", "end")} <= first_coast


def test_near_pass_of_the_orbiter():
    metrics = assert_gradients_match(*NEAR_PASS)
    assert 100.0 < metrics.arc_min_separation[0, 1] < 1000.0
    assert extreme_positions(*NEAR_PASS)[1, "r_min"] == "inside"


def test_values_are_those_of_hill_plan_metrics():
    theta0, switches, tau, t_final = PLANS[2]
    batch = np.array([switches, np.array(switches) * 0.99])
    plain = hill_arc.hill_plan_metrics([theta0, -1.0], batch, V0, tau, t_final, ORBIT)
    metrics, gradient = hill_arc.hill_plan_metrics_gradient(
        [theta0, -1.0], batch, V0, tau, t_final, ORBIT
    )
    for f in dataclasses.fields(plain):
        np.testing.assert_array_equal(getattr(metrics, f.name), getattr(plain, f.name))
    sensitivity = hill_arc.hill_release_sensitivity(
        [theta0, -1.0], batch, V0, tau, t_final, ORBIT.omega
    )
    np.testing.assert_array_equal(gradient.release_state, sensitivity.jacobian)
    assert gradient.arc_max_separation.shape == (2, len(switches) + 1, len(switches) + 1)
    np.testing.assert_array_equal(gradient.arc_max_reel_in_speed[:, ::2], 0.0)


def test_a_plan_collapsing_onto_the_orbiter_has_nan_gradients():
    """As in test_hill_arc: pulled back from 0.1 m, the tension arc fails; the other plan flies."""
    metrics, gradient = hill_arc.hill_plan_metrics_gradient(
        [0.0, 0.3], [[10.0], [1000.0]], 0.01, 10.0, 1000.0, ORBIT
    )
    assert np.isnan(metrics.delta_e[0]) and np.isfinite(metrics.delta_e[1])
    for f in dataclasses.fields(gradient):
        assert np.isnan(getattr(gradient, f.name)[0]).all(), f.name
        assert np.isfinite(getattr(gradient, f.name)[1]).all(), f.name


def test_side_condition_gradients_in_z_match_central_differences():
    """What the optimizer uses: Condition.gradient of PlanModel.metrics_gradient, in z units."""
    theta0, switches, tau, t_final = PLANS[0]
    side = SideConditions(
        zero_release_cable_rate=True,
        release_tangent=True,
        min_release_separation=1e3,
        max_tether_length=2e4,
        max_reel_speed=5.0,
        reel_at_limit=False,  # the limit on each arc's largest reel-in speed, not a reel at it
        min_tension_separation=500.0,
        keep_out_radius=200.0,
    )
    problem = LoftingProblem(
        v0=V0, tau_max=tau, t_final=t_final, model="hill", tension_arcs=1, side=side
    )
    model = PlanModel(problem)
    conditions = side_conditions(problem, 1)
    z = to_z(theta0, switches, t_final)
    metrics, gradient = model.metrics_gradient(z[None])
    assert model.nfev == 1
    steps = np.r_[STEP_THETA, np.full(len(switches), STEP_TIME / t_final)]
    shifted = np.vstack([z + np.diag(steps), z - np.diag(steps)])
    m = model.metrics(shifted, need_all=True)
    n = z.size
    for c in conditions:
        np.testing.assert_array_equal(c.value(metrics), c.value(model.metrics(z[None], True)))
        values = c.value(m)
        fd = (values[:n] - values[n:]) / (2.0 * steps)
        got = c.gradient(gradient)[0]
        assert np.abs(got - fd).max() <= RELATIVE_TOLERANCE * np.abs(fd).max(), (c.label, got, fd)
