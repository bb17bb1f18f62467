"""Intervals for the correlation of two autocorrelated series: the circular block bootstrap
with an automatic block length (docs/physics.md §11.1).

The samples of one run are strongly autocorrelated (a smooth path at 500 Hz), so they are not
n independent draws and an iid bootstrap makes intervals far too narrow. The circular block
bootstrap (Politis & Romano 1992) resamples blocks of ``block`` consecutive samples, wrapped
around the end, with uniformly drawn starts, keeping the dependence within each block. The
block length is Politis & White's (2004) automatic choice with the correction of Patton,
Politis & White (2009): :func:`optimal_block_length`, the same computation as the "circular"
column of ``arch.bootstrap.optimal_block_length`` (the tests' oracle; arch itself is not
imported here: it pulls in pandas, which costs more than a default run's analysis).

Each resample's correlation comes from prefix sums of x, y, x^2, y^2 and x y (standardised):
a block's sum is a difference of two prefix sums, so a resample costs O(n / block), not O(n).
Spearman's rho is resampled as Pearson's r of the ranks of the whole sample (each pair keeps
its rank; ranks are not recomputed within a resample). The interval is the percentile
interval of the resampled statistic.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from hydromanip.errors import InputError

#: Resamples of an interval (the Monte Carlo error of a 2.5 % quantile is then ~0.35 % in
#: probability).
RESAMPLES = 1999


class Intervals(NamedTuple):
    """Percentile intervals of Pearson's r and Spearman's rho (None where undefined).

    Attributes:
        pearson: (low, high) of r.
        spearman: (low, high) of rho.
        block: Block length used [samples] (1: the iid bootstrap).
    """

    pearson: tuple[float, float] | None
    spearman: tuple[float, float] | None
    block: int


def _autocovariances(e: np.ndarray, m: int) -> np.ndarray:
    """sum_i e_i e_{i+k} / n for k = 0..m of a centred series (by FFT, no wrap-around)."""
    n = e.size
    size = 1 << (n + m).bit_length()
    f = np.fft.rfft(e, size)
    return np.fft.irfft(f * np.conj(f), size)[: m + 1] / n


def _block_cap(n: int) -> int:
    """The largest block length :func:`optimal_block_length` gives a series of ``n`` samples."""
    return math.ceil(min(3 * math.sqrt(n), n / 3))


def optimal_block_length(x: object) -> float:
    """Politis & White's (2004) block length for the circular block bootstrap of the mean of
    ``x``, with Patton, Politis & White's (2009) correction [samples] (docs/physics.md §11.1).

    The flat-top lag window's bandwidth is twice the first lag after which ``max(5,
    log10 n)`` autocorrelations in a row are below 2 sqrt(log10 n / n); the length is
    (2 G^2 / D)^(1/3) n^(1/3) with G = sum lambda(k/M) |k| R(k), D = 4/3 (sum lambda(k/M)
    R(k))^2, capped at min(3 sqrt(n), n / 3). As ``arch.bootstrap.optimal_block_length``.

    Raises:
        InputError: ``x`` not 1-D, shorter than 3 or not finite.
    """
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.size < 3 or not np.isfinite(a).all():
        raise InputError(f"expected a finite 1-D series of >= 3 samples, got shape {a.shape}")
    n = a.size
    e = a - a.mean()
    kn = max(5, int(np.log10(n)))
    m_max = int(np.ceil(np.sqrt(n))) + kn
    m_max = min(m_max, n - 2)
    acv = _autocovariances(e, m_max)
    b_max = _block_cap(n)
    if acv[0] <= 0:
        return 1.0
    # |autocorrelation| of lag k as arch computes it: the cross product over the overlap
    # divided by the norms of e[k + 1:] and e[:-(k + 1)].
    sq = np.concatenate(([0.0], np.cumsum(e * e)))
    k = np.arange(m_max + 1)
    v1 = sq[n] - sq[k + 1]
    v2 = sq[n - k - 1]
    den = np.sqrt(v1 * v2)
    rho = np.abs(acv * n) / np.where(den > 0, den, np.inf)  # 0 where a part is all zero
    small = rho < 2 * math.sqrt(math.log10(n) / n)
    # the first i >= kn with all of lags i - kn .. i - 1 small
    run = np.convolve(small.astype(int), np.ones(kn, int), "valid")[: m_max + 1 - kn]
    hits = np.flatnonzero(run[: m_max + 1 - kn] == kn)
    m = min(2 * max(int(hits[0]), 1), m_max) if hits.size else m_max
    lags = np.arange(1, m + 1)
    lam = np.where(lags / m <= 0.5, 1.0, 2.0 * (1.0 - lags / m))
    g = float(np.sum(2 * lam * lags * acv[1 : m + 1]))
    long_run = float(acv[0] + np.sum(2 * lam * acv[1 : m + 1]))
    d = 4.0 / 3.0 * long_run**2
    if d <= 0:
        return float(b_max)
    return float(min((2 * g**2 / d) ** (1 / 3) * n ** (1 / 3), b_max))


def _standardised(x: np.ndarray) -> np.ndarray | None:
    sd = x.std()
    return None if not sd > 0 else (x - x.mean()) / sd


def _block_of(zx: np.ndarray, zy: np.ndarray, y_length: float | None) -> int:
    """The block length of a correlation: the largest of :func:`optimal_block_length` of x, y
    (``y_length`` if known) and x y (standardised; the product is the series whose mean the
    correlation is). Each is at most :func:`_block_cap`, so once one reaches it the rest are
    not computed (a long smooth run: the power's own length is the cap)."""
    cap = _block_cap(zx.size)
    length = optimal_block_length(zy) if y_length is None else y_length
    for series in (lambda: zx, lambda: zx * zy):
        if length >= cap:
            break
        length = max(length, optimal_block_length(series()))
    return max(1, round(length))


def _resampled_r(zx: np.ndarray, zy: np.ndarray, starts: np.ndarray, block: int) -> np.ndarray:
    """Pearson's r of each circular block resample (rows of ``starts``) of standardised pairs.

    Blocks of ``block`` samples, the last one cut to make n; each block's sums are
    differences of prefix sums of the series followed by its first ``block`` samples again
    (the wrap-around; no block reaches further)."""
    n = zx.size
    last = n - block * (starts.shape[1] - 1)
    s = np.empty((5, len(starts)))
    # one series at a time: three arrays of ~n values at most, whatever the five need
    for k, values in enumerate(
        (lambda: zx, lambda: zy, lambda: zx * zx, lambda: zy * zy, lambda: zx * zy)
    ):
        series = np.empty(n + block)
        series[:n] = values()
        series[n:] = series[:block]
        prefix = np.zeros(n + block + 1)
        np.cumsum(series, out=prefix[1:])
        del series
        whole = prefix[block : block + n] - prefix[:n]  # the sums of a full block by start
        s[k] = whole.take(starts[:, :-1]).sum(axis=-1)
        s[k] += prefix.take(starts[:, -1] + last) - prefix.take(starts[:, -1])
    mx, my, sxx, syy, sxy = s / n
    den = np.sqrt(np.maximum(sxx - mx * mx, 0.0) * np.maximum(syy - my * my, 0.0))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.clip((sxy - mx * my) / den, -1.0, 1.0)


def _percentile(r: np.ndarray, level: float) -> tuple[float, float] | None:
    """The percentile interval of the resampled statistic; None if a resample has none (a flat
    resample)."""
    if not np.isfinite(r).all():
        return None
    lo, hi = np.quantile(r, [(1 - level) / 2, (1 + level) / 2])
    return float(lo), float(hi)


def correlation_intervals(
    x: object,
    y: object,
    x_ranks: object,
    y_ranks: object,
    seed: int | np.random.SeedSequence = 0,
    resamples: int = RESAMPLES,
    block: int | None = None,
    level: float = 0.95,
    y_lengths: tuple[float, float] | None = None,
) -> Intervals:
    """Circular block bootstrap intervals of Pearson's r and Spearman's rho of paired series.

    Args:
        x, y: The pairs, 1-D, finite, in time order.
        x_ranks, y_ranks: Their ranks (ties: mean rank).
        seed: Seed of the block starts.
        resamples: Number of resamples.
        block: Block length [samples]; None: automatic (:func:`optimal_block_length`, the
            largest over x, y and x y, of the values for r and of the ranks for rho); 1: the
            iid bootstrap.
        level: Coverage of the intervals.
        y_lengths: :func:`optimal_block_length` of y and of its ranks, if known (a table of
            many x against one y computes them once).

    Returns:
        The intervals; a statistic's interval is None where a series is flat.

    Raises:
        InputError: Bad shapes, fewer than 3 pairs, or bad ``resamples``, ``block``, ``level``.
    """
    arrays = [np.asarray(v, dtype=float) for v in (x, y, x_ranks, y_ranks)]
    n = arrays[0].size
    if any(a.ndim != 1 or a.size != n for a in arrays) or n < 3:
        raise InputError(f"expected four 1-D series of one length >= 3, got {n} pairs")
    if isinstance(resamples, bool) or not isinstance(resamples, int) or resamples < 2:
        raise InputError(f"resamples must be an integer >= 2, got {resamples!r}")
    if block is not None and (isinstance(block, bool) or not 1 <= block <= n):
        raise InputError(f"block must be an integer in [1, {n}] or None, got {block!r}")
    if not 0 < level < 1:
        raise InputError(f"level must be in (0, 1), got {level!r}")
    rng = np.random.default_rng(seed)
    out: list[tuple[tuple[float, float] | None, int]] = []
    for (a, b), y_length in zip((arrays[:2], arrays[2:]), y_lengths or (None, None), strict=True):
        za, zb = _standardised(a), _standardised(b)
        if za is None or zb is None:
            out.append((None, block or 1))
            continue
        size = block or _block_of(za, zb, y_length)
        starts = rng.integers(0, n, size=(resamples, -(-n // size)))
        out.append((_percentile(_resampled_r(za, zb, starts, size), level), size))
    return Intervals(out[0][0], out[1][0], max(out[0][1], out[1][1]))
