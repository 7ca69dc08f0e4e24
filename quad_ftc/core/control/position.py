"""PID position loop and attitude/thrust inversion (paper eq. 32-33, docs/model.md §6)."""

from dataclasses import dataclass
import math

import numpy as np

from quad_ftc.core.jit import jit


@dataclass(frozen=True)
class AttitudeSetpoint:
    """What the position loop hands the attitude loop, valid from ``stamp_s``.

    Angles, rates and accelerations are (roll, pitch, yaw) [rad, rad/s, rad/s^2].
    """

    stamp_s: float
    angles_rad: tuple
    rates_rad_s: tuple
    accelerations_rad_s2: tuple
    thrust_n: float

    def at(self, t_s):
        """Extrapolate the setpoint to ``t_s`` along its own derivatives.

        The attitude loop runs several times per position-loop period; following the
        reference's known rate and acceleration in between avoids a staircase reference.
        """
        dt = t_s - self.stamp_s
        (a0, a1, a2), (r0, r1, r2), accels = (self.angles_rad, self.rates_rad_s,
                                              self.accelerations_rad_s2)
        c0, c1, c2 = accels
        half_dt = 0.5 * dt
        return ((a0 + dt * (r0 + half_dt * c0), a1 + dt * (r1 + half_dt * c1),
                 a2 + dt * (r2 + half_dt * c2)),
                (r0 + dt * c0, r1 + dt * c1, r2 + dt * c2), accels)


@dataclass(frozen=True)
class PositionGains:
    """PID gains per axis (x, y, z); the paper: Kp = 6, Kd = 2, Ki = 1 on every axis."""

    kp: tuple = (6.0, 6.0, 6.0)   # 1/s^2
    kd: tuple = (2.0, 2.0, 2.0)   # 1/s
    ki: tuple = (1.0, 1.0, 1.0)   # 1/s^3


@jit
def position_step(position_m, velocity_m_s, yaw_rad, ref_position_m, ref_velocity_m_s,
                  ref_acceleration_m_s2, ref_yaw_rad, has_roll, roll_ref, kp, kd, ki,
                  error_integral_m_s, dt_s, mass_kg, gravity_m_s2, regulate_xy):
    """Eq. 32 (PID virtual accelerations) and eq. 33 (thrust and attitude that give them).

    ``error_integral_m_s`` (3) is advanced in place. ``has_roll``: cases 1-2, the roll
    setpoint is the filtered roll reference ``roll_ref`` (angle, rate, acceleration) and the
    pitch setpoint 0. Returns (roll_d, pitch_d, yaw_d [rad], roll rate [rad/s], roll
    acceleration [rad/s^2], thrust U1 [N]).
    """
    x_bar = 0.0   # X_bar, Y_bar, Z_bar [m/s^2]
    y_bar = 0.0
    z_bar = 0.0
    for i in range(3):
        if i < 2 and not regulate_xy:
            continue
        error = ref_position_m[i] - position_m[i]
        error_integral_m_s[i] += error * dt_s
        virtual = (ref_acceleration_m_s2[i] + kd[i] * (ref_velocity_m_s[i] - velocity_m_s[i])
                   + kp[i] * error + ki[i] * error_integral_m_s[i])
        if i == 0:
            x_bar = virtual
        elif i == 1:
            y_bar = virtual
        else:
            z_bar = virtual
    lift = z_bar + gravity_m_s2
    thrust_n = mass_kg * math.sqrt(x_bar * x_bar + y_bar * y_bar + lift * lift)
    s_psi = math.sin(yaw_rad)
    c_psi = math.cos(yaw_rad)
    if has_roll:
        return roll_ref[0], 0.0, ref_yaw_rad, roll_ref[1], roll_ref[2], thrust_n
    ratio = mass_kg * (x_bar * s_psi - y_bar * c_psi) / thrust_n
    roll_d = math.asin(min(1.0, max(-1.0, ratio)))
    # The paper prints acos(...), which cannot be negative; atan2 keeps the sign.
    pitch_d = math.atan2(x_bar * c_psi + y_bar * s_psi, lift)
    # The loop gives angles only: their derivatives are taken as zero.
    return roll_d, pitch_d, ref_yaw_rad, 0.0, 0.0, thrust_n


class PositionController:
    """Eq. 32: PID virtual accelerations; eq. 33: thrust and attitude that produce them.

    State: the integral of the position error. In cases 1-2 (``regulate_xy`` False) x and y
    are not regulated (X_bar = Y_bar = 0) and the roll setpoint is the filtered roll
    reference itself, as the paper does.
    """

    def __init__(self, gains, mass_kg, gravity_m_s2, dt_s, regulate_xy=True):
        if not dt_s > 0.0:
            raise ValueError(f'position loop step must be > 0 s, got {dt_s!r}')
        self.gains = gains
        self.mass_kg = mass_kg
        self.gravity_m_s2 = gravity_m_s2
        self.dt_s = dt_s
        self.regulate_xy = regulate_xy
        self.error_integral_m_s = np.zeros(3)

    def update(self, t_s, position_m, velocity_m_s, yaw_rad, reference):
        """One PID step at ``t_s``; returns the AttitudeSetpoint."""
        has_roll = reference.roll is not None
        roll_d, pitch_d, yaw_d, roll_rate_d, roll_acc_d, thrust_n = position_step(
            tuple(position_m), tuple(velocity_m_s), yaw_rad, tuple(reference.position_m),
            tuple(reference.velocity_m_s), tuple(reference.acceleration_m_s2),
            reference.yaw_rad, has_roll, reference.roll if has_roll else (0.0, 0.0, 0.0),
            self.gains.kp, self.gains.kd, self.gains.ki, self.error_integral_m_s, self.dt_s,
            self.mass_kg, self.gravity_m_s2, self.regulate_xy)
        return AttitudeSetpoint(t_s, (roll_d, pitch_d, yaw_d), (roll_rate_d, 0.0, 0.0),
                                (roll_acc_d, 0.0, 0.0), thrust_n)
