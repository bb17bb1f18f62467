"""Reading an input file the user names: only a regular file, only up to a size cap.

A path on the command line may name a FIFO (reading blocks until a writer comes, perhaps never),
a device (``/dev/zero`` never ends), a socket or a directory. :func:`read_regular` looks at the
path with ``os.stat`` before opening it, refuses anything but a regular file and any file above
the cap, and opens it with ``O_NONBLOCK`` and checks it again with ``fstat``, so that a path
swapped for a FIFO between the two looks cannot block either. Standard library and
:mod:`hydromanip.errors` only: the xacro child process uses it too.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from hydromanip.errors import HydromanipError

#: Size cap of a robot file (URDF, xacro, a xacro include or YAML file) [bytes]: 64 MiB, some
#: hundred times the largest robot descriptions in use (meshes are separate files).
ROBOT_FILE_CAP = 64 * 1024 * 1024
#: Size cap of an actuators TOML file [bytes]: 1 MiB (a real one is a few kB).
TOML_FILE_CAP = 1024 * 1024

_KINDS = (
    (stat.S_ISDIR, "a directory"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISSOCK, "a socket"),
)


def _mib(size: int) -> str:
    return f"{size / 2**20:.3g} MiB"


def refusal(mode: int, size: int, cap: int) -> str:
    """Why a file of ``st_mode`` ``mode`` and ``size`` bytes is refused ('' if it is not)."""
    if not stat.S_ISREG(mode):
        kind = next((name for test, name in _KINDS if test(mode)), "not a regular file")
        return f"is {kind}, not a regular file"
    if size > cap:
        return f"is {_mib(size)}, above the limit of {_mib(cap)} for such a file"
    return ""


def read_regular(
    path: str | Path, cap: int, what: str, fix: str, error: type[HydromanipError]
) -> bytes:
    """The bytes of the regular file ``path`` of at most ``cap`` bytes.

    Args:
        path: The file.
        cap: Size limit [bytes].
        what: What the file is, for the message ("robot file", "actuators file").
        fix: What to do instead, ending the message ("give a .urdf or .xacro file").
        error: The exception class raised for a refused file.

    Raises:
        error: If ``path`` is not a regular file or is larger than ``cap``.
        OSError: If it cannot be opened or read (missing, no permission): the caller words it.
    """
    problem = refusal(*_mode_size(os.stat(path)), cap)
    if not problem:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_CLOEXEC", 0))
        try:
            problem = refusal(*_mode_size(os.fstat(fd)), cap)
            if not problem:
                with os.fdopen(os.dup(fd), "rb") as handle:
                    data = handle.read(cap + 1)
                if len(data) > cap:  # it grew since fstat
                    problem = refusal(stat.S_IFREG, len(data), cap)
        finally:
            os.close(fd)
    if problem:
        raise error(f"{what} {path} {problem}; {fix}")
    return data


def _mode_size(st: os.stat_result) -> tuple[int, int]:
    return st.st_mode, st.st_size
