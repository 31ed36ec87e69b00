"""Metrics records: what the batched evaluations of plans return, one array per quantity.

``evaluation.plan_metrics`` (the paper's model) and ``hill_arc.hill_plan_metrics`` (Eq. 3)
return a :class:`PlanMetrics`, ``hill_arc.hill_plan_metrics_gradient`` also its
:class:`PlanMetricsGradient`; the optimizer's release-only evaluation
(``optimize.model.PlanModel.metrics`` without the extremes) a :class:`ReleaseMetrics`.
Every field has the batch of n plans as its leading axis; :meth:`ReleaseMetrics.row` takes
one plan out of a batch. SI units throughout.

This module is part of the numeric core: no ROS.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np


@dataclass(frozen=True)
class ReleaseMetrics:
    """The release quantities of a batch of n plans.

    Attributes
    ----------
    release_state : ndarray, shape (n, 4)
        x(T_f) = [rho, eta, rho_dot, eta_dot] (m, m, m/s, m/s).
    delta_e : ndarray, shape (n,)
        Energy gain Delta E of Eq. 25 (J/kg).
    release_cable_rate : ndarray, shape (n,)
        r_dot at release (m/s), negative = reeling in.
    release_separation : ndarray, shape (n,)
        Separation r at release (m).
    """

    release_state: np.ndarray
    delta_e: np.ndarray
    release_cable_rate: np.ndarray
    release_separation: np.ndarray

    def row(self, j: int):
        """The record of plan j alone: every field indexed by j on its leading axis."""
        return type(self)(**{f.name: getattr(self, f.name)[j] for f in fields(self)})

    @classmethod
    def concatenate(cls, parts):
        """One record of the batches ``parts`` (records of this type), in order."""
        return cls(
            **{f.name: np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)}
        )


@dataclass(frozen=True)
class PlanMetrics(ReleaseMetrics):
    """The release quantities and the winch demands of a batch of n plans.

    Attributes
    ----------
    release_state, delta_e, release_cable_rate, release_separation
        As in :class:`ReleaseMetrics`.
    max_tether_length : ndarray, shape (n,)
        Largest separation r over the plan (m).
    max_reel_in_speed : ndarray, shape (n,)
        Largest reel-in speed -r_dot on the tension arcs (m/s), 0 when it never reels in.
    peak_reel_in_time : ndarray, shape (n,)
        When that peak occurs (s after ejection).
    peak_reel_in_radius : ndarray, shape (n,)
        Separation at that peak (m); Eq. 30's (h^2/tau)^(1/3) when it is interior.
    min_separation_under_tension : ndarray, shape (n,)
        Smallest r on the tension arcs (m; inf with none).
    min_separation_after_exit : ndarray, shape (n,)
        Smallest r once the payload has left the orbiter (m; the ejection instant excluded).
    arc_max_separation, arc_min_separation : ndarray, shape (n, k + 1)
        Per arc: its largest and smallest r (m; the first arc's smallest without the ejection
        instant), see ``trajectory.plan_extremes``.
    arc_max_reel_in_speed : ndarray, shape (n, k + 1)
        Per arc: its largest -r_dot (m/s; -inf on free arcs).
    arc_entry_reel_in_speed : ndarray, shape (n, k + 1)
        Per arc: -r_dot at its start (m/s; -inf on free arcs). A winch that reels at its speed
        limit (``LoftingProblem.reel_cap``) can meet every speed on a tension arc it enters
        within the limit, so that limit is imposed on this.
    arc_least_hold_tension : ndarray, shape (n, k + 1)
        Per arc: the least tension (m/s^2) its reels at the speed limit needed, tau_max where it
        has none. In Eq. 3 it can fall below 0 (a push: the tether would go slack and the
        payload outrun the winch), so the Hill model imposes it >= 0; in the paper model it is
        h^2 / r^3 > 0 and reported as tau_max.
    """

    max_tether_length: np.ndarray
    max_reel_in_speed: np.ndarray
    peak_reel_in_time: np.ndarray
    peak_reel_in_radius: np.ndarray
    min_separation_under_tension: np.ndarray
    min_separation_after_exit: np.ndarray
    arc_max_separation: np.ndarray
    arc_min_separation: np.ndarray
    arc_max_reel_in_speed: np.ndarray
    arc_entry_reel_in_speed: np.ndarray
    arc_least_hold_tension: np.ndarray


@dataclass(frozen=True)
class PlanMetricsGradient:
    """Gradients of a batch of n plans' metrics in the k + 1 variables [theta0, t_1..t_k].

    The fields the side conditions use, named as in :class:`PlanMetrics`, each with the variables
    as its last axis: the derivative in theta0 per rad, in the switching times t_i per s
    (:meth:`per_unit` rescales them). ``hill_arc.hill_plan_metrics_gradient`` returns it.

    Attributes
    ----------
    release_state : ndarray, shape (n, 4, k + 1)
        d x(T_f) / d z (m, m, m/s, m/s per rad / per s).
    delta_e : ndarray, shape (n, k + 1)
        d Delta E / d z (J/kg per rad / per s).
    release_cable_rate : ndarray, shape (n, k + 1)
        d r_dot(T_f) / d z (m/s per rad / per s).
    release_separation : ndarray, shape (n, k + 1)
        d r(T_f) / d z (m per rad / per s).
    arc_max_separation, arc_min_separation : ndarray, shape (n, k + 1 arcs, k + 1)
        Per arc: d (its largest / smallest r) / d z (m per rad / per s).
    arc_max_reel_in_speed : ndarray, shape (n, k + 1 arcs, k + 1)
        Per arc: d (its largest -r_dot) / d z (m/s per rad / per s); zero on free arcs (where the
        metric is -inf).
    """

    release_state: np.ndarray
    delta_e: np.ndarray
    release_cable_rate: np.ndarray
    release_separation: np.ndarray
    arc_max_separation: np.ndarray
    arc_min_separation: np.ndarray
    arc_max_reel_in_speed: np.ndarray

    def per_unit(self, units) -> "PlanMetricsGradient":
        """The gradients in variables measured in ``units`` (k + 1,).

        Variable j's column times units[j]: T_f for switching times given as fractions t/T_f.
        """
        return type(self)(**{f.name: getattr(self, f.name) * units for f in fields(self)})


@dataclass(frozen=True)
class PlanMetricsHessian(PlanMetricsGradient):
    """Hessians of a batch of n plans' metrics in the k + 1 variables [theta0, t_1..t_k].

    The fields of :class:`PlanMetricsGradient`, each with two variable axes last instead of one
    (units per rad^2, rad s, s^2); ``hill_arc.hill_plan_metrics_hessian`` returns it.
    """

    def per_unit(self, units) -> "PlanMetricsHessian":
        """The Hessians in variables measured in ``units`` (k + 1,): entry (i, j) times both."""
        both = np.outer(units, units)
        return type(self)(**{f.name: getattr(self, f.name) * both for f in fields(self)})
