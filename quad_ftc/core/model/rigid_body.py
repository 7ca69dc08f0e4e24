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

import numpy as np
from quad_ftc.core.jit import jit
from quad_ftc.core.model.dynamics import delivered_wrench, plant_constants, residual_rotor_speed
from quad_ftc.core.model.frames import odometry_to_state, state_to_odometry
from quad_ftc.core.model.integrate import euler_step, rk4_step
from quad_ftc.core.model.rotation import (body_z, quaternion_derivative, quaternion_normalized,
                                          quaternion_to_matrix, rotate_transposed)

RIGID_STATE_SIZE = 13
# Layout of the 13-state.
POSITION, QUATERNION, VELOCITY, BODY_RATES = slice(0, 3), slice(3, 7), slice(7, 10), \
    slice(10, 13)


@jit(inline=True)
def rigid_motion(x, u1, u_roll, u_pitch, u_yaw, omega_res, p, wind_x, wind_y, wind_z, out):
    """d/dt of the 13-state (see the module docstring) for the wrench the rotors deliver.

    As ``dynamics.eq1_motion``: drag on the air-relative velocity v - w, ``wind_*`` [m/s]
    in the world (0 in still air).
    """
    qx = x[3]
    qy = x[4]
    qz = x[5]
    qw = x[6]
    wx = x[10]
    wy = x[11]
    wz = x[12]
    mass = p.mass_kg
    out[0] = x[7]
    out[1] = x[8]
    out[2] = x[9]
    out[3], out[4], out[5], out[6] = quaternion_derivative(qx, qy, qz, qw, wx, wy, wz)
    bx, by, bz = body_z(quaternion_to_matrix(qx, qy, qz, qw))
    out[7] = (u1 * bx - p.drag_x_n_s_m * (x[7] - wind_x)) / mass
    out[8] = (u1 * by - p.drag_y_n_s_m * (x[8] - wind_y)) / mass
    out[9] = -p.gravity_m_s2 + (u1 * bz - p.drag_z_n_s_m * (x[9] - wind_z)) / mass
    ix = p.inertia_x_kg_m2
    iy = p.inertia_y_kg_m2
    iz = p.inertia_z_kg_m2
    jr = p.rotor_inertia_kg_m2
    out[10] = (u_roll - (iz - iy) * wy * wz - jr * wy * omega_res - p.drag_roll_n_m_s * wx) / ix
    out[11] = (u_pitch - (ix - iz) * wz * wx + jr * wx * omega_res
               - p.drag_pitch_n_m_s * wy) / iy
    out[12] = (u_yaw - (iy - ix) * wx * wy - p.drag_yaw_n_m_s * wz) / iz


@jit(inline=True)
def _rigid_derivative(x, inputs, stage, out):
    """Give d/dt of the 13-state in still air; ``inputs``: (U1, torques, Omega, p)."""
    u1, u_roll, u_pitch, u_yaw, omega_res, p = inputs
    rigid_motion(x, u1, u_roll, u_pitch, u_yaw, omega_res, p, 0.0, 0.0, 0.0, out)


_rk4 = rk4_step(_rigid_derivative)
_euler = euler_step(_rigid_derivative)


@jit
def advance_rigid(x, forces_cmd_n, effectiveness, dt_s, n_steps, constants):
    """Integrate the 13-state in place, ``n_steps`` RK4 steps of ``dt_s``, commands held.

    Same actuator model as ``dynamics.advance`` (``delivered_wrench``); the quaternion is
    renormalised after each step. Returns the true wrench applied.
    """
    return advance_rigid_with(x, forces_cmd_n, effectiveness, dt_s, n_steps, constants,
                              np.empty((5, RIGID_STATE_SIZE)))


@jit
def advance_rigid_with(x, forces_cmd_n, effectiveness, dt_s, n_steps, constants, scratch):
    """``advance_rigid`` with caller-owned work space (5 x 13 floats): the flight kernel's."""
    p = constants[0]
    omega_res = residual_rotor_speed(forces_cmd_n, p.thrust_coefficient_n_s2,
                                     p.rotor_thrust_max_n)
    u1, u_roll, u_pitch, u_yaw = delivered_wrench(forces_cmd_n, effectiveness, p)
    inputs = (u1, u_roll, u_pitch, u_yaw, omega_res, p)
    for _ in range(n_steps):
        if p.euler:
            _euler(x, dt_s, inputs, scratch)
        else:
            _rk4(x, dt_s, inputs, scratch)
        x[3], x[4], x[5], x[6] = quaternion_normalized(x[3], x[4], x[5], x[6])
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
    vbx, vby, vbz = rotate_transposed(quaternion_to_matrix(qx, qy, qz, qw), (x[7], x[8], x[9]))
    return (x[0], x[1], x[2], qx, qy, qz, qw, vbx, vby, vbz, x[10], x[11], x[12])


def rigid_state_from_euler(state):
    """Return the 13-state of a 12-state of eq. 1 (Euler angles and rates): same motion.

    A case's ``initial_state`` is written in Euler terms; its quaternion and body rates are
    those the Odometry conversion gives (``frames.state_to_odometry``).
    """
    fields = state_to_odometry(np.asarray(state, dtype=np.float64))
    return np.array(tuple(state[0:3]) + tuple(fields[3:7]) + tuple(state[6:9])
                    + tuple(fields[10:13]), dtype=np.float64)


class RigidBodyPlant:
    """The rigid-body vehicle: the 13-state and the same step interface as ``Plant``.

    ``state`` is the 13-state; ``odometry_fields()`` is what /quad/state carries.
    """

    model = 'rigid_body'

    def __init__(self, vehicle, dt_s, initial_state=None, integrator='rk4'):
        if not dt_s > 0.0:
            raise ValueError(f'physics step must be > 0 s, got {dt_s!r}')
        self.vehicle = vehicle
        self.dt_s = float(dt_s)
        self.integrator = integrator
        self._constants = plant_constants(vehicle, integrator)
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
