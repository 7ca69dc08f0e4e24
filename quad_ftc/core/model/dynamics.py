"""Quadrotor rigid-body dynamics, rotor mixing and the RK4 plant (docs/model.md §1).

Frames: ENU world, FLU body (REP 103); z up, so gravity is -g on z (paper eq. 1). The
attitude model is the paper's: Euler angles with their rates as the rotational state.
"""

import math

import numpy as np
from quad_ftc.core.jit import jit
from quad_ftc.core.model.frames import odometry_to_state, state_to_odometry

# State vector layout (12 floats).
X, Y, Z = 0, 1, 2                        # position, world ENU [m]
ROLL, PITCH, YAW = 3, 4, 5               # Euler angles phi, theta, psi [rad]
VX, VY, VZ = 6, 7, 8                     # velocity, world [m/s]
ROLL_RATE, PITCH_RATE, YAW_RATE = 9, 10, 11  # Euler rates [rad/s]
STATE_SIZE = 12

# Packed constants for the compiled kernel (index names for readability).
(_M, _G, _L, _IX, _IY, _IZ, _JR, _B, _D, _KX, _KY, _KZ, _KPHI, _KTHETA, _KPSI,
 _FMAX) = range(16)


def plant_constants(vehicle):
    """Pack a VehicleParams into the float64 array the compiled kernels take."""
    ix, iy, iz = vehicle.inertia_kg_m2
    kx, ky, kz = vehicle.translational_drag_n_s_m
    kphi, ktheta, kpsi = vehicle.rotational_drag_n_m_s
    return np.array([vehicle.mass_kg, vehicle.gravity_m_s2, vehicle.arm_length_m,
                     ix, iy, iz, vehicle.rotor_inertia_kg_m2,
                     vehicle.thrust_coefficient_n_s2, vehicle.drag_torque_coefficient_n_m_s2,
                     kx, ky, kz, kphi, ktheta, kpsi, vehicle.rotor_thrust_max_n],
                    dtype=np.float64)


def mix(f1, f2, f3, f4, arm_length_m, thrust_coefficient, drag_coefficient):
    """Rotor thrusts [N] to (U1 [N], U_roll, U_pitch, U_yaw [N m]) (plus configuration).

    Rotor 1 front (+x), 2 right (-y), 3 rear (-x), 4 left (+y); 1 and 3 spin CCW, 2 and 4
    CW. Works on floats and on numpy arrays alike.
    """
    u1 = f1 + f2 + f3 + f4
    u_roll = arm_length_m * (f4 - f2)
    u_pitch = arm_length_m * (f3 - f1)
    u_yaw = drag_coefficient / thrust_coefficient * (f1 - f2 + f3 - f4)
    return u1, u_roll, u_pitch, u_yaw


# The same function compiled, for kernels (``mix`` itself stays plain: the bag scorer calls it
# on arrays without importing numba).
mix_compiled = jit(mix)


@jit
def allocate(u1, u_roll, u_pitch, u_yaw, arm_length_m, thrust_coefficient, drag_coefficient):
    """Inverse of ``mix``: (U1, U_roll, U_pitch, U_yaw) to rotor thrusts (F1..F4) [N]."""
    collective = 0.25 * u1
    roll = u_roll / (2.0 * arm_length_m)
    pitch = u_pitch / (2.0 * arm_length_m)
    yaw = thrust_coefficient * u_yaw / (4.0 * drag_coefficient)
    return (collective - pitch + yaw, collective - roll - yaw,
            collective + pitch + yaw, collective + roll - yaw)


@jit
def clamp_thrust(force_n, rotor_thrust_max_n):
    """Clamp a thrust command to what a rotor gives, [0, max]; NaN gives 0 (motor off)."""
    if not force_n > 0.0:   # also catches NaN from a controller that has failed
        return 0.0
    return min(force_n, rotor_thrust_max_n)


@jit
def residual_rotor_speed(forces_n, thrust_coefficient, rotor_thrust_max_n):
    """Omega = -Omega1 + Omega2 - Omega3 + Omega4 [rad/s] (eq. 1), from commanded thrusts.

    Thrusts are clamped to what a rotor can give, [0, max]. A loss of effectiveness is a
    damaged propeller, not a slower motor, so the speeds follow the commands.
    """
    omega = 0.0
    for i in range(4):
        speed = math.sqrt(clamp_thrust(forces_n[i], rotor_thrust_max_n) / thrust_coefficient)
        omega += speed if i % 2 == 1 else -speed
    return omega


def rotor_speeds_rad_s(forces_n, thrust_coefficient, rotor_thrust_max_n):
    """Rotor speeds Omega_i = sqrt(F_i / b) [rad/s] of thrust commands (clamped)."""
    return [math.sqrt(clamp_thrust(f, rotor_thrust_max_n) / thrust_coefficient)
            for f in forces_n]


@jit
def _derivative(x, u1, u_roll, u_pitch, u_yaw, omega_res, p, out):
    """Paper eq. 1 (with the two typo fixes of docs/model.md): dx/dt of the 12-state model."""
    s_phi = math.sin(x[ROLL])
    c_phi = math.cos(x[ROLL])
    s_theta = math.sin(x[PITCH])
    c_theta = math.cos(x[PITCH])
    s_psi = math.sin(x[YAW])
    c_psi = math.cos(x[YAW])
    roll_rate = x[ROLL_RATE]
    pitch_rate = x[PITCH_RATE]
    yaw_rate = x[YAW_RATE]
    mass = p[_M]
    out[X] = x[VX]
    out[Y] = x[VY]
    out[Z] = x[VZ]
    out[ROLL] = roll_rate
    out[PITCH] = pitch_rate
    out[YAW] = yaw_rate
    out[VX] = (u1 * (c_phi * s_theta * c_psi + s_phi * s_psi) - p[_KX] * x[VX]) / mass
    out[VY] = (u1 * (c_phi * s_theta * s_psi - s_phi * c_psi) - p[_KY] * x[VY]) / mass
    out[VZ] = -p[_G] + (u1 * c_phi * c_theta - p[_KZ] * x[VZ]) / mass
    ix = p[_IX]
    iy = p[_IY]
    iz = p[_IZ]
    jr = p[_JR]
    out[ROLL_RATE] = (u_roll + (iy - iz) * pitch_rate * yaw_rate - jr * pitch_rate * omega_res
                      - p[_KPHI] * roll_rate) / ix
    out[PITCH_RATE] = (u_pitch + (iz - ix) * roll_rate * yaw_rate + jr * roll_rate * omega_res
                       - p[_KTHETA] * pitch_rate) / iy
    out[YAW_RATE] = (u_yaw + (ix - iy) * roll_rate * pitch_rate - p[_KPSI] * yaw_rate) / iz


@jit
def advance(x, forces_cmd_n, effectiveness, dt_s, n_steps, p):
    """Integrate the plant in place for ``n_steps`` RK4 steps of ``dt_s``.

    The rotor thrusts are held over the interval (zero-order hold, as a motor driver holds
    its last command). Commands are clamped to [0, rotor_thrust_max_n] (``clamp_thrust``);
    each rotor then delivers ``effectiveness[i] * F_i`` (eq. 5, effectiveness = 1 - gamma).
    Returns the true wrench applied: (U1, U_roll, U_pitch, U_yaw).
    """
    return advance_with(x, forces_cmd_n, effectiveness, dt_s, n_steps, p, np.empty((5, 12)))


@jit
def advance_with(x, forces_cmd_n, effectiveness, dt_s, n_steps, p, scratch):
    """``advance`` with caller-owned work space (5 x 12 floats): the flight kernel's form.

    A loop of many flights then allocates nothing per tick; the arithmetic is identical.
    """
    omega_res = residual_rotor_speed(forces_cmd_n, p[_B], p[_FMAX])
    f0 = effectiveness[0] * clamp_thrust(forces_cmd_n[0], p[_FMAX])
    f1 = effectiveness[1] * clamp_thrust(forces_cmd_n[1], p[_FMAX])
    f2 = effectiveness[2] * clamp_thrust(forces_cmd_n[2], p[_FMAX])
    f3 = effectiveness[3] * clamp_thrust(forces_cmd_n[3], p[_FMAX])
    u1, u_roll, u_pitch, u_yaw = mix_compiled(f0, f1, f2, f3, p[_L], p[_B], p[_D])
    k1 = scratch[0]
    k2 = scratch[1]
    k3 = scratch[2]
    k4 = scratch[3]
    tmp = scratch[4]
    half = 0.5 * dt_s
    sixth = dt_s / 6.0
    for _ in range(n_steps):
        _derivative(x, u1, u_roll, u_pitch, u_yaw, omega_res, p, k1)
        for j in range(12):
            tmp[j] = x[j] + half * k1[j]
        _derivative(tmp, u1, u_roll, u_pitch, u_yaw, omega_res, p, k2)
        for j in range(12):
            tmp[j] = x[j] + half * k2[j]
        _derivative(tmp, u1, u_roll, u_pitch, u_yaw, omega_res, p, k3)
        for j in range(12):
            tmp[j] = x[j] + dt_s * k3[j]
        _derivative(tmp, u1, u_roll, u_pitch, u_yaw, omega_res, p, k4)
        for j in range(12):
            x[j] += sixth * (k1[j] + 2.0 * k2[j] + 2.0 * k3[j] + k4[j])
    return u1, u_roll, u_pitch, u_yaw


class Plant:
    """The simulated vehicle of eq. 1: its state and a fixed-step RK4 integrator.

    ``step(forces, effectiveness)`` advances one control period (``substeps`` RK4 steps of
    ``dt_s``), so the offline runner and the plant_sim node take identical steps.
    """

    model = 'paper'

    def __init__(self, vehicle, dt_s, initial_state=None):
        if not dt_s > 0.0:
            raise ValueError(f'physics step must be > 0 s, got {dt_s!r}')
        self.vehicle = vehicle
        self.dt_s = float(dt_s)
        self._constants = plant_constants(vehicle)
        self.state = np.zeros(STATE_SIZE)
        if initial_state is not None:
            self.state[:] = initial_state
        self.last_wrench = (0.0, 0.0, 0.0, 0.0)

    def step(self, forces_cmd_n, effectiveness, substeps=1):
        """Advance ``substeps`` physics steps with held rotor commands; return the state."""
        self.last_wrench = advance(self.state, tuple(forces_cmd_n), tuple(effectiveness),
                                   self.dt_s, int(substeps), self._constants)
        return self.state

    def odometry_fields(self):
        """Return the state as nav_msgs/Odometry carries it (13-tuple, SI; ``frames``)."""
        return state_to_odometry(self.state)

    def observed_state(self):
        """Return the 12-state a controller sees, after the Odometry round trip."""
        return odometry_to_state(state_to_odometry(self.state))
