"""Arc sequences (Eq. 23 + alternating free/tension arcs) and the plan metrics.

Plan-level errors are relative to the plan's scale: position errors over the largest
separation on the numerical reference, velocity errors over its largest speed.
"""

import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tether_planner.evaluation import plan_metrics
from tether_planner.free_arc import propagate_free
from tether_planner.hill_model import integrate_plan
from tether_planner.orbit import ReferenceOrbit, delta_e
from tether_planner.problem import LoftingProblem, Plan
from tether_planner.tension_arc import propagate_tension
from tether_planner.trajectory import (
    arc_schedule,
    arc_start_states,
    cable_rate,
    ejection_state,
    fly_to_release,
    plan_extremes,
    release_quantities,
    release_states,
    sample_states,
    separation,
)

ORBIT = ReferenceOrbit.from_period(5400.0)
OMEGA = ORBIT.omega
V0, TAU, T_F = 10.0, 2.0, 3600.0
T_SW = T_F - math.sqrt(2.0 * V0 * T_F / TAU)  # gravity-free start, Eq. 29

PLANS = [  # (theta0 rad, switch times s, t_final s)
    (0.0, [T_SW], T_F),
    (-0.9, [1500.0], 1800.0),
    (0.4, [600.0, 900.0, 2500.0], T_F),
    (-1.3, [400.0, 700.0, 1200.0, 1300.0, 2000.0], 2400.0),
]


def _problem(t_final):
    """The LoftingProblem of the test plans: V0, TAU, ``t_final`` and the 5400 s orbit (ORBIT)."""
    return LoftingProblem(v0=V0, tau_max=TAU, t_final=t_final)


@pytest.mark.parametrize("n_arcs", [1, 2, 3])
def test_arc_schedule_alternates_and_ends_with_tension(n_arcs):
    switches = list(np.linspace(100.0, 900.0, 2 * n_arcs - 1))
    arcs = arc_schedule(switches, 1000.0)
    assert len(arcs) == 2 * n_arcs
    assert [a.tension for a in arcs] == [False, True] * n_arcs
    assert arcs[0].t_start == 0.0 and arcs[-1].t_end == 1000.0 and arcs[-1].tension
    assert [a.t_start for a in arcs[1:]] == switches
    assert all(a.t_end == b.t_start for a, b in itertools.pairwise(arcs))
    assert sum(a.t_end - a.t_start for a in arcs if a.tension) == pytest.approx(
        sum(switches[1::2]) + 1000.0 - sum(switches[0::2])
    )


def test_ejection_state_is_eq23():
    for th in (0.0, -math.pi / 2, 0.3):
        x = ejection_state(V0, th)
        assert np.array_equal(x[:2], [0.0, 0.0])
        assert x[2] == -V0 * math.sin(th) and x[3] == -V0 * math.cos(th)


@pytest.mark.parametrize("theta0, switches, t_final", PLANS)
def test_release_state_equals_hand_composition(theta0, switches, t_final):
    x = np.array([0.0, 0.0, -V0 * math.sin(theta0), -V0 * math.cos(theta0)])
    bounds = [0.0, *switches, t_final]
    for i in range(len(bounds) - 1):
        step = propagate_tension if i % 2 else (lambda s, dt, tau, om: propagate_free(s, dt, om))
        x = step(x, bounds[i + 1] - bounds[i], TAU, OMEGA)
    got = release_states([theta0], [switches], V0, TAU, t_final, OMEGA)
    assert got.shape == (1, 4)
    assert np.array_equal(got[0], x)


def test_batched_release_states_equal_single_plans():
    thetas = np.array([0.0, 0.1, -0.2, 0.5])
    switches = np.array([[3000.0], [3200.0], [3400.0], [3500.0]])
    batch = release_states(thetas, switches, V0, TAU, T_F, OMEGA)
    for k in range(4):
        single = release_states([thetas[k]], [switches[k]], V0, TAU, T_F, OMEGA)[0]
        np.testing.assert_allclose(batch[k], single, rtol=0, atol=1e-12 * np.abs(single).max())


@pytest.mark.parametrize("theta0, switches, t_final", PLANS)
def test_sample_states_continuous_at_switches(theta0, switches, t_final):
    starts = arc_start_states([theta0], [switches], V0, TAU, t_final, OMEGA)[:, 0, :]
    plan, problem = Plan(theta0, switches), _problem(t_final)
    at = sample_states(plan, problem, switches)
    # A switching instant belongs to the arc starting there: the sample is that arc's start state.
    assert np.array_equal(at, starts[1:-1])
    eps = 1e-6
    before = sample_states(plan, problem, np.array(switches) - eps)
    after = sample_states(plan, problem, np.array(switches) + eps)
    # Position is C1 across a switch and velocity C0 (the acceleration jumps by <= tau).
    speed = np.abs(starts[:, 2:]).max()
    assert np.abs(before[:, :2] - after[:, :2]).max() <= 2 * eps * speed * (1 + 1e-6)
    assert np.abs(before[:, 2:] - after[:, 2:]).max() <= 2 * eps * (TAU + 4 * OMEGA * speed + 1.0)
    end = sample_states(plan, problem, [0.0, t_final])
    assert np.array_equal(end[0], starts[0])
    np.testing.assert_allclose(end[1], starts[-1], rtol=0, atol=1e-12 * np.abs(starts[-1]).max())


@pytest.mark.parametrize("theta0, switches, t_final", PLANS)
def test_whole_plan_analytic_vs_numerical_paper_model(theta0, switches, t_final):
    plan, problem = Plan(theta0, switches), _problem(t_final)
    arcs, starts, solutions = integrate_plan(plan, problem, model="paper", rtol=1e-12, atol=1e-12)
    times = np.concatenate([np.linspace(a.t_start, a.t_end, 25)[1:-1] for a in arcs])
    index = np.array(
        [next(i for i, a in enumerate(arcs) if a.t_start <= t <= a.t_end) for t in times]
    )
    ref = np.array([np.asarray(solutions[i](t)) for i, t in zip(index, times, strict=True)])
    got = sample_states(plan, problem, times)
    length = np.hypot(ref[:, 0], ref[:, 1]).max()
    speed = np.hypot(ref[:, 2], ref[:, 3]).max()
    assert np.abs(got[:, :2] - ref[:, :2]).max() <= 1e-9 * length
    assert np.abs(got[:, 2:] - ref[:, 2:]).max() <= 1e-9 * speed
    release = release_states([theta0], [switches], V0, TAU, t_final, OMEGA)[0]
    assert np.abs(release[:2] - starts[-1][:2]).max() <= 1e-9 * length
    assert np.abs(release[2:] - starts[-1][2:]).max() <= 1e-9 * speed


def test_cable_rate_and_separation():
    x = np.array([3.0, 4.0, 1.0, 2.0])
    assert separation(x) == 5.0
    assert cable_rate(x) == pytest.approx((3.0 + 8.0) / 5.0, rel=1e-15)
    # r_dot does not depend on the frame: adding Omega x r changes the velocity, not r . v.
    rotated = x + np.array([0.0, 0.0, -OMEGA * x[1], OMEGA * x[0]])
    assert cable_rate(rotated) == pytest.approx(cable_rate(x), rel=1e-14)


# --- plan_metrics against dense sampling of the numerical reference ---------------------------


def dense_extremes(theta0, switches, t_final, samples=40001):
    """Extremes over a dense grid of the DOP853 solution (independent of the analytic code)."""
    arcs, _, solutions = integrate_plan(
        Plan(theta0, switches), _problem(t_final), model="paper", rtol=1e-12, atol=1e-12
    )
    r_max, reel, reel_t, reel_r, r_min, r_min_slack = 0.0, -math.inf, 0.0, 0.0, math.inf, 0.0
    for arc, sol in zip(arcs, solutions, strict=True):
        t = np.linspace(arc.t_start, arc.t_end, samples)
        y = np.asarray(sol(t)).T
        r = np.hypot(y[:, 0], y[:, 1])
        r_max = max(r_max, r.max())
        if arc.tension:
            j = int(np.argmin(r))
            if r[j] < r_min:
                # A grid over-estimates a minimum of r by <= r_ddot
                # step^2 / 8 with r_ddot <= v^2 / r.
                speed2 = (
                    np.max(y[max(j - 1, 0) : j + 2, 2:] ** 2 @ np.ones(2)) + (OMEGA * r[j]) ** 2
                )
                r_min, r_min_slack = r[j], 2.0 * speed2 * (t[1] - t[0]) ** 2 / (8.0 * r[j])
            speed = -(y[:, 0] * y[:, 2] + y[:, 1] * y[:, 3]) / r
            j = int(np.argmax(speed))
            if speed[j] > reel:
                reel, reel_t, reel_r = speed[j], t[j], r[j]
    return r_max, reel, reel_t, reel_r, r_min, r_min_slack


@pytest.mark.parametrize("theta0, switches, t_final", PLANS)
def test_plan_metrics_extremes_vs_dense_sampling(theta0, switches, t_final):
    m = plan_metrics([theta0], [switches], V0, TAU, t_final, ORBIT).row(0)
    r_max, reel, reel_t, reel_r, r_min, r_min_slack = dense_extremes(theta0, switches, t_final)
    # A grid under-estimates a smooth maximum by ~ (step^2/8)|second derivative|; the
    # analytic extremes must be >= the grid's and within that slack (1e-6 relative here).
    assert r_max * (1 - 1e-9) <= m.max_tether_length <= r_max * (1 + 1e-6)
    assert reel * (1 - 1e-9) <= m.max_reel_in_speed <= reel * (1 + 1e-6)
    assert (
        r_min - r_min_slack - 1e-9 * r_min <= m.min_separation_under_tension <= r_min * (1 + 1e-9)
    )
    # Where the peak is: time within a few grid steps, radius within the corresponding r_dot * dt.
    step = max(a.t_end - a.t_start for a in arc_schedule(switches, t_final)) / 40000
    assert abs(m.peak_reel_in_time - reel_t) <= 50 * step
    assert abs(m.peak_reel_in_radius - reel_r) <= 50 * step * abs(reel) + 1e-6 * reel_r


@settings(max_examples=10, deadline=None)
@given(theta0=st.floats(-math.pi, math.pi), frac=st.floats(0.05, 0.98))
def test_plan_metrics_batch_matches_single(theta0, frac):
    thetas = np.array([theta0, theta0 + 0.1])
    switches = np.array([[frac * T_F], [frac * T_F * 0.99]])
    batch = plan_metrics(thetas, switches, V0, TAU, T_F, ORBIT)
    for k in range(2):
        single = plan_metrics(thetas[k : k + 1], switches[k : k + 1], V0, TAU, T_F, ORBIT)
        for f in dataclasses.fields(single):
            np.testing.assert_allclose(
                getattr(batch, f.name)[k], getattr(single, f.name)[0], rtol=1e-11, atol=1e-9
            )


@pytest.mark.parametrize("k", [1, 3, 5, 9])
@pytest.mark.parametrize("cap", [0.0, 40.0])
def test_fly_to_release_equals_the_numpy_composition_to_the_bit(k, cap):
    """The optimizer's one-call flight to release: the same numbers as the numpy functions.

    Release state, extremes and per-arc rows of release_states / plan_extremes, and Eq. 25,
    r_dot and r at release from orbit.delta_e, cable_rate and separation: equal to the bit (the
    search's A/B comparisons rely on it), with and without reels at a speed cap.
    """
    orbit = ReferenceOrbit.from_period(5400.0)
    rng = np.random.default_rng(k)
    theta0 = rng.uniform(-4.0, 4.0, 500)
    switches = np.sort(rng.uniform(0.0, 5400.0, (500, k)), axis=1)
    args = (theta0, switches, 10.0, 5.0, 5400.0)
    release, gain, rate, sep = fly_to_release(*args, orbit, cap, extremes=False)
    full = fly_to_release(*args, orbit, cap)
    reference = release_states(*args, orbit.omega, cap)
    ref_release, ref_ext, ref_per_arc = plan_extremes(*args, orbit.omega, cap)
    for got, want in [
        (release, reference),
        (gain, delta_e(reference, orbit)),
        (rate, cable_rate(reference)),
        (sep, separation(reference)),
        (full[0], ref_release),
        (full[1], delta_e(ref_release, orbit)),
        (full[2], cable_rate(ref_release)),
        (full[3], separation(ref_release)),
        (full[4], ref_ext),
        (full[5], ref_per_arc),
    ]:
        assert np.array_equal(got, want, equal_nan=True)
    assert np.all(np.isfinite(gain)) and np.ptp(gain) > 0.0


def test_release_quantities_equal_the_numpy_functions_to_the_bit():
    """Eq. 25, r_dot and r of given states (the Hill model's): as the numpy functions compute them.

    Random states over six orders of magnitude, a state at the orbiter (r = 0: r_dot 0, as
    cable_rate has it) and a NaN state (a Hill plan through the orbiter).
    """
    orbit = ReferenceOrbit.from_period(5400.0)
    rng = np.random.default_rng(7)
    states = rng.normal(size=(400, 4)) * 10.0 ** rng.uniform(-1.0, 5.0, (400, 1))
    states[0], states[1] = 0.0, np.nan
    gain, rate, sep = release_quantities(states, orbit)
    for got, want in [
        (gain, delta_e(states, orbit)),
        (rate, cable_rate(states)),
        (sep, separation(states)),
    ]:
        assert np.array_equal(got, want, equal_nan=True)
    assert rate[0] == 0.0 and np.isnan(gain[1])
