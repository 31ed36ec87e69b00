"""The output directory of a sweep: rows written incrementally, so an interrupted sweep resumes.

Layout of ``DIR``:

- ``parts/part-*.parquet``: one file per finished chunk, written to a temporary name and renamed,
  so a file is either whole or absent whatever kills the process. The parts are the record a
  resumed sweep reads: a case whose ``case_id`` is in a part is not planned again.
- ``sweep.csv``: the rows as CSV, appended chunk by chunk while the sweep runs (rebuilt from the
  parts when the sweep starts, which also drops a line cut short by a kill, and when it ends).
- ``sweep.parquet``: every row, one per case, sorted by ``case_index``; rebuilt from the parts at
  the end.
- ``spec.json``: the validated spec and a digest of its cases; a sweep into a DIR of another spec
  is refused.
- ``.lock``: held while a sweep writes, so two sweeps never write into one DIR.
"""

from __future__ import annotations

import fcntl
import hashlib
import io
import json
import os
import uuid
from pathlib import Path

PARTS = "parts"
CSV_NAME, PARQUET_NAME, SPEC_NAME = "sweep.csv", "sweep.parquet", "spec.json"


class StoreError(ValueError):
    """The output directory cannot take this sweep (another spec's rows.

    Another sweep writing, unwritable).
    """


def _replace_atomically(path: Path, data: bytes) -> None:
    # Write-then-rename: a killed process leaves the old file or the new one, never half of one. No
    # fsync: it guards against a crash of the machine, not of the process, and costs ~10 ms, two
    # plans, per chunk.
    tmp = path.with_name(f".{path.name}.{uuid.uuid4().hex[:8]}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def _parquet_bytes(table) -> bytes:
    import pyarrow.parquet as pq

    sink = io.BytesIO()
    pq.write_table(table, sink)
    return sink.getvalue()


def _csv_bytes(table, header: bool) -> bytes:
    import pyarrow.csv as pacsv

    sink = io.BytesIO()
    pacsv.write_csv(table, sink, pacsv.WriteOptions(include_header=header))
    return sink.getvalue()


def write_table(path, table) -> None:
    """Write a pyarrow Table to ``path`` atomically, as CSV or Parquet by the path's suffix."""
    path = Path(path)
    _replace_atomically(
        path, _csv_bytes(table, header=True) if path.suffix == ".csv" else _parquet_bytes(table)
    )


def write_json(path, data) -> None:
    """Write ``data`` as indented JSON to ``path`` atomically."""
    _replace_atomically(Path(path), json.dumps(data, indent=1).encode())


def cases_digest(spec) -> str:
    """SHA-256 over the case ids of ``spec`` in order: equal digests, equal sweeps."""
    from .spec import case_id

    digest = hashlib.sha256()
    for inputs in spec.cases():
        digest.update(case_id(inputs).encode())
    return digest.hexdigest()


class SweepStore:
    """Rows of one sweep in ``out_dir`` (see the module docstring).

    Use as a context manager to write.
    """

    def __init__(self, out_dir):
        self.dir = Path(out_dir)
        self.parts = self.dir / PARTS
        self._lock = None
        self._csv_columns = None

    # -- writing
    # -----------------------------------------------------------------------------------------
    def __enter__(self):
        try:
            self.parts.mkdir(parents=True, exist_ok=True)
            self._lock = open(self.dir / ".lock", "a")
        except OSError as exc:
            raise StoreError(f"cannot write to {str(self.dir)!r}: {exc.strerror}") from None
        try:
            fcntl.flock(self._lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            self._lock.close()
            raise StoreError(f"{str(self.dir)!r} is in use by another sweep") from None
        return self

    def __exit__(self, *exc):
        self._lock.close()  # releases the flock
        return False

    def claim(self, spec, digest: str) -> None:
        """Record ``spec`` as this DIR's sweep.

        StoreError when DIR already holds another spec's rows.
        """
        path = self.dir / SPEC_NAME
        if path.exists():
            recorded = json.loads(path.read_text(encoding="utf-8"))
            if recorded.get("cases_sha256") != digest:
                raise StoreError(
                    f"{str(self.dir)!r} holds the rows of another spec ({recorded.get('cases')} "
                    "cases); give a new --out, or the spec that wrote it"
                )
        write_json(path, {"spec": spec.to_json_dict(), "cases": spec.size, "cases_sha256": digest})

    def append(self, rows: list) -> None:
        """Write one chunk's rows.

        A new part (atomically), then the same rows appended to the CSV.
        """
        import pyarrow as pa

        if not rows:
            return
        table = pa.Table.from_pylist(rows)
        name = f"part-{min(r['case_index'] for r in rows):09d}-{uuid.uuid4().hex[:8]}.parquet"
        _replace_atomically(self.parts / name, _parquet_bytes(table))
        names = set(table.column_names)
        if self._csv_columns is None or names - set(self._csv_columns):
            self.consolidate(parquet=False)  # a new column: the CSV's header must be rewritten
            return
        columns = [
            table.column(c) if c in names else pa.nulls(len(table)) for c in self._csv_columns
        ]
        with open(self.dir / CSV_NAME, "ab") as f:
            f.write(_csv_bytes(pa.table(columns, names=self._csv_columns), header=False))

    def consolidate(self, parquet: bool = True):
        """Rewrite sweep.csv (and sweep.parquet) from the parts; returns the table of all rows."""
        table = self.read()
        self._csv_columns = list(table.column_names)
        write_table(self.dir / CSV_NAME, table)
        if parquet:
            write_table(self.dir / PARQUET_NAME, table)
        return table

    # -- reading
    # -----------------------------------------------------------------------------------------
    def part_paths(self) -> list:
        """The Parquet parts written so far, by name."""
        return sorted(self.parts.glob("part-*.parquet"))

    def done_ids(self) -> set:
        """case_id of every row already written."""
        import pyarrow.parquet as pq

        done = set()
        for path in self.part_paths():
            done.update(pq.read_table(path, columns=["case_id"]).column("case_id").to_pylist())
        return done

    def read(self):
        """Every row.

        One per case_id (the first written), sorted by case_index, as a pyarrow Table.
        """
        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq

        tables = [pq.read_table(p) for p in self.part_paths()]
        if not tables:
            return pa.table(
                {"case_index": pa.array([], pa.int64()), "case_id": pa.array([], pa.string())}
            )
        table = pa.concat_tables(tables, promote_options="default")
        # Parts never repeat a case (a resumed sweep skips what is written); this keeps it so
        # regardless.
        ids = table.column("case_id").to_pylist()
        first = {}
        for i, cid in enumerate(ids):
            first.setdefault(cid, i)
        if len(first) != len(ids):
            table = table.take(sorted(first.values()))
        return table.take(pc.sort_indices(table, [("case_index", "ascending")]))
