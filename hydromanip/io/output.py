"""Writing results so that a failure never leaves a half-written file or a mixed set.

- :func:`atomic_path`: one file goes to a temporary name beside it first, then is renamed.
- :func:`result_set`: a whole run's files (CSV, JSON, figures, ...) are written into a hidden
  staging directory beside the output directory, then moved in by renames; if anything fails
  (disk full, Ctrl-C, an error) before the last rename, the output directory is exactly as it
  was, and a failure while moving in (Ctrl-C included: it arrives as KeyboardInterrupt) rolls
  back the renames already done.
- :func:`result_stamp`: tells whether a new set was committed (the CLI's message when a run is
  interrupted).
- :func:`check_writable`: an early check that the output directory can be written, which
  creates nothing,
  and that it holds nothing a new set would delete unasked (:func:`check_owner`).
- :func:`check_owner`: a command replaces only its own earlier set. A directory holding the
  set of another command, or files but no set, is refused unless ``replace`` is given; so is a
  set that would write over a file that its earlier set did not list.
- :func:`check_target`: only a regular file (or a missing name) is ever replaced: a device, FIFO,
  socket, directory or symbolic link where a result would go is refused before anything is
  written (renaming a file onto ``/dev/null`` as root would replace the device).
"""

from __future__ import annotations

import contextlib
import errno as errno_codes
import json
import os
import secrets
import shutil
import stat
import tempfile
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from hydromanip._json import json_safe  # noqa: F401 (re-exported for the writers)
from hydromanip.errors import OutputError

#: The command and the list of the files of the last complete set (``{"command": "run",
#: "files": [...]}``), kept in the output directory, so that the next run of that command can
#: remove the files it no longer writes (e.g. a figure that no longer applies), and no other
#: command replaces them unasked.
MANIFEST = ".hydromanip-files.json"

#: What the owner of a manifest written before it named its command is called.
_EARLIER_VERSION = "an earlier version of hydromanip"


def _reason(exc: OSError) -> str:
    return exc.strerror or exc.__class__.__name__


_KINDS = (
    (stat.S_ISREG, "a regular file"),
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _kind(path: Path, mode: int) -> str:
    """What a path of ``st_mode`` ``mode`` (from lstat) is, in words."""
    if stat.S_ISLNK(mode):
        try:
            to = f" to {_kind(path, os.stat(path).st_mode)}"
        except OSError:
            to = " that points nowhere"
        return f"a symbolic link{to}"
    return next((name for test, name in _KINDS if test(mode)), "not a regular file")


def check_target(path: str | os.PathLike) -> None:
    """Raise OutputError unless ``path`` is a regular file or does not exist.

    The type is taken with ``lstat``: a symbolic link is refused whatever it points to, since
    replacing it would replace the link and writing through it would write elsewhere.

    Raises:
        OutputError: ``path`` is a directory, device, FIFO, socket or symbolic link (``errno``
            EEXIST).
    """
    path = Path(path)
    try:
        mode = os.lstat(path).st_mode
    except FileNotFoundError:
        return
    except OSError as exc:
        if exc.errno == errno_codes.ENOTDIR:
            return  # under a regular file: creating the parent directory fails with its message
        raise OutputError(
            f"cannot write {path}: {_reason(exc)}; choose another path",
            path=str(path),
            errno=exc.errno,
        ) from exc
    if not stat.S_ISREG(mode):
        raise OutputError(
            f"{path} is {_kind(path, mode)}, not a regular file; hydromanip replaces only "
            "regular files: remove it or choose another path",
            path=str(path),
            errno=errno_codes.EEXIST,
        )


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` on success.

    On any exception the temporary file is removed and ``path`` is untouched,
    so a reader never sees a half-written file and earlier results survive.

    Raises:
        OutputError: ``path`` is not a regular file (:func:`check_target`), checked before the
            temporary file is made and again before the rename; or it cannot be written.
    """
    path = Path(path)
    check_target(path)
    tmp_path = path.with_name(f".{path.name}.{secrets.token_hex(8)}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        # Created as open() creates a file (0o666 less the umask, applied by the kernel), so the
        # renamed file has the mode a plain write would give; O_EXCL: never an existing file.
        os.close(os.open(tmp_path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o666))
    except OSError as exc:
        raise OutputError(
            f"cannot write to {path.parent}: {_reason(exc)}; choose a writable directory",
            path=str(path.parent),
            errno=exc.errno,
        ) from exc
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise
    try:
        yield tmp_path
        check_target(path)  # again: it may have been made a device meanwhile
        os.replace(tmp_path, path)
    except OSError as exc:
        tmp_path.unlink(missing_ok=True)
        raise OutputError(
            f"cannot write {path}: {_reason(exc)}; free space or choose another path",
            path=str(path),
            errno=exc.errno,
        ) from exc
    except BaseException:
        tmp_path.unlink(missing_ok=True)
        raise


def check_writable(
    out: str | os.PathLike, command: str | None = None, replace: bool = False
) -> None:
    """Raise OutputError now if directory ``out`` could not be created or written; create nothing.

    Checks that ``out`` is a directory or can be made one: its nearest existing ancestor is a
    directory, writable by this process; and, with ``command``, that a set of ``command``
    may go there (:func:`check_owner`).
    """
    out = Path(out)
    if command is not None:
        check_owner(out, command, replace=replace)
    if out.exists() and not out.is_dir():
        mode = os.lstat(out).st_mode
        what = "a file" if stat.S_ISREG(mode) else _kind(out, mode)
        raise OutputError(
            f"the output directory {out} is {what}, not a directory; choose a directory for "
            "the results",
            path=str(out),
            errno=errno_codes.ENOTDIR,
            params=("out",),
        )
    probe = out
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    # Path.exists() is False under a regular file (ENOTDIR): walk up to the real ancestor.
    if probe.exists() and not probe.is_dir():
        raise OutputError(
            f"cannot create the output directory {out}: {probe} is a file, not a directory; "
            "choose a writable output directory",
            path=str(out),
            errno=errno_codes.ENOTDIR,
            params=("out",),
        )
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputError(
            f"cannot write to {out}: permission denied on {probe}; choose a writable output "
            "directory",
            path=str(out),
            errno=errno_codes.EACCES,
            params=("out",),
        )


def _is_regular(path: Path) -> bool:
    """Whether ``path`` is a regular file itself (not a link to one)."""
    try:
        return stat.S_ISREG(os.lstat(path).st_mode)
    except OSError:
        return False


def _files(root: Path) -> list[str]:
    """Relative paths (POSIX) of the regular files under ``root``, sorted."""
    return sorted(p.relative_to(root).as_posix() for p in root.rglob("*") if p.is_file())


def _manifest(out: Path) -> tuple[str | None, list[str]] | None:
    """(command, file names) of the set in ``out``, or None when it holds none. The command is
    None for a manifest that does not name one (a plain list: an earlier version's)."""
    try:
        if not stat.S_ISREG(os.lstat(out / MANIFEST).st_mode):
            return None  # a FIFO would block the read: _check_targets refuses it
        data = json.loads((out / MANIFEST).read_text())
    except (OSError, ValueError, RecursionError):  # not one of ours: nothing to replace
        return None
    command = data.get("command") if isinstance(data, dict) else None
    names = data.get("files") if isinstance(data, dict) else data
    if not isinstance(names, list):
        return None
    safe = []
    for name in names:
        if isinstance(name, str) and name and not Path(name).is_absolute() and ".." not in name:
            safe.append(name)
    return (command if isinstance(command, str) else None), safe


def _previous_files(out: Path) -> list[str]:
    found = _manifest(out)
    return [] if found is None else found[1]


def _foreign_file(out: Path, listed: set[str]) -> str | None:
    """The first entry under ``out`` (not a directory) that is not the manifest, not in
    ``listed`` and not a staging folder's, or None. Stops at the first: a large folder costs
    one step."""
    for root, dirs, files in os.walk(out):
        base = Path(root).relative_to(out)
        dirs[:] = [d for d in dirs if not (base == Path(".") and d.startswith(".staging."))]
        links = [d for d in dirs if Path(root, d).is_symlink()]  # os.walk lists them as dirs
        for name in sorted([*files, *links]):
            rel = (base / name).as_posix()
            if rel != MANIFEST and rel not in listed:
                return rel
    return None


def check_owner(
    out: str | os.PathLike,
    command: str,
    new: list[str] | None = None,
    replace: bool = False,
) -> None:
    """Raise OutputError unless a set of ``command`` may go into ``out`` without deleting or
    writing over anything unasked.

    Allowed: ``out`` is missing or empty, or holds a set of ``command`` (it is replaced: the
    files it listed that are not written now are removed; files it did not list are left
    alone). Refused unless ``replace``: ``out`` holds the set of another command (or of a
    version that did not name its command), or files but no set, or (given the names ``new``
    the set writes) a file of one of those names that the earlier set did not list. With
    ``replace`` the earlier set is replaced whatever wrote it, and a file of a name the new set
    writes is written over; any other file is still left alone.

    Raises:
        OutputError: ``errno`` EEXIST, ``params`` ``("out", "replace")``.
    """
    out = Path(out)
    if replace or not out.is_dir() or out.is_symlink():
        return  # a link or a file: check_writable and _check_targets refuse them
    found = _manifest(out)
    if found is None:
        stray = _foreign_file(out, set())
        if stray is not None:
            _refuse(
                out, f"files that hydromanip did not write (such as {stray})", "write there anyway"
            )
        return
    owner, names = found
    if owner != command:
        who = _EARLIER_VERSION if owner is None else f"'{owner}'"
        _refuse(
            out,
            f"the results of {who} ({len(names)} files, such as {names[0] if names else '-'})",
            "replace them",
        )
    listed = set(names)
    for name in new or []:
        if name not in listed and os.path.lexists(out / name):
            _refuse(out, f"{name}, which the earlier results did not list", "write over it")


def _refuse(out: Path, what: str, verb: str) -> None:
    raise OutputError(
        f"{out} holds {what}; nothing there is deleted or written over unasked: choose another "
        f"output directory, or {verb}",
        path=str(out),
        errno=errno_codes.EEXIST,
        params=("out", "replace"),
    )


def _check_targets(out: Path, names: list[str]) -> None:
    """Raise OutputError unless each ``out / name`` is a regular file or missing and each
    directory between ``out`` and it is a real directory (not a link) or missing."""
    for name in names:
        folder = _not_a_folder(out, name)
        if folder is not None:
            raise OutputError(
                f"{folder} is {_kind(folder, os.lstat(folder).st_mode)}, not a directory; "
                "hydromanip writes only into directories: remove it or choose another output "
                "directory",
                path=str(folder),
                errno=errno_codes.ENOTDIR,
                params=("out",),
            )
        check_target(out / name)


def _not_a_folder(out: Path, name: str) -> Path | None:
    """The first existing path between ``out`` and ``out / name`` that is not a real directory
    (a file, a link, a device), or None."""
    parts = Path(name).parts
    for i in range(1, len(parts)):
        folder = out.joinpath(*parts[:i])
        try:
            mode = os.lstat(folder).st_mode
        except FileNotFoundError:
            return None
        if not stat.S_ISDIR(mode):
            return folder
    return None


def _commit(stage: Path, out: Path, command: str, replace: bool) -> None:
    """Move every file of ``stage`` into ``out`` by renames, as the set of ``command``; all or
    nothing.

    Each step is recorded before it is taken, and undoing a step that was not taken is a no-op
    (its file is missing), so an exception between any two statements, KeyboardInterrupt
    included, leaves ``out`` as it was.
    """
    new = [name for name in _files(stage) if name != MANIFEST]
    check_owner(out, command, new, replace)  # before anything in ``out`` changes
    stale = [name for name in _previous_files(out) if name not in new]
    _check_targets(out, [*new, MANIFEST])
    manifest = {"command": command, "files": new}
    (stage / MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    backup = Path(tempfile.mkdtemp(prefix=".previous.", dir=stage))
    done: list[tuple[str, str]] = []  # (action, name), to undo in reverse order
    created_out = not out.exists()
    try:
        out.mkdir(parents=True, exist_ok=True)
        for name in [*new, MANIFEST]:
            target, keep = out / name, backup / name
            target.parent.mkdir(parents=True, exist_ok=True)
            had = _is_regular(target)
            if had:
                keep.parent.mkdir(parents=True, exist_ok=True)
                try:
                    os.link(target, keep)  # a second name: the old file stays readable
                except OSError:
                    shutil.copy2(target, keep)
            done.append(("replaced" if had else "added", name))
            os.replace(stage / name, target)
        for name in stale:
            target, keep = out / name, backup / name
            # a stale name that is now a link or device, or under a link: left alone
            if _not_a_folder(out, name) is None and _is_regular(target):
                keep.parent.mkdir(parents=True, exist_ok=True)
                done.append(("removed", name))
                os.replace(target, keep)
    except BaseException:
        for action, name in reversed(done):
            with contextlib.suppress(OSError):
                if action == "added":
                    (out / name).unlink()
                else:
                    os.replace(backup / name, out / name)
        if created_out and not _files(out):
            shutil.rmtree(out, ignore_errors=True)
        raise


@contextlib.contextmanager
def result_set(out: str | os.PathLike, command: str, replace: bool = False) -> Iterator[Path]:
    """Yield a staging directory; when the block ends, its files become the set in ``out``.

    Write every file of a run under the yielded directory (same relative names as in ``out``).
    On success they are moved into ``out`` (each by an atomic rename; files listed by the previous
    set but not written now are removed); if the block raises, or the moving fails, ``out`` is
    left exactly as it was. Files in ``out`` that no run wrote are never removed.

    Args:
        out: The output directory.
        command: What writes the set (e.g. "run"): only a set of the same command is replaced
            unasked (:func:`check_owner`).
        replace: Replace whatever set ``out`` holds, and write over files of the names the new
            set has.

    Raises:
        OutputError: If ``out`` cannot be written (not a directory, no permission, disk full),
            naming the file in ``out``, with ``errno`` set; or it holds what :func:`check_owner`
            refuses (checked before and after the block).
    """
    out = Path(out)
    check_writable(out, command, replace)
    missing = []
    probe = out.parent
    while not probe.exists():
        missing.append(probe)
        probe = probe.parent
    try:
        try:
            out.parent.mkdir(parents=True, exist_ok=True)
            stage = Path(
                tempfile.mkdtemp(prefix=f".{out.name}.", suffix=".partial", dir=out.parent)
            )
        except OSError:
            if not out.is_dir():
                raise
            # the parent is read-only but out is writable: stage inside out (same filesystem)
            stage = Path(tempfile.mkdtemp(prefix=".staging.", suffix=".partial", dir=out))
    except OSError as exc:
        raise OutputError(
            f"cannot write to {out}: {_reason(exc)}; choose a writable output directory",
            path=str(out),
            errno=exc.errno,
            params=("out",),
        ) from exc
    ok = False
    try:
        try:
            yield stage
            _commit(stage, out, command, replace)
            ok = True
        except OutputError as exc:
            raise OutputError(
                f"{str(exc).replace(str(stage), str(out))}; the previous results in {out} are "
                "unchanged",
                path=exc.path.replace(str(stage), str(out)),
                errno=exc.errno,
                params=exc.params if "out" in exc.params else ("out", *exc.params),
            ) from exc
        except OSError as exc:
            name = exc.filename if isinstance(exc.filename, str) else str(out)
            raise OutputError(
                f"cannot write {name.replace(str(stage), str(out))}: {_reason(exc)}; free space "
                "or choose another output directory; the previous results in "
                f"{out} are unchanged",
                path=str(out),
                errno=exc.errno,
                params=("out",),
            ) from exc
    finally:
        shutil.rmtree(stage, ignore_errors=True)
        if not ok:
            for directory in missing:  # the parents made for the staging directory only
                with contextlib.suppress(OSError):
                    directory.rmdir()


def result_stamp(out: str | os.PathLike) -> tuple[int, int] | None:
    """The identity of the result set in ``out``: its manifest's inode and modification time
    [ns], or None when ``out`` holds none. A committed set always brings a new manifest file and
    a rolled-back one restores the old file (a second name of it, where the filesystem has hard
    links), so a changed stamp means a new set is complete."""
    try:
        info = os.stat(Path(out) / MANIFEST)
    except (OSError, ValueError):
        return None
    return info.st_ino, info.st_mtime_ns


def check_values(columns: dict, summary: object = None, infinite: tuple[str, ...] = ()) -> None:
    """Raise OutputError if a column (name -> array) holds NaN somewhere, or inf outside the
    columns whose names start with one of ``infinite``, or a number of ``summary`` (nested
    dicts and lists) is NaN: such results are refused before any file is committed, so that
    earlier results are never replaced by them. A column that is NaN at every sample is a
    quantity the drive does not have (the electric drive's chamber pressures): it passes."""
    bad = []
    for name, values in columns.items():
        v = np.asarray(values, dtype=float)
        if v.size and np.isnan(v).all():
            continue
        wrong = np.isnan(v) if name.startswith(infinite) else ~np.isfinite(v)
        if wrong.any():
            bad.append((name, int(np.count_nonzero(wrong)), v.size))
    where = ""
    if bad:
        name, count, size = bad[0]
        more = f" (and {len(bad) - 1} more columns)" if len(bad) > 1 else ""
        where = f"column {name}{more} holds NaN or inf at {count} of {size} samples"
    elif summary is not None and (key := _nan_key(summary)):
        where = f"the summary's {key} is NaN"
    if where:
        raise OutputError(
            f"the results are not finite: {where}; an input far outside the model's range (such "
            "as the payload, the radius or an actuator size) made the computation overflow; "
            "nothing was written: check those inputs"
        )


def _nan_key(obj: object, key: str = "") -> str:
    """The key path of the first NaN in nested dicts and lists ('' if none)."""
    if isinstance(obj, float) and obj != obj:
        return key or "value"
    if isinstance(obj, dict):
        items = [(f"{key}.{k}" if key else str(k), v) for k, v in obj.items()]
    elif isinstance(obj, list):
        items = [(f"{key}[{i}]", v) for i, v in enumerate(obj)]
    else:
        return ""
    for k, v in items:
        found = _nan_key(v, k)
        if found:
            return found
    return ""


def write_text(path: str | os.PathLike, text: str) -> Path:
    """Write ``text`` to ``path`` atomically and return the path."""
    with atomic_path(path) as tmp:
        tmp.write_text(text)
    return Path(path)


def write_json(path: str | os.PathLike, obj: object) -> Path:
    """Write ``obj`` as indented JSON (no NaN allowed) atomically."""
    return write_text(path, json.dumps(obj, indent=2, allow_nan=False) + "\n")


def make_dir(path: str | os.PathLike) -> Path:
    """Create the directory ``path`` (and its parents) or raise a one-line OutputError."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(
            f"cannot create {path}: {exc.strerror}; choose a writable output directory",
            path=str(path),
            errno=exc.errno,
            params=("out",),
        ) from exc
    return path
