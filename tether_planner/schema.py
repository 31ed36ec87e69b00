"""One schema of the plan's JSON and report keys: name, unit and description.

The ``tether-plan evaluate --json`` / ``optimize --json`` objects, the ``~/plan``
response and the ``~/plan_report`` values all use these keys; the modules that write or
read them take the names from here (``solution.PlanEvaluation``, the planner node's report,
``trajectory_follower.PlannedValues``, the ``tether-demo`` report), and docs/interfaces.md's
key table is checked against it (test/test_schema.py). Units are SI; the key of a quantity
with a unit ends with it (``_s``, ``_m``, ``_m_s``, ``_m_s2``, ``_rad``, ``_j_kg``, ``_kg``,
``_hz``, ``_ns``).

Open-ended groups are not listed key by key: the Pontryagin certificate (``pmp_*``), the
constrained-optimality evidence (``kkt_*``) and the model-validity check (``two_body_*``,
``linear_model_*``); docs/interfaces.md names them.

This module is part of the numeric core: no ROS.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Key:
    """One JSON / report key.

    Attributes
    ----------
    name : str
        The key.
    unit : str
        SI unit of a number ('' for dimensionless numbers, flags, text and lists of
        mixed units).
    description : str
        What it is.
    attr : str
        The attribute of the Python object it comes from (PlanEvaluation, PlanSolution,
        the node's problem; ``plan_id`` the planner's id of the plan), '' when none.
    """

    name: str
    unit: str
    description: str
    attr: str = ""


EVALUATION_KEYS = (
    Key("theta0_rad", "rad", "ejection angle theta0 (Eq. 23)", "theta0"),
    Key(
        "switch_times_s",
        "s",
        "switching times after ejection: tension on, off, ...",
        "switch_times",
    ),
    Key("t_final_s", "s", "release time T_f after ejection", "t_final"),
    Key("tau_max_m_s2", "m/s^2", "tether acceleration on the tension arcs", "tau_max"),
    Key("v0_m_s", "m/s", "ejection speed", "v0"),
    Key("model", "", "paper or hill", "model"),
    Key(
        "release_state", "", "[rho m, eta m, rho_dot m/s, eta_dot m/s] at release", "release_state"
    ),
    Key("delta_e_j_kg", "J/kg", "energy gain Delta E (Eq. 25)", "delta_e"),
    Key("delta_e_exact_j_kg", "J/kg", "energy gain from Eq. 24", "delta_e_exact"),
    Key(
        "release_speed_m_s",
        "m/s",
        "payload speed relative to the orbiter at release",
        "release_speed",
    ),
    Key(
        "max_reel_in_speed_m_s",
        "m/s",
        "largest reel-in speed -r_dot on the tension arcs",
        "max_reel_in_speed",
    ),
    Key(
        "release_cable_rate_m_s",
        "m/s",
        "cable rate r_dot at release (negative: reeling in)",
        "release_cable_rate",
    ),
    Key("max_tether_length_m", "m", "largest separation r over the plan", "max_tether_length"),
    Key("time_under_tension_s", "s", "total duration of the tension arcs", "time_under_tension"),
    Key(
        "apogee_radius_m",
        "m",
        "apogee radius of the released payload (null: it escapes)",
        "apogee_radius",
    ),
    Key("perigee_radius_m", "m", "perigee radius of the released payload", "perigee_radius"),
)
"""``tether-plan evaluate --json``: a PlanEvaluation."""

EVALUATION_EXTRA_KEYS = (
    Key("orbit_period_s", "s", "period of the reference orbit", "orbit_period"),
    Key(
        "peak_reel_in_time_s", "s", "time of the peak reel-in speed (Eq. 30)", "peak_reel_in_time"
    ),
    Key(
        "peak_reel_in_radius_m", "m", "separation at the peak reel-in speed", "peak_reel_in_radius"
    ),
    Key("release_separation_m", "m", "separation r at release", "release_separation"),
    Key(
        "min_separation_under_tension_m",
        "m",
        "smallest separation on the tension arcs",
        "min_separation_under_tension",
    ),
    Key(
        "min_separation_after_exit_m",
        "m",
        "smallest separation after ejection",
        "min_separation_after_exit",
    ),
    Key(
        "reel_at_limit_s",
        "s",
        "[start, end] of each stretch where the winch reels at max_reel_speed "
        "(the tension that holds the reel-in speed, below tau_max)",
        "reel_at_limit",
    ),
)
"""The PlanEvaluation keys that ``optimize --json`` adds to those of ``evaluate --json``."""

SOLUTION_KEYS = (
    Key("objective", "", "loft or deorbit", "objective"),
    Key("converged", "", "the optimizer converged", "success"),
    Key("feasible", "", "every imposed side condition holds", "feasible"),
    Key("status", "", "OK, FEASIBLE, INFEASIBLE or NOT_CONVERGED", "status"),
    Key("iterations", "", "optimizer iterations", "nit"),
    Key("evaluations", "", "plans propagated", "nfev"),
    Key(
        "gradient_norm",
        "",
        "norm of the projected gradient (J/kg per unit parameter)",
        "gradient_norm",
    ),
    Key(
        "hessian_eigenvalues",
        "",
        "eigenvalues of the reduced Hessian of Delta E",
        "hessian_eigenvalues",
    ),
    Key("local_optimum", "", "the eigenvalues confirm a local optimum", "local_optimum"),
    Key("solve_time_s", "s", "wall time of the optimization", "solve_time"),
    Key("message", "", "outcome, naming a violated condition", "message"),
    Key("violated", "", "names of the violated side conditions", "violated"),
    Key("tension_arcs", "", "number of tension arcs N of the plan", "tension_arcs"),
    Key(
        "structures_tried", "", "one record per arc structure the search tried", "structures_tried"
    ),
)
"""The PlanSolution keys of ``optimize --json`` (after the evaluation's)."""

REPORT_KEYS = (
    Key("plan_id", "", "hex id of the plan (also in the ~/plan response)", "plan_id"),
    Key("reduced_mass_kg", "kg", "reduced mass M = m_p m_o / (m_p + m_o)", "reduced_mass"),
    Key("payload_mass_kg", "kg", "payload mass", "payload_mass"),
    Key("orbiter_mass_kg", "kg", "orbiter mass", "orbiter_mass"),
    Key("profile_rate_hz", "Hz", "winch-profile sample rate (after any decimation)"),
    Key("profile_decimated", "", "the profile was sampled below profile_rate to fit"),
    Key("profile_points", "", "points of the winch profile"),
    Key("published_time_ns", "ns", "node clock at publication, since the epoch"),
)
"""What the planner node's ``~/plan_report`` adds to the plan's JSON."""

KEYS = EVALUATION_KEYS + EVALUATION_EXTRA_KEYS + SOLUTION_KEYS + REPORT_KEYS
"""Every listed key, in document order."""

_BY_ATTR = {k.attr: k.name for k in KEYS if k.attr}


def json_key(attr: str) -> str:
    """The JSON key of a PlanEvaluation or PlanSolution attribute, or of a report quantity.

    For example ``theta0`` -> ``theta0_rad``, ``tension_arcs`` -> ``tension_arcs``,
    ``reduced_mass`` -> ``reduced_mass_kg``.
    """
    return _BY_ATTR[attr]


def key_map(keys) -> dict:
    """``{attr: name}`` of ``keys`` (the form the writers iterate over)."""
    return {k.attr: k.name for k in keys}
