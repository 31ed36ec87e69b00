"""Compile every numba kernel once and leave it in numba's on-disk cache.

A kernel compiles on its first call in a process with no valid cache entry
(after an install or an edit of its module): about 9 s on these machines. make
runs this before the tests and the demo, so that a ROS node's first plan or a
test with a timeout is never the call that compiles. With a valid cache it
takes well under a second.

Usage:  python -m tether_planner.warm_up
"""

from __future__ import annotations

import hashlib
import time
from pathlib import Path

import numpy as np

_PACKAGE = Path(__file__).resolve().parent
_SOURCES_STAMP = _PACKAGE / "__pycache__" / "kernel-sources.sha256"


def discard_stale_kernels() -> bool:
    """Drop numba's cached kernels when any module source changed since the last warm-up.

    numba checks a cached kernel against its own module's file only, so a kernel that inlines
    one from another module (trajectory's plan loop calls free_arc's and tension_arc's steps)
    keeps running the old code after an edit of that other module. One hash over every module
    of the package decides instead. Returns True when caches were dropped.
    """
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sorted(_PACKAGE.glob("*.py")))).hexdigest()
    if _SOURCES_STAMP.exists() and _SOURCES_STAMP.read_text() == digest:
        return False
    for cached in (_PACKAGE / "__pycache__").glob("*.nb[ic]"):
        cached.unlink()
    _SOURCES_STAMP.parent.mkdir(exist_ok=True)
    _SOURCES_STAMP.write_text(digest)
    return True


def warm_up() -> float:
    """Call each compiled entry point once on a small input; returns the seconds it took."""
    from .free_arc import free_arc_extremes, propagate_free
    from .hill_arc import (hill_plan_metrics, hill_release_sensitivity, hill_release_states,
                           hill_tension_arc_extremes, hill_tension_transition, propagate_hill_tension)
    from .orbit import ReferenceOrbit
    from .tension_arc import (angle_since_perishuttle, phase_of_state, propagate_tension, shuttle_elements,
                              solve_phase, tension_arc_end_and_extremes, time_since_perishuttle)
    from .trajectory import plan_extremes, release_states
    from .two_body import propagate

    start = time.perf_counter()
    omega = ReferenceOrbit.from_period(5400.0).omega
    state, dt = np.array([[100.0, 50.0, 3.0, -10.0]]), np.array([300.0])
    propagate_free(state, dt, omega)
    propagate_tension(state, dt, 2.0, omega)
    tension_arc_end_and_extremes(state, dt, 2.0, omega)
    release_states([0.0], [[3000.0]], 10.0, 2.0, 3600.0, omega)
    plan_extremes([0.0], [[3000.0]], 10.0, 2.0, 3600.0, omega)
    free_arc_extremes(state, dt, omega)
    el = shuttle_elements(np.array([1000.0]), np.array([7.0]), np.array([-46000.0]), 2.0)
    phi = np.array([0.5])
    time_since_perishuttle(phi, el)
    angle_since_perishuttle(phi, el)
    phase_of_state(np.array([1000.0]), np.array([7.0]), el)
    solve_phase(np.array([10.0]), el)
    propagate(0.0, [3000.0], v0=10.0, tau_max=2.0, t_final=3600.0, orbit=ReferenceOrbit.from_period(5400.0))
    propagate_hill_tension(state, dt, 2.0, omega)
    hill_tension_transition(state, dt, 2.0, omega)
    hill_tension_arc_extremes(state, dt, 2.0, omega)
    hill_release_states([0.0], [[3000.0]], 10.0, 2.0, 3600.0, omega)
    hill_release_sensitivity([0.0], [[3000.0]], 10.0, 2.0, 3600.0, omega)
    hill_plan_metrics([0.0], [[3000.0]], 10.0, 2.0, 3600.0, ReferenceOrbit.from_period(5400.0))
    return time.perf_counter() - start


def main() -> None:
    discard_stale_kernels()
    seconds = warm_up()
    if seconds > 1.0:
        print(f"tether_planner: compiled the arc kernels in {seconds:.1f} s (cached for later runs)")


if __name__ == "__main__":
    main()
