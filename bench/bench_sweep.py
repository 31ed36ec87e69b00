"""Sweep throughput: serial loop, 1 and 2 Dask workers and chunk sizes, in one run.

Cases: single-arc plans (about 5-10 ms each), v0 in {5, 10, 20} m/s x tau_max in {2, 5, 10} m/s^2 x
T_f from 15 to 90 min, 90-min orbit, no side condition but the default keep-out. Rows:

* serial loop: ``run_case`` for every case in this process, nothing written (the floor of any
  engine);
* serial engine: ``tether-plan sweep --workers 0`` (chunks in this process, rows written to
  Parquet+CSV);
* Dask, 1 and 2 workers, default (adaptive) chunks: a LocalCluster of worker processes on
  127.0.0.1, started before the clock (its start-up is reported apart), rows written by this
  process as chunks finish;
* Dask, 2 workers, fixed chunk sizes: the numbers the default chunk sizing is chosen from.

Each row's plans/s = cases / median wall time of the sweep over the rounds (every row once per
round, in turn, so a drift of the machine's load hits all rows alike); the cluster's start and the
workers' one-time warm-up are excluded, as the serial loop's is, and reported apart. Ratio =
plans/s / the serial loop's, same run. Other sessions may load this machine: see the load average
printed with the table, and the columns 'CPU ms per plan' (CPU time of this process and its
workers, per plan: an engine's own cost) and 'cores used' (CPU s / wall s: how much of the machine
the row got), which say what a ratio is worth.

Usage:  .venv/bin/python bench/bench_sweep.py [--quick] [--rounds 3]
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import tempfile
import time

from tether_planner.sweep import DaskEngine, SerialEngine, parse_spec, run_sweep
from tether_planner.sweep.engine import TARGET_CHUNK_S, local_cluster
from tether_planner.sweep.runner import prepare_process, run_case
from tether_planner.sweep.spec import case_id

CHUNK_SIZES = (1, 4, 16, 64, 256)


def spec(quick: bool):
    t_final = {"start": 900.0, "stop": 5400.0, "num": 4 if quick else 60}
    return parse_spec(
        {
            "fixed": {"tension_arcs": 1},
            "sweep": {"v0": [5.0, 10.0, 20.0], "tau_max": [2.0, 5.0, 10.0], "t_final": t_final},
        }
    )


def cpu_seconds() -> float:
    """CPU time (user + system, s) of this process and every live descendant.

    The workers are children.
    """
    import psutil  # a dependency of distributed

    total = 0.0
    for proc in [psutil.Process()] + psutil.Process().children(recursive=True):
        try:
            times = proc.cpu_times()
        except psutil.NoSuchProcess:
            continue
        total += times.user + times.system
    return total


def measured(run) -> tuple:
    """(wall s, CPU s of this process tree) of ``run()``."""
    cpu, start = cpu_seconds(), time.perf_counter()
    run()
    return time.perf_counter() - start, cpu_seconds() - cpu


def serial_loop(study) -> tuple:
    prepare_process()

    def run():
        for i, inputs in enumerate(study.cases()):
            run_case(i, case_id(inputs), inputs)

    return measured(run)


def timed_sweep(study, engine) -> tuple:
    out = tempfile.mkdtemp(prefix="bench_sweep_")
    try:

        def run():
            assert run_sweep(study, out, engine, show_progress=False).rows == study.size

        return measured(run)
    finally:
        shutil.rmtree(out, ignore_errors=True)


def main():
    from distributed import Client

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--quick", action="store_true", help="few cases and one round, for checking the script"
    )
    parser.add_argument("--rounds", type=int, default=3, help="rounds of every row (default 3)")
    args = parser.parse_args()
    study = spec(args.quick)
    rounds = 1 if args.quick else args.rounds
    n = study.size
    load = os.getloadavg()
    starts, warm, clusters = {}, {}, {}
    try:
        for workers in (1, 2):
            start = time.perf_counter()
            clusters[workers] = local_cluster(workers)
            starts[workers] = time.perf_counter() - start
            with Client(clusters[workers]) as client:
                start = time.perf_counter()
                client.run(prepare_process)  # what the engine's worker plugin does, once
                warm[workers] = time.perf_counter() - start
        configs = [
            ("serial loop (run_case, nothing written)", "-", None),
            ("serial engine (`--workers 0`, rows written)", "auto", lambda: SerialEngine()),
        ]
        for workers in (1, 2):
            for size in (None,) + (CHUNK_SIZES if workers == 2 and not args.quick else ()):
                address = clusters[workers].scheduler_address
                configs.append(
                    (
                        f"Dask, {workers} worker{'s' if workers > 1 else ''}",
                        size or "auto",
                        lambda a=address, c=size: DaskEngine(scheduler=a, chunk_size=c),
                    )
                )
        # Rounds of every row in turn, so a change of the machine's load over the run hits every
        # row alike.
        times = {i: [] for i in range(len(configs))}
        for _ in range(rounds):
            for i, (_, _, make) in enumerate(configs):
                times[i].append(serial_loop(study) if make is None else timed_sweep(study, make()))
    finally:
        for cluster in reversed(
            list(clusters.values())
        ):  # each restores the log level the one before set
            cluster.close()
    median = {i: statistics.median(w for w, _ in t) for i, t in times.items()}
    cpu = {i: statistics.median(c for _, c in t) for i, t in times.items()}
    base = n / median[0]
    print(
        f"bench_sweep: {n} single-arc plans per row (v0 x tau_max x T_f), median of {rounds} "
        f"rounds, {os.cpu_count()} cores, load average {load[0]:.2f} at start, "
        f"{os.getloadavg()[0]:.2f} at end"
    )
    print("")
    print(
        "| engine | chunk (plans) | wall (s), median | plans/s | ratio to serial loop | "
        "CPU ms per plan | "
        "cores used |"
    )
    print("|---|---|---|---|---|---|---|")
    for i, (name, size, _) in enumerate(configs):
        print(
            f"| {name} | {size} | {median[i]:.2f} | {n / median[i]:.1f} | "
            f"{n / median[i] / base:.2f} | "
            f"{1e3 * cpu[i] / n:.1f} | {cpu[i] / median[i]:.2f} |"
        )
    print("")
    print(
        "CPU ms per plan: CPU time of this process and its worker processes (psutil), per plan, "
        "median over the rounds: what an engine costs beyond the plans. Cores used = CPU s / "
        "wall s: what the machine gave the row; with other sessions running, 2 workers get fewer "
        "than 2 cores and the ratio shows it."
    )
    print("")
    print(
        f"Not in the rows: LocalCluster start-up, 1 worker {starts[1]:.1f} s, 2 workers "
        f"{starts[2]:.1f} s; the workers' warm-up {warm[1]:.1f} s and {warm[2]:.1f} s. 'auto' "
        f"chunks aim at {TARGET_CHUNK_S:g} s of "
        "work each (tether_planner/sweep/engine.py)."
    )


if __name__ == "__main__":
    main()
