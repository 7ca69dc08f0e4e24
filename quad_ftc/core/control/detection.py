"""Fault detection and isolation: each rotor's effectiveness from the IMU and the commands.

Nothing here reads the true fault. The detector knows what a controller may know: the
vehicle model (the flight's plant model, ``paper`` or ``rigid_body``, as the controllers
know d_i) and the world file's rotor time constants and delays (``world``), never the
fault. Each attitude tick [t_{k-1}, t_k) it compares two wrenches, INDI-style (Sun et al.
2018, "Incremental Nonlinear Fault-Tolerant Control of a Quadrotor with Complete Loss of Two
Opposing Rotors"; Smeur et al. 2016, "Adaptive incremental nonlinear dynamic inversion for
attitude control of micro air vehicles": the measured angular acceleration and the modelled
input pass through the same low-pass filter, so the two stay synchronised):

- measured, from the IMU (gyro and accelerometer of the world's sample at t_k, undelayed as
  a rate loop reads it) and the measured odometry (attitude and velocity, delayed):

      T   = m (a_z,k-1 + a_z,k) / 2 + (K v) . n - b_T                    thrust along body z
      tau = I (w_k - w_k-1) / dt + w x (I w) + w x (Jr Omega e3) + K_r w   (mid-tick)

  (Newton-Euler in the gyro's body rates for either plant: ``measured_wrench`` says why);
  b_T is a slow estimate of the accelerometer's bias (frozen in alarm); in the
  ideal world (no IMU) the tick's change of the odometry's velocity and rates instead;
- modelled, from the rotor commands through the world's rotor model: the command that acts
  over the tick (the world's command delay), its speed sqrt(F / b) and the first-order lag
  on rotor speed with the world's spin-up and spin-down time constants (as the plant,
  core/model/rotors.py), F_i = b w_i^2 averaged over the tick exactly.

The inverse mixer turns the measured (T, tau) into the thrust each rotor delivered, f_i;
both f_i and the modelled F_i go through the same second-order Butterworth low-pass
(``filter_cutoff_hz``), and f_i = e_i F_i (eq. 5) is fitted by exponentially weighted
least squares per rotor,

    e_i = sum_j lambda^(k-j) f_i,j F_i,j / sum_j lambda^(k-j) F_i,j^2,  lambda = exp(-dt / tau_e)

starting from a healthy prior (e_i = 1), with a small pseudo-measurement of the current
estimate each tick so that a rotor switched off keeps its estimate. The fault's sign
pattern is the isolation: a lost rotor's f_i falls while the others' do not.

A rotor is in alarm when its loss 1 - e_i exceeds the alarm threshold for ``persistence_s``
(hysteresis: it clears below half of that); the threshold is the larger of ``alarm_loss``
and ``threshold_sigmas`` x the standard deviation the IMU's white noise gives the estimate
of a healthy hovering rotor (``effectiveness_noise_sigma``, from the world's noise
densities), scaled by F_hover / F_rms,i: the fit divides the noise by the rotor's recent rms
modelled thrust, so a rotor the law has been commanding low (yaw chattering in a waypoint
step: 0.1-0.3 N) reads noisier (without the scaling, 0.85 on a healthy rotor in case 3's 25
s step, px4_sitl). A rotor is at or near total loss when e_i stays below
``total_loss_effectiveness``. PX4's motor-failure detector compares each ESC's current with
a model of the current its command should draw (docs.px4.io, "Offline Motor Failure
Replay"): it needs ESC telemetry and says failed or not; this needs only the IMU and says
how much thrust is left.
"""

from dataclasses import dataclass
import functools
import math

import numpy as np
from quad_ftc.core.jit import jit
from quad_ftc.core.model.dynamics import allocate, clamp_thrust, plant_constants
from quad_ftc.core.model.rotation import (body_rates_to_euler_rates, body_z, euler_to_matrix,
                                          euler_trig, quaternion_to_matrix, rotate)
from quad_ftc.core.model.rotors import delayed_command

PLANT_MODELS = ('paper', 'rigid_body')
# Each tick also "measures" the current estimate with the weight of a command of this size:
# negligible against a real command, it keeps the fit from dividing noise by a rotor that is
# (nearly) off (a 1e-4 N error on a 1e-3 N command would read as a 10 % loss).
_REGULARISING_COMMAND_N = 0.1


@dataclass(frozen=True)
class DetectorParams:
    """The detector's tuning (``config/active_ftc.yaml``)."""

    time_constant_s: float = 0.01        # tau_e, memory of the least-squares fit
    alarm_loss: float = 0.05             # floor of the alarm threshold on 1 - e_i
    total_loss_effectiveness: float = 0.35  # e_i below this (held): at or near total loss
    persistence_s: float = 0.01          # how long a condition must hold
    filter_cutoff_hz: float = 25.0       # the measured and modelled thrusts' low-pass
    threshold_sigmas: float = 8.0        # alarm threshold >= this x the noise's sigma
    accel_bias_time_constant_s: float = 1.0   # memory of the thrust-bias estimate b_T


@dataclass(frozen=True)
class DetectorWorld:
    """What the detector knows of the world: rotor model, delays, IMU noise densities."""

    rotor_time_constant_up_s: float = 0.0     # 0: the thrust follows the command at once
    rotor_time_constant_down_s: float = 0.0
    command_delay_ticks: int = 0
    measurement_delay_ticks: int = 0          # the odometry's delay [attitude ticks]
    has_imu: bool = False
    gyro_noise_density_rad_s_rthz: float = 0.0
    accel_noise_density_m_s2_rthz: float = 0.0


def detector_world(world, attitude_rate_hz, noise_scale=None):
    """Return the DetectorWorld of a World (core/sim/world.py); None: the ideal world's."""
    if world is None:
        return DetectorWorld()
    rotors = world.rotors
    imu = world.imu
    scale = world.noise_scale if noise_scale is None else noise_scale
    return DetectorWorld(
        0.0 if rotors is None else rotors['time_constant_up_s'],
        0.0 if rotors is None else rotors['time_constant_down_s'],
        world.command_delay_ticks, world.measurement_delay_ticks(attitude_rate_hz),
        imu is not None,
        0.0 if imu is None else scale * imu['gyro_noise_density_rad_s_rthz'],
        0.0 if imu is None else scale * imu['accel_noise_density_m_s2_rthz'])


def butterworth2(cutoff_hz, dt_s):
    """Return (b0, b1, b2, a1, a2) of a second-order Butterworth low-pass (bilinear, prewarped).

    y_k = b0 u_k + b1 u_k-1 + b2 u_k-2 - a1 y_k-1 - a2 y_k-2; unit gain at 0 Hz.
    """
    if not 0.0 < cutoff_hz < 0.5 / dt_s:
        raise ValueError(f'filter cutoff must be in (0, {0.5 / dt_s:g}) Hz (Nyquist), '
                         f'got {cutoff_hz!r}')
    k = math.tan(math.pi * cutoff_hz * dt_s)
    norm = 1.0 + math.sqrt(2.0) * k + k * k
    b0 = k * k / norm
    return (b0, 2.0 * b0, b0, 2.0 * (k * k - 1.0) / norm,
            (1.0 - math.sqrt(2.0) * k + k * k) / norm)


def _impulse_response(coefficients, n):
    b0, b1, b2, a1, a2 = coefficients
    h = np.zeros(n)
    u = np.zeros(n)
    u[0] = 1.0
    for k in range(n):
        h[k] = (b0 * u[k] + (b1 * u[k - 1] if k >= 1 else 0.0)
                + (b2 * u[k - 2] if k >= 2 else 0.0)
                - (a1 * h[k - 1] if k >= 1 else 0.0) - (a2 * h[k - 2] if k >= 2 else 0.0))
    return h


@functools.lru_cache(maxsize=64)   # a pure function of frozen values: once a campaign point
def effectiveness_noise_sigma(params, vehicle, dt_s, gyro_noise_density_rad_s_rthz,
                              accel_noise_density_m_s2_rthz):
    """Return the standard deviation of a healthy hovering rotor's e_i from the IMU's noise.

    White noise of density N per sample has sigma N / sqrt(dt) (PX4's gazebo_imu_plugin).
    The measured wrench takes the accelerometer as m (a_k-1 + a_k) / 2 and the gyro as
    I (w_k - w_k-1) / dt; the inverse mixer A^-1 makes each rotor's thrust a weighted sum
    of the four axes' noises; the low-pass h and, at a constant hover command F_h, the fit's
    exponential mean g = (1 - lambda) lambda^j follow. So, for rotor i (the same for all
    four of this symmetric mixer),

        var(e_i) = sum_axis (A^-1_i,axis s_axis / F_h)^2 sum_n ((c_axis * h * g)_n)^2

    with s = m sigma_a, I_x sigma_g / dt, ... and c = (1/2, 1/2) or (1, -1). Evaluated on
    the impulse responses, so it is exact for the detector's own discrete filters.
    """
    forgetting = math.exp(-dt_s / params.time_constant_s)
    n = int(20.0 * (params.time_constant_s + 1.0 / params.filter_cutoff_hz) / dt_s) + 8
    h = _impulse_response(butterworth2(params.filter_cutoff_hz, dt_s), n)
    g = (1.0 - forgetting) * forgetting ** np.arange(n)
    hg = np.convolve(h, g)[:n]
    sigma_gyro = gyro_noise_density_rad_s_rthz / math.sqrt(dt_s)
    sigma_accel = accel_noise_density_m_s2_rthz / math.sqrt(dt_s)
    mean_pair = np.convolve(hg, (0.5, 0.5))
    difference = np.convolve(hg, (1.0, -1.0))
    ix, iy, iz = vehicle.inertia_kg_m2
    arm = vehicle.arm_length_m
    yaw_arm = vehicle.drag_torque_coefficient_n_m_s2 / vehicle.thrust_coefficient_n_s2
    # rotor 1's row of allocate(): 1/4 of U1, -1/(2 l) of U_pitch, 1/(4 d/b) of U_yaw
    thrust = 0.25 * vehicle.mass_kg * sigma_accel
    pitch = iy * sigma_gyro / dt_s / (2.0 * arm)
    yaw = iz * sigma_gyro / dt_s / (4.0 * yaw_arm)
    variance = (thrust ** 2 * float(np.sum(mean_pair ** 2))
                + (pitch ** 2 + yaw ** 2) * float(np.sum(difference ** 2)))
    return math.sqrt(variance) / vehicle.hover_rotor_thrust_n


# The per-tick bundles are plain tuples (numba takes a tuple of floats and arrays from
# Python at no cost, a namedtuple at 1-3 us a call; the detector runs every tick):
#   model: (rigid, has_imu, dt_s, forgetting, constants, rotor, coefficients, bias_gain):
#          the plant model (True: the rigid body), whether the IMU is read, the tick [s],
#          lambda, ``plant_constants(vehicle)``, the rotor lag (tau up, tau down [s]; 0:
#          instant), the Butterworth coefficients and the thrust-bias estimate's gain a tick
#   state: arrays written in place: ``speeds`` (4) the model's rotor speeds; ``sample``
#          (2, 10) this tick's and the last tick's (rates 3, specific force along z 1,
#          thrust axis 3, world velocity 3); ``memory`` (4, 8) the filters' u_k-1, u_k-2,
#          y_k-1, y_k-2 of f_1..4 then F_1..4; ``fit`` (6, 4) numerator, denominator,
#          delivered f_i (filtered), modelled F_i (filtered), estimate, f_i unfiltered;
#          ``bias`` (1) the thrust bias b_T [N]


@jit
def _speed_over_tick(w0, w_cmd, tau_s, dt_s):
    """(Mean of w, mean of w^2 over the tick, w at its end) of w = c + (w0 - c) e^(-t/tau)."""
    if tau_s <= 0.0:
        return w_cmd, w_cmd * w_cmd, w_cmd
    decay = math.exp(-dt_s / tau_s)
    d = w0 - w_cmd
    first = tau_s / dt_s * (1.0 - decay)
    second = 0.5 * tau_s / dt_s * (1.0 - decay * decay)
    return (w_cmd + d * first, w_cmd * w_cmd + 2.0 * w_cmd * d * first + d * d * second,
            w_cmd + d * decay)


@jit
def _model_rotor(model, speeds, i, force_cmd_n):
    """Advance rotor ``i``'s model speed over the tick; return (its mean speed, F_i [N])."""
    dt_s = model[2]
    p = model[4][0]
    rotor = model[5]
    b = p.thrust_coefficient_n_s2
    w_cmd = math.sqrt(clamp_thrust(force_cmd_n, p.rotor_thrust_max_n) / b)
    w0 = speeds[i]
    tau = rotor[0] if w_cmd > w0 else rotor[1]
    mean, mean_square, w1 = _speed_over_tick(w0, w_cmd, tau, dt_s)
    speeds[i] = w1
    return mean, b * mean_square


@jit
def model_thrusts(model, speeds, forces_cmd_n):
    """Advance the model's rotor speeds over the tick; return (Omega, each rotor's mean thrust).

    The plant's lag (core/model/rotors.py): the time constant chosen once a tick, up if the
    speed command is above the speed. Omega = -w1 + w2 - w3 + w4 [rad/s] (eq. 1) is the
    tick's mean residual speed; the thrusts F_1..F_4 [N] a tuple (no array a tick).
    """
    mean_1, thrust_1 = _model_rotor(model, speeds, 0, forces_cmd_n[0])
    mean_2, thrust_2 = _model_rotor(model, speeds, 1, forces_cmd_n[1])
    mean_3, thrust_3 = _model_rotor(model, speeds, 2, forces_cmd_n[2])
    mean_4, thrust_4 = _model_rotor(model, speeds, 3, forces_cmd_n[3])
    omega = 0.0
    omega += -mean_1
    omega += mean_2
    omega += -mean_3
    omega += mean_4
    return omega, (thrust_1, thrust_2, thrust_3, thrust_4)


@jit
def take_sample(model, fields, x, imu, attitude, sample):
    """Write what the wrench is measured from at t_k into ``sample[1]``: see the bundles.

    ``attitude``: (roll, pitch) [rad] of the gyro-propagated attitude (eq. 1 with an IMU).

    Rates: the gyro's body rates (whichever plant: the torque balance is then the rigid
    body's, see ``measured_wrench``), or without an IMU the odometry's (body rates for the
    rigid body, the 12-state's Euler rates for eq. 1); the accelerometer's z (0 without).
    """
    rigid = model[0]
    if model[1]:
        rates = (imu[0], imu[1], imu[2])
        sample[1, 3] = imu[5]
    elif rigid:
        rates = (fields[10], fields[11], fields[12])
    else:
        rates = (x[9], x[10], x[11])
    if rigid:
        matrix = quaternion_to_matrix(fields[3], fields[4], fields[5], fields[6])
        axis = body_z(matrix)
        velocity = rotate(matrix, (fields[7], fields[8], fields[9]))
    else:
        axis = body_z(euler_to_matrix(x[3], x[4], x[5]))
        velocity = (x[6], x[7], x[8])
    for j in range(3):
        sample[1, j] = rates[j]
        sample[1, 4 + j] = axis[j]
        sample[1, 7 + j] = velocity[j]
    sample[1, 10] = attitude[0]
    sample[1, 11] = attitude[1]


@jit
def measured_wrench(model, before, after, omega):
    """(T [N], tau_roll, tau_pitch, tau_yaw [N m]) the rotors gave over the tick.

    ``before``, ``after``: the samples (``take_sample``) at either end; ``omega``: the
    model's residual rotor speed. T: the accelerometer's mean m (a_z,k-1 + a_z,k) / 2 plus
    the body-z drag of the measured velocity, or without an IMU the change of velocity:
    (m dv / dt + K v + m g e3) . n. tau: the rates' change over the tick, at mid-tick
    (the rigid body's Newton-Euler, or eq. 1 in Euler rates). With the gyro, eq. 1's Euler
    rates and accelerations come from the body rates through W(eta) at an attitude the
    gyro propagates over the odometry's delay: converting at the odometry's own attitude
    (10 ms late, held at 100 Hz) read a 29 % loss in case 3's waypoint step (px4_sitl,
    seed 2), and Newton-Euler on the body rates 12 % (eq. 1 is not a rigid body).
    """
    rigid, has_imu, dt_s = model[0], model[1], model[2]
    p = model[4][0]
    mass = p.mass_kg
    nx = before[4] + after[4]
    ny = before[5] + after[5]
    nz = before[6] + after[6]
    norm = math.sqrt(nx * nx + ny * ny + nz * nz)
    vx = 0.5 * (before[7] + after[7])
    vy = 0.5 * (before[8] + after[8])
    vz = 0.5 * (before[9] + after[9])
    drag_along_axis = (p.drag_x_n_s_m * vx * nx + p.drag_y_n_s_m * vy * ny
                       + p.drag_z_n_s_m * vz * nz) / norm
    if has_imu:   # the accelerometer reads (thrust - drag) / m along body z
        thrust = mass * 0.5 * (before[3] + after[3]) + drag_along_axis
    else:
        fx = mass * (after[7] - before[7]) / dt_s
        fy = mass * (after[8] - before[8]) / dt_s
        fz = mass * (after[9] - before[9]) / dt_s + mass * p.gravity_m_s2
        thrust = (fx * nx + fy * ny + fz * nz) / norm + drag_along_axis
    ix = p.inertia_x_kg_m2
    iy = p.inertia_y_kg_m2
    iz = p.inertia_z_kg_m2
    jr = p.rotor_inertia_kg_m2
    a = 0.5 * (before[0] + after[0])
    b = 0.5 * (before[1] + after[1])
    c = 0.5 * (before[2] + after[2])
    da = (after[0] - before[0]) / dt_s
    db = (after[1] - before[1]) / dt_s
    dc = (after[2] - before[2]) / dt_s
    if has_imu and not rigid:
        # eq. 1 from body rates: w = W(eta) eta', so eta'' = W^-1 (w' - W' eta'), at the
        # gyro-propagated attitude (FaultDetector._propagate), which is not differentiated.
        roll = 0.5 * (before[10] + after[10])
        pitch = 0.5 * (before[11] + after[11])
        trig = euler_trig(roll, pitch, 0.0)
        sr, cr, sp, cp = trig[0], trig[1], trig[2], trig[3]
        a, b, c = body_rates_to_euler_rates(trig, (a, b, c))
        dw = (da - (-cp * b * c),
              db - (-sr * a * b + (cr * cp * a - sr * sp * b) * c),
              dc - (-cr * a * b + (-sr * cp * a - cr * sp * b) * c))
        da, db, dc = body_rates_to_euler_rates(trig, dw)
    if rigid:   # I w' + w x (I w) + w x (Jr Omega e3) + K_r w
        tau_roll = ix * da + (iz - iy) * b * c + jr * b * omega + p.drag_roll_n_m_s * a
        tau_pitch = iy * db + (ix - iz) * c * a - jr * a * omega + p.drag_pitch_n_m_s * b
        tau_yaw = iz * dc + (iy - ix) * a * b + p.drag_yaw_n_m_s * c
    else:       # eq. 1: I eta'' - (cross and gyroscopic terms) + K eta'
        tau_roll = ix * da - (iy - iz) * b * c + jr * b * omega + p.drag_roll_n_m_s * a
        tau_pitch = iy * db - (iz - ix) * a * c - jr * a * omega + p.drag_pitch_n_m_s * b
        tau_yaw = iz * dc - (ix - iy) * a * b + p.drag_yaw_n_m_s * c
    return thrust, tau_roll, tau_pitch, tau_yaw


@jit
def _low_pass(coefficients, memory, column, u):
    """One step of the Butterworth filter on ``memory``'s column; returns y_k."""
    b0, b1, b2, a1, a2 = coefficients
    y = (b0 * u + b1 * memory[0, column] + b2 * memory[1, column]
         - a1 * memory[2, column] - a2 * memory[3, column])
    memory[1, column] = memory[0, column]
    memory[0, column] = u
    memory[3, column] = memory[2, column]
    memory[2, column] = y
    return y


@jit
def fit_effectiveness(model, speeds, sample, memory, fit, bias, forces_cmd_n, adapt_bias):
    """One tick of the detector: model, measurement, filters, bias and least squares.

    ``sample[0]``: the last tick's sample, ``sample[1]``: this tick's; ``forces_cmd_n``: the
    command that acted over the tick (after the world's command delay); ``adapt_bias``:
    False while a rotor is in alarm (the bias must not learn the fault).
    """
    forgetting = model[3]
    p = model[4][0]
    coefficients = model[6]
    omega, modelled = model_thrusts(model, speeds, forces_cmd_n)
    thrust, tau_roll, tau_pitch, tau_yaw = measured_wrench(model, sample[0], sample[1], omega)
    collective = modelled[0] + modelled[1] + modelled[2] + modelled[3]
    if model[1] and adapt_bias:   # the accelerometer's bias: the slow mean of the residual
        bias[0] += model[7] * (thrust - collective - bias[0])
    thrust -= bias[0]
    f = allocate(thrust, tau_roll, tau_pitch, tau_yaw, p.arm_length_m,
                 p.thrust_coefficient_n_s2, p.drag_torque_coefficient_n_m_s2)
    weight = _REGULARISING_COMMAND_N * _REGULARISING_COMMAND_N
    for i in range(4):
        fit[5, i] = f[i]
        delivered = _low_pass(coefficients, memory, i, f[i])
        command = _low_pass(coefficients, memory, 4 + i, modelled[i])
        fit[2, i] = delivered
        fit[3, i] = command
        fit[0, i] = forgetting * fit[0, i] + delivered * command + weight * fit[4, i]
        fit[1, i] = forgetting * fit[1, i] + command * command + weight
        fit[4, i] = min(1.0, max(0.0, fit[0, i] / fit[1, i]))


# The rest of the detector's tick (``detector_step``), after the fit: the bundles below are
# plain tuples as the model's. ``limits``: (alarm_loss floor, k sigma x F_hover [N], the
# total-loss effectiveness, persistence [ticks], lambda, the measurement delay N [ticks],
# whether the gyro propagates the attitude (eq. 1 with an IMU), dt [s], the hover command
# [N] acting before the first). ``arrays``: the fit's (speeds, sample, memory, fit, bias)
# then ``commands`` (D + 1, 4) the command ring (``rotors.delayed_command``), ``alarm``
# (4), ``threshold`` (4) the alarm threshold of the tick, ``counts`` (3, 4) ticks each
# rotor's alarm, clear and total-loss condition has held, ``status`` (STATUS_SIZE ints,
# the ``*_AT`` offsets), ``propagation`` (7): the propagated (roll, pitch), the last
# pose's (roll, pitch) and the last gyro sample, and ``increments`` (max(N, 1), 2) its
# last N increments, a ring. ``detector_output`` reads the estimate, alarms and status.
TICK_AT, STARTED_AT, ISOLATED_AT, TOTAL_AT, PROPAGATING_AT, INCREMENTS_AT = range(6)
STATUS_SIZE = 6


@jit
def _propagate(limits, propagation, increments, status, x, imu):
    """Return (roll, pitch) [rad] now: the last pose, moved on by the gyro since it was taken.

    A pose that differs from the last one is new, and N ticks old (the world's delay):
    the attitude is that pose plus the last N increments W^-1 w dt; between poses it
    moves on by one increment a tick (the gyro's turn-on bias, 0.0087 rad/s, drifts it
    by 2e-4 rad over a 20 ms hold).
    """
    pose_roll = x[3]
    pose_pitch = x[4]
    if status[PROPAGATING_AT] == 0:
        status[PROPAGATING_AT] = 1
        return _propagated(propagation, (pose_roll, pose_pitch), (pose_roll, pose_pitch), imu)
    roll = propagation[0]
    pitch = propagation[1]
    mid = (0.5 * (propagation[4] + imu[0]), 0.5 * (propagation[5] + imu[1]),
           0.5 * (propagation[6] + imu[2]))
    rates = body_rates_to_euler_rates(euler_trig(roll, pitch, 0.0), mid)
    dt_s = limits[7]
    step_roll = rates[0] * dt_s
    step_pitch = rates[1] * dt_s
    delay = limits[5]
    count = status[INCREMENTS_AT]
    if delay > 0:
        increments[count % delay, 0] = step_roll
        increments[count % delay, 1] = step_pitch
        count += 1
        status[INCREMENTS_AT] = count
    if pose_roll != propagation[2] or pose_pitch != propagation[3]:
        held_roll = 0.0
        held_pitch = 0.0
        for j in range(max(0, count - delay), count):   # oldest first
            held_roll += increments[j % delay, 0]
            held_pitch += increments[j % delay, 1]
        roll = pose_roll + held_roll
        pitch = pose_pitch + held_pitch
    else:
        roll += step_roll
        pitch += step_pitch
    return _propagated(propagation, (roll, pitch), (pose_roll, pose_pitch), imu)


@jit(inline=True)
def _propagated(propagation, attitude, pose, imu):
    """Keep the propagated attitude, the pose and the gyro sample of this tick; return it."""
    propagation[0] = attitude[0]
    propagation[1] = attitude[1]
    propagation[2] = pose[0]
    propagation[3] = pose[1]
    for j in range(3):
        propagation[4 + j] = imu[j]
    return attitude


@jit
def _classify(limits, fit, alarm, threshold, counts, status):
    """Alarms (with hysteresis), the isolated rotor and the rotor at or near total loss."""
    floor = limits[0]
    scale = limits[1]
    total_loss = limits[2]
    n = limits[3]
    keep = 1.0 - limits[4]
    for i in range(4):
        e = fit[4, i]
        # Per rotor, the noise's share grows as the fit's rms command falls (the fit
        # divides by it): sigma_e F_hover / F_rms,i, F_rms,i^2 = (1 - lambda) x the
        # denominator.
        noise = scale / math.sqrt(keep * fit[1, i])
        alarm_loss = noise if noise > floor else floor
        threshold[i] = alarm_loss
        loss = 1.0 - e
        if alarm[i] == 0.0:
            counts[0, i] = counts[0, i] + 1 if loss > alarm_loss else 0
            if counts[0, i] >= n:
                alarm[i] = 1.0
                counts[1, i] = 0
        else:
            counts[1, i] = counts[1, i] + 1 if loss < 0.5 * alarm_loss else 0
            if counts[1, i] >= n:
                alarm[i] = 0.0
                counts[0, i] = 0
        counts[2, i] = counts[2, i] + 1 if e < total_loss else 0
    isolated = -1   # the lowest estimate in alarm (the first of equals)
    total = -1
    for i in range(4):
        if alarm[i] != 0.0 and (isolated < 0 or fit[4, i] < fit[4, isolated]):
            isolated = i
        if counts[2, i] >= n and (total < 0 or fit[4, i] < fit[4, total]):
            total = i
    status[ISOLATED_AT] = isolated + 1
    status[TOTAL_AT] = total + 1


@jit(inline=True)
def detector_step(model, limits, arrays, fields, x, forces_cmd_n, imu):
    """One tick of the detector: fit the tick that ended at this sample, then classify.

    ``fields``, ``x``: tick k's measured Odometry fields and 12-state; ``forces_cmd_n``:
    the command of tick k-1; ``imu``: tick k's IMU sample (6 floats, unread without an
    IMU). FaultDetector.update and the flight kernel both call it. Inlined: a call would
    pay two reference counts for each of its bundles' 15 arrays, a third of its time
    (measured); so it makes no view (see world_tick.world_sense_in).
    """
    (speeds, sample, memory, fit, bias, commands, alarm, threshold, counts, status,
     propagation, increments) = arrays
    for j in range(sample.shape[1]):
        sample[0, j] = sample[1, j]
    attitude = (0.0, 0.0)
    if limits[6]:
        attitude = _propagate(limits, propagation, increments, status, x, imu)
    take_sample(model, fields, x, imu, attitude, sample)
    hover = limits[8]   # the command before the first: the plant's world_actuate's ring
    acting = delayed_command(status[TICK_AT], forces_cmd_n, commands,
                             (hover, hover, hover, hover))
    status[TICK_AT] += 1
    if status[STARTED_AT]:
        adapt_bias = True   # the bias must not learn a fault
        for i in range(4):
            if alarm[i] != 0.0:
                adapt_bias = False
        fit_effectiveness(model, speeds, sample, memory, fit, bias, acting, adapt_bias)
    status[STARTED_AT] = 1
    _classify(limits, fit, alarm, threshold, counts, status)


@jit(inline=True)
def detector_output(arrays):
    """Return ``detector_step``'s output from its arrays: (estimate, alarm, total-loss rotor).

    The estimate e_1..e_4 and the alarms (4-tuples), and the rotor 1..4 at or near total
    loss (0 if none): what FaultDetector's ``estimate``, ``alarm`` and
    ``total_loss_rotor`` read.
    """
    fit, alarm, status = arrays[3], arrays[6], arrays[9]
    return ((fit[4, 0], fit[4, 1], fit[4, 2], fit[4, 3]),
            (alarm[0], alarm[1], alarm[2], alarm[3]), status[TOTAL_AT])


class FaultDetector:
    """Per-rotor effectiveness estimate, alarms and isolation; explicit dt and state.

    ``update(fields, x, forces_cmd_n, imu)`` takes tick k's measured Odometry fields and
    12-state, the commands of tick k-1 and tick k's IMU sample (gyro, accelerometer: 6
    floats; None in the ideal world); it returns ``estimate`` (4 fractions). Then ``alarm``
    (4 flags), ``isolated_rotor`` (1..4 of the lowest estimate in alarm, 0 if none) and
    ``total_loss_rotor`` (1..4 at or near total loss, 0 if none) hold. ``world``: a
    DetectorWorld (None: the ideal world's). Its tick is ``detector_step`` on ``bundle``
    (the flight kernel calls the same on the same bundle).
    """

    def __init__(self, params, vehicle, dt_s, plant_model='paper', world=None):
        if not dt_s > 0.0:
            raise ValueError(f'detector step must be > 0 s, got {dt_s!r}')
        if plant_model not in PLANT_MODELS:
            raise ValueError(f'plant model must be one of {PLANT_MODELS}, got {plant_model!r}')
        world = DetectorWorld() if world is None else world
        try:
            coefficients = butterworth2(params.filter_cutoff_hz, dt_s)
        except ValueError as exc:
            raise ValueError(f'detector_filter_cutoff_hz: {exc}') from None
        self.params = params
        self.world = world
        self.dt_s = float(dt_s)
        self.rigid = plant_model == 'rigid_body'
        self._forgetting = math.exp(-self.dt_s / params.time_constant_s)
        bias_gain = 1.0 - math.exp(-self.dt_s / params.accel_bias_time_constant_s)
        self._model = (self.rigid, bool(world.has_imu), self.dt_s, self._forgetting,
                       plant_constants(vehicle),
                       np.array([world.rotor_time_constant_up_s,
                                 world.rotor_time_constant_down_s]),
                       coefficients, bias_gain)
        self.noise_sigma = effectiveness_noise_sigma(
            params, vehicle, self.dt_s, world.gyro_noise_density_rad_s_rthz,
            world.accel_noise_density_m_s2_rthz)
        # The alarm threshold: the configured floor, or the noise's k sigma if larger.
        self.alarm_loss = max(params.alarm_loss, params.threshold_sigmas * self.noise_sigma)
        hover = vehicle.hover_rotor_thrust_n
        self.alarm_threshold = np.full(4, self.alarm_loss)   # per rotor, this tick
        self.hover_n = hover
        # The model's rotors start at the hover command's steady speed, as the plant's.
        self.speeds = np.full(4, math.sqrt(hover / vehicle.thrust_coefficient_n_s2))
        memory = np.full((4, 8), hover)   # the filters at rest on hover
        # A healthy prior: as if the hover command had been fitted for ever.
        prior = hover * hover / (1.0 - self._forgetting)
        self.fit = np.zeros((6, 4))
        self.fit[0:2] = prior
        self.fit[2:4] = hover
        self.fit[4] = 1.0
        self.fit[5] = hover
        self.estimate = self.fit[4]
        self.delivered_n = self.fit[2]
        self.modelled_n = self.fit[3]
        self.measured_n = self.fit[5]   # this tick's, unfiltered (the bias removed)
        self.bias = np.zeros(1)
        self.alarm = np.zeros(4)
        self._status = np.zeros(STATUS_SIZE, dtype=np.int64)
        delay = world.measurement_delay_ticks
        self._limits = (params.alarm_loss, params.threshold_sigmas * self.noise_sigma * hover,
                        params.total_loss_effectiveness,
                        max(1, int(round(params.persistence_s / self.dt_s))),
                        self._forgetting, int(delay),
                        # eq. 1 with an IMU: the gyro propagates the attitude over the delay
                        bool(world.has_imu and not self.rigid), self.dt_s, hover)
        self.bundle = (self._model, self._limits, (
            self.speeds, np.zeros((2, 12)), memory, self.fit, self.bias,
            # The commands not yet acting: the world's command delay.
            np.zeros((world.command_delay_ticks + 1, 4)), self.alarm,
            self.alarm_threshold, np.zeros((3, 4), dtype=np.int64), self._status,
            np.zeros(7), np.zeros((max(delay, 1), 2))))
        self._no_imu = (0.0,) * 6   # the ideal world's: unread (``has_imu`` False)

    @property
    def isolated_rotor(self):
        """Return 1..4, the rotor in alarm with the lowest estimate, or 0 if none."""
        return int(self._status[ISOLATED_AT])

    @property
    def total_loss_rotor(self):
        """Return 1..4, the rotor at or near total loss (the lowest estimate), or 0 if none."""
        return int(self._status[TOTAL_AT])

    def update(self, fields, x, forces_cmd_n, imu=None):
        """Fit the tick that ended at this sample; return the estimate (a view, 4 floats)."""
        if self.world.has_imu and imu is None:
            raise ValueError('this world has an IMU: the detector needs its sample')
        model, limits, arrays = self.bundle
        detector_step(model, limits, arrays, tuple(fields), tuple(x),
                      tuple(float(f) for f in forces_cmd_n),
                      self._no_imu if imu is None else tuple(float(v) for v in imu))
        return self.estimate
