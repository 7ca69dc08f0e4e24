"""A full rigid-body plant for spinning flight: attitude quaternion, body rates, Newton-Euler.

The paper's eq. 1 integrates Euler angles with torque / inertia as their accelerations. That
is the rigid body's motion only near hover: it drops the Euler-rate map W(phi, theta)
between Euler rates and body rates, so it is wrong as soon as a large yaw rate meets any
tilt (|psi_dot sin(theta)| or |psi_dot sin(phi)| comparable to the roll and pitch rates) and
it is singular at pitch +-90 deg. A quadrotor that has lost a rotor spins at tens of rad/s
about a tilted axis: this plant integrates what such a vehicle does.

State (13 floats): position in the world [m], the attitude quaternion (x, y, z, w) from
FLU body to ENU world, velocity in the world [m/s], body angular rates (p, q, r) [rad/s].

    p'     = v
    quat'  = 1/2 quat (x) (omega, 0)
    m v'   = T R e3 - K_t v - m g e3                       (T = sum of the rotor thrusts)
    I w'   = tau - w x (I w) - w x (Jr Omega e3) - K_r w   (Newton-Euler, rotor gyroscope)

with the same mixer as eq. 1 (thrusts F_i, drag torque d/b F_i on z, plus configuration),
the same clamp [0, rotor_thrust_max_n], the same loss of effectiveness (eq. 5) on thrust
and drag torque, and the same linear drags (translational in the world, rotational in the
body, the paper's coefficients). Near hover and at small angles it agrees with eq. 1 (a
test bounds the difference); the quaternion is renormalised after every RK4 step.
"""

import math

import numpy as np
from quad_ftc.core.jit import jit
from quad_ftc.core.model.dynamics import (clamp_thrust, mix_compiled, plant_constants,
                                          residual_rotor_speed)
from quad_ftc.core.model.frames import odometry_to_state, state_to_odometry

RIGID_STATE_SIZE = 13
# Layout of the 13-state.
POSITION, QUATERNION, VELOCITY, BODY_RATES = slice(0, 3), slice(3, 7), slice(7, 10), \
    slice(10, 13)


@jit
def _rigid_derivative(x, u1, u_roll, u_pitch, u_yaw, omega_res, p, out):
    """d/dt of the 13-state (see the module docstring); ``p`` from ``plant_constants``."""
    qx = x[3]
    qy = x[4]
    qz = x[5]
    qw = x[6]
    wx = x[10]
    wy = x[11]
    wz = x[12]
    mass = p[0]
    out[0] = x[7]
    out[1] = x[8]
    out[2] = x[9]
    out[3] = 0.5 * (qw * wx + qy * wz - qz * wy)
    out[4] = 0.5 * (qw * wy + qz * wx - qx * wz)
    out[5] = 0.5 * (qw * wz + qx * wy - qy * wx)
    out[6] = -0.5 * (qx * wx + qy * wy + qz * wz)
    # Body z in the world: the third column of R(quat).
    bx = 2.0 * (qx * qz + qy * qw)
    by = 2.0 * (qy * qz - qx * qw)
    bz = 1.0 - 2.0 * (qx * qx + qy * qy)
    out[7] = (u1 * bx - p[9] * x[7]) / mass
    out[8] = (u1 * by - p[10] * x[8]) / mass
    out[9] = -p[1] + (u1 * bz - p[11] * x[9]) / mass
    ix = p[3]
    iy = p[4]
    iz = p[5]
    jr = p[6]
    out[10] = (u_roll - (iz - iy) * wy * wz - jr * wy * omega_res - p[12] * wx) / ix
    out[11] = (u_pitch - (ix - iz) * wz * wx + jr * wx * omega_res - p[13] * wy) / iy
    out[12] = (u_yaw - (iy - ix) * wx * wy - p[14] * wz) / iz


@jit
def advance_rigid(x, forces_cmd_n, effectiveness, dt_s, n_steps, p):
    """Integrate the 13-state in place, ``n_steps`` RK4 steps of ``dt_s``, commands held.

    Same actuator model as ``dynamics.advance``; returns the true wrench applied.
    """
    omega_res = residual_rotor_speed(forces_cmd_n, p[7], p[15])
    f = np.empty(4)
    for i in range(4):
        f[i] = effectiveness[i] * clamp_thrust(forces_cmd_n[i], p[15])
    u1, u_roll, u_pitch, u_yaw = mix_compiled(f[0], f[1], f[2], f[3], p[2], p[7], p[8])
    k1 = np.empty(13)
    k2 = np.empty(13)
    k3 = np.empty(13)
    k4 = np.empty(13)
    tmp = np.empty(13)
    half = 0.5 * dt_s
    sixth = dt_s / 6.0
    for _ in range(n_steps):
        _rigid_derivative(x, u1, u_roll, u_pitch, u_yaw, omega_res, p, k1)
        for j in range(13):
            tmp[j] = x[j] + half * k1[j]
        _rigid_derivative(tmp, u1, u_roll, u_pitch, u_yaw, omega_res, p, k2)
        for j in range(13):
            tmp[j] = x[j] + half * k2[j]
        _rigid_derivative(tmp, u1, u_roll, u_pitch, u_yaw, omega_res, p, k3)
        for j in range(13):
            tmp[j] = x[j] + dt_s * k3[j]
        _rigid_derivative(tmp, u1, u_roll, u_pitch, u_yaw, omega_res, p, k4)
        for j in range(13):
            x[j] += sixth * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
        norm = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5] + x[6] * x[6])
        for j in range(3, 7):
            x[j] /= norm
    return u1, u_roll, u_pitch, u_yaw


@jit
def rigid_state_to_odometry(x):
    """Return the Odometry fields (``frames.state_to_odometry``'s 13-tuple) of the 13-state.

    Position, quaternion x y z w, body velocity R^T v, body angular velocity: what
    nav_msgs/Odometry carries (REP 105), with no Euler angles in between.
    """
    qx = x[3]
    qy = x[4]
    qz = x[5]
    qw = x[6]
    vx = x[7]
    vy = x[8]
    vz = x[9]
    # v_body = R^T v_world, R = R(quat) body -> world
    vbx = ((1.0 - 2.0 * (qy * qy + qz * qz)) * vx + 2.0 * (qx * qy + qz * qw) * vy
           + 2.0 * (qx * qz - qy * qw) * vz)
    vby = (2.0 * (qx * qy - qz * qw) * vx + (1.0 - 2.0 * (qx * qx + qz * qz)) * vy
           + 2.0 * (qy * qz + qx * qw) * vz)
    vbz = (2.0 * (qx * qz + qy * qw) * vx + 2.0 * (qy * qz - qx * qw) * vy
           + (1.0 - 2.0 * (qx * qx + qy * qy)) * vz)
    return (x[0], x[1], x[2], qx, qy, qz, qw, vbx, vby, vbz, x[10], x[11], x[12])


def rigid_state_from_euler(state):
    """Return the 13-state of a 12-state of eq. 1 (Euler angles and rates): same motion.

    A case's ``initial_state`` is written in Euler terms; its quaternion and body rates are
    those the Odometry conversion gives (``frames.state_to_odometry``).
    """
    fields = state_to_odometry(np.asarray(state, dtype=np.float64))
    return np.array(tuple(state[0:3]) + tuple(fields[3:7]) + tuple(state[6:9])
                    + tuple(fields[10:13]), dtype=np.float64)


def body_z_in_world(quaternion):
    """Return the thrust axis (body z) in the world, from a unit quaternion (x, y, z, w)."""
    qx, qy, qz, qw = quaternion
    return (2.0 * (qx * qz + qy * qw), 2.0 * (qy * qz - qx * qw), 1.0 - 2.0 * (qx * qx + qy * qy))


class RigidBodyPlant:
    """The rigid-body vehicle: the 13-state and the same step interface as ``Plant``.

    ``state`` is the 13-state; ``odometry_fields()`` is what /quad/state carries.
    """

    model = 'rigid_body'

    def __init__(self, vehicle, dt_s, initial_state=None):
        if not dt_s > 0.0:
            raise ValueError(f'physics step must be > 0 s, got {dt_s!r}')
        self.vehicle = vehicle
        self.dt_s = float(dt_s)
        self._constants = plant_constants(vehicle)
        euler = np.zeros(12) if initial_state is None else np.asarray(initial_state, float)
        self.state = rigid_state_from_euler(euler)
        self.last_wrench = (0.0, 0.0, 0.0, 0.0)

    def step(self, forces_cmd_n, effectiveness, substeps=1):
        """Advance ``substeps`` physics steps with held rotor commands; return the state."""
        self.last_wrench = advance_rigid(self.state, tuple(forces_cmd_n), tuple(effectiveness),
                                         self.dt_s, int(substeps), self._constants)
        return self.state

    def odometry_fields(self):
        """Return the state as nav_msgs/Odometry carries it (13-tuple, SI)."""
        return rigid_state_to_odometry(self.state)

    def observed_state(self):
        """Return the Euler 12-state a controller sees, through the Odometry conversion."""
        return odometry_to_state(rigid_state_to_odometry(self.state))
