"""Work started in a background thread while the caller goes on."""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import TypeVar

T = TypeVar("T")


def start(fn: Callable[[], T], inline: bool = False, name: str = "hydromanip") -> Callable[[], T]:
    """Run ``fn()`` in a daemon thread (at once in the caller's thread if ``inline``).

    Compiled work that releases the GIL (Pinocchio's batch algorithms, numpy's transcendental
    loops) then runs on another core meanwhile.

    Returns:
        A function that waits for ``fn`` and returns its result, or raises its exception.
    """
    if inline:
        out = fn()
        return lambda: out
    box: dict = {}

    def work() -> None:
        try:
            box["out"] = fn()
        except BaseException as exc:  # re-raised in the caller's thread
            box["error"] = exc

    thread = threading.Thread(target=work, name=name, daemon=True)
    thread.start()

    def result() -> T:
        thread.join()
        if "error" in box:
            raise box["error"]
        return box["out"]

    return result
