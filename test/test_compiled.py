"""The two sources of the kernels' machine code (tether_planner.compiled).

The ahead-of-time extension that ``warm_up`` builds, and numba's JIT dispatchers, give the same
plans; a process that plans with the extension never imports numba; a call to a kernel the
extension does not export switches to JIT and keeps working.

Each case runs in a fresh interpreter: the source is chosen once per process, at import.
"""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from tether_planner import compiled

PLAN_SCRIPT = """
import json, sys
from tether_planner import compiled
from tether_planner.optimizer import plan
from tether_planner.problem import LoftingProblem
out = []
keys = ("theta0_rad", "switch_times_s", "delta_e_j_kg", "max_reel_in_speed_m_s", "iterations",
        "evaluations", "status")
for kwargs in ({"t_final": 1800.0}, {"t_final": 5400.0, "tension_arcs": 2},
               {"t_final": 1800.0, "model": "hill"}):
    sol = plan(LoftingProblem(v0=10.0, tau_max=2.0, **kwargs))
    d = sol.to_json_dict()
    out.append({k: d[k] for k in keys})
numba = "numba" in sys.modules
print(json.dumps({"source": compiled.kernel_source(), "numba": numba, "plans": out}))
"""


def run_python(script: str, kernels: str) -> dict:
    env = dict(os.environ, **{compiled.KERNELS_ENV: kernels})
    done = subprocess.run(
        [sys.executable, "-c", script],
        check=False,
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.splitlines()[-1])


@pytest.fixture(scope="module")
def aot_available():
    if compiled.NOT_AOT_REASON is not None and os.environ.get(compiled.KERNELS_ENV) != "jit":
        pytest.skip(f"no usable ahead-of-time build: {compiled.NOT_AOT_REASON}")


def test_aot_and_jit_plans_agree(aot_available):
    aot = run_python(PLAN_SCRIPT, "aot")
    jit = run_python(PLAN_SCRIPT, "jit")
    # Every kernel these plans call is exported (warm_up calls each entry
    # point), so none switched to JIT.
    assert (aot["source"], aot["numba"]) == ("aot", False)
    assert (jit["source"], jit["numba"]) == ("jit", True)
    for a, j in zip(aot["plans"], jit["plans"], strict=True):
        # Same LLVM IR through two compile pipelines: equal to rounding; the iterates may differ in
        # the last bits, so counts get an allowance of one iteration / one stencil.
        assert a["status"] == j["status"]
        assert a["theta0_rad"] == pytest.approx(j["theta0_rad"], rel=1e-9, abs=1e-12)
        assert a["switch_times_s"] == pytest.approx(j["switch_times_s"], rel=1e-9)
        assert a["delta_e_j_kg"] == pytest.approx(j["delta_e_j_kg"], rel=1e-12)
        assert a["max_reel_in_speed_m_s"] == pytest.approx(j["max_reel_in_speed_m_s"], rel=1e-9)
        assert abs(a["iterations"] - j["iterations"]) <= 1


def test_unexported_kernel_switches_to_jit(aot_available):
    # A kernel the extension does not export (here one defined after the build, outside the
    # package; not cached: a -c script has no file) switches every kernel to JIT at its
    # first call, and plans still work: the package's globals now hold dispatchers, which
    # the JIT-compiled kernels need.
    script = """
import json
from tether_planner import compiled
from tether_planner.optimizer import plan
from tether_planner.problem import LoftingProblem

@compiled.jit(cache=False)
def twice(x):
    return 2.0 * x

before = compiled.kernel_source()
value = twice(1.5)
after = compiled.kernel_source()
sol = plan(LoftingProblem(v0=10.0, tau_max=2.0, t_final=1800.0))
print(json.dumps({"before": before, "after": after, "value": value, "status": sol.status}))
"""
    got = run_python(script, "auto")
    assert (got["before"], got["after"], got["value"], got["status"]) == ("aot", "jit", 3.0, "OK")


def test_ieee_division_in_the_extension(aot_available):
    # omega = 0 divides by zero inside the free-arc solution: pycc's default ('python') error model
    # would raise ZeroDivisionError; build_aot compiles with the numpy one, as the dispatchers are.
    script = """
import json
import numpy as np
from tether_planner import compiled
from tether_planner.free_arc import propagate_free
y = propagate_free(np.array([[100.0, 50.0, 3.0, -10.0]]), np.array([300.0]), 0.0)
print(json.dumps({"source": compiled.kernel_source(), "y": y.tolist()}))
"""
    aot, jit = run_python(script, "aot"), run_python(script, "jit")
    assert (aot["source"], jit["source"]) == ("aot", "jit")
    assert np.array_equal(aot["y"], jit["y"], equal_nan=True)


def test_bad_kernel_mode_is_refused():
    env = dict(os.environ, **{compiled.KERNELS_ENV: "fast"})
    done = subprocess.run(
        [sys.executable, "-c", "import tether_planner.compiled"],
        check=False,
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode != 0
    assert "TETHER_PLANNER_KERNELS must be one of auto, aot, jit, got 'fast'" in done.stderr


def test_nodes_use_the_gil_releasing_jit_kernels(aot_available):
    # A plan runs beside signal handling and setpoint timers: the node's
    # kernels must be numba's (nogil).
    script = (
        "import json, tether_planner.nodes.planner_node\n"
        "from tether_planner import compiled\n"
        "print(json.dumps({'source': compiled.kernel_source()}))"
    )
    env = {k: v for k, v in os.environ.items() if k != compiled.KERNELS_ENV}
    done = subprocess.run(
        [sys.executable, "-c", script],
        check=False,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout.splitlines()[-1]) == {"source": "jit"}


def test_warm_up_loads_the_constrained_solver_a_plain_plan_does_not():
    """warm_up loads scipy.optimize; a plan without active side conditions does not.

    In a fresh process: the CLI's start-up stays lean, and the node's and the sweep workers'
    first constrained plan does not pay the import inside its time budget.
    """
    script = """
import json, sys
from tether_planner.optimizer import plan
from tether_planner.problem import LoftingProblem
from tether_planner.warm_up import warm_up
plan(LoftingProblem(v0=10.0, tau_max=2.0, t_final=1800.0, model="hill"))
before = "scipy.optimize" in sys.modules
warm_up()
print(json.dumps({"before": before, "after": "scipy.optimize" in sys.modules}))
"""
    assert run_python(script, os.environ.get(compiled.KERNELS_ENV, "auto")) == {
        "before": False,
        "after": True,
    }
