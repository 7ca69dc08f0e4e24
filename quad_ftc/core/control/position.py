"""PID position loop and attitude/thrust inversion (paper eq. 32-33, MODEL.md section 5)."""

from dataclasses import dataclass
import math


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
        self.error_integral_m_s = [0.0, 0.0, 0.0]

    def update(self, t_s, position_m, velocity_m_s, yaw_rad, reference):
        """One PID step at ``t_s``; returns the AttitudeSetpoint."""
        kp, kd, ki = self.gains.kp, self.gains.kd, self.gains.ki
        virtual = [0.0, 0.0, 0.0]   # X_bar, Y_bar, Z_bar [m/s^2]
        axes = (0, 1, 2) if self.regulate_xy else (2,)
        for i in axes:
            error = reference.position_m[i] - position_m[i]
            self.error_integral_m_s[i] += error * self.dt_s
            virtual[i] = (reference.acceleration_m_s2[i]
                          + kd[i] * (reference.velocity_m_s[i] - velocity_m_s[i])
                          + kp[i] * error + ki[i] * self.error_integral_m_s[i])
        x_bar, y_bar, z_bar = virtual
        lift = z_bar + self.gravity_m_s2
        thrust_n = self.mass_kg * math.sqrt(x_bar * x_bar + y_bar * y_bar + lift * lift)
        s_psi = math.sin(yaw_rad)
        c_psi = math.cos(yaw_rad)
        yaw_d = reference.yaw_rad
        if reference.roll is not None:
            roll_d, roll_rate_d, roll_acc_d = reference.roll
            pitch_d = 0.0
        else:
            ratio = self.mass_kg * (x_bar * s_psi - y_bar * c_psi) / thrust_n
            roll_d = math.asin(min(1.0, max(-1.0, ratio)))
            # The paper prints acos(...), which cannot be negative; atan2 keeps the sign.
            pitch_d = math.atan2(x_bar * c_psi + y_bar * s_psi, lift)
            # The loop gives angles only: their derivatives are taken as zero.
            roll_rate_d = roll_acc_d = 0.0
        return AttitudeSetpoint(t_s, (roll_d, pitch_d, yaw_d), (roll_rate_d, 0.0, 0.0),
                                (roll_acc_d, 0.0, 0.0), thrust_n)
