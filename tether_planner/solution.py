"""Results: the evaluation of one plan and the optimizer's solution, with their JSON form.

JSON keys carry their SI unit as a suffix (``_s``, ``_m``, ``_m_s``, ``_rad``,
``_j_kg``). Non-finite numbers (an escaping payload's apogee) become ``null``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from .errors import PlanStatus
from .problem import RANGES, LoftingProblem, Plan, SideConditions
from .schema import EVALUATION_EXTRA_KEYS, EVALUATION_KEYS, key_map


def _json_number(value):
    # numpy scalars are not bool/int subclasses: np.bool_ would become 0.0/1.0 and
    # np.int64 a float; they keep their JSON kind here.
    if value is None:
        return None
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    value = float(value)
    return value if math.isfinite(value) else None


def _json_value(value):
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, (tuple, list)):
        return [_json_value(v) for v in value]
    if isinstance(value, dict):
        return {str(k): _json_value(v) for k, v in value.items()}
    if isinstance(value, str):
        return value
    return _json_number(value)


@dataclass(frozen=True)
class PlanEvaluation:
    """A plan (ejection angle and switching times) propagated to release.

    Attributes
    ----------
    theta0 : float
        Ejection angle theta_o of Eq. 23 (rad).
    switch_times : tuple of float
        Switching times, tension on at the 1st, off at the 2nd, ... (s after ejection).
    t_final : float
        Release time T_f (s).
    tau_max : float
        Tether acceleration on the tension arcs (m/s^2).
    v0 : float
        Ejection speed (m/s).
    model : str
        'paper' or 'hill'.
    orbit_period : float
        Reference orbit period (s).
    release_state : tuple of float
        [rho, eta, rho_dot, eta_dot] at T_f (m, m, m/s, m/s).
    delta_e : float
        Energy gain, Eq. 25 (J/kg).
    delta_e_exact : float
        Eq. 24 minus the circular orbit's energy (J/kg).
    release_speed : float
        Payload speed relative to the orbiter in nonrotating axes at release (m/s).
    max_reel_in_speed : float
        Largest -r_dot over the tension arcs (m/s); 0 when it never reels in.
    peak_reel_in_time : float
        When that peak occurs (s after ejection).
    peak_reel_in_radius : float
        Separation at that peak (m); Eq. 30's (h^2/tau)^(1/3) when it is interior.
    release_cable_rate : float
        r_dot at release (m/s), negative = reeling in.
    max_tether_length : float
        Largest separation r over the plan (m).
    release_separation : float
        Separation r at release (m).
    min_separation_under_tension : float
        Smallest r on the tension arcs (m).
    min_separation_after_exit : float
        Smallest r after ejection, the ejection instant itself excluded (m): the keep-out
        sphere of radius ``keep_out_radius`` holds when this is at least that radius.
    time_under_tension : float
        Total duration of the tension arcs (s).
    apogee_radius, perigee_radius : float
        Two-body apsis radii of the released payload (m); apogee inf when it escapes.
    reel_cap : float
        The reel-in speed (m/s) at which the tension arcs reel at the limit
        (``LoftingProblem.reel_cap``); 0 = full tension throughout every tension arc.
    reel_at_limit : tuple of (float, float)
        The stretches (start, end) (s after ejection) where the winch reels at ``reel_cap``
        with the tension h^2 / r^3 below tau_max (``evaluation.reel_stretches``).
    """

    theta0: float
    switch_times: tuple
    t_final: float
    tau_max: float
    v0: float
    model: str
    orbit_period: float
    release_state: tuple
    delta_e: float
    delta_e_exact: float
    release_speed: float
    max_reel_in_speed: float
    peak_reel_in_time: float
    peak_reel_in_radius: float
    release_cable_rate: float
    max_tether_length: float
    release_separation: float
    min_separation_under_tension: float
    min_separation_after_exit: float
    time_under_tension: float
    apogee_radius: float
    perigee_radius: float
    reel_cap: float = 0.0
    reel_at_limit: tuple = ()

    # attribute -> JSON key (tether_planner.schema holds the names, units and descriptions).
    _JSON_KEYS: ClassVar[dict] = key_map(EVALUATION_KEYS)
    _EXTRA_KEYS: ClassVar[dict] = key_map(EVALUATION_EXTRA_KEYS)

    @property
    def plan(self) -> Plan:
        """The evaluated plan: theta0 (rad) and the switching times (s)."""
        return Plan(self.theta0, self.switch_times)

    @property
    def problem(self) -> LoftingProblem:
        """The LoftingProblem the plan was evaluated in, as far as an evaluation records it.

        Its v0, tau_max, t_final, orbit_period and model, and the reel-in speed limit when the
        plan reels at it (``reel_cap``); the objective, the other side conditions and the
        masses, which an evaluation does not depend on, take their defaults.
        """
        # orbit_period is the orbit's own period, which rounding may put an ulp outside the
        # range of the period the orbit was built from (ReferenceOrbit.from_period admits that).
        low, high = RANGES["orbit_period"]
        return LoftingProblem(
            v0=self.v0,
            tau_max=self.tau_max,
            t_final=self.t_final,
            orbit_period=min(max(self.orbit_period, low), high),
            model=self.model,
            side=SideConditions(max_reel_speed=self.reel_cap),
        )

    def to_json_dict(self, extras: bool = False) -> dict:
        """The ``tether-plan evaluate --json`` object; ``extras`` adds the report-only keys."""
        keys = dict(self._JSON_KEYS, **(self._EXTRA_KEYS if extras else {}))
        return {key: _json_value(getattr(self, attr)) for attr, key in keys.items()}


@dataclass(frozen=True)
class PlanSolution:
    """An optimized plan.

    Attributes
    ----------
    evaluation : PlanEvaluation or None
        The plan and its metrics; None when the optimizer failed before it had a plan (status
        NOT_CONVERGED, the message says why): a failed plan carries no numbers to fly.
    objective : str
        'loft' or 'deorbit'.
    success : bool
        The optimizer converged (gradient of the Lagrangian small, steps small).
    feasible : bool
        Every imposed side condition holds within tolerance.
    status : PlanStatus
        OK, FEASIBLE, INFEASIBLE or NOT_CONVERGED (a ``str`` Enum: ``status == 'OK'`` holds for
        OK; FEASIBLE is a feasible plan whose local solver did not converge).
    message : str
        Human-readable outcome, naming the violated condition when infeasible.
    violated : tuple of str
        Names of the violated side conditions.
    nit, nfev : int
        Optimizer iterations and state evaluations (one per propagated plan).
    gradient_norm : float
        Norm of the (projected) gradient of Delta E at the result (J/kg per unit parameter).
    hessian_eigenvalues : tuple of float
        Eigenvalues of the (reduced) Hessian of Delta E at the result.
    local_optimum : bool
        The eigenvalues confirm a local maximum (loft) or minimum (deorbit).
    solve_time : float
        Wall time of the optimization alone (s).
    tension_arcs : int
        Number of tension arcs N of the returned plan.
    structures_tried : tuple of dict
        The arc structures the search evaluated, one dict per N: ``model`` (the model that made
        the record's numbers: a Hill plan's records are its Hill-model outcomes, except for the
        structures the Hill refinement did not reach, which keep the paper model's),
        ``tension_arcs`` (N),
        ``tension_arcs_in_use`` (N less the inner arcs that collapsed to the minimum length: the
        N-arc plan is then that simpler plan), ``delta_e_j_kg`` (J/kg), ``feasible``,
        ``converged``, ``certified``, ``max_tether_length_m`` (m), ``max_reel_in_speed_m_s``
        (m/s) and ``solve_time_s`` (s).
    certificate : dict
        Pontryagin check results (``pmp_*`` keys), empty when not computed.
    extra : dict
        Further report fields (model-validity check, fidelity comparison).
    """

    evaluation: PlanEvaluation
    objective: str
    success: bool
    feasible: bool
    status: str
    message: str
    violated: tuple = ()
    nit: int = 0
    nfev: int = 0
    gradient_norm: float = math.nan
    hessian_eigenvalues: tuple = ()
    local_optimum: bool = False
    solve_time: float = 0.0
    tension_arcs: int = 1
    structures_tried: tuple = ()
    certificate: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        object.__setattr__(self, "status", PlanStatus(self.status))
        if self.evaluation is None and self.status is not PlanStatus.NOT_CONVERGED:
            raise ValueError(f"a {self.status} plan must carry its evaluation")

    @property
    def converged(self) -> bool:
        """Alias of ``success`` under the CLI's name."""
        return self.success

    def to_json_dict(self) -> dict:
        """The ``tether-plan optimize --json`` object (also the service's message).

        Without an evaluation (a failed plan) the evaluation's keys are there, null.
        """
        if self.evaluation is None:
            keys = {**PlanEvaluation._JSON_KEYS, **PlanEvaluation._EXTRA_KEYS}
            out = dict.fromkeys(keys.values())
        else:
            out = self.evaluation.to_json_dict(extras=True)
        out.update(
            {
                "objective": self.objective,
                "converged": bool(self.success),
                "feasible": bool(self.feasible),
                "status": self.status.value,
                "iterations": int(self.nit),
                "evaluations": int(self.nfev),
                "gradient_norm": _json_number(self.gradient_norm),
                "hessian_eigenvalues": [_json_number(v) for v in self.hessian_eigenvalues],
                "local_optimum": bool(self.local_optimum),
                "solve_time_s": float(self.solve_time),
                "message": self.message,
                "violated": list(self.violated),
                "tension_arcs": int(self.tension_arcs),
                "structures_tried": [
                    {k: _json_value(v) for k, v in s.items()} for s in self.structures_tried
                ],
            }
        )
        out.update({k: _json_value(v) for k, v in self.certificate.items()})
        out.update({k: _json_value(v) for k, v in self.extra.items()})
        return out
