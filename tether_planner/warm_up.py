"""Compile every numba kernel once.

Into numba's on-disk cache and into the ahead-of-time extension.

A kernel compiles on its first call in a process with no valid cache entry
(after an install or an edit of its module): about 9 s on these machines. make
runs this before the tests and the demo, so that a ROS node's first plan or a
test with a timeout is never the call that compiles. When the ahead-of-time
extension (:mod:`tether_planner.compiled`) is missing or stale, it is rebuilt
from the JIT kernels in a child process (about 10 s more); a build failure (no C
compiler, a numba without ``numba.pycc``) is reported and leaves the JIT kernels
in use. With everything up to date it takes about 0.1 s.

Usage:  python -m tether_planner.warm_up
"""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

_PACKAGE = Path(__file__).resolve().parent
_KERNEL_DIRECTORIES = (_PACKAGE, _PACKAGE / "optimize")
"""The package's directories whose modules define kernels (see :func:`discard_stale_kernels`)."""
_SOURCES_STAMP = _PACKAGE / "__pycache__" / "kernel-sources.sha256"


def discard_stale_kernels() -> bool:
    """Drop numba's cached kernels when any module source changed since the last warm-up.

    numba checks a cached kernel against its own module's file only, so a kernel that inlines
    one from another module (trajectory's plan loop calls free_arc's and tension_arc's steps)
    keeps running the old code after an edit of that other module. One hash over every module
    of the kernel directories decides instead. Returns True when caches were dropped.
    """
    sources = sorted(p for d in _KERNEL_DIRECTORIES for p in d.glob("*.py"))
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sources)).hexdigest()
    if _SOURCES_STAMP.exists() and _SOURCES_STAMP.read_text() == digest:
        return False
    for cached in (c for d in _KERNEL_DIRECTORIES for c in (d / "__pycache__").glob("*.nb[ic]")):
        cached.unlink()
    _SOURCES_STAMP.parent.mkdir(exist_ok=True)
    _SOURCES_STAMP.write_text(digest)
    return True


def warm_up() -> float:
    """Call each compiled entry point once on a small input; returns the seconds it took.

    Also loads the constrained solver (scipy.optimize, not counted in the seconds): a
    long-lived process that calls this (the planner node, a sweep worker) would otherwise pay
    its import, about 0.25 s, inside its first plan under side conditions and out of that plan's
    ``max_solve_time`` (measured: a process's first Hill single arc on the keep-out sphere, tau 5
    / 15 min, 0.42 s, the next 0.16 s; with the module loaded first, 0.17 s). The CLI does not
    call this: its plans without side conditions never import the module.
    """
    import scipy.optimize  # noqa: F401  (loaded, not used here)

    from .free_arc import free_arc_extremes, propagate_free
    from .hill_arc import (
        capped_hill_tension_arcs,
        hill_arc_start_states,
        hill_plan_metrics,
        hill_plan_metrics_hessian,
        hill_release_hessian,
        hill_release_sensitivity,
        hill_release_states,
        hill_tension_arc_extremes,
        hill_tension_sample_maps,
        hill_tension_transition,
        propagate_hill_tension,
    )
    from .optimize.decision import project_rows
    from .optimize.step_kernels import (
        FLAT,
        modified_newton_steps,
        newton_proposals,
        stencil_derivatives_of,
        stop_at_noise,
        sufficient_ascent,
    )
    from .orbit import ReferenceOrbit
    from .problem import LoftingProblem, Plan
    from .tension_arc import (
        angle_since_perishuttle,
        capped_tension_arcs,
        phase_of_state,
        propagate_constant_rate,
        propagate_tension,
        shuttle_elements,
        solve_phase,
        tension_arc_end_and_extremes,
        time_since_perishuttle,
    )
    from .trajectory import (
        fly_to_release,
        plan_extremes,
        release_quantities,
        release_states,
    )
    from .two_body import propagate

    start = time.perf_counter()
    omega = ReferenceOrbit.from_period(5400.0).omega
    state, dt = np.array([[100.0, 50.0, 3.0, -10.0]]), np.array([300.0])
    propagate_free(state, dt, omega)
    propagate_tension(state, dt, 2.0, omega)
    tension_arc_end_and_extremes(state, dt, 2.0, omega)
    capped_tension_arcs(state, dt, 2.0, omega, 5.0)
    propagate_constant_rate(state, dt, omega)
    release_states([0.0], [[3000.0]], 10.0, 2.0, 3600.0, omega)
    plan_extremes([0.0], [[3000.0]], 10.0, 2.0, 3600.0, omega)
    orbit = ReferenceOrbit.from_period(5400.0)
    for extremes in (False, True):
        fly_to_release([0.0], [[3000.0]], 10.0, 2.0, 3600.0, orbit, extremes=extremes)
    release_quantities(state, orbit)
    free_arc_extremes(state, dt, omega)
    el = shuttle_elements(np.array([1000.0]), np.array([7.0]), np.array([-46000.0]), 2.0)
    phi = np.array([0.5])
    time_since_perishuttle(phi, el)
    angle_since_perishuttle(phi, el)
    phase_of_state(np.array([1000.0]), np.array([7.0]), el)
    solve_phase(np.array([10.0]), el)
    propagate(Plan(0.0, (3000.0,)), LoftingProblem(v0=10.0, tau_max=2.0, t_final=3600.0))
    propagate_hill_tension(state, dt, 2.0, omega)
    hill_tension_transition(state, dt, 2.0, omega)
    hill_tension_arc_extremes(state, dt, 2.0, omega)
    capped_hill_tension_arcs(state, dt, 2.0, omega, 5.0)
    hill_release_states([0.0], [[3000.0]], 10.0, 2.0, 3600.0, omega)
    hill_release_sensitivity([0.0], [[3000.0]], 10.0, 2.0, 3600.0, omega)
    hill_release_hessian([0.0], [[3000.0]], 10.0, 2.0, 3600.0, omega)
    hill_plan_metrics_hessian(
        [0.0], [[3000.0]], 10.0, 2.0, 3600.0, ReferenceOrbit.from_period(5400.0)
    )
    hill_plan_metrics([0.0], [[3000.0]], 10.0, 2.0, 3600.0, ReferenceOrbit.from_period(5400.0))
    hill_arc_start_states([0.0], [[3000.0]], 10.0, 2.0, 3600.0, omega)
    hill_tension_sample_maps(state[0], 0.0, 300.0, [100.0, 200.0], 2.0, omega)
    project_rows([[0.1, 0.5, 0.5, 0.9]])
    pair = np.array([0]), np.array([1])
    stencil_derivatives_of(np.ones((1, 7)), np.full((1, 2), 1e-4), *pair)
    modified_newton_steps(np.ones((1, 2)), -np.eye(2)[None], np.ones(1), np.ones(2))
    # One Newton start's bookkeeping, with the dtypes local._newton passes.
    z, f0, g, h = np.array([[0.1, 0.5]]), np.ones(1), np.ones((1, 2)), -np.eye(2)[None]
    peak, active, success, corner = (np.zeros(1, dtype=bool) for _ in range(4))
    nit, reason, outcome = (np.zeros(1, dtype=np.int64) for _ in range(3))
    state = (active, success, corner, reason, outcome)
    newton_proposals(z, f0, g, h, peak, np.ones(1), nit, *state, True, np.ones(4), np.ones(2))
    sufficient_ascent(f0, f0, g, z, z)
    stop_at_noise(np.zeros(1, dtype=np.int64), FLAT, f0, g, peak, *state, 1e-8)
    return time.perf_counter() - start


BUILD_FLAG = "--build-aot"
"""Argument of the child process that compiles the JIT kernels and builds the extension."""


def main(argv=None) -> int:
    """``python -m tether_planner.warm_up [--build-aot]``: warm the kernels; exit status."""
    from . import compiled

    argv = sys.argv[1:] if argv is None else list(argv)
    if argv not in ([], [BUILD_FLAG]):
        print(f"usage: python -m tether_planner.warm_up (got {' '.join(argv)!r})", file=sys.stderr)
        return 2
    # Before any kernel loads from numba's cache (the build compiles from it too).
    dropped = discard_stale_kernels()
    if argv == [BUILD_FLAG]:
        return _build()
    seconds = warm_up()
    if seconds > 1.0:
        print(
            f"tether_planner: compiled the arc kernels in {seconds:.1f} s (cached for later runs)"
        )
    # Up to date, warm_up called nothing it lacks, and numba's caches (for a process
    # that switches to JIT, or TETHER_PLANNER_KERNELS=jit) were kept: nothing to do.
    # Otherwise the child below refills them.
    if compiled.kernel_source() == "aot" and not dropped:
        return 0
    if os.environ.get(compiled.KERNELS_ENV) == "jit":
        return 0
    # A fresh interpreter: this one may have called some kernels through the (stale) extension, and
    # the build needs every entry point compiled by numba with the signature Python calls it with.
    env = dict(os.environ, **{compiled.KERNELS_ENV: "jit"})
    return subprocess.run(
        [sys.executable, "-m", __spec__.name, BUILD_FLAG], env=env, check=False
    ).returncode


def _build() -> int:
    from . import compiled

    seconds = warm_up()
    if seconds > 1.0:
        print(
            f"tether_planner: compiled the arc kernels in {seconds:.1f} s (cached for later runs)"
        )
    start = time.perf_counter()
    try:
        exports = compiled.build_aot()
    except Exception as exc:  # noqa: BLE001 - any failure leaves the working JIT kernels; say why
        print(
            "tether_planner: WARNING: the ahead-of-time kernel build failed "
            f"({type(exc).__name__}: {exc}); "
            "processes use the JIT kernels (about 0.4 s more to start)",
            file=sys.stderr,
        )
        return 0
    print(
        f"tether_planner: built the ahead-of-time kernels ({len(exports)} entry points) in "
        f"{time.perf_counter() - start:.1f} s"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
