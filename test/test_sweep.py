"""Trade-study sweeps (tether_planner.sweep, `tether-plan sweep` / `pareto`).

Bounded: a few single-arc plans per sweep (5-500 ms each), Dask clusters of two worker processes on
127.0.0.1 only, no timing assertions (throughput is bench/bench_sweep.py's).
"""

import logging
import os
import signal

import pyarrow.parquet as pq
import pytest

from tether_planner import cli
from tether_planner.sweep import DaskEngine, SerialEngine, load_spec, parse_spec, run_sweep
from tether_planner.sweep.engine import local_cluster
from tether_planner.sweep.pareto import fronts, non_dominated
from tether_planner.sweep.spec import case_id
from tether_planner.sweep.store import SweepStore

TIMING = ("plan_wall_time_s", "solve_time_s")
"""Row columns that are wall times, and so differ between two runs of the same plan."""

SMALL = {
    "fixed": {"t_final": 1800.0, "tension_arcs": 1},
    "sweep": {"tau_max": [2.0, 5.0], "max_tether_length": [0.0, 5000.0, 10000.0]},
}
"""Six single-arc plans, one of them INFEASIBLE per tau_max (a 5-km tether limit)."""


def rows_of(out_dir):
    return pq.read_table(out_dir / "sweep.parquet").to_pylist()


def without_timing(rows):
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


@pytest.fixture(scope="module")
def cluster():
    with local_cluster(2) as c:
        yield c


@pytest.fixture(scope="module")
def serial_small(tmp_path_factory):
    out = tmp_path_factory.mktemp("serial")
    result = run_sweep(parse_spec(SMALL), out, SerialEngine(), show_progress=False)
    return out, result


# -- spec
# -------------------------------------------------------------------------------------------
def test_ranges_expand_inclusively_and_fixed_values_normalize():
    spec = parse_spec(
        {
            "fixed": {"v0": 10, "tension_arcs": "auto"},
            "sweep": {
                "t_final": {"start": 900, "stop": 2700, "step": 900},
                "tau_max": {"start": 1.0, "stop": 100.0, "num": 3, "scale": "log"},
                "max_tether_length": {"start": 0, "stop": 1.0, "num": 3},
            },
        }
    )
    assert dict(spec.axes) == {
        "t_final": (900.0, 1800.0, 2700.0),
        "tau_max": pytest.approx((1.0, 10.0, 100.0)),
        "max_tether_length": (0.0, 0.5, 1.0),
    }
    cases = list(spec.cases())
    assert spec.size == len(cases) == 27
    assert (
        cases[0]["v0"] == 10.0
        and isinstance(cases[0]["v0"], float)
        and cases[0]["tension_arcs"] == "auto"
    )
    assert (cases[0]["t_final"], cases[-1]["t_final"]) == (900.0, 2700.0)  # first axis slowest
    assert len({case_id(c) for c in cases}) == 27


def test_toml_spec(tmp_path):
    path = tmp_path / "s.toml"
    path.write_text("[fixed]\nt_final = 1800.0\n[sweep]\ntau_max = [2.0, 5.0]\n")
    assert dict(load_spec(path).axes) == {"tau_max": (2.0, 5.0)}


@pytest.mark.parametrize(
    "sweep, fixed, expected",
    [
        ({"tau_mx": [1.0]}, {}, "sweep: unknown field 'tau_mx'; valid fields: v0, tau_max"),
        (
            {"tau_max": [2.0]},
            {"max_tether_lenght": 1.0},
            "fixed: unknown field 'max_tether_lenght'",
        ),
        (
            {"tau_max": [2.0, -1.0]},
            {},
            r"sweep.tau_max: tau_max must be in [0.0001, 1000], got -1.0",
        ),
        (
            {"max_tether_length": {"start": 0.0, "stop": 2e9, "num": 3}},
            {},
            "sweep.max_tether_length: max_tether_length must be in [0, 1e+09], got 2000000000.0",
        ),
        ({"tau_max": []}, {}, "sweep.tau_max is empty"),
        (
            {"t_final": {"start": 900.0, "stop": 100.0, "step": 100.0}},
            {},
            "sweep.t_final is empty",
        ),
        (
            {"tau_max": {"start": 1.0, "stop": 2.0}},
            {},
            "sweep.tau_max: a range needs start, stop and exactly one of",
        ),
        (
            {"tension_arcs": [1, 9]},
            {},
            "sweep.tension_arcs: tension_arcs must be an integer in [1, 5] or 'auto', got 9",
        ),
        (
            {"model": ["paper", "exact"]},
            {},
            "sweep.model: model must be one of paper, hill, got 'exact'",
        ),
        (
            {"tau_max": [2.0]},
            {"t_final": "30 min"},
            "fixed.t_final: t_final must be a number in [1, 86400]",
        ),
    ],
)
def test_bad_spec_exits_2_naming_the_field(tmp_path, capsys, sweep, fixed, expected):
    import yaml

    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump({"fixed": fixed, "sweep": sweep}))
    assert cli.main(["sweep", str(path), "--out", str(tmp_path / "out"), "--workers", "0"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("tether-plan sweep: error: SPEC ") and expected in err
    assert err.count("\n") == 1
    assert not (tmp_path / "out").exists()  # refused before anything is written


# -- engines
# -------------------------------------------------------------------------------------------------
@pytest.mark.slow  # a Dask cluster or several plans: about 1-5 s
def test_serial_rows_hold_inputs_and_optimize_json_scalars(serial_small):
    from tether_planner.optimizer import plan
    from tether_planner.sweep.spec import problem_of

    out, result = serial_small
    rows = rows_of(out)
    assert (result.cases, result.planned, result.skipped, result.rows) == (6, 6, 0, 6)
    assert [r["case_index"] for r in rows] == list(range(6))
    assert [r["status"] for r in rows] == ["OK", "INFEASIBLE", "OK"] * 2
    first = rows[0]
    assert (
        first["in_tau_max_m_s2"],
        first["in_max_tether_length_m"],
        first["in_tension_arcs"],
    ) == (2.0, 0.0, "1")
    reference = plan(problem_of(next(parse_spec(SMALL).cases()))).to_json_dict()
    scalars = {k for k, v in reference.items() if not isinstance(v, (list, dict))}
    assert scalars <= set(first) and "switch_times_s" not in first
    assert first["delta_e_j_kg"] == pytest.approx(reference["delta_e_j_kg"], rel=1e-9)
    csv_lines = (out / "sweep.csv").read_text().splitlines()
    assert len(csv_lines) == 7 and csv_lines[0].startswith('"case_index","case_id"')


@pytest.mark.slow  # a Dask cluster or several plans: about 1-5 s
def test_two_worker_cluster_equals_serial_row_for_row(cluster, serial_small, tmp_path):
    import psutil  # a dependency of distributed

    assert cluster.scheduler_address.startswith("tcp://127.0.0.1:")
    assert cluster.scheduler.http_server.address == "127.0.0.1"
    assert all(w.startswith("tcp://127.0.0.1:") for w in cluster.scheduler_info["workers"])
    listening = [
        c.laddr.ip
        for p in psutil.Process().children(recursive=True)
        for c in p.net_connections(kind="inet")
        if c.status == psutil.CONN_LISTEN
    ]
    assert listening and set(listening) == {"127.0.0.1"}  # nannies and workers: loopback only
    out, _ = serial_small
    engine = DaskEngine(scheduler=cluster.scheduler_address, chunk_size=1)
    result = run_sweep(parse_spec(SMALL), tmp_path, engine, show_progress=False)
    assert (result.planned, result.rows) == (6, 6)
    assert without_timing(rows_of(tmp_path)) == without_timing(rows_of(out))


@pytest.mark.slow  # a Dask cluster or several plans: about 1-5 s
def test_killed_worker_still_gives_every_row_exactly_once(tmp_path):
    from distributed import Client

    spec = parse_spec(
        {
            "fixed": {"t_final": 1800.0, "tension_arcs": 1},
            "sweep": {
                "tau_max": [2.0, 3.0, 5.0, 10.0],
                "max_tether_length": [0.0, 10000.0, 15000.0],
                "v0": [5.0, 10.0],
            },
        }
    )
    killed = []
    with local_cluster(2, silence_logs=logging.CRITICAL) as c, Client(c) as client:

        def kill_one(done, total):
            if killed or done < 2:
                return
            # A worker that holds a chunk right now, so that chunk has to be run again elsewhere.
            busy = [w for w, keys in client.processing().items() if keys]
            victim = (busy or list(client.processing()))[0]
            pid = client.run(os.getpid, workers=[victim])[victim]
            os.kill(pid, signal.SIGKILL)
            killed.append((done, total, bool(busy)))

        result = run_sweep(
            spec,
            tmp_path,
            DaskEngine(scheduler=c.scheduler_address, chunk_size=1),
            show_progress=False,
            on_progress=kill_one,
        )
    # Mid-sweep (a worker holding a chunk when one does).
    assert killed and killed[0][0] < killed[0][1], killed
    rows = rows_of(tmp_path)
    assert (result.planned, result.rows, len(rows)) == (24, 24, 24)
    assert sorted(r["case_id"] for r in rows) == sorted(case_id(x) for x in spec.cases())
    assert len(SweepStore(tmp_path).done_ids()) == 24
    assert len((tmp_path / "sweep.csv").read_text().splitlines()) == 25


class Interrupt(Exception):
    pass


@pytest.mark.slow  # a Dask cluster or several plans: about 1-5 s
def test_resume_completes_a_half_written_output(tmp_path, serial_small):
    spec = parse_spec(SMALL)

    def stop_after_three(done, total):
        if done == 3:
            raise Interrupt

    with pytest.raises(Interrupt):
        run_sweep(
            spec,
            tmp_path,
            SerialEngine(chunk_size=1),
            show_progress=False,
            on_progress=stop_after_three,
        )
    assert len(SweepStore(tmp_path).done_ids()) == 3
    with open(tmp_path / "sweep.csv", "a") as f:
        f.write('3,"cut short by a kill')  # a row the interrupted writer did not finish
    result = run_sweep(spec, tmp_path, SerialEngine(chunk_size=1), show_progress=False)
    assert (result.skipped, result.planned, result.rows) == (3, 3, 6)
    assert without_timing(rows_of(tmp_path)) == without_timing(rows_of(serial_small[0]))
    csv_lines = (tmp_path / "sweep.csv").read_text().splitlines()
    assert len(csv_lines) == 7 and "cut short" not in "".join(csv_lines)
    again = run_sweep(spec, tmp_path, SerialEngine(), show_progress=False)
    assert (again.skipped, again.planned, again.rows) == (6, 0, 6)


@pytest.mark.slow  # a Dask cluster or several plans: about 1-5 s
def test_output_of_another_spec_is_refused(tmp_path, serial_small, capsys):
    import yaml

    out, _ = serial_small
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump({"fixed": {"t_final": 1800.0}, "sweep": {"tau_max": [7.0]}}))
    assert cli.main(["sweep", str(other), "--out", str(out), "--workers", "0"]) == 2
    assert "holds the rows of another spec" in capsys.readouterr().err


def test_concurrent_sweeps_into_one_dir_are_refused(tmp_path):
    from tether_planner.sweep import StoreError

    with SweepStore(tmp_path):
        with pytest.raises(StoreError, match="in use by another sweep"):
            run_sweep(parse_spec(SMALL), tmp_path, SerialEngine(), show_progress=False)


def test_a_plan_that_raises_keeps_its_row(monkeypatch):
    import tether_planner.optimizer as optimizer
    from tether_planner.sweep.runner import run_chunk

    def broken(problem):
        raise ArithmeticError("boom")

    monkeypatch.setattr(optimizer, "plan", broken)
    inputs = next(parse_spec(SMALL).cases())
    (row,) = run_chunk([(0, case_id(inputs), inputs)])
    assert (row["status"], row["message"], row["case_index"]) == (
        "ERROR",
        "ArithmeticError: boom",
        0,
    )


# -- Pareto fronts and plots
# ---------------------------------------------------------------------------------
def test_non_dominated_by_hand():
    costs = [[1, 5], [2, 2], [3, 1], [3, 3], [2, 2], [4, 4], [1, 6]]
    assert non_dominated(costs).tolist() == [True, True, True, False, True, False, False]


def test_fronts_keep_only_plans_to_fly_and_count_the_others():
    def row(delta_e, length, status="OK", t_final=1800.0):
        return {
            "in_v0_m_s": 10.0,
            "in_t_final_s": t_final,
            "in_objective": "loft",
            "in_tau_max_m_s2": 2.0,
            "status": status,
            "delta_e_j_kg": delta_e,
            "max_tether_length_m": length,
            "max_reel_in_speed_m_s": 100.0,
        }

    rows = [
        row(2e6, 1e4),
        row(3e6, 2e4),
        row(1e6, 2e4),
        row(9e6, 1e3, "INFEASIBLE"),
        row(5e6, 5e4, t_final=900.0),
        row(None, 1e4, "NOT_CONVERGED"),
        row(4e6, 3e4, "FEASIBLE"),  # flyable, its solver not converged: it competes
    ]
    front, summary = fronts(rows)
    assert sorted((r["delta_e_j_kg"], r["pareto_group"]) for r in front) == [
        (2e6, "v0 = 10 m/s, T_f = 30 min, loft"),
        (3e6, "v0 = 10 m/s, T_f = 30 min, loft"),
        (4e6, "v0 = 10 m/s, T_f = 30 min, loft"),
        (5e6, "v0 = 10 m/s, T_f = 15 min, loft"),
    ]
    assert summary["v0 = 10 m/s, T_f = 30 min, loft"] == {
        "OK": 3,
        "FEASIBLE": 1,
        "INFEASIBLE": 1,
        "NOT_CONVERGED": 1,
        "ERROR": 0,
        "ok_missing_objective": 0,
        "front": 3,
    }


@pytest.mark.slow  # a Dask cluster or several plans: about 1-5 s
def test_sweep_command_writes_rows_fronts_and_plots(tmp_path, capsys):
    import json

    import yaml

    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump(SMALL))
    out = tmp_path / "out"
    assert (
        cli.main(["sweep", str(spec), "--out", str(out), "--workers", "0", "--no-progress"]) == 0
    )
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].startswith(f"6 rows in {out} (6 planned in ")
    for name in (
        "sweep.parquet",
        "sweep.csv",
        "pareto.csv",
        "pareto.parquet",
        "pareto_summary.json",
        "delta_e_vs_max_tether_length.png",
        "heatmap_max_tether_length_tau_max.png",
    ):
        assert str(out / name) in printed and (out / name).stat().st_size > 0
    summary = json.loads((out / "pareto_summary.json").read_text())["groups"]
    assert summary["v0 = 10 m/s, T_f = 30 min, loft"]["INFEASIBLE"] == 2
    assert (
        cli.main(["pareto", str(out), "--line-x", "tau_max", "--series", "max_tether_length"]) == 0
    )
    assert (out / "delta_e_vs_tau_max.png").exists()
    assert cli.main(["pareto", str(out), "--heatmap", "tau_max", "v0"]) == 2
    assert "plots.heatmap.y: 'v0' is not a swept axis" in capsys.readouterr().err


def test_example_spec_is_valid():
    from ros_helpers import REPO_ROOT

    spec = load_spec(REPO_ROOT / "config" / "trade_study.yaml")
    assert dict(spec.fixed)["t_final"] == 1800.0 and dict(spec.axes)["tau_max"] == (2.0, 5.0, 10.0)


def test_plots_take_text_axes_as_series_or_heatmap_axes(tmp_path):
    from tether_planner.sweep.plots import write_plots

    spec = parse_spec({"sweep": {"model": ["paper", "hill"], "tension_arcs": [1, "auto"]}})
    assert spec.line == () and dict(spec.heatmap) == {"x": "model", "y": "tension_arcs"}
    with pytest.raises(ValueError, match="plots.line.x: 'model' is not a numeric axis"):
        parse_spec({"sweep": {"model": ["paper"], "v0": [5.0]}, "plots": {"line": {"x": "model"}}})
    rows = [
        {
            "in_v0_m_s": 10.0,
            "in_t_final_s": 3600.0,
            "in_objective": "loft",
            "in_model": m,
            "in_tension_arcs": n,
            "in_tau_max_m_s2": tau,
            "status": s,
            "delta_e_j_kg": 1e6 * tau,
        }
        for m in ("paper", "hill")
        for n in ("1", "auto")
        for tau, s in ((2.0, "OK"), (5.0, "NOT_CONVERGED"))
    ]
    paths = write_plots(
        tmp_path,
        rows,
        {"x": "tau_max", "series": "tension_arcs"},
        {"x": "model", "y": "tension_arcs"},
    )
    assert [p.rsplit("/", 1)[1] for p in paths] == [
        "delta_e_vs_tau_max.png",
        "heatmap_model_tension_arcs.png",
    ]


@pytest.mark.slow  # a Dask cluster or several plans: about 1-5 s
def test_the_console_script_runs_a_sweep_on_its_own_local_cluster(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    import yaml

    spec = tmp_path / "spec.yaml"
    spec.write_text(
        yaml.safe_dump(
            {"fixed": {"t_final": 1800.0}, "sweep": {"tau_max": [2.0, 5.0, 10.0, 20.0]}}
        )
    )
    script = Path(sys.executable).with_name("tether-plan")
    proc = subprocess.run(
        [
            str(script),
            "sweep",
            str(spec),
            "--out",
            str(tmp_path / "out"),
            "--workers",
            "2",
            "--chunk-size",
            "1",
            "--no-pareto",
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.startswith(f"4 rows in {tmp_path / 'out'} (4 planned in ")
    # The progress lines (stderr is not a terminal: plain lines).
    assert "plans/s, ETA" in proc.stderr
    assert [r["status"] for r in rows_of(tmp_path / "out")] == ["OK"] * 4
