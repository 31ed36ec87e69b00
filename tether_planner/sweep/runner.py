"""One row per plan: run a case, and run a chunk of cases (the unit of work an engine hands out).

A row holds the case's identity (``case_index``, ``case_id``), every input field (``in_*`` columns,
SI unit suffixes), every scalar key of ``tether-plan optimize --json``
(:meth:`PlanSolution.to_json_dict`; lists and dicts are left out), and ``plan_wall_time_s``, the
wall time of the whole case in the process that ran it (the JSON's ``solve_time_s`` is the
optimization alone).
"""

from __future__ import annotations

import time

from .spec import FIELDS, input_column, problem_of

ERROR_STATUS = "ERROR"
"""Status of a row whose plan raised.

Kept (with the exception as message) so no case goes missing.
"""

_prepared = False


def prepare_process() -> None:
    """Make this process ready to plan rows, once (a no-op after the first call).

    Warms the numba kernels, and runs BLAS on one thread: a plan's matrices are tiny, so threads
    only compete with the other workers, and a threaded BLAS sums in another order, which moves a
    sensitive plan's result (an infeasible case's evaluation count, the last digits of Delta E).
    With one thread everywhere (Dask's nanny starts its workers so too), a row is the same on every
    engine.
    """
    global _prepared
    if not _prepared:
        import scipy.linalg  # noqa: F401 - load every BLAS the planner uses before limiting it
        from threadpoolctl import threadpool_limits

        from ..optimizer import plan  # noqa: F401
        from ..warm_up import warm_up

        warm_up()
        threadpool_limits(limits=1)
        _prepared = True


def input_columns(inputs: dict) -> dict:
    """The ``in_*`` columns of a case; tension_arcs as text, since it is an integer or 'auto'."""
    return {
        input_column(k): (str(inputs[k]) if k == "tension_arcs" else inputs[k]) for k in FIELDS
    }


def run_case(index: int, case_id: str, inputs: dict) -> dict:
    """Plan one case and return its row (see the module docstring)."""
    from ..optimizer import plan

    start = time.perf_counter()
    row = {"case_index": index, "case_id": case_id, **input_columns(inputs)}
    try:
        out = plan(problem_of(inputs)).to_json_dict()
        row.update({k: v for k, v in out.items() if not isinstance(v, (list, dict))})
    except Exception as exc:  # noqa: BLE001 - one failed plan must not lose the chunk's other rows
        row.update(status=ERROR_STATUS, message=f"{type(exc).__name__}: {exc}")
    row["plan_wall_time_s"] = time.perf_counter() - start
    return row


def run_chunk(chunk) -> list:
    """Rows of ``chunk``, a sequence of (case_index, case_id, inputs).

    The task each engine runs.
    """
    prepare_process()
    return [run_case(index, cid, inputs) for index, cid, inputs in chunk]
