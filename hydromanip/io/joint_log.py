"""Reading the CSV files of a task given by the user: Cartesian waypoints (``t,x,y,z``) and
joint logs (``t``, one column per joint, optional ``d_``, ``dd_``, ``pA_``, ``pB_`` columns).

Every problem is one line naming the file, the row (the line number in the file, the header
being line 1) and the column. Lines starting with ``#`` are comments.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import warnings
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO, NamedTuple

import numpy as np

from hydromanip.errors import InputError, JointUnitsWarning
from hydromanip.model._inputs import CSV_FILE_CAP, open_regular
from hydromanip.model.arm import Arm
from hydromanip.physics.joint_motion import JointLog
from hydromanip.physics.paths import WaypointPath, check_times

#: Columns of a waypoint file, and its optional orientation columns (a unit quaternion).
WAYPOINT_COLUMNS, ORIENTATION_COLUMNS = ("t", "x", "y", "z"), ("qx", "qy", "qz", "qw")
#: Optional per-joint columns of a joint log: rate, acceleration, cap and rod pressure.
JOINT_PREFIXES = ("d_", "dd_", "pA_", "pB_")
#: Bytes the fast reader parses at a time (~3 x 10^4 rows of ~10 columns).
_BLOCK_BYTES = 1 << 22


class Table(NamedTuple):
    """A numeric CSV read whole.

    Attributes:
        names: The column names of its header.
        values: The numbers, (rows, columns).
        rows: The file line of each row (the first line being 1), (rows,).
    """

    names: list[str]
    values: np.ndarray
    rows: np.ndarray


def _what(param: str) -> str:
    return "joint log" if param == "joint_trajectory" else "waypoint file"


def _open(path: Path, param: str, cap: float) -> BinaryIO:
    """``path`` open in binary, if it is a regular file of at most ``cap`` bytes."""
    fix = (
        "give a CSV file, or raise the limit (max_input)"
        if math.isfinite(cap)
        else "give a CSV file"
    )
    try:
        return open_regular(path, int(min(cap, 2**62)), _what(param), fix, InputError)
    except InputError as exc:
        raise InputError(str(exc), params=(param, "max_input")) from None
    except OSError as exc:
        raise InputError(f"cannot read {path}: {exc.strerror}", params=(param,)) from exc


def _exact_lines(fh: BinaryIO, path: Path, param: str):
    """(file line, cells) of each row that is not blank or a comment, by the csv module."""
    text = io.TextIOWrapper(fh, encoding="utf-8", newline="")
    try:
        for i, row in enumerate(csv.reader(text), 1):
            if row and not row[0].lstrip().startswith("#"):
                yield i, row
    except (UnicodeDecodeError, csv.Error) as exc:
        raise InputError(f"cannot read {path}: {exc}", params=(param,)) from exc
    finally:
        text.detach()


def _header(lines, path: Path, param: str) -> tuple[int, list[str]]:
    """(file line, names) of the header: its cells stripped, no name twice."""
    line, cells = next(lines, (0, None))
    if cells is None:
        raise InputError(f"{path}: expected a header line and data rows", params=(param,))
    names = [c.strip() for c in cells]
    _check_delimiter(names, path, param)
    dup = sorted({c for c in names if names.count(c) > 1})
    if dup:
        raise InputError(f"{path}: column {dup[0]!r} appears twice in the header", params=(param,))
    return line, names


#: Delimiters a CSV written elsewhere may have instead of the comma, and their names.
_OTHER_DELIMITERS = ((";", "semicolons"), ("\t", "tabs"), (" ", "spaces"))


def _check_delimiter(names: list[str], path: Path, param: str) -> None:
    """Refuse a one-column header whose name holds another delimiter, naming it."""
    if len(names) != 1:
        return
    found = next((word for mark, word in _OTHER_DELIMITERS if mark in names[0]), None)
    if found:
        raise InputError(
            f"{path}: the header {names[0]!r} is one column: its names are separated by "
            f"{found}, not commas; write the file with commas between the cells",
            params=(param,),
        )


def _exact_chunks(path: Path, param: str, cap: float, chunk_rows: int):
    """The header's names, then (values, file lines) of up to ``chunk_rows`` rows at a time, by
    Python's csv and float(): every problem is named by its line and column (~1 us a cell)."""
    with _open(path, param, cap) as fh, contextlib.closing(_exact_lines(fh, path, param)) as lines:
        _, names = _header(lines, path, param)
        yield names
        values, rows = [], []
        for line, cells in lines:
            values.append(_cells(cells, names, line, path, param))
            rows.append(line)
            if len(rows) == chunk_rows:
                yield np.array(values, dtype=float).reshape(-1, len(names)), np.array(rows)
                values, rows = [], []
        if rows:
            yield np.array(values, dtype=float).reshape(-1, len(names)), np.array(rows)


def _cells(cells: list[str], names: list[str], line: int, path: Path, param: str) -> list:
    """The numbers of one row's ``cells``, each finite."""
    if len(cells) != len(names):
        raise InputError(
            f"{path}: row {line} has {len(cells)} cells, the header {len(names)}",
            params=(param,),
        )
    out = []
    for j, cell in enumerate(cells):
        try:
            value = float(cell)
        except ValueError:
            value = math.nan
        if not math.isfinite(value):
            raise InputError(
                f"{path}: row {line}, column {names[j]}: {cell.strip()!r} is not a finite number",
                params=(param,),
            )
        out.append(value)
    return out


def _fast_chunks(path: Path, param: str, cap: float, chunk_rows: int):
    """As :func:`_exact_chunks`, by pyarrow's streaming CSV reader in compiled code (~20 ns a
    cell, exact decimal to float): the header's names, then chunks of values and lines. Raises
    :class:`_NotPlainError` at the first row it does not take as :func:`_exact_chunks` does (a
    comment or blank line after the header, a cell with no finite number): the caller reads on
    with the exact reader from that row."""
    import pyarrow as pa
    import pyarrow.csv as pcsv

    with _open(path, param, cap) as fh:
        with contextlib.closing(_exact_lines(fh, path, param)) as lines:
            header_line, names = _header(lines, path, param)
        yield names
        fh.seek(0)
        convert = pcsv.ConvertOptions(column_types=dict.fromkeys(names, pa.float64()))
        read = pcsv.ReadOptions(skip_rows=header_line, column_names=names, block_size=_BLOCK_BYTES)
        parse = pcsv.ParseOptions(ignore_empty_lines=False)
        line = header_line + 1
        try:
            for batch in pcsv.open_csv(fh, read, parse, convert):
                values = _plain_values(batch, names)
                for start in range(0, len(values), chunk_rows):
                    part = values[start : start + chunk_rows]
                    yield part, np.arange(line, line + len(part))
                    line += len(part)
        except (pa.ArrowInvalid, UnicodeDecodeError) as exc:
            raise _NotPlainError from exc


class _NotPlainError(Exception):
    """The fast reader stops at a row it does not take: the exact one reads on."""


def _plain_values(batch, names: list[str]) -> np.ndarray:
    """(rows, columns) float64 of a record batch; _NotPlainError for an empty or non-finite
    cell (the exact reader names its line)."""
    if not names:
        return np.empty((batch.num_rows, 0))
    values = np.empty((batch.num_rows, len(names)))
    for j, column in enumerate(batch.columns):
        if column.null_count:
            raise _NotPlainError
        values[:, j] = column.to_numpy(zero_copy_only=False)
    if not np.isfinite(values).all():
        raise _NotPlainError
    return values


def table_chunks(
    path: str | Path, param: str, cap: float = math.inf, chunk_rows: int = 1 << 16
) -> Iterator[Any]:
    """The numeric CSV ``path``: its column names, then (values (rows, columns), file line of
    each row) of up to ``chunk_rows`` rows at a time, in file order.

    The fast reader (:func:`_fast_chunks`) reads a plain file; from the first row it does not
    take, the exact reader (:func:`_exact_chunks`) reads on (a comment line, spaces around a
    number) or names the problem.

    Args:
        path: The file: a header line, then rows of numbers; lines starting with ``#`` are
            comments.
        param: The library parameter that named the file ("path", "joint_trajectory").
        cap: Size limit of the file [bytes].
        chunk_rows: Rows per chunk.

    Raises:
        InputError: The file is not a regular file of at most ``cap`` bytes, cannot be read,
            has no header, a name twice in it, a row of another number of cells or a cell that
            is not a finite number (naming the row and column).
    """
    path = Path(path)
    fast = _fast_chunks(path, param, cap, chunk_rows)
    names = next(fast)
    yield names
    done = 0
    try:
        for values, rows in fast:
            done = int(rows[-1]) if len(rows) else done
            yield values, rows
    except _NotPlainError:
        exact = _exact_chunks(path, param, cap, chunk_rows)
        next(exact)
        for values, rows in exact:
            keep = rows > done
            if keep.any():
                yield values[keep], rows[keep]


def read_table(path: str | Path, param: str, cap: float = math.inf) -> Table:
    """The whole numeric CSV ``path`` (see :func:`table_chunks`).

    Raises:
        InputError: As :func:`table_chunks`, and for a file without data rows.
    """
    chunks = table_chunks(path, param, cap)
    names = next(chunks)  # the file is open and checked: a regular file within the cap
    # filled in place, chunk by chunk, to at most one row per line of the file: the peak is
    # the table and one chunk (the pages of np.empty are touched only as they are written)
    bound = _line_count(Path(path))
    try:
        values, rows = np.empty((bound, len(names))), np.empty(bound, dtype=np.int64)
    except MemoryError:
        raise InputError(
            f"{path}: {bound} lines of {len(names)} columns would need "
            f"{bound * (len(names) + 1) * 8 / 2**30:.3g} GiB to hold; give a shorter file",
            params=(param,),
        ) from None
    n = 0
    for v, r in chunks:
        if n + len(v) > bound:
            raise InputError(
                f"{path} grew while it was read; read a file that is complete", params=(param,)
            )
        values[n : n + len(v)], rows[n : n + len(v)] = v, r
        n += len(v)
    if not n:
        raise InputError(f"{path}: expected a header line and data rows", params=(param,))
    return Table(names, values[:n], rows[:n])


def _line_count(path: Path) -> int:
    """The lines of ``path`` (newlines + 1): at least the rows of the table it holds."""
    count = 1
    with open(path, "rb") as fh:
        while block := fh.read(1 << 24):
            count += block.count(b"\n")
    return count


def _times(
    path: Path, names: list[str], values: np.ndarray, rows: list[int] | np.ndarray, param: str
) -> np.ndarray:
    """The t column, checked strictly increasing (the row named by its file line)."""
    if "t" not in names:
        raise InputError(f"{path}: no column t (time [s])", params=(param,))
    t = values[:, names.index("t")]
    check_times(t, str(path), rows, params=(param,))
    return t


def read_waypoints(
    path: str | Path, rate: float = 500.0, cap: float = CSV_FILE_CAP
) -> WaypointPath:
    """The :class:`hydromanip.physics.paths.WaypointPath` of a ``t,x,y,z`` file [s, m] of at
    most ``cap`` bytes."""
    path = Path(path)
    names, values, rows = read_table(path, "path", cap)
    oriented = any(c in names for c in ORIENTATION_COLUMNS)
    expected = WAYPOINT_COLUMNS + (ORIENTATION_COLUMNS if oriented else ())
    extra = [c for c in names if c not in expected]
    missing = [c for c in expected if c not in names]
    if extra or missing:
        what = f"unknown column {extra[0]!r}" if extra else f"no column {missing[0]}"
        raise InputError(
            f"{path}: {what}; expected columns t, x, y, z and optionally all of qx, qy, qz, qw",
            params=("path",),
        )
    t = _times(path, names, values, rows, "path")
    x = values[:, [names.index(c) for c in "xyz"]]
    quat = values[:, [names.index(c) for c in ORIENTATION_COLUMNS]] if oriented else None
    return WaypointPath(t=t, x=x, rate=rate, source=str(path), quat=quat)


def _is_prismatic(model, j: int) -> bool:
    name = model.joints[j].shortname()
    return "Prismatic" in name or name in ("JointModelPX", "JointModelPY", "JointModelPZ")


def _warn_if_degrees(path: Path, arm, q: np.ndarray, revolute: list[bool]) -> None:
    """Warn (JointUnitsWarning) if the revolute angles ``q`` [rad] leave the joint limits but
    all of them read as degrees keep inside: a log in degrees read as radians."""
    rev = np.flatnonzero(revolute)
    lo, hi = arm.lower[rev], arm.upper[rev]
    low, high = q.min(axis=0)[rev], q.max(axis=0)[rev]  # no copy of the log's columns
    outside = (low < lo) | (high > hi)
    if not outside.any():
        return
    to_rad = math.pi / 180
    if np.all(low * to_rad >= lo) and np.all(high * to_rad <= hi):
        k = int(np.argmax(np.maximum(lo - low, high - hi) * outside))
        name = arm.robot.joint_names[rev[k]]
        reach = low[k] if lo[k] - low[k] > high[k] - hi[k] else high[k]
        warnings.warn(
            JointUnitsWarning(
                f"{path}: joint {name} reaches {reach:.4g}, outside its limits "
                f"[{lo[k]:.4g}, {hi[k]:.4g}] rad, but every angle of the log read as degrees "
                "is inside its joint's limits: the log's angles look like degrees; read them "
                "as such (joint units deg)"
            ),
            stacklevel=3,
        )


def read_joint_log(
    path: str | Path, arm: Arm, units: str = "rad", cap: float = CSV_FILE_CAP
) -> JointLog:
    """The :class:`hydromanip.physics.joint_motion.JointLog` of a joint-log CSV.

    Args:
        path: The file: ``t`` [s], one column per actuated joint named after it [rad or m],
            optional ``d_<joint>`` [rad/s], ``dd_<joint>`` [rad/s^2] (all joints or none),
            ``pA_<joint>``, ``pB_<joint>`` [Pa] (any joints).
        arm: The arm (its joints name the columns).
        units: "rad" or "deg": the unit of the revolute joints' q, d_ and dd_ columns
            (prismatic joints are in metres either way).
        cap: Size limit of the file [bytes].

    Warns:
        JointUnitsWarning: With ``units`` "rad", if the angles leave the joint limits but would
            keep inside them in degrees.
    """
    path = Path(path)
    if units not in ("rad", "deg"):
        raise InputError(f"joint units must be rad or deg, got {units!r}", params=("joint_units",))
    model = arm.model
    joints = [model.names[j] for j in range(1, model.njoints) if model.joints[j].nq > 0]
    if any(model.joints[j].nq != 1 for j in range(1, model.njoints)):
        raise InputError(
            f"{path}: joint logs need 1-DOF joints (no continuous or free joints)",
            params=("joint_trajectory",),
        )
    names, values, rows = read_table(path, "joint_trajectory", cap)
    _check_columns(path, names, joints)
    t = _times(path, names, values, rows, "joint_trajectory")
    scale = np.array(
        [
            1.0 if units == "rad" or _is_prismatic(model, j) else math.pi / 180
            for j in range(1, model.njoints)
        ]
    )

    def block(prefix: str) -> np.ndarray | None:
        return _joint_block(path, names, values, joints, prefix, scale)

    q = block("")
    assert q is not None  # _check_columns found every joint's column
    if units == "rad":
        _warn_if_degrees(
            path, arm, q, [not _is_prismatic(model, j) for j in range(1, model.njoints)]
        )
    pressures = {
        side: {j: values[:, names.index(f"{side}_{j}")] for j in joints if f"{side}_{j}" in names}
        for side in ("pA", "pB")
    }
    return JointLog(
        t=t,
        q=q,
        dq=block("d_"),
        ddq=block("dd_"),
        pA=pressures["pA"],
        pB=pressures["pB"],
        source=str(path),
    )


def _check_columns(path: Path, names: list[str], joints: list[str]) -> None:
    """Every column names a joint of the arm (or is ``t``), and every joint has its column."""
    listed = ", ".join(joints)
    for c in names:
        base = next((c[len(p) :] for p in JOINT_PREFIXES if c.startswith(p)), c)
        if c != "t" and base not in joints:
            raise InputError(
                f"{path}: column {c!r} names no joint of the arm (its joints: {listed})",
                params=("joint_trajectory",),
            )
    for j in joints:
        if j not in names:
            raise InputError(
                f"{path}: no column for joint {j!r} (the arm's joints: {listed})",
                params=("joint_trajectory",),
            )


def _joint_block(
    path: Path,
    names: list[str],
    values: np.ndarray,
    joints: list[str],
    prefix: str,
    scale: np.ndarray,
) -> np.ndarray | None:
    """The ``<prefix><joint>`` columns of every joint in SI units, (N, n), or None if the log
    has none of them; some but not all is an error."""
    have = [f"{prefix}{j}" in names for j in joints]
    if not any(have):
        return None
    if not all(have):
        lack = joints[have.index(False)]
        raise InputError(
            f"{path}: column {prefix}{lack} is missing: give {prefix} columns for every "
            f"joint ({', '.join(joints)}) or none",
            params=("joint_trajectory",),
        )
    block = values[:, [names.index(f"{prefix}{j}") for j in joints]]  # a copy: scaled in place
    block *= scale
    return block
