"""The paper's Figures 3-6 recomputed: optimal families in T_f, plotted and tabulated.

Every family is computed with :func:`tether_planner.optimizer.family` (continuation
in T_f from the shortest release time, as the paper does). Each optimal plan is
also re-evaluated under the full Hill model (Eq. 3, gravity gradient kept on the
tension arcs) so the tables report how much Delta E the paper's model misses.

Outputs of :func:`write_figures` (all numbers in the units named in the headers):

``fig3_trajectories.png``, ``fig4_speeds.png``, ``fig5_apogee.png``,
``fig6_time_under_tension.png``
    The four figures (matplotlib, Agg backend: no display needed).
``figures.csv``
    One row per (tau_max, T_f): every number of Figs. 4-6 plus the plan, the
    Hill-model Delta E difference, the Pontryagin certificate (``pmp_*``) and the
    two-body model-validity check (``linear_model_*``).
``fig3_trajectories.csv``
    The sampled trajectories of Fig. 3 (rho, eta per sample, switching points flagged).
"""

from __future__ import annotations

import csv
import os
from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

from .errors import NumericalFailure
from .evaluation import evaluate
from .optimizer import family
from .orbit import EARTH_RADIUS
from .problem import LoftingProblem, SideConditions
from .trajectory import sample_states

PAPER_V0 = 10.0
PAPER_SIDE = SideConditions(keep_out_radius=0.0)
"""The paper's problem has no keep-out sphere: its short-T_f optima pass within 100 m of it."""
"""Ejection speed of all the paper's results (m/s)."""
PAPER_TAUS = (2.0, 5.0, 10.0)
"""Tether accelerations of Figs. 5 and 6 (m/s^2); Figs. 3 and 4 use the first."""
PAPER_T_FINALS = tuple(900.0 * k for k in range(1, 8))
"""Release times T_f: 15-min steps from 15 to 105 min (s)."""
PAPER_ORBIT_PERIOD = 5400.0
"""The paper's 90-min reference orbit (s)."""
TRAJECTORY_SAMPLES = 400
"""Samples per Fig. 3 trajectory."""


@dataclass(frozen=True)
class FamilyCase:
    """One optimal plan of a paper family and its Hill-model re-evaluation.

    Attributes
    ----------
    solution : PlanSolution
        The optimizer's result under the paper's model.
    delta_e_hill : float
        Delta E (Eq. 25) of the same plan propagated under the full Hill model (J/kg).
    """

    solution: object
    delta_e_hill: float

    @property
    def evaluation(self):
        """The plan's PlanEvaluation (paper model)."""
        return self.solution.evaluation


def paper_families(
    taus=PAPER_TAUS,
    t_finals=PAPER_T_FINALS,
    v0: float = PAPER_V0,
    orbit_period: float = PAPER_ORBIT_PERIOD,
    objective: str = "loft",
    progress: Callable = None,
) -> dict:
    """Optimal one-tension-arc families for each tau_max, with Hill re-evaluations.

    Parameters
    ----------
    taus : sequence of float
        Tether accelerations tau_max (m/s^2).
    t_finals : sequence of float
        Release times (s), in continuation order.
    v0 : float
        Ejection speed (m/s).
    orbit_period : float
        Reference orbit period (s).
    objective : {'loft', 'deorbit'}
    progress : callable, optional
        ``progress(done, total)`` after each plan, counting over all families.

    Returns
    -------
    dict
        tau_max -> list of FamilyCase, in the order of ``t_finals``.
    """
    t_finals = [float(t) for t in t_finals]
    total, out = len(taus) * len(t_finals), {}
    for k, tau in enumerate(taus):
        problem = LoftingProblem(
            v0=v0,
            tau_max=float(tau),
            t_final=t_finals[0],
            orbit_period=orbit_period,
            objective=objective,
            side=PAPER_SIDE,
        )
        step = (
            None if progress is None else (lambda i, n, sol, k=k: progress(k * n + i + 1, total))
        )
        solutions = family(problem, t_finals, progress=step)
        for t_f, s in zip(t_finals, solutions, strict=True):
            if s.evaluation is None:  # a figure cannot plot a plan the optimizer did not find
                raise NumericalFailure(
                    f"no plan for tau_max = {tau:g} m/s^2, T_f = {t_f:g} s: {s.message}"
                )
        out[float(tau)] = [FamilyCase(s, hill_delta_e(s)) for s in solutions]
    return out


def hill_delta_e(solution) -> float:
    """Delta E (J/kg) of a solution's plan propagated under the full Hill model (Eq. 3)."""
    e = solution.evaluation
    return evaluate(e.plan, replace(e.problem, model="hill")).delta_e


def trajectory(evaluation, samples: int = TRAJECTORY_SAMPLES):
    """Sampled path of one plan: times (s), states (n, 4) and the states at the switches."""
    plan, problem = evaluation.plan, evaluation.problem
    times = np.linspace(0.0, evaluation.t_final, samples)
    return (
        times,
        sample_states(plan, problem, times),
        sample_states(plan, problem, np.asarray(evaluation.switch_times)),
    )


SUMMARY_COLUMNS = (
    "tau_max_m_s2",
    "t_final_s",
    "status",
    "theta0_rad",
    "theta0_deg",
    "switch_time_s",
    "time_under_tension_s",
    "delta_e_j_kg",
    "delta_e_hill_j_kg",
    "delta_e_hill_minus_paper_j_kg",
    "delta_e_hill_relative_difference",
    "release_speed_m_s",
    "max_reel_in_speed_m_s",
    "release_cable_rate_m_s",
    "apogee_radius_m",
    "apogee_radius_earth_radii",
    "perigee_radius_m",
    "max_tether_length_m",
    "pmp_consistent_fraction",
    "pmp_switch_offset_s",
    "theta0_transversality_residual",
    "pmp_certified",
    "linear_model_error",
    "linear_model_valid",
)


def summary_rows(families: dict) -> list:
    """One dict per (tau_max, T_f) with the columns of SUMMARY_COLUMNS (SI units, plus degrees)."""
    rows = []
    for tau, cases in families.items():
        for case in cases:
            e, s = case.evaluation, case.solution
            rows.append(
                {
                    "tau_max_m_s2": tau,
                    "t_final_s": e.t_final,
                    "status": s.status,
                    "theta0_rad": e.theta0,
                    "theta0_deg": float(np.degrees(e.theta0)),
                    "switch_time_s": e.switch_times[0],
                    "time_under_tension_s": e.time_under_tension,
                    "delta_e_j_kg": e.delta_e,
                    "delta_e_hill_j_kg": case.delta_e_hill,
                    "delta_e_hill_minus_paper_j_kg": case.delta_e_hill - e.delta_e,
                    "delta_e_hill_relative_difference": (case.delta_e_hill - e.delta_e)
                    / abs(e.delta_e),
                    "release_speed_m_s": e.release_speed,
                    "max_reel_in_speed_m_s": e.max_reel_in_speed,
                    "release_cable_rate_m_s": e.release_cable_rate,
                    "apogee_radius_m": e.apogee_radius,
                    "apogee_radius_earth_radii": e.apogee_radius / EARTH_RADIUS,
                    "perigee_radius_m": e.perigee_radius,
                    "max_tether_length_m": e.max_tether_length,
                    "pmp_consistent_fraction": s.certificate.get("pmp_consistent_fraction"),
                    "pmp_switch_offset_s": _first(s.certificate.get("pmp_switch_offsets_s")),
                    "theta0_transversality_residual": s.certificate.get(
                        "theta0_transversality_residual"
                    ),
                    "pmp_certified": s.certificate.get("pmp_certified"),
                    "linear_model_error": s.extra.get("linear_model_error"),
                    "linear_model_valid": s.extra.get("linear_model_valid"),
                }
            )
    return rows


def _first(values):
    """The single switch's offset of a one-arc plan (None when the check found no crossing)."""
    return values[0] if values else None


def _write_csv(path: str, columns, rows) -> None:
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(columns))
        writer.writeheader()
        writer.writerows(rows)


def _pyplot():
    # Agg: the figures are files; no display is assumed.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _minutes(cases) -> np.ndarray:
    return np.array([c.evaluation.t_final for c in cases]) / 60.0


def plot_fig3(cases, path: str) -> list:
    """Fig. 3: optimal paths (eta right, rho up, vertical scale doubled), dots at switches.

    Returns the trajectory CSV rows (km, as plotted, and s).
    """
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(11, 6))
    rows = []
    for case in cases:
        e = case.evaluation
        times, states, switches = trajectory(e)
        label = f"T_f = {e.t_final / 60:.0f} min"
        (line,) = ax.plot(states[:, 1] / 1e3, states[:, 0] / 1e3, lw=1.2, label=label)
        ax.plot(switches[:, 1] / 1e3, switches[:, 0] / 1e3, "o", color=line.get_color(), ms=5)
        ax.annotate(
            f"{e.t_final / 60:.0f}",
            (states[-1, 1] / 1e3, states[-1, 0] / 1e3),
            fontsize=8,
            xytext=(3, 3),
            textcoords="offset points",
            color=line.get_color(),
        )
        for flag, ts, xs in ((0, times, states), (1, e.switch_times, switches)):
            rows += [
                {
                    "tau_max_m_s2": e.tau_max,
                    "t_final_s": e.t_final,
                    "t_s": float(t),
                    "eta_km": x[1] / 1e3,
                    "rho_km": x[0] / 1e3,
                    "switch_point": flag,
                }
                for t, x in zip(ts, xs, strict=True)
            ]
    ax.plot([0], [0], "k+", ms=10)
    ax.set_aspect(2.0)  # the paper doubles the vertical scale
    ax.set_xlabel("eta, along-track (km)")
    ax.set_ylabel("rho, radial up (km)  [vertical scale x2]")
    tau = cases[0].evaluation.tau_max
    ax.set_title(
        f"Fig. 3: optimal trajectories, v0 = {cases[0].evaluation.v0:g} m/s, tau+ = {tau:g} m/s^2 "
        "(dots: switching points, +: orbiter)",
        fontsize=10,
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return rows


def plot_fig4(cases, path: str) -> None:
    """Fig. 4: release speed V_f, max reel-in speed |r_dot_max| and |r_dot_f| vs T_f (km/s)."""
    plt = _pyplot()
    t = _minutes(cases)
    fig, ax = plt.subplots(figsize=(7, 5))
    ax.plot(t, [c.evaluation.release_speed / 1e3 for c in cases], "o-", label="release speed V_f")
    ax.plot(
        t,
        [c.evaluation.max_reel_in_speed / 1e3 for c in cases],
        "s-",
        label="max reel-in speed |r_dot_max|",
    )
    ax.plot(
        t,
        [abs(c.evaluation.release_cable_rate) / 1e3 for c in cases],
        "^-",
        label="cable speed at release |r_dot_f|",
    )
    ax.set_xlabel("final time T_f (min)")
    ax.set_ylabel("speed (km/s)")
    ax.set_title(
        f"Fig. 4: speeds, v0 = {cases[0].evaluation.v0:g} m/s, tau+ = "
        f"{cases[0].evaluation.tau_max:g} m/s^2"
    )
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _plot_vs_t_final(families: dict, path: str, value: Callable, ylabel: str, title: str) -> None:
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(7, 5))
    for tau, cases in families.items():
        ax.plot(
            _minutes(cases),
            [value(c.evaluation) for c in cases],
            "o-",
            label=f"tau+ = {tau:g} m/s^2",
        )
    ax.set_xlabel("final time T_f (min)")
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(True, alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def write_figures(out_dir: str, families: dict = None, progress: Callable = None) -> list:
    """Compute (unless given) the paper's families and write Figs. 3-6 and their CSVs.

    Parameters
    ----------
    out_dir : str
        Directory (created if missing).
    families : dict, optional
        Output of :func:`paper_families`; computed when omitted.
    progress : callable, optional
        Passed to :func:`paper_families`.

    Returns
    -------
    list of str
        Paths of the files written.
    """
    os.makedirs(out_dir, exist_ok=True)
    if families is None:
        families = paper_families(progress=progress)
    first = families[min(families)]
    paths = {
        name: os.path.join(out_dir, name)
        for name in (
            "fig3_trajectories.png",
            "fig4_speeds.png",
            "fig5_apogee.png",
            "fig6_time_under_tension.png",
            "figures.csv",
            "fig3_trajectories.csv",
        )
    }
    traj_rows = plot_fig3(first, paths["fig3_trajectories.png"])
    plot_fig4(first, paths["fig4_speeds.png"])
    v0 = first[0].evaluation.v0
    _plot_vs_t_final(
        families,
        paths["fig5_apogee.png"],
        lambda e: e.apogee_radius / EARTH_RADIUS,
        "apogee radius R_a (Earth radii)",
        f"Fig. 5: apogee radius, v0 = {v0:g} m/s",
    )
    _plot_vs_t_final(
        families,
        paths["fig6_time_under_tension.png"],
        lambda e: e.time_under_tension / 60.0,
        "time under acceleration T_f - T_sw (min)",
        f"Fig. 6: time under tension, v0 = {v0:g} m/s",
    )
    _write_csv(paths["figures.csv"], SUMMARY_COLUMNS, summary_rows(families))
    _write_csv(
        paths["fig3_trajectories.csv"],
        ("tau_max_m_s2", "t_final_s", "t_s", "eta_km", "rho_km", "switch_point"),
        traj_rows,
    )
    return list(paths.values())


__all__ = [
    "FamilyCase",
    "paper_families",
    "hill_delta_e",
    "trajectory",
    "summary_rows",
    "write_figures",
]
