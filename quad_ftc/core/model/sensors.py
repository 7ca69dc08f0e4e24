"""Sensor noise models (issue 22): the IMU of PX4's Gazebo plugin and motion-capture pose noise.

No function here draws a random number: the caller passes standard normals in (float64
arrays, drawn by NumPy in keyed blocks, docs/design/realistic_world.md section 6), so the
compiled kernels, their plain source (``QUAD_FTC_NO_JIT=1``) and the node graph see the same
numbers. Every transcendental constant (sqrt, exp) is computed once, in Python, by a
``*_constants`` / ``*_sigmas`` function, and the kernels only multiply and add.

IMU, per axis and per sample period dt (PX4-SITL_gazebo-classic src/gazebo_imu_plugin.cpp,
``addNoise``; the parameters are Kalibr's, continuous-time densities):

    white:  sigma_d = N / sqrt(dt)                 ("integrating sampler", plugin line 198)
    bias:   b <- phi b + sigma_bd n,   phi = exp(-dt / tau_b),
            sigma_bd = sqrt(RW^2 tau_b / 2 (1 - exp(-2 dt / tau_b)))     (Maybeck eq. 4-114)
    meas  = truth + b + sigma_d m

a first-order Gauss-Markov bias, exactly discretised (its stationary std is RW sqrt(tau_b/2)).
The bias here starts at the turn-on draw, b_0 = sigma_on n (``imu_bias_start``), and then
walks, so the turn-on part relaxes with tau_b. Gazebo keeps its turn-on bias as a separate
constant offset and starts the walk at 0; for a flight much shorter than tau_b (1000 s
gyro, 300 s accelerometer in PX4's iris set) the two differ by the factor exp(-t / tau_b).

Pose noise (RotorPy rotorpy/sensors/external_mocap.py): a sample every 1/rate with the
per-sample std sigma = N sqrt(rate / 2) of a density N; position and body velocity additive,
attitude q_meas = q (x) exp(dphi / 2) with dphi a body-frame rotation vector.
"""

import math

import numpy as np
from quad_ftc.core.jit import jit
from quad_ftc.core.model.rotation import quaternion_normalized

# Rows of the (2, 4) IMU constants array.
GYRO, ACCEL = 0, 1
# Its columns: the white per-sample std sigma_d [unit], the bias transition phi [-], the
# bias drive per sample sigma_bd [unit] and the turn-on std sigma_on [unit]; unit rad/s on
# the gyro row, m/s^2 on the accelerometer row. All already multiplied by noise_scale.
WHITE_SIGMA, BIAS_PHI, BIAS_SIGMA, TURN_ON_SIGMA = 0, 1, 2, 3
IMU_CONSTANTS_SHAPE = (2, 4)

# The entries of ``pose_sigmas``: per-sample std of position [m], body velocity [m/s] and
# of each component of the attitude rotation vector [rad].
POSE_POSITION, POSE_VELOCITY, POSE_ATTITUDE = 0, 1, 2


def _require(condition, name, value, what):
    if not condition:
        raise ValueError(f'{name} must be {what}, got {value!r}')


def _non_negative(name, value):
    _require(math.isfinite(value) and value >= 0.0, name, value, 'finite and >= 0')


def _positive(name, value):
    _require(math.isfinite(value) and value > 0.0, name, value, 'finite and > 0')


def _imu_row(noise_density, random_walk, correlation_time_s, turn_on_sigma, noise_scale,
             dt_s, names):
    """One sensor's four constants (see the module docstring), scaled by ``noise_scale``."""
    for name, value in zip(names, (noise_density, random_walk, turn_on_sigma)):
        _non_negative(name, value)
    _positive(names[3], correlation_time_s)
    phi = math.exp(-dt_s / correlation_time_s)
    # 1 - exp(-2 dt / tau_b) as -expm1: dt / tau_b is ~1e-6 at 500 Hz, where 1 - exp loses
    # about 5 of its 16 digits.
    bias_sigma = noise_scale * math.sqrt(
        random_walk * random_walk * correlation_time_s / 2.0
        * -math.expm1(-2.0 * dt_s / correlation_time_s))
    return (noise_scale * noise_density / math.sqrt(dt_s), phi, bias_sigma,
            noise_scale * turn_on_sigma)


def imu_constants(gyro_noise_density_rad_s_rthz, gyro_random_walk_rad_s2_rthz,
                  gyro_bias_correlation_time_s, gyro_turn_on_bias_sigma_rad_s,
                  accel_noise_density_m_s2_rthz, accel_random_walk_m_s3_rthz,
                  accel_bias_correlation_time_s, accel_turn_on_bias_sigma_m_s2, noise_scale,
                  dt_s):
    """Return the IMU's discrete constants for one sample period ``dt_s``: float64 (2, 4).

    Row GYRO [rad/s], row ACCEL [m/s^2]; columns WHITE_SIGMA = N scale / sqrt(dt)
    (gazebo_imu_plugin.cpp:198), BIAS_PHI = exp(-dt / tau_b), BIAS_SIGMA =
    scale sqrt(RW^2 tau_b / 2 (1 - exp(-2 dt / tau_b))) (Maybeck 4-114; 0 when RW is 0),
    TURN_ON_SIGMA = scale sigma_on. ``noise_scale`` multiplies every density, random walk
    and turn-on sigma (a world's campaign axis). ValueError names the argument: densities,
    random walks, turn-on sigmas and the scale must be >= 0, tau_b and dt > 0 (all finite).
    """
    _non_negative('noise_scale', noise_scale)
    _positive('dt_s', dt_s)
    constants = np.empty(IMU_CONSTANTS_SHAPE, dtype=np.float64)
    constants[GYRO] = _imu_row(
        gyro_noise_density_rad_s_rthz, gyro_random_walk_rad_s2_rthz,
        gyro_bias_correlation_time_s, gyro_turn_on_bias_sigma_rad_s, noise_scale, dt_s,
        ('gyro_noise_density_rad_s_rthz', 'gyro_random_walk_rad_s2_rthz',
         'gyro_turn_on_bias_sigma_rad_s', 'gyro_bias_correlation_time_s'))
    constants[ACCEL] = _imu_row(
        accel_noise_density_m_s2_rthz, accel_random_walk_m_s3_rthz,
        accel_bias_correlation_time_s, accel_turn_on_bias_sigma_m_s2, noise_scale, dt_s,
        ('accel_noise_density_m_s2_rthz', 'accel_random_walk_m_s3_rthz',
         'accel_turn_on_bias_sigma_m_s2', 'accel_bias_correlation_time_s'))
    return constants


@jit
def imu_bias_start(bias6, normals6, constants):
    """Set the bias to its turn-on draw, in place: b_0 = sigma_on n.

    ``bias6[0:3]`` gyro [rad/s], ``bias6[3:6]`` accelerometer [m/s^2]; ``normals6`` six
    standard normals (the turn-on stream's row).
    """
    for i in range(3):
        bias6[i] = constants[GYRO, TURN_ON_SIGMA] * normals6[i]
        bias6[3 + i] = constants[ACCEL, TURN_ON_SIGMA] * normals6[3 + i]


@jit(inline=True)
def imu_bias_walk(bias6, normals6, constants):
    """Advance the bias one IMU sample period, in place: b <- phi b + sigma_bd n."""
    for i in range(3):
        bias6[i] = constants[GYRO, BIAS_PHI] * bias6[i] + constants[GYRO, BIAS_SIGMA] * normals6[i]
        bias6[3 + i] = (constants[ACCEL, BIAS_PHI] * bias6[3 + i]
                        + constants[ACCEL, BIAS_SIGMA] * normals6[3 + i])


@jit(inline=True)
def imu_measure(gyro_true_rad_s, accel_true_m_s2, bias6, white6, constants):
    """One IMU sample: truth + bias + sigma_d m, a 6-tuple (gyro x y z [rad/s], accel [m/s^2]).

    ``gyro_true_rad_s`` the body rates, ``accel_true_m_s2`` the specific force in the body
    (3-tuples); ``bias6`` as ``imu_bias_walk`` left it; ``white6`` six standard normals.
    """
    gs = constants[GYRO, WHITE_SIGMA]
    accel_sigma = constants[ACCEL, WHITE_SIGMA]
    return (gyro_true_rad_s[0] + bias6[0] + gs * white6[0],
            gyro_true_rad_s[1] + bias6[1] + gs * white6[1],
            gyro_true_rad_s[2] + bias6[2] + gs * white6[2],
            accel_true_m_s2[0] + bias6[3] + accel_sigma * white6[3],
            accel_true_m_s2[1] + bias6[4] + accel_sigma * white6[4],
            accel_true_m_s2[2] + bias6[5] + accel_sigma * white6[5])


def pose_sigmas(position_noise_density_m_rthz, velocity_noise_density_m_s_rthz,
                attitude_noise_density_rad_rthz, pose_rate_hz, noise_scale):
    """Return the per-sample stds of the pose noise: float64 (3,), [m, m/s, rad] (POSE_*).

    sigma = N sqrt(rate / 2) scale, as RotorPy's external_mocap.py turns a density into a
    per-sample std (5e-4 m/sqrt(Hz) at 100 Hz: 3.54 mm). ValueError names the argument:
    densities and scale >= 0, rate > 0 (all finite).
    """
    _non_negative('position_noise_density_m_rthz', position_noise_density_m_rthz)
    _non_negative('velocity_noise_density_m_s_rthz', velocity_noise_density_m_s_rthz)
    _non_negative('attitude_noise_density_rad_rthz', attitude_noise_density_rad_rthz)
    _positive('pose_rate_hz', pose_rate_hz)
    _non_negative('noise_scale', noise_scale)
    root = math.sqrt(pose_rate_hz / 2.0)
    return np.array([position_noise_density_m_rthz * root * noise_scale,
                     velocity_noise_density_m_s_rthz * root * noise_scale,
                     attitude_noise_density_rad_rthz * root * noise_scale], dtype=np.float64)


@jit(inline=True)
def noisy_pose(fields13, normals9, sigmas3):
    """Return the Odometry fields a motion-capture system reports: a 13-tuple.

    ``fields13`` as ``frames.state_to_odometry`` returns them (position, quaternion x y z w,
    body velocity, body rates). Position + sigma_p n[0:3]; quaternion q (x) exp(dphi / 2),
    dphi = sigma_a n[3:6] a body-frame rotation vector [rad], the exact exponential
    (sin(|dphi| / 2) dphi / |dphi|, cos(|dphi| / 2)), the product then normalised; body
    velocity + sigma_v n[6:9]; body rates unchanged (the caller puts the gyro there).

    A zero dphi is the identity rotation: q is returned as it came, not renormalised, so a
    zero sigma_a leaves the quaternion to the bit.
    """
    sp = sigmas3[POSE_POSITION]
    sv = sigmas3[POSE_VELOCITY]
    sa = sigmas3[POSE_ATTITUDE]
    qx = fields13[3]
    qy = fields13[4]
    qz = fields13[5]
    qw = fields13[6]
    dx = sa * normals9[3]
    dy = sa * normals9[4]
    dz = sa * normals9[5]
    angle = math.sqrt(dx * dx + dy * dy + dz * dz)
    if angle > 0.0:
        # sin(angle / 2) / angle has no cancellation at small angles (sin(x) ~ x to the
        # last bit): the exponential is exact at every size of dphi.
        s = math.sin(0.5 * angle) / angle
        ex = s * dx
        ey = s * dy
        ez = s * dz
        ew = math.cos(0.5 * angle)
        # q (x) e, Hamilton product (rotation.py's convention): e acts in the body frame.
        qx, qy, qz, qw = quaternion_normalized(qw * ex + qx * ew + qy * ez - qz * ey,
                                               qw * ey - qx * ez + qy * ew + qz * ex,
                                               qw * ez + qx * ey - qy * ex + qz * ew,
                                               qw * ew - qx * ex - qy * ey - qz * ez)
    return (fields13[0] + sp * normals9[0], fields13[1] + sp * normals9[1],
            fields13[2] + sp * normals9[2], qx, qy, qz, qw,
            fields13[7] + sv * normals9[6], fields13[8] + sv * normals9[7],
            fields13[9] + sv * normals9[8], fields13[10], fields13[11], fields13[12])
