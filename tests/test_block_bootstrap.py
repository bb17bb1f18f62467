"""The block bootstrap's intervals (issue 25 item 1): their coverage on series with a known
correlation, their block length against the arch package's, and closed-form cases."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.signal import lfilter
from scipy.stats import binom, rankdata

from hydromanip.errors import InputError
from hydromanip.studies.block_bootstrap import correlation_intervals, optimal_block_length

#: Replications of the coverage test, and the acceptance band of the covering count: the
#: central 99.9 % of Binomial(REPLICATIONS, 0.95), so a correct 95 % interval fails it with
#: probability 0.001 (seeded: the outcome is fixed, the band says what it means).
REPLICATIONS = 200
BAND = (binom.ppf(0.0005, REPLICATIONS, 0.95), binom.isf(0.0005, REPLICATIONS, 0.95))


def _ar1_pair(rng: np.random.Generator, n: int, phi: float, rho: float) -> np.ndarray:
    """Two stationary AR(1) series x_t = phi x_{t-1} + e_t whose innovations have correlation
    ``rho``: corr(x_t, y_t) = rho exactly (same phi), and Spearman's rho of the bivariate
    normal pair is (6 / pi) arcsin(rho / 2)."""
    e = rng.standard_normal((2, n))
    e[1] = rho * e[0] + np.sqrt(1 - rho**2) * e[1]
    start = e[:, :1] / np.sqrt(1 - phi**2)  # the stationary distribution
    return lfilter([1.0], [1.0, -phi], e, axis=1, zi=phi * start)[0]


def test_block_intervals_cover_the_true_correlation_of_ar1_series_where_iid_ones_do_not():
    n, phi, rho = 1000, 0.9, 0.5  # n(1 - phi^2)/(1 + phi^2) ~ 105 effective samples
    truth = {"pearson": rho, "spearman": 6 / np.pi * np.arcsin(rho / 2)}
    covered = {(b, k): 0 for b in ("block", "iid") for k in truth}
    for seed in range(REPLICATIONS):
        x, y = _ar1_pair(np.random.default_rng(seed), n, phi, rho)
        for kind, block, resamples in (("block", None, 1999), ("iid", 1, 499)):
            iv = correlation_intervals(
                x, y, rankdata(x), rankdata(y), seed=seed, resamples=resamples, block=block
            )
            for k, true in truth.items():
                lo, hi = getattr(iv, k)
                covered[kind, k] += lo <= true <= hi
    for k in truth:
        assert BAND[0] <= covered["block", k] <= BAND[1], covered
        # The iid bootstrap ignores the autocorrelation: its intervals are ~3x too narrow
        # (the variance of a mean of the products is ~(1 + phi^2)/(1 - phi^2) ~ 9.5 times the
        # iid value), so it covers ~45 %; far outside the band.
        assert covered["iid", k] < 0.75 * REPLICATIONS, covered


@pytest.mark.parametrize(("n", "phi"), [(200, 0.5), (2000, 0.9), (4000, 0.99), (500, 0.0)])
def test_the_block_length_is_arch_optimal_block_length(n, phi):
    arch = pytest.importorskip("arch.bootstrap")
    x = _ar1_pair(np.random.default_rng(n), n, phi, 0.0)[0]
    expected = arch.optimal_block_length(x)["circular"].iloc[0]
    assert optimal_block_length(x) == pytest.approx(expected, rel=1e-12)  # same sums, reordered


def test_one_block_as_long_as_the_series_gives_a_zero_width_interval():
    # A circular block of length n is a rotation of the series: every resample has the same
    # pairs, hence the sample's own r and rho.
    x, y = _ar1_pair(np.random.default_rng(3), 300, 0.5, 0.3)
    rx, ry = rankdata(x), rankdata(y)
    iv = correlation_intervals(x, y, rx, ry, seed=1, resamples=50, block=300)
    r, rho = np.corrcoef(x, y)[0, 1], np.corrcoef(rx, ry)[0, 1]
    assert iv.pearson == pytest.approx((r, r), abs=1e-12)  # prefix sums: rounding only
    assert iv.spearman == pytest.approx((rho, rho), abs=1e-12)
    assert iv.block == 300


def test_a_flat_series_has_no_interval_and_equal_seeds_give_equal_intervals():
    x = np.random.default_rng(0).standard_normal(100)
    flat = np.full(100, 2.0)
    iv = correlation_intervals(x, flat, rankdata(x), rankdata(flat))
    assert iv.pearson is None and iv.spearman is None
    a = correlation_intervals(x, x**3, rankdata(x), rankdata(x**3), seed=4)
    b = correlation_intervals(x, x**3, rankdata(x), rankdata(x**3), seed=4)
    assert a == b and a.spearman == pytest.approx((1.0, 1.0), abs=1e-12)  # same ranks


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"resamples": 1}, "resamples"), ({"block": 0}, "block"), ({"level": 1.0}, "level")],
)
def test_bad_arguments_are_input_errors(kwargs, match):
    x = np.arange(10.0)
    with pytest.raises(InputError, match=match):
        correlation_intervals(x, x, x, x, **kwargs)


def _direct_intervals(x, y, seed, resamples, block):
    """The oracle of the resampling: each resample's pairs gathered index by index (blocks of
    ``block`` from starts drawn as ``default_rng(seed).integers(0, n, (resamples, k))``,
    wrapped around the end, the last block cut), Pearson's r by numpy, and the percentiles."""
    n = len(x)
    starts = np.random.default_rng(seed).integers(0, n, size=(resamples, -(-n // block)))
    idx = ((starts[:, :, None] + np.arange(block)) % n).reshape(resamples, -1)[:, :n]
    r = [np.corrcoef(x[i], y[i])[0, 1] for i in idx]
    return tuple(np.quantile(r, [0.025, 0.975]))


@pytest.mark.parametrize(("n", "block"), [(500, 7), (1000, 333), (997, 1), (240, 240)])
def test_each_resample_is_pearsons_r_of_its_gathered_circular_blocks(n, block):
    x, y = _ar1_pair(np.random.default_rng(n), n, 0.8, 0.4)
    iv = correlation_intervals(
        x, y, x, y, seed=np.random.SeedSequence(5), resamples=200, block=block
    )
    expected = _direct_intervals(x, y, np.random.SeedSequence(5), 200, block)
    assert iv.pearson == pytest.approx(expected, abs=1e-12)  # prefix sums: rounding only


def test_the_automatic_block_is_the_largest_of_the_three_lengths_when_one_is_at_the_cap():
    # A long smooth y (a power over many laps) has the largest block length there is,
    # ceil(min(3 sqrt(n), n / 3)); x and x y have shorter ones.
    n = 20_000
    t = np.arange(n) / 500.0
    y = np.sin(2 * np.pi * t / 4.0) + 0.1 * np.sin(2 * np.pi * t / 1.3)
    x = _ar1_pair(np.random.default_rng(9), n, 0.5, 0.0)[0] + 0.2 * y
    rx, ry = rankdata(x), rankdata(y)
    cap = np.ceil(min(3 * np.sqrt(n), n / 3))

    def z(v):
        return (v - v.mean()) / v.std()

    lengths = {}
    for kind, (a, b) in {"values": (x, y), "ranks": (rx, ry)}.items():
        each = [optimal_block_length(v) for v in (z(a), z(b), z(a) * z(b))]
        assert each[1] == cap and max(each[0], each[2]) < cap, each
        lengths[kind] = round(max(each))
    iv = correlation_intervals(x, y, rx, ry, seed=2, resamples=300)
    assert iv.block == max(lengths.values())
    assert iv == correlation_intervals(x, y, rx, ry, seed=2, resamples=300, block=iv.block)
