"""Correlation of manipulability measures with power (paper section 3.2, eq. 24, Tables 2, 5;
docs/physics.md §11).

Rule for degenerate data: a part of a signal is "flat" when max - min <= 1e-13 * max|x| (it
differs only by rounding noise). A flat part gives cc = 0, Pearson and Spearman None, and a
flat window gives variance, skewness and excess kurtosis 0 (the last two are 0/0 there);
never NaN and never a warning.

Eq. 24 at lag tau is the Pearson coefficient of the overlapping pairs (pe_i, pc_{i+tau}) of a
window. All lags of a window come from sums over each overlap: the cross sums
sum_i pe_i pc_{i+tau} by ``numpy.correlate`` (direct dot products) against the zero-padded
pc window, and the sums and sums of squares of each overlapping part as
cumulative sums that start at the end the part keeps. Each window is first centred at its
median and scaled by a power of two. The covariance sum(ab) - sum(a) sum(b) / n then loses few
digits: where the overlap spans at least 3/4 of the window (as :func:`analyse` ensures) the
window median lies between the overlap's 1/3 and 2/3 quantiles, hence (Cantelli) within
sqrt(2) overlap standard deviations of the overlap mean, and the sums of squares about the
median are at most 3 times the variance. The rounding error of every cc is then below
~20 w eps (w the window length), and in practice ~1e-15. (Deviations from the median that
span more than ~1e150 within a window lose the smallest to underflow.)
"""

from __future__ import annotations

import math
import numbers
import zlib
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from hydromanip.errors import InputError
from hydromanip.studies.block_bootstrap import (
    RESAMPLES,
    Intervals,
    correlation_intervals,
    optimal_block_length,
)

#: The paper's Table 2: sign of the relation between each MPE measure and power consumption.
PAPER_TABLE2: dict[str, int] = dict(yoshikawa=+1, condition=-1, isotropy=+1, eccentricity=-1)

_FLAT_RTOL = 1e-13
_EPS = float(np.finfo(float).eps)
#: Bound on the rounding error of an FFT cross sum, in units of eps sqrt(w) ||u|| ||v|| (module
#: docstring), and the largest error of a cc the FFT may leave before a direct sum replaces it.
_FFT_ERROR = 256.0
_CC_TOL = 1e-10
_BLOCK = 1 << 18  # values per block of windows in the moments pass (bounds its memory)
_MOMENTS = ("mean", "variance", "skewness", "excess_kurtosis")


def _vector(x: object, name: str, finite: bool = True) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1 or a.size == 0:
        raise InputError(f"expected a non-empty 1-D array for {name}, got shape {a.shape}")
    bad = np.flatnonzero(~np.isfinite(a))
    if finite and bad.size:
        raise InputError(f"{name} has {bad.size} non-finite samples (first at index {bad[0]})")
    return a


def _pair(pe: object, pc: object, what: str = "", finite: bool = True) -> tuple[np.ndarray, ...]:
    a, b = np.asarray(pe, dtype=float), np.asarray(pc, dtype=float)
    if a.ndim != 1 or a.shape != b.shape or a.size == 0:
        raise InputError(f"{what}expected 1-D arrays of equal length, got {a.shape} and {b.shape}")
    return _vector(a, "pe", finite), _vector(b, "pc", finite)


def _check(n: int, window: int, step: int, max_lag: int = 0) -> None:
    for name, v, low in (("window", window, 1), ("step", step, 1), ("max_lag", max_lag, 0)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < low:
            raise InputError(f"{name} must be an integer >= {low}, got {v!r}")
    if window > n:
        raise InputError(f"window ({window} samples) is larger than the signal ({n} samples)")
    if max_lag >= window:
        raise InputError(f"max_lag ({max_lag}) must be smaller than the window ({window})")


def _number(name: str, v: object, zero_ok: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not 0 <= float(v) < math.inf:
        raise InputError(f"{name} must be a finite number >= 0, got {v!r}")
    if v == 0 and not zero_ok:
        raise InputError(f"{name} must be a finite number > 0, got {v!r}")
    return float(v)


def _flat(x: np.ndarray) -> np.ndarray:
    """True per row (last axis) where the values are equal up to rounding noise."""
    return np.ptp(x, axis=-1) <= _FLAT_RTOL * np.max(np.abs(x), axis=-1)


def _centred(x: np.ndarray) -> np.ndarray:
    """``x`` minus its median along the last axis, scaled by a power of 2 (exact) into [-1, 1]
    so that squares neither underflow nor overflow; a constant row gives 0."""
    d = x - np.median(x, axis=-1, keepdims=True)
    _, e = np.frexp(np.max(np.abs(d), axis=-1, keepdims=True))
    return np.ldexp(d, -e)


def _part_lags(x: np.ndarray, m: int, f: np.ufunc, first: bool) -> np.ndarray:
    """``f`` reduced over the part of each row of ``x`` (R, w) in the pairs of each lag -m..m.

    pe (``first``) keeps x[:w - tau] at lag tau >= 0 and x[|tau|:] at tau < 0, pc the reverse.
    The part all lags share is reduced once; the m values at each end, by which the parts
    differ, are accumulated from the shared part outward, so only a part's own values enter.
    """
    w = x.shape[1]
    head = f.accumulate(x[:, w - m - 1 :], axis=1)  # over x[:, :w - j], j = m..0, from x[w-m-1]
    tail = f.accumulate(x[:, m::-1], axis=1)  # over x[:, j:], j = m..0, from x[m]
    head = f(f.reduce(x[:, : w - m - 1], axis=1, keepdims=True), head) if w > m + 1 else head
    tail = f(f.reduce(x[:, m + 1 :], axis=1, keepdims=True), tail) if w > m + 1 else tail
    head, tail = head[:, ::-1], tail[:, ::-1]  # j = 0..m
    neg, pos = (tail, head) if first else (head, tail)
    return np.hstack([neg[:, :0:-1], pos])


def _flat_parts(x: np.ndarray, m: int, first: bool) -> np.ndarray:
    """:func:`_flat` of the part of each row in the pairs of each lag (see :func:`_part_lags`).

    Every part holds x[:, m:w - m]: where that varies by more than the flat tolerance of the
    whole row's max |x|, no part is flat (its range is no smaller, its max |x| no larger, and
    rounding is monotone), and only the other rows are reduced lag by lag."""
    w = x.shape[1]
    flat = np.zeros((len(x), 2 * m + 1), dtype=bool)
    rows = np.ones(len(x), dtype=bool)
    if w > 2 * m:
        shared = x[:, m : w - m]
        rows = ~(np.ptp(shared, axis=1) > _FLAT_RTOL * np.max(np.abs(x), axis=1))
    if rows.any():
        hi, lo = (_part_lags(x[rows], m, f, first) for f in (np.maximum, np.minimum))
        flat[rows] = hi - lo <= _FLAT_RTOL * np.maximum(np.abs(hi), np.abs(lo))
    return flat


def _fft_length(n: int) -> int:
    """The smallest 2^a 3^b 5^c >= n >= 1 (pocketfft is fastest on such lengths)."""
    best = 1 << (n - 1).bit_length()
    p5 = 1
    while p5 < best:
        p35 = p5
        while p35 < best:
            p = p35
            while p < n:
                p *= 2
            best, p35 = min(best, p), p35 * 3
        p5 *= 5
    return best


class _Side(NamedTuple):
    """One side (pe or pc) of the pairs of eq. 24 in a batch of windows (R, w), lags -m..m."""

    u: np.ndarray  # each window centred at its median and scaled (:func:`_centred`)
    spectrum: np.ndarray  # rfft of u zero-padded to the FFT length
    sums: np.ndarray  # (R, 2m + 1): sum of u over the part in the pairs of each lag
    squares: np.ndarray  # (R, 2m + 1): sum of u^2 over that part
    flat: np.ndarray  # (R, 2m + 1): that part of the window is flat (:func:`_flat`)
    norm: np.ndarray  # (R,): ||u||_2

    def take(self, rows: np.ndarray) -> _Side:
        """The same quantities for ``rows`` of the batch (read-only views of one row where
        ``rows`` repeat one: a block of columns against one power window)."""
        if rows.size and (rows == rows[0]).all():
            return _Side(*(np.broadcast_to(v[rows[0]], (rows.size, *v.shape[1:])) for v in self))
        return _Side(*(v[rows] for v in self))


def _side(x: np.ndarray, m: int, first: bool, n_fft: int) -> _Side:
    """The :class:`_Side` of windows ``x`` (R, w): pe (``first``) or pc."""
    u = _centred(x)
    sums, squares = _part_lags(u, m, np.add, first), _part_lags(u * u, m, np.add, first)
    spectrum = np.fft.rfft(u, n_fft)
    return _Side(u, spectrum, sums, squares, _flat_parts(x, m, first), np.linalg.norm(u, axis=1))


def _direct(u: np.ndarray, v: np.ndarray, tau: int) -> float:
    """sum_i u[i] v[i + tau] over the overlap of two windows of one length (dot product)."""
    return float(u[: u.size - tau] @ v[tau:]) if tau >= 0 else float(u[-tau:] @ v[: v.size + tau])


def _lagged_cc(a: _Side, b: _Side, m: int, n_fft: int) -> np.ndarray:
    """cc (R, 2m + 1) of each window of ``a`` (pe) against the same row of ``b`` (pc), lags -m..m.

    The cross sums sum_i u_a[i] u_b[i + tau] over each overlap are the circular
    cross-correlation of the zero-padded windows by FFT (``n_fft >= w + m``, so no product wraps
    around): O(w log w) per window for all lags. Their rounding error is at most
    ``_FFT_ERROR`` eps sqrt(w) ||u_a|| ||u_b|| (module docstring); where that bound over the
    product of the overlaps' deviations exceeds ``_CC_TOL`` (an overlap that varies far less
    than the rest of its window), the sum is recomputed as a direct dot product.
    """
    w = a.u.shape[1]
    n = w - np.abs(np.arange(-m, m + 1))
    r = np.fft.irfft(np.conj(a.spectrum) * b.spectrum, n_fft)
    cross = np.concatenate([r[:, n_fft - m :], r[:, : m + 1]], axis=1)
    va, vb = a.squares - a.sums**2 / n, b.squares - b.sums**2 / n
    den = np.sqrt(np.maximum(va, 0.0)) * np.sqrt(np.maximum(vb, 0.0))
    good = ~(a.flat | b.flat) & (den > 0)
    error = _FFT_ERROR * _EPS * math.sqrt(w) * (a.norm * b.norm)[:, np.newaxis]
    for row, k in zip(*np.nonzero(good & (error > _CC_TOL * den)), strict=True):
        cross[row, k] = _direct(a.u[row], b.u[row], k - m)
    cov = cross - a.sums * b.sums / n
    return np.clip(np.divide(cov, den, out=np.zeros_like(cov), where=good), -1.0, 1.0)


def _blocks(rows: int, width: int) -> list[slice]:
    """Blocks of rows of about _BLOCK values each (bounds the memory of the batched passes)."""
    size = max(1, _BLOCK // max(1, width))
    return [slice(i, min(rows, i + size)) for i in range(0, rows, size)]


def _lagged(a: np.ndarray, b: np.ndarray, max_lag: int) -> np.ndarray:
    """cc (R, 2 max_lag + 1) of each row of ``a`` (R, w) against the same row of ``b``, in
    blocks of rows."""
    cc = np.empty((len(a), 2 * max_lag + 1))
    n_fft = _fft_length(a.shape[1] + max_lag)
    for s in _blocks(len(a), 4 * n_fft):
        sa, sb = _side(a[s], max_lag, True, n_fft), _side(b[s], max_lag, False, n_fft)
        cc[s] = _lagged_cc(sa, sb, max_lag, n_fft)
    return cc


def lagged_correlation(pe: object, pc: object, max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """Cross-correlation coefficient of eq. 24 for integer lags -max_lag..max_lag.

    cc(tau) pairs pe_i with pc_{i+tau}: a positive lag means pc follows (lags behind) pe.
    Unlike the paper's 1/N over the full window, each cc(tau) uses only the overlapping pairs,
    with the means and standard deviations of those overlapping parts (the Pearson coefficient
    of the overlap), so a signal against a shifted copy of itself gives exactly 1 at the
    shift. A flat overlapping part gives cc = 0.

    Args:
        pe: Measure signal (PE), 1-D, finite.
        pc: Power signal (PC), same length.
        max_lag: Largest |lag| in samples, 0 <= max_lag < len(pe).

    Returns:
        ``(lags, cc)``, each of length 2 * max_lag + 1, cc in [-1, 1].

    Raises:
        InputError: Bad shapes, non-finite values or max_lag.
    """
    a, b = _pair(pe, pc)
    _check(a.size, a.size, 1, max_lag)
    return np.arange(-max_lag, max_lag + 1), _lagged(a[np.newaxis], b[np.newaxis], max_lag)[0]


@dataclass(frozen=True)
class WindowedCorrelation:
    """Eq. 24 over sliding windows (paper section 3.2).

    Attributes:
        starts: Start index of each window.
        lags: Integer lags in samples.
        cc: Coefficient per window and lag, shape (n_windows, n_lags).
        best_lag: Per window, the lag of max |cc| (ties go to the lag nearest 0).
        best_cc: Per window, the signed cc at ``best_lag``.
        lag: The single lag maximising the mean over windows of |cc|.
        mean_cc: Mean over windows of the signed cc at ``lag`` (the paper reports 0.882).
    """

    starts: np.ndarray
    lags: np.ndarray
    cc: np.ndarray
    best_lag: np.ndarray
    best_cc: np.ndarray
    lag: int
    mean_cc: float


def _summarise(starts: np.ndarray, lags: np.ndarray, cc: np.ndarray) -> WindowedCorrelation:
    order = np.argsort(np.abs(lags), kind="stable")  # ties go to the lag nearest 0
    mag = np.abs(cc[:, order])
    best = order[np.argmax(mag, axis=1)]
    k = int(order[np.argmax(mag.mean(axis=0))])
    best_cc, mean_cc = cc[np.arange(len(cc)), best], float(cc[:, k].mean())
    return WindowedCorrelation(starts, lags, cc, lags[best], best_cc, int(lags[k]), mean_cc)


def _views(x: np.ndarray, window: int, step: int) -> np.ndarray:
    """Windows along the last axis: shape (..., n_windows, window), no copy."""
    return sliding_window_view(x, window, axis=-1)[..., ::step, :]


def _clean(x: np.ndarray, window: int, step: int) -> np.ndarray:
    """Per row of ``x`` (last axis is time), True for the windows free of non-finite values."""
    bad = np.zeros((*x.shape[:-1], x.shape[-1] + 1), dtype=np.int64)
    np.cumsum(~np.isfinite(x), axis=-1, out=bad[..., 1:])
    starts = np.arange(0, x.shape[-1] - window + 1, step)
    return bad[..., starts + window] == bad[..., starts]


def windowed_cross_correlation(
    pe: object, pc: object, window: int, step: int, max_lag: int
) -> WindowedCorrelation:
    """Eq. 24 in windows of ``window`` samples every ``step`` samples (paper section 3.2).

    Within each window the lagged correlation of :func:`lagged_correlation` is computed, with
    pc taken from the same window (the overlap shrinks as |lag| grows).

    Raises:
        InputError: Bad shapes, non-finite values, window > len, max_lag >= window, step < 1.
    """
    a, b = _pair(pe, pc)
    _check(a.size, window, step, max_lag)
    cc = _lagged(_views(a, window, step), _views(b, window, step), max_lag)
    lags = np.arange(-max_lag, max_lag + 1)
    return _summarise(np.arange(0, a.size - window + 1, step), lags, cc)


@dataclass(frozen=True)
class Moments:
    """Population (biased) moments per window: the stationarity check of the paper's Table 5.

    The paper's Table 5 swaps the names of its 3rd and 4th moments (its "kurtosis (third
    moment)" formula is the skewness, its "skewness (fourth moment)" the excess kurtosis);
    the names here follow the formulas. Flat windows give variance, skewness and excess
    kurtosis 0 by the module's rule.

    Attributes:
        starts: Start index of each window.
        mean, variance: sigma_1 = mean(x), sigma_2 = mean(d^2) with d = x - sigma_1.
        skewness, excess_kurtosis: mean(d^3) / sigma_2^1.5, mean(d^4) / sigma_2^2 - 3.
    """

    starts: np.ndarray
    mean: np.ndarray
    variance: np.ndarray
    skewness: np.ndarray
    excess_kurtosis: np.ndarray


def _moments(w: np.ndarray) -> tuple[np.ndarray, ...]:
    mean = w.mean(axis=-1)
    d = w - mean[..., None]
    top = np.max(np.abs(d), axis=-1)
    ok = ~_flat(w) & (top > 0)
    top = np.where(ok, top, 1.0)
    u = d / top[..., None]  # in [-1, 1]: m2**2 cannot underflow for tiny signals
    u2 = u * u
    m2, m3, m4 = (np.where(ok, np.mean(v, axis=-1), 0.0) for v in (u2, u2 * u, u2 * u2))
    skew = np.divide(m3, m2**1.5, out=np.zeros_like(m3), where=ok)
    kurt = np.divide(m4, m2**2, out=np.full_like(m4, 3.0), where=ok) - 3.0
    return mean, m2 * top**2, skew, kurt


def windowed_moments(x: object, window: int, step: int) -> Moments:
    """Table 5 moments (population, biased) in windows of ``window`` every ``step`` samples.

    Raises:
        InputError: ``x`` not 1-D or not finite, window > len(x), step < 1.
    """
    a = _vector(x, "x")
    _check(a.size, window, step)
    return Moments(np.arange(0, a.size - window + 1, step), *_moments(_views(a, window, step)))


@dataclass(frozen=True)
class CorrelationRow:
    """One measure against total supply power; ``sign`` (Spearman) beside the paper's Table 2.

    Attributes:
        measure: Column name.
        pearson, spearman: Over the finite pairs; None for a flat or degenerate signal.
        pearson_ci95, spearman_ci95: Their 95 % circular block bootstrap intervals (low, high)
            (:mod:`hydromanip.studies.block_bootstrap`), None where the statistic is.
        block_length: The bootstrap's block length [samples] (the larger of r's and rho's).
        cc_mean, cc_lag, cc_lag_s: Eq. 24's mean cc at its best lag, that lag [samples] and
            [s]; None when no window is free of non-finite samples, or degenerate.
        cc_lag_at_edge: The best lag is +-max_lag, the end of the search (cc_mean is then set
            by where the search stops); None where there is no lag.
        sign: Sign of ``spearman`` (0 for None).
        paper_sign: Table 2's sign (MPE measures), else None.
        agrees: ``sign == paper_sign`` where the Spearman interval excludes 0; None where it
            does not ("undecided") or there is no paper sign or no statistic.
        n_excluded: Non-finite samples left out.
        degenerate: The measure is one value (0, inf or another constant, to rounding) at
            >= :data:`DEGENERATE_SHARE` of the samples: no statistic is computed.
        degenerate_fraction: The share of samples at its most common value.
        degenerate_value: That value (None for NaN).
    """

    measure: str
    pearson: float | None
    spearman: float | None
    pearson_ci95: tuple[float, float] | None
    spearman_ci95: tuple[float, float] | None
    block_length: int | None
    cc_mean: float | None
    cc_lag: int | None
    cc_lag_s: float | None
    cc_lag_at_edge: bool | None
    sign: int
    paper_sign: int | None
    agrees: bool | None
    n_excluded: int
    degenerate: bool
    degenerate_fraction: float
    degenerate_value: float | None

    def as_dict(self) -> dict:
        """The row as a plain dict (JSON-serialisable; intervals as [low, high])."""
        out = {f.name: getattr(self, f.name) for f in fields(self)}  # as asdict(), faster
        for k in ("pearson_ci95", "spearman_ci95"):
            out[k] = None if out[k] is None else list(out[k])
        return out


#: A measure at one value for at least this share of the samples (or placements) is degenerate.
DEGENERATE_SHARE = 0.95


def modal_share(x: object) -> tuple[float, float | None]:
    """(share of the samples at the most common value of ``x``, that value).

    Finite values within the flat tolerance (1e-13 max |x|) of the smallest of them count as
    one value (so 0 and round-off about it are one); +inf, -inf and NaN each count as one.
    The value reported is the middle one of its run (None for NaN).

    Raises:
        InputError: ``x`` not a non-empty 1-D array.
    """
    a = _vector(x, "x", finite=False)
    xs = np.sort(a[np.isfinite(a)])
    best, value = 0, None
    if xs.size:
        tol = _FLAT_RTOL * max(-float(xs[0]), float(xs[-1]))  # max |x|, of a sorted x
        best, i = _largest_run(xs, tol)
        value = float(xs[i + best // 2])
    for v in (math.inf, -math.inf):
        if (c := int(np.count_nonzero(a == v))) > best:
            best, value = c, v
    if (c := int(np.count_nonzero(np.isnan(a)))) > best:
        best, value = c, None
    return best / a.size, value


def _largest_run(xs: np.ndarray, tol: float) -> tuple[int, int]:
    """(count, first index) of the largest run of a sorted ``xs``: the most values from one
    onward that are <= it + ``tol`` (the first such value where several runs tie).

    Within a run of equal values the count falls from its first, so only the first values of
    the runs of equal values count; a first value's count is its run's length where the next
    distinct value exceeds it + tol, and only the others are searched."""
    first = np.flatnonzero(np.concatenate(([True], xs[1:] != xs[:-1])))
    after = np.append(first[1:], xs.size)
    counts = after - first
    near = np.flatnonzero(xs[after[:-1]] <= xs[first[:-1]] + tol)
    counts[near] = np.searchsorted(xs, xs[first[near]] + tol, side="right") - first[near]
    k = int(np.argmax(counts))
    return int(counts[k]), int(first[k])


def _sign(rho: float | None) -> int:
    """The sign of a correlation coefficient: 0 for None or within rounding (1e-12) of 0."""
    return 0 if rho is None or abs(rho) < 1e-12 else int(np.sign(rho))


def _paper_sign(name: str) -> int | None:
    prefix = next((p for p in ("mpe_nl_", "mpe_") if name.startswith(p)), None)
    return None if prefix is None else PAPER_TABLE2.get(name[len(prefix) :])


def _finite_pairs(x: object, y: object) -> tuple[np.ndarray, np.ndarray] | None:
    """The finite pairs of 1-D x and y, or None if there are fewer than 3 or x or y is flat
    there (a correlation of 2 points is always +-1)."""
    x, y = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
    ok = np.isfinite(x) & np.isfinite(y)
    if not ok.all():
        x, y = x[ok], y[ok]
    if x.size < 3 or _flat(x) or _flat(y):
        return None
    return x, y


def _pearson(x: np.ndarray, y: np.ndarray) -> float | None:
    r = float(np.corrcoef(x, y)[0, 1])
    return float(np.clip(r, -1.0, 1.0)) if math.isfinite(r) else None


def _mean_ranks(x: np.ndarray) -> np.ndarray:
    """Ranks 1..n of x, each run of equal values given the mean of its ranks (as
    ``scipy.stats.rankdata(x, "average")``, the tests' oracle)."""
    order = np.argsort(x, kind="stable")
    xs = x[order]
    new = np.concatenate(([True], xs[1:] != xs[:-1]))
    starts = np.flatnonzero(new)
    ends = np.append(starts[1:], x.size)
    ranks = np.empty(x.size)
    ranks[order] = ((starts + ends + 1) / 2.0)[np.cumsum(new) - 1]
    return ranks


def pearson(x: object, y: object) -> float | None:
    """Pearson's r of the finite pairs of 1-D x and y (docs/physics.md §11, P52), or None (see
    :func:`spearman`)."""
    pairs = _finite_pairs(x, y)
    return None if pairs is None else _pearson(*pairs)


def spearman(x: object, y: object) -> float | None:
    """Spearman's rank correlation of the finite pairs of 1-D x and y (docs/physics.md §11,
    P53): Pearson's r of their ranks, ties given their mean rank. None if fewer than 3 pairs
    are finite or x or y is flat over them.

    Computed with numpy rather than ``scipy.stats.spearmanr`` (the tests' oracle): importing
    scipy.stats costs ~0.7 s, a quarter of a default run, for two one-line statistics.
    """
    return _rank_correlation(x, y)


def _rank_correlation(x: object, y: object, y_ranks: np.ndarray | None = None) -> float | None:
    """:func:`spearman` of x and y; ``y_ranks``, the ranks of all of y, serve where every pair
    is finite (a table ranks its power signal once)."""
    pairs = _finite_pairs(x, y)
    if pairs is None:
        return None
    xs, ys = pairs
    ry = y_ranks if y_ranks is not None and ys.size == y_ranks.size else _mean_ranks(ys)
    return _pearson(_mean_ranks(xs), ry)


def _windowed_sums(
    x_all: np.ndarray, p: np.ndarray, keep: np.ndarray, window: int, step: int, max_lag: int
) -> np.ndarray:
    """Per column of ``x_all`` (C, n), the sums over its windows marked in ``keep`` (C,
    n_windows) of |cc| and of cc per lag of eq. 24 against ``p``: shape (2, C, 2 max_lag + 1).

    In blocks of windows, each column's window paired with the power's window of the same
    start (the power's side computed once per window)."""
    sums = np.zeros((2, len(x_all), 2 * max_lag + 1))
    xv, pv = _views(x_all, window, step), _views(p, window, step)
    n_fft = _fft_length(window + max_lag)
    for s in _blocks(keep.shape[1], 4 * n_fft * len(x_all)):
        col, win = np.nonzero(keep[:, s])
        power = _side(pv[s], max_lag, False, n_fft).take(win)
        cc = _lagged_cc(_side(xv[col, win + s.start], max_lag, True, n_fft), power, max_lag, n_fft)
        full = np.zeros((len(x_all), s.stop - s.start, sums.shape[2]))  # 0: a window skipped
        full[col, win] = cc
        sums += np.stack([np.abs(full).sum(axis=1), full.sum(axis=1)])
    return sums


def _statistics(
    name: str,
    x: np.ndarray,
    p: np.ndarray,
    p_ranks: np.ndarray,
    p_lengths: tuple[float, float] | None,
    seed: int,
    resamples: int,
) -> tuple[float | None, float | None, Intervals | None]:
    """(Pearson's r, Spearman's rho, their block bootstrap intervals) of the finite pairs of
    ``x`` and ``p``; Nones where they are too few or flat. ``p_lengths``: the block lengths of
    the whole power and of its ranks (None if it is flat). The bootstrap's seed is ``seed``
    and the name's CRC-32, so a column's interval does not depend on the other columns."""
    pairs = _finite_pairs(x, p)
    if pairs is None:
        return None, None, None
    xs, ps = pairs
    whole = ps.size == p.size
    rx, rp = _mean_ranks(xs), p_ranks if whole else _mean_ranks(ps)
    seq = np.random.SeedSequence([seed, zlib.crc32(name.encode())])
    intervals = correlation_intervals(
        xs, ps, rx, rp, seed=seq, resamples=resamples, y_lengths=p_lengths if whole else None
    )
    return _pearson(xs, ps), _pearson(rx, rp), intervals


def _block_lengths(p: np.ndarray, p_ranks: np.ndarray) -> tuple[float, float] | None:
    """:func:`optimal_block_length` of the standardised power and of its ranks; None for a
    flat or too short power (it then gets no correlation)."""
    if p.size < 3 or _flat(p) or not p.std() > 0:
        return None
    z, zr = ((v - v.mean()) / v.std() for v in (p, p_ranks))
    return optimal_block_length(z), optimal_block_length(zr)


def _decided(sign: int, paper: int | None, ci: tuple[float, float] | None) -> bool | None:
    """Whether ``sign`` agrees with ``paper`` where the interval ``ci`` excludes 0, else None."""
    if paper is None or ci is None or ci[0] <= 0.0 <= ci[1]:
        return None
    return sign == paper


def correlation_table(
    columns: Mapping[str, np.ndarray],
    power: np.ndarray,
    rate: float,
    window: int,
    step: int,
    max_lag: int,
    seed: int = 0,
    resamples: int = RESAMPLES,
) -> list[CorrelationRow]:
    """Pearson, Spearman (with block bootstrap intervals) and windowed eq. 24 of each column
    against the power (Table 2; docs/physics.md §11).

    Non-finite samples of a column (inf at singular samples) are excluded: Pearson and
    Spearman use the finite pairs, the windowed cc only the windows free of them. A degenerate
    column (:func:`modal_share` >= :data:`DEGENERATE_SHARE`) gets no statistic.
    """
    p, rate = _vector(power, "power"), _number("rate", rate)
    _check(p.size, window, step, max_lag)
    p_ranks = _mean_ranks(p)
    p_lengths = _block_lengths(p, p_ranks)
    rows = []
    for group in _groups(list(columns), p.size):
        x_all = np.empty((len(group), p.size))  # each column read into its row: no copy kept
        for row, name in zip(x_all, group, strict=True):
            row[:] = _pair(columns[name], p, f"column {name!r}: ", finite=False)[0]
        rows += _rows(
            group, x_all, p, p_ranks, p_lengths, rate, window, step, max_lag, seed, resamples
        )
    return rows


#: Bytes of columns taken at once by :func:`correlation_table` and the moments (a long run's
#: columns are read one group at a time: its memory does not grow with the number of columns).
GROUP_BYTES = 1 << 26


def _groups(names: list[str], n: int) -> list[list[str]]:
    """``names`` in groups of at most GROUP_BYTES of n-sample columns (at least one each)."""
    size = max(1, GROUP_BYTES // (8 * max(1, n)))
    return [names[i : i + size] for i in range(0, len(names), size)]


def _rows(
    names: list[str],
    x_all: np.ndarray,
    p: np.ndarray,
    p_ranks: np.ndarray,
    p_lengths: tuple[float, float] | None,
    rate: float,
    window: int,
    step: int,
    max_lag: int,
    seed: int,
    resamples: int,
) -> list[CorrelationRow]:
    """The :class:`CorrelationRow` of each row of ``x_all`` (len(names), n), the columns
    ``names`` (see :func:`correlation_table`)."""
    xs = dict(zip(names, x_all, strict=True))
    modal = [modal_share(x) for x in xs.values()]
    degenerate = np.array([share >= DEGENERATE_SHARE for share, _ in modal], dtype=bool)
    keep = _clean(x_all, window, step) & ~degenerate[:, np.newaxis]
    sums = _windowed_sums(x_all, p, keep, window, step, max_lag)
    lags = np.arange(-max_lag, max_lag + 1)
    order = np.argsort(np.abs(lags), kind="stable")  # ties go to the lag nearest 0
    rows = []
    for (name, x), n_win, (abs_sum, cc_sum), (share, value), degen in zip(
        xs.items(), keep.sum(axis=1), sums.transpose(1, 0, 2), modal, degenerate, strict=True
    ):
        r = rho = iv = None
        if not degen:
            r, rho, iv = _statistics(name, x, p, p_ranks, p_lengths, seed, resamples)
        cc_mean = lag = None
        if n_win:  # as _summarise: the lag of the largest mean |cc|, and the mean cc there
            k = int(order[np.argmax(abs_sum[order] / n_win)])
            cc_mean, lag = float(cc_sum[k] / n_win), int(lags[k])
        sign, paper = _sign(rho), _paper_sign(name)
        ci_r, ci_rho = (None, None) if iv is None else (iv.pearson, iv.spearman)
        rows.append(
            CorrelationRow(
                measure=name,
                pearson=r,
                spearman=rho,
                pearson_ci95=ci_r,
                spearman_ci95=ci_rho,
                block_length=None if iv is None else iv.block,
                cc_mean=cc_mean,
                cc_lag=lag,
                cc_lag_s=None if lag is None else lag / rate,
                cc_lag_at_edge=None if lag is None else bool(max_lag > 0 and abs(lag) == max_lag),
                sign=sign,
                paper_sign=paper,
                agrees=_decided(sign, paper, ci_rho),
                n_excluded=int(x.size - np.count_nonzero(np.isfinite(x))),
                degenerate=bool(degen),
                degenerate_fraction=share,
                degenerate_value=value,
            )
        )
    return rows


def _plain(v: object) -> object:
    """numpy scalars to Python, NaN and inf to None (JSON-safe)."""
    v = v.item() if isinstance(v, np.generic) else v
    return None if isinstance(v, float) and not math.isfinite(v) else v


def _ranges(signals: Mapping[str, np.ndarray], window: int, step: int) -> dict[str, dict]:
    """Per signal (all of one length), [min, max] over its finite windows of each moment."""
    x = np.array(list(signals.values())).reshape(len(signals), -1)
    keep = _clean(x, window, step)
    sig, win = np.nonzero(keep)
    xv = _views(x, window, step)
    stats = np.zeros((4, sig.size))
    for s in _blocks(sig.size, window):
        stats[:, s] = _moments(xv[sig[s], win[s]])
    out = {}
    for name, part in zip(
        signals, np.split(stats, np.cumsum(keep.sum(axis=1))[:-1], axis=1), strict=True
    ):
        out[name] = {
            k: [_plain(v.min()), _plain(v.max())] if v.size else [None, None]
            for k, v in zip(_MOMENTS, part, strict=True)
        }
    return out


def analyse(
    columns: Mapping[str, np.ndarray],
    power: np.ndarray,
    rate: float,
    window_s: float = 8.0,
    step_s: float = 4.0,
    max_lag_s: float = 2.0,
    seed: int = 0,
    resamples: int = RESAMPLES,
) -> dict:
    """Correlation table (eq. 24), Table 2 check and Table 5 moments as a JSON-safe dict.

    Seconds become samples; the window is clamped to the signal length and max_lag to a
    quarter of the window, so every lag is judged on at least three quarters of the window
    (a lag with a two-sample overlap would always score |cc| = 1). The defaults (8 s windows
    every 4 s, lags to 2 s) are two laps of the default circle and lags over a whole lap
    (docs/physics.md §11). Moments of "power" and each "mpe_*" column are summarised as
    [min, max] over the windows free of non-finite samples ([None, None] if there are none).
    ``seed`` and ``resamples`` are the block bootstrap's (:func:`correlation_table`).
    """
    p, rate = _vector(power, "power"), _number("rate", rate)
    window = min(max(1, round(_number("window_s", window_s) * rate)), p.size)
    step = max(1, round(_number("step_s", step_s) * rate))
    max_lag = min(round(_number("max_lag_s", max_lag_s, zero_ok=True) * rate), window // 4)
    rows = correlation_table(columns, p, rate, window, step, max_lag, seed, resamples)
    found = {r.measure: r for r in rows}
    table2 = []
    for m, paper in PAPER_TABLE2.items():
        entry: dict = {"measure": m, "paper_sign": paper}
        for kind, col in (("linear", f"mpe_{m}"), ("nonlinear", f"mpe_nl_{m}")):
            row = found.get(col)
            entry[f"found_sign_{kind}"] = None if row is None else row.sign
            entry[f"agrees_{kind}"] = None if row is None else row.agrees
        table2.append(entry)
    moments: dict[str, dict] = {}
    for group in _groups(["power", *(k for k in columns if k.startswith("mpe_"))], p.size):
        got = {n: _vector(p if n == "power" else columns[n], n, False) for n in group}
        moments |= _ranges(got, window, step)
    info = {"rate": rate, "window_s": window_s, "step_s": step_s, "max_lag_s": max_lag_s}
    info |= {"window": window, "step": step, "max_lag": max_lag, "n_samples": p.size}
    bootstrap = {
        "method": "circular block bootstrap, Politis-White block length, percentile intervals",
        "level": 0.95,
        "resamples": resamples,
        "seed": seed,
        "degenerate_share": DEGENERATE_SHARE,
    }
    return {
        "window": {k: _plain(v) for k, v in info.items()},
        "bootstrap": bootstrap,
        "correlations": [{k: _plain(v) for k, v in r.as_dict().items()} for r in rows],
        "table2": table2,
        "moments": moments,
    }


def _fmt(v: object) -> str:
    if v is None or isinstance(v, bool):
        return {None: "-", True: "yes", False: "no"}[v]
    return f"{v:+.3f}" if isinstance(v, float) else f"{v:+d}" if v else "0"


def _grid(rows: list[tuple[str, ...]]) -> list[str]:
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    cells = [
        [r[0].ljust(widths[0]), *(c.rjust(w) for c, w in zip(r[1:], widths[1:], strict=True))]
        for r in rows
    ]
    return ["  ".join(c).rstrip() for c in cells]


def _with_ci(v: float | None, ci: list | None) -> str:
    """``v [lo, hi]``, or "-"."""
    return "-" if v is None else _fmt(v) + ("" if ci is None else f" [{ci[0]:+.3f}, {ci[1]:+.3f}]")


def verdict(row: dict) -> str:
    """A correlation row's agreement with Table 2 in words: "yes", "no", "undecided" (the
    Spearman interval holds 0), "degenerate" or "-" (no paper sign, or no statistic)."""
    if row["paper_sign"] is None:
        return "-"
    if row["degenerate"]:
        return "degenerate"
    if row["agrees"] is None:
        return "-" if row["spearman"] is None else "undecided"
    return "yes" if row["agrees"] else "no"


def degenerate_note(row: dict, of: str = "samples") -> str:
    """E.g. "degenerate: 0 at 99.5 % of samples"."""
    v = row["degenerate_value"]
    value = "NaN" if v is None else f"{v:.4g}"
    return f"degenerate: {value} at {100 * row['degenerate_fraction']:.1f} % of {of}"


def _lag(row: dict) -> str:
    return _fmt(row["cc_lag_s"]) + (" (edge)" if row["cc_lag_at_edge"] else "")


def format_table(analysis: dict) -> str:
    """Plain-text table of :func:`analyse` output, then the paper's Table 2 beside the data.

    Intervals are 95 % circular block bootstrap intervals; "undecided": the Spearman interval
    holds 0; "(edge)": the best lag is the end of the lag search."""
    head: tuple[str, ...] = ("measure", "Pearson [95 % CI]", "Spearman [95 % CI]", "cc mean")
    head += ("lag [s]", "sign", "paper sign", "agrees")
    body: list[tuple[str, ...]] = []
    for r in analysis["correlations"]:
        if r["degenerate"]:
            body.append(
                (
                    r["measure"],
                    degenerate_note(r),
                    "",
                    "",
                    "",
                    "",
                    _fmt(r["paper_sign"]),
                    verdict(r),
                )
            )
            continue
        body.append(
            (
                r["measure"],
                _with_ci(r["pearson"], r["pearson_ci95"]),
                _with_ci(r["spearman"], r["spearman_ci95"]),
                _fmt(r["cc_mean"]),
                _lag(r),
                _fmt(r["sign"]),
                _fmt(r["paper_sign"]),
                verdict(r),
            )
        )
    rows = {r["measure"]: r for r in analysis["correlations"]}
    t2_head = ("Table 2 (MPE)", "paper", "found (lin)", "found (nl)", "agrees (lin)", "agrees (nl)")
    t2 = [
        (
            e["measure"],
            _fmt(e["paper_sign"]),
            _fmt(e["found_sign_linear"]),
            _fmt(e["found_sign_nonlinear"]),
            *(
                verdict(rows[c]) if c in rows else "-"
                for c in (f"mpe_{e['measure']}", f"mpe_nl_{e['measure']}")
            ),
        )
        for e in analysis["table2"]
    ]
    lines = [*_grid([head, *body]), "", *_grid([t2_head, *t2])]
    if any(r["cc_lag_at_edge"] for r in analysis["correlations"]):
        lines += [
            "",
            "(edge): the best lag is the end of the lag search; its cc mean is set by "
            "where the search stops (a longer max_lag_s, within a quarter of the window)",
        ]
    return "\n".join(lines) + "\n"
