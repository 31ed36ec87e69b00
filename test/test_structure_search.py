"""Switching-function-guided structure search, tension_arcs='auto' (issue 8, items 3 and 5)."""

import numpy as np
import pytest

from tether_planner import pmp, structure_search
from tether_planner.hill_model import integrate_plan
from tether_planner.optimizer import plan
from tether_planner.orbit import delta_e
from tether_planner.problem import LoftingProblem, SideConditions

V0 = 10.0
T_90 = 5400.0


def test_insertion_opens_a_tension_arc_where_the_coast_disagrees():
    """Single arc at 90 min, tau 5: S > 0 on the coast, so every start opens a tension arc there."""
    problem = LoftingProblem(v0=V0, tau_max=5.0, t_final=T_90)
    sol = plan(problem)
    ev = sol.evaluation
    z = np.r_[ev.theta0, np.asarray(ev.switch_times) / T_90]
    bad = pmp.disagreements(ev.theta0, ev.switch_times, v0=V0, tau_max=5.0, t_final=T_90, orbit=problem.orbit)
    starts = structure_search.insertion_starts(problem, z)
    assert len(starts) == len(bad) * len(structure_search.NARROW_FRACTIONS)
    for start in starts:
        assert start.size == z.size + 2 and start[0] == z[0]
        new = np.setdiff1d(start[1:], z[1:])
        # The new tension arc [on, off] lies in a disagreement interval of the first coast.
        assert new.size == 2 and any(a / T_90 - 1e-9 <= new[0] and new[1] <= b / T_90 + 1e-9 for a, b, _ in bad)
        assert new[1] < z[1]


def test_auto_keeps_a_certified_single_arc():
    sol = plan(LoftingProblem(v0=V0, tau_max=2.0, t_final=1800.0, tension_arcs="auto"))
    assert sol.tension_arcs == 1 and sol.certificate["pmp_certified"] is True
    assert [s["tension_arcs"] for s in sol.structures_tried] == [1]
    assert sol.structures_tried[0]["certified"] is True


def test_auto_respects_a_tether_length_limit():
    limit = 1.0e5
    side = SideConditions(max_tether_length=limit)
    single = plan(LoftingProblem(v0=V0, tau_max=10.0, t_final=T_90, side=side))
    auto = plan(LoftingProblem(v0=V0, tau_max=10.0, t_final=T_90, side=side, tension_arcs="auto"))
    assert auto.feasible and auto.evaluation.max_tether_length <= limit * (1 + 1e-6)
    assert auto.evaluation.delta_e >= single.evaluation.delta_e * (1 - 1e-9)
    assert all({"tension_arcs", "delta_e_j_kg", "feasible", "certified"} <= set(s) for s in auto.structures_tried)
    # The limit is active, so the unconstrained adjoint does not certify (see pmp).
    assert auto.certificate["pmp_side_conditions_active"] is True and auto.certificate["pmp_certified"] is False


@pytest.mark.xfail(strict=True, reason="issue 8 claim not reproduced: the re-optimized 2-arc plans at T_f = 90 min "
                                       "do not converge (payload passes within ~50 m of the orbiter under tension)")
@pytest.mark.parametrize("tau", [10.0])
def test_auto_finds_a_certified_multi_arc_plan_at_90_min(tau):
    single = plan(LoftingProblem(v0=V0, tau_max=tau, t_final=T_90))
    auto = plan(LoftingProblem(v0=V0, tau_max=tau, t_final=T_90, tension_arcs="auto"))
    assert auto.tension_arcs > 1 and auto.evaluation.delta_e > single.evaluation.delta_e
    assert auto.certificate["pmp_certified"] is True


def test_constrained_ridge_stall_is_reported_as_an_unverified_optimum():
    """tau 5, 90 min, tether <= 100 km: the 2-arc optimum sits on the ridge where a tension arc
    passes through the orbiter. The SQP stalls there; like the unconstrained Newton it reports
    a converged but unverified plan (naming the pass), and 'auto' keeps it since it gains."""
    limit = 1.0e5
    side = SideConditions(max_tether_length=limit)
    single = plan(LoftingProblem(v0=V0, tau_max=5.0, t_final=T_90, side=side))
    two = plan(LoftingProblem(v0=V0, tau_max=5.0, t_final=T_90, side=side, tension_arcs=2))
    assert two.status == "OK" and two.feasible and two.local_optimum is False
    assert "passes" in two.message and "from the orbiter" in two.message
    assert two.evaluation.min_separation_under_tension < 100.0
    assert two.evaluation.max_tether_length <= limit * (1 + 1e-6)
    assert two.evaluation.delta_e > single.evaluation.delta_e
    # Independent of the analytic arcs: the same plan integrated by DOP853 under the paper's model.
    ev, orbit = two.evaluation, LoftingProblem(v0=V0, tau_max=5.0, t_final=T_90).orbit
    _, starts, _ = integrate_plan(ev.theta0, ev.switch_times, V0, 5.0, T_90, orbit.omega, model="paper")
    assert delta_e(starts[-1], orbit) == pytest.approx(ev.delta_e, rel=1e-6)
    auto = plan(LoftingProblem(v0=V0, tau_max=5.0, t_final=T_90, side=side, tension_arcs="auto"))
    assert auto.tension_arcs == 2 and auto.evaluation.delta_e >= two.evaluation.delta_e * (1 - 1e-9)
