"""The ``tether-plan`` command line.

Subcommands are registered by small functions (``register_*``) listed in
:data:`SUBCOMMANDS`; each adds its parser and sets ``handler`` to a function
``handler(args) -> int``. Bad arguments exit with status 2 and one line on stderr
naming the argument and its valid range, never a traceback.
"""

from __future__ import annotations

import argparse
import json
import math
import sys

from .errors import FLYABLE, InvalidProblem
from .evaluation import evaluate
from .optimizer import family, plan
from .problem import (
    DEFAULT_KEEP_OUT_RADIUS,
    DEFAULT_MAX_SOLVE_TIME,
    MAX_EXTRA_STARTS,
    MAX_TENSION_ARCS,
    MODELS,
    OBJECTIVES,
    RANGES,
    Plan,
    check_extra_starts,
    check_range,
    check_tension_arcs,
    problem_from_mapping,
)
from .progress import Progress
from .two_body import LINEAR_MODEL_TOLERANCE

THETA0_RANGE = (-100.0, 100.0)
"""Accepted ejection angles (rad), as in :func:`tether_planner.evaluation.evaluate`."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse parser whose errors are one line on stderr and exit status 2."""

    def error(self, message):
        """Exit with status 2 after ``prog: error: message`` on one line of stderr."""
        self.exit(2, f"{self.prog}: error: {' '.join(str(message).split())}\n")


def ranged_float(name: str, low: float, high: float):
    """Argparse type: a finite float in [low, high]; the error names ``name`` and the range."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"{name} must be a number in [{low:g}, {high:g}], got {text!r}"
            ) from None
        try:
            return check_range(name, value, low, high)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc)) from exc

    parse.__name__ = name  # argparse names the type in its own messages
    return parse


def finite_float(name: str, what: str):
    """Argparse type: a finite float; ``what`` describes the valid range in the error."""

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"{name} must be {what}, got {text!r}")
        return value

    parse.__name__ = name
    return parse


def add_ranged_argument(parser, name: str, text: str, after: str = "", **kwargs) -> None:
    """``--name`` (underscores as dashes) parsed by :func:`ranged_float` over ``RANGES[name]``.

    Its help is ``text``, the range, ``after`` and the default when there is one.
    """
    low, high = RANGES[name]
    default = kwargs.get("default")
    help_text = f"{text}, in [{low:g}, {high:g}]{after}"
    if default is not None:
        help_text += f" (default {default:g})"
    parser.add_argument(
        "--" + name.replace("_", "-"), type=ranged_float(name, low, high), help=help_text, **kwargs
    )


def add_mission_arguments(parser: argparse.ArgumentParser, t_final: bool = True) -> None:
    """--v0, --tau-max, --t-final (unless ``t_final`` is False), --orbit-period and --model."""
    add_ranged_argument(parser, "v0", "ejection speed v0 (m/s)", required=True)
    add_ranged_argument(parser, "tau_max", "tether acceleration tau_max (m/s^2)", required=True)
    if t_final:
        add_ranged_argument(parser, "t_final", "release time T_f (s)", required=True)
    add_ranged_argument(parser, "orbit_period", "reference orbit period (s)", default=5400.0)
    parser.add_argument(
        "--model",
        default="paper",
        choices=MODELS,
        help="'paper': analytic arcs; 'hill': Eq. 3 integrated numerically (default paper)",
    )


def register_evaluate(subparsers) -> None:
    """``tether-plan evaluate``: propagate one given plan to release and print its metrics."""
    p = subparsers.add_parser(
        "evaluate",
        help="evaluate one plan (ejection angle and switching times)",
        description="Propagate a plan to release and print its release state and metrics.",
    )
    add_mission_arguments(p)
    p.add_argument(
        "--theta0",
        required=True,
        type=ranged_float("theta0", *THETA0_RANGE),
        help="ejection angle theta0 (rad), Eq. 23; 0 = rearward, -pi/2 = upward",
    )
    p.add_argument(
        "--switch-times",
        required=True,
        nargs="+",
        type=finite_float("switch_times", "finite numbers in (0, t_final] s"),
        help="switching times (s), strictly increasing in (0, T_f]; tension on at the 1st, off at "
        "the 2nd, ... (2N - 1 times for N tension arcs ending at release)",
    )
    p.add_argument(
        "--json", action="store_true", help="print one JSON object (SI units) instead of a table"
    )
    p.set_defaults(handler=run_evaluate, prog=p.prog)


def run_evaluate(args) -> int:
    """Handler of ``evaluate``; ValueError from the core becomes a one-line error (status 2)."""
    try:
        result = evaluate(Plan(args.theta0, args.switch_times), problem_from_mapping(vars(args)))
    except ValueError as exc:
        prefix = "argument --switch-times: " if str(exc).startswith("switch_times") else ""
        return usage_error(args, prefix + str(exc))
    if args.json:
        print(json.dumps(result.to_json_dict(), allow_nan=False))
    else:
        print(evaluation_table(result))
    return 0


def usage_error(args, message: str) -> int:
    """Print ``prog: error: message`` on one line to stderr; return exit status 2."""
    print(f"{args.prog}: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


def _number(value: float, digits: int) -> str:
    if math.isinf(value):
        return "inf" if value > 0 else "-inf"
    return f"{value:.{digits}f}"


def evaluation_table(ev) -> str:
    """The plan's metrics as an aligned table with units (angles also in degrees)."""
    rho, eta, rho_dot, eta_dot = ev.release_state
    apogee = _number(ev.apogee_radius, 0) + (" (escapes)" if math.isinf(ev.apogee_radius) else "")
    rows = [
        ("model", ev.model, ""),
        ("orbit period", _number(ev.orbit_period, 1), "s"),
        ("ejection speed v0", _number(ev.v0, 4), "m/s"),
        ("tether acceleration tau_max", _number(ev.tau_max, 4), "m/s^2"),
        ("release time T_f", _number(ev.t_final, 3), "s"),
        (
            "ejection angle theta0",
            _number(ev.theta0, 6),
            f"rad  ({math.degrees(ev.theta0):.3f} deg)",
        ),
        ("switching times", ", ".join(_number(t, 3) for t in ev.switch_times), "s"),
        ("time under tension", _number(ev.time_under_tension, 3), "s"),
        ("release rho (radial, up)", _number(rho, 3), "m"),
        ("release eta (along-track)", _number(eta, 3), "m"),
        ("release rho_dot", _number(rho_dot, 4), "m/s"),
        ("release eta_dot", _number(eta_dot, 4), "m/s"),
        ("energy gain Delta E (Eq. 25)", _number(ev.delta_e, 3), "J/kg"),
        ("energy gain exact (Eq. 24)", _number(ev.delta_e_exact, 3), "J/kg"),
        ("release speed", _number(ev.release_speed, 4), "m/s"),
        ("max reel-in speed", _number(ev.max_reel_in_speed, 4), "m/s"),
        (
            "cable rate at release",
            _number(ev.release_cable_rate, 4),
            "m/s (negative = reeling in)",
        ),
        ("max tether length", _number(ev.max_tether_length, 3), "m"),
        ("apogee radius", apogee, "m"),
        ("perigee radius", _number(ev.perigee_radius, 0), "m"),
    ]
    width = max(len(name) for name, _, _ in rows)
    value_width = max(len(value) for _, value, _ in rows)
    return "\n".join(
        f"{name:<{width}}  {value:>{value_width}}  {unit}".rstrip() for name, value, unit in rows
    )


def tension_arcs_type(text: str):
    """Argparse type: an integer N in [1, MAX_TENSION_ARCS] or 'auto'."""
    try:
        return check_tension_arcs("auto" if text == "auto" else int(text))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"tension_arcs must be an integer in [1, {MAX_TENSION_ARCS}] or 'auto', got {text!r}"
        ) from None


def add_planning_arguments(parser: argparse.ArgumentParser) -> None:
    """--objective, --tension-arcs and the side conditions (``optimize`` and ``family``)."""
    parser.add_argument(
        "--objective",
        default="loft",
        choices=OBJECTIVES,
        help="'loft' maximises Delta E (Eq. 25), 'deorbit' minimises it (default loft)",
    )
    parser.add_argument(
        "--tension-arcs",
        default=1,
        type=tension_arcs_type,
        help=f"the best plan with at most N tension arcs, "
        f"N in [1, {MAX_TENSION_ARCS}]; 'auto' searches "
        f"N = 1..{MAX_TENSION_ARCS} (default 1)",
    )
    parser.add_argument(
        "--zero-release-cable-rate",
        action="store_true",
        help="impose r_dot(T_f) = 0 (no incoming cable after release)",
    )
    parser.add_argument("--release-tangent", action="store_true", help="impose rho_dot(T_f) = 0")
    limits = (
        ("min_release_separation", "m", "minimum payload-orbiter distance at release"),
        ("max_tether_length", "m", "maximum tether length over the plan; 0 = unlimited"),
        ("max_reel_speed", "m/s", "maximum reel-in speed at the winch; 0 = unlimited"),
        ("min_tension_separation", "m", "minimum separation while under tension"),
    )
    for name, unit, what in limits:
        add_ranged_argument(parser, name, f"{what} ({unit})", default=0.0)
    parser.add_argument(
        "--no-reel-at-limit",
        dest="reel_at_limit",
        action="store_false",
        help="with --max-reel-speed, keep full tension on every tension arc and stay under the "
        "limit (default: the winch reels at the limit where full tension would exceed it, with "
        "the tension that holds the reel-in speed)",
    )
    add_ranged_argument(
        parser,
        "keep_out_radius",
        "radius of the sphere around the orbiter the payload never re-enters once it has left it "
        "(m)",
        after="; 0 = none",
        default=DEFAULT_KEEP_OUT_RADIUS,
    )
    add_ranged_argument(
        parser,
        "max_solve_time",
        "planning time budget per plan (s)",
        after=": the structure search returns the best feasible plan found within it",
        default=DEFAULT_MAX_SOLVE_TIME,
    )
    parser.add_argument(
        "--extra-starts",
        default=0,
        type=extra_starts_type,
        help=f"more local runs per arc structure after the search, in [0, {MAX_EXTRA_STARTS}] (a "
        "Hill plan also that many from plans screened in Eq. 3): each structure keeps the better "
        "plan, at about 0.1 s a run per structure in the paper model, 1-3 s in Eq. 3 (default 0)",
    )


def extra_starts_type(text: str) -> int:
    """Argparse type: an integer in [0, MAX_EXTRA_STARTS]."""
    try:
        return check_extra_starts(int(text))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"extra_starts must be an integer in [0, {MAX_EXTRA_STARTS}], got {text!r}"
        ) from None


def register_optimize(subparsers) -> None:
    """``tether-plan optimize``: the optimal plan for one mission."""
    p = subparsers.add_parser(
        "optimize",
        help="optimal ejection angle and switching times for one mission",
        description="Optimize the plan (Delta E, Eq. 25) and print it with its metrics. "
        "Exit status 0 for a feasible plan (status OK, or FEASIBLE: the best "
        "plan found, its local solver not converged), 1 otherwise.",
    )
    add_mission_arguments(p)
    add_planning_arguments(p)
    p.add_argument(
        "--json", action="store_true", help="print one JSON object (SI units) instead of a table"
    )
    p.set_defaults(handler=run_optimize, prog=p.prog)


def run_optimize(args) -> int:
    """Handle ``optimize``: 0 for a feasible plan (OK or FEASIBLE), 1 if not, 2 if refused.

    Not feasible: infeasible or not converged.
    """
    try:
        problem = problem_from_mapping(vars(args))
    except InvalidProblem as exc:  # a rule across arguments (argparse checked each one alone)
        return usage_error(args, str(exc))
    solution = plan(problem)
    if args.json:
        print(json.dumps(solution.to_json_dict(), allow_nan=False))
    else:
        print(solution_table(solution))
    return 0 if solution.status in FLYABLE else 1


def two_body_summary(extra: dict) -> str:
    """The two-body check of a plan (``two_body.plan_validity``'s record) in one line."""
    if "linear_model_error" not in extra:
        return f"not done ({extra.get('two_body_error', 'no plan')})"
    verdict = "confirms" if extra["linear_model_valid"] else "does NOT confirm"
    return (
        f"{verdict} the model's Delta E: {extra['two_body_delta_e_j_kg']:.6g} J/kg in the "
        f"two-body flight, {100.0 * extra['linear_model_error']:.3g} % off "
        f"(tolerance {100.0 * LINEAR_MODEL_TOLERANCE:g} %)"
    )


def solution_table(solution) -> str:
    """The plan's metrics (:func:`evaluation_table`) followed by the optimizer's report."""
    eig = ", ".join(f"{v:.4g}" for v in solution.hessian_eigenvalues) or "none"
    rows = [
        ("objective", solution.objective),
        ("status", solution.status),
        ("converged", str(solution.converged).lower()),
        ("feasible", str(solution.feasible).lower()),
        ("verified local optimum", str(solution.local_optimum).lower()),
        ("two-body check", two_body_summary(solution.extra or {})),
        ("tension arcs", str(solution.tension_arcs)),
        ("iterations", str(solution.nit)),
        ("state evaluations", str(solution.nfev)),
        ("gradient norm", f"{solution.gradient_norm:.3g} (J/kg; parameters in rad and s)"),
        ("Hessian eigenvalues", eig + " (J/kg; parameters in rad and s)"),
        ("solve time", f"{solution.solve_time:.4f} s"),
        ("message", solution.message),
    ]
    width = max(len(name) for name, _ in rows)
    report = "\n".join(f"{n:<{width}}  {v}" for n, v in rows)
    if solution.evaluation is None:  # the optimizer failed before it had a plan
        return "no plan\n" + report
    return evaluation_table(solution.evaluation) + "\n" + report


T_FINAL_MIN_RANGE = tuple(t / 60.0 for t in RANGES["t_final"])
"""Accepted release times of ``family`` (min)."""


def register_family(subparsers) -> None:
    """``tether-plan family``: optimal plans along T_f by continuation."""
    p = subparsers.add_parser(
        "family",
        help="optimal plans for several release times (continuation in T_f)",
        description="One optimal plan per T_f, each warm-started from the previous "
        "(the paper's continuation). Progress bar on stderr. Exit status 0 "
        "when every plan is feasible (OK or FEASIBLE), 1 otherwise.",
    )
    add_mission_arguments(p, t_final=False)
    p.add_argument(
        "--t-final-min",
        required=True,
        nargs="+",
        type=ranged_float("t_final_min", *T_FINAL_MIN_RANGE),
        help="release times T_f (min), in [%g, %g], visited in the given order"
        % T_FINAL_MIN_RANGE,
    )
    add_planning_arguments(p)
    p.add_argument(
        "--json",
        action="store_true",
        help="JSON Lines: one `optimize --json` object per T_f, one per line, in order",
    )
    p.add_argument("--no-progress", action="store_true", help="do not draw the progress bar")
    p.set_defaults(handler=run_family, prog=p.prog)


def run_family(args) -> int:
    """Handler of ``family``: a table (or JSON Lines) with one row per T_f."""
    t_finals = [60.0 * t for t in args.t_final_min]
    try:
        problem = problem_from_mapping(vars(args), t_final=t_finals[0])
    except InvalidProblem as exc:
        return usage_error(args, str(exc))

    bar = Progress(len(t_finals), enabled=not args.no_progress)

    def report(i, n, sol):
        bar.update(i + 1, f"{i + 1}/{n} T_f = {args.t_final_min[i]:g} min")

    solutions = family(problem, t_finals, progress=report)
    bar.close()
    if args.json:
        for sol in solutions:
            print(json.dumps(sol.to_json_dict(), allow_nan=False))
    else:
        print(family_table(solutions, t_finals))
    return 0 if all(s.status in FLYABLE for s in solutions) else 1


FAMILY_COLUMNS = (
    ("status", lambda s: s.status),
    ("theta0(deg)", lambda s: f"{math.degrees(s.evaluation.theta0):.2f}"),
    ("switch_times(s)", lambda s: " ".join(f"{t:.1f}" for t in s.evaluation.switch_times)),
    ("DeltaE(J/kg)", lambda s: f"{s.evaluation.delta_e:.5g}"),
    ("V_f(m/s)", lambda s: f"{s.evaluation.release_speed:.1f}"),
    ("reel_max(m/s)", lambda s: f"{s.evaluation.max_reel_in_speed:.1f}"),
    ("r_dot_f(m/s)", lambda s: f"{s.evaluation.release_cable_rate:.1f}"),
    ("tether(m)", lambda s: f"{s.evaluation.max_tether_length:.0f}"),
    ("apogee(m)", lambda s: _number(s.evaluation.apogee_radius, 0)),
)
"""Columns of the ``family`` table after T_f: header (unit) and formatter of a PlanSolution
(only ``status`` for a failed plan, which has no evaluation: the others show ``-``)."""


def family_table(solutions, t_finals) -> str:
    """One aligned row per solution, its T_f (s) first, then the FAMILY_COLUMNS."""

    def row(s, t_f):
        cells = [
            fmt(s) if s.evaluation is not None or name == "status" else "-"
            for name, fmt in FAMILY_COLUMNS
        ]
        return [f"{t_f / 60:g}", *cells]

    header = ["T_f(min)", *(name for name, _ in FAMILY_COLUMNS)]
    cells = [header] + [row(s, t) for s, t in zip(solutions, t_finals, strict=True)]
    widths = [max(len(r[j]) for r in cells) for j in range(len(header))]
    return "\n".join("  ".join(c.rjust(w) for c, w in zip(r, widths, strict=True)) for r in cells)


def register_figures(subparsers) -> None:
    """``tether-plan figures``: the paper's Figures 3-6 as PNGs with their CSVs."""
    p = subparsers.add_parser(
        "figures",
        help="reproduce the paper's Figures 3-6 (PNG) and their numbers (CSV)",
        description="v0 = 10 m/s, tau_max = 2 (and 5, 10 for Figs. 5, 6) m/s^2, 90-min "
        "orbit, T_f = 15, 30, ..., 105 min; also each plan's Delta E under "
        "the full Hill model. Progress bar on stderr.",
    )
    p.add_argument("--out", required=True, help="output directory (created if missing)")
    p.add_argument("--no-progress", action="store_true", help="do not draw the progress bar")
    p.set_defaults(handler=run_figures, prog=p.prog)


def run_figures(args) -> int:
    """Handler of ``figures``: writes the files and prints their paths, one per line."""
    from .figures import write_figures  # matplotlib is only needed here

    bar = None

    def report(done, total):
        nonlocal bar
        bar = bar or Progress(total, enabled=not args.no_progress)
        bar.update(done, f"{done}/{total} plans")

    try:
        paths = write_figures(args.out, progress=report)
    except OSError as exc:
        return usage_error(args, f"argument --out: cannot write to {args.out!r}: {exc.strerror}")
    finally:
        if bar is not None:
            bar.close()
    print("\n".join(paths))
    return 0


def chunk_size_type(text: str):
    """Argparse type: plans per task, an integer in [1, 100000], or 'auto'."""
    if text == "auto":
        return None
    try:
        value = int(text)
    except ValueError:
        value = 0
    if not 1 <= value <= 100000:
        raise argparse.ArgumentTypeError(
            f"chunk_size must be an integer in [1, 100000] or 'auto', got {text!r}"
        )
    return value


def register_sweep(subparsers) -> None:
    """``tether-plan sweep``: a trade study, one plan per case of a SPEC, resumable, on Dask."""
    p = subparsers.add_parser(
        "sweep",
        help="trade study: one plan per case of a SPEC (YAML/TOML), on Dask",
        description="Plan every case of SPEC (fixed values and swept axes of any problem "
        "field, SI units; see tether_planner/sweep/spec.py and config/"
        "trade_study.yaml) into DIR: sweep.parquet and sweep.csv, one row per "
        "plan, written as chunks finish; rerun to resume (rows present are "
        "skipped). Then the Pareto fronts and plots (as `pareto DIR`). "
        "Progress with plans/s and ETA on stderr. Exit status 0 when every "
        "case has its row (whatever the plans' status), 1 when interrupted "
        "or a chunk failed for good (rerun to resume), 2 for a bad SPEC.",
    )
    p.add_argument("spec", metavar="SPEC", help="sweep specification (.yaml, .yml or .toml)")
    p.add_argument(
        "--out", required=True, metavar="DIR", help="output directory (created if missing)"
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="address of an existing Dask scheduler (tcp://host:port); default: a local cluster "
        "of "
        "worker processes on 127.0.0.1",
    )
    p.add_argument(
        "--workers",
        type=int,
        default=None,
        metavar="N",
        help="worker processes of the local cluster (default: one per core); 0 = plan in this "
        "process, no Dask",
    )
    p.add_argument(
        "--chunk-size",
        type=chunk_size_type,
        default=None,
        metavar="N",
        help="plans per Dask task, in [1, 100000], or 'auto' (default: each task about 0.5 s of "
        "work)",
    )
    p.add_argument(
        "--no-pareto", action="store_true", help="write the rows only (no fronts, no plots)"
    )
    p.add_argument("--no-progress", action="store_true", help="do not draw the progress bar")
    p.set_defaults(handler=run_sweep_command, prog=p.prog)


def run_sweep_command(args) -> int:
    """Handle ``sweep``; a bad SPEC or DIR exits 2 with one line naming the field or reason."""
    from pathlib import Path

    from .sweep import DaskEngine, SerialEngine, SpecError, StoreError, load_spec, run_sweep
    from .sweep.engine import EngineError
    from .sweep.store import CSV_NAME, PARQUET_NAME
    from .sweep.study import write_report

    if args.workers is not None and not 0 <= args.workers <= 4096:
        return usage_error(
            args,
            f"argument --workers: workers must be an integer in [0, 4096], got {args.workers}",
        )
    try:
        spec = load_spec(args.spec)
    except SpecError as exc:
        return usage_error(args, f"SPEC {args.spec}: {exc}")
    if args.workers == 0:
        engine = SerialEngine(args.chunk_size)
    else:
        try:
            import distributed  # noqa: F401
        except ImportError:
            return usage_error(
                args,
                "Dask distributed is not installed (pip install dask distributed); "
                "--workers 0 plans in this process without it",
            )
        engine = DaskEngine(args.scheduler, args.workers, args.chunk_size)
    try:
        result = run_sweep(spec, args.out, engine, show_progress=not args.no_progress)
        paths = [] if args.no_pareto else write_report(args.out)
    except StoreError as exc:
        return usage_error(args, f"argument --out: {exc}")
    except (EngineError, KeyboardInterrupt) as exc:
        reason = str(exc) or "interrupted; the rows written so far are kept, and a rerun resumes"
        print(f"{args.prog}: {reason}", file=sys.stderr)
        return 1
    print(
        f"{result.rows} rows in {args.out} ({result.planned} planned in {result.seconds:.1f} s, "
        f"{result.plans_per_second:.1f} plans/s; {result.skipped} already there)"
    )
    print("\n".join([str(Path(args.out) / name) for name in (PARQUET_NAME, CSV_NAME)] + paths))
    return 0


def register_pareto(subparsers) -> None:
    """``tether-plan pareto``: Pareto fronts and plots of a sweep's output directory."""
    p = subparsers.add_parser(
        "pareto",
        help="Pareto fronts and plots of a sweep's output directory",
        description="Non-dominated plans (Delta E up; tether length, peak reel-in speed, "
        "tension down) per (v0, T_f) into DIR/pareto.csv and .parquet, counts "
        "per status in DIR/pareto_summary.json, and the plots: Delta E vs an "
        "axis per series, and a heatmap over two axes (non-OK cells marked).",
    )
    p.add_argument("dir", metavar="DIR", help="output directory of `tether-plan sweep`")
    p.add_argument("--line-x", metavar="FIELD", help="x axis of the line plot (a swept field)")
    p.add_argument("--series", metavar="FIELD", help="one line per value of this swept field")
    p.add_argument("--heatmap", nargs=2, metavar=("X", "Y"), help="the heatmap's two swept fields")
    p.set_defaults(handler=run_pareto, prog=p.prog)


def run_pareto(args) -> int:
    """Handler of ``pareto``: prints the written paths."""
    from .sweep import SpecError, StoreError
    from .sweep.study import write_report

    line = {k: v for k, v in (("x", args.line_x), ("series", args.series)) if v}
    heat = dict(zip(("x", "y"), args.heatmap, strict=True)) if args.heatmap else None
    try:
        paths = write_report(args.dir, line=line, heatmap=heat)
    except (SpecError, StoreError) as exc:
        return usage_error(args, str(exc))
    print("\n".join(paths))
    return 0


SUBCOMMANDS = (
    register_evaluate,
    register_optimize,
    register_family,
    register_figures,
    register_sweep,
    register_pareto,
)
"""Registration functions, one per subcommand, called in order by :func:`build_parser`."""


def build_parser() -> ArgumentParser:
    """The ``tether-plan`` parser with every subcommand of :data:`SUBCOMMANDS`."""
    parser = ArgumentParser(
        prog="tether-plan", description="Optimal tether-lofting plans (SI units)."
    )
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for register in SUBCOMMANDS:
        register(subparsers)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``tether-plan`` console script; returns the exit status."""
    parser = build_parser()
    argv = sys.argv[1:] if argv is None else list(argv)
    for arg in argv:
        # argparse (3.11) drops a "--" value: "--v0=--" would reach the
        # handler as v0 = [], unchecked.
        if arg.startswith("--") and arg.endswith("=--"):
            print(
                f"{parser.prog}: error: argument {arg[:-3]}: expected a value, got '--'",
                file=sys.stderr,
            )
            return 2
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse's own exits: --help (0) and usage errors (2)
        return exc.code if isinstance(exc.code, int) else 0
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
