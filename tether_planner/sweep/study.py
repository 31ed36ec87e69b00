"""Run a sweep into an output directory: skip what is written, plan the rest, report progress."""

from __future__ import annotations

import time
from dataclasses import dataclass

from ..progress import Progress
from .spec import case_id
from .store import SweepStore, cases_digest


@dataclass(frozen=True)
class SweepResult:
    """What a sweep did.

    Attributes
    ----------
    cases : int
        Cases in the spec (plans).
    skipped : int
        Cases already in the output before this run (not planned again).
    planned : int
        Cases planned by this run.
    seconds : float
        Wall time of this run's planning, set-up of the engine included (s).
    rows : int
        Rows in the output at the end (one per case).
    """

    cases: int
    skipped: int
    planned: int
    seconds: float
    rows: int

    @property
    def plans_per_second(self) -> float:
        """Throughput of this run (plans/s); 0 when nothing was planned."""
        return self.planned / self.seconds if self.planned and self.seconds > 0 else 0.0


def _duration(seconds: float) -> str:
    seconds = int(round(seconds))
    return (
        f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"
        if seconds >= 3600
        else f"{seconds // 60}:{seconds % 60:02d}"
    )


def run_sweep(spec, out_dir, engine, show_progress: bool = True, on_progress=None) -> SweepResult:
    """Plan every case of ``spec`` not yet in ``out_dir`` with ``engine``; returns a SweepResult.

    Parameters
    ----------
    spec : SweepSpec
        The sweep.
    out_dir : str or Path
        Output directory (see :mod:`tether_planner.sweep.store`); created if missing.
    engine : SerialEngine or DaskEngine
        Runs the chunks.
    show_progress : bool
        Draw the progress bar (plans/s and ETA) on stderr.
    on_progress : callable, optional
        ``on_progress(done, total)`` after each chunk is written (done and total in plans of this
        run).

    Raises
    ------
    StoreError
        ``out_dir`` holds another spec's rows, another sweep is writing it, or it cannot be
        written.
    """
    with SweepStore(out_dir) as store:
        store.claim(spec, cases_digest(spec))
        done = store.done_ids()
        # A CSV line cut short by a kill goes; the header becomes the parts' columns.
        store.consolidate(parquet=False)
        todo = []
        for index, inputs in enumerate(spec.cases()):
            cid = case_id(inputs)
            if cid not in done:
                todo.append((index, cid, inputs))
        bar = Progress(len(todo), enabled=show_progress and bool(todo))
        start = time.perf_counter()
        planned = 0

        def write(rows):
            nonlocal planned
            store.append(rows)
            planned += len(rows)
            elapsed = time.perf_counter() - start
            rate = planned / elapsed if elapsed > 0 else 0.0
            eta = _duration((len(todo) - planned) / rate) if rate > 0 else "?"
            bar.update(planned, f"{planned}/{len(todo)} plans, {rate:.1f} plans/s, ETA {eta}")
            if on_progress is not None:
                on_progress(planned, len(todo))

        if todo:
            engine.run(todo, write)
        seconds = time.perf_counter() - start
        bar.close()
        rows = store.consolidate().num_rows
    return SweepResult(
        cases=spec.size, skipped=spec.size - len(todo), planned=planned, seconds=seconds, rows=rows
    )


def write_report(out_dir, line=None, heatmap=None) -> list:
    """Pareto fronts (pareto.csv/.parquet, pareto_summary.json) and plots of ``out_dir``'s sweep.

    ``line`` ({'x': field, 'series': field or None}) and ``heatmap`` ({'x': field, 'y': field})
    override the spec's plot axes; they are validated as the spec's ``plots`` section. Returns the
    written paths.

    Raises
    ------
    StoreError
        ``out_dir`` holds no sweep (no spec.json or no rows).
    SpecError
        An override names a field that is not a swept axis.
    """
    import json
    from pathlib import Path

    from .pareto import write_pareto
    from .plots import write_plots
    from .spec import parse_spec
    from .store import SPEC_NAME, StoreError

    path = Path(out_dir) / SPEC_NAME
    try:
        recorded = json.loads(path.read_text(encoding="utf-8"))["spec"]
    except (OSError, ValueError, KeyError):
        raise StoreError(
            f"{str(out_dir)!r} holds no sweep ({SPEC_NAME} missing or unreadable)"
        ) from None
    plots = dict(recorded.get("plots") or {})
    for kind, override in (("line", line), ("heatmap", heatmap)):
        if override:
            plots[kind] = dict(plots.get(kind) or {}, **override)
    spec = parse_spec(dict(recorded, plots=plots))
    rows = SweepStore(out_dir).read().to_pylist()
    if not rows:
        raise StoreError(f"{str(out_dir)!r} holds no rows yet")
    return write_pareto(out_dir, rows) + write_plots(
        out_dir, rows, dict(spec.line), dict(spec.heatmap)
    )
