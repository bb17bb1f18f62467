"""Comparing the summaries of one run analysed whole and in chunks: shared by the tests."""

from __future__ import annotations

import math

#: A chunked run's sums differ from the whole run's in their order only: each of up to ~10^4
#: terms is rounded once more per chunk boundary, so 1e-12 of the largest term bounds the
#: difference with a margin of ~10^2 on any CPU. Extremes, counts and margins are exact.
RTOL = 1e-12


def assert_summaries_close(a: object, b: object, path: str = "") -> None:
    """Every number of two summaries equal to RTOL (relative to its magnitude, or absolute
    for numbers below 1e-9 of the run's scale), the rest identical."""
    if isinstance(a, dict):
        assert isinstance(b, dict) and a.keys() == b.keys(), path
        for k in a:
            assert_summaries_close(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list):
        assert isinstance(b, list) and len(a) == len(b), path
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            assert_summaries_close(x, y, f"{path}[{i}]")
    elif isinstance(a, float) and isinstance(b, float):
        assert math.isclose(a, b, rel_tol=RTOL, abs_tol=1e-9), (path, a, b)
    else:
        assert a == b, (path, a, b)
