"""Write a long joint log for the memory and time measurements of docs/performance.md: the
example arm's log (``examples/hydraulic_arm_3dof_log.csv``, one 4 s lap at 100 Hz) resampled
at 500 Hz by a periodic cubic spline of each column and repeated lap after lap for ``--rows``
rows (10^7 rows: 5.6 h, a working day of a robot's log, ~1.8 GB). The file is made for a
measurement, not kept in the repository.

    python scripts/make_long_log.py OUT.csv [--rows 10000000] [--rate 500]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
LOG = ROOT / "examples" / "hydraulic_arm_3dof_log.csv"
#: The example log's lap [s] (the default circle's period) and rows written at a time.
PERIOD, CHUNK = 4.0, 1 << 18


def lap_splines(path: Path = LOG):
    """(column names, one periodic cubic spline per column but t) of one lap of ``path``."""
    from scipy.interpolate import CubicSpline

    from hydromanip.io.joint_log import read_table

    table = read_table(path, "joint_trajectory")
    t = table.values[:, table.names.index("t")]
    closed_t = np.append(t, PERIOD)  # the lap closes on its first row
    splines = {}
    for j, name in enumerate(table.names):
        if name != "t":
            y = np.append(table.values[:, j], table.values[0, j])
            splines[name] = CubicSpline(closed_t, y, bc_type="periodic")
    return table.names, splines


def write_long_log(out: Path, rows: int, rate: float) -> None:
    """``rows`` rows at ``rate`` [Hz] of the repeated lap into ``out`` (CSV, polars)."""
    import polars as pl

    names, splines = lap_splines()
    with open(out, "wb") as fh:
        fh.write((",".join(names) + "\n").encode())
        for start in range(0, rows, CHUNK):
            t = np.arange(start, min(start + CHUNK, rows)) / rate
            phase = np.mod(t, PERIOD)
            cols = {n: t if n == "t" else splines[n](phase) for n in names}
            pl.DataFrame(cols).write_csv(fh, include_header=False)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path, help="the CSV to write")
    p.add_argument("--rows", type=float, default=1e7, help="rows (default 10^7)")
    p.add_argument("--rate", type=float, default=500.0, help="sampling rate [Hz] (default 500)")
    args = p.parse_args(argv)
    write_long_log(args.out, int(args.rows), args.rate)
    return 0


if __name__ == "__main__":
    sys.exit(main())
