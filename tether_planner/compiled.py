"""What the compiled (numba) kernels share: the compile options and the array layout they take.

numba compiles the per-arc solutions (free arcs, full-tension arcs, Carlson's
integrals) to machine code: a finite-difference stencil of a few dozen plans
then costs microseconds per plan instead of the hundreds of numpy calls, each a
few microseconds of overhead, that the same formulas cost as array expressions.
Compiled code is cached on disk next to the modules, so only the first import
on a machine compiles.
"""

from __future__ import annotations

import numpy as np
from numba import njit

jit = njit(cache=True, nogil=True, error_model="numpy")
"""Options of every kernel: cached on disk, GIL released, IEEE division (x/0 = inf, not an exception)."""


def contiguous(a) -> np.ndarray:
    """A C-contiguous, writeable float array, the one layout the kernels are compiled for."""
    a = np.ascontiguousarray(a, dtype=float)
    return a if a.flags.writeable else a.copy()
