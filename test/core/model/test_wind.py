"""The Dryden generator (quad_ftc.core.model.wind): exact discretisation, then statistics.

Analytic first (no draw): the constants reproduce the stationary covariance, Q_d its
integral, the autocovariance Dryden's correlation function and the discrete PSD the
continuous one below fs / 20. Then the generator itself, fixed seeds, at dt = T / 20
(exact at any dt, so coarse steps test the flight's code): the variance per axis and the
Hann Welch PSD against the recursion's exact PSD, with bounds from the sample size
(noise_statistics). Continuous forms from MIL-F-8785C as the MathWorks Dryden block states
them; scale lengths at 2 m from the design's section 1 (L_w = 2.0 m, L_u = L_v = 15.41 m).
"""

import math

from noise_statistics import (band_mean_variance_factor, chi2_ratio_bounds, compiled, normals,
                              welch_psd)
import numpy as np
import pytest
from quad_ftc.core.jit import jit, source
from quad_ftc.core.model.wind import (dryden_constants, DRYDEN_CONSTANTS_SHAPE,
                                      dryden_gust_m_s, dryden_scale_lengths_m, dryden_start,
                                      DRYDEN_STATE_SIZE, dryden_step, NOISE_11, NOISE_21,
                                      NOISE_22, OUT_1, OUT_2, PHI_11, PHI_12, PHI_21, PHI_22,
                                      START_11, START_21, START_22, U, V, W)

ALPHA = 1e-6   # false-alarm probability of each statistical check
ALTITUDE_M = 2.0
AIRSPEED_M_S = 1.0
SIGMA_M_S = (1.0, 1.5, 0.7)           # three different rms values, to tell the axes apart
L_U_M, L_V_M, L_W_M = dryden_scale_lengths_m(ALTITUDE_M)
T_S = {U: L_U_M / AIRSPEED_M_S, V: L_V_M / AIRSPEED_M_S, W: L_W_M / AIRSPEED_M_S}
SAMPLES = 2 ** 20


_start = compiled(dryden_start)
_step = compiled(dryden_step)
_gust = compiled(dryden_gust_m_s)


@jit
def _gust_series(draws, constants, out):
    """Row 0: the gust of the stationary start (``draws[0]``); row k: after k steps."""
    state = np.zeros(DRYDEN_STATE_SIZE)
    _start(state, draws[0], constants)
    for k in range(draws.shape[0]):
        if k > 0:
            _step(state, draws[k], constants)
        gust = _gust(state, constants)
        for i in range(3):
            out[k, i] = gust[i]


def constants_at(dt_s, sigma_m_s=SIGMA_M_S):
    return dryden_constants(sigma_m_s, ALTITUDE_M, AIRSPEED_M_S, dt_s)


def system(constants, axis):
    """(Phi, L_q, L_p, C) of one axis as arrays; the u axis as its 1x1 block in 2x2."""
    r = constants[axis]
    phi = np.array([[r[PHI_11], r[PHI_12]], [r[PHI_21], r[PHI_22]]])
    noise = np.array([[r[NOISE_11], 0.0], [r[NOISE_21], r[NOISE_22]]])
    start = np.array([[r[START_11], 0.0], [r[START_21], r[START_22]]])
    return phi, noise, start, np.array([r[OUT_1], r[OUT_2]])


def continuous_psd(axis, f_hz):
    """One-sided PSD [(m/s)^2/Hz] of MIL-F-8785C's filter driven at q = pi: 2 pi |H(i2 pi f)|^2.

    H_u = sigma sqrt(2 T / pi) / (1 + T s); H_v,w = sigma sqrt(T / pi) (1 + sqrt 3 T s) /
    (1 + T s)^2, T = L / V.
    """
    s = 2j * np.pi * np.asarray(f_hz)
    t = T_S[axis]
    sigma = SIGMA_M_S[axis]
    if axis == U:
        h = sigma * math.sqrt(2.0 * t / math.pi) / (1.0 + t * s)
    else:
        h = sigma * math.sqrt(t / math.pi) * (1.0 + math.sqrt(3.0) * t * s) / (1.0 + t * s) ** 2
    return 2.0 * math.pi * np.abs(h) ** 2


def discrete_psd(constants, axis, f_hz, dt_s):
    """One-sided PSD of the recursion x <- Phi x + L n, y = C x: 2 dt sum_j |H_j(e^(i theta))|^2.

    H_j(z) = C (z I - Phi)^-1 L e_j, theta = 2 pi f dt (unit-variance inputs n).
    """
    phi, noise, _, c = system(constants, axis)
    z = np.exp(2j * np.pi * np.asarray(f_hz) * dt_s)
    if axis == U:
        return 2.0 * dt_s * noise[0, 0] ** 2 / np.abs(z - phi[0, 0]) ** 2
    det = (z - phi[0, 0]) * (z - phi[1, 1]) - phi[0, 1] * phi[1, 0]
    # C adj(zI - Phi) / det, then times each column of L.
    row1 = (c[0] * (z - phi[1, 1]) + c[1] * phi[1, 0]) / det
    row2 = (c[0] * phi[0, 1] + c[1] * (z - phi[0, 0])) / det
    total = np.zeros(z.shape)
    for j in range(2):
        total = total + np.abs(row1 * noise[0, j] + row2 * noise[1, j]) ** 2
    return 2.0 * dt_s * total


def dryden_autocovariance(axis, lag_s):
    """Return MIL-F-8785C's correlation: sigma^2 e^(-xi/L) (u), sigma^2 (1 - xi/2L) e^(-xi/L)."""
    r = np.asarray(lag_s) / T_S[axis]
    sigma2 = SIGMA_M_S[axis] ** 2
    return sigma2 * np.exp(-r) if axis == U else sigma2 * (1.0 - 0.5 * r) * np.exp(-r)


# -- inputs and scale lengths ----------------------------------------------------------------

def test_scale_lengths_at_2_m_and_at_1000_ft():
    assert L_W_M == 2.0
    assert L_U_M == L_V_M == pytest.approx(15.41, abs=0.005)
    assert L_U_M == pytest.approx(15.409886676534, rel=1e-12)
    # At 1000 ft the denominator is 1: L_u = L_v = L_w = h (the model's upper end).
    np.testing.assert_allclose(dryden_scale_lengths_m(304.8), [304.8] * 3, rtol=1e-14)


@pytest.mark.parametrize('arguments, name', [
    (((1.0, -0.1, 1.0), 2.0, 1.0, 0.002), 'sigma_m_s'),
    (((1.0, 1.0), 2.0, 1.0, 0.002), 'sigma_m_s'),
    (((1.0, math.nan, 1.0), 2.0, 1.0, 0.002), 'sigma_m_s'),
    (((1.0, 1.0, 1.0), 0.0, 1.0, 0.002), 'altitude_m'),
    (((1.0, 1.0, 1.0), -2.0, 1.0, 0.002), 'altitude_m'),
    (((1.0, 1.0, 1.0), 400.0, 1.0, 0.002), 'altitude_m'),
    (((1.0, 1.0, 1.0), 2.0, 0.0, 0.002), 'airspeed_m_s'),
    (((1.0, 1.0, 1.0), 2.0, -4.0, 0.002), 'airspeed_m_s'),
    (((1.0, 1.0, 1.0), 2.0, 1.0, 0.0), 'dt_s'),
    (((1.0, 1.0, 1.0), 2.0, 1.0, -0.002), 'dt_s')])
def test_bad_inputs_raise_naming_the_argument(arguments, name):
    with pytest.raises(ValueError, match=name):
        dryden_constants(*arguments)


def test_constants_shape_and_the_u_row_by_hand():
    dt = 0.002
    c = constants_at(dt)
    assert c.shape == DRYDEN_CONSTANTS_SHAPE and c.dtype == np.float64
    a = math.exp(-dt / T_S[U])
    assert c[U, PHI_11] == pytest.approx(a, rel=1e-15)
    assert c[U, NOISE_11] == pytest.approx(SIGMA_M_S[U] * math.sqrt(1.0 - a * a), rel=1e-10)
    assert c[U, START_11] == SIGMA_M_S[U] and c[U, OUT_1] == 1.0


# -- exactness, no draw ----------------------------------------------------------------------

def _matrix_exponential(a):
    """exp(a) of a 2x2 by scaling and squaring a 30-term Taylor series (independent of wind)."""
    squarings = max(0, int(math.ceil(math.log2(max(np.abs(a).max(), 1e-300)))) + 4)
    scaled = a / 2.0 ** squarings
    term = np.eye(2)
    total = np.eye(2)
    for k in range(1, 30):
        term = term @ scaled / k
        total = total + term
    for _ in range(squarings):
        total = total @ total
    return total


@pytest.mark.parametrize('axis', [V, W])
@pytest.mark.parametrize('dt_over_t', [1e-4, 1e-2, 0.05, 1.0, 10.0])
def test_stationary_covariance_and_phi_are_exact(axis, dt_over_t):
    """C P C^T = sigma^2 and P = Phi P Phi^T + Q_d to 1e-12 (entries over sqrt(P_ii P_jj)).

    Phi = exp(A dt) against a Taylor-series exponential of A.
    """
    t = T_S[axis]
    c = constants_at(dt_over_t * t)
    phi, noise, start, out = system(c, axis)
    p = start @ start.T
    q = noise @ noise.T
    assert out @ p @ out == pytest.approx(SIGMA_M_S[axis] ** 2, rel=1e-12)
    scale = np.sqrt(np.outer(np.diag(p), np.diag(p)))
    assert np.max(np.abs(phi @ p @ phi.T + q - p) / scale) < 1e-12
    a = np.array([[0.0, 1.0], [-1.0 / t ** 2, -2.0 / t]])
    np.testing.assert_allclose(phi, _matrix_exponential(a * dt_over_t * t), rtol=0.0,
                               atol=1e-13 * max(1.0, dt_over_t * t))


def test_u_axis_keeps_its_variance_exactly():
    for dt in (1e-4, 0.002, 0.77, 50.0):
        c = constants_at(dt)
        a, b = c[U, PHI_11], c[U, NOISE_11]
        assert a * a * SIGMA_M_S[U] ** 2 + b * b == pytest.approx(SIGMA_M_S[U] ** 2, rel=1e-14)


@pytest.mark.parametrize('axis', [V, W])
@pytest.mark.parametrize('dt_over_t', [1e-4, 1e-2, 1.0])
def test_q_d_closed_form_is_its_integral_where_the_subtraction_is_not(axis, dt_over_t):
    """Q_d against 60-point Gauss-Legendre of pi e^(A tau) B B^T e^(A^T tau) over [0, dt].

    To 1e-13 (entries over sqrt(Q_ii Q_jj)). P - Phi P Phi^T, the form the design rules
    out, cancels ~ (T / dt)^3 of P_11 at small dt: at dt = 1e-4 T it is off by ~5e-5.
    """
    t = T_S[axis]
    dt = dt_over_t * t
    phi, noise, start, _ = system(constants_at(dt), axis)
    closed = noise @ noise.T
    nodes, weights = np.polynomial.legendre.leggauss(60)
    tau = 0.5 * dt * (nodes + 1.0)
    column = np.exp(-tau / t) * np.array([tau, 1.0 - tau / t])   # e^(A tau) B
    quadrature = math.pi * (0.5 * dt * weights * column) @ column.T
    scale = np.sqrt(np.outer(np.diag(quadrature), np.diag(quadrature)))
    assert np.max(np.abs(closed - quadrature) / scale) < 1e-13
    p = start @ start.T
    subtraction = p - phi @ p @ phi.T
    if dt_over_t == 1e-4:
        assert np.max(np.abs(subtraction - quadrature) / scale) > 1e-8


@pytest.mark.parametrize('axis', [U, V, W])
def test_discrete_autocovariance_is_drydens_correlation_function(axis):
    """C Phi^l P C^T = R(l dt) of MIL-F-8785C to 1e-12 sigma^2, l = 0..400, dt = T / 20."""
    dt = T_S[axis] / 20.0
    phi, _, start, out = system(constants_at(dt), axis)
    if axis == U:
        phi, start, out = phi[:1, :1], start[:1, :1], out[:1]
    cross = start @ start.T @ out          # P C^T
    lags = np.arange(401)
    values = []
    for _ in lags:
        values.append(out @ cross)
        cross = phi @ cross
    np.testing.assert_allclose(values, dryden_autocovariance(axis, lags * dt), rtol=0.0,
                               atol=1e-12 * SIGMA_M_S[axis] ** 2)


@pytest.mark.parametrize('axis', [U, V, W])
@pytest.mark.parametrize('dt_over_t', [1.0 / 20.0, 1.0 / 200.0, 'flight'])
def test_discrete_psd_is_the_continuous_one_below_fs_over_20(axis, dt_over_t):
    """Sampling aliases the continuous PSD; below fs / 20 that adds under 1 %.

    And the discrete PSD integrates to sigma^2 over [0, fs / 2] (the start is stationary).
    """
    dt = 1.0 / 500.0 if dt_over_t == 'flight' else dt_over_t * T_S[axis]
    c = constants_at(dt)
    fs = 1.0 / dt
    f = np.linspace(fs / 20.0 / 2000.0, fs / 20.0, 2000)
    ratio = discrete_psd(c, axis, f, dt) / continuous_psd(axis, f)
    assert np.max(np.abs(ratio - 1.0)) < 0.01
    # The periodic trapezoid is exact but for the autocovariance aliased at the grid's
    # length: 60 T of lags leaves e^-60.
    size = 2 ** math.ceil(math.log2(60.0 * T_S[axis] / dt))
    grid = np.arange(size) / size * fs
    total = np.mean(discrete_psd(c, axis, grid, dt)) * fs / 2.0
    assert total == pytest.approx(SIGMA_M_S[axis] ** 2, rel=1e-9)


def test_compiled_generator_is_its_plain_source_to_the_bit():
    c = constants_at(0.002)
    draws = normals(3, (300, 5))
    state = np.zeros(DRYDEN_STATE_SIZE)
    plain = np.zeros(DRYDEN_STATE_SIZE)
    dryden_start(state, draws[0], c)
    source(dryden_start)(plain, draws[0], c)
    for draw in draws[1:]:
        dryden_step(state, draw, c)
        source(dryden_step)(plain, draw, c)
        assert state.tobytes() == plain.tobytes()
        assert (np.array(dryden_gust_m_s(state, c)).tobytes()
                == np.array(source(dryden_gust_m_s)(plain, c)).tobytes())


def test_zero_sigma_gives_exactly_zero_on_its_axis():
    for sigmas, zero in (((0.0, 1.0, 0.0), (U, W)), ((1.0, 0.0, 1.0), (V,))):
        out = np.empty((2000, 3))
        _gust_series(normals(4, (2000, 5)), constants_at(0.002, sigmas), out)
        for axis in range(3):
            if axis in zero:
                assert np.all(out[:, axis] == 0.0)
            else:
                assert np.all(out[:, axis] != 0.0)


# -- statistics of the generator -------------------------------------------------------------

@pytest.fixture(scope='module')
def gusts():
    """2^20 steps at dt = T / 20 for each time constant: {axis: (dt, gust series of it)}."""
    series = {}
    for seed, axes in ((5, (U, V)), (6, (W,))):
        dt = T_S[axes[0]] / 20.0
        out = np.empty((SAMPLES, 3))
        _gust_series(normals(seed, (SAMPLES, 5)), constants_at(dt), out)
        for axis in axes:
            series[axis] = (dt, out[:, axis].copy())
    return series


def _sum_squared_correlation(constants, axis, dt):
    """Return the sum over all lags of rho(l)^2, by Parseval from the exact discrete PSD."""
    grid = np.arange(2 ** 16) / 2 ** 16 / dt
    psd = discrete_psd(constants, axis, grid, dt)
    return psd.size * np.sum(psd * psd) / np.sum(psd) ** 2


@pytest.mark.parametrize('axis', [U, V, W])
def test_variance_is_sigma2_within_the_bound_of_its_sample_size(axis, gusts):
    """mean(y^2) / sigma^2 - 1 within 5 sqrt(2 sum rho^2 / N) (the mean 0 known).

    For u (an AR(1) of a = e^(-1/20)): sum rho^2 = (1 + a^2) / (1 - a^2), the bound
    5 sqrt(2 (1 + a^2) / ((1 - a^2) N)) = 3.1 %; for v and w the same sum from the exact
    discrete PSD (Parseval), checked against the closed form on u.
    """
    dt, y = gusts[axis]
    c = constants_at(dt)
    correlation = _sum_squared_correlation(c, axis, dt)
    if axis == U:
        a = c[U, PHI_11]
        assert correlation == pytest.approx((1.0 + a * a) / (1.0 - a * a), rel=1e-9)
    bound = 5.0 * math.sqrt(2.0 * correlation / y.size)
    assert abs(np.mean(y * y) / SIGMA_M_S[axis] ** 2 - 1.0) < bound


@pytest.mark.parametrize('axis', [U, V, W])
def test_hann_welch_psd_is_the_exact_discrete_psd(axis, gusts):
    """256 Hann segments of 4096, bins 3..2047, against the recursion's exact PSD.

    Each bin inside the chi2_512 / 512 interval at alpha = 1e-6 / B; the band mean within
    5 sqrt(35/18 / (K B)) (the Hann bins' correlation, noise_statistics) plus the window's
    leakage, which is computed: the Welch estimate's exact expectation (the autocovariance
    times the window's, transformed) against the PSD, bins 3..2047.
    """
    dt, y = gusts[axis]
    c = constants_at(dt)
    segment = 4096
    f, psd, segments = welch_psd(y, dt, segment, 'hann')
    assert segments == 256
    bins = slice(3, segment // 2)
    exact = discrete_psd(c, axis, f[bins], dt)
    ratio = psd[bins] / exact
    count = ratio.size
    lo, hi = chi2_ratio_bounds(2 * segments, ALPHA / count)
    assert lo < ratio.min() and ratio.max() < hi
    # The exact expectation of a Hann periodogram: sum_l R(l) A_w(l) e^(-i theta l) dt / sum w^2,
    # R from Dryden's correlation function (exact for the sampled process, tested above).
    window = 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(segment) / segment)
    lag_window = np.correlate(window, window, 'full')            # lags -(N-1)..N-1
    lags = np.arange(-(segment - 1), segment)
    product = dryden_autocovariance(axis, np.abs(lags) * dt) * lag_window
    circular = np.zeros(2 * segment)
    circular[lags % (2 * segment)] = product                       # lag l at index l mod 2N
    spectrum = np.fft.fft(circular)                               # bin 2k: theta = 2 pi k / N
    expected = 2.0 * dt * spectrum.real[::2][bins] / np.sum(window * window)
    leakage = np.max(np.abs(expected / exact - 1.0))
    bound = 5.0 * math.sqrt(band_mean_variance_factor('hann', segment) / (segments * count))
    assert leakage < 0.2 * bound
    assert abs(ratio.mean() - 1.0) < bound + leakage


def test_the_start_is_stationary():
    """20 000 starts: each axis's mean square / sigma^2 inside chi2_R / R."""
    draws = normals(7, (20_000, 5))
    c = constants_at(0.002)
    gust = np.empty((draws.shape[0], 3))
    state = np.zeros(DRYDEN_STATE_SIZE)
    for k, draw in enumerate(draws):
        _start(state, draw, c)
        gust[k] = _gust(state, c)
    lo, hi = chi2_ratio_bounds(draws.shape[0], ALPHA)
    for axis in (U, V, W):
        assert lo < np.mean(gust[:, axis] ** 2) / SIGMA_M_S[axis] ** 2 < hi
