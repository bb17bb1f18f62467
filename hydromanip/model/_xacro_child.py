"""The child process of :mod:`hydromanip.model._xacro`: expand one xacro file.

Reads ``{"path", "args", "mb"}`` as JSON on stdin and writes ``{"urdf": text}`` or
``{"kind", "message", "where"}`` as JSON on stdout. It imports only the standard library and
xacro (not hydromanip, whose imports are slow), and limits its own address space to ``mb`` MiB.
"""

import contextlib
import json
import sys


def _one_line(text: object) -> str:
    return " ".join(str(text).split())[:300]


def _where(xacro) -> str:
    """Where xacro was when it failed: the innermost macro and file, on one line."""
    parts = []
    for macro in (getattr(xacro, "macrostack", None) or [])[-1:]:
        with contextlib.suppress(Exception):  # the stack is best effort only
            parts.append(f"in macro {macro.body.getAttribute('name')!r}")
    files = [f for f in (getattr(xacro, "filestack", None) or []) if f]
    if files:
        parts.append(f"in file {files[-1]}")
    return ", ".join(parts)


def main() -> None:
    """The child's side: read the request on stdin, write a JSON reply on stdout."""
    request = json.loads(sys.stdin.read())
    out = sys.stdout
    sys.stdout = sys.stderr  # whatever xacro prints must not corrupt the reply
    try:
        import resource

        limit = int(request["mb"] * 1024 * 1024)
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))
    except (ImportError, ValueError, OSError):
        pass
    try:
        import xacro
    except ImportError as exc:
        out.write(json.dumps({"kind": "ImportError", "message": f"xacro is not installed: {exc}"}))
        return
    try:
        doc = xacro.process_file(request["path"], mappings=request["args"])
        reply = {"urdf": doc.toprettyxml(indent="  ")}
    except BaseException as exc:  # xacro raises bare exceptions of many kinds, even SystemExit
        reply = {"kind": _kind(exc), "message": _one_line(exc) or type(exc).__name__}
        reply["where"] = _where(xacro)
    out.write(json.dumps(reply))
    out.flush()


def _kind(exc: BaseException) -> str:
    """The name of the exception, or of the RecursionError/MemoryError that xacro wrapped."""
    seen, link = set(), exc
    while link is not None and id(link) not in seen:
        if isinstance(link, RecursionError | MemoryError):
            return type(link).__name__
        seen.add(id(link))
        link = link.__cause__ or link.__context__
    return type(exc).__name__


if __name__ == "__main__":
    main()
