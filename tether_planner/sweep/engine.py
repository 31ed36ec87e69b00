"""Engines that run chunks of cases: in this process, or on Dask distributed workers.

Both hand out chunks of cases (:func:`tether_planner.sweep.runner.run_chunk`) and pass each
finished chunk's rows to ``on_rows`` in this process, which alone writes the output: a worker that
dies loses only the chunks it held, which Dask runs again elsewhere, and each chunk's rows arrive
here exactly once.

Chunk size. A plan costs 5 ms (one tension arc) to seconds (``tension_arcs='auto'``, bounded by
``max_solve_time``), so no fixed size fits: by default (:class:`ChunkSizer`) each chunk is sized
from the mean plan time seen so far to last about ``TARGET_CHUNK_S``, starting from ``FIRST_CHUNK``
plans, and never more than an even share of what is left (so the last chunks do not leave workers
idle). The numbers (bench/bench_sweep.py, 540 single-arc plans, 2 workers; BENCHMARKS.md): the
serial loop spends 9.8 ms of CPU per plan; on 2 workers the engine's CPU per plan, everything
counted (scheduler, this process writing the rows, workers), is 24.9 ms with chunks of 1 plan, 13.8
with 4, 11.0 with 16, 10.7 with 64 and 9.3-10.6 with 256 or the default: a task costs about 15 ms
of CPU, so it must carry 0.1 s of work or more to cost less than a tenth. Wall-clock ratios on that
machine (shared, load 4-6 on 2 cores) moved by +-0.3 from run to run and say less. Bigger chunks
lose more work when a worker dies and leave a worker idle at the end of a sweep; 0.5 s a chunk
keeps the overhead at a few per cent for any plan cost.
"""

from __future__ import annotations

import itertools
import logging
import math
import os

from .runner import run_chunk

TARGET_CHUNK_S = 0.5
"""Work per chunk the default sizing aims at (s); see the module docstring for the numbers."""
FIRST_CHUNK = 4
"""Plans in each first chunk, before any plan time is known."""
MAX_CHUNK = 512
"""Largest chunk (plans)."""
IN_FLIGHT_PER_WORKER = 2
"""Chunks submitted per worker at a time.

One running, one queued, so no worker waits for this process.
"""
WARM_UP_PLUGIN = "tether-planner-warm-up"


class EngineError(RuntimeError):
    """A chunk failed on the cluster for good (e.g. it killed its worker too often).

    The rows written stay.
    """


class ChunkSizer:
    """Sizes of successive chunks: fixed, or adaptive to ``TARGET_CHUNK_S``.

    Parameters
    ----------
    size : int or None
        Plans per chunk; None to adapt.
    workers : int
        Workers sharing the chunks (bounds a chunk to an even share of what is left).
    """

    def __init__(self, size=None, workers: int = 1):
        self.size = size
        self.workers = max(int(workers), 1)
        self._plans = 0
        self._seconds = 0.0

    def observe(self, rows: list) -> None:
        """Account a finished chunk's plan times (``plan_wall_time_s`` of its rows, s)."""
        self._plans += len(rows)
        self._seconds += sum(r["plan_wall_time_s"] for r in rows)

    def next_size(self, remaining: int) -> int:
        """Plans in the next chunk when ``remaining`` plans are not yet handed out."""
        if self.size is not None:
            return self.size
        if self._plans == 0:
            size = FIRST_CHUNK
        else:
            size = round(TARGET_CHUNK_S / max(self._seconds / self._plans, 1e-6))
        share = math.ceil(remaining / (self.workers * IN_FLIGHT_PER_WORKER))
        return int(min(max(size, 1), MAX_CHUNK, max(share, 1)))


def _chunks(cases, sizer: ChunkSizer):
    """Generator of chunks (lists of cases) with sizes from ``sizer``.

    Asked when each chunk is needed.
    """
    cases = list(cases)
    at = 0
    while at < len(cases):
        size = sizer.next_size(len(cases) - at)
        yield cases[at : at + size]
        at += size


class SerialEngine:
    """Every chunk in this process, one after the other (``--workers 0``.

    The reference for the others).
    """

    workers = 1

    def __init__(self, chunk_size=None):
        self.chunk_size = chunk_size

    def run(self, cases, on_rows) -> None:
        """Run ``cases`` ((case_index, case_id, inputs) triples).

        ``on_rows(rows)`` after each chunk.
        """
        sizer = ChunkSizer(self.chunk_size, 1)
        for chunk in _chunks(cases, sizer):
            rows = run_chunk(chunk)
            sizer.observe(rows)
            on_rows(rows)


def _warm_up_plugin():
    from distributed import WorkerPlugin

    class WarmUp(WorkerPlugin):
        """Warm the numba kernels when a worker starts (also a restarted one).

        Before its first plan.
        """

        def setup(self, worker):
            from .runner import prepare_process

            prepare_process()

    return WarmUp()


def local_cluster(workers: int, silence_logs=logging.ERROR):
    """Dask LocalCluster of ``workers`` single-threaded worker processes, on 127.0.0.1 only.

    The dashboard is off. The scheduler's HTTP server (health and metrics, which Dask always
    starts) gets a free port on 127.0.0.1: its default, 8787, is often taken by another cluster on
    the machine.
    """
    from distributed import LocalCluster

    return LocalCluster(
        n_workers=workers,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
        silence_logs=silence_logs,
    )


class DaskEngine:
    """Chunks as Dask distributed tasks.

    Parameters
    ----------
    scheduler : str or None
        Address of an existing scheduler (``tcp://host:port``); None starts a LocalCluster of
        worker processes bound to 127.0.0.1, dashboard off, closed when the sweep ends. The workers
        of an existing cluster need tether_planner importable.
    workers : int or None
        Worker processes of the LocalCluster (default: one per core); ignored with ``scheduler``.
    chunk_size : int or None
        Plans per task; None to size by :class:`ChunkSizer`.
    """

    def __init__(self, scheduler=None, workers=None, chunk_size=None):
        self.scheduler = scheduler
        self.workers = workers or os.cpu_count() or 1
        self.chunk_size = chunk_size

    def _client(self):
        from distributed import Client

        if self.scheduler:
            return Client(self.scheduler, timeout="30s"), None
        cluster = local_cluster(self.workers)
        return Client(cluster), cluster

    def run(self, cases, on_rows) -> None:
        """Run ``cases`` ((case_index, case_id, inputs) triples).

        ``on_rows(rows)`` here after each chunk.
        """
        from distributed import as_completed

        client, cluster = self._client()
        try:
            client.register_plugin(_warm_up_plugin(), name=WARM_UP_PLUGIN)
            workers = max(len(client.scheduler_info()["workers"]), 1)
            sizer = ChunkSizer(self.chunk_size, workers)
            chunks = _chunks(cases, sizer)
            token = os.urandom(4).hex()
            counter = itertools.count()

            def submit():
                chunk = next(chunks, None)
                if chunk is None:
                    return None
                # pure=False: a chunk is run for its rows, never shared with another sweep's
                # identical chunk.
                return client.submit(
                    run_chunk, chunk, key=f"tether-sweep-{token}-{next(counter)}", pure=False
                )

            futures = as_completed(
                [f for f in (submit() for _ in range(workers * IN_FLIGHT_PER_WORKER)) if f]
            )
            for future in futures:
                try:
                    rows = future.result()
                except Exception as exc:  # noqa: BLE001 - Dask re-raises whatever ended the task
                    raise EngineError(
                        f"a chunk failed on the cluster ({type(exc).__name__}: {exc}); the rows "
                        "written so far are kept, and a rerun resumes"
                    ) from exc
                future.release()
                sizer.observe(rows)
                on_rows(rows)
                following = submit()
                if following is not None:
                    futures.add(following)
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
