"""``run`` in many chunks writes what ``run`` in one chunk writes (issue 24 item 2): the
timeseries row for row, the summary to the order of its sums, and nothing of the spilled
columns left behind."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hydromanip.cli import main
from hydromanip.io.timeseries import read_timeseries
from hydromanip.studies import stream
from tests.summaries import RTOL, assert_summaries_close

ROOT = Path(__file__).resolve().parent.parent
LOG = ROOT / "examples" / "hydraulic_arm_3dof_log.csv"


def _run(out: Path, *extra: str) -> dict:
    assert main(["run", "--no-viewer", "--quiet", "--out", str(out), *extra]) == 0
    return json.loads((out / "summary.json").read_text())


@pytest.mark.parametrize(
    ("extra", "chunk", "fmt"),
    [
        ((), 700, "csv"),  # the default circle, 4000 samples: 6 chunks
        (("--joint-trajectory", str(LOG)), 64, "parquet"),  # the example log, 400 rows
    ],
)
def test_a_run_in_chunks_writes_what_a_run_at_once_writes(tmp_path, monkeypatch, extra, chunk, fmt):
    one = _run(tmp_path / "one", "--format", fmt, *extra)
    monkeypatch.setattr(stream, "CHUNK_SAMPLES", chunk)
    many = _run(tmp_path / "many", "--format", fmt, *extra)
    assert_summaries_close(one, many)
    a = read_timeseries(tmp_path / "one" / f"timeseries.{fmt}")
    b = read_timeseries(tmp_path / "many" / f"timeseries.{fmt}")
    assert list(a) == list(b)
    for name in a:  # a sample's row depends on that sample alone: the same numbers
        np.testing.assert_allclose(b[name], a[name], rtol=RTOL, atol=0, equal_nan=True)
    # the ranked columns were spilled beside --out and are gone
    assert sorted(p.name for p in tmp_path.iterdir()) == ["many", "one"]
