"""The IMU and pose-noise models (quad_ftc.core.model.sensors) against their statistics.

Fixed seeds, and every tolerance derived from the sample size at a stated false-alarm
probability (noise_statistics): white noise by its Welch PSD (level 2 N^2 scale^2), the bias
by its Allan deviation against the Gauss-Markov formula, the turn-on bias and the pose noise
by chi-square bounds on their sample variances. Constants are checked against the formulas
evaluated by hand (decimal arithmetic at 40 digits), on PX4's iris set before 2025-03
(PX4-SITL_gazebo-classic models/iris/iris.sdf.jinja@75781141:571-578, the design's section 1).
"""

from decimal import Decimal, localcontext
import math

from noise_statistics import (allan_theory, ar1_spectrum, chi2_ratio_bounds, compiled,
                              gauss_markov_allan_variance, normals, overlapping_allan_variance,
                              welch_psd)
import numpy as np
import pytest
from quad_ftc.core.jit import jit, source
from quad_ftc.core.model.frames import state_to_odometry
from quad_ftc.core.model.sensors import (ACCEL, BIAS_PHI, BIAS_SIGMA, GYRO, imu_bias_start,
                                         imu_bias_walk, imu_constants, imu_measure,
                                         noisy_pose, POSE_ATTITUDE, POSE_POSITION, pose_sigmas,
                                         POSE_VELOCITY, TURN_ON_SIGMA, WHITE_SIGMA)

ALPHA = 1e-6   # false-alarm probability of each statistical check

# PX4 iris until 2025-03 (units in the names of imu_constants' arguments).
IRIS = {'gyro_noise_density_rad_s_rthz': 1.8665e-4, 'gyro_random_walk_rad_s2_rthz': 3.8785e-5,
        'gyro_bias_correlation_time_s': 1000.0, 'gyro_turn_on_bias_sigma_rad_s': 0.0087,
        'accel_noise_density_m_s2_rthz': 1.86e-3, 'accel_random_walk_m_s3_rthz': 6.0e-3,
        'accel_bias_correlation_time_s': 300.0, 'accel_turn_on_bias_sigma_m_s2': 0.196}
DENSITY = (IRIS['gyro_noise_density_rad_s_rthz'], IRIS['accel_noise_density_m_s2_rthz'])
RANDOM_WALK = (IRIS['gyro_random_walk_rad_s2_rthz'], IRIS['accel_random_walk_m_s3_rthz'])
CORRELATION_S = (IRIS['gyro_bias_correlation_time_s'], IRIS['accel_bias_correlation_time_s'])
SENSORS = ((GYRO, slice(0, 3)), (ACCEL, slice(3, 6)))
IMU_DT_S = 1.0 / 500.0            # the attitude rate, = the IMU rate in a world


def iris_constants(noise_scale=1.0, dt_s=IMU_DT_S, **changes):
    return imu_constants(**{**IRIS, **changes}, noise_scale=noise_scale, dt_s=dt_s)


_walk = compiled(imu_bias_walk)
_measure = compiled(imu_measure)
_noisy_pose = compiled(noisy_pose)


@jit
def _measure_series(gyro_true, accel_true, bias6, white, constants, out):
    """Row k of ``out``: imu_measure with ``white[k]``, the bias held."""
    for k in range(white.shape[0]):
        sample = _measure(gyro_true, accel_true, bias6, white[k], constants)
        for i in range(6):
            out[k, i] = sample[i]


@jit
def _bias_series(bias6, drive, constants, out):
    """Row k of ``out``: the bias after k + 1 walks, the k-th with ``drive[k]``."""
    for k in range(drive.shape[0]):
        _walk(bias6, drive[k], constants)
        for i in range(6):
            out[k, i] = bias6[i]


@jit
def _pose_series(fields13, draws, sigmas3, out):
    """Row k of ``out``: noisy_pose of ``fields13`` with ``draws[k]``."""
    for k in range(draws.shape[0]):
        pose = _noisy_pose(fields13, draws[k], sigmas3)
        for i in range(13):
            out[k, i] = pose[i]


def white_errors(constants, seed, n):
    """Return meas - truth of n IMU samples with zero bias: only the white noise is left."""
    gyro_true = (0.3, -0.2, 0.1)
    accel_true = (0.5, -0.4, 9.81)
    out = np.empty((n, 6))
    _measure_series(gyro_true, accel_true, np.zeros(6), normals(seed, (n, 6)), constants, out)
    return out - np.array(gyro_true + accel_true)


# -- constants --------------------------------------------------------------------------------

def _by_hand(density, random_walk, tau_s, turn_on, scale, dt_s):
    """Return the four constants in 40-digit decimal arithmetic, from the formulas' text."""
    with localcontext() as ctx:
        ctx.prec = 40
        n, rw, tau, on, k, dt = (Decimal(repr(v)) for v in (density, random_walk, tau_s,
                                                            turn_on, scale, dt_s))
        white = n * k / dt.sqrt()
        phi = (-dt / tau).exp()
        bias = k * (rw * rw * tau / 2 * (1 - (-2 * dt / tau).exp())).sqrt()
        return [float(white), float(phi), float(bias), float(k * on)]


@pytest.mark.parametrize('scale, dt_s', [(1.0, IMU_DT_S), (2.0, IMU_DT_S), (1.0, 0.004)])
def test_imu_constants_are_the_formulas_by_hand(scale, dt_s):
    c = iris_constants(scale, dt_s)
    assert c.shape == (2, 4) and c.dtype == np.float64
    for row, sensor in ((GYRO, 'gyro'), (ACCEL, 'accel')):
        unit = 'rad_s' if sensor == 'gyro' else 'm_s2'
        walk_unit = 'rad_s2' if sensor == 'gyro' else 'm_s3'
        expected = _by_hand(IRIS[f'{sensor}_noise_density_{unit}_rthz'],
                            IRIS[f'{sensor}_random_walk_{walk_unit}_rthz'],
                            IRIS[f'{sensor}_bias_correlation_time_s'],
                            IRIS[f'{sensor}_turn_on_bias_sigma_{unit}'], scale, dt_s)
        np.testing.assert_allclose(c[row], expected, rtol=4e-16, atol=0.0)


def test_imu_constants_of_the_iris_at_500_hz_in_round_numbers():
    c = iris_constants()
    # gyro: 1.8665e-4 * sqrt(500) = 4.174e-3 rad/s per sample (design section 2.6 quotes
    # 4.17e-3); bias drive sqrt(RW^2 dt) to first order; turn-on 0.0087 rad/s.
    assert c[GYRO, WHITE_SIGMA] == pytest.approx(4.17362e-3, rel=1e-5)
    assert c[GYRO, BIAS_PHI] == pytest.approx(1.0 - 2e-6 + 2e-12, rel=1e-15)   # e^-x, x = 2e-6
    assert c[GYRO, BIAS_SIGMA] == pytest.approx(3.8785e-5 * math.sqrt(IMU_DT_S), rel=1e-5)
    assert c[GYRO, TURN_ON_SIGMA] == 0.0087
    assert c[ACCEL, WHITE_SIGMA] == pytest.approx(4.15909e-2, rel=1e-5)
    assert c[ACCEL, TURN_ON_SIGMA] == 0.196


def test_zero_random_walk_gives_zero_bias_drive_and_a_walk_that_only_decays():
    c = iris_constants(gyro_random_walk_rad_s2_rthz=0.0, accel_random_walk_m_s3_rthz=0.0)
    assert c[GYRO, BIAS_SIGMA] == 0.0 and c[ACCEL, BIAS_SIGMA] == 0.0
    bias = np.arange(1.0, 7.0)
    imu_bias_walk(bias, normals(1, 6), c)
    np.testing.assert_array_equal(bias[:3], np.arange(1.0, 4.0) * c[GYRO, BIAS_PHI])
    np.testing.assert_array_equal(bias[3:], np.arange(4.0, 7.0) * c[ACCEL, BIAS_PHI])


@pytest.mark.parametrize('name, value', [
    ('gyro_bias_correlation_time_s', 0.0), ('accel_bias_correlation_time_s', -300.0),
    ('gyro_bias_correlation_time_s', math.inf), ('gyro_noise_density_rad_s_rthz', -1e-4),
    ('accel_random_walk_m_s3_rthz', math.nan), ('accel_turn_on_bias_sigma_m_s2', -0.1),
    ('noise_scale', -1.0), ('dt_s', 0.0)])
def test_bad_imu_parameters_raise_naming_the_argument(name, value):
    arguments = {**IRIS, 'noise_scale': 1.0, 'dt_s': IMU_DT_S, name: value}
    with pytest.raises(ValueError, match=name):
        imu_constants(**arguments)


def test_measure_adds_truth_bias_and_scaled_white_in_that_order():
    c = iris_constants()
    bias = normals(2, 6) * 1e-2
    white = normals(3, 6)
    gyro_true, accel_true = (0.1, 0.2, -0.3), (0.0, 1.0, 9.81)
    sample = imu_measure(gyro_true, accel_true, bias, white, c)
    truth = gyro_true + accel_true
    sigma = [c[GYRO, WHITE_SIGMA]] * 3 + [c[ACCEL, WHITE_SIGMA]] * 3
    assert sample == tuple(float(truth[i] + bias[i] + sigma[i] * white[i]) for i in range(6))


def test_compiled_imu_and_pose_kernels_are_their_plain_source_to_the_bit():
    c = iris_constants()
    bias = np.zeros(6)
    imu_bias_start(bias, normals(4, 6), c)
    plain = bias.copy()
    source(imu_bias_start)(plain, normals(4, 6), c)
    np.testing.assert_array_equal(bias, plain)
    drive = normals(5, 6)
    imu_bias_walk(bias, drive, c)
    source(imu_bias_walk)(plain, drive, c)
    np.testing.assert_array_equal(bias, plain)
    white = normals(6, 6)
    assert (imu_measure((0.1, 0.2, 0.3), (0.0, 0.0, 9.8), bias, white, c)
            == source(imu_measure)((0.1, 0.2, 0.3), (0.0, 0.0, 9.8), bias, white, c))
    sigmas = pose_sigmas(5e-4, 1e-3, 5e-4, 100.0, 3.0)
    fields = state_to_odometry(np.array([0.3, -1.0, 2.0, 0.2, -0.4, 2.5, 1.0, -0.5, 0.2,
                                         0.3, 0.1, -2.0]))
    for draw in normals(7, (200, 9)):
        compiled_pose = noisy_pose(fields, draw, sigmas)
        plain_pose = source(noisy_pose)(fields, draw, sigmas)
        assert np.array(compiled_pose).tobytes() == np.array(plain_pose).tobytes()


# -- (1) white noise: Welch PSD --------------------------------------------------------------

@pytest.mark.parametrize('scale, seed', [(1.0, 11), (2.0, 12)])
def test_white_noise_psd_is_2_n2_scale2_in_band_and_in_every_bin(scale, seed):
    """Design section 9: 1e5 samples at 500 Hz, boxcar Welch of 1024 (K = 97 segments).

    Band 5-250 Hz (B = 501 bins, Nyquist left out): the band mean within 5 / sqrt(K B)
    (2.3 %; one bin's relative std is 1 / sqrt(K)), each bin inside the chi2_2K / 2K
    interval at alpha = 1e-6 / B. Gyro and accelerometer, each axis.
    """
    c = iris_constants(scale)
    errors = white_errors(c, seed, 100_000)
    worst = 0.0
    for row, columns in SENSORS:
        level = 2.0 * DENSITY[row] ** 2 * scale ** 2   # one-sided, [unit^2 / Hz]
        for axis in range(columns.start, columns.stop):
            f, psd, segments = welch_psd(errors[:, axis], IMU_DT_S, 1024)
            band = (f >= 5.0) & (f < 250.0)
            ratio = psd[band] / level
            bins = ratio.size
            assert segments == 97 and bins == 501
            assert abs(ratio.mean() - 1.0) < 5.0 / math.sqrt(segments * bins)
            lo, hi = chi2_ratio_bounds(2 * segments, ALPHA / bins)
            assert lo < ratio.min() and ratio.max() < hi
            worst = max(worst, abs(ratio.mean() - 1.0))
    assert worst > 0.0   # the noise is there


# -- (2) Allan deviation: the bias alone, the white alone ------------------------------------

BIAS_DT_S = 0.1
BIAS_SAMPLES = 2 ** 22
ALLAN_TAUS_S = (1.0, 10.0, 100.0)


ALLAN_MS = [round(tau / BIAS_DT_S) for tau in ALLAN_TAUS_S]


@pytest.fixture(scope='module')
def bias_allan():
    """Walk the bias alone at dt 0.1 s, started stationary, 2^22 samples (4.2e5 s).

    Returns the constants and, per sensor, the overlapping AVAR at ALLAN_TAUS_S averaged
    over its three axes (the series itself, 200 MB, is not kept).
    """
    c = iris_constants(dt_s=BIAS_DT_S)
    draws = normals(21, (BIAS_SAMPLES + 1, 6))
    stationary = np.repeat([RANDOM_WALK[GYRO] * math.sqrt(CORRELATION_S[GYRO] / 2.0),
                            RANDOM_WALK[ACCEL] * math.sqrt(CORRELATION_S[ACCEL] / 2.0)], 3)
    bias = stationary * draws[0]
    series = np.empty((BIAS_SAMPLES, 6))
    _bias_series(bias, draws[1:], c, series)
    del draws
    return c, {row: overlapping_allan_variance(series[:, columns], BIAS_DT_S,
                                               ALLAN_MS).mean(axis=1)
               for row, columns in SENSORS}


def test_bias_allan_deviation_is_the_gauss_markov_formula(bias_allan):
    """Overlapping ADEV at tau = 1, 10, 100 s against (K^2 tau_b^2 / tau)[1 - ...].

    The three axes of a sensor averaged. The bound is the estimator's chi-square interval
    with its equivalent degrees of freedom, computed from the process's exact discrete
    spectrum (noise_statistics.allan_theory): at 100 s, EDF ~ 3 x 3.9e3, ADEV within about
    +-3.2 % (+-5.5 % for one axis: the design's "about 6 %"). The formula is for the
    continuous process; the sampled one's exact AVAR exceeds it by about 1 / (2 m^2)
    (m = tau / dt; 0.5 % at 1 s), checked here too and added to the bound.
    """
    c, measured = bias_allan
    for row, _ in SENSORS:
        spectrum = ar1_spectrum(c[row, BIAS_PHI], c[row, BIAS_SIGMA], 2 ** 18)
        for tau, m, avar in zip(ALLAN_TAUS_S, ALLAN_MS, measured[row]):
            formula = gauss_markov_allan_variance(RANDOM_WALK[row], CORRELATION_S[row], tau)
            exact, edf = allan_theory(spectrum, m, BIAS_SAMPLES)
            # 1 / (2 m^2) for the rate random walk; up to 1.3 times that here, where
            # tau / tau_b reaches 1/3 (the exact value is computed): bounded by 1 / m^2.
            sampling = 1.0 / (m * m)
            assert 0.0 < exact / formula - 1.0 <= sampling
            lo, hi = chi2_ratio_bounds(3.0 * edf, ALPHA)
            assert lo < avar / exact < hi
            assert math.sqrt(lo) < math.sqrt(avar / formula) < math.sqrt(hi * (1.0 + sampling))


def test_bias_allan_slope_is_one_half_where_the_bias_is_a_random_walk(bias_allan):
    # tau = 1-10 s << tau_b (300, 1000 s): rate random walk, ADEV ~ K sqrt(tau / 3).
    _, measured = bias_allan
    for row, _ in SENSORS:
        slope = 0.5 * math.log10(measured[row][1] / measured[row][0])
        assert slope == pytest.approx(0.5, abs=0.03)


def test_white_allan_deviation_is_n_over_sqrt_tau_with_slope_minus_one_half():
    """1e6 white samples at 500 Hz (bias 0): ADEV = N / sqrt(tau), exactly for white noise.

    tau = 0.01, 0.1, 1 s; bounds from the estimator's EDF (3 axes pooled).
    """
    c = iris_constants()
    n = 1_000_000
    errors = white_errors(c, 31, n)
    taus = (0.01, 0.1, 1.0)
    ms = [round(tau / IMU_DT_S) for tau in taus]
    for row, columns in SENSORS:
        avar = overlapping_allan_variance(errors[:, columns], IMU_DT_S, ms).mean(axis=1)
        flat = np.full(2 ** 12, c[row, WHITE_SIGMA] ** 2)
        for tau, m, value in zip(taus, ms, avar):
            expected, edf = allan_theory(flat, m, n)
            assert expected == pytest.approx(DENSITY[row] ** 2 / tau, rel=1e-12)
            lo, hi = chi2_ratio_bounds(3.0 * edf, ALPHA)
            assert lo < value / expected < hi
        slope = 0.5 * math.log10(avar[1] / avar[0])
        assert slope == pytest.approx(-0.5, abs=0.03)


# -- (3) turn-on bias ------------------------------------------------------------------------

@pytest.mark.parametrize('scale', [1.0, 2.0])
def test_turn_on_bias_std_is_sigma_on_times_scale(scale):
    """20 000 draws: sum b^2 / (3 R sigma^2) ~ chi2_3R / 3R (mean 0 known), per sensor."""
    c = iris_constants(scale)
    draws = normals(41, (20_000, 6))
    start = compiled(imu_bias_start)
    biases = np.empty_like(draws)
    for k, draw in enumerate(draws):
        start(biases[k], draw, c)
    for row, columns in SENSORS:
        sigma = scale * (IRIS['gyro_turn_on_bias_sigma_rad_s'] if row == GYRO
                         else IRIS['accel_turn_on_bias_sigma_m_s2'])
        values = biases[:, columns]
        lo, hi = chi2_ratio_bounds(values.size, ALPHA)
        assert lo < np.mean(values * values) / sigma ** 2 < hi
    # The start is a product, nothing else: b = sigma_on n exactly.
    np.testing.assert_array_equal(biases[:, :3], c[GYRO, TURN_ON_SIGMA] * draws[:, :3])


def test_zero_turn_on_sigma_starts_the_bias_at_zero():
    c = iris_constants(gyro_turn_on_bias_sigma_rad_s=0.0, accel_turn_on_bias_sigma_m_s2=0.0)
    bias = np.full(6, 7.0)
    imu_bias_start(bias, np.abs(normals(42, 6)), c)
    assert bias.tobytes() == np.zeros(6).tobytes()


# -- (5) pose noise --------------------------------------------------------------------------

POSE_STATE = np.array([0.4, -1.2, 2.0, 0.25, -0.35, 2.6, 1.5, -0.7, 0.3, 0.4, -0.2, 1.1])


def _quaternion_product(a, b):
    """Return a (x) b for (n, 4) arrays of (x, y, z, w), from the definition."""
    ax, ay, az, aw = a.T
    bx, by, bz, bw = b.T
    return np.column_stack([aw * bx + ax * bw + ay * bz - az * by,
                            aw * by - ax * bz + ay * bw + az * bx,
                            aw * bz + ax * by - ay * bx + az * bw,
                            aw * bw - ax * bx - ay * by - az * bz])


def _rotation_vector(q):
    """Return the log map of unit quaternions (n, 4) with w > 0: angle * axis [rad]."""
    vector = q[:, :3]
    sine = np.linalg.norm(vector, axis=1)
    angle = 2.0 * np.arctan2(sine, q[:, 3])
    return vector * (angle / sine)[:, None]


def _matrix(q):
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def test_pose_sigmas_are_rotorpys_densities_times_sqrt_half_the_rate():
    # RotorPy Sandbox at 100 Hz: 3.54 mm, 7.07 mm/s, 3.54 mrad (design section 1).
    sigmas = pose_sigmas(5e-4, 1e-3, 5e-4, 100.0, 1.0)
    assert sigmas.dtype == np.float64 and sigmas.shape == (3,)
    np.testing.assert_allclose(sigmas, [5e-4 * math.sqrt(50.0), 1e-3 * math.sqrt(50.0),
                                        5e-4 * math.sqrt(50.0)], rtol=1e-15)
    assert sigmas[POSE_POSITION] == pytest.approx(3.5355e-3, rel=1e-4)
    np.testing.assert_array_equal(pose_sigmas(5e-4, 1e-3, 5e-4, 100.0, 2.0), 2.0 * sigmas)
    for name, arguments in (('pose_rate_hz', (5e-4, 1e-3, 5e-4, 0.0, 1.0)),
                            ('position_noise_density_m_rthz', (-5e-4, 1e-3, 5e-4, 100.0, 1.0)),
                            ('noise_scale', (5e-4, 1e-3, 5e-4, 100.0, -2.0))):
        with pytest.raises(ValueError, match=name):
            pose_sigmas(*arguments)


@pytest.fixture(scope='module')
def pose_draws():
    """Draw 20 000 noisy poses of one state at RotorPy's densities, noise scale 3."""
    fields = state_to_odometry(POSE_STATE)
    sigmas = pose_sigmas(5e-4, 1e-3, 5e-4, 100.0, 3.0)
    draws = normals(51, (20_000, 9))
    out = np.empty((draws.shape[0], 13))
    _pose_series(fields, draws, sigmas, out)
    return np.array(fields), sigmas, draws, out


def test_noisy_pose_is_unit_quaternion_with_body_frame_rotation_vector(pose_draws):
    fields, sigmas, draws, out = pose_draws
    q = np.tile(fields[3:7], (out.shape[0], 1))
    q_meas = out[:, 3:7]
    assert np.max(np.abs(np.linalg.norm(q_meas, axis=1) - 1.0)) < 4e-16
    # q^-1 (x) q_meas is exp(dphi / 2): its log is the drawn rotation vector.
    conjugate = q * np.array([-1.0, -1.0, -1.0, 1.0])
    dphi = _rotation_vector(_quaternion_product(conjugate, q_meas))
    np.testing.assert_allclose(dphi, sigmas[POSE_ATTITUDE] * draws[:, 3:6], rtol=0.0,
                               atol=1e-14)
    # Body frame: R_meas = R Rodrigues(dphi) (the perturbation after the rotation).
    for k in range(5):
        v = sigmas[POSE_ATTITUDE] * draws[k, 3:6]
        angle = np.linalg.norm(v)
        skew = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]]) / angle
        rodrigues = np.eye(3) + math.sin(angle) * skew + (1.0 - math.cos(angle)) * skew @ skew
        np.testing.assert_allclose(_matrix(q_meas[k]), _matrix(fields[3:7]) @ rodrigues,
                                   rtol=0.0, atol=2e-15)


def test_noisy_pose_angle_has_the_chi3_scale_and_position_velocity_their_sigmas(pose_draws):
    """Mean |dphi|^2 = 3 sigma_a^2; position and velocity mean squares sigma^2 (chi2_3R)."""
    fields, sigmas, _, out = pose_draws
    rows = out.shape[0]
    lo, hi = chi2_ratio_bounds(3 * rows, ALPHA)
    q = np.tile(fields[3:7], (rows, 1))
    relative = _quaternion_product(q * np.array([-1.0, -1.0, -1.0, 1.0]), out[:, 3:7])
    angle = 2.0 * np.arctan2(np.linalg.norm(relative[:, :3], axis=1), relative[:, 3])
    assert lo < np.mean(angle * angle) / (3.0 * sigmas[POSE_ATTITUDE] ** 2) < hi
    for columns, sigma in ((slice(0, 3), sigmas[POSE_POSITION]),
                           (slice(7, 10), sigmas[POSE_VELOCITY])):
        error = out[:, columns] - fields[columns]
        assert lo < np.mean(error * error) / sigma ** 2 < hi
    # The body rates are the caller's (it puts the gyro there): untouched, to the bit.
    assert out[:, 10:13].tobytes() == np.tile(fields[10:13], (rows, 1)).tobytes()


def test_zero_sigmas_leave_every_field_to_the_bit():
    """Sigma 0: q comes back as it came (the zero rotation is not renormalised).

    x + 0 * n is x for every x but -0.0, which becomes +0.0 when n > 0 (IEEE: -0.0 + +0.0 is
    +0.0): equal as numbers, not as bytes. Every field of a generic state is nonzero.
    """
    fields = state_to_odometry(POSE_STATE)
    assert all(value != 0.0 for value in fields)
    for draw in normals(61, (50, 9)):
        noisy = noisy_pose(fields, draw, np.zeros(3))
        assert np.array(noisy).tobytes() == np.array(fields).tobytes()
    signed_zero = (-0.0,) + tuple(fields[1:])
    plus = noisy_pose(signed_zero, np.ones(9), np.zeros(3))
    assert plus[0] == 0.0 and math.copysign(1.0, plus[0]) == 1.0
    minus = noisy_pose(signed_zero, -np.ones(9), np.zeros(3))
    assert math.copysign(1.0, minus[0]) == -1.0


def test_tiny_and_large_rotations_are_the_exact_exponential():
    fields = state_to_odometry(POSE_STATE)
    # 1e-150 rad a component (its square still a normal float): sin(x) / x has no
    # cancellation, so the product is q to rounding, renormalised.
    tiny = noisy_pose(fields, np.array([0.0, 0.0, 0.0, 1.0, -2.0, 0.5, 0.0, 0.0, 0.0]),
                      np.array([0.0, 0.0, 1e-150]))
    np.testing.assert_allclose(tiny[3:7], fields[3:7], rtol=0.0, atol=2e-16)
    assert abs(math.sqrt(sum(v * v for v in tiny[3:7])) - 1.0) < 4e-16
    # 3 rad about body x: far from small; the rotation q (x) (sin 1.5, 0, 0, cos 1.5).
    big = noisy_pose(fields, np.array([0.0, 0.0, 0.0, 3.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
                     np.array([0.0, 0.0, 1.0]))
    half = np.array([[math.sin(1.5), 0.0, 0.0, math.cos(1.5)]])
    np.testing.assert_allclose(big[3:7], _quaternion_product(np.array([fields[3:7]]), half)[0],
                               rtol=0.0, atol=1e-15)
