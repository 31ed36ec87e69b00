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

from .evaluation import evaluate
from .problem import MODELS, RANGES, check_range

THETA0_RANGE = (-100.0, 100.0)
"""Accepted ejection angles (rad), as in :func:`tether_planner.evaluation.evaluate`."""


class ArgumentParser(argparse.ArgumentParser):
    """argparse parser whose errors are one line on stderr and exit status 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {' '.join(str(message).split())}\n")


def ranged_float(name: str, low: float, high: float):
    """argparse type: a finite float in [low, high]; the error names ``name`` and the range."""
    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name} must be a number in [{low:g}, {high:g}], got {text!r}")
        try:
            return check_range(name, value, low, high)
        except ValueError as exc:
            raise argparse.ArgumentTypeError(str(exc))
    parse.__name__ = name  # argparse names the type in its own messages
    return parse


def finite_float(name: str, what: str):
    """argparse type: a finite float; ``what`` describes the valid range in the error."""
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


def add_mission_arguments(parser: argparse.ArgumentParser) -> None:
    """--v0, --tau-max, --t-final, --orbit-period and --model (shared by the subcommands)."""
    parser.add_argument("--v0", required=True, type=ranged_float("v0", *RANGES["v0"]),
                        help="ejection speed v0 (m/s), in [%g, %g]" % RANGES["v0"])
    parser.add_argument("--tau-max", required=True, type=ranged_float("tau_max", *RANGES["tau_max"]),
                        help="tether acceleration tau_max (m/s^2), in [%g, %g]" % RANGES["tau_max"])
    parser.add_argument("--t-final", required=True, type=ranged_float("t_final", *RANGES["t_final"]),
                        help="release time T_f (s), in [%g, %g]" % RANGES["t_final"])
    parser.add_argument("--orbit-period", default=5400.0,
                        type=ranged_float("orbit_period", *RANGES["orbit_period"]),
                        help="reference orbit period (s), in [%g, %g] (default 5400)" % RANGES["orbit_period"])
    parser.add_argument("--model", default="paper", choices=MODELS,
                        help="'paper': analytic arcs; 'hill': Eq. 3 integrated numerically (default paper)")


def register_evaluate(subparsers) -> None:
    """``tether-plan evaluate``: propagate one given plan to release and print its metrics."""
    p = subparsers.add_parser("evaluate", help="evaluate one plan (ejection angle and switching times)",
                              description="Propagate a plan to release and print its release state and metrics.")
    add_mission_arguments(p)
    p.add_argument("--theta0", required=True, type=ranged_float("theta0", *THETA0_RANGE),
                   help="ejection angle theta0 (rad), Eq. 23; 0 = rearward, -pi/2 = upward")
    p.add_argument("--switch-times", required=True, nargs="+",
                   type=finite_float("switch_times", "finite numbers in (0, t_final] s"),
                   help="switching times (s), strictly increasing in (0, T_f]; tension on at the 1st, off at "
                        "the 2nd, ... (2N - 1 times for N tension arcs ending at release)")
    p.add_argument("--json", action="store_true", help="print one JSON object (SI units) instead of a table")
    p.set_defaults(handler=run_evaluate, prog=p.prog)


def run_evaluate(args) -> int:
    """Handler of ``evaluate``; ValueError from the core becomes a one-line error (status 2)."""
    try:
        result = evaluate(args.theta0, args.switch_times, v0=args.v0, tau_max=args.tau_max,
                          t_final=args.t_final, orbit_period=args.orbit_period, model=args.model)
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
        ("ejection angle theta0", _number(ev.theta0, 6), f"rad  ({math.degrees(ev.theta0):.3f} deg)"),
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
        ("cable rate at release", _number(ev.release_cable_rate, 4), "m/s (negative = reeling in)"),
        ("max tether length", _number(ev.max_tether_length, 3), "m"),
        ("apogee radius", apogee, "m"),
        ("perigee radius", _number(ev.perigee_radius, 0), "m"),
    ]
    width = max(len(name) for name, _, _ in rows)
    value_width = max(len(value) for _, value, _ in rows)
    return "\n".join(f"{name:<{width}}  {value:>{value_width}}  {unit}".rstrip() for name, value, unit in rows)


SUBCOMMANDS = (register_evaluate,)
"""Registration functions, one per subcommand, called in order by :func:`build_parser`."""


def build_parser() -> ArgumentParser:
    """The ``tether-plan`` parser with every subcommand of :data:`SUBCOMMANDS`."""
    parser = ArgumentParser(prog="tether-plan", description="Optimal tether-lofting plans (SI units).")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for register in SUBCOMMANDS:
        register(subparsers)
    return parser


def main(argv=None) -> int:
    """Entry point of the ``tether-plan`` console script; returns the exit status."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse's own exits: --help (0) and usage errors (2)
        return exc.code if isinstance(exc.code, int) else 0
    return args.handler(args)


if __name__ == "__main__":
    sys.exit(main())
