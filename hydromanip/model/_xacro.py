"""xacro expansion in a child process, with a time limit and a memory limit.

xacro evaluates ``${...}`` as Python: ``${9**9**9}`` never finishes (and cannot be interrupted
from inside the process), a file that includes itself raises RecursionError, and a huge string
can take all the memory. So the expansion runs in ``sys.executable`` as a child process that is
killed when the limit passes; nothing is cached on disk.

Limits (environment variables, read at each call):

- ``HYDROMANIP_XACRO_TIMEOUT``: seconds (default 20);
- ``HYDROMANIP_XACRO_MEMORY_MB``: address-space limit of the child in MiB (default 2048).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from hydromanip.errors import XacroError, XacroTimeoutError, one_line

#: Default time limit [s].
DEFAULT_TIMEOUT = 20.0
#: Default memory limit of the child [MiB].
DEFAULT_MEMORY_MB = 2048

#: The child's code: a standalone script (stdlib and xacro only, so that it starts fast).
_CHILD_SCRIPT = str(Path(__file__).resolve().with_name("_xacro_child.py"))
_CHILD = "import runpy; runpy.run_path({script!r}, run_name='__main__')"


def _env_float(name: str, default: float) -> float:
    raw = os.environ.get(name, "")
    if not raw.strip():
        return default
    try:
        value = float(raw)
    except ValueError:
        value = float("nan")
    if not (value > 0 and value < float("inf")):
        raise XacroError(f"{name}={raw!r} is not a positive number of seconds or MiB; fix it")
    return value


def timeout_seconds() -> float:
    """The time limit [s] from ``HYDROMANIP_XACRO_TIMEOUT`` (default 20)."""
    return _env_float("HYDROMANIP_XACRO_TIMEOUT", DEFAULT_TIMEOUT)


def expand(path: str | Path, args: dict[str, str] | None = None, timeout: float | None = None):
    """Expand the xacro file ``path`` with ``NAME:=VALUE`` ``args`` and return the URDF text.

    Args:
        path: The xacro file.
        args: xacro arguments.
        timeout: Time limit [s]; default ``HYDROMANIP_XACRO_TIMEOUT`` or 20 s.

    Raises:
        XacroTimeoutError: If xacro does not finish in time (the child is killed).
        XacroError: For any failure of xacro, with its message on one line.
    """
    path = Path(path)
    limit = timeout_seconds() if timeout is None else float(timeout)
    memory = _env_float("HYDROMANIP_XACRO_MEMORY_MB", DEFAULT_MEMORY_MB)
    request = json.dumps(
        {"path": str(path), "args": {str(k): str(v) for k, v in (args or {}).items()}, "mb": memory}
    )
    cmd = [sys.executable, "-c", _CHILD.format(script=_CHILD_SCRIPT)]
    try:
        proc = subprocess.run(
            cmd,
            input=request.encode(),
            capture_output=True,
            timeout=limit,
            check=False,
        )
    except subprocess.TimeoutExpired:
        raise XacroTimeoutError(
            f"xacro did not finish expanding {path} within {limit:g} s (an expression or a "
            "macro that runs away, such as a huge power or a macro calling itself); fix the "
            "xacro file, or raise the limit with HYDROMANIP_XACRO_TIMEOUT=SECONDS",
            path=str(path),
            timeout=limit,
        ) from None
    except OSError as exc:
        raise XacroError(f"cannot start xacro for {path}: {exc}", path=str(path)) from exc
    try:
        reply = json.loads(proc.stdout.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        lines = proc.stderr.decode("utf-8", "replace").strip().splitlines()
        tail = one_line(lines[-1], limit=300) if lines else ""
        how = f"signal {-proc.returncode}" if proc.returncode < 0 else f"status {proc.returncode}"
        raise XacroError(
            f"xacro stopped ({how}) while expanding {path}{': ' + tail if tail else ''}; "
            "fix the xacro file",
            path=str(path),
            detail=tail,
        ) from None
    if "urdf" in reply:
        return reply["urdf"]
    detail = reply.get("message", "")
    kind = reply.get("kind", "")
    where = reply.get("where", "")
    if kind == "RecursionError":
        what = "it recurses without end (a file that includes itself, or a macro calling itself)"
    elif kind == "MemoryError":
        what = f"it runs out of memory (limit {memory:g} MiB): an expression is far too large"
    else:
        what = detail
    raise XacroError(
        f"xacro cannot expand {path}: {what}{' (' + where + ')' if where else ''}; "
        "fix the xacro file",
        path=str(path),
        detail=detail,
    )
