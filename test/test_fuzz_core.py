"""Fuzzed inputs to the core API.

Construction, evaluate() and plan() never raise except ValueError.

The reference for "valid" is written here from the documented ranges of
docs/interfaces.md (not imported from tether_planner.problem), so a range that
drifts in the code makes these tests fail. Every rejected input must raise
ValueError whose message names one of the invalid fields; every accepted one
must produce finite numbers (evaluate) or a PlanSolution with a known status
and a reason (plan), even on problems too hard for anything feasible.
"""

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tether_planner.evaluation import evaluate
from tether_planner.optimizer import plan
from tether_planner.problem import LoftingProblem, Plan, SideConditions
from tether_planner.solution import PlanEvaluation, PlanSolution

#: docs/interfaces.md ranges (closed intervals), the independent reference.
DOC_RANGES = {
    "v0": (0.01, 1000.0),
    "tau_max": (1e-4, 1000.0),
    "t_final": (1.0, 86400.0),
    "orbit_period": (600.0, 1e6),
    "min_release_separation": (0.0, 1e8),
    "max_tether_length": (0.0, 1e9),
    "max_reel_speed": (0.0, 1e5),
    "min_tension_separation": (0.0, 1e8),
}
PROBLEM_NUMBERS = ("v0", "tau_max", "t_final", "orbit_period")
SIDE_NUMBERS = (
    "min_release_separation",
    "max_tether_length",
    "max_reel_speed",
    "min_tension_separation",
)
SIDE_FLAGS = ("zero_release_cable_rate", "release_tangent")
STATUSES = {"OK", "FEASIBLE", "INFEASIBLE", "NOT_CONVERGED"}

FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])

#: Anything a caller might pass: specials, out-of-range and wrong types.
WILD = st.one_of(
    st.sampled_from(
        [math.nan, math.inf, -math.inf, 0.0, -0.0, -1.0, 1e308, -1e308, 5e-324, 1e9, 1e12]
    ),
    st.floats(allow_nan=True, allow_infinity=True),
    st.integers(min_value=-(10**20), max_value=10**20),
    st.sampled_from(
        ["", "10", "nan", "auto", None, True, False, [1.0], (2.0,), {"v": 1}, 1j, b"1"]
    ),
)


def in_range(name, value) -> bool:
    """The documented acceptance rule.

    A real number (not bool), finite, inside the closed range.
    """
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    low, high = DOC_RANGES[name]
    return math.isfinite(value) and low <= value <= high


def cross_field_violations(side) -> list:
    """The documented cross-field rule.

    With max_tether_length > 0, neither minimum separation exceeds it.
    """
    limit = side["max_tether_length"]
    return [
        n for n in ("min_release_separation", "min_tension_separation") if 0.0 < limit < side[n]
    ]


def number_in(name):
    low, high = DOC_RANGES[name]
    return st.floats(min_value=low, max_value=high, allow_nan=False, allow_infinity=False)


def maybe_wild(valid):
    """Mostly valid values, sometimes wild ones (so several fields can be invalid at once)."""
    return st.one_of(valid, valid, WILD)


@FUZZ
@given(
    numbers=st.fixed_dictionaries({n: maybe_wild(number_in(n)) for n in PROBLEM_NUMBERS}),
    side=st.fixed_dictionaries({n: maybe_wild(number_in(n)) for n in SIDE_NUMBERS}),
    flags=st.fixed_dictionaries({n: st.one_of(st.booleans(), WILD) for n in SIDE_FLAGS}),
    objective=st.one_of(st.sampled_from(["loft", "deorbit"]), WILD),
    model=st.one_of(st.sampled_from(["paper", "hill"]), WILD),
    arcs=st.one_of(st.integers(-3, 60), st.just("auto"), WILD),
)
def test_problem_construction_accepts_exactly_the_documented_inputs(
    numbers, side, flags, objective, model, arcs
):
    invalid_side = [n for n in SIDE_NUMBERS if not in_range(n, side[n])]
    invalid_side += [n for n in SIDE_FLAGS if not isinstance(flags[n], bool)]
    if not invalid_side:
        invalid_side = cross_field_violations(side)
    try:
        conditions = SideConditions(**side, **flags)
    except ValueError as exc:
        assert invalid_side, f"valid side conditions rejected: {exc}"
        assert any(n in str(exc) for n in invalid_side), (str(exc), invalid_side)
        return
    assert not invalid_side, f"accepted invalid side conditions {invalid_side}"

    invalid = [n for n in PROBLEM_NUMBERS if not in_range(n, numbers[n])]
    if objective not in ("loft", "deorbit"):
        invalid.append("objective")
    if model not in ("paper", "hill"):
        invalid.append("model")
    if not (arcs == "auto" or (type(arcs) is int and 1 <= arcs <= 5)):
        invalid.append("tension_arcs")
    try:
        problem = LoftingProblem(
            objective=objective, tension_arcs=arcs, model=model, side=conditions, **numbers
        )
    except ValueError as exc:
        assert invalid, f"valid problem rejected: {exc}"
        assert any(n in str(exc) for n in invalid), (str(exc), invalid)
        return
    assert not invalid, f"accepted invalid fields {invalid}"
    for name in PROBLEM_NUMBERS:
        assert isinstance(getattr(problem, name), float)


def switch_time_lists():
    """Switch-time lists: valid, unsorted, duplicated, out of (0, T_f], non-finite, wrong types."""
    times = st.one_of(st.floats(min_value=-1e5, max_value=1e6), WILD)
    return st.one_of(
        st.lists(
            st.floats(min_value=0.0, max_value=1.0), min_size=1, max_size=5
        ),  # fractions of T_f
        st.lists(times, min_size=0, max_size=6),
        WILD,
    )


def expected_switch_problem(switch, t_final):
    """True when ``switch`` is not a valid switch-time list for t_final.

    A list or tuple of real numbers (not bools), finite, strictly increasing in (0, t_final] s;
    empty = no tension arc.
    """
    if not isinstance(switch, (list, tuple)):
        return True
    if any(
        isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v)
        for v in switch
    ):
        return True
    values = [float(v) for v in switch]
    return bool(values) and not (
        0.0 < values[0]
        and values[-1] <= t_final
        and all(b > a for a, b in itertools.pairwise(values))
    )


@FUZZ
@given(
    theta0=st.one_of(st.floats(-4.0, 4.0), WILD),
    numbers=st.fixed_dictionaries({n: maybe_wild(number_in(n)) for n in PROBLEM_NUMBERS}),
    switch=switch_time_lists(),
    scaled=st.booleans(),
)
def test_evaluate_returns_finite_metrics_or_names_the_bad_input(theta0, numbers, switch, scaled):
    if (
        scaled
        and isinstance(switch, list)
        and all(isinstance(v, float) for v in switch)
        and in_range("t_final", numbers["t_final"])
    ):
        # Fractions of T_f, sorted: valid switch times of a plan with len // 2 + 1 tension arcs.
        switch = sorted(v * numbers["t_final"] for v in switch)
    try:
        ev = evaluate(Plan(theta0, switch), LoftingProblem(model="paper", **numbers))
    except ValueError as exc:
        message = str(exc)
        named = [n for n in (*PROBLEM_NUMBERS, "theta0", "switch_times") if n in message]
        assert named, f"error names no parameter: {message!r}"
        return
    assert isinstance(ev, PlanEvaluation)
    for name in PROBLEM_NUMBERS:
        assert in_range(name, numbers[name]), f"evaluate accepted {name}={numbers[name]!r}"
    assert not isinstance(theta0, bool) and math.isfinite(theta0)
    assert not expected_switch_problem(switch, numbers["t_final"]), (
        f"accepted switch_times {switch!r}"
    )
    # A plan that escapes may have an infinite apogee; everything else is a finite number.
    for key, value in ev.to_json_dict().items():
        if isinstance(value, float) and key != "apogee_radius_m":
            assert math.isfinite(value), (key, value)
    assert np.all(np.isfinite(ev.release_state))
    assert math.isfinite(ev.delta_e)


#: Valid but hard problems: release times too short for the arcs, extreme accelerations, side
# conditions : that cannot all hold. plan() can take seconds on these, hence the small count.
HARD = st.fixed_dictionaries(
    {
        "v0": st.sampled_from([0.01, 10.0, 1000.0]),
        "tau_max": st.sampled_from([1e-4, 2.0, 1000.0]),
        "t_final": st.sampled_from([1.0, 2.0, 30.0, 600.0]),
        # 2 or 5 explicit arcs take 5-15 s per plan on some of these (reported to the lead); 'auto'
        # searches N = 1..5 itself, within max_solve_time.
        "tension_arcs": st.sampled_from([1, "auto"]),
        "objective": st.sampled_from(["loft", "deorbit"]),
        # Separations the tether cannot reach are refused at construction (cross_field_violations).
        "side": st.fixed_dictionaries(
            {
                "zero_release_cable_rate": st.booleans(),
                "release_tangent": st.booleans(),
                "min_release_separation": st.sampled_from([0.0, 1e6]),
                "max_tether_length": st.sampled_from([0.0, 1.0, 1e9]),
                "max_reel_speed": st.sampled_from([0.0, 1e-3]),
                "min_tension_separation": st.sampled_from([0.0, 1e8]),
            }
        )
        .filter(lambda side: not cross_field_violations(side))
        .map(lambda side: SideConditions(**side)),
    }
)


@settings(
    max_examples=6,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
@given(problem=HARD)
def test_plan_on_hard_problems_returns_a_status_and_a_reason(problem):
    solution = plan(LoftingProblem(**problem))
    assert isinstance(solution, PlanSolution)
    assert solution.status in STATUSES
    assert solution.message.strip()
    if solution.status in ("OK", "FEASIBLE"):
        # Status and 'converged' agree: OK converged, FEASIBLE did not; both are plans to fly.
        assert solution.feasible and solution.success == (solution.status == "OK")
        assert math.isfinite(solution.evaluation.delta_e)
    if solution.status == "INFEASIBLE":
        assert solution.violated, solution.message
        assert all(name in solution.message for name in solution.violated), solution.message


@pytest.mark.parametrize(
    "problem", [{"t_final": 1.0}, {"orbit_period": 600.0}], ids=["t_final=1", "orbit_period=600"]
)
def test_plan_at_documented_bounds_reports_no_internal_range_error(problem):
    """The documented bounds are valid inputs: the answer must not leak an internal range check."""
    solution = plan(LoftingProblem(**problem))
    assert solution.status in STATUSES
    assert "must be in" not in solution.message, solution.message
