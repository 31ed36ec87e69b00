"""The reel at the speed limit (issue 12, deliverable 3): a boundary arc the planner flies.

With ``max_reel_speed`` set (and ``reel_at_limit``, the default) a tension arc whose reel-in
speed reaches the limit reels at it, with the tension h^2 / r^3 that holds r_dot, until full
tension is needed again at the Eq. 30 radius. Checked here against independent references:
scipy's DOP853 flying the winch's law with events, dense sampling of the planned flight, the
two-body flight, and the plans that stay under the limit instead.
"""

import json
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from tether_planner import two_body
from tether_planner.evaluation import evaluate, reel_stretches
from tether_planner.hill_arc import capped_hill_tension_arcs, hill_plan_metrics
from tether_planner.hill_model import integrate_capped_arc, integrate_plan
from tether_planner.optimize.model import REEL_TENSION_FLOOR
from tether_planner.optimizer import plan
from tether_planner.orbit import ReferenceOrbit
from tether_planner.problem import LoftingProblem, Plan, SideConditions
from tether_planner.tension_arc import capped_tension_arcs, propagate_tension, tension_arc_rhs
from tether_planner.trajectory import Arc, sample_states
from tether_planner.trajectory_follower import Follower, PlannedValues
from tether_planner.winch_dynamics import WinchParameters
from tether_planner.winch_profile import plan_kinematics, reduced_mass, sample_plan

OMEGA = ReferenceOrbit.from_period(5400.0).omega
TAU = 2.0


def _polar(x):
    vx, vy = x[2] - OMEGA * x[1], x[3] + OMEGA * x[0]
    r = math.hypot(x[0], x[1])
    return r, (x[0] * vx + x[1] * vy) / r, x[0] * vy - x[1] * vx


def _reference(x0, dt, cap):
    """The winch's law flown by DOP853 with events: full tension, reel at cap, full tension.

    The stretch's tension is computed from the state (h^2 / r^3, which holds r_dot in the paper's
    tension model); it starts when -r_dot reaches cap and ends when that tension reaches tau.
    Returns the end state and the stretch (start, end) (s after the arc's start; NaN: none).
    """

    def full(t, y):
        return tension_arc_rhs(y, TAU, OMEGA)

    def stretch(t, y):
        r, _, h = _polar(y)
        return tension_arc_rhs(y, h * h / r**3, OMEGA)

    def reaches_cap(t, y):
        return -_polar(y)[1] - cap

    def needs_full(t, y):
        r, _, h = _polar(y)
        return h * h / r**3 - TAU

    reaches_cap.terminal, reaches_cap.direction = True, 1.0
    needs_full.terminal, needs_full.direction = True, 1.0
    opts = {"method": "DOP853", "rtol": 1e-12, "atol": 1e-9}
    a = solve_ivp(full, (0.0, dt), x0, events=reaches_cap, **opts)
    if a.status != 1:
        return a.y[:, -1], (math.nan, math.nan)
    t1 = a.t[-1]
    b = solve_ivp(stretch, (t1, dt), a.y[:, -1], events=needs_full, **opts)
    if b.status != 1:
        return b.y[:, -1], (t1, dt)
    t2 = b.t[-1]
    c = solve_ivp(full, (t2, dt), b.y[:, -1], **opts)
    return c.y[:, -1], (t1, t2)


def _capped_cases(count=12, seed=3):
    """Random entry states of arcs whose full-tension peak reel-in speed exceeds the cap."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        r = rng.uniform(2e3, 8e4)
        angle = rng.uniform(-math.pi, math.pi)
        speed_out, speed_t = rng.uniform(-30.0, 60.0), rng.uniform(-60.0, 60.0)
        c, s = math.cos(angle), math.sin(angle)
        x = np.array([r * c, r * s, speed_out * c - speed_t * s, speed_out * s + speed_t * c])
        dt = rng.uniform(200.0, 900.0)
        _, ext, _ = capped_tension_arcs(x[None], [dt], TAU, OMEGA, 0.0)
        peak, entry = ext["reel_max"][0], -_polar(x)[1]
        if peak > 20.0 and entry < 0.5 * peak:
            out.append((x, dt, rng.uniform(max(entry, 0.0) + 0.1 * peak, 0.9 * peak)))
    return out


@pytest.mark.parametrize("x0, dt, cap", _capped_cases())
def test_the_capped_arc_matches_dop853_flying_the_winch_law(x0, dt, cap):
    """End state to 1e-9 of its size, the stretch's ends to 1e-5 s: against DOP853 with events."""
    end, ext, stretch = capped_tension_arcs(x0[None], [dt], TAU, OMEGA, cap)
    ref_end, ref_stretch = _reference(x0, dt, cap)
    scale = np.r_[np.full(2, np.abs(ref_end[:2]).max()), np.full(2, np.abs(ref_end[2:]).max())]
    np.testing.assert_allclose(end[0] / scale, ref_end / scale, atol=1e-9)
    np.testing.assert_allclose(stretch[0], ref_stretch, atol=1e-5)
    assert ext["reel_max"][0] == pytest.approx(cap, rel=1e-9)


def test_caps_that_never_bind_fly_the_plain_full_tension_arc():
    """No cap, a cap above the peak, an entry above the cap: the arc of Eq. 11-22, bit for bit."""
    x0, dt, _ = _capped_cases(1, seed=5)[0]
    plain = propagate_tension(x0[None], np.array([dt]), TAU, OMEGA)
    _, ext, _ = capped_tension_arcs(x0[None], [dt], TAU, OMEGA, 0.0)
    entry = -_polar(x0)[1]
    for cap in (0.0, 1.01 * ext["reel_max"][0], 0.5 * entry if entry > 0 else None):
        if cap is None:
            continue
        end, _, stretch = capped_tension_arcs(x0[None], [dt], TAU, OMEGA, cap)
        np.testing.assert_array_equal(end, plain)
        assert np.isnan(stretch).all()


SPEED_LIMITED = LoftingProblem(
    v0=10.0,
    tau_max=2.0,
    t_final=5400.0,
    side=SideConditions(max_tether_length=1.0e5, max_reel_speed=100.0),
)
"""tau 2 / 90 min / 100 km / 100 m/s: the single arc's optimum reels at the limit for minutes."""


@pytest.fixture(scope="module")
def speed_limited_plans():
    capped = plan(SPEED_LIMITED)
    under = plan(
        LoftingProblem(
            **{
                **SPEED_LIMITED.__dict__,
                "side": SideConditions(
                    max_tether_length=1.0e5, max_reel_speed=100.0, reel_at_limit=False
                ),
            }
        )
    )
    return capped, under


def test_reeling_at_the_limit_beats_staying_under_it(speed_limited_plans):
    """Every plan that stays under the limit flies unchanged when the winch may reel at it.

    So the optimum that may reel at the limit is at least the one that stays under it; here it is
    far above (the single arc that stays under must end its tension arc before the reel-in peak).
    Both are feasible, and the capped plan really reels at the limit.
    """
    capped, under = speed_limited_plans
    assert capped.feasible and under.feasible
    assert under.evaluation.reel_at_limit == ()
    assert len(capped.evaluation.reel_at_limit) == 1
    assert capped.evaluation.delta_e >= 2.0 * under.evaluation.delta_e
    # The plan that stays under the limit, flown by a winch that may reel at it: the same value.
    again = evaluate(under.evaluation.plan, SPEED_LIMITED)
    assert again.delta_e == pytest.approx(under.evaluation.delta_e, rel=1e-9)


def test_the_planned_reel_holds_every_limit_on_a_dense_flight(speed_limited_plans):
    """Dense sampling of the plan: -r_dot <= the limit, tension within [0, tau_max], r <= L.

    And the winch profile's tension on the stretch is the one that holds r_dot (r_ddot = 0).
    """
    ev = speed_limited_plans[0].evaluation
    t = np.linspace(0.0, ev.t_final, 40001)
    _, r, r_dot, r_ddot, tau = plan_kinematics(ev, t)
    assert -r_dot.min() <= 100.0 * (1 + 1e-9)
    assert r.max() <= 1.0e5 * (1 + 1e-9)
    assert tau.min() >= 0.0 and tau.max() <= 2.0
    (start, end) = ev.reel_at_limit[0]
    inside = (t > start + 1.0) & (t < end - 1.0)
    assert 0.0 < tau[inside].max() < 2.0
    np.testing.assert_allclose(r_dot[inside], -100.0, rtol=1e-9)
    np.testing.assert_allclose(r_ddot[inside], 0.0, atol=1e-9)


def test_the_capped_plan_resimulated_by_dop853_gives_its_delta_e(speed_limited_plans):
    """The plan flown by DOP853 with the winch's law (free, full, reel, full): the same x(T_f)."""
    ev = speed_limited_plans[0].evaluation
    (t_on,) = ev.switch_times
    x = np.array(ev.release_state)
    entry = sample_states(ev.plan, SPEED_LIMITED, [t_on])[0]
    end, stretch = _reference(entry, ev.t_final - t_on, 100.0)
    np.testing.assert_allclose(end[:2], x[:2], rtol=1e-8, atol=1e-4)
    np.testing.assert_allclose(end[2:], x[2:], rtol=1e-8, atol=1e-7)
    np.testing.assert_allclose(np.array(stretch) + t_on, ev.reel_at_limit[0], atol=1e-4)


def test_the_two_body_flight_holds_the_cable_rate_on_the_stretch(speed_limited_plans):
    """In the two-body check the stretch holds r_dot: its separation falls linearly in time.

    And the capped single arc's two-body Delta E is within the 5 % the planner's judge allows.
    """
    ev = speed_limited_plans[0].evaluation
    (start, end) = ev.reel_at_limit[0]
    arcs = two_body._pieces(ev.plan, SPEED_LIMITED)
    assert [(a.t_start, a.t_end, a.hold) for a in arcs if a.hold] == [(start, end, True)]
    check = two_body.plan_validity(ev.plan, SPEED_LIMITED, ev.delta_e)
    assert check["linear_model_error"] < two_body.LINEAR_MODEL_TOLERANCE
    # A stretch alone from a state moving inward at 100 m/s, 50 km above the orbiter (the tidal
    # pull apart, about 2 Omega^2 r, is what the held tension balances).
    orbit = SPEED_LIMITED.orbit
    rel = np.array([5.0e4, 0.0, -100.0, 0.0])
    y = np.r_[orbit.radius, 0.0, 0.0, orbit.speed, orbit.radius, 0.0, 0.0, orbit.speed]
    y[4:6] -= rel[:2]
    y[6:8] -= rel[2:]
    out = two_body._integrate_tension(y, Arc(0.0, 200.0, True), orbit.mu, 2.0, 1.0, 0.0, True)
    d, w = out[:2] - out[4:6], out[2:4] - out[6:8]
    assert math.hypot(*d) == pytest.approx(5.0e4 - 100.0 * 200.0, rel=1e-9)
    assert (d @ w) / math.hypot(*d) == pytest.approx(-100.0, rel=1e-9)


def test_reel_stretches_is_empty_without_the_cap():
    """reel_at_limit false, or no speed limit: full tension on every tension arc (reel_cap 0)."""
    p = Plan(0.89, (3267.0,))
    for model in ("paper", "hill"):
        off = LoftingProblem(
            t_final=5400.0,
            model=model,
            side=SideConditions(max_reel_speed=100.0, reel_at_limit=False),
        )
        unlimited = LoftingProblem(t_final=5400.0, model=model)
        assert off.reel_cap == 0.0 and unlimited.reel_cap == 0.0
        assert reel_stretches(p, off) == () and reel_stretches(p, unlimited) == ()
        on = LoftingProblem(model=model, side=SideConditions(max_reel_speed=100.0))
        assert on.reel_cap == 100.0


def test_the_cli_reports_the_reel_and_can_turn_it_off(capsys):
    """``tether-plan optimize --max-reel-speed`` reels at the limit; ``--no-reel-at-limit`` not."""
    from tether_planner.cli import main

    args = ["optimize", "--v0", "10", "--tau-max", "2", "--t-final", "5400"]
    args += ["--max-tether-length", "1e5"]
    args += ["--max-reel-speed", "100", "--json"]
    runs = {}
    for extra in ([], ["--no-reel-at-limit"]):
        assert main(args + extra) == 0
        runs[bool(extra)] = json.loads(capsys.readouterr().out)
    assert len(runs[False]["reel_at_limit_s"]) == 1 and runs[True]["reel_at_limit_s"] == []
    assert runs[False]["delta_e_j_kg"] > 2.0 * runs[True]["delta_e_j_kg"]
    assert runs[False]["max_reel_in_speed_m_s"] == pytest.approx(100.0, rel=1e-9)


# --- Eq. 3 (the Hill model): the reel's tension holds r_dot against Coriolis and gravity gradient


@pytest.mark.parametrize("x0, dt, cap", _capped_cases(8, seed=11))
def test_the_compiled_hill_reel_matches_scipy_dop853_with_events(x0, dt, cap):
    """The compiled Hill reel against scipy's DOP853 with terminal events.

    ``capped_hill_tension_arcs`` (numba DOP853, events on its dense output) against
    ``hill_model.integrate_capped_arc``: end state to 1e-9 of its size, reels' ends to 1e-5 s.
    """
    end, ext, stretches, least_hold = capped_hill_tension_arcs(x0[None], [dt], TAU, OMEGA, cap)
    ref_end, ref_solution, ref_reels = integrate_capped_arc(x0, 0.0, dt, "hill", TAU, OMEGA, cap)
    scale = np.r_[np.full(2, np.abs(ref_end[:2]).max()), np.full(2, np.abs(ref_end[2:]).max())]
    np.testing.assert_allclose(end[0] / scale, ref_end / scale, atol=1e-9)
    ours = stretches[0][np.isfinite(stretches[0][:, 0])]
    assert len(ours) == len(ref_reels) >= 1
    np.testing.assert_allclose(ours, np.array(ref_reels), atol=1e-5)
    # Every pass after a reel is watched too: no reel-in speed above the cap (a later pass of
    # one case had reached 109.7 m/s at a 100 m/s cap), compiled and in scipy's dense flight;
    # except where the reel would need a push (least hold tension < 0: the tether goes slack and
    # the payload outruns the winch; the planner rejects those, condition reel_at_limit).
    if least_hold[0] < 0.0:
        return
    assert ext["reel_max"][0] <= cap * (1 + 1e-7)
    t = np.linspace(0.0, dt, 4001)
    y = ref_solution(t)
    assert (-(y[0] * y[2] + y[1] * y[3]) / np.hypot(y[0], y[1])).max() <= cap * (1 + 1e-7)


def test_the_paper_reel_matches_the_event_integration_of_its_model():
    """The closed-form paper reel against ``integrate_capped_arc`` in the paper model."""
    for x0, dt, cap in _capped_cases(4, seed=13):
        end, _, stretch = capped_tension_arcs(x0[None], [dt], TAU, OMEGA, cap)
        ref_end, _, ref_reels = integrate_capped_arc(x0, 0.0, dt, "paper", TAU, OMEGA, cap)
        scale = np.abs(ref_end).max()
        np.testing.assert_allclose(end[0] / scale, ref_end / scale, atol=1e-9)
        np.testing.assert_allclose(stretch[0], ref_reels[0], atol=1e-5)


HILL_SPEED_LIMITED = LoftingProblem(
    **{**SPEED_LIMITED.__dict__, "model": "hill", "max_solve_time": 60.0}
)


@pytest.fixture(scope="module")
def hill_speed_limited_plans():
    under = LoftingProblem(
        **{
            **HILL_SPEED_LIMITED.__dict__,
            "side": SideConditions(
                max_tether_length=1.0e5, max_reel_speed=100.0, reel_at_limit=False
            ),
        }
    )
    return plan(HILL_SPEED_LIMITED), plan(under)


def test_a_hill_plan_that_reels_at_the_limit_beats_staying_under_it(hill_speed_limited_plans):
    """In Eq. 3, tau 2 / 90 min / 100 km / 100 m/s, one arc: reeling at the limit pays > 2x.

    The plan is feasible, its dense flight by scipy (``hill_model.integrate_plan``, events)
    holds -r_dot <= the limit, r <= L, a hold tension in [0, tau], and its release state is the
    compiled flight's; its two-body flight agrees within the judge's 5 %.
    """
    capped, under = hill_speed_limited_plans
    assert capped.feasible and capped.evaluation.reel_at_limit
    ev = capped.evaluation
    if under.feasible:
        assert ev.delta_e >= 2.0 * under.evaluation.delta_e
    else:
        assert ev.delta_e >= 2.0 * abs(under.evaluation.delta_e)
    arcs, starts, solutions = integrate_plan(ev.plan, HILL_SPEED_LIMITED, model="hill")
    np.testing.assert_allclose(starts[-1], ev.release_state, rtol=1e-8, atol=1e-4)
    t = np.linspace(0.0, ev.t_final, 20001)
    _, r, r_dot, _, tau = plan_kinematics(ev, t)
    assert -r_dot.min() <= 100.0 * (1 + 1e-6)
    assert r.max() <= 1.0e5 * (1 + 1e-6)
    assert tau.min() >= 0.0 and tau.max() <= 2.0
    check = two_body.plan_validity(ev.plan, HILL_SPEED_LIMITED, ev.delta_e)
    assert check["linear_model_error"] < two_body.LINEAR_MODEL_TOLERANCE


def test_the_simulated_winch_flies_the_hill_reel_as_planned(hill_speed_limited_plans):
    """The winch simulator (Eq. 3, an elastic tether, a motor) follows the reel's profile.

    Its tension on the reel is the plan's hold tension (below tau_max), its reel-in speed stays
    at the limit within 1 %, and the achieved Delta E is the planned one within 0.5 %.
    """
    solution = hill_speed_limited_plans[0]
    mass = reduced_mass(100.0, 1.0e5)
    profile, _ = sample_plan(solution, 1.0, mass)
    (start, end) = solution.evaluation.reel_at_limit[0]
    on_reel = (profile.times > start) & (profile.times < end)
    assert 0.0 < profile.tension[on_reel].min() and profile.tension[on_reel].max() < 2.0 * mass
    planned = PlannedValues.from_report(
        dict(solution.to_json_dict(), plan_id="reel", reduced_mass_kg=mass)
    )
    follower = Follower(WinchParameters(), 10.0)
    follower.start(profile, planned)
    follower.advance_to(profile.duration)
    report = follower.report()
    assert report.release_executed
    assert report.tracking.peak_reel_in_speed <= 100.0 * 1.01
    planned_gain = solution.evaluation.delta_e
    assert abs(report.release.delta_e - planned_gain) < 5e-3 * abs(planned_gain)


def test_the_hill_reel_plan_is_near_the_best_of_a_dense_hill_grid(hill_speed_limited_plans):
    """The Hill reel plan against a dense grid of single arcs flown in Eq. 3.

    Independent of the planner's starts: 72 x 160 single arcs (theta0 x tension on) flown in
    Eq. 3 with the reel, screened by the same limits (length, keep-out, entry reel-in speed, the
    reel's tension floor). The planner's plan is feasible and within 2 % of the grid's best
    (measured: 2.460e6 against 2.4815e6, 0.991; the SQP polish runs on finite differences there).
    """
    ev = hill_speed_limited_plans[0].evaluation
    theta, t_on = np.meshgrid(
        np.linspace(-math.pi, math.pi, 72, endpoint=False), np.linspace(1500.0, 5390.0, 160)
    )
    p = HILL_SPEED_LIMITED
    m = hill_plan_metrics(
        theta.ravel(), t_on.ravel()[:, None], p.v0, p.tau_max, p.t_final, p.orbit, 100.0
    )
    ok = (
        (m.arc_max_separation.max(axis=1) <= 1.0e5)
        & (m.arc_min_separation.min(axis=1) >= p.side.keep_out_radius)
        & (m.arc_entry_reel_in_speed[:, 1] <= 100.0)
        & (m.arc_least_hold_tension[:, 1] >= REEL_TENSION_FLOOR * p.tau_max)
    )
    grid_best = np.max(np.where(ok, m.delta_e, -np.inf))
    assert hill_speed_limited_plans[0].feasible
    assert ev.delta_e >= 0.98 * grid_best
