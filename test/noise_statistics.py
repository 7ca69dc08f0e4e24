"""Statistics for the noise tests, numpy only: quantiles, Welch PSD, Allan deviation and EDFs.

Every tolerance the stochastic tests use comes from here, from the sample size: a chi-square
interval at a stated false-alarm probability alpha, with the degrees of freedom of the
estimator (exact for a periodogram bin of Gaussian noise, the Satterthwaite equivalent for
a quadratic form such as the Allan variance). Chi-square quantiles are Wilson-Hilferty's
approximation (good to a few 1e-3 relative for nu >= 30; the tests use nu >= 100).
"""

import math

import numpy as np
from quad_ftc.core.jit import JIT_ENABLED


def normals(seed, shape):
    """Return standard normals of a fixed seed (PCG64, as the project's streams)."""
    return np.random.Generator(np.random.PCG64(seed)).standard_normal(shape)


def compiled(kernel):
    """Return the dispatcher a test's kernel can call (numba types no Kernel object)."""
    return kernel.dispatcher() if JIT_ENABLED else kernel


def normal_quantile(p):
    """Return z with Phi(z) = p, 0 < p < 1, by bisection on math.erfc (accurate in the tails).

    The lower tail is solved directly, the upper one by symmetry: pass a small p for an
    extreme quantile rather than 1 - p, which has lost its digits.
    """
    if not 0.0 < p < 1.0:
        raise ValueError(f'p must be in (0, 1), got {p!r}')
    if p > 0.5:
        return -normal_quantile(1.0 - p)
    lo, hi = -40.0, 0.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if 0.5 * math.erfc(-mid / math.sqrt(2.0)) < p:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


def chi2_quantile_z(z, nu):
    """Return the chi-square quantile of nu degrees of freedom at the normal quantile z.

    Wilson-Hilferty: nu (1 - 2 / (9 nu) + z sqrt(2 / (9 nu)))^3.
    """
    c = 2.0 / (9.0 * nu)
    return nu * (1.0 - c + z * math.sqrt(c)) ** 3


def chi2_quantile(p, nu):
    """Return the chi-square quantile q: P(chi2_nu <= q) = p (Wilson-Hilferty)."""
    return chi2_quantile_z(normal_quantile(p), nu)


def chi2_ratio_bounds(nu, alpha):
    """Two-sided (1 - alpha) bounds of chi2_nu / nu: where an estimate / its mean must lie.

    alpha / 2 in each tail.
    """
    z = normal_quantile(0.5 * alpha)   # negative
    return chi2_quantile_z(z, nu) / nu, chi2_quantile_z(-z, nu) / nu


def window(name, n):
    """Return a length-n data window: 'boxcar' or 'hann' (periodic: bins [-1/4, 1/2, -1/4])."""
    if name == 'boxcar':
        return np.ones(n)
    if name == 'hann':
        return 0.5 - 0.5 * np.cos(2.0 * np.pi * np.arange(n) / n)
    raise ValueError(f'unknown window {name!r}')


def welch_psd(x, dt_s, segment_length, window_name='boxcar'):
    """One-sided Welch PSD of samples ``x``: (frequencies [Hz], PSD [unit^2/Hz], segments).

    Non-overlapping segments of ``segment_length`` (the remainder is dropped), each
    windowed, no detrending; PSD_k = c |X_k|^2 dt / sum(w^2) averaged over the segments, c = 2
    except at DC and Nyquist (1). So for white noise of variance s^2 the level is 2 s^2 dt,
    and with the boxcar the PSD integrates (sum PSD df) to the mean square of the data.
    """
    x = np.asarray(x, dtype=np.float64)
    segments = x.size // segment_length
    w = window(window_name, segment_length)
    frames = x[:segments * segment_length].reshape(segments, segment_length) * w
    power = np.mean(np.abs(np.fft.rfft(frames, axis=1)) ** 2, axis=0)
    psd = power * dt_s / np.sum(w * w)
    psd[1:] *= 2.0
    if segment_length % 2 == 0:
        psd[-1] /= 2.0
    return np.fft.rfftfreq(segment_length, dt_s), psd, segments


def band_mean_variance_factor(window_name, segment_length):
    """Var(mean of B adjacent PSD bins) / (Var(one bin) / B), for Gaussian white noise.

    Windowed bins are correlated: the squared coherence of bins d apart is
    r_d = |sum w^2 e^(-2 pi i n d / N)|^2 / (sum w^2)^2, and the factor is 1 + 2 sum_d r_d
    (B large). 1 for the boxcar, 35 / 18 for the Hann window (r_1 = 4/9, r_2 = 1/36).
    """
    w2 = window(window_name, segment_length) ** 2
    coherence = np.abs(np.fft.fft(w2)) ** 2 / np.sum(w2) ** 2
    return 1.0 + 2.0 * float(np.sum(coherence[1:segment_length // 2]))


def phase(y, dt_s):
    """Return the integral of rate samples ``y`` (axis 0), from 0: n + 1 phase points."""
    y = np.asarray(y, dtype=np.float64)
    x = np.zeros((y.shape[0] + 1,) + y.shape[1:])
    np.cumsum(y * dt_s, axis=0, out=x[1:])
    return x


def overlapping_allan_variance(y, dt_s, m):
    """Overlapping Allan variance of rate samples ``y`` (axis 0) at tau = m dt.

    AVAR(tau) = sum_i (x_{i+2m} - 2 x_{i+m} + x_i)^2 / (2 tau^2 (N - 2m)), x the phase
    (N = n + 1 points): IEEE Std 952 / Riley, NIST SP 1065 eq. 11. ``y`` (n,) or
    (n, channels): one value per channel; ``m`` an int, or a sequence of them (then one row
    per m, the phase integrated once).
    """
    y = np.asarray(y, dtype=np.float64)
    x = phase(y - np.mean(y, axis=0), dt_s)   # removing the mean changes no difference
    rows = []
    for size in np.atleast_1d(m):
        size = int(size)
        d = x[2 * size:] - 2.0 * x[size:-size] + x[:-2 * size]
        tau = size * dt_s
        rows.append(np.mean(d * d, axis=0) / (2.0 * tau * tau))
    return rows[0] if np.ndim(m) == 0 else np.array(rows)


def overlapping_allan_deviation(y, dt_s, m):
    """Return the square root of ``overlapping_allan_variance``."""
    return np.sqrt(overlapping_allan_variance(y, dt_s, m))


def allan_theory(spectrum, m, n_samples):
    """Return (expected AVAR, equivalent degrees of freedom) of the overlapping estimator.

    ``spectrum``: the rate process's two-sided discrete-time spectrum on the grid
    theta_j = 2 pi j / L, j = 0..L-1 (so its autocovariance is R(l) = mean_j S_j e^(i theta_j l));
    L must exceed the correlation length several times over (the grid's circular aliasing).
    The estimator averages M = n - 2m + 1 squares of e_i = (sum of window 2 - sum of window 1)
    / (m sqrt 2), a linear filter g of the rate: E = rho_e(0) and
    Var = (2 / M) sum_{|l| < M} (1 - |l| / M) rho_e(l)^2 (Gaussian process), with rho_e the
    inverse DFT of |G|^2 S. EDF = 2 E^2 / Var, with which AVAR_hat / E ~ chi2_edf / edf.
    """
    spectrum = np.asarray(spectrum, dtype=np.float64)
    size = spectrum.size
    g = np.concatenate([-np.ones(m), np.ones(m)]) / (m * math.sqrt(2.0))
    response = np.abs(np.fft.rfft(g, size)) ** 2
    # S is real and even (S_j = S_(L-j)): its half spectrum gives rho by the inverse real DFT.
    rho = np.fft.irfft(response * spectrum[:size // 2 + 1], size)
    count = n_samples - 2 * m + 1
    lags = np.minimum(np.arange(size), size - np.arange(size))   # |l| of each circular lag
    weight = np.clip(1.0 - lags / count, 0.0, None)
    variance = 2.0 / count * float(np.sum(weight * rho * rho))
    expected = float(rho[0])
    return expected, 2.0 * expected * expected / variance


def ar1_spectrum(phi, drive_sigma, size):
    """Two-sided spectrum of b <- phi b + drive_sigma n on ``allan_theory``'s grid."""
    theta = 2.0 * np.pi * np.arange(size) / size
    return drive_sigma ** 2 / (1.0 - 2.0 * phi * np.cos(theta) + phi * phi)


def gauss_markov_allan_variance(random_walk, correlation_time_s, tau_s):
    """AVAR of a first-order Gauss-Markov rate driven by white noise of density K.

    sigma^2(tau) = (K^2 tau_b^2 / tau) [1 - (tau_b / 2 tau)(3 - 4 e^(-tau/tau_b)
    + e^(-2 tau/tau_b))] (IEEE Std 952 annex C; the design's section 9), -> K^2 tau / 3 for
    tau << tau_b (rate random walk).
    """
    tb = correlation_time_s
    r = tau_s / tb
    return (random_walk ** 2 * tb * tb / tau_s
            * (1.0 - (3.0 - 4.0 * math.exp(-r) + math.exp(-2.0 * r)) / (2.0 * r)))
