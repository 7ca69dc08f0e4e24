"""The noise tests' statistics (test/noise_statistics.py) on cases whose answer is known.

Quantiles against tabulated values, the Welch PSD against Parseval and known white noise and
a sine, the Allan variance against its definition written as a loop, and the equivalent
degrees of freedom against a Monte-Carlo of the estimator itself.
"""

import math

from noise_statistics import (allan_theory, band_mean_variance_factor, chi2_quantile,
                              chi2_ratio_bounds, normal_quantile, overlapping_allan_variance,
                              welch_psd)
import numpy as np
import pytest

ALPHA = 1e-6   # false-alarm probability of each statistical check


def normals(seed, shape):
    return np.random.Generator(np.random.PCG64(seed)).standard_normal(shape)


def test_normal_quantile_matches_tabulated_values_and_inverts_erfc():
    assert normal_quantile(0.5) == pytest.approx(0.0, abs=1e-15)
    assert normal_quantile(0.025) == pytest.approx(-1.959963984540054, rel=1e-13)
    assert normal_quantile(0.975) == pytest.approx(1.959963984540054, rel=1e-13)
    assert normal_quantile(0.5e-6) == pytest.approx(-4.891638475698590, rel=1e-12)
    for p in (1e-12, 1e-9, 1e-3, 0.3):
        inverted = 0.5 * math.erfc(-normal_quantile(p) / math.sqrt(2.0))
        assert inverted == pytest.approx(p, rel=1e-12)
    with pytest.raises(ValueError):
        normal_quantile(1.0)


@pytest.mark.parametrize('p, nu, table', [
    (0.05, 30, 18.4927), (0.95, 30, 43.7730), (0.025, 100, 74.2219), (0.975, 100, 129.5612),
    (0.001, 500, 407.9470), (0.999, 500, 603.4460)])
def test_wilson_hilferty_chi2_quantiles_match_the_tables(p, nu, table):
    # nu 30, 100: NIST/SEMATECH e-Handbook table 1.3.6.7.4; nu 500: the root of the regularised
    # incomplete gamma (mpmath.gammainc at 30 digits, computed once by hand).
    assert chi2_quantile(p, nu) == pytest.approx(table, rel=1e-3)


def test_chi2_ratio_bounds_bracket_one_and_narrow_with_nu():
    lo, hi = chi2_ratio_bounds(1000, ALPHA)
    assert lo < 1.0 < hi
    lo4, hi4 = chi2_ratio_bounds(4000, ALPHA)
    # The half-width goes as z sqrt(2 / nu): four times nu, half the width.
    assert (hi4 - lo4) == pytest.approx(0.5 * (hi - lo), rel=0.01)
    # ... and is z sqrt(2 / nu) to first order (the upper tail is the longer: chi2's skew).
    assert 0.5 * (hi - lo) == pytest.approx(4.8916 * math.sqrt(2.0 / 1000), rel=0.01)
    assert hi - 1.0 > 1.0 - lo


def test_boxcar_welch_integrates_to_the_mean_square_parseval():
    x = normals(1, 8 * 256 + 17) * 3.0 + 0.5
    dt = 0.01
    f, psd, segments = welch_psd(x, dt, 256)
    assert segments == 8
    assert f[1] - f[0] == pytest.approx(1.0 / (256 * dt))
    used = x[:segments * 256]
    assert np.sum(psd) * (f[1] - f[0]) == pytest.approx(np.mean(used * used), rel=1e-12)


def test_welch_of_a_sine_on_a_bin_puts_its_power_in_that_bin():
    dt = 1e-3
    n = 1000
    t = np.arange(20 * n) * dt
    amplitude = 2.0
    f, psd, _ = welch_psd(amplitude * np.sin(2.0 * np.pi * 50.0 * t), dt, n)
    k = int(np.argmax(psd))
    assert f[k] == pytest.approx(50.0)
    assert psd[k] * (f[1] - f[0]) == pytest.approx(amplitude ** 2 / 2.0, rel=1e-12)
    fw, psd_hann, _ = welch_psd(amplitude * np.sin(2.0 * np.pi * 50.0 * t), dt, n, 'hann')
    # The Hann window spreads a bin-centred line over three bins; the power is kept.
    line_power = np.sum(psd_hann[k - 1:k + 2]) * (fw[1] - fw[0])
    assert line_power == pytest.approx(amplitude ** 2 / 2.0, rel=1e-12)


def test_band_mean_factor_is_one_for_boxcar_and_35_18_for_hann():
    assert band_mean_variance_factor('boxcar', 1024) == pytest.approx(1.0, abs=1e-12)
    assert band_mean_variance_factor('hann', 1024) == pytest.approx(35.0 / 18.0, rel=1e-12)


@pytest.mark.parametrize('window_name', ['boxcar', 'hann'])
def test_welch_of_white_noise_is_flat_at_2_sigma2_dt_within_its_chi2_bounds(window_name):
    sigma = 0.7
    dt = 0.002
    segment = 512
    f, psd, segments = welch_psd(sigma * normals(2, 200 * segment), dt, segment, window_name)
    level = 2.0 * sigma * sigma * dt
    band = psd[1:-1] / level            # DC and Nyquist are chi2_1 bins: left out
    bins = band.size
    lo, hi = chi2_ratio_bounds(2 * segments, ALPHA / bins)
    assert lo < band.min() and band.max() < hi
    bound = 5.0 * math.sqrt(band_mean_variance_factor(window_name, segment) / (segments * bins))
    assert abs(band.mean() - 1.0) < bound


def test_overlapping_allan_variance_is_its_definition():
    y = normals(3, (300, 2))
    dt = 0.5
    for m in (1, 4, 37):
        x = np.concatenate([np.zeros((1, 2)), np.cumsum(y, axis=0) * dt])
        terms = [(x[i + 2 * m] - 2.0 * x[i + m] + x[i]) ** 2 for i in range(x.shape[0] - 2 * m)]
        by_loop = np.mean(terms, axis=0) / (2.0 * (m * dt) ** 2)
        np.testing.assert_allclose(overlapping_allan_variance(y, dt, m), by_loop, rtol=1e-10)


def test_allan_theory_of_white_noise_has_the_closed_form_mean_and_the_kernel_edf():
    sigma = 1.3
    n = 5000
    m = 25
    expected, edf = allan_theory(np.full(2 ** 14, sigma * sigma), m, n)
    # White rate noise: AVAR = sigma^2 / m exactly (N^2 / tau with sigma = N / sqrt(dt)).
    assert expected == pytest.approx(sigma * sigma / m, rel=1e-12)
    # Direct: e is g * y with g the window difference; rho_e = sigma^2 g (x) g.
    g = np.concatenate([-np.ones(m), np.ones(m)]) / (m * math.sqrt(2.0))
    rho = sigma * sigma * np.correlate(g, g, 'full')
    lags = np.abs(np.arange(-(2 * m - 1), 2 * m))
    count = n - 2 * m + 1
    variance = 2.0 / count * np.sum((1.0 - lags / count) * rho * rho)
    assert edf == pytest.approx(2.0 * expected ** 2 / variance, rel=1e-10)


def test_allan_edf_predicts_the_spread_of_the_estimator_monte_carlo():
    """Over many independent series, the estimates' mean and variance are the theory's.

    For a coloured (AR(1)) and a white rate. The sample variance of R estimates has
    relative std sqrt(2 / R) (chi-square-like estimates): bounded at 5 of those.
    """
    from noise_statistics import ar1_spectrum
    replicates = 4000
    n = 400
    m = 8
    for phi, seed in ((0.0, 4), (0.95, 5)):
        white = normals(seed, (n + 200, replicates))
        y = np.empty_like(white)
        y[0] = white[0] / math.sqrt(1.0 - phi * phi)   # stationary start
        for k in range(1, y.shape[0]):
            y[k] = phi * y[k - 1] + white[k]
        y = y[200:]
        estimates = overlapping_allan_variance(y, 1.0, m)
        expected, edf = allan_theory(ar1_spectrum(phi, 1.0, 2 ** 14), m, n)
        lo, hi = chi2_ratio_bounds(edf * replicates, ALPHA)
        assert lo < estimates.mean() / expected < hi
        predicted = 2.0 * expected * expected / edf
        assert estimates.var(ddof=1) / predicted == pytest.approx(
            1.0, abs=5.0 * math.sqrt(2.0 / replicates))
