"""What the compiled (numba) kernels share.

The compile options, the array layout they take, and where their machine code comes from.

numba compiles the per-arc solutions (free arcs, full-tension arcs, Carlson's
integrals) to machine code: a finite-difference stencil of a few dozen plans
then costs microseconds per plan instead of the hundreds of numpy calls, each a
few microseconds of overhead, that the same formulas cost as array expressions.

The machine code comes from one of two places, chosen once per process when this module is
imported:

* **ahead of time** (the default when it is up to date): ``python -m tether_planner.warm_up`` (run
  by ``make``) compiles the kernels called from Python (the entry points) with ``numba.pycc`` into
  one extension module next to this file, ``_aot_kernels.*.so``, and writes ``_aot_kernels.json``:
  the exported kernels and the SHA-256 of every module that defines a kernel (plus this one,
  numpy's version and the interpreter's). When the digest matches, each entry point *is* the
  extension's function: the process never imports numba (0.15 s) and never pays numba's first
  dispatch (0.25 s: numba builds its typing and lowering registries before it can load even a
  cached kernel), which is what made a one-plan process spend 0.3-0.4 s before its first 10-ms
  plan.
* **just in time** (``numba.njit``, cached on disk): when the extension is missing or stale (the
  sources changed since the build), with ``TETHER_PLANNER_KERNELS=jit``, or as soon as Python calls
  a kernel the extension does not export (an internal kernel called by a test, a kernel added after
  the build): then every kernel switches to its JIT dispatcher at once, since a JIT-compiled kernel
  can only call other dispatchers.

The extension's functions hold the GIL (pycc has no ``nogil``); a kernel call is microseconds.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import json
import os
import sys
import threading

import numpy as np

OPTIONS = {"cache": True, "nogil": True, "error_model": "numpy"}
"""numba options of every kernel: cached on disk, GIL released, IEEE division (x/0 = inf)."""
KERNELS_ENV = "TETHER_PLANNER_KERNELS"
"""Environment variable choosing the kernels.

``auto`` (default: ahead-of-time when up to date, else JIT), ``aot`` (fail if the ahead-of-time
build is not usable) or ``jit`` (never use it)."""
AOT_MODULE = "_aot_kernels"
"""Name of the ahead-of-time extension module inside this package."""
PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
MANIFEST_PATH = os.path.join(PACKAGE_DIR, AOT_MODULE + ".json")
_PACKAGE = __name__.rpartition(".")[0]


def module_path(module: str) -> str:
    """Source file of a module of this package (``tether_planner.free_arc``: ``free_arc.py``)."""
    return os.path.join(PACKAGE_DIR, *module.split(".")[1:]) + ".py"


def source_digest(modules) -> str:
    """SHA-256 over the sources of ``modules`` (of this package), numpy's and Python's versions.

    Raises OSError when a module's file is gone.
    """
    digest = hashlib.sha256(f"{np.__version__}|{sys.version}".encode())
    for module in sorted(modules):
        with open(module_path(module), "rb") as f:
            digest.update(module.encode() + b"\0" + f.read() + b"\0")
    return digest.hexdigest()


def _load_aot():
    """(extension module, {kernel key: exported symbol}, reason it is not used or None)."""
    mode = os.environ.get(KERNELS_ENV, "auto")
    if mode not in ("auto", "aot", "jit"):
        raise ValueError(f"{KERNELS_ENV} must be one of auto, aot, jit, got {mode!r}")
    if mode == "jit":
        return None, {}, f"{KERNELS_ENV}=jit"
    try:
        with open(MANIFEST_PATH, encoding="utf-8") as f:
            manifest = json.load(f)
        stale = manifest["digest"] != source_digest(manifest["modules"])
        reason = "the kernel sources changed since the ahead-of-time build" if stale else None
    except FileNotFoundError:
        manifest, reason = (
            None,
            "no ahead-of-time build (python -m tether_planner.warm_up makes it)",
        )
    except (OSError, ValueError, KeyError, TypeError) as exc:
        manifest, reason = None, f"unreadable {MANIFEST_PATH}: {exc}"
    module = None
    if reason is None:
        try:
            module = importlib.import_module(f"{_PACKAGE}.{AOT_MODULE}")
        except ImportError as exc:
            reason = f"cannot import the ahead-of-time build: {exc}"
    if reason is not None:
        if mode == "aot":
            raise ImportError(f"{KERNELS_ENV}=aot but {reason}")
        return None, {}, reason
    return module, dict(manifest["exports"]), None


_aot, _exports, NOT_AOT_REASON = _load_aot()
_lock = threading.Lock()
_kernels: dict = {}
"""Every decorated Python function by key ``module.qualname``, in decoration order."""
_bound: dict = {}
"""What :func:`jit` returned for each key (extension function, _LazyKernel or numba dispatcher)."""


def kernel_source() -> str:
    """``'aot'`` while this process runs the ahead-of-time extension, else ``'jit'``."""
    return "jit" if _aot is None else "aot"


_options: dict = {}
"""numba options of each key, when they differ from OPTIONS (see :func:`jit`)."""


def _njit(func, key: str):
    from numba import njit  # imported only when a kernel is JIT-compiled (0.15 s)

    return njit(**_options.get(key, OPTIONS))(func)


class _LazyKernel:
    """A kernel the extension does not export.

    The first call from Python switches the process to JIT.
    """

    def __init__(self, func, key: str):
        functools.update_wrapper(self, func)
        self._key = key

    def __call__(self, *args):
        return switch_to_jit()[self._key](*args)


def switch_to_jit() -> dict:
    """Replace every kernel by its numba dispatcher in the globals of the package's modules.

    Needed because a JIT-compiled kernel resolves the kernels it calls from its module's globals,
    and numba can only call a dispatcher there. Objects handed out before (extension functions,
    lazy kernels) keep working. Returns {key: dispatcher}.
    """
    global _aot, _exports
    with _lock:
        if _aot is None:
            return _bound
        new = {key: _njit(func, key) for key, func in _kernels.items()}
        old = {id(_bound[key]): (_bound[key], new[key]) for key in new}
        for name, module in list(sys.modules.items()):
            if module is None or not (name == _PACKAGE or name.startswith(_PACKAGE + ".")):
                continue
            for attr, value in list(vars(module).items()):
                pair = old.get(id(value))
                if pair is not None and pair[0] is value:
                    setattr(module, attr, pair[1])
        _bound.update(new)
        _aot, _exports = None, {}
        return _bound


def jit(func=None, **options):
    """Decorator of every kernel.

    The extension's compiled function when there is one, else a numba dispatcher.

    ``@jit`` uses OPTIONS; ``jit(func, **options)`` overrides some of them (e.g.
    ``inline='always'`` for a function only kernels call, which is then never exported).
    """
    if func is None:
        return functools.partial(jit, **options)
    key = f"{func.__module__}.{func.__qualname__}"
    with _lock:
        _kernels[key] = func
        if options:
            _options[key] = {**OPTIONS, **options}
        if _aot is None:
            kernel = _njit(func, key)
        elif key in _exports:
            kernel = getattr(_aot, _exports[key])
        else:
            kernel = _LazyKernel(func, key)
        _bound[key] = kernel
    return kernel


def build_aot(output_dir: str = PACKAGE_DIR, verbose: bool = False) -> dict:
    """Compile the entry points into the extension ``_aot_kernels`` and write its manifest.

    Run in a JIT process after every entry point has been called once (``warm_up``): an entry point
    is a kernel whose dispatcher has exactly one compiled signature (a kernel called only from
    other kernels has none; one called with several signatures would need a dispatcher of its own,
    and stays JIT). Returns {key: symbol} of the exports.
    """
    if _aot is not None:
        raise RuntimeError("build_aot needs the JIT kernels (run with TETHER_PLANNER_KERNELS=jit)")
    import numba.pycc.compiler as pycc_compiler
    from numba.core.compiler import Flags
    from numba.pycc import CC

    exports = {}
    cc = CC(AOT_MODULE)
    cc.verbose = verbose
    for key, dispatcher in _bound.items():
        if len(dispatcher.signatures) != 1 or not _kernels[key].__module__.startswith(
            _PACKAGE + "."
        ):
            continue
        symbol = key.replace(".", "__")
        cc.export(symbol, dispatcher.overloads[dispatcher.signatures[0]].signature)(_kernels[key])
        exports[key] = symbol

    class NumpyErrorModelFlags(Flags):
        """pycc compiles its exports with the default 'python' error model (x/0 raises).

        The kernels rely on IEEE division, as their dispatchers do (OPTIONS).
        """

        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            self.error_model = OPTIONS["error_model"]

    # Every module that defines a kernel: an exported kernel has its callees compiled in.
    modules = sorted(
        {f.__module__ for f in _kernels.values() if f.__module__.startswith(_PACKAGE + ".")}
        | {__name__}
    )
    digest = source_digest(
        modules
    )  # of the sources these kernels were compiled from, before any later edit
    build_dir = os.path.join(output_dir, f".{AOT_MODULE}.build-{os.getpid()}")
    os.makedirs(build_dir, exist_ok=True)
    saved = pycc_compiler.Flags
    pycc_compiler.Flags = NumpyErrorModelFlags
    try:
        cc.output_dir = build_dir
        cc.compile()
        (built,) = [name for name in os.listdir(build_dir) if name.startswith(AOT_MODULE)]
        # Replace, never overwrite in place: a running process keeps its mapped copy.
        os.replace(os.path.join(build_dir, built), os.path.join(output_dir, built))
    finally:
        pycc_compiler.Flags = saved
        for name in os.listdir(build_dir):
            os.remove(os.path.join(build_dir, name))
        os.rmdir(build_dir)
    manifest = {"digest": digest, "modules": modules, "exports": exports}
    tmp = os.path.join(output_dir, f".{AOT_MODULE}.json.{os.getpid()}")
    with open(tmp, "w", encoding="utf-8") as f:
        json.dump(manifest, f, indent=1, sort_keys=True)
    os.replace(tmp, os.path.join(output_dir, AOT_MODULE + ".json"))
    return exports


def contiguous(a) -> np.ndarray:
    """A C-contiguous, writeable float array, the one layout the kernels are compiled for."""
    a = np.ascontiguousarray(a, dtype=float)
    return a if a.flags.writeable else a.copy()
