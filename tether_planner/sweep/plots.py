"""Plots of a sweep (matplotlib, Agg backend): Delta E along an axis, and a Delta E heatmap.

Each point or cell is the best Delta E of a plan to fly (status OK or FEASIBLE) among the rows
sharing its coordinates (the other swept axes collapsed by taking the best). Coordinates with none
are drawn by status, never
left out: in the line plot as markers along the bottom edge (x INFEASIBLE, v NOT_CONVERGED, *
ERROR), in the heatmap as grey cells labelled INF, NC or ERR. For a limit where 0 means unlimited
(tether length, reel speed) the value 0 is drawn as a dashed horizontal line per series, not at x =
0.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ..errors import FLYABLE
from .pareto import group_key, group_label, score
from .spec import UNITS, UNLIMITED_WHEN_ZERO, input_column

STATUS_STYLE = {"INFEASIBLE": ("x", "INF"), "NOT_CONVERGED": ("v", "NC"), "ERROR": ("*", "ERR")}
"""Marker in the line plot and label in the heatmap of each non-OK status."""
MAX_PANELS = 12
"""Line plot panels (one per v0, T_f group) drawn at most; the others are listed in the title."""


def _axis_label(name: str, scale: float) -> str:
    unit = UNITS.get(name, "").replace("_s2", "/s^2").replace("_s", "/s")
    if scale == 1e3 and unit.startswith("m"):
        unit = "k" + unit
    return f"{name} ({unit})" if unit else name


def _scale(name: str, values) -> float:
    """Show lengths in km when they reach 10 km."""
    finite = [abs(v) for v in values if isinstance(v, (int, float)) and math.isfinite(v)]
    return 1e3 if UNITS.get(name, "").startswith("m") and finite and max(finite) >= 1e4 else 1.0


def cells(rows, keys: tuple) -> dict:
    """Map each coordinate (values of ``keys`` columns) to (best OK row or None.

    Statuses of its rows).
    """
    out = {}
    for row in rows:
        coord = tuple(row.get(k) for k in keys)
        best, statuses = out.get(coord, (None, set()))
        statuses.add(row.get("status"))
        s = score(row) if row.get("status") in FLYABLE else math.nan
        if math.isfinite(s) and (best is None or s < score(best)):
            best = row
        out[coord] = (best, statuses)
    return out


def _text(value) -> str:
    """An axis value as a label: numbers in %g, text and booleans as they are."""
    return str(value) if isinstance(value, (str, bool)) else f"{value:g}"


def _order(value):
    """Sort key of axis values: numbers by value, then text (objective, model, tension_arcs)."""
    return (1, 0.0, str(value)) if isinstance(value, str) else (0, float(value), "")


def _worst_status(statuses) -> str:
    for status in STATUS_STYLE:
        if status in statuses:
            return status
    return "ERROR"


def line_plot(rows, path, x: str, series=None) -> str:
    """Delta E (MJ/kg) against field ``x``.

    One line per value of field ``series``, one panel per group.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xc = input_column(x)
    sc = input_column(series) if series else None
    groups = sorted({group_key(r) for r in rows}, key=lambda k: tuple(map(str, k)))
    shown = groups[:MAX_PANELS]
    ncols = min(len(shown), 3)
    nrows = math.ceil(len(shown) / ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.2 * ncols, 3.9 * nrows), squeeze=False)
    kx = _scale(x, [r.get(xc) for r in rows])
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, key in zip(axes.flat, shown):  # noqa: B905 - more axes than groups: the rest hidden
        members = [r for r in rows if group_key(r) == key]
        table = cells(members, (sc, xc) if sc else (xc,))
        series_values = sorted({c[0] for c in table}, key=_order) if sc else [None]
        for j, s in enumerate(series_values):
            color = colors[j % len(colors)]
            coords = sorted((c for c in table if (c[0] == s if sc else True)), key=lambda c: c[-1])
            unit = _axis_label(series, 1.0).partition("(")[2].rstrip(")") if sc else ""
            label = f"{series} = {_text(s)} {unit}".rstrip() if sc else "Delta E"
            xs, ys = [], []
            for c in coords:
                best, statuses = table[c]
                xv = c[-1]
                if x in UNLIMITED_WHEN_ZERO and xv == 0:
                    if best is not None:
                        ax.axhline(best["delta_e_j_kg"] / 1e6, color=color, ls="--", lw=0.9)
                    continue
                if best is not None:
                    xs.append(xv / kx)
                    ys.append(best["delta_e_j_kg"] / 1e6)
                else:
                    marker = STATUS_STYLE[_worst_status(statuses)][0]
                    # One row per series along the bottom edge, so equal x of two series do not
                    # hide each other.
                    ax.plot(
                        [xv / kx],
                        [0.03 + 0.05 * j],
                        marker=marker,
                        color=color,
                        ls="none",
                        ms=7,
                        clip_on=False,
                        transform=ax.get_xaxis_transform(),
                    )
            ax.plot(xs, ys, "o-", color=color, label=label)
        ax.set_title(group_label(key), fontsize=9)
        ax.set_xlabel(_axis_label(x, kx))
        ax.set_ylabel("best OK Delta E (MJ/kg)")
        ax.grid(alpha=0.3)
    for ax in list(axes.flat)[len(shown) :]:
        ax.set_visible(False)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    from matplotlib.lines import Line2D

    handles += [
        Line2D([], [], marker=m, color="grey", ls="none") for m, _ in STATUS_STYLE.values()
    ]
    labels += [f"no OK plan: {s}" for s in STATUS_STYLE]
    if x in UNLIMITED_WHEN_ZERO:
        handles.append(Line2D([], [], color="grey", ls="--"))
        labels.append(f"{x} = 0 (unlimited)")
    fig.legend(handles, labels, loc="center right", fontsize=8, frameon=False)
    extra = (
        f" ({len(groups) - len(shown)} more groups not drawn)" if len(groups) > len(shown) else ""
    )
    fig.suptitle(f"Delta E vs {x}{extra}", fontsize=11)
    # Room on the right for the legend, whose width does not depend on the number of panels.
    fig.set_figwidth(fig.get_figwidth() + 2.6)
    fig.tight_layout(rect=(0, 0, 1 - 2.6 / fig.get_figwidth(), 0.97))
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return str(path)


def heatmap(rows, path, x: str, y: str) -> str:
    """Heatmap of the best OK Delta E (MJ/kg) over fields ``x`` and ``y``.

    The other axes are collapsed by taking the best.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = cells(rows, (input_column(y), input_column(x)))
    ys = sorted({c[0] for c in table}, key=_order)
    xs = sorted({c[1] for c in table}, key=_order)
    grid = np.full((len(ys), len(xs)), np.nan)
    for (yv, xv), (best, _) in table.items():
        if best is not None:
            grid[ys.index(yv), xs.index(xv)] = best["delta_e_j_kg"] / 1e6
    fig, ax = plt.subplots(
        figsize=(max(5.0, 0.65 * len(xs) + 2.5), max(3.5, 0.45 * len(ys) + 2.0))
    )
    ax.set_facecolor("0.85")  # the colour of a cell with no OK plan
    image = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap="viridis")
    fig.colorbar(image, ax=ax, label="best OK Delta E (MJ/kg)")
    annotate = len(xs) * len(ys) <= 400
    for (yv, xv), (best, statuses) in table.items():
        i, j = ys.index(yv), xs.index(xv)
        if best is None:
            ax.text(
                j,
                i,
                STATUS_STYLE[_worst_status(statuses)][1],
                ha="center",
                va="center",
                fontsize=7,
            )
        elif annotate:
            ax.text(j, i, f"{grid[i, j]:.2f}", ha="center", va="center", fontsize=6, color="w")
    kx, ky = _scale(x, xs), _scale(y, ys)

    def ticks(name, values, k):
        return [
            _text(v)
            if isinstance(v, (str, bool))
            else "unlim."
            if v == 0 and name in UNLIMITED_WHEN_ZERO
            else f"{v / k:g}"
            for v in values
        ]

    ax.set_xticks(range(len(xs)), ticks(x, xs, kx), rotation=45 if len(xs) > 8 else 0, fontsize=8)
    ax.set_yticks(range(len(ys)), ticks(y, ys, ky), fontsize=8)
    ax.set_xlabel(_axis_label(x, kx))
    ax.set_ylabel(_axis_label(y, ky))
    fixed = ", ".join(
        c[3:]
        for c in rows[0]
        if c.startswith("in_")
        and c not in (input_column(x), input_column(y))
        and len({r.get(c) for r in rows}) > 1
    )
    ax.set_title(
        f"Delta E over {x} and {y}"
        + (f" (best over {fixed})" if fixed else "")
        + "\nINF / NC / ERR: no OK plan (infeasible / not converged / error)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return str(path)


def write_plots(out_dir, rows, line: dict, heat: dict) -> list:
    """The line plot when ``line`` names x (and series), the heatmap when ``heat`` names x and y.

    Returns paths.
    """
    out_dir = Path(out_dir)
    paths = []
    if line:
        paths.append(
            line_plot(rows, out_dir / f"delta_e_vs_{line['x']}.png", line["x"], line.get("series"))
        )
    if heat:
        paths.append(
            heatmap(rows, out_dir / f"heatmap_{heat['x']}_{heat['y']}.png", heat["x"], heat["y"])
        )
    return paths
