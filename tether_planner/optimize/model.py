"""Batched evaluation of plans for the optimizer: Delta E and the side-condition quantities.

One ``PlanModel`` per problem evaluates any batch of decision vectors z (see
``decision``) in one call of the compiled arc kernels, and counts the plans it
evaluated (``nfev``). ``side_conditions`` turns the problem's limits into
constraint functions c(metrics) >= 0 (or == 0) on those batched metrics.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..evaluation import plan_metrics
from ..hill_arc import (
    ACCURATE,
    SCREENING,
    hill_plan_metrics,
    hill_plan_metrics_gradient,
    hill_plan_metrics_hessian,
    hill_release_hessian,
    hill_release_sensitivity,
    hill_release_states,
)
from ..metrics import ReleaseMetrics
from ..orbit import delta_e, delta_e_gradient, delta_e_hessian_in
from ..problem import LoftingProblem
from ..trajectory import fly_to_release, release_quantities
from .decision import split


class BudgetSpent(Exception):
    """Raised by a PlanModel evaluation once its ``spent`` callable says the budget is used up."""


BUDGET_BATCH = 32
"""Most plans per Hill-model evaluation under a time budget (``PlanModel.spent`` set).

The budget is polled between batches, and a Hill plan of 90 min near the keep-out sphere costs 1-2
ms. Measured, tau 5 / 90 min / 20 km, auto with a 0.05-s budget: the Hill refinement's 656-plan
single-arc screen in one batch ended the plan at 0.58 s, in parts of 32 at 0.055 s."""


REEL_TENSION_FLOOR = 0.01
"""Least tension on a reel at the speed limit in Eq. 3, as a fraction of tau_max.

Unbounded, the Hill optimum of tau 2 / 90 min / 100 km / 100 m/s starts its reel where the
tension that holds r_dot is 0: the tether all but slack, and the simulated winch, whose
controller switches to following the length at zero commanded tension, failed on it
(``test_reel_at_limit``). A floor keeps the tether taut with margin."""


RECENT_PLANS = 8
"""Single plans whose metrics a PlanModel keeps (:meth:`PlanModel.metrics`)."""


class PlanModel:
    """Batched evaluation of Delta E (Eq. 25) and the side-condition quantities of vectors z.

    ``spent`` (optional, settable) is polled before every batch: once it returns True each
    evaluation raises BudgetSpent, so a solver of any depth stops within one batch.
    ``observer`` (optional, settable) is called as observer(z, metrics) with every batch
    evaluated with all its metrics (``need_all``): every row is a plan, whatever the solver
    that asked for it does next. ``extrapolated`` (default True): the SQP polish
    Richardson-extrapolates its finite-difference derivatives (``local._constraint_derivatives``);
    False for the paper-model search that only seeds a Hill plan (see ``planning._plan``).
    ``runs`` holds the results of this model's SLSQP runs by start (see ``local._slsqp``).
    The metrics of the last RECENT_PLANS single plans are kept: asked again, :meth:`metrics`
    returns them without flying the plan (nor counting it, nor polling ``spent``).
    """

    def __init__(
        self, problem: LoftingProblem, spent: Callable[[], bool] = None, extrapolated: bool = True
    ):
        self.problem = problem
        self.orbit = problem.orbit
        self.nfev = 0
        self.spent = spent
        self.extrapolated = extrapolated
        self.observer = None
        self.runs = {}
        self._recent = {}

    def for_problem(self, problem: LoftingProblem) -> "PlanModel":
        """A model of another problem (a continuation step) with this one's settings.

        The same budget poll and derivative setting; it counts its own evaluations.
        """
        return PlanModel(problem, spent=self.spent, extrapolated=self.extrapolated)

    def _count(self, n: int) -> None:
        if self.spent is not None and self.spent():
            raise BudgetSpent()
        self.nfev += n

    def metrics(self, z, need_all: bool, screening: bool = False):
        """The metrics of the rows of z.

        A ``PlanMetrics`` (``evaluation.plan_metrics`` or ``hill_arc.hill_plan_metrics``) when
        ``need_all``, else a ``ReleaseMetrics`` (the release quantities alone, cheaper).
        ``screening``: only to rank the plans (``starts``): the Hill model flies them at
        ``hill_arc.SCREENING`` tolerances, and the observer does not see them (its plans are
        plans at the model's accuracy); the paper model's arcs are exact either way.
        """
        if screening and self.problem.model == "hill":
            return self._evaluate(z, need_all, screening)
        if np.ndim(z) == 2 and len(z) == 1:
            # The chosen plan is measured again by each stage that reports on it (its side
            # conditions, its record, the solution), a Hill plan for a compiled integration each.
            key = (need_all, np.asarray(z, dtype=float).tobytes())
            if key not in self._recent:
                if len(self._recent) >= RECENT_PLANS:
                    del self._recent[next(iter(self._recent))]
                self._recent[key] = self._evaluate(z, need_all)
            elif need_all and self.observer is not None:
                self.observer(np.atleast_2d(z), self._recent[key])
            return self._recent[key]
        return self._evaluate(z, need_all)

    def _evaluate(self, z, need_all: bool, screening: bool = False):
        """:meth:`metrics`, evaluated."""
        hill = self.problem.model == "hill"
        if self.spent is not None and hill and np.ndim(z) == 2 and len(z) > BUDGET_BATCH:
            # A batch cannot be interrupted: under a budget, long Hill batches go in parts.
            parts = [
                self.metrics(z[i : i + BUDGET_BATCH], need_all, screening)
                for i in range(0, len(z), BUDGET_BATCH)
            ]
            return type(parts[0]).concatenate(parts)
        theta0, u = split(z)
        p, t_f = self.problem, self.problem.t_final
        tolerances = SCREENING if screening else ACCURATE  # screening: Hill only (metrics)
        self._count(theta0.size)
        if need_all:
            if hill:
                m = hill_plan_metrics(
                    theta0, u * t_f, p.v0, p.tau_max, t_f, self.orbit, p.reel_cap, tolerances
                )
            else:
                m = plan_metrics(theta0, u * t_f, p.v0, p.tau_max, t_f, self.orbit, p.reel_cap)
            if self.observer is not None and not screening:
                self.observer(np.atleast_2d(z), m)
            return m
        if hill:
            release = hill_release_states(
                theta0, u * t_f, p.v0, p.tau_max, t_f, self.orbit.omega, p.reel_cap, tolerances
            )
            gain, rate, sep = release_quantities(release, self.orbit)
        else:
            release, gain, rate, sep = fly_to_release(
                theta0, u * t_f, p.v0, p.tau_max, t_f, self.orbit, p.reel_cap, extremes=False
            )
        return ReleaseMetrics(
            release_state=release, delta_e=gain, release_cable_rate=rate, release_separation=sep
        )

    def energy_gain(self, z, screening: bool = False):
        """Delta E (J/kg, Eq. 25) of every row of z, without the other metrics.

        ``screening`` as in :meth:`metrics`.
        """
        p, t_f = self.problem, self.problem.t_final
        if p.model == "hill":
            return self.metrics(z, need_all=False, screening=screening).delta_e
        theta0, u = split(z)
        self._count(theta0.size)
        return fly_to_release(
            theta0, u * t_f, p.v0, p.tau_max, t_f, self.orbit, p.reel_cap, extremes=False
        )[1]

    @property
    def exact_gradient(self) -> bool:
        """True when the exact derivatives are available.

        :meth:`energy_gradient`, :meth:`energy_hessian` and :meth:`metrics_gradient`: the
        Hill model, whose tension arcs integrate their variational equations (the paper model's
        gradient is taken by finite differences, and so is a Hill plan's that may reel at the speed
        limit: its reels do not carry the variational equations).
        """
        return self.problem.model == "hill" and self.problem.reel_cap <= 0.0

    def _require_exact_gradient(self) -> None:
        if not self.exact_gradient:
            raise ValueError(
                "exact gradients need the Hill model without reels at the speed limit "
                f"(model {self.problem.model!r}, reel_cap {self.problem.reel_cap:g} m/s)"
            )

    def energy_gradient(self, z):
        """Delta E (J/kg, Eq. 25) and its gradient in z of every row of z (Hill model only).

        d Delta E / d z = (d Delta E / d x(T_f)) (d x(T_f) / d z): the first factor is
        ``orbit.delta_e_gradient``, the second the release Jacobian of
        ``hill_arc.hill_release_sensitivity`` (one integration of each tension arc with its
        variational equations); the switching columns are per s, so they are scaled by T_f for
        z's fractions of T_f. Returns (values (m,), gradients (m, n): J/kg per rad, per unit of
        t/T_f).
        """
        self._require_exact_gradient()
        theta0, u = split(z)
        p, t_f = self.problem, self.problem.t_final
        self._count(theta0.size)
        sensitivity = hill_release_sensitivity(
            theta0, u * t_f, p.v0, p.tau_max, t_f, self.orbit.omega
        )
        release = sensitivity.release_state
        grad = np.einsum("mi,mij->mj", delta_e_gradient(release, self.orbit), sensitivity.jacobian)
        grad[:, 1:] *= t_f
        return delta_e(release, self.orbit), grad

    def energy_hessian(self, z):
        """Delta E (J/kg, Eq. 25), its gradient and its Hessian in z of every row of z (Hill only).

        With S = d x(T_f)/d z and T = d^2 x(T_f)/d z^2 (``hill_arc.hill_release_hessian``: one
        integration of each tension arc with the first- and second-order variational equations),
        d^2 Delta E/d z^2 = S^T E'' S + sum_r E'_r T[r] (``orbit.delta_e_hessian_in``); z's
        switching entries are fractions of T_f, so their rows and columns are scaled by T_f.
        Returns (values (m,), gradients (m, n), Hessians (m, n, n)), J/kg per rad and per unit of
        t/T_f.
        """
        self._require_exact_gradient()
        theta0, u = split(z)
        p, t_f = self.problem, self.problem.t_final
        self._count(theta0.size)
        second = hill_release_hessian(theta0, u * t_f, p.v0, p.tau_max, t_f, self.orbit.omega)
        release, jacobian = second.release_state, second.jacobian
        per_unit = np.r_[1.0, np.full(u.shape[1], t_f)]
        grad = np.einsum("mi,mij->mj", delta_e_gradient(release, self.orbit), jacobian) * per_unit
        curvature = delta_e_hessian_in(release, jacobian, second.hessian, self.orbit)
        return delta_e(release, self.orbit), grad, curvature * np.outer(per_unit, per_unit)

    def metrics_hessian(self, z):
        """All the metrics of the rows of z, their gradients and their Hessians in z (Hill only).

        ``hill_arc.hill_plan_metrics_hessian``: one integration of each tension arc with the
        first- and second-order variational equations (the extremes' by the envelope theorem and
        the motion of an extreme inside an arc); the metrics and gradients are
        :meth:`metrics_gradient`'s. Per rad and per unit of t/T_f, as there. Returns
        (PlanMetrics, PlanMetricsGradient, PlanMetricsHessian).
        """
        self._require_exact_gradient()
        theta0, u = split(z)
        p, t_f = self.problem, self.problem.t_final
        self._count(theta0.size)
        m, gradient, hessian = hill_plan_metrics_hessian(
            theta0, u * t_f, p.v0, p.tau_max, t_f, self.orbit
        )
        if self.observer is not None:
            self.observer(np.atleast_2d(z), m)
        per_unit = np.r_[1.0, np.full(u.shape[1], t_f)]
        return m, gradient.per_unit(per_unit), hessian.per_unit(per_unit)

    def metrics_gradient(self, z):
        """All the metrics of the rows of z and their gradients in z (Hill model only).

        ``hill_arc.hill_plan_metrics_gradient``: one integration of each tension arc with its
        variational equations gives the extremes and, by the envelope theorem, their gradients;
        the switching columns are per s, so they are scaled by T_f for z's fractions of T_f.
        Returns (PlanMetrics, PlanMetricsGradient per rad and per unit of t/T_f); the conditions
        take their values from the first and their gradients (``Condition.gradient``) from the
        second.
        """
        self._require_exact_gradient()
        theta0, u = split(z)
        p, t_f = self.problem, self.problem.t_final
        self._count(theta0.size)
        m, gradient = hill_plan_metrics_gradient(theta0, u * t_f, p.v0, p.tau_max, t_f, self.orbit)
        if self.observer is not None:
            self.observer(np.atleast_2d(z), m)
        return m, gradient.per_unit(np.r_[1.0, np.full(u.shape[1], t_f)])


@dataclass(frozen=True)
class Condition:
    """One side condition c >= 0 ('ineq') or == 0 ('eq'), in units of ``scale``.

    c = slope * quantity + offset is affine in one metric: the record's ``field`` (column
    ``column`` of it, when given). A ``PlanMetricsGradient`` has the fields of a ``PlanMetrics``
    with the variables as an extra last axis, so the same pick gives the metric's values from the
    one, (n,), and its gradients from the other, (n, k + 1). A limit on the path is imposed arc by
    arc (``arc`` is the arc's index, and the column of the per-arc field), since each arc's
    extreme is smooth in the plan where the whole plan's extreme, their maximum, has kinks.
    """

    name: str
    kind: str
    field: str
    scale: float
    slope: float = 1.0
    offset: float = 0.0
    arc: int = None
    column: int = None
    unit: str = "m"
    """Unit of c and of ``scale``."""

    def quantity(self, record) -> np.ndarray:
        """The metric the condition limits, of each plan of a metrics (or gradient) record."""
        x = getattr(record, self.field)
        return x if self.column is None else x[:, self.column]

    def value(self, metrics) -> np.ndarray:
        """The condition's c at each plan of a ``PlanMetrics`` (or ``ReleaseMetrics``), (n,)."""
        return self.slope * self.quantity(metrics) + self.offset

    def gradient(self, gradients) -> np.ndarray:
        """dc/dz of each plan of a ``PlanMetricsGradient`` batch, shape (n, k + 1)."""
        return self.slope * self.quantity(gradients)

    @property
    def needs_extremes(self) -> bool:
        """True when the condition depends on more than the release state."""
        return self.arc is not None

    @property
    def label(self) -> str:
        """The name, with the arc for a per-arc condition."""
        return self.name if self.arc is None else f"{self.name} (arc {self.arc})"


class ConditionTable:
    """c / scale of every condition of a tuple, from a batch's metrics in one operation per field.

    The same numbers as ``c.value(m) / c.scale`` condition by condition (the same operations on
    each element), without the per-condition Python calls: a line search evaluates one plan at a
    time, and with a dozen or more per-arc conditions those calls cost more than the plan.
    """

    def __init__(self, conditions):
        self.conditions = tuple(conditions)
        self.is_eq = np.array([c.kind == "eq" for c in self.conditions], dtype=bool)
        by_field = {}
        for i, c in enumerate(self.conditions):
            by_field.setdefault(c.field, []).append(i)
        self._groups = []
        for field, rows in by_field.items():
            picked = [self.conditions[i] for i in rows]
            columns = None if picked[0].column is None else np.array([c.column for c in picked])
            coefficients = (
                np.array([[getattr(c, a)] for c in picked]) for a in ("slope", "offset", "scale")
            )
            self._groups.append((field, np.array(rows), columns, *coefficients))

    def scaled(self, metrics) -> np.ndarray:
        """Each condition's c / scale (rows) at each plan (columns) of the record, (q, n)."""
        out = np.empty((len(self.conditions), np.shape(metrics.delta_e)[0]))
        for field, rows, columns, slope, offset, scale in self._groups:
            x = getattr(metrics, field)
            picked = x[None, :] if columns is None else x[:, columns].T
            out[rows] = (slope * picked + offset) / scale
        return out

    def scaled_gradients(self, gradients) -> np.ndarray:
        """d(c / scale)/dz of each condition at each plan of a gradient record, (q, n, k + 1).

        Of a Hessian record (``PlanMetricsHessian``) the Hessians, (q, n, k + 1, k + 1): c is
        affine in its metric, so its derivatives of any order are the metric's times the slope.
        """
        out = np.empty((len(self.conditions), *np.shape(gradients.delta_e)))
        for field, rows, columns, slope, _, scale in self._groups:
            x = getattr(gradients, field)
            picked = x[None] if columns is None else np.moveaxis(x[:, columns], 1, 0)
            trailing = (1,) * (picked.ndim - 2)
            per_row = slope.reshape(slope.shape + trailing), scale.reshape(scale.shape + trailing)
            out[rows] = per_row[0] * picked / per_row[1]
        return out

    def violation(self, scaled) -> np.ndarray:
        """Each condition's violation (in units of its scale, >= 0) at each plan, (q, n).

        From :meth:`scaled`: |c| of an equality, max(-c, 0) of an inequality.
        """
        return np.where(self.is_eq[:, None], np.abs(scaled), np.maximum(-scaled, 0.0))

    def worst_violation(self, scaled) -> np.ndarray:
        """Largest violation (in units of the scales, >= 0) of each plan, from :meth:`scaled`."""
        return self.violation(scaled).max(axis=0, initial=0.0)


def _per_arc(
    name: str,
    n_arcs: int,
    field: str,
    slope: float,
    limit: float,
    tension_only: bool = False,
    unit: str = "m",
) -> list:
    """One condition slope * (field[:, i] - limit) >= 0 per arc i, in ``unit``.

    Per tension arc only when ``tension_only``.
    """
    return [
        Condition(
            name,
            "ineq",
            field,
            limit,
            slope=slope,
            offset=-slope * limit,
            arc=i,
            column=i,
            unit=unit,
        )
        for i in range(2 * n_arcs)
        if i % 2 or not tension_only
    ]


def side_conditions(problem: LoftingProblem, n_arcs: int) -> tuple:
    """The imposed side conditions of an N-tension-arc plan as functions of the batched metrics."""
    s = problem.side
    out = []
    if s.zero_release_cable_rate:
        out.append(
            Condition("zero_release_cable_rate", "eq", "release_cable_rate", 1.0, unit="m/s")
        )
    if s.release_tangent:
        out.append(Condition("release_tangent", "eq", "release_state", 1.0, column=2, unit="m/s"))
    if s.min_release_separation > 0:
        out.append(
            Condition(
                "min_release_separation",
                "ineq",
                "release_separation",
                s.min_release_separation,
                offset=-s.min_release_separation,
            )
        )
    if s.max_tether_length > 0:
        out += _per_arc(
            "max_tether_length",
            n_arcs,
            "arc_max_separation",
            -1.0,
            s.max_tether_length,
        )
    if s.max_reel_speed > 0:
        # A winch that reels at its limit (reel_cap) meets any speed on an arc it enters within
        # it; the limit on the arc's largest speed would be active, with a zero gradient, on
        # every arc it caps, and would hold the plans back at the edge of capping.
        out += _per_arc(
            "max_reel_speed",
            n_arcs,
            "arc_entry_reel_in_speed" if problem.reel_cap > 0 else "arc_max_reel_in_speed",
            -1.0,
            s.max_reel_speed,
            tension_only=True,
            unit="m/s",
        )
        if problem.reel_cap > 0 and problem.model == "hill":
            # A reel at the limit in Eq. 3 can need a push (the Coriolis and gravity-gradient
            # terms): the tension that holds r_dot must keep the tether taut on every reel.
            # Named for the parameter that asks for the reels; in units of tau_max.
            floor = REEL_TENSION_FLOOR * problem.tau_max
            out += [
                Condition(
                    "reel_at_limit",
                    "ineq",
                    "arc_least_hold_tension",
                    problem.tau_max,
                    offset=-floor,
                    arc=i,
                    column=i,
                    unit="m/s^2",
                )
                for i in range(1, 2 * n_arcs, 2)
            ]
    if s.min_tension_separation > 0:
        out += _per_arc(
            "min_tension_separation",
            n_arcs,
            "arc_min_separation",
            1.0,
            s.min_tension_separation,
            tension_only=True,
        )
    if s.keep_out_radius > 0:
        out += _per_arc(
            "keep_out_radius",
            n_arcs,
            "arc_min_separation",
            1.0,
            s.keep_out_radius,
        )
    return tuple(out)


def violations(conditions, values) -> dict:
    """Violation (>= 0, in units of the scale) of each side condition, the worst over its arcs.

    ``values`` holds c / scale of each condition at one plan.
    """
    out = {}
    for c, v in zip(conditions, values, strict=True):
        out[c.name] = max(out.get(c.name, 0.0), float(-v if c.kind == "ineq" else abs(v)), 0.0)
    return out


def needs_extremes(conditions) -> bool:
    """True when a condition needs the arcs' extremes (``PlanModel.metrics(need_all=True)``)."""
    return any(c.needs_extremes for c in conditions)


def total_violation(conditions, metrics) -> np.ndarray:
    """Sum over the conditions of each row's violation in units of the condition's scale (>= 0)."""
    table = ConditionTable(conditions)
    # Summed row after row from 0, as the conditions come: the same sums as one by one.
    out = np.zeros(np.shape(metrics.delta_e))
    for row in table.violation(table.scaled(metrics)):
        out = out + row
    return out
