"""PID position loop and attitude/thrust inversion (paper eq. 32-33, docs/model.md §6)."""

from dataclasses import dataclass
import math
from typing import NamedTuple

import numpy as np
from quad_ftc.core.jit import jit, specialised
from quad_ftc.core.model.dynamics import VX, X, YAW
from quad_ftc.core.model.frames import euler_to_quaternion, quaternion_to_euler


def extrapolate(setpoint, t_s):
    """Extrapolate ``setpoint`` to ``t_s`` along its own derivatives: (angles, rates, accels).

    The attitude loop runs several times per position-loop period; following the
    reference's known rate and acceleration in between avoids a staircase reference. Plain
    Python (the bag scorer calls it on arrays); ``extrapolate_compiled`` is the same source
    compiled, for the kernels.
    """
    dt = t_s - setpoint.stamp_s
    (a0, a1, a2), (r0, r1, r2), accels = (setpoint.angles_rad, setpoint.rates_rad_s,
                                          setpoint.accelerations_rad_s2)
    c0, c1, c2 = accels
    half_dt = 0.5 * dt
    return ((a0 + dt * (r0 + half_dt * c0), a1 + dt * (r1 + half_dt * c1),
             a2 + dt * (r2 + half_dt * c2)),
            (r0 + dt * c0, r1 + dt * c1, r2 + dt * c2), accels)


extrapolate_compiled = jit(extrapolate)


class AttitudeSetpoint(NamedTuple):
    """What the position loop hands the attitude loop, valid from ``stamp_s``.

    Angles, rates and accelerations are (roll, pitch, yaw) [rad, rad/s, rad/s^2].
    """

    stamp_s: float
    angles_rad: tuple
    rates_rad_s: tuple
    accelerations_rad_s2: tuple
    thrust_n: float
    # The yaw of the state the loop inverted eq. 33 with: the frame the roll and pitch
    # setpoints are in (the reduced-attitude law needs it; the message does not carry it,
    # the attitude controller takes it from the state of the setpoint's tick).
    yaw_used_rad: float = 0.0

    def at(self, t_s):
        """Extrapolate the setpoint to ``t_s`` (``extrapolate``)."""
        return extrapolate(self, t_s)


@jit
def through_message(setpoint):
    """Give the setpoint as the attitude loop receives it: angles via the message's quaternion.

    ``frames.observed_angles`` compiled: what /quad/attitude_setpoint does to it in the graph.
    """
    qx, qy, qz, qw = euler_to_quaternion(setpoint.angles_rad[0], setpoint.angles_rad[1],
                                         setpoint.angles_rad[2])
    return AttitudeSetpoint(setpoint.stamp_s, quaternion_to_euler(qx, qy, qz, qw),
                            setpoint.rates_rad_s, setpoint.accelerations_rad_s2,
                            setpoint.thrust_n, setpoint.yaw_used_rad)


class ReferenceSample(NamedTuple):
    """The reference at one instant (``sim/reference.py`` samples it): the position loop's input.

    ``has_roll``: cases 1-2, where the roll setpoint is the filtered roll reference ``roll``
    itself (angle [rad], rate [rad/s], acceleration [rad/s^2]).
    """

    position_m: tuple
    velocity_m_s: tuple
    acceleration_m_s2: tuple
    yaw_rad: float
    has_roll: bool = False
    roll: tuple = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class PositionGains:
    """PID gains per axis (x, y, z); the paper: Kp = 6, Kd = 2, Ki = 1 on every axis."""

    kp: tuple = (6.0, 6.0, 6.0)   # 1/s^2
    kd: tuple = (2.0, 2.0, 2.0)   # 1/s
    ki: tuple = (1.0, 1.0, 1.0)   # 1/s^3


class PositionLoop(NamedTuple):
    """The position loop's constants, as ``position_step`` takes them."""

    kp: tuple              # 1/s^2, per axis (x, y, z)
    kd: tuple              # 1/s
    ki: tuple              # 1/s^3
    dt_s: float            # the loop's period
    mass_kg: float         # nominal
    gravity_m_s2: float
    regulate_xy: bool      # False in cases 1-2: X_bar = Y_bar = 0


@jit
def position_step(t_s, state, reference, loop, error_integral_m_s):
    """Eq. 32 (PID virtual accelerations) and eq. 33 (thrust and attitude that give them).

    ``state``: the observed 12-state at ``t_s``; ``reference``: a ReferenceSample;
    ``loop``: a PositionLoop; ``error_integral_m_s`` (3) is advanced in place. Returns the
    AttitudeSetpoint stamped ``t_s``.
    """
    x_bar = 0.0   # X_bar, Y_bar, Z_bar [m/s^2]
    y_bar = 0.0
    z_bar = 0.0
    for i in range(3):
        if i < 2 and not loop.regulate_xy:
            continue
        error = reference.position_m[i] - state[X + i]
        error_integral_m_s[i] += error * loop.dt_s
        virtual = (reference.acceleration_m_s2[i]
                   + loop.kd[i] * (reference.velocity_m_s[i] - state[VX + i])
                   + loop.kp[i] * error + loop.ki[i] * error_integral_m_s[i])
        if i == 0:
            x_bar = virtual
        elif i == 1:
            y_bar = virtual
        else:
            z_bar = virtual
    mass_kg = loop.mass_kg
    lift = z_bar + loop.gravity_m_s2
    thrust_n = mass_kg * math.sqrt(x_bar * x_bar + y_bar * y_bar + lift * lift)
    yaw_rad = state[YAW]
    s_psi = math.sin(yaw_rad)
    c_psi = math.cos(yaw_rad)
    if reference.has_roll:
        roll = reference.roll
        return AttitudeSetpoint(t_s, (roll[0], 0.0, reference.yaw_rad), (roll[1], 0.0, 0.0),
                                (roll[2], 0.0, 0.0), thrust_n, yaw_rad)
    ratio = mass_kg * (x_bar * s_psi - y_bar * c_psi) / thrust_n
    roll_d = math.asin(min(1.0, max(-1.0, ratio)))
    # The paper prints acos(...), which cannot be negative; atan2 keeps the sign.
    pitch_d = math.atan2(x_bar * c_psi + y_bar * s_psi, lift)
    # The loop gives angles only: their derivatives are taken as zero.
    return AttitudeSetpoint(t_s, (roll_d, pitch_d, reference.yaw_rad), (0.0, 0.0, 0.0),
                            (0.0, 0.0, 0.0), thrust_n, yaw_rad)


# Python's per-tick calls (PositionController.update, the runner's through_message), for
# these types: a tick's floats and tuples, a loop's own bundles (see ``jit.specialised``).
SETPOINT_TYPES = AttitudeSetpoint(0.0, (0.0,) * 3, (0.0,) * 3, (0.0,) * 3, 0.0, 0.0)
STATE_TYPES = (0.0,) * 12
position_step_call = specialised(
    position_step, 0.0, STATE_TYPES,
    ReferenceSample((0.0,) * 3, (0.0,) * 3, (0.0,) * 3, 0.0, False, (0.0,) * 3),
    PositionLoop((0.0,) * 3, (0.0,) * 3, (0.0,) * 3, 0.0, 0.0, 0.0, False), np.zeros(3))
through_message_call = specialised(through_message, SETPOINT_TYPES)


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
        self.loop = PositionLoop(tuple(gains.kp), tuple(gains.kd), tuple(gains.ki),
                                 float(dt_s), float(mass_kg), float(gravity_m_s2),
                                 bool(regulate_xy))
        self.error_integral_m_s = np.zeros(3)

    def update(self, t_s, observation, reference):
        """One PID step at ``t_s`` (an Observation, a ReferenceSample): the AttitudeSetpoint."""
        return position_step_call(t_s, observation.euler_state, reference, self.loop,
                                  self.error_integral_m_s)
