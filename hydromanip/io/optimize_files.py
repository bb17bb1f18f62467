"""The files of a placement search (``hydromanip optimize``): ``summary.json`` and
``candidates.csv``."""

from __future__ import annotations

import csv
import os
from pathlib import Path

from hydromanip.io.output import atomic_path, write_json
from hydromanip.studies.optimize import CSV_COLUMNS, OptimizeResult, candidate_rows


def write_outputs(result: OptimizeResult, out: str | os.PathLike) -> dict:
    """Write ``summary.json`` and ``candidates.csv`` into ``out``; return the summary."""
    out = Path(out)
    summary = result.as_dict()
    with atomic_path(out / "candidates.csv") as tmp, tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(CSV_COLUMNS)
        for row in candidate_rows(result.candidates):
            w.writerow([repr(v) if isinstance(v, float) else v for v in row])
    write_json(out / "summary.json", summary)
    return summary
