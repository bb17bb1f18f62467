"""Tests of hydromanip.studies.correlation: eq. 24 cross-correlation, Table 5 moments, Table 2
check."""

from __future__ import annotations

import json
import math
import warnings
from fractions import Fraction

import numpy as np
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.lib.stride_tricks import sliding_window_view

from hydromanip.errors import InputError
from hydromanip.studies.correlation import (
    PAPER_TABLE2,
    CorrelationRow,
    Moments,
    WindowedCorrelation,
    analyse,
    correlation_table,
    format_table,
    lagged_correlation,
    modal_share,
    spearman,
    windowed_cross_correlation,
    windowed_moments,
)

RATE = 500.0  # Hz, the paper's sampling rate


def _power(n: int = 4000, seed: int = 1) -> np.ndarray:
    """A positive, pump-power-like signal: slow oscillation plus noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    return 300.0 + 80.0 * np.sin(2 * np.pi * t / 4.0) + 5.0 * rng.standard_normal(n)


def _eq24_loop(pe: list[float], pc: list[float], tau: int) -> float:
    """Eq. 24 over the overlapping pairs (pe_i, pc_{i+tau}), written out with plain loops."""
    pairs = [(pe[i], pc[i + tau]) for i in range(len(pe)) if 0 <= i + tau < len(pc)]
    n = len(pairs)
    m_e = sum(e for e, _ in pairs) / n
    m_c = sum(c for _, c in pairs) / n
    s_e = math.sqrt(sum((e - m_e) ** 2 for e, _ in pairs) / n)
    s_c = math.sqrt(sum((c - m_c) ** 2 for _, c in pairs) / n)
    return sum((e - m_e) * (c - m_c) for e, c in pairs) / n / (s_e * s_c)


def _direct_flat(x: np.ndarray) -> np.ndarray:
    """The module's documented flat rule: max - min <= 1e-13 * max|x|, per row."""
    return np.ptp(x, axis=-1) <= 1e-13 * np.max(np.abs(x), axis=-1)


def _direct_pearson(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Eq. 24 at lag 0 along the last axis, computed directly (the previous module code).

    Two refinements over that code, both about its own rounding error: the mean is refined
    by a second pass (with one pass, its rounding error acts as an offset of the centred
    data and costs (error / std)^2 relative accuracy: 3e-8 for 1e9 + 1e-3 noise), and the
    centred data are scaled to max 1 (so squares of values below 1e-154 do not underflow).
    """

    def centred(x: np.ndarray) -> np.ndarray:
        d = x - x.mean(axis=-1, keepdims=True)
        d = d - d.mean(axis=-1, keepdims=True)
        scale = np.max(np.abs(d), axis=-1, keepdims=True)
        return d / np.where(scale > 0, scale, 1.0)

    ac, bc = centred(a), centred(b)
    num = np.sum(ac * bc, axis=-1)
    den = np.sqrt(np.sum(ac * ac, axis=-1) * np.sum(bc * bc, axis=-1))
    ok = ~(_direct_flat(a) | _direct_flat(b)) & (den > 0)
    return np.clip(np.divide(num, den, out=np.zeros_like(num), where=ok), -1.0, 1.0)


def _direct_lagged(pe: np.ndarray, pc: np.ndarray, max_lag: int) -> np.ndarray:
    """The test oracle: cc[..., k] at lag k - max_lag, one direct Pearson pass per lag."""
    lags, n = np.arange(-max_lag, max_lag + 1), pe.shape[-1]
    cc = np.empty((*pe.shape[:-1], lags.size))
    for k, tau in enumerate(lags):
        i0, i1 = max(0, -tau), n - max(0, tau)  # pairs (pe_i, pc_{i+tau}), i0 <= i < i1
        cc[..., k] = _direct_pearson(pe[..., i0:i1], pc[..., i0 + tau : i1 + tau])
    return cc


def _direct_windowed(pe, pc, window: int, step: int, max_lag: int) -> np.ndarray:
    pe, pc = np.asarray(pe, dtype=float), np.asarray(pc, dtype=float)
    views = [sliding_window_view(x, window)[::step] for x in (pe, pc)]
    return _direct_lagged(*views, max_lag)


def _eq24_exact(pe: np.ndarray, pc: np.ndarray, tau: int) -> float:
    """Eq. 24 over the overlapping pairs in exact rational arithmetic (one rounding at the end)."""
    pairs = [
        (Fraction(pe[i]), Fraction(pc[i + tau])) for i in range(len(pe)) if 0 <= i + tau < len(pc)
    ]
    n = len(pairs)
    m_e, m_c = sum(e for e, _ in pairs) / n, sum(c for _, c in pairs) / n
    s_ec = sum((e - m_e) * (c - m_c) for e, c in pairs)
    s_ee = sum((e - m_e) ** 2 for e, _ in pairs)
    s_cc = sum((c - m_c) ** 2 for _, c in pairs)
    return math.copysign(math.sqrt(s_ec**2 / (s_ee * s_cc)), s_ec)


def _is_plain_json(obj: object) -> bool:
    """True if obj holds only dict/list/str/int/float/bool/None (no numpy types, no NaN)."""
    if isinstance(obj, dict):
        return all(isinstance(k, str) and _is_plain_json(v) for k, v in obj.items())
    if isinstance(obj, list):
        return all(_is_plain_json(v) for v in obj)
    if isinstance(obj, float):
        return type(obj) is float and math.isfinite(obj)
    return obj is None or type(obj) in (str, int, bool)


# --- lagged_correlation -----------------------------------------------------------------


@pytest.mark.parametrize("shift", [-17, -3, -1, 0, 1, 5, 20])
def test_shifted_copy_gives_cc_one_exactly_at_the_shift(shift: int) -> None:
    rng = np.random.default_rng(100 + shift)
    z = rng.standard_normal(700)
    n, o = 500, 60
    pe = z[o : o + n]
    pc = z[o - shift : o - shift + n]  # pc_{i+shift} = pe_i: pc lags pe by `shift` samples
    lags, cc = lagged_correlation(pe, pc, max_lag=25)
    assert lags.tolist() == list(range(-25, 26))
    # Identical overlapping parts: only rounding separates cc from 1.
    assert cc[lags == shift][0] == pytest.approx(1.0, abs=1e-12)
    # White noise at a wrong lag: |cc| ~ 1/sqrt(500) ~ 0.045, so 0.5 is a very safe margin.
    assert np.all(cc[lags != shift] < 0.5)


def test_lag_zero_equals_numpy_corrcoef() -> None:
    rng = np.random.default_rng(7)
    pe = rng.standard_normal(300)
    pc = 0.6 * pe + rng.standard_normal(300)
    lags, cc = lagged_correlation(pe, pc, max_lag=4)
    # Two algebraically equal formulas; differences are rounding only (~1e-16).
    assert cc[lags == 0][0] == pytest.approx(np.corrcoef(pe, pc)[0, 1], abs=1e-12)


def test_lagged_correlation_matches_direct_loop_of_eq24() -> None:
    rng = np.random.default_rng(8)
    pe = rng.standard_normal(30)
    pc = np.roll(pe, 2) + 0.3 * rng.standard_normal(30)  # any pair will do here
    lags, cc = lagged_correlation(pe, pc, max_lag=6)
    for tau in (-6, -3, -1, 0, 2, 5):
        expected = _eq24_loop(pe.tolist(), pc.tolist(), tau)
        # Same sums in a different order: rounding only.
        assert cc[lags == tau][0] == pytest.approx(expected, abs=1e-12)


# --- windowed_cross_correlation -----------------------------------------------------------


@pytest.mark.parametrize("delay", [-40, 0, 25])
def test_windowed_finds_the_phase_shift_of_a_sine(delay: int) -> None:
    t = np.arange(3000) / RATE
    pe = np.sin(2 * np.pi * 1.0 * t)  # 1 Hz: 500 samples a period
    pc = np.sin(2 * np.pi * 1.0 * (t - delay / RATE))  # pc delayed by `delay` samples
    res = windowed_cross_correlation(pe, pc, window=1000, step=250, max_lag=100)
    assert isinstance(res, WindowedCorrelation)
    assert res.starts.tolist() == list(range(0, 2001, 250))
    assert res.cc.shape == (len(res.starts), 201)
    assert res.lag == delay
    assert np.all(res.best_lag == delay)
    # The sine and its delayed copy agree on the overlap up to rounding of sin (~1e-15).
    assert res.mean_cc == pytest.approx(1.0, abs=1e-9)
    np.testing.assert_allclose(res.best_cc, 1.0, atol=1e-9)  # same reason


def test_mean_cc_of_a_signal_against_its_negative_is_minus_one() -> None:
    x = np.random.default_rng(3).standard_normal(2000)
    res = windowed_cross_correlation(x, -x, window=400, step=200, max_lag=30)
    assert res.lag == 0
    assert res.mean_cc == pytest.approx(-1.0, abs=1e-12)  # exact negation: rounding only
    np.testing.assert_allclose(res.best_cc, -1.0, atol=1e-12)  # same reason


# --- all lags at once against the direct computation, lag by lag ---------------------------


def _tolerance(pe, pc, window: int, step: int, max_lag: int) -> np.ndarray:
    """Bound of the rounding error of each windowed cc, derived from how it is computed.

    The module sums over each overlap the window's values about its median (cumulative sums
    of at most w = ``window`` terms, each within ~w eps of the sum of the magnitudes of its
    terms). By Cauchy-Schwarz the covariance and both variances are then off by ~2 w eps times
    the sums of squares about the median, which relative to the variances is the cancellation
    factor kappa = sum (x - median)^2 / sum (x - mean)^2 of each overlapping part; so
    |error| <= 2 w eps (kappa_pe + kappa_pc), plus the oracle's own (kappa = 1: it centres at
    the mean). Flat parts give 0 in both: tolerance 0.

    The cross sums come from an FFT, whose error bound (Higham, Accuracy and Stability of
    Numerical Algorithms, 2nd ed., Thm. 24.2, for the forward and inverse transforms and the
    product of spectra) is at most 256 eps sqrt(w) ||u_pe|| ||u_pc|| with u the whole window
    about its median; over the overlaps' deviations that is the FFT's term, which the module
    keeps only up to 1e-10 (above, it sums that lag directly, and the first term holds).
    """
    eps = np.finfo(float).eps
    views = [sliding_window_view(np.asarray(x, dtype=float), window)[::step] for x in (pe, pc)]
    medians = [np.median(v, axis=1, keepdims=True) for v in views]
    norms = [np.linalg.norm(v - m, axis=1) for v, m in zip(views, medians, strict=True)]
    lags = np.arange(-max_lag, max_lag + 1)
    tol = np.empty((len(views[0]), lags.size))
    for k, tau in enumerate(lags):
        i0, i1 = max(0, -tau), window - max(0, tau)  # pairs (pe_i, pc_{i+tau}), i0 <= i < i1
        kappa, flat = 2.0, np.zeros(len(views[0]), dtype=bool)
        deviation = np.ones(len(views[0]))
        for v, med, j0 in zip(views, medians, (i0, i0 + tau), strict=True):
            part = v[:, j0 : j0 + i1 - i0]
            flat |= _direct_flat(part)
            deviation = deviation * np.sqrt(
                np.sum((part - part.mean(axis=1, keepdims=True)) ** 2, axis=1)
            )
            scale = np.max(np.abs(part - med), axis=1, keepdims=True)  # kappa does not
            part, med = (
                part / np.where(scale > 0, scale, 1.0),
                med / np.where(scale > 0, scale, 1.0),
            )
            spread = np.sum((part - part.mean(axis=1, keepdims=True)) ** 2, axis=1)
            about_median = np.sum((part - med) ** 2, axis=1)
            kappa = kappa + about_median / np.where(flat | (spread == 0), 1.0, spread)
        with np.errstate(divide="ignore", invalid="ignore"):
            fft = 256 * eps * np.sqrt(window) * norms[0] * norms[1] / deviation
        fft = np.minimum(np.nan_to_num(fft, nan=np.inf), 1e-10)
        tol[:, k] = np.where(flat, 0.0, 2 * window * eps * kappa + fft)
    return tol


def _assert_windowed_matches(pe, pc, window: int, step: int, max_lag: int) -> None:
    expected = _direct_windowed(pe, pc, window, step, max_lag)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the module promises never to warn
        res = windowed_cross_correlation(pe, pc, window, step, max_lag)
    assert res.cc.shape == expected.shape
    err = np.abs(res.cc - expected)
    tol = _tolerance(pe, pc, window, step, max_lag)
    assert (err <= tol).all(), f"error {err.max():.2g}, worst ratio {np.max(err / tol):.2g}"


@pytest.mark.parametrize(
    ("n", "window", "step", "max_lag"),
    [(4000, 1000, 500, 250), (900, 200, 37, 199), (300, 30, 7, 29), (40, 5, 1, 4), (9, 1, 2, 0)],
)
def test_all_lags_match_direct_on_random_data(n, window, step, max_lag) -> None:
    rng = np.random.default_rng(n + window)
    pe = rng.standard_normal(n)
    pc = 0.5 * np.roll(pe, 3) + rng.standard_normal(n)
    _assert_windowed_matches(pe, pc, window, step, max_lag)
    if 4 * max_lag <= window:  # the overlaps analyse() uses: kappa <= 3, so 1e-12 holds
        expected = _direct_windowed(pe, pc, window, step, max_lag)
        res = windowed_cross_correlation(pe, pc, window, step, max_lag)
        np.testing.assert_allclose(res.cc, expected, rtol=0, atol=1e-12)


def test_all_lags_match_direct_on_near_constant_data() -> None:
    rng = np.random.default_rng(21)
    z = rng.standard_normal(1500)
    pe = 2.5 + 1e-11 * z  # max - min ~ 1e-10 > 1e-13 * 2.5: not flat by the module's rule
    pc = -7.0 + 1e-11 * (np.roll(z, 5) + 0.2 * rng.standard_normal(1500))
    _assert_windowed_matches(pe, pc, 500, 250, 120)
    _assert_windowed_matches(pe, _power(1500), 500, 250, 120)


def test_all_lags_match_direct_and_exact_arithmetic_on_a_large_offset() -> None:
    rng = np.random.default_rng(22)
    z = rng.standard_normal(1200)
    pe = 1e9 + 1e-3 * z  # relative spread 1e-12: well above the flat threshold of 1e-13
    pc = 1e9 + 1e-3 * (np.roll(z, -4) + 0.5 * rng.standard_normal(1200))
    _assert_windowed_matches(pe, pc, 400, 200, 100)
    lags, cc = lagged_correlation(pe[:300], pc[:300], max_lag=60)
    for tau in (-60, -4, 0, 17, 60):
        # Exact rationals, rounded once; overlaps >= 4/5 of the window (kappa <= 3): the bound
        # of _tolerance is 2 * 300 * eps * 8 ~ 1e-12.
        assert cc[lags == tau][0] == pytest.approx(_eq24_exact(pe[:300], pc[:300], tau), abs=1e-12)


def test_all_lags_match_direct_on_long_windows() -> None:
    rng = np.random.default_rng(23)
    t = np.arange(12000) / RATE
    pe = np.sin(2 * np.pi * t / 7.0) + 0.1 * rng.standard_normal(t.size)
    pc = np.cos(2 * np.pi * t / 7.0) + 0.1 * rng.standard_normal(t.size)
    _assert_windowed_matches(pe, pc, 4000, 4000, 1500)
    _assert_windowed_matches(pe[:4000], pc[:4000], 4000, 1, 3999)  # every lag there is


def test_spikes_and_steps_outside_the_overlap_match_direct() -> None:
    """A spike or step inside the window but outside the overlap moves the window's mean far
    from the overlap's, but not its median: the sums about the median stay well conditioned."""
    rng = np.random.default_rng(24)
    n = 3000
    pe = 1.0 + 1e-3 * rng.standard_normal(n)
    pe[[5, 1010, 1995, 2990]] = 1e4  # spikes near window edges: outside many overlaps
    step = np.r_[np.zeros(100), np.ones(n - 100)] + 1e-9 * rng.standard_normal(n)
    for a, b in ((pe, _power(n)), (step, _power(n)), (_power(n), step[::-1])):
        _assert_windowed_matches(a, b, 1000, 500, 250)
        expected = _direct_windowed(a, b, 1000, 500, 250)
        res = windowed_cross_correlation(a, b, 1000, 500, 250)
        np.testing.assert_allclose(res.cc, expected, rtol=0, atol=1e-12)  # kappa <= 3 here


@settings(max_examples=300, deadline=None)
@given(data=st.data())
def test_all_lags_match_direct_on_any_signal(data: st.DataObject) -> None:
    n = data.draw(st.integers(1, 90), label="n")
    # magnitudes within 1e106 of each other: no square of a deviation underflows (the module's
    # documented range)
    magnitudes = st.floats(1e-100, 1e6)
    elements = st.one_of(st.just(0.0), magnitudes, magnitudes.map(lambda x: -x))
    pe = data.draw(hnp.arrays(np.float64, n, elements=elements), label="pe")
    pc = data.draw(hnp.arrays(np.float64, n, elements=elements), label="pc")
    offset = data.draw(st.sampled_from([0.0, 1.0, -3e3, 1e9]), label="offset")
    window = data.draw(st.integers(1, n), label="window")
    step = data.draw(st.integers(1, 9), label="step")
    max_lag = data.draw(st.integers(0, window - 1), label="max_lag")
    _assert_windowed_matches(pe + offset, pc, window, step, max_lag)


@settings(max_examples=100, deadline=None)
@given(data=st.data())
def test_all_lags_match_direct_on_random_walks(data: st.DataObject) -> None:
    """Smooth, drifting signals: the window mean is far from most overlaps' means."""
    n = data.draw(st.integers(20, 600), label="n")
    seed = data.draw(st.integers(0, 2**32 - 1), label="seed")
    rng = np.random.default_rng(seed)
    pe = np.cumsum(rng.standard_normal(n)) * data.draw(st.sampled_from([1e-8, 1.0, 1e8]))
    pc = np.cumsum(rng.standard_normal(n)) + data.draw(st.sampled_from([0.0, 1e6]))
    window = data.draw(st.integers(2, n), label="window")
    max_lag = data.draw(st.integers(0, window - 1), label="max_lag")
    _assert_windowed_matches(pe, pc, window, max(1, window // 3), max_lag)


def test_lagged_correlation_matches_the_oracle_and_exact_arithmetic() -> None:
    rng = np.random.default_rng(25)
    pe = rng.standard_normal(120)
    pc = np.roll(pe, 2) + 0.3 * rng.standard_normal(120)
    lags, cc = lagged_correlation(pe, pc, max_lag=100)
    tol = _tolerance(pe, pc, 120, 1, 100)[0]  # one window: the whole signal
    assert (np.abs(cc - _direct_lagged(pe, pc, 100)) <= tol).all()
    for tau in (-100, -30, 0, 2, 99):
        exact = _eq24_exact(pe, pc, tau)
        assert cc[lags == tau][0] == pytest.approx(exact, abs=tol[lags == tau][0])


# --- windowed_moments ---------------------------------------------------------------------


def _scipy_moments(w: np.ndarray) -> tuple[float, float, float, float]:
    return (
        np.mean(w),
        np.var(w),
        scipy.stats.skew(w, bias=True),
        scipy.stats.kurtosis(w, fisher=True, bias=True),
    )


def _assert_moments_match(x: np.ndarray, window: int, step: int, res: Moments) -> None:
    for k, s in enumerate(res.starts):
        w = x[s : s + window]
        scale = max(1.0, float(np.max(np.abs(w))))
        if np.std(w) < 1e-3 * scale:
            continue  # near-flat: moments are ill-conditioned (scipy itself gives NaN)
        got = (res.mean[k], res.variance[k], res.skewness[k], res.excess_kurtosis[k])
        # 1e-10 relative. The mean, skewness and excess kurtosis can be ~0 (symmetric data),
        # where a relative test is meaningless: absolute floors of 1e-12 * scale for the mean
        # (summation rounding ~ n * eps * scale) and 1e-10 for the dimensionless moments
        # (rounding of x - mean is < eps * scale / std <= 2e-13 relative here).
        floors = (1e-12 * scale, 0.0, 1e-10, 1e-10)
        for g, e, floor in zip(got, _scipy_moments(w), floors, strict=True):
            assert g == pytest.approx(e, rel=1e-10, abs=floor)


def test_windowed_moments_match_scipy_on_seeded_data() -> None:
    rng = np.random.default_rng(11)
    x = rng.gamma(2.0, 3.0, size=1500)  # skewed, so skewness and kurtosis are far from 0
    res = windowed_moments(x, window=200, step=37)
    assert res.starts.tolist() == list(range(0, 1301, 37))
    _assert_moments_match(x, 200, 37, res)


@settings(max_examples=200, deadline=None)
@given(data=st.data())
def test_windowed_moments_match_scipy_on_any_data(data: st.DataObject) -> None:
    n = data.draw(st.integers(2, 60))
    x = data.draw(hnp.arrays(np.float64, n, elements=st.floats(-1e3, 1e3, allow_subnormal=False)))
    window = data.draw(st.integers(1, n))
    step = data.draw(st.integers(1, 7))
    res = windowed_moments(x, window, step)
    for a in (res.mean, res.variance, res.skewness, res.excess_kurtosis):
        assert a.shape == res.starts.shape and np.all(np.isfinite(a))
    _assert_moments_match(x, window, step, res)


# --- constant signals ---------------------------------------------------------------------


def test_constant_signals_give_no_nan_and_no_warning() -> None:
    rng = np.random.default_rng(5)
    noise = rng.standard_normal(600)
    flat = np.full(600, 0.1)  # 0.1 is not exact in binary: np.mean may differ by an ulp
    half = np.r_[np.full(300, 2.5), noise[:300]]  # flat first half, random second half
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = windowed_moments(half, window=100, step=50)
        _, cc = lagged_correlation(flat, noise, max_lag=10)
        res = windowed_cross_correlation(half, noise, window=100, step=50, max_lag=10)
        res_flat = windowed_cross_correlation(flat, flat, window=100, step=50, max_lag=10)
        rows = correlation_table({"mpe_isotropy": flat}, _power(600), RATE, 100, 50, 10)
        out = analyse({"mpe_isotropy": flat, "mpe_condition": half}, _power(600), RATE)
    flat_windows = m.starts + 100 <= 300
    assert flat_windows.sum() == 5  # starts 0, 50, ..., 200
    for a in (m.variance, m.skewness, m.excess_kurtosis):
        assert np.all(a[flat_windows] == 0.0)  # the documented rule for flat windows
    np.testing.assert_allclose(m.mean[flat_windows], 2.5, rtol=1e-15)  # rounding only
    assert np.all(cc == 0.0)
    assert np.all(res.cc[flat_windows] == 0.0)
    assert np.all(np.isfinite(res.cc)) and np.all(res_flat.cc == 0.0)
    assert res_flat.mean_cc == 0.0 and res_flat.lag == 0  # ties go to the lag nearest 0
    row = rows[0]
    assert row.pearson is None and row.spearman is None
    assert row.sign == 0 and row.paper_sign == +1 and row.agrees is None
    json.dumps(out, allow_nan=False)


# --- correlation_table --------------------------------------------------------------------


def test_monotone_function_of_power_gives_spearman_one_and_table2_comparison() -> None:
    p = _power()
    cols = {
        "mpe_isotropy": np.log(p) + p**2,  # increasing in p; Table 2 says +1
        "mpe_nl_condition": np.sqrt(p),  # increasing; Table 2 says -1
        "mpe_nl_eccentricity": -(p**3),  # decreasing; Table 2 says -1
        "mve_yoshikawa": p,  # not an MPE measure: no paper sign
    }
    rows = {r.measure: r for r in correlation_table(cols, p, RATE, 1000, 500, 100)}
    iso = rows["mpe_isotropy"]
    assert isinstance(iso, CorrelationRow)
    assert iso.spearman == pytest.approx(1.0, abs=1e-12)  # identical ranks: rounding only
    assert iso.pearson is not None and 0.9 < iso.pearson <= 1.0
    assert (iso.sign, iso.paper_sign, iso.agrees) == (+1, PAPER_TABLE2["isotropy"], True)
    assert iso.n_excluded == 0
    cond = rows["mpe_nl_condition"]
    assert (cond.sign, cond.paper_sign, cond.agrees) == (+1, -1, False)
    ecc = rows["mpe_nl_eccentricity"]
    assert ecc.spearman == pytest.approx(-1.0, abs=1e-12)  # reversed ranks: rounding only
    assert (ecc.sign, ecc.paper_sign, ecc.agrees) == (-1, -1, True)
    yos = rows["mve_yoshikawa"]
    assert yos.paper_sign is None and yos.agrees is None
    assert yos.cc_lag == 0 and yos.cc_lag_s == 0.0
    assert yos.cc_mean == pytest.approx(1.0, abs=1e-12)  # the power itself: rounding only
    assert set(yos.as_dict()) >= {"measure", "pearson", "spearman", "cc_mean", "n_excluded"}


def test_delayed_measure_reports_the_lag_in_samples_and_seconds() -> None:
    long = _power(4100)
    p = long[50:4050]
    pe = long[60:4060]  # p_{i+10} = pe_i: power follows the measure by 10 samples
    (row,) = correlation_table({"mpe_yoshikawa": pe}, p, RATE, 1000, 500, 50)
    assert row.cc_lag == 10
    assert row.cc_lag_s == pytest.approx(10 / RATE, rel=1e-15)  # one division
    assert row.cc_mean == pytest.approx(1.0, abs=1e-12)  # identical overlaps: rounding only


def test_non_finite_samples_are_excluded_and_counted() -> None:
    p = _power()
    x = p.copy()
    x[[100, 2200, 3999]] = np.inf  # singular samples
    x[1500] = np.nan
    (row,) = correlation_table({"mpe_isotropy": x}, p, RATE, 1000, 500, 50)
    ok = np.isfinite(x)
    assert row.n_excluded == 4
    expected = scipy.stats.pearsonr(x[ok], p[ok])[0]
    assert row.pearson == pytest.approx(expected, abs=1e-12)  # same call on the same data
    assert row.spearman == pytest.approx(1.0, abs=1e-12)  # identical ranks: rounding only
    assert row.cc_mean == pytest.approx(1.0, abs=1e-12)  # windows free of inf: x == p there


def test_column_that_is_never_finite_in_a_full_window_has_no_cc() -> None:
    p = _power(2000)
    x = p.copy()
    x[::300] = np.inf  # every 1000-sample window holds at least one inf
    (row,) = correlation_table({"mpe_condition": x}, p, RATE, 1000, 500, 50)
    assert row.cc_mean is None and row.cc_lag is None and row.cc_lag_s is None
    assert row.pearson is not None and row.n_excluded == 7


def test_pearson_and_spearman_match_scipy_with_ties_and_excluded_samples() -> None:
    rng = np.random.default_rng(31)
    p = np.round(_power(), 0)  # many ties
    x = np.round(3 * rng.standard_normal(p.size)) + 0.01 * p
    x[[3, 77, 3999]] = np.inf
    x[100] = np.nan
    cols = {"a": x, "b": np.sqrt(p) + rng.standard_normal(p.size), "c": np.round(p / 10)}
    for row, col in zip(
        correlation_table(cols, p, RATE, 1000, 500, 50), cols.values(), strict=True
    ):
        ok = np.isfinite(col)
        # Same quantities, summed in a different order: rounding only.
        assert row.pearson == pytest.approx(scipy.stats.pearsonr(col[ok], p[ok])[0], abs=1e-12)
        assert row.spearman == pytest.approx(scipy.stats.spearmanr(col[ok], p[ok])[0], abs=1e-12)


def test_spearman_is_scipys_over_the_finite_pairs_and_none_when_degenerate() -> None:
    rng = np.random.default_rng(33)
    x, y = rng.standard_normal(50), rng.standard_normal(50)
    x[[3, 9]], y[20] = np.inf, np.nan
    ok = np.isfinite(x) & np.isfinite(y)
    # the same scipy call on the same pairs: equal
    assert spearman(x, y) == scipy.stats.spearmanr(x[ok], y[ok]).statistic
    assert spearman([1, 2, 3, 4], [4, 3, 2, 1]) == -1.0
    assert spearman([1.0, 2.0], [3.0, 4.0]) is None  # two points: always +-1
    assert spearman([1, 2, math.inf, 4], [1, 2, 3, 4]) == 1.0
    assert spearman(np.full(10, 0.1), np.arange(10.0)) is None  # flat
    assert spearman(np.arange(10.0), 5.0 + 1e-15 * np.arange(10.0)) is None  # flat by the rule


def test_batched_columns_match_the_oracle_window_by_window() -> None:
    rng = np.random.default_rng(32)
    p = _power()
    cols = {f"c{i}": 0.3 * np.roll(p, 7 * i) + 20 * rng.standard_normal(p.size) for i in range(5)}
    cols["c1"][[10, 2600]] = np.inf  # drops windows 0 and 4, 5
    cols["c3"][1200] = -np.inf  # drops windows 1, 2
    rows = correlation_table(cols, p, RATE, 1000, 500, 40)
    for row, x in zip(rows, cols.values(), strict=True):
        keep = np.isfinite(sliding_window_view(x, 1000)[::500]).all(axis=1)
        cc = _direct_windowed(np.where(np.isfinite(x), x, 0.0), p, 1000, 500, 40)[keep]
        k = int(np.argmax(np.abs(cc).mean(axis=0)))  # random data: no ties
        assert row.cc_lag == k - 40
        assert row.cc_mean == pytest.approx(cc[:, k].mean(), abs=1e-12)  # rounding only


# --- analyse and format_table -------------------------------------------------------------


def test_analyse_output_is_plain_json() -> None:
    p = _power()
    x = 1.0 / (p - 300.0)  # spikes where the sine crosses zero
    x[[0, 2000]] = np.inf
    cols = {"mpe_isotropy": p**2, "mpe_nl_isotropy": x, "mfe_condition": np.full(p.size, 1.0)}
    out = analyse(cols, p, RATE, window_s=2.0, step_s=1.0, max_lag_s=0.5)
    json.dumps(out, allow_nan=False)
    assert _is_plain_json(out)
    assert out["window"]["window"] == 1000 and out["window"]["step"] == 500
    assert out["window"]["max_lag"] == 250
    assert [r["measure"] for r in out["correlations"]] == list(cols)
    assert set(out["moments"]) == {"power", "mpe_isotropy", "mpe_nl_isotropy"}
    lo, hi = out["moments"]["power"]["mean"]
    assert lo < 300.0 < hi  # 2 s windows over a 4 s period: half-period means straddle 300
    iso = next(r for r in out["table2"] if r["measure"] == "isotropy")
    assert iso["paper_sign"] == +1 and iso["found_sign_linear"] == +1
    assert iso["agrees_linear"] is True
    assert [r["measure"] for r in out["table2"]] == list(PAPER_TABLE2)
    text = format_table(out)
    assert "mpe_nl_isotropy" in text and "Pearson" in text and "Table 2" in text
    assert "eccentricity" in text


def test_analyse_clamps_window_and_lag_to_a_short_signal() -> None:
    p = _power(120)
    out = analyse({"mpe_yoshikawa": p}, p, RATE, window_s=2.0, step_s=1.0, max_lag_s=0.5)
    assert out["window"]["window"] == 120 and out["window"]["max_lag"] == 120 // 4
    assert len(out["correlations"]) == 1
    json.dumps(out, allow_nan=False)


_NO_MOMENTS = {k: [None, None] for k in ("mean", "variance", "skewness", "excess_kurtosis")}


@pytest.mark.parametrize("bad", [np.inf, -np.inf, np.nan])
def test_analyse_handles_a_column_with_no_finite_sample(bad: float) -> None:
    p = _power()
    cols = {"mpe_isotropy": np.full(p.size, bad), "mpe_nl_isotropy": p + np.sin(p)}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = analyse(cols, p, RATE)
    json.dumps(out, allow_nan=False)
    row, other = out["correlations"]
    assert row["n_excluded"] == p.size
    assert all(row[k] is None for k in ("pearson", "spearman", "cc_mean", "cc_lag", "cc_lag_s"))
    assert row["sign"] == 0 and row["agrees"] is None
    assert out["moments"]["mpe_isotropy"] == _NO_MOMENTS
    assert other["cc_mean"] is not None and other["n_excluded"] == 0
    iso = next(r for r in out["table2"] if r["measure"] == "isotropy")
    assert iso["found_sign_linear"] == 0 and iso["agrees_linear"] is None


@pytest.mark.parametrize("n", [1, 2, 3, 17, 120, 999])
def test_analyse_works_on_signals_shorter_than_the_default_window(n: int) -> None:
    p = _power(n)
    x = p + 30 * np.sin(np.arange(n) / 5.0)
    cols = {"mpe_yoshikawa": x, "mpe_condition": np.full(n, np.inf)}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = analyse(cols, p, RATE)
    json.dumps(out, allow_nan=False)
    w, lag = out["window"], min(n // 4, 1000)  # the default lags: to 2 s, 1000 samples
    assert (w["window"], w["max_lag"], w["n_samples"]) == (n, lag, n)  # the documented clamps
    res = windowed_cross_correlation(x, p, n, w["step"], lag)
    assert len(res.starts) == 1  # one window: the whole signal
    np.testing.assert_allclose(res.cc, _direct_windowed(x, p, n, 1, lag), rtol=0, atol=1e-12)
    row, inf_row = out["correlations"]
    if n == 1:  # one sample is one value at every sample: degenerate, no statistic
        assert row["degenerate"] and row["cc_mean"] is None and row["degenerate_fraction"] == 1
    else:
        assert row["cc_mean"] == res.mean_cc and row["cc_lag"] == res.lag
    assert (row["pearson"] is None) == (n < 3)  # a correlation of 2 points is always +-1
    assert inf_row["cc_mean"] is None and out["moments"]["mpe_condition"] == _NO_MOMENTS
    assert out["moments"]["power"]["mean"][0] == pytest.approx(np.mean(p), rel=1e-12)


def test_analyse_without_columns_or_lags() -> None:
    p = _power()
    out = analyse({}, p, RATE)
    assert out["correlations"] == [] and set(out["moments"]) == {"power"}
    assert all(r["found_sign_linear"] is None for r in out["table2"])
    out = analyse({"mpe_isotropy": p**2}, p, RATE, max_lag_s=0.0)
    assert out["window"]["max_lag"] == 0 and out["correlations"][0]["cc_lag"] == 0
    expected = _direct_windowed(p**2, p, 4000, 2000, 0).mean()  # the default windows
    assert out["correlations"][0]["cc_mean"] == pytest.approx(expected, abs=1e-12)  # rounding


# --- validation ---------------------------------------------------------------------------


def test_unequal_lengths_raise_input_error_naming_the_shapes() -> None:
    a, b = np.zeros(4000), np.zeros(3999)
    with pytest.raises(InputError, match=r"\(4000,\) and \(3999,\)"):
        lagged_correlation(a, b, 5)
    with pytest.raises(InputError, match=r"\(4000,\) and \(3999,\)"):
        windowed_cross_correlation(a, b, 100, 10, 5)
    with pytest.raises(InputError, match=r"'mpe_isotropy'.*\(3999,\) and \(4000,\)"):
        correlation_table({"mpe_isotropy": b}, a + _power(), RATE, 100, 10, 5)


@pytest.mark.parametrize(
    ("call", "pattern"),
    [
        (lambda x: lagged_correlation(x.reshape(20, 10), x.reshape(20, 10), 1), r"\(20, 10\)"),
        (lambda x: lagged_correlation(x, x, 200), r"max_lag \(200\)"),
        (lambda x: lagged_correlation(x, x, -1), r"max_lag .*-1"),
        (lambda x: windowed_cross_correlation(x, x, 201, 1, 5), r"window \(201 samples\)"),
        (lambda x: windowed_cross_correlation(x, x, 50, 0, 5), r"step .*0"),
        (lambda x: windowed_cross_correlation(x, x, 50, 5, 50), r"max_lag \(50\).*\(50\)"),
        (lambda x: windowed_moments(x, 500, 1), r"window \(500 samples\).*\(200 samples\)"),
        (lambda x: windowed_moments(x, 2.5, 1), r"window .*2\.5"),
        (lambda x: windowed_moments(np.r_[x, np.inf], 5, 1), r"non-finite.*index 200"),
        (lambda x: windowed_moments(np.zeros((2, 3)), 1, 1), r"\(2, 3\)"),
        (lambda x: correlation_table({}, np.r_[x, np.nan], RATE, 5, 1, 1), "power"),
        (lambda x: correlation_table({}, x, 0.0, 5, 1, 1), r"rate .*0\.0"),
        (lambda x: analyse({}, x, RATE, window_s=-1.0), r"window_s .*-1\.0"),
        (lambda x: analyse({}, x, RATE, max_lag_s=math.nan), r"max_lag_s"),
    ],
)
def test_bad_input_raises_input_error(call, pattern: str) -> None:
    x = np.random.default_rng(0).standard_normal(200)
    with pytest.raises(InputError, match=pattern):
        call(x)


def test_spearman_equals_scipys_on_heavily_tied_data() -> None:
    """Runs of equal values get their mean rank: integers from a small range tie everywhere."""
    rng = np.random.default_rng(7)
    for n in (3, 10, 1000):
        x, y = rng.integers(0, 5, n).astype(float), rng.integers(0, 3, n) + 0.5 * rng.random(n)
        if np.ptp(x) == 0:
            continue
        expected = scipy.stats.spearmanr(x, y).statistic
        # both are Pearson's r of the same ranks (exact halves): only its rounding differs
        assert spearman(x, y) == pytest.approx(expected, abs=1e-12)


# --- intervals, degenerate measures, lags at the edge (issue 25) --------------------------


def test_a_correlation_whose_interval_holds_zero_is_undecided() -> None:
    rng = np.random.default_rng(11)
    p = _power()
    unrelated = np.cumsum(rng.standard_normal(p.size))  # a random walk: no relation to p
    rows = {
        r.measure: r
        for r in correlation_table(
            {"mpe_isotropy": p + 0.1 * p**2, "mpe_condition": unrelated}, p, RATE, 1000, 500, 50
        )
    }
    iso, cond = rows["mpe_isotropy"], rows["mpe_condition"]
    assert iso.spearman_ci95[0] > 0 and iso.agrees is True  # monotone in p: rho = 1
    lo, hi = cond.spearman_ci95
    assert lo <= cond.spearman <= hi and lo <= 0.0 <= hi  # a walk's rho is noise
    assert cond.agrees is None and cond.sign != 0  # a sign, but undecided
    assert cond.pearson_ci95[0] <= cond.pearson <= cond.pearson_ci95[1]
    assert cond.block_length > 1  # the walk is autocorrelated
    out = analyse({"mpe_condition": unrelated}, p, RATE)
    assert "undecided" in format_table(out)
    assert next(e for e in out["table2"] if e["measure"] == "condition")["agrees_linear"] is None


@pytest.mark.parametrize(("zeros", "degenerate"), [(3800, True), (3760, False)])
def test_a_measure_at_one_value_for_95_percent_of_the_samples_is_degenerate(zeros, degenerate):
    p = _power()
    x = p * 1e-4
    x[:zeros] = 0.0  # 95 % of 4000 samples is 3800
    x[:10] = 1e-300  # round-off about 0 counts as 0
    (row,) = correlation_table({"mpe_isotropy": x}, p, RATE, 1000, 500, 50)
    assert row.degenerate is degenerate
    assert row.degenerate_fraction == pytest.approx(zeros / p.size, abs=1e-15)  # a count ratio
    assert row.degenerate_value == 0.0 or (not degenerate and row.degenerate_value < 1e-290)
    if degenerate:
        assert row.pearson is row.spearman is row.spearman_ci95 is row.cc_mean is None
        assert row.agrees is None and row.sign == 0
        out = analyse({"mpe_isotropy": x}, p, RATE)
        assert "degenerate: 0 at 95.0 % of samples" in format_table(out)
    else:
        assert row.spearman is not None and row.spearman_ci95 is not None


def _modal_oracle(x: np.ndarray) -> tuple[float, float | None]:
    """modal_share by its definition, pair by pair: the sorted finite values, each counting
    those from it onward within 1e-13 max |x| of it (the first largest count wins, its run's
    middle value), then +inf, -inf and NaN as one value each."""
    xs = np.sort(x[np.isfinite(x)])
    best, value = 0, None
    if xs.size:
        tol = 1e-13 * np.abs(xs).max()
        counts = [int(np.sum(xs[i:] <= xs[i] + tol)) for i in range(xs.size)]
        i = int(np.argmax(counts))
        best, value = counts[i], float(xs[i + counts[i] // 2])
    for v, hits in ((np.inf, x == np.inf), (-np.inf, x == -np.inf), (None, np.isnan(x))):
        if int(hits.sum()) > best:
            best, value = int(hits.sum()), v
    return best / x.size, value


@settings(max_examples=200, deadline=None)
@given(
    hnp.arrays(
        float,
        st.integers(1, 60),
        elements=st.sampled_from([0.0, -0.0, 1e-300, -1e-300, 1.0, 1.0 + 1e-14, 2.0, -3.5])
        | st.sampled_from([np.inf, -np.inf, np.nan])
        | st.floats(-10, 10),
    )
)
def test_modal_share_counts_the_values_within_the_tolerance_as_one(x: np.ndarray) -> None:
    assert modal_share(x) == _modal_oracle(x)


def test_infinite_at_most_samples_is_degenerate_too() -> None:
    p = _power()
    x = np.full(p.size, np.inf)
    x[:100] = p[:100]
    (row,) = correlation_table({"mpe_condition": x}, p, RATE, 1000, 500, 50)
    assert row.degenerate and row.degenerate_value == np.inf
    assert row.degenerate_fraction == pytest.approx(0.975, abs=1e-15)


@pytest.mark.parametrize(("delay", "edge"), [(30, False), (80, True)])
def test_a_best_lag_at_the_end_of_the_search_is_flagged(delay: int, edge: bool) -> None:
    t = np.arange(4000) / RATE
    pe = np.sin(2 * np.pi * 0.3 * t)  # 3.3 s period: |cc| peaks only at the delay
    pc = np.sin(2 * np.pi * 0.3 * (t - delay / RATE))
    (row,) = correlation_table({"mve_isotropy": pe}, pc, RATE, 1000, 500, 50)
    assert row.cc_lag == min(delay, 50) and row.cc_lag_at_edge is edge
    out = analyse({"mve_isotropy": pe}, pc, RATE, 2.0, 1.0, 0.1)
    assert out["correlations"][0]["cc_lag_at_edge"] is edge
    assert ("(edge)" in format_table(out)) is edge


def test_windows_whose_overlap_varies_far_less_than_the_rest_match_the_direct_sums() -> None:
    # The FFT's error scales with the whole window; where the overlap's deviation is tiny
    # beside it, the module sums those lags directly: the derived tolerance still holds.
    rng = np.random.default_rng(12)
    pe = 1.0 + 1e-9 * rng.standard_normal(400)
    pe[:40] = 1e6 * (1.0 + rng.standard_normal(40))  # only in the windows' first lags' parts
    pc = rng.standard_normal(400)
    _assert_windowed_matches(pe, pc, window=200, step=100, max_lag=50)


def test_the_default_runs_mpe_condition_is_undecided() -> None:
    # Issue 25's oracle: along the default circle (two laps of one motion) the correlation of
    # MPE condition with the supply power is indistinguishable from 0.
    import hydromanip as hm
    from hydromanip.studies.summary import summarise

    arm = hm.build_arm(hm.load_robot(), hm.load_actuators(hm.DEFAULT_ACTUATORS))
    summary = summarise(hm.analyse_circle(arm, hm.Circle()), {})
    rows = {r["measure"]: r for r in summary["analysis"]["correlations"]}
    cond = rows["mpe_condition"]
    lo, hi = cond["spearman_ci95"]
    assert lo < 0.0 < hi and cond["agrees"] is None and not cond["degenerate"]
    t2 = next(e for e in summary["analysis"]["table2"] if e["measure"] == "condition")
    assert t2["agrees_linear"] is None and t2["agrees_nonlinear"] is None
    assert not any(r["cc_lag_at_edge"] for r in rows.values())  # the default lags decide
