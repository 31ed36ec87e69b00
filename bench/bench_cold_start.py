"""What a new process pays before and for its first plan.

The ``tether-plan optimize`` wall time and its first plan's ``solve_time_s``, against ``python -c
"import numpy"`` in the same run.

Rows (each the median of REPEAT fresh processes, wall time by time.perf_counter around the
process):

* ``python -c "import numpy"``: the interpreter (with the venv's ROS bootstrap) and numpy, a
  floor no numpy program starts below;
* ``import tether_planner.cli``: everything the CLI imports, nothing run;
* ``tether-plan optimize --v0 10 --tau-max 2 --t-final 1800 --json`` with the ahead-of-time
  kernels (the default once ``warm_up`` has built them) and with ``TETHER_PLANNER_KERNELS=jit``
  (numba's dispatchers, loaded from its warm on-disk cache: numba's import and first dispatch,
  about 0.4 s);
* in one process, the first plan and the median of the next REPEAT (the warm cost).

Usage:  .venv/bin/python bench/bench_cold_start.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
CASE = ["--v0", "10", "--tau-max", "2", "--t-final", "1800"]
REPEAT = 7
WARM_SCRIPT = """
import json, time
from tether_planner.optimizer import plan
from tether_planner.problem import LoftingProblem
problem = LoftingProblem(v0=10.0, tau_max=2.0, t_final=1800.0)
times = []
for _ in range({repeat} + 1):
    start = time.perf_counter()
    sol = plan(problem)
    times.append((time.perf_counter() - start, sol.solve_time))
print(json.dumps(times))
"""


def tether_plan() -> list:
    """The ``tether-plan`` console script of this venv (or ``python -m tether_planner.cli``)."""
    script = Path(sys.executable).parent / "tether-plan"
    return [str(script)] if script.exists() else [sys.executable, "-m", "tether_planner.cli"]


def wall(command: list, env: dict) -> tuple:
    """(wall seconds, stdout) of one run of ``command``; raises when it fails."""
    start = time.perf_counter()
    done = subprocess.run(
        command, cwd=ROOT, env=env, capture_output=True, text=True, timeout=120, check=False
    )
    elapsed = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(
            f"{' '.join(command)} exited with {done.returncode}: {done.stderr.strip()[-500:]}"
        )
    return elapsed, done.stdout


def cold_start_rows(repeat: int = REPEAT) -> list:
    """The rows described in the module docstring, as dicts (times in s)."""
    env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    jit_env = dict(env, TETHER_PLANNER_KERNELS="jit")
    optimize = [*tether_plan(), "optimize", *CASE, "--json"]
    commands = [
        ("python -c 'import numpy'", [sys.executable, "-c", "import numpy"], env, False),
        (
            "python -c 'import tether_planner.cli'",
            [sys.executable, "-c", "import tether_planner.cli"],
            env,
            False,
        ),
        (
            "tether-plan optimize " + " ".join(CASE) + " (ahead-of-time kernels)",
            optimize,
            env,
            True,
        ),
        ("the same, TETHER_PLANNER_KERNELS=jit (numba's warm cache)", optimize, jit_env, True),
    ]
    rows, floor = [], None
    for label, command, run_env, is_plan in commands:
        wall(
            command, run_env
        )  # one unmeasured run: the OS file cache, as for any later user command
        runs = [wall(command, run_env) for _ in range(repeat)]
        elapsed = statistics.median(t for t, _ in runs)
        floor = elapsed if floor is None else floor
        row = {
            "section": "cold_start",
            "case": label,
            "time_median_s": elapsed,
            "repeats": repeat,
            "ratio_to_numpy_import": elapsed / floor,
        }
        if is_plan:
            row["first_solve_time_s"] = statistics.median(
                json.loads(out)["solve_time_s"] for _, out in runs
            )
        rows.append(row)
    _, out = wall([sys.executable, "-c", WARM_SCRIPT.format(repeat=repeat)], env)
    times = json.loads(out)
    rows.append(
        {
            "section": "cold_start",
            "case": "plan() in one process: first call",
            "time_median_s": times[0][0],
            "first_solve_time_s": times[0][1],
            "repeats": 1,
        }
    )
    rows.append(
        {
            "section": "cold_start",
            "case": f"plan() in one process: median of the next {repeat}",
            "time_median_s": statistics.median(t for t, _ in times[1:]),
            "first_solve_time_s": statistics.median(s for _, s in times[1:]),
            "repeats": repeat,
        }
    )
    return rows


def markdown(rows) -> str:
    lines = [
        "| what | wall (s), median | x import numpy | plan solve_time_s (s) | repeats |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        ratio = f"{r['ratio_to_numpy_import']:.2f}" if "ratio_to_numpy_import" in r else ""
        solve = f"{r['first_solve_time_s']:.4f}" if "first_solve_time_s" in r else ""
        lines.append(
            f"| {r['case']} | {r['time_median_s']:.3f} | {ratio} | {solve} | {r['repeats']} |"
        )
    return "\n".join(lines)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--repeat", type=int, default=REPEAT, help="fresh processes per row (default %(default)s)"
    )
    args = parser.parse_args()
    print(markdown(cold_start_rows(args.repeat)))


if __name__ == "__main__":
    main()
