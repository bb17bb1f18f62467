"""The timeseries file: every float read back is the float written (CSV and parquet)."""

from __future__ import annotations

import itertools
import math
import os
import struct
import threading

import numpy as np
import pytest

from hydromanip.errors import OutputError, WriteStoppedError
from hydromanip.io.timeseries import (
    CSV_BLOCK_ROWS,
    TimeseriesWriter,
    read_timeseries,
    timeseries_name,
    write_timeseries,
)

SPECIAL = [
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.1,
    1 / 3,
    5e-324,
    2.2250738585072014e-308,
    1.7976931348623157e308,
]
SPECIAL += [math.inf, -math.inf, math.nan, 1e16, 123456789012345680.0, 2.0**53 + 2, 4000.0]


def _columns(n: int = 2000, seed: int = 0) -> dict[str, np.ndarray]:
    """Seeded floats over the whole range (random bit patterns included), and edge cases."""
    rng = np.random.default_rng(seed)
    bits = rng.integers(0, 2**64, size=n, dtype=np.uint64).view(np.float64)
    cols = {
        "t": np.arange(n) / 500.0,
        "bits": bits,  # every exponent, subnormals, inf and NaN patterns
        "wide": rng.standard_normal(n) * 10.0 ** rng.integers(-300, 300, n),
        "feasible": (rng.random(n) > 0.5).astype(float),
    }
    cols["special"] = np.resize(np.array(SPECIAL), n)
    return cols


def _same(a: float, b: float) -> bool:
    """The same float64, bit for bit (NaN equal to NaN, -0.0 not to 0.0)."""
    return (math.isnan(a) and math.isnan(b)) or struct.pack("<d", a) == struct.pack("<d", b)


def _digits(text: str) -> int:
    """Significant digits of a decimal ("-1.250e-05" -> 3; "4000.0" -> 1)."""
    mantissa = text.lower().split("e")[0].lstrip("-+").replace(".", "")
    return max(1, len(mantissa.strip("0")))


def test_csv_fields_read_back_as_the_very_floats_written(tmp_path):
    cols = _columns()
    path = write_timeseries(tmp_path / "timeseries.csv", cols)
    header, *rows = path.read_text().splitlines()
    assert header.split(",") == list(cols)
    assert len(rows) == len(cols["t"])
    for i, line in enumerate(rows):
        for name, text in zip(cols, line.split(","), strict=True):
            x = float(cols[name][i])
            # the oracle: Python's own parsing, and repr as the shortest exact decimal
            assert _same(float(text), x), (name, i, text, repr(x))
            assert _same(float(text), float(repr(x)))
            if math.isfinite(x):  # the shortest decimal, as repr: no more digits than it
                assert _digits(text) <= _digits(repr(x)), (text, repr(x))
    back = read_timeseries(path)
    for name, values in cols.items():
        assert all(map(_same, back[name].tolist(), values.tolist())), name


def _hard_floats():
    """Floats that are hard to print: any bit pattern (subnormals, the largest, NaN payloads),
    and halfway cases, the midpoints of two neighbouring floats nudged to either side."""
    from hypothesis import strategies as st

    anyfloat = st.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True)
    bits = st.integers(0, 2**64 - 1).map(lambda b: struct.unpack("<d", struct.pack("<Q", b))[0])
    near = st.tuples(st.floats(1e-300, 1e300), st.sampled_from([-1, 1])).map(
        lambda pair: math.nextafter(pair[0], pair[1] * math.inf)
    )
    return st.lists(st.one_of(anyfloat, bits, near), min_size=1, max_size=300)


def test_csv_of_hard_floats_is_the_shortest_exact_decimal(tmp_path_factory):
    """Property (hypothesis): every float the writer prints reads back bit for bit (Python's
    float() as the oracle) in no more significant digits than repr, the shortest exact
    decimal."""
    from hypothesis import given, settings

    @settings(max_examples=80, deadline=None)
    @given(values=_hard_floats())
    def check(values):
        path = tmp_path_factory.mktemp("hard") / "timeseries.csv"
        write_timeseries(path, {"x": np.array(values), "neg": -np.array(values)})
        lines = path.read_text().splitlines()[1:]
        assert len(lines) == len(values)
        for line, x in zip(lines, values, strict=True):
            for text, v in zip(line.split(","), (x, -x), strict=True):
                assert _same(float(text), v), (text, repr(v))
                if math.isfinite(v):
                    assert _digits(text) <= _digits(repr(v)), (text, repr(v))

    check()


def test_parquet_reads_back_the_same_columns(tmp_path):
    cols = _columns()
    path = write_timeseries(tmp_path / timeseries_name("parquet"), cols, "parquet")
    assert path.name == "timeseries.parquet"
    back = read_timeseries(path)
    assert list(back) == list(cols)
    for name, values in cols.items():
        assert all(map(_same, back[name].tolist(), values.tolist())), name


def test_unknown_format_is_refused(tmp_path):
    with pytest.raises(OutputError, match="unknown timeseries format 'xlsx'"):
        write_timeseries(tmp_path / "t.xlsx", {"t": np.zeros(2)}, "xlsx")
    assert not list(tmp_path.iterdir())


def test_csv_of_several_blocks_keeps_every_row_in_order(tmp_path):
    """The blocks are formatted on several threads and must come out in order, none twice."""
    n = 5 * CSV_BLOCK_ROWS // 2  # two whole blocks and a half one
    cols = _columns(n, seed=2)
    path = write_timeseries(tmp_path / "timeseries.csv", cols)
    back = read_timeseries(path)
    np.testing.assert_array_equal(back["t"], cols["t"])  # every row, in order
    for name, values in cols.items():
        assert all(map(_same, back[name].tolist(), values.tolist())), name


def test_a_set_stop_event_ends_the_write_and_leaves_the_file_as_it_was(tmp_path):
    import threading

    path = tmp_path / "timeseries.csv"
    path.write_text("earlier\n")
    stop = threading.Event()
    stop.set()
    with pytest.raises(WriteStoppedError, match="was stopped before its end") as info:
        write_timeseries(path, _columns(3 * CSV_BLOCK_ROWS, seed=3), stop=stop)
    assert info.value.path == str(path)
    assert path.read_text() == "earlier\n"
    assert [p.name for p in tmp_path.iterdir()] == ["timeseries.csv"]  # no temporary left


def _at_once_csv(cols: dict[str, np.ndarray]) -> bytes:
    """The oracle of a CSV written at once: polars' own CSV of the whole frame."""
    import io

    import polars as pl

    sink = io.BytesIO()
    pl.DataFrame(cols).write_csv(sink, quote_style="never")
    return sink.getvalue()


def _bits(values: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(values, dtype=np.float64).view(np.uint64)


def _write_chunks(path, cols: dict[str, np.ndarray], cuts, fmt: str = "csv", stop=None):
    """Write ``cols`` through a TimeseriesWriter in the chunks between the row indices ``cuts``."""
    n = len(next(iter(cols.values())))
    edges = [0, *cuts, n]
    with TimeseriesWriter(path, fmt, stop) as writer:
        for a, b in itertools.pairwise(edges):
            writer.write({k: v[a:b] for k, v in cols.items()})
    return path


def test_a_run_written_in_uneven_chunks_is_the_csv_written_at_once(tmp_path):
    n = 2 * CSV_BLOCK_ROWS + 123
    cols = _columns(n, seed=4)
    cuts = [1, 1, 8, CSV_BLOCK_ROWS + 5, CSV_BLOCK_ROWS + 6, n - 3]  # an empty chunk too
    chunked = _write_chunks(tmp_path / "chunked.csv", cols, cuts).read_bytes()
    once = write_timeseries(tmp_path / "once.csv", cols).read_bytes()
    assert chunked == once == _at_once_csv(cols)


def test_a_run_written_in_uneven_chunks_reads_back_from_parquet_bit_for_bit(tmp_path):
    import pyarrow.parquet as pq

    n = 3000
    cols = _columns(n, seed=5)  # inf, -inf, NaN, -0.0 and subnormals among them
    cuts = [0, 7, 1000, 2999]
    path = _write_chunks(tmp_path / "timeseries.parquet", cols, cuts, "parquet")
    back = read_timeseries(path)
    assert list(back) == list(cols)
    for name, values in cols.items():
        assert np.array_equal(_bits(back[name]), _bits(values)), name
    assert pq.ParquetFile(path).metadata.num_row_groups == len(cuts) + 1  # one per chunk


def test_any_chunk_boundaries_give_the_file_written_at_once(tmp_path_factory):
    """Property (hypothesis): wherever the chunks are cut (empty chunks, chunks across block
    boundaries), the CSV is the at-once CSV byte for byte, and the parquet file reads back
    bit for bit."""
    from hypothesis import given, settings
    from hypothesis import strategies as st

    n = 2 * CSV_BLOCK_ROWS + 17
    full = _columns(n, seed=6)
    cols = {k: full[k] for k in ("t", "bits", "special")}
    once = _at_once_csv(cols)

    @settings(max_examples=25, deadline=None)
    @given(
        cuts=st.lists(st.integers(0, n), max_size=6).map(sorted),
        fmt=st.sampled_from(["csv", "parquet"]),
    )
    def check(cuts, fmt):
        path = _write_chunks(
            tmp_path_factory.mktemp("cuts") / timeseries_name(fmt), cols, cuts, fmt
        )
        if fmt == "csv":
            assert path.read_bytes() == once
        else:
            back = read_timeseries(path)
            assert list(back) == list(cols)
            assert all(np.array_equal(_bits(back[k]), _bits(v)) for k, v in cols.items())

    check()


@pytest.mark.parametrize(
    ("chunk", "message"),
    [
        ({"t": np.zeros(3)}, r"other columns than the first chunk \(missing 'x'\)"),
        ({"t": np.zeros(3), "x": np.zeros(3), "y": np.zeros(3)}, r"\(extra 'y'\)"),
        ({"t": np.zeros(3), "x": np.zeros(2)}, r"unequal lengths in one chunk \('t' 3, 'x' 2"),
        ({"t": np.zeros(3), "x": np.zeros((3, 1))}, r"'x' has shape \(3, 1\); give 1-D arrays"),
    ],
)
@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_a_chunk_unlike_the_first_is_refused_and_nothing_is_written(tmp_path, chunk, message, fmt):
    path = tmp_path / timeseries_name(fmt)
    with pytest.raises(OutputError, match=message), TimeseriesWriter(path, fmt) as writer:
        writer.write({"t": np.arange(4.0), "x": np.ones(4)})
        writer.write(chunk)
    assert not list(tmp_path.iterdir())


def test_a_chunk_in_another_column_order_is_written_in_the_first_order(tmp_path):
    cols = {"t": np.arange(5.0), "x": -np.arange(5.0)}
    with TimeseriesWriter(tmp_path / "timeseries.csv") as writer:
        writer.write({k: v[:2] for k, v in cols.items()})
        writer.write({"x": cols["x"][2:], "t": cols["t"][2:]})
    assert (tmp_path / "timeseries.csv").read_bytes() == _at_once_csv(cols)


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_a_writer_given_no_chunk_refuses_and_leaves_nothing(tmp_path, fmt):
    with pytest.raises(OutputError, match="no samples"), TimeseriesWriter(tmp_path / "t", fmt):
        pass
    assert not list(tmp_path.iterdir())


def test_a_chunk_of_zero_rows_gives_the_header(tmp_path):
    with TimeseriesWriter(tmp_path / "timeseries.csv") as writer:
        writer.write({"t": np.zeros(0), "x": np.zeros(0)})
    assert (tmp_path / "timeseries.csv").read_text() == "t,x\n"


class _StopAfter(threading.Event):
    """A stop event that reads as set from its ``checks + 1``-th check on."""

    def __init__(self, checks: int):
        super().__init__()
        self.left = checks

    def is_set(self) -> bool:
        self.left -= 1
        return self.left < 0


# chunks of 1, 2 and 1 blocks, checked at each chunk and block: the 3rd check is at the 2nd
# chunk, the 5th at its 2nd block (its 1st being formatted), the 6th at the 3rd chunk
@pytest.mark.parametrize("checks", [2, 4, 5])
def test_stop_set_midway_leaves_the_earlier_file_and_no_thread(tmp_path, checks):
    """Stopped between chunks or between the blocks of a chunk, while earlier blocks are still
    being formatted: the earlier file stays, no temporary file or thread is left."""
    path = tmp_path / "timeseries.csv"
    path.write_text("earlier\n")
    cols = _columns(4 * CSV_BLOCK_ROWS, seed=7)
    threads = threading.active_count()
    with pytest.raises(WriteStoppedError, match="was stopped before its end") as info:
        _write_chunks(path, cols, [CSV_BLOCK_ROWS, 3 * CSV_BLOCK_ROWS], stop=_StopAfter(checks))
    assert info.value.path == str(path)
    assert path.read_text() == "earlier\n"
    assert [p.name for p in tmp_path.iterdir()] == ["timeseries.csv"]
    assert threading.active_count() == threads


@pytest.mark.parametrize("error", [ValueError, KeyboardInterrupt])
@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_an_error_inside_the_with_block_leaves_nothing_and_no_thread(tmp_path, error, fmt):
    cols = _columns(3 * CSV_BLOCK_ROWS, seed=8)
    threads = threading.active_count()
    with pytest.raises(error), TimeseriesWriter(tmp_path / timeseries_name(fmt), fmt) as writer:
        writer.write(cols)  # several blocks, some still being formatted
        raise error("the caller's")
    assert not list(tmp_path.iterdir())
    assert threading.active_count() == threads


def test_a_writer_used_outside_its_with_block_refuses(tmp_path):
    writer = TimeseriesWriter(tmp_path / "timeseries.csv")
    with pytest.raises(OutputError, match="not open; write inside its with block"):
        writer.write({"t": np.zeros(1)})


def _peak_bytes(work) -> int:
    """The peak of the Python and numpy memory ``work()`` allocates [bytes] (tracemalloc)."""
    import tracemalloc

    tracemalloc.start()
    try:
        work()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


@pytest.mark.parametrize("fmt", ["csv", "parquet"])
def test_many_chunks_are_not_held_together(tmp_path, fmt):
    """16 chunks of 2 blocks each: the writer never holds the chunks together (no copy of the
    run's columns). A parquet writer holds nothing in Python; a CSV writer at most two
    formatted blocks per thread (one thread per core) and the one a thread is making."""
    rows = 2 * CSV_BLOCK_ROWS
    data = np.random.default_rng(9).standard_normal((10, 16 * rows))
    cols = {f"c{i}": data[i] for i in range(len(data))}
    cuts = range(rows, 16 * rows, rows)
    path = tmp_path / timeseries_name(fmt)
    write_timeseries(path, {"t": np.zeros(1)}, fmt)  # the libraries loaded before measuring
    peak = _peak_bytes(lambda: _write_chunks(path, cols, cuts, fmt))
    chunk_bytes = data.nbytes // 16
    if fmt == "parquet":
        assert peak < chunk_bytes / 4, (peak, chunk_bytes)
    else:
        threads = (
            len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
        )
        block_text = path.stat().st_size / (16 * rows) * CSV_BLOCK_ROWS
        assert peak < (3 * (threads or 1) + 2) * block_text, (peak, block_text)
