"""Writing results: every file goes to a temporary name first, then is renamed."""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from .errors import OutputError


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is untouched,
    so a reader never sees a half-written file and earlier results survive.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        os.close(fd)
    except OSError as exc:
        raise OutputError(
            f"cannot write to {path.parent}: {exc.strerror}; choose a writable --out directory"
        ) from exc
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    except OSError as exc:
        tmp_path.unlink(missing_ok=True)
        raise OutputError(
            f"cannot write {path}: {exc.strerror}; free space or choose another --out directory"
        ) from exc
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically and return the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_timeseries(path: str | os.PathLike, columns: dict) -> Path:
    """Write columns (name -> (N,) array) as CSV with a header row, full float precision."""
    import numpy as np

    names = list(columns)
    data = np.column_stack([np.asarray(columns[k], dtype=float) for k in names])
    with atomic_path(path) as tmp:
        np.savetxt(tmp, data, delimiter=",", header=",".join(names), comments="", fmt="%.17g")
    return Path(path)


def read_timeseries(path: str | os.PathLike) -> dict:
    """Read a CSV written by :func:`write_timeseries` back into name -> array."""
    import numpy as np

    path = Path(path)
    try:
        header = path.read_text().split("\n", 1)[0].split(",")
        data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    except (OSError, ValueError) as exc:
        raise OutputError(f"cannot read {path}: {exc}; rerun the analysis") from exc
    return {name: data[:, i] for i, name in enumerate(header)}


def write_json(path: str | os.PathLike, obj: object) -> Path:
    """Write ``obj`` as indented JSON (no NaN allowed) atomically."""
    import json

    return write_text(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")
