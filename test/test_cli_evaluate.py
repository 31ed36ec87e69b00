"""``tether-plan evaluate``: JSON keys and values, the table, and one-line errors with status 2."""

import json
import math
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

from tether_planner.cli import main
from tether_planner.evaluation import evaluate
from tether_planner.problem import LoftingProblem, Plan

ROOT = Path(__file__).resolve().parents[1]
T_SW = 900.0 - math.sqrt(2.0 * 10.0 * 900.0 / 2.0)  # Eq. 29
BASE = [
    "evaluate",
    "--v0",
    "10",
    "--tau-max",
    "2",
    "--t-final",
    "900",
    "--theta0",
    "0",
    "--switch-times",
    repr(T_SW),
]
KEYS = [
    "theta0_rad",
    "switch_times_s",
    "t_final_s",
    "tau_max_m_s2",
    "v0_m_s",
    "model",
    "release_state",
    "delta_e_j_kg",
    "delta_e_exact_j_kg",
    "release_speed_m_s",
    "max_reel_in_speed_m_s",
    "release_cable_rate_m_s",
    "max_tether_length_m",
    "time_under_tension_s",
    "apogee_radius_m",
    "perigee_radius_m",
]


def run_main(capsys, args):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.mark.parametrize("model", ["paper", "hill"])
def test_json_has_exactly_the_issue_keys_and_the_core_values(capsys, model):
    code, out, err = run_main(capsys, BASE + ["--model", model, "--json"])
    assert code == 0 and err == ""
    data = json.loads(out)
    assert list(data) == KEYS
    expected = evaluate(
        Plan(0.0, [T_SW]), LoftingProblem(v0=10.0, tau_max=2.0, t_final=900.0, model=model)
    )
    assert data == json.loads(json.dumps(expected.to_json_dict()))
    assert data["model"] == model and data["switch_times_s"] == [T_SW]
    assert len(data["release_state"]) == 4


def test_json_release_speed_is_the_nonrotating_relative_speed(capsys):
    _, out, _ = run_main(capsys, BASE + ["--json"])
    data = json.loads(out)
    rho, eta, rho_dot, eta_dot = data["release_state"]
    omega = 2.0 * math.pi / 5400.0
    assert data["release_speed_m_s"] == pytest.approx(
        math.hypot(rho_dot - omega * eta, eta_dot + omega * rho), rel=1e-12
    )
    assert data["release_cable_rate_m_s"] == pytest.approx(
        (rho * rho_dot + eta * eta_dot) / math.hypot(rho, eta), rel=1e-12
    )
    assert data["time_under_tension_s"] == pytest.approx(900.0 - T_SW, rel=1e-12)


def test_orbit_period_option_changes_the_result(capsys):
    _, a, _ = run_main(capsys, BASE + ["--json"])
    _, b, _ = run_main(capsys, BASE + ["--json", "--orbit-period", "6000"])
    assert json.loads(a)["delta_e_j_kg"] != json.loads(b)["delta_e_j_kg"]


def test_table_is_aligned_with_units_and_degrees(capsys):
    code, out, err = run_main(
        capsys, BASE[:-4] + ["--theta0", "-0.5", "--switch-times", "300", "500", "800"]
    )
    assert code == 0 and err == ""
    lines = out.strip().splitlines()
    assert len(lines) >= 16
    theta = next(line for line in lines if line.startswith("ejection angle"))
    assert "rad" in theta and f"({math.degrees(-0.5):.3f} deg)" in theta
    for label, unit in [
        ("max tether length", " m"),
        ("release speed", " m/s"),
        ("energy gain Delta E", "J/kg"),
        ("switching times", " s"),
        ("apogee radius", " m"),
    ]:
        assert any(line.startswith(label) and unit in line for line in lines), label
    # Values are right-aligned in one column: every value ends at the same character position.
    value_ends = {re.match(r"^(\S.*?)\s{2,}(\S.*?)(\s{2}|$)", line).end(2) for line in lines}
    assert len(value_ends) == 1


BAD = [
    (["--v0", "0"], "--v0", "[0.01, 1000]"),
    (["--v0", "-3"], "--v0", "[0.01, 1000]"),
    (["--v0", "nan"], "--v0", "[0.01, 1000]"),
    (["--v0", "inf"], "--v0", "[0.01, 1000]"),
    (["--v0", "ten"], "--v0", "[0.01, 1000]"),
    (["--tau-max", "0"], "--tau-max", "[0.0001, 1000]"),
    (["--tau-max", "-1"], "--tau-max", "[0.0001, 1000]"),
    (["--tau-max", "NaN"], "--tau-max", "[0.0001, 1000]"),
    (["--t-final", "0"], "--t-final", "[1, 86400]"),
    (["--orbit-period", "100"], "--orbit-period", "[600, 1e+06]"),
    (["--theta0", "nan"], "--theta0", "[-100, 100]"),
    (["--switch-times", "800", "700", "850"], "--switch-times", "strictly increasing"),
    (["--switch-times", "950"], "--switch-times", "(0, 900]"),
    (["--switch-times", "0"], "--switch-times", "(0, 900]"),
    (["--switch-times", "-5"], "--switch-times", "(0, 900]"),
    (["--switch-times", "nan"], "--switch-times", "(0, t_final]"),
    (["--switch-times", "x"], "--switch-times", "(0, t_final]"),
    (["--model", "exact"], "--model", "paper"),
]


@pytest.mark.parametrize("extra, name, valid", BAD)
def test_bad_arguments_exit_2_with_one_line(capsys, extra, name, valid):
    code, out, err = run_main(capsys, BASE + extra)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "Traceback" not in err
    assert name in err and valid in err


@pytest.mark.parametrize(
    "args", [["evaluate", "--v0", "10"], [], ["evaluate"], ["nonsense"], BASE + ["--unknown-flag"]]
)
def test_missing_or_unknown_arguments_exit_2_with_one_line(capsys, args):
    code, out, err = run_main(capsys, args)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and "error" in err


def test_help_exits_0(capsys):
    code, out, _ = run_main(capsys, ["evaluate", "--help"])
    assert code == 0 and "--switch-times" in out and "m/s^2" in out


def console_command():
    script = ROOT / ".venv" / "bin" / "tether-plan"
    return [str(script)] if script.exists() else [sys.executable, "-m", "tether_planner.cli"]


def test_console_script_runs_as_a_process():
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    ok = subprocess.run(
        console_command() + BASE + ["--json"], capture_output=True, text=True, timeout=60, env=env
    )
    assert ok.returncode == 0, ok.stderr
    assert list(json.loads(ok.stdout)) == KEYS
    bad = subprocess.run(
        console_command() + BASE + ["--tau-max", "-2"],
        capture_output=True,
        text=True,
        timeout=60,
        env=env,
    )
    assert bad.returncode == 2 and bad.stdout == ""
    assert bad.stderr.count("\n") == 1 and "--tau-max" in bad.stderr
