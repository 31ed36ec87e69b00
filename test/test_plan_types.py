"""The value objects between modules: Plan, PlanEvaluation.plan/problem, the metrics records."""

import dataclasses
import math

import numpy as np
import pytest

from tether_planner.errors import InvalidProblem
from tether_planner.evaluation import evaluate, plan_metrics
from tether_planner.metrics import PlanMetrics, ReleaseMetrics
from tether_planner.optimize.model import PlanModel
from tether_planner.orbit import ReferenceOrbit
from tether_planner.problem import LoftingProblem, Plan


def test_plan_is_frozen_and_normalised():
    plan = Plan(1, [np.float64(600.0), 900])
    assert plan == Plan(1.0, (600.0, 900.0))
    assert type(plan.theta0) is float and type(plan.switch_times) is tuple
    assert all(type(t) is float for t in plan.switch_times)
    with pytest.raises(dataclasses.FrozenInstanceError):
        plan.theta0 = 0.0
    assert Plan(0.0).switch_times == ()


@pytest.mark.parametrize(
    "theta0, switch_times, name",
    [
        ("0", [1.0], "theta0"),
        (True, [1.0], "theta0"),
        (1j, [1.0], "theta0"),
        (0.0, "12", "switch_times"),
        (0.0, b"1", "switch_times"),
        (0.0, {"t": 1.0}, "switch_times"),
        (0.0, 5.0, "switch_times"),
        (0.0, [True], "switch_times"),
        (0.0, [None], "switch_times"),
    ],
)
def test_plan_refuses_what_is_not_a_number_or_a_sequence_of_numbers(theta0, switch_times, name):
    with pytest.raises(InvalidProblem, match=f"^{name} must be"):
        Plan(theta0, switch_times)


def test_an_optimizer_trial_out_of_order_is_a_plan_that_evaluate_refuses():
    problem = LoftingProblem(t_final=1000.0)
    trial = Plan(0.0, (700.0, 600.0, 900.0))
    with pytest.raises(InvalidProblem, match="strictly increasing, got 700.0 then 600.0"):
        evaluate(trial, problem)
    with pytest.raises(InvalidProblem, match=r"switch_times\[0\] must be in \(0, 1000\] s"):
        evaluate(Plan(0.0, (1200.0,)), problem)
    with pytest.raises(InvalidProblem, match=r"theta0 must be in \[-100, 100\]"):
        evaluate(Plan(math.nan, (600.0,)), problem)


@pytest.mark.parametrize("orbit_period", [600.0, 5400.0, 1e6])
@pytest.mark.parametrize("model", ["paper", "hill"])
def test_an_evaluation_gives_back_its_plan_and_problem(orbit_period, model):
    """ev.plan and ev.problem evaluate to ev again, to rounding, at the period bounds too.

    ev.orbit_period is the orbit's own period, which may lie an ulp outside the range.
    """
    problem = LoftingProblem(
        v0=10.0, tau_max=2.0, t_final=500.0, orbit_period=orbit_period, model=model
    )
    ev = evaluate(Plan(0.2, (400.0,)), problem)
    assert ev.plan == Plan(0.2, (400.0,))
    again = ev.problem
    assert (again.v0, again.tau_max, again.t_final, again.model) == (10.0, 2.0, 500.0, model)
    assert again.orbit_period == pytest.approx(orbit_period, rel=1e-14)
    flown = evaluate(ev.plan, again)
    assert flown.delta_e == pytest.approx(ev.delta_e, rel=1e-12)
    scale = np.abs(ev.release_state).max()
    np.testing.assert_allclose(flown.release_state, ev.release_state, rtol=0, atol=1e-11 * scale)


def test_metrics_records_hold_one_array_per_quantity_and_take_rows():
    orbit = ReferenceOrbit.from_period(5400.0)
    m = plan_metrics([0.0, 0.3], [[3000.0], [3100.0]], 10.0, 2.0, 3600.0, orbit)
    assert isinstance(m, PlanMetrics) and isinstance(m, ReleaseMetrics)
    assert m.release_state.shape == (2, 4) and m.arc_max_separation.shape == (2, 2)
    one = m.row(1)
    for f in dataclasses.fields(m):
        np.testing.assert_array_equal(getattr(one, f.name), getattr(m, f.name)[1])
    with pytest.raises(dataclasses.FrozenInstanceError):
        m.delta_e = m.delta_e


def test_release_only_metrics_are_the_release_fields_of_the_full_record():
    model = PlanModel(LoftingProblem())
    z = np.array([[0.0, 0.8], [0.2, 0.85]])
    release, full = model.metrics(z, need_all=False), model.metrics(z, need_all=True)
    assert type(release) is ReleaseMetrics and type(full) is PlanMetrics
    for f in dataclasses.fields(ReleaseMetrics):
        np.testing.assert_array_equal(getattr(release, f.name), getattr(full, f.name))
