"""The run's timeseries file: one row per sample, one column per quantity, SI units.

Two formats, both exact (every float read back is the float written):

- ``csv`` (``timeseries.csv``): a header row of the column names, then the values, each the
  shortest decimal that reads back as the same float (as Python's ``repr``; ``inf``, ``-inf``
  and ``NaN`` as those words), formatted by polars (a dependency; Ryu's shortest round-trip
  in compiled code) in blocks of rows on one thread per core: ~3.3x less CPU a number than
  pyarrow's formatter (docs/performance.md, "The CSV's formatter").
- ``parquet`` (``timeseries.parquet``, by pyarrow, a dependency): columnar and compressed, for
  pandas (``pandas.read_parquet``) or polars.

Both are written atomically (:func:`hydromanip.io.output.atomic_path`), all at once
(:func:`write_timeseries`) or chunk by chunk as a run makes them (:class:`TimeseriesWriter`,
the same file).
"""

from __future__ import annotations

import contextlib
import functools
import io
import os
import threading
from collections import deque
from collections.abc import Iterator, Mapping
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from hydromanip._cpu import cores
from hydromanip.errors import OutputError, WriteStoppedError
from hydromanip.io.output import atomic_path

__all__ = [
    "FORMATS",
    "TimeseriesWriter",
    "read_timeseries",
    "timeseries_name",
    "write_timeseries",
]

#: The formats of :func:`write_timeseries`.
FORMATS = ("csv", "parquet")
#: Rows per block of the CSV formatted at once (~15 MB of text at ~85 columns).
CSV_BLOCK_ROWS = 1 << 13


def timeseries_name(fmt: str = "csv") -> str:
    """The file name of the timeseries in a run's output directory for format ``fmt``."""
    return f"timeseries.{fmt}"


def _table(names: list[str], columns: Mapping[str, np.ndarray], rows: slice = slice(None)):
    """The ``rows`` of ``columns`` (float64 arrays) as a pyarrow table (contiguous columns are
    shared, not copied)."""
    import pyarrow as pa

    return pa.table({k: columns[k][rows] for k in names})


def _csv_block(names: list[str], columns: Mapping, rows: slice) -> bytes:
    """The ``rows`` as CSV lines by polars (shortest round-trip decimals, without the GIL; a
    column that is a strided view is copied, so a block at a time stays small)."""
    import polars as pl

    sink = io.BytesIO()
    frame = pl.DataFrame({k: np.ascontiguousarray(columns[k][rows]) for k in names})
    frame.write_csv(sink, include_header=False, quote_style="never")
    return sink.getvalue()


def _check_stop(stop: threading.Event | None, name: str) -> None:
    """Raise WriteStoppedError (naming ``name``) if ``stop`` is set."""
    if stop is not None and stop.is_set():
        raise WriteStoppedError(f"writing {name} was stopped before its end", path=name)


class _CsvRows:
    """A CSV file's lines: the header, then the rows of each chunk in blocks of
    :data:`CSV_BLOCK_ROWS` formatted on one thread per core (polars formats without the GIL)
    and written in order, at most two blocks per thread pending across chunks."""

    def __init__(self, fh: BinaryIO, stop: threading.Event | None, name: str):
        self._fh, self._stop, self._name = fh, stop, name
        self._threads = cores()
        self._pending: deque = deque()
        self._pool = ThreadPoolExecutor(self._threads)  # a thread is started per block, to cores()

    def start(self, names: list[str]) -> None:
        self._fh.write((",".join(names) + "\n").encode())

    def write(self, names: list[str], columns: Mapping, rows: int) -> None:
        block = functools.partial(_csv_block, names, columns)
        for start in range(0, rows, CSV_BLOCK_ROWS):
            _check_stop(self._stop, self._name)
            self._pending.append(self._pool.submit(block, slice(start, start + CSV_BLOCK_ROWS)))
            if len(self._pending) >= 2 * self._threads:
                self._fh.write(self._pending.popleft().result())

    def finish(self) -> None:
        while self._pending:
            self._fh.write(self._pending.popleft().result())

    def close(self) -> None:
        """End the threads (blocks not yet begun are dropped)."""
        self._pool.shutdown(wait=True, cancel_futures=True)


class _ParquetRows:
    """A parquet file by :class:`pyarrow.parquet.ParquetWriter`: float64 columns named as the
    first chunk's, one row group per chunk (pyarrow cuts a chunk of more than 2^20 rows into
    several), plain-encoded (a run's floats seldom repeat: dictionary encoding cost ~5x the
    CPU and made the file larger; docs/performance.md)."""

    def __init__(self, fh: BinaryIO, stop: threading.Event | None, name: str):
        self._fh = fh
        self._writer: Any = None  # a ParquetWriter once the names are known

    def start(self, names: list[str]) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        schema = pa.schema([(k, pa.float64()) for k in names])
        self._writer = pq.ParquetWriter(self._fh, schema, use_dictionary=False)

    def write(self, names: list[str], columns: Mapping, rows: int) -> None:
        self._writer.write_table(_table(names, columns))

    def finish(self) -> None:
        pass  # the footer is written by close

    def close(self) -> None:
        """Write the footer (the file itself is closed by its owner)."""
        if self._writer is not None:
            self._writer.close()


def _chunk(columns: Mapping, path: Path) -> tuple[dict[str, np.ndarray], int]:
    """``columns`` as name -> float64 array (views stay views) and their one length; raises
    OutputError for a column that is not 1-D or columns of unequal lengths."""
    chunk = {str(k): np.asarray(v, dtype=float) for k, v in columns.items()}
    for name, values in chunk.items():
        if values.ndim != 1:
            raise OutputError(
                f"timeseries column {name!r} has shape {values.shape}; give 1-D arrays",
                path=str(path),
            )
    lengths = {name: len(values) for name, values in chunk.items()}
    if len(set(lengths.values())) > 1:
        sizes = ", ".join(f"{name!r} {n}" for name, n in lengths.items())
        raise OutputError(
            f"timeseries columns of unequal lengths in one chunk ({sizes} rows); give every "
            "column of a chunk the same number of samples",
            path=str(path),
        )
    return chunk, next(iter(lengths.values()), 0)


class TimeseriesWriter:
    """A timeseries file written chunk by chunk, so that a long run never holds all its rows.

    Use it as a context manager; each :meth:`write` appends the rows of one chunk::

        with TimeseriesWriter(path, "csv") as writer:
            for columns in chunks:  # name -> (n,) array, n may differ between chunks
                writer.write(columns)

    The file is made under a temporary name (:func:`hydromanip.io.output.atomic_path`) and
    renamed onto ``path`` when the ``with`` block ends normally. If the block raises (an
    error, :class:`~hydromanip.errors.WriteStoppedError`, Ctrl-C), nothing is left at ``path``
    (an earlier file there stays as it was) and the writer's threads have ended.

    The file is the one :func:`write_timeseries` writes for all the chunks' rows at once (the
    CSV byte for byte; the parquet file's row groups are the chunks). The CSV's rows are
    formatted on a pool of one thread per core that lives as long as the ``with`` block, and
    :meth:`write` may return while its last blocks are still being formatted (at most two
    blocks of :data:`CSV_BLOCK_ROWS` rows per thread are pending at any time): the caller
    must not modify the arrays of a chunk once it is given. Memory is that of the pending
    blocks, whatever the number of chunks; chunks of at least :data:`CSV_BLOCK_ROWS` rows are
    formatted in the fewest calls.

    A writer given no chunk refuses to write the file (OutputError "no samples"), since it
    has no columns; a chunk of zero rows gives the columns (a CSV of the header only).

    Args:
        path: The file to write (replaced atomically).
        fmt: ``"csv"`` (a header row, then shortest round-trip decimals) or ``"parquet"``.
        stop: A :class:`threading.Event` another thread may set to end the write early
            (checked at each chunk and before each block of :data:`CSV_BLOCK_ROWS` rows),
            or None.

    Raises:
        OutputError: ``fmt`` is unknown (at construction); a chunk is not a set of 1-D columns
            of one length, or its names differ from the first chunk's (by :meth:`write`); no
            chunk was given, or the file cannot be written (at the block's end).
        WriteStoppedError: ``stop`` was set; ``path`` is left as it was.
    """

    def __init__(
        self, path: str | os.PathLike, fmt: str = "csv", stop: threading.Event | None = None
    ):
        if fmt not in FORMATS:
            raise OutputError(f"unknown timeseries format {fmt!r}; choose one of: csv, parquet")
        self._path = Path(path)
        self._sink_type = _ParquetRows if fmt == "parquet" else _CsvRows
        self._stop = stop
        self._names: list[str] | None = None
        self._sink: _CsvRows | _ParquetRows | None = None
        self._session: contextlib.AbstractContextManager | None = None

    def __enter__(self) -> TimeseriesWriter:
        session = self._open()
        session.__enter__()
        self._session = session
        return self

    def __exit__(self, *exc_info) -> bool | None:
        session, self._session = self._session, None
        assert session is not None, "TimeseriesWriter.__exit__ without __enter__"
        return session.__exit__(*exc_info)

    @contextlib.contextmanager
    def _open(self) -> Iterator[None]:
        with atomic_path(self._path) as tmp, open(tmp, "wb") as fh:
            sink = self._sink_type(fh, self._stop, str(self._path))
            try:
                self._sink = sink
                yield
                if self._names is None:
                    raise OutputError(
                        f"no samples for {self._path}: a timeseries writer was given no chunk; "
                        "write at least one (its columns name the file's)",
                        path=str(self._path),
                    )
                sink.finish()
            finally:
                self._sink = None
                sink.close()

    def write(self, columns: Mapping) -> None:
        """Append the rows of one chunk: column name -> (n,) array of numbers, written as
        float64, the same names as the first chunk's (in any order; the file keeps the first
        chunk's order). The arrays must not be modified afterwards (see the class).

        Raises:
            OutputError: a column is not 1-D, the columns' lengths differ, or the names differ
                from the first chunk's; nothing of the chunk is written. Also if the writer is
                not open (outside its ``with`` block).
            WriteStoppedError: ``stop`` was set.
        """
        if self._sink is None:
            raise OutputError(
                f"the timeseries writer of {self._path} is not open; write inside its with block",
                path=str(self._path),
            )
        chunk, rows = _chunk(columns, self._path)
        if self._names is None:
            self._names = list(chunk)
            self._sink.start(self._names)
        elif chunk.keys() != set(self._names):
            raise OutputError(_other_names(self._names, chunk, self._path), path=str(self._path))
        _check_stop(self._stop, str(self._path))
        self._sink.write(self._names, chunk, rows)


def _other_names(names: list[str], chunk: Mapping, path: Path) -> str:
    """The message for a chunk whose names are not the first chunk's ``names``."""
    missing = [n for n in names if n not in chunk]
    extra = [n for n in chunk if n not in names]
    parts = [f"missing {', '.join(map(repr, missing))}"] if missing else []
    parts += [f"extra {', '.join(map(repr, extra))}"] if extra else []
    return (
        f"a timeseries chunk for {path} has other columns than the first chunk "
        f"({'; '.join(parts)}); give every chunk the same columns"
    )


def write_timeseries(
    path: str | os.PathLike,
    columns: Mapping,
    fmt: str = "csv",
    stop: threading.Event | None = None,
) -> Path:
    """Write columns (name -> (N,) array of numbers) to ``path`` in format ``fmt``: one chunk
    of a :class:`TimeseriesWriter`.

    Args:
        path: The file to write (replaced atomically).
        columns: Column name -> values, one per sample; written as float64.
        fmt: ``"csv"`` (a header row, then shortest round-trip decimals) or ``"parquet"``.
        stop: A :class:`threading.Event` another thread may set to end a long write early
            (checked at the start and before each block of :data:`CSV_BLOCK_ROWS` rows), or
            None.

    Raises:
        OutputError: ``fmt`` is unknown, the columns are not 1-D of one length, or the file
            cannot be written.
        WriteStoppedError: ``stop`` was set; ``path`` is left as it was.
    """
    with TimeseriesWriter(path, fmt, stop) as writer:
        writer.write(columns)
    return Path(path)


def read_timeseries(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Read a file written by :func:`write_timeseries` (CSV, or parquet by its suffix) back
    into name -> float64 array."""
    path = Path(path)
    try:
        if path.suffix == ".parquet":
            import pyarrow.parquet as pq

            table = pq.read_table(path)
            return {name: table.column(name).to_numpy() for name in table.column_names}
        header = path.read_text().split("\n", 1)[0].split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError, ImportError) as exc:
        raise OutputError(f"cannot read {path}: {exc}; rerun the analysis") from exc
    return {name: data[:, i] for i, name in enumerate(header)}
