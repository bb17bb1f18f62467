"""Tests of hydromanip.analysis: eq. 24 cross-correlation, Table 5 moments, Table 2 check."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest
import scipy.stats
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from hydromanip.analysis import (
    PAPER_TABLE2,
    CorrelationRow,
    Moments,
    WindowedCorrelation,
    analyse,
    correlation_table,
    format_table,
    lagged_correlation,
    windowed_cross_correlation,
    windowed_moments,
)
from hydromanip.errors import InputError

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


# --- analyse and format_table -------------------------------------------------------------


def test_analyse_output_is_plain_json() -> None:
    p = _power()
    x = 1.0 / (p - 300.0)  # spikes where the sine crosses zero
    x[[0, 2000]] = np.inf
    cols = {"mpe_isotropy": p**2, "mpe_nl_isotropy": x, "mfe_condition": np.full(p.size, 1.0)}
    out = analyse(cols, p, RATE)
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
    assert out["window"]["window"] == 120 and out["window"]["max_lag"] == 119
    assert len(out["correlations"]) == 1
    json.dumps(out, allow_nan=False)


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
