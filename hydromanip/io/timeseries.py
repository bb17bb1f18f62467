"""The run's timeseries file: one row per sample, one column per quantity, SI units.

Two formats, both exact (every float read back is the float written):

- ``csv`` (``timeseries.csv``): a header row of the column names, then the values, each the
  shortest decimal that reads back as the same float (as Python's ``repr``; ``inf``, ``-inf``
  and ``nan`` as those words), formatted by pyarrow (a dependency) in compiled code, in
  blocks of rows on one thread per core (about 11-14 us per row of ~85 columns on one core).
  Where pyarrow cannot be installed ``numpy.savetxt`` writes 17 significant digits instead,
  block by block (~50 us per row).
- ``parquet`` (``timeseries.parquet``, by pyarrow): columnar and compressed, for pandas
  (``pandas.read_parquet``) or polars.

Both are written atomically (:func:`hydromanip.io.output.atomic_path`).
"""

from __future__ import annotations

import functools
import importlib.util
import io
import os
from collections import deque
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from hydromanip._cpu import cores
from hydromanip.errors import OutputError, WriteStoppedError
from hydromanip.io.output import atomic_path

__all__ = ["FORMATS", "read_timeseries", "timeseries_name", "write_timeseries"]

#: The formats of :func:`write_timeseries`.
FORMATS = ("csv", "parquet")
#: Rows per block of the CSV formatted at once (~15 MB of text at ~85 columns).
CSV_BLOCK_ROWS = 1 << 13


def timeseries_name(fmt: str = "csv") -> str:
    """The file name of the timeseries in a run's output directory for format ``fmt``."""
    return f"timeseries.{fmt}"


def _has_pyarrow() -> bool:
    return importlib.util.find_spec("pyarrow") is not None


def _table(names: list[str], columns: Mapping[str, object], rows: slice = slice(None)):
    """The ``rows`` of ``columns`` (float64 arrays) as a pyarrow table (contiguous columns are
    shared, not copied; a column that is a strided view is copied, so a block at a time stays
    small)."""
    import pyarrow as pa

    return pa.table({k: columns[k][rows] for k in names})


def _arrow_block(names: list[str], columns: Mapping, rows: slice) -> bytes:
    """The ``rows`` as CSV lines by pyarrow (shortest round-trip decimals, without the GIL)."""
    import pyarrow as pa
    import pyarrow.csv as pcsv

    sink = pa.BufferOutputStream()
    options = pcsv.WriteOptions(include_header=False, quoting_style="none")
    pcsv.write_csv(_table(names, columns, rows), sink, options)
    return sink.getvalue()


def _numpy_block(names: list[str], columns: Mapping, rows: slice) -> bytes:
    """The ``rows`` as CSV lines by ``numpy.savetxt`` (17 significant digits)."""
    text = io.StringIO()
    np.savetxt(text, np.column_stack([columns[k][rows] for k in names]), "%.17g", ",")
    return text.getvalue().encode()


def _write_csv_rows(fh, names: list[str], columns: Mapping, stop, name: str) -> None:
    """The rows of ``columns`` (float64 arrays) as CSV into ``fh``, in blocks of
    :data:`CSV_BLOCK_ROWS` rows written in order: formatted by pyarrow on one thread per core
    (it formats without the GIL), at most two blocks per thread held at once; without pyarrow
    by numpy, one block after the other. Raises WriteStoppedError (naming ``name``) before a
    block once ``stop`` (a :class:`threading.Event`, or None) is set."""
    arrow = _has_pyarrow()
    block = functools.partial(_arrow_block if arrow else _numpy_block, names, columns)
    n = len(columns[names[0]]) if names else 0
    starts = range(0, n, CSV_BLOCK_ROWS)
    threads = max(1, min(cores() if arrow else 1, len(starts)))
    with ThreadPoolExecutor(threads) as pool:
        pending: deque = deque()
        for start in starts:
            if stop is not None and stop.is_set():
                raise WriteStoppedError(f"writing {name} was stopped before its end", path=name)
            pending.append(pool.submit(block, slice(start, start + CSV_BLOCK_ROWS)))
            if len(pending) >= 2 * threads:
                fh.write(pending.popleft().result())
        while pending:
            fh.write(pending.popleft().result())


def write_timeseries(
    path: str | os.PathLike, columns: Mapping, fmt: str = "csv", stop=None
) -> Path:
    """Write columns (name -> (N,) array of numbers) to ``path`` in format ``fmt``.

    Args:
        path: The file to write (replaced atomically).
        columns: Column name -> values, one per sample; written as float64.
        fmt: ``"csv"`` (a header row, then shortest round-trip decimals) or ``"parquet"``.
        stop: A :class:`threading.Event` another thread may set to end a long CSV write early
            (checked before each block of :data:`CSV_BLOCK_ROWS` rows), or None.

    Raises:
        OutputError: ``fmt`` is unknown, or is ``"parquet"`` without pyarrow installed, or the
            file cannot be written.
        WriteStoppedError: ``stop`` was set; ``path`` is left as it was.
    """
    if fmt not in FORMATS:
        raise OutputError(f"unknown timeseries format {fmt!r}; choose one of: csv, parquet")
    if fmt == "parquet" and not _has_pyarrow():
        raise OutputError(
            "writing the timeseries as parquet needs pyarrow, a dependency of hydromanip that "
            "is not installed here; pip install pyarrow or write the CSV"
        )
    names = [str(k) for k in columns]
    columns = {str(k): np.asarray(v, dtype=float) for k, v in columns.items()}  # views stay views
    with atomic_path(path) as tmp:
        if fmt == "parquet":
            import pyarrow.parquet as pq

            pq.write_table(_table(names, columns), tmp)
        else:
            with open(tmp, "wb") as fh:
                fh.write((",".join(names) + "\n").encode())
                _write_csv_rows(fh, names, columns, stop, str(path))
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
