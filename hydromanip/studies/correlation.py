"""Correlation of manipulability measures with power (paper section 3.2, eq. 24, Tables 2, 5).

Pure numpy. Rule for degenerate data: a part of a signal is "flat" when
max - min <= 1e-13 * max|x| (it differs only by rounding noise). A flat part gives cc = 0,
and a flat window gives variance, skewness and excess kurtosis 0 (the last two are 0/0
there); never NaN and never a warning.

Eq. 24 is computed for all lags at once (:func:`_lagged_fast`): per window, the cross sums
sum_i pe_i pc_{i+tau} by zero-padded FFT (or multiplied out for short windows), the sums and
sums of squares over each overlap from cumulative sums, all of the window centred and scaled
so the sums are well conditioned, and Pearson per lag from those sums. A first-order bound
of the rounding error is carried along; a cc whose bound exceeds 2e-13 (a spike or step
outside the overlap, a very short overlap) is recomputed after trimming the window
(:func:`_refine`) or directly, so every cc agrees with the direct per-lag Pearson of the
overlap to 1e-12. Windows of all columns are batched, in blocks of bounded memory.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, fields
from typing import NamedTuple

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from hydromanip.errors import InputError

#: The paper's Table 2: sign of the relation between each MPE measure and power consumption.
PAPER_TABLE2: dict[str, int] = dict(yoshikawa=+1, condition=-1, isotropy=+1, eccentricity=-1)

_FLAT_RTOL = 1e-13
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
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not v >= 0 or v == math.inf:
        raise InputError(f"{name} must be a finite number >= 0, got {v!r}")
    if v == 0 and not zero_ok:
        raise InputError(f"{name} must be a finite number > 0, got {v!r}")
    return float(v)


def _flat(x: np.ndarray) -> np.ndarray:
    """True per row (last axis) where the values are equal up to rounding noise."""
    return np.ptp(x, axis=-1) <= _FLAT_RTOL * np.max(np.abs(x), axis=-1)


def _centred(x: np.ndarray) -> np.ndarray:
    """``x`` minus its mean along the last axis, scaled by a power of 2 into [-1, 1].

    The mean is refined by a second pass (the rounding error of the first mean would
    otherwise act as an offset and cost (error / std)^2 relative accuracy for data with a
    large offset). The scaling is exact and keeps squares from underflowing; a constant
    row gives 0.
    """
    d = x - x.mean(axis=-1, keepdims=True)
    d -= d.mean(axis=-1, keepdims=True)
    _, e = np.frexp(np.max(np.abs(d), axis=-1, keepdims=True))
    return np.ldexp(d, -e)


def _pearson(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Eq. 24 at lag 0 along the last axis, with the means and stds of ``a`` and ``b``."""
    ac, bc = _centred(a), _centred(b)
    num = np.sum(ac * bc, axis=-1)
    den = np.sqrt(np.sum(ac * ac, axis=-1)) * np.sqrt(np.sum(bc * bc, axis=-1))
    ok = ~(_flat(a) | _flat(b)) & (den > 0)
    return np.clip(np.divide(num, den, out=np.zeros_like(num), where=ok), -1.0, 1.0)


_U = np.finfo(float).eps / 2  # unit roundoff
# Elementwise |error| of a length-N FFT correlation <= _FFT_ERR u log2(N) |a|_2 |b|_2: the worst
# seen is 0.8 (smooth, coherent rows); the textbook bound of the 2-norm is about 20, so even
# with it every accepted cc is within 4 * _FAST_TOL < 1e-12 of the direct value.
_FFT_ERR = 5.0
_DIRECT_MAX = 4096  # up to this many products per row, the cross sums are formed directly
_FAST_TOL = 2e-13  # where the error bound of the fast path exceeds this, cc is recomputed
_REFINE = 2  # passes of _refine before the direct computation
_BLOCK = 1 << 18  # values per block of rows in the batched passes


def _block(m: int) -> int:
    return max(1, math.isqrt(m))


def _cumsums(parts: list[np.ndarray]) -> list[np.ndarray]:
    """Cumulative sums along axis 1, with a leading 0, of arrays of one shape (rows, m).

    In blocks of about sqrt(m) terms (see :func:`_cumsum_error`), and along axis 0 of the
    transpose, which numpy vectorises (much faster for many short rows).
    """
    r, m = parts[0].shape
    b = _block(m)
    nb = -(-m // b)
    cols = len(parts) * r
    yt = np.zeros((nb * b, cols))
    for i, p in enumerate(parts):
        yt[:m, i * r : (i + 1) * r] = p.T
    inner = np.cumsum(yt.reshape(nb, b, cols), axis=1)
    off = np.zeros((nb, cols))
    np.cumsum(inner[:-1, -1], axis=0, out=off[1:])
    inner += off[:, None]
    out = np.zeros((m + 1, cols))
    out[1:] = inner.reshape(nb * b, cols)[:m]
    return [out[:, i * r : (i + 1) * r].T for i in range(len(parts))]


def _cumsum_error(m: int) -> np.ndarray:
    """Per partial sum of k = 0..m terms of :func:`_cumsums`: f, |error| <= f u sum|terms|.

    min(k, block + k // block + 1), where a plain cumsum has k.
    """
    k, b = np.arange(m + 1), _block(m)
    return np.minimum(k, b + k // b + 1)


class _Side(NamedTuple):
    """Per row and lag -m..m, the part of a row of pe or pc in the pairs (pe_i, pc_{i+tau}).

    ``flat``: the flat rule of the part (from its raw max and min, exactly as :func:`_flat`);
    ``s1``, ``s2``: the sums of the centred and scaled row ``u`` and of u^2 over the part;
    ``d1``, ``d2``: first-order bounds of their rounding errors in units of u (unit
    roundoff); ``t2``: the sum of u^2 over the whole row, shape (rows, 1).
    """

    u: np.ndarray
    flat: np.ndarray
    s1: np.ndarray
    s2: np.ndarray
    d1: np.ndarray
    d2: np.ndarray
    t2: np.ndarray


def _side(x: np.ndarray, m: int, first: bool) -> _Side:
    """:class:`_Side` of the rows of ``x``, pe if ``first`` else pc.

    pe drops its first |tau| samples for tau < 0 and its last tau for tau > 0, pc the reverse.
    """
    w = x.shape[1]
    u = _centred(x)

    def per_lag(start: np.ndarray, end: np.ndarray) -> np.ndarray:
        """Per lag from values of x[k:] (``start``) and of x[:w - k] (``end``), k = 0..m."""
        neg, pos = (start, end) if first else (end, start)
        return np.hstack([neg[:, :0:-1], pos])

    def kept(f: np.ufunc) -> np.ndarray:  # f over each part, exactly
        start = np.hstack([x[:, :m], f.reduce(x[:, m:], axis=1, keepdims=True)])
        end = np.hstack([f.reduce(x[:, : w - m], axis=1, keepdims=True), x[:, w - m :]])
        start = f.accumulate(start[:, ::-1], axis=1)[:, ::-1]
        return per_lag(start, f.accumulate(end, axis=1)[:, ::-1])

    hi, lo = kept(np.maximum), kept(np.minimum)
    flat = hi - lo <= _FLAT_RTOL * np.maximum(np.abs(hi), np.abs(lo))
    # Sums over each part from sums over that part only (so a large value outside it costs
    # no accuracy): the core x[m:] or x[:w - m] plus partial sums of the first or last m.
    u2 = u * u
    partial = _cumsums([v[:, :m][:, ::-1] for v in (u, u2)] + [v[:, w - m :] for v in (u, u2)])
    s1, s2 = (
        per_lag(
            v[:, m:].sum(axis=1, keepdims=True) + ps[:, ::-1],
            v[:, : w - m].sum(axis=1, keepdims=True) + pe[:, ::-1],
        )
        for v, ps, pe in zip((u, u2), partial[:2], partial[2:], strict=True)
    )
    # |error| <= c u sum|terms|: numpy's pairwise core sum (<= log2 w + 20), the blocked
    # cumsum (_cumsum_error) and the final addition; sum|u| <= sqrt(n s2) over n terms.
    c = math.log2(w) + 20.0 + float(_cumsum_error(m)[-1]) + 1.0
    n = w - np.abs(np.arange(-m, m + 1))
    return _Side(u, flat, s1, s2, c * np.sqrt(n * s2), c * s2, u2.sum(axis=1, keepdims=True))


def _cross(u: np.ndarray, v: np.ndarray, iv: np.ndarray, m: int) -> tuple[np.ndarray, float]:
    """sum_i u_i v_{i+tau} for tau = -m..m, rows u[r] and v[iv[r]], and its error factor c.

    |error| <= c u |u|_2 |v|_2. Short rows are multiplied out directly (c = row length, the
    bound of a plain dot product), longer ones by FFT (zero-padded, no wrap-around).
    """
    w = u.shape[1]
    if w * (2 * m + 1) <= _DIRECT_MAX:
        vp = np.pad(v[iv], ((0, 0), (m, m)))
        return np.einsum("ri,rki->rk", u, sliding_window_view(vp, w, axis=1)), float(w)
    # numpy's FFT (scipy.fft is the same pocketfft, but importing scipy costs ~0.25 s of a run);
    # a power of two >= w + m: no wrap-around, and at most twice the shortest padding
    n = 1 << (w + m - 1).bit_length()
    f = np.conj(np.fft.rfft(u, n, axis=1)) * np.fft.rfft(v, n, axis=1)[iv]
    c = np.fft.irfft(f, n, axis=1)
    return np.hstack([c[:, n - m :], c[:, : m + 1]]), _FFT_ERR * math.log2(n)


def _lagged_fast(
    a: np.ndarray, b: np.ndarray, ib: np.ndarray, m: int, depth: int = 0
) -> np.ndarray:
    """cc of the pairs of rows a[r], b[ib[r]] for lags -m..m, all lags at once.

    Pearson per lag from sums over the overlap: cross sums by FFT (:func:`_cross`), sums and
    sums of squares from cumulative sums, all of the centred and scaled rows so the sums are
    well conditioned. A first-order rounding error bound is carried along; every cc whose
    bound exceeds _FAST_TOL (an overlapping part much flatter than its window, or a short
    overlap) is recomputed by :func:`_refine`.
    """
    w = a.shape[1]
    tau = np.arange(-m, m + 1)
    n = w - np.abs(tau)
    pa, pb_rows = _side(a, m, True), _side(b, m, False)
    pb = pb_rows._replace(**{k: getattr(pb_rows, k)[ib] for k in _Side._fields[1:]})
    sa, sb = pa.s1, pb.s1
    sab, c_ab = _cross(pa.u, pb_rows.u, ib, m)
    cov = sab - sa * sb / n
    va, vb = pa.s2 - sa * sa / n, pb.s2 - sb * sb / n
    # Error bounds: d(s^2 / n) ~ 2 |s| ds / n, s^2 / n <= s2, and the final roundings.
    dva = _U * (pa.d2 + 2 * np.abs(sa) * pa.d1 / n + 2 * pa.s2)
    dvb = _U * (pb.d2 + 2 * np.abs(sb) * pb.d1 / n + 2 * pb.s2)
    dcov = c_ab * np.sqrt(pa.t2 * pb.t2) + (np.abs(sb) * pa.d1 + np.abs(sa) * pb.d1) / n
    dcov = _U * (dcov + 2 * (np.abs(sab) + np.abs(sa * sb) / n))
    flat = pa.flat | pb.flat
    good = ~flat & (va > 0) & (vb > 0)
    with np.errstate(divide="ignore", invalid="ignore"):
        den = np.sqrt(np.where(good, va * vb, 1.0))
        cc = np.where(good, cov / den, 0.0)
        bound = dcov / den + np.abs(cc) * (dva / va + dvb / vb) / 2 + 8 * _U
    cc = np.clip(cc, -1.0, 1.0)
    rows, lags = np.nonzero(~flat & ~(good & (bound <= _FAST_TOL)))
    if rows.size:
        cc[rows, lags] = _refine(a, b, ib, m, rows, tau[lags], depth)
    return cc


def _refine(
    a: np.ndarray,
    b: np.ndarray,
    ib: np.ndarray,
    m: int,
    rows: np.ndarray,
    tau: np.ndarray,
    depth: int,
) -> np.ndarray:
    """cc of the pairs a[rows[e]], b[ib[rows[e]]] at lags tau[e] the fast path could not vouch for.

    Typically a large value (a spike, a step) lies outside the overlap but inside the window,
    so the window's centring and scale do not suit the overlap. Per row and sign of the lag,
    the samples outside every such overlap (the first or last k, k the smallest |lag|) are
    set to the mean of the rest and the fast path is run again on the new rows; cc of lag 0
    and whatever is still in doubt after _REFINE passes are computed directly.
    """
    w, out = a.shape[1], np.empty(tau.size)
    idx = np.arange(w)
    for sign in (-1, 1):
        sel = np.flatnonzero(np.sign(tau) == sign) if depth < _REFINE else np.array([], int)
        if not sel.size:
            continue
        r, inv = np.unique(rows[sel], return_inverse=True)
        k = np.full(r.size, w)
        np.minimum.at(k, inv, np.abs(tau[sel]))
        # tau < 0 uses a[k:] and b[:w - k], tau > 0 a[:w - k] and b[k:]
        head, tail = idx < k[:, None], idx >= w - k[:, None]
        new = []
        for x, drop in ((a[r], head if sign < 0 else tail), (b[ib[r]], tail if sign < 0 else head)):
            fill = np.sum(np.where(drop, 0.0, x), axis=1, keepdims=True) / (w - k[:, None])
            new.append(np.where(drop, fill, x))
        cc = _lagged_fast(new[0], new[1], np.arange(r.size), m, depth + 1)
        out[sel] = cc[inv, tau[sel] + m]
    for t in np.unique(tau[np.sign(tau) == 0] if depth < _REFINE else tau):
        sel = np.flatnonzero(tau == t)
        i0, i1 = max(0, -t), w - max(0, t)  # pairs (a_i, b_{i+t}), i0 <= i < i1
        out[sel] = _pearson(a[rows[sel], i0:i1], b[ib[rows[sel]], i0 + t : i1 + t])
    return out


def _blocks(rows: int, width: int) -> list[slice]:
    """Blocks of rows of about _BLOCK values each (bounds the memory of the batched passes)."""
    size = max(1, _BLOCK // max(1, width))
    return [slice(i, min(rows, i + size)) for i in range(0, rows, size)]


def _lagged_blocks(
    a: np.ndarray, ia: tuple[np.ndarray, ...], b: np.ndarray, ib: np.ndarray, max_lag: int
) -> Iterator[tuple[slice, np.ndarray]]:
    """cc for lags -max_lag..max_lag of the pairs of windows a[ia][r], b[ib[r]], by blocks.

    ``a`` has shape (..., window), ``ia`` one index array per leading axis, ``b`` has shape
    (n_windows, window); views (e.g. from :func:`_views`) do, only blocks of rows are copied.
    Yields (rows, cc of those rows); each window of ``b`` is prepared once per block,
    however many rows pair with it.
    """
    w, n_lags = a.shape[-1], 2 * max_lag + 1
    for s in _blocks(len(ib), w + n_lags):
        ub, inv = np.unique(ib[s], return_inverse=True)
        yield s, _lagged_fast(a[tuple(i[s] for i in ia)], b[ub], inv, max_lag)


def _lagged(a: np.ndarray, b: np.ndarray, max_lag: int) -> tuple[np.ndarray, np.ndarray]:
    """cc per row of ``a``, ``b`` (last axis is time) for lags -max_lag..max_lag."""
    lags, w = np.arange(-max_lag, max_lag + 1), a.shape[-1]
    rows = np.arange(math.prod(a.shape[:-1]))
    cc = np.zeros((rows.size, lags.size))
    for s, block in _lagged_blocks(a.reshape(-1, w), (rows,), b.reshape(-1, w), rows, max_lag):
        cc[s] = block
    return lags, cc.reshape(*a.shape[:-1], lags.size)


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
    return _lagged(a, b, max_lag)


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
    lags, cc = _lagged(_views(a, window, step), _views(b, window, step), max_lag)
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
    """One measure against total pump power; ``sign`` (Spearman) beside the paper's Table 2.

    ``pearson`` and ``spearman`` are None for a flat signal, ``cc_*`` None when no window is
    free of non-finite samples; ``n_excluded`` counts the non-finite samples left out.
    """

    measure: str
    pearson: float | None
    spearman: float | None
    cc_mean: float | None
    cc_lag: int | None
    cc_lag_s: float | None
    sign: int
    paper_sign: int | None
    agrees: bool | None
    n_excluded: int = 0

    def as_dict(self) -> dict:
        """The row as a plain dict (JSON-serialisable)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}  # as asdict(), faster


def _paper_sign(name: str) -> int | None:
    prefix = next((p for p in ("mpe_nl_", "mpe_") if name.startswith(p)), None)
    return None if prefix is None else PAPER_TABLE2.get(name[len(prefix) :])


def _ranks(x: np.ndarray) -> np.ndarray:
    """1-based ranks, ties given their mean rank (as ``scipy.stats.rankdata``)."""
    order = np.argsort(x)  # any order within ties: they all get the same rank
    xs = x[order]
    new = np.concatenate([[True], xs[1:] != xs[:-1]])
    edge = np.append(np.flatnonzero(new), x.size)  # group g: sorted positions edge[g]..[g+1]-1
    group = np.cumsum(new) - 1
    ranks = np.empty(x.size)
    ranks[order] = 0.5 * (edge[group] + edge[group + 1] + 1)
    return ranks


def _r(xc: np.ndarray, yc: np.ndarray) -> float:
    """Pearson's r (as ``scipy.stats.pearsonr``) from :func:`_centred` finite, non-flat data."""
    return float(np.clip(xc @ yc / math.sqrt((xc @ xc) * (yc @ yc)), -1.0, 1.0))


def correlation_table(
    columns: Mapping[str, np.ndarray],
    power: np.ndarray,
    rate: float,
    window: int,
    step: int,
    max_lag: int,
) -> list[CorrelationRow]:
    """Pearson, Spearman and windowed eq. 24 of each column against pump power (Table 2).

    Non-finite samples of a column (inf at singular samples) are excluded: Pearson and
    Spearman use the finite pairs, the windowed cc only the windows free of them.
    """
    p, rate = _vector(power, "power"), _number("rate", rate)
    _check(p.size, window, step, max_lag)
    xs = {
        name: _pair(col, p, f"column {name!r}: ", finite=False)[0] for name, col in columns.items()
    }
    x_all = np.array(list(xs.values())).reshape(len(xs), p.size)
    finite, keep = np.isfinite(x_all), _clean(x_all, window, step)
    # Mean over each column's windows of |cc| and cc per lag, summed block by block (all
    # columns' windows batched; cc of all windows is never held at once).
    col, win = np.nonzero(keep)  # ordered by column
    lags = np.arange(-max_lag, max_lag + 1)
    sums = np.zeros((2, len(xs), lags.size))
    xv, pv = _views(x_all, window, step), _views(p, window, step)
    for s, cc in _lagged_blocks(xv, (col, win), pv, win, max_lag):
        c = col[s]
        first = np.flatnonzero(np.concatenate([[True], c[1:] != c[:-1]]))
        sums[0, c[first]] += np.add.reduceat(np.abs(cc), first, axis=0)
        sums[1, c[first]] += np.add.reduceat(cc, first, axis=0)
    n_kept = keep.sum(axis=1)
    order = np.argsort(np.abs(lags), kind="stable")  # ties go to the lag nearest 0
    p_all = _centred(p), _centred(_ranks(p))  # power and its ranks, for columns free of inf
    rows = []
    for (name, x), ok, n_win, (abs_sum, cc_sum) in zip(
        xs.items(), finite, n_kept, sums.transpose(1, 0, 2), strict=True
    ):
        xf, pf = (x, p) if ok.all() else (x[ok], p[ok])
        flat = xf.size < 2 or bool(_flat(xf) or _flat(pf))
        r = rho = None
        if not flat:
            pc, pr = p_all if xf is x else (_centred(pf), _centred(_ranks(pf)))
            r, rho = _r(_centred(xf), pc), _r(_centred(_ranks(xf)), pr)
        cc_mean = lag = None
        if n_win:  # as _summarise: the lag of the largest mean |cc|, and the mean cc there
            k = int(order[np.argmax(abs_sum[order] / n_win)])
            cc_mean, lag = float(cc_sum[k] / n_win), int(lags[k])
        sign = 0 if rho is None or abs(rho) < 1e-12 else int(np.sign(rho))
        paper = _paper_sign(name)
        agrees = None if paper is None or rho is None else sign == paper
        lag_s = None if lag is None else lag / rate
        n_bad = int(ok.size - np.count_nonzero(ok))
        rows.append(CorrelationRow(name, r, rho, cc_mean, lag, lag_s, sign, paper, agrees, n_bad))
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
    window_s: float = 2.0,
    step_s: float = 1.0,
    max_lag_s: float = 0.5,
) -> dict:
    """Correlation table (eq. 24), Table 2 check and Table 5 moments as a JSON-safe dict.

    Seconds become samples; the window is clamped to the signal length and max_lag to a
    quarter of the window, so every lag is judged on at least three quarters of the window
    (a lag with a two-sample overlap would always score |cc| = 1). Moments of "power" and each
    "mpe_*" column are summarised as [min, max] over the windows free of non-finite samples
    ([None, None] if there are none).
    """
    p, rate = _vector(power, "power"), _number("rate", rate)
    window = min(max(1, round(_number("window_s", window_s) * rate)), p.size)
    step = max(1, round(_number("step_s", step_s) * rate))
    max_lag = min(round(_number("max_lag_s", max_lag_s, zero_ok=True) * rate), window // 4)
    rows = correlation_table(columns, p, rate, window, step, max_lag)
    found = {r.measure: r for r in rows}
    table2 = []
    for m, paper in PAPER_TABLE2.items():
        entry: dict = {"measure": m, "paper_sign": paper}
        for kind, col in (("linear", f"mpe_{m}"), ("nonlinear", f"mpe_nl_{m}")):
            row = found.get(col)
            entry[f"found_sign_{kind}"] = None if row is None else row.sign
            entry[f"agrees_{kind}"] = None if row is None else row.agrees
        table2.append(entry)
    signals = {"power": p} | {k: v for k, v in columns.items() if k.startswith("mpe_")}
    moments = _ranges({name: _vector(v, name, False) for name, v in signals.items()}, window, step)
    info = {"rate": rate, "window_s": window_s, "step_s": step_s, "max_lag_s": max_lag_s}
    info |= {"window": window, "step": step, "max_lag": max_lag, "n_samples": p.size}
    return {
        "window": {k: _plain(v) for k, v in info.items()},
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


def format_table(analysis: dict) -> str:
    """Plain-text table of :func:`analyse` output, then the paper's Table 2 beside the data."""
    keys = ("pearson", "spearman", "cc_mean", "cc_lag_s", "sign", "paper_sign", "agrees")
    head = ("measure", "Pearson", "Spearman", "cc mean", "lag [s]", "sign", "paper sign", "agrees")
    body = [(r["measure"], *(_fmt(r[k]) for k in keys)) for r in analysis["correlations"]]
    t2_head = ("Table 2 (MPE)", "paper", "found (lin)", "found (nl)", "agrees (lin)", "agrees (nl)")
    t2_keys = ("paper_sign", "found_sign_linear", "found_sign_nonlinear")
    t2_keys += ("agrees_linear", "agrees_nonlinear")
    t2 = [(r["measure"], *(_fmt(r[k]) for k in t2_keys)) for r in analysis["table2"]]
    return "\n".join([*_grid([head, *body]), "", *_grid([t2_head, *t2])]) + "\n"


def spearman(x, y) -> float | None:
    """Spearman's rank correlation of ``x`` and ``y`` (scipy.stats.spearmanr) over their finite
    pairs; None with fewer than 3 pairs or where either is constant (no ranks to compare)."""
    import scipy.stats

    x, y = np.asarray(x, float), np.asarray(y, float)
    ok = np.isfinite(x) & np.isfinite(y)
    x, y = x[ok], y[ok]
    if x.size < 3 or np.ptp(x) == 0 or np.ptp(y) == 0:
        return None
    return float(np.clip(scipy.stats.spearmanr(x, y).statistic, -1.0, 1.0))
