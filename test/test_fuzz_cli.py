"""Fuzzed command lines: ``tether_planner.cli.main([...])`` in-process.

One argument at a time is replaced by a bad value (NaN, +-inf, zero, negative,
huge, malformed text, tension arcs 0 or 50, ...), the others staying valid.
The command must exit with status 2 and print exactly one line on stderr that
names the argument, nothing on stdout and no traceback. Whether a value is bad
is decided here from the ranges of docs/interfaces.md and README's CLI section,
not from the CLI's own code.
"""

import json
import math

import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from tether_planner.cli import main

#: option -> (parameter name in messages, documented closed range) ; None: not a plain number.
NUMBERS = {
    "--v0": ("v0", (0.01, 1000.0)),
    "--tau-max": ("tau_max", (1e-4, 1000.0)),
    "--t-final": ("t_final", (1.0, 86400.0)),
    "--orbit-period": ("orbit_period", (600.0, 1e6)),
    "--theta0": ("theta0", (-100.0, 100.0)),
    "--min-release-separation": ("min_release_separation", (0.0, 1e8)),
    "--max-tether-length": ("max_tether_length", (0.0, 1e9)),
    "--max-reel-speed": ("max_reel_speed", (0.0, 1e5)),
    "--min-tension-separation": ("min_tension_separation", (0.0, 1e8)),
    "--t-final-min": ("t_final_min", (1.0 / 60.0, 86400.0 / 60.0)),
}
VALID = {
    "--v0": "10",
    "--tau-max": "2",
    "--t-final": "600",
    "--orbit-period": "5400",
    "--theta0": "0",
    "--switch-times": "300",
    "--t-final-min": "10",
    "--tension-arcs": "1",
    "--objective": "loft",
    "--model": "paper",
    "--min-release-separation": "0",
    "--max-tether-length": "0",
    "--max-reel-speed": "0",
    "--min-tension-separation": "0",
}
COMMANDS = {
    "evaluate": (
        "--v0",
        "--tau-max",
        "--t-final",
        "--orbit-period",
        "--theta0",
        "--switch-times",
        "--model",
    ),
    "optimize": (
        "--v0",
        "--tau-max",
        "--t-final",
        "--orbit-period",
        "--model",
        "--objective",
        "--tension-arcs",
        "--min-release-separation",
        "--max-tether-length",
        "--max-reel-speed",
        "--min-tension-separation",
    ),
    "family": ("--v0", "--tau-max", "--orbit-period", "--t-final-min", "--tension-arcs"),
}
BAD_TEXT = st.one_of(
    st.sampled_from(
        [
            "nan",
            "NaN",
            "-nan",
            "inf",
            "+inf",
            "-inf",
            "Infinity",
            "1e400",
            "-1e400",
            "0",
            "-0",
            "-1",
            "-5.5",
            "1e308",
            "1e-320",
            "1e9",
            "1e12",
            "",
            " ",
            "abc",
            "0x10",
            "1,5",
            "None",
            "true",
            "[1]",
            "10.0.0",
            "--",
            "0",
            "50",
            "-3",
            "2.5",
            "auto2",
            "AUTO",
            "deorbit!",
            "Hill",
            "\u00b5",
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**6), 10**6).map(str),
    st.text(max_size=8),
)


def is_valid(option: str, text: str) -> bool:
    """Whether ``text`` is a valid value of ``option`` (documented rules), the others valid."""
    if option == "--tension-arcs":
        return text == "auto" or _int(text) in range(1, 6)
    if option == "--objective":
        return text in ("loft", "deorbit")
    if option == "--model":
        return text in ("paper", "hill")
    try:
        value = float(text)
    except ValueError:
        return False
    if option == "--switch-times":
        return math.isfinite(value) and 0.0 < value <= float(VALID["--t-final"])
    low, high = NUMBERS[option][1]
    # (evaluate with T_f < 300 s makes the valid switch time 300 s the
    # bad argument: skipped as "valid")
    return math.isfinite(value) and low <= value <= high


def _int(text):
    try:
        return int(text)
    except ValueError:
        return None


def argv(command: str, bad_option: str, bad_text: str) -> list:
    out = [command]
    for option in COMMANDS[command]:
        out.append(f"{option}={bad_text if option == bad_option else VALID[option]}")
    if command == "family":
        out.append("--no-progress")
    return out


def names(option: str):
    """How an error may name the option: --tau-max or tau_max."""
    return (option, NUMBERS.get(option, (option[2:].replace("-", "_"),))[0])


def assert_one_line_usage_error(capsys, status, option):
    out, err = capsys.readouterr()
    assert status == 2, (status, out, err)
    assert out == ""
    assert err.endswith("\n") and err.count("\n") == 1, err
    assert "Traceback" not in err
    assert any(name in err for name in names(option)), err


@settings(
    max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(command=st.sampled_from(sorted(COMMANDS)), data=st.data(), bad=BAD_TEXT)
def test_a_bad_value_exits_2_with_one_line_naming_the_argument(capsys, command, data, bad):
    option = data.draw(st.sampled_from(COMMANDS[command]))
    assume(not is_valid(option, bad))
    assume("\x00" not in bad)  # an argv string cannot hold NUL
    capsys.readouterr()
    status = main(argv(command, option, bad))
    assert_one_line_usage_error(capsys, status, option)


@pytest.mark.parametrize("arcs", ["0", "50", "-1", "2.5", "1e1", "six"])
def test_tension_arcs_out_of_range(capsys, arcs):
    status = main(argv("optimize", "--tension-arcs", arcs))
    assert_one_line_usage_error(capsys, status, "--tension-arcs")


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("missing", ["--v0", "--tau-max"])
def test_a_missing_required_argument_exits_2_with_one_line(capsys, command, missing):
    args = [a for a in argv(command, "", "") if not a.startswith(missing + "=")]
    status = main(args)
    assert_one_line_usage_error(capsys, status, missing)


@pytest.mark.parametrize(
    "args", [[], ["nonsense"], ["optimize", "--bogus=1"], ["evaluate", "--v0"]]
)
def test_malformed_command_lines_exit_2_with_one_line(capsys, args):
    status = main(args)
    out, err = capsys.readouterr()
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and "Traceback" not in err


@pytest.mark.parametrize("switch", [["300", "200"], ["300", "300"], ["700"], ["0"]])
def test_switch_times_out_of_order_or_range_exit_2(capsys, switch):
    args = [a for a in argv("evaluate", "", "") if not a.startswith("--switch-times")]
    status = main(args + ["--switch-times", *switch])
    assert_one_line_usage_error(capsys, status, "--switch-times")


def test_valid_but_hopeless_problem_exits_1_with_a_reason(capsys):
    """T_f = 1 s with a 1 m tether limit and zero release cable rate.

    Valid arguments, no feasible plan.
    """
    status = main(
        [
            "optimize",
            "--v0=10",
            "--tau-max=2",
            "--t-final=1",
            "--max-tether-length=1",
            "--zero-release-cable-rate",
            "--json",
        ]
    )
    out, err = capsys.readouterr()
    assert status == 1, (out, err)
    body = json.loads(out)
    assert body["status"] in ("INFEASIBLE", "NOT_CONVERGED") and body["message"]


@pytest.mark.parametrize(
    "command,option", [(c, o) for c, options in sorted(COMMANDS.items()) for o in options]
)
def test_a_double_dash_value_exits_2(capsys, command, option):
    """Argparse hands ``--opt=--`` to the program as an unchecked empty list.

    It must still be a usage error.
    """
    status = main(argv(command, option, "--"))
    assert_one_line_usage_error(capsys, status, option)
