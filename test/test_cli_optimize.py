"""``tether-plan optimize``, ``family`` and ``figures``.

JSON against the API, tables, errors, files.
"""

import csv
import json
import math

import pytest
from test_cli_evaluate import KEYS as EVALUATE_KEYS  # every one is in `optimize --json` too

from tether_planner.cli import build_parser, main
from tether_planner.optimizer import family, plan
from tether_planner.problem import (
    MAX_TENSION_ARCS,
    LoftingProblem,
    SideConditions,
    problem_from_mapping,
)

MISSION = ["--v0", "10", "--tau-max", "2"]
OPTIMIZE = ["optimize", *MISSION, "--t-final", "3600"]
OPTIMIZE_KEYS = [
    "objective",
    "converged",
    "feasible",
    "iterations",
    "evaluations",
    "gradient_norm",
    "hessian_eigenvalues",
    "solve_time_s",
    "message",
]
TIMING = ("solve_time_s",)


def run_main(capsys, args):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def comparable(d):
    """A JSON object without its wall-clock fields (also those of each structure tried)."""
    out = {k: v for k, v in d.items() if k not in TIMING}
    if "structures_tried" in out:
        out["structures_tried"] = [comparable(s) for s in out["structures_tried"]]
    return out


def test_optimize_json_is_the_plan_solution(capsys):
    code, out, err = run_main(capsys, OPTIMIZE + ["--json"])
    assert code == 0 and err == ""
    data = json.loads(out)
    assert set(EVALUATE_KEYS + OPTIMIZE_KEYS) <= set(data)
    expected = plan(LoftingProblem(v0=10.0, tau_max=2.0, t_final=3600.0)).to_json_dict()
    assert comparable(data) == comparable(json.loads(json.dumps(expected)))
    assert data["converged"] is True and data["feasible"] is True and data["objective"] == "loft"
    assert data["solve_time_s"] > 0.0


def test_optimize_passes_every_option_to_the_problem():
    args = [
        "--objective",
        "deorbit",
        "--tension-arcs",
        "2",
        "--zero-release-cable-rate",
        "--release-tangent",
        "--min-release-separation",
        "100",
        "--max-tether-length",
        "5e5",
        "--max-reel-speed",
        "2000",
        "--min-tension-separation",
        "10",
        "--orbit-period",
        "6000",
        "--t-final",
        "600",
        "--model",
        "hill",
    ]
    parsed = build_parser().parse_args(["optimize", *MISSION, *args])
    side = SideConditions(
        zero_release_cable_rate=True,
        release_tangent=True,
        min_release_separation=100.0,
        max_tether_length=5e5,
        max_reel_speed=2000.0,
        min_tension_separation=10.0,
    )
    assert problem_from_mapping(vars(parsed)) == LoftingProblem(
        v0=10.0,
        tau_max=2.0,
        t_final=600.0,
        orbit_period=6000.0,
        objective="deorbit",
        tension_arcs=2,
        model="hill",
        side=side,
    )
    assert (
        build_parser()
        .parse_args(["optimize", *MISSION, "--t-final", "60", "--tension-arcs", "auto"])
        .tension_arcs
        == "auto"
    )


def test_optimize_deorbit_end_to_end(capsys):
    code, out, _ = run_main(capsys, OPTIMIZE + ["--objective", "deorbit", "--json"])
    expected = plan(LoftingProblem(v0=10.0, tau_max=2.0, t_final=3600.0, objective="deorbit"))
    assert code == 0
    assert comparable(json.loads(out)) == comparable(
        json.loads(json.dumps(expected.to_json_dict()))
    )


def test_optimize_table_states_angles_in_degrees_and_the_winch_demands(capsys):
    code, out, _ = run_main(capsys, OPTIMIZE)
    sol = plan(LoftingProblem(v0=10.0, tau_max=2.0, t_final=3600.0))
    assert code == 0
    assert f"({math.degrees(sol.evaluation.theta0):.3f} deg)" in out
    lines = {line.split("  ")[0]: line for line in out.splitlines()}
    assert f"{sol.evaluation.max_tether_length:.3f}" in lines["max tether length"]
    assert f"{sol.evaluation.max_reel_in_speed:.4f}" in lines["max reel-in speed"]
    assert "true" in lines["converged"] and sol.message in out


def test_optimize_infeasible_request_reports_and_exits_1(capsys):
    code, out, err = run_main(
        capsys,
        ["optimize", *MISSION, "--t-final", "900", "--min-release-separation", "1e6", "--json"],
    )
    data = json.loads(out)
    assert code == 1 and err == ""
    assert data["feasible"] is False and "min_release_separation" in data["message"]


@pytest.mark.parametrize(
    "args, name",
    [
        (["--tension-arcs", "0"], "tension_arcs"),
        (["--tension-arcs", "two"], "tension_arcs"),
        (["--max-tether-length", "-1"], "max_tether_length"),
        (["--max-reel-speed", "nan"], "max_reel_speed"),
        (["--min-release-separation", "1e12"], "min_release_separation"),
        (["--objective", "up"], "objective"),
        (["--model", "exact"], "model"),
        (["--min-tension-separation", "x"], "min_tension_separation"),
    ],
)
def test_bad_optimize_arguments_exit_2_with_one_line(capsys, args, name):
    code, out, err = run_main(capsys, OPTIMIZE + args)
    assert code == 2 and out == ""
    assert err.count("\n") == 1 and name.replace("_", "-") in err.replace("_", "-")


def test_optimize_without_mission_arguments_exits_2(capsys):
    code, _, err = run_main(capsys, ["optimize", "--v0", "10"])
    assert code == 2 and err.count("\n") == 1 and "--tau-max" in err


def test_family_json_lines_match_the_api_and_the_progress_bar_is_on_stderr(capsys):
    code, out, err = run_main(
        capsys, ["family", *MISSION, "--t-final-min", "15", "30", "45", "--json"]
    )
    rows = [json.loads(line) for line in out.splitlines()]
    expected = family(LoftingProblem(v0=10.0, tau_max=2.0, t_final=900.0), [900.0, 1800.0, 2700.0])
    assert code == 0
    assert [r["t_final_s"] for r in rows] == [900.0, 1800.0, 2700.0]
    assert [comparable(r) for r in rows] == [
        comparable(json.loads(json.dumps(s.to_json_dict()))) for s in expected
    ]
    assert "3/3" in err and err.endswith("\n") and "#" in err


def test_family_table_has_one_row_per_t_final(capsys):
    code, out, err = run_main(
        capsys, ["family", *MISSION, "--t-final-min", "15", "30", "--no-progress"]
    )
    lines = out.splitlines()
    assert code == 0 and err == ""
    assert "theta0(deg)" in lines[0] and "tether(m)" in lines[0] and "reel_max(m/s)" in lines[0]
    assert [line.split()[0] for line in lines[1:]] == ["15", "30"]


def test_family_rejects_a_bad_release_time(capsys):
    code, _, err = run_main(capsys, ["family", *MISSION, "--t-final-min", "15", "-5"])
    assert code == 2 and err.count("\n") == 1 and "t_final_min" in err


def test_figures_writes_four_pngs_and_the_csvs(capsys, tmp_path):
    code, out, err = run_main(
        capsys, ["figures", "--out", str(tmp_path / "figs"), "--no-progress"]
    )
    assert code == 0 and err == ""
    paths = out.split()
    pngs = [p for p in paths if p.endswith(".png")]
    assert len(pngs) == 4
    for p in pngs:
        with open(p, "rb") as fh:
            assert fh.read(8) == b"\x89PNG\r\n\x1a\n"
    with open(tmp_path / "figs" / "figures.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 21
    assert {float(r["tau_max_m_s2"]) for r in rows} == {2.0, 5.0, 10.0}
    assert sorted({float(r["t_final_s"]) for r in rows}) == [900.0 * k for k in range(1, 8)]
    for r in rows:
        diff = float(r["delta_e_hill_j_kg"]) - float(r["delta_e_j_kg"])
        assert float(r["delta_e_hill_minus_paper_j_kg"]) == pytest.approx(diff, rel=1e-9, abs=1e-6)
    with open(tmp_path / "figs" / "fig3_trajectories.csv") as fh:
        traj = list(csv.DictReader(fh))
    assert sum(int(r["switch_point"]) for r in traj) == 7


def test_figures_unwritable_directory_exits_2(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    code, _, err = run_main(capsys, ["figures", "--out", str(blocker / "sub"), "--no-progress"])
    assert code == 2 and err.count("\n") == 1 and "--out" in err


def test_help_states_the_structure_search_limit(capsys):
    assert main(["optimize", "--help"]) == 0
    help_text = " ".join(capsys.readouterr().out.split())
    assert f"'auto' searches N = 1..{MAX_TENSION_ARCS}" in help_text and "1, 2, 3" not in help_text
