"""Pareto fronts of a sweep: the plans no other plan beats on every objective, per (v0, T_f).

Objectives (:data:`OBJECTIVES`): Delta E up (down for ``objective: deorbit``), and down: the tether
length the plan needs (its largest separation, m), its peak reel-in speed (m/s) and its tension
(tau_max, m/s^2: the tension per unit payload mass on the tension arcs). Only plans with status OK
compete; the others are counted per status in the summary, and shown as such in the plots, not
dropped silently.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import FLYABLE

OBJECTIVES = (
    ("delta_e_j_kg", "up"),
    ("max_tether_length_m", "down"),
    ("max_reel_in_speed_m_s", "down"),
    ("in_tau_max_m_s2", "down"),
)
"""(row column, direction) of each objective; Delta E's direction flips for deorbit plans."""
GROUP_BY = ("in_v0_m_s", "in_t_final_s", "in_objective")
"""One front per (v0, T_f); per objective too, since a loft and a deorbit plan do not compete."""
STATUSES = ("OK", "FEASIBLE", "INFEASIBLE", "NOT_CONVERGED", "ERROR")
PARETO_CSV, PARETO_PARQUET, SUMMARY_JSON = "pareto.csv", "pareto.parquet", "pareto_summary.json"


def non_dominated(costs) -> np.ndarray:
    """Mask of the rows of ``costs`` (n, k), all minimized, that no other row dominates.

    Row a dominates b when a <= b everywhere and a < b somewhere; equal rows do not dominate each
    other, so both stay. Rows are visited in lexicographic order, where a dominator always comes
    first, and checked against the front so far: O(n x front size).
    """
    costs = np.asarray(costs, dtype=float)
    keep = np.zeros(len(costs), dtype=bool)
    front = []
    for i in np.lexsort(costs.T[::-1]):
        c = costs[i]
        if front:
            f = costs[front]
            if np.any(np.all(f <= c, axis=1) & np.any(f < c, axis=1)):
                continue
        front.append(i)
        keep[i] = True
    return keep


def score(row) -> float:
    """Delta E as a cost to minimize (J/kg): -Delta E for loft, Delta E for deorbit.

    nan when missing.
    """
    value = row.get("delta_e_j_kg")
    if value is None or not math.isfinite(value):
        return math.nan
    return -value if row.get("in_objective", "loft") == "loft" else value


def costs(row) -> list:
    """The row's objectives as costs (all minimized), in :data:`OBJECTIVES` order.

    nan when one is missing.
    """
    out = [score(row)]
    for name, _ in OBJECTIVES[1:]:
        value = row.get(name)
        out.append(math.nan if value is None else float(value))
    return out


def group_key(row) -> tuple:
    """The row's front: its values of :data:`GROUP_BY`."""
    return tuple(row.get(name) for name in GROUP_BY)


def group_label(key) -> str:
    """Readable name of a front, e.g. ``v0 = 10 m/s, T_f = 30 min, loft``."""
    v0, t_final, objective = key
    return f"v0 = {v0:g} m/s, T_f = {t_final / 60:g} min, {objective}"


def fronts(rows) -> tuple:
    """Pareto fronts of ``rows`` (dicts), as (front rows, summary).

    Each front row gains ``pareto_group``, its group's label.

    The summary maps each group label to its count of rows per status, the count of OK or
    FEASIBLE rows with a missing objective, and the front's size.
    """
    groups = {}
    for row in rows:
        groups.setdefault(group_key(row), []).append(row)
    front_rows, summary = [], {}
    for key in sorted(groups, key=lambda k: tuple(map(str, k))):
        members = groups[key]
        label = group_label(key)
        counts = {s: sum(r.get("status") == s for r in members) for s in STATUSES}
        ok = [r for r in members if r.get("status") in FLYABLE]  # OK or FEASIBLE: plans to fly
        matrix = np.array([costs(r) for r in ok], dtype=float).reshape(len(ok), len(OBJECTIVES))
        complete = np.all(np.isfinite(matrix), axis=1)
        candidates = [r for r, c in zip(ok, complete, strict=True) if c]
        keep = non_dominated(matrix[complete])
        chosen = [r for r, k in zip(candidates, keep, strict=True) if k]
        front_rows += [dict(r, pareto_group=label) for r in chosen]
        summary[label] = dict(
            counts, ok_missing_objective=int((~complete).sum()), front=len(chosen)
        )
    return front_rows, summary


def write_pareto(out_dir, rows) -> list:
    """Write pareto.csv, pareto.parquet and pareto_summary.json into ``out_dir``.

    Returns their paths.
    """
    import pyarrow as pa

    from .store import write_json, write_table

    out_dir = Path(out_dir)
    front_rows, summary = fronts(rows)
    table = (
        pa.Table.from_pylist(front_rows)
        if front_rows
        else pa.table({"pareto_group": pa.array([], pa.string())})
    )
    paths = [out_dir / PARETO_CSV, out_dir / PARETO_PARQUET, out_dir / SUMMARY_JSON]
    write_table(paths[0], table)
    write_table(paths[1], table)
    write_json(
        paths[2],
        {
            "objectives": [f"{name} {direction}" for name, direction in OBJECTIVES],
            "group_by": list(GROUP_BY),
            "groups": summary,
        },
    )
    return [str(p) for p in paths]
