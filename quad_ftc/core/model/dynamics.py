"""Quadrotor rigid-body dynamics, rotor mixing and the RK4 plant (docs/model.md §1).

Frames: ENU world, FLU body (REP 103); z up, so gravity is -g on z (paper eq. 1). The
attitude model is the paper's: Euler angles with their rates as the rotational state.
"""

import math

import numpy as np
from quad_ftc.core.jit import jit, JIT_ENABLED
from quad_ftc.core.model.frames import odometry_to_state, state_to_odometry
from quad_ftc.core.model.integrate import euler_step, rk4_step
from quad_ftc.core.model.rotation import body_z, euler_matrix, euler_trig

# State vector layout (12 floats).
X, Y, Z = 0, 1, 2                        # position, world ENU [m]
ROLL, PITCH, YAW = 3, 4, 5               # Euler angles phi, theta, psi [rad]
VX, VY, VZ = 6, 7, 8                     # velocity, world [m/s]
ROLL_RATE, PITCH_RATE, YAW_RATE = 9, 10, 11  # Euler rates [rad/s]
STATE_SIZE = 12

# The vehicle's constants as the compiled kernels take them, by name: the fields of one
# record (``plant_constants``). Kernels read ``p = constants[0]``, then ``p.mass_kg``.
PLANT_CONSTANTS = np.dtype([(name, np.float64) for name in (
    'mass_kg', 'gravity_m_s2', 'arm_length_m',
    'inertia_x_kg_m2', 'inertia_y_kg_m2', 'inertia_z_kg_m2',   # Ix, Iy, Iz
    'rotor_inertia_kg_m2',                                    # Jr
    'thrust_coefficient_n_s2',                                # b
    'drag_torque_coefficient_n_m_s2',                         # d
    'drag_x_n_s_m', 'drag_y_n_s_m', 'drag_z_n_s_m',           # Kx, Ky, Kz (world)
    'drag_roll_n_m_s', 'drag_pitch_n_m_s', 'drag_yaw_n_m_s',  # K_phi, K_theta, K_psi
    'rotor_thrust_max_n',
    'euler')], align=True)   # 1.0: the plant integrates by forward Euler, 0.0: by RK4
# The integrators a flight file may name (``integrator``): RK4 (the default), forward Euler.
INTEGRATORS = ('rk4', 'euler')


def plant_constants(vehicle, integrator='rk4'):
    """Return a VehicleParams as the kernels take it: a one-element PLANT_CONSTANTS array.

    ``integrator`` (INTEGRATORS): how the plant kernels step the state (the record's
    ``euler`` field).

    A structured array, not a namedtuple: numba takes it from Python at the cost of a float
    array, where a namedtuple costs 1-3 us more a call (measured), which the plant, the
    detector and the reduced-attitude law would pay every tick. Without the jit it is a
    recarray, whose records plain Python reads by attribute as numba does.
    """
    ix, iy, iz = vehicle.inertia_kg_m2
    kx, ky, kz = vehicle.translational_drag_n_s_m
    kphi, ktheta, kpsi = vehicle.rotational_drag_n_m_s
    constants = np.zeros(1, dtype=PLANT_CONSTANTS)
    constants[0] = (vehicle.mass_kg, vehicle.gravity_m_s2, vehicle.arm_length_m, ix, iy, iz,
                    vehicle.rotor_inertia_kg_m2, vehicle.thrust_coefficient_n_s2,
                    vehicle.drag_torque_coefficient_n_m_s2, kx, ky, kz, kphi, ktheta, kpsi,
                    vehicle.rotor_thrust_max_n, 1.0 if integrator == 'euler' else 0.0)
    return constants if JIT_ENABLED else constants.view(np.recarray)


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
def delivered_wrench(forces_cmd_n, effectiveness, p):
    """(U1, U_roll, U_pitch, U_yaw) the rotors deliver for held commands (both plants).

    ``p``: the PLANT_CONSTANTS record (``plant_constants(vehicle)[0]``).

    Commands are clamped to [0, rotor_thrust_max_n] (``clamp_thrust``); each rotor then
    delivers ``effectiveness[i] * F_i`` (eq. 5, effectiveness = 1 - gamma).
    """
    f0 = effectiveness[0] * clamp_thrust(forces_cmd_n[0], p.rotor_thrust_max_n)
    f1 = effectiveness[1] * clamp_thrust(forces_cmd_n[1], p.rotor_thrust_max_n)
    f2 = effectiveness[2] * clamp_thrust(forces_cmd_n[2], p.rotor_thrust_max_n)
    f3 = effectiveness[3] * clamp_thrust(forces_cmd_n[3], p.rotor_thrust_max_n)
    return mix_compiled(f0, f1, f2, f3, p.arm_length_m, p.thrust_coefficient_n_s2,
                        p.drag_torque_coefficient_n_m_s2)


@jit(inline=True)
def eq1_motion(x, u1, u_roll, u_pitch, u_yaw, omega_res, p, wind_x, wind_y, wind_z, out):
    """Paper eq. 1 (with the two typo fixes of docs/model.md): dx/dt of the 12-state model.

    The wrench (U1 [N], torques [N m]) and Omega [rad/s] are what the rotors deliver; ``p``
    the PLANT_CONSTANTS record. Translational drag acts on the air-relative velocity v - w,
    ``wind_*`` [m/s] in the world (0 in still air, where v - 0.0 is v to the bit).
    """
    trig = euler_trig(x[ROLL], x[PITCH], x[YAW])
    axis_x, axis_y, _ = body_z(euler_matrix(trig))
    c_phi = trig[1]
    c_theta = trig[3]
    roll_rate = x[ROLL_RATE]
    pitch_rate = x[PITCH_RATE]
    yaw_rate = x[YAW_RATE]
    mass = p.mass_kg
    out[X] = x[VX]
    out[Y] = x[VY]
    out[Z] = x[VZ]
    out[ROLL] = roll_rate
    out[PITCH] = pitch_rate
    out[YAW] = yaw_rate
    out[VX] = (u1 * axis_x - p.drag_x_n_s_m * (x[VX] - wind_x)) / mass
    out[VY] = (u1 * axis_y - p.drag_y_n_s_m * (x[VY] - wind_y)) / mass
    # U1 c_phi c_theta as eq. 1 groups it, (U1 c_phi) c_theta: U1 R33 = U1 (c_phi c_theta)
    # rounds differently, and the flights' numbers are this order's.
    out[VZ] = -p.gravity_m_s2 + (u1 * c_phi * c_theta - p.drag_z_n_s_m * (x[VZ] - wind_z)) / mass
    ix = p.inertia_x_kg_m2
    iy = p.inertia_y_kg_m2
    iz = p.inertia_z_kg_m2
    jr = p.rotor_inertia_kg_m2
    out[ROLL_RATE] = (u_roll + (iy - iz) * pitch_rate * yaw_rate - jr * pitch_rate * omega_res
                      - p.drag_roll_n_m_s * roll_rate) / ix
    out[PITCH_RATE] = (u_pitch + (iz - ix) * roll_rate * yaw_rate + jr * roll_rate * omega_res
                       - p.drag_pitch_n_m_s * pitch_rate) / iy
    out[YAW_RATE] = (u_yaw + (ix - iy) * roll_rate * pitch_rate
                     - p.drag_yaw_n_m_s * yaw_rate) / iz


@jit(inline=True)
def _derivative(x, inputs, stage, out):
    """Eq. 1 in still air; ``inputs``: (U1, U_roll, U_pitch, U_yaw, Omega, constants record)."""
    u1, u_roll, u_pitch, u_yaw, omega_res, p = inputs
    eq1_motion(x, u1, u_roll, u_pitch, u_yaw, omega_res, p, 0.0, 0.0, 0.0, out)


_rk4 = rk4_step(_derivative)
_euler = euler_step(_derivative)


@jit
def advance(x, forces_cmd_n, effectiveness, dt_s, n_steps, constants):
    """Integrate the plant in place for ``n_steps`` steps of ``dt_s`` (RK4, or Euler).

    The rotor thrusts are held over the interval (zero-order hold, as a motor driver holds
    its last command), as ``delivered_wrench`` gives them. ``constants``:
    ``plant_constants``. Returns the true wrench applied: (U1, U_roll, U_pitch, U_yaw).
    """
    return advance_with(x, forces_cmd_n, effectiveness, dt_s, n_steps, constants,
                        np.empty((5, 12)))


@jit
def advance_with(x, forces_cmd_n, effectiveness, dt_s, n_steps, constants, scratch):
    """``advance`` with caller-owned work space (5 x 12 floats): the flight kernel's form.

    A loop of many flights then allocates nothing per tick; the arithmetic is identical.
    """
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
    return u1, u_roll, u_pitch, u_yaw


class Plant:
    """The simulated vehicle of eq. 1: its state and a fixed-step RK4 integrator.

    ``step(forces, effectiveness)`` advances one control period (``substeps`` RK4 steps of
    ``dt_s``), so the offline runner and the plant_sim node take identical steps.
    """

    model = 'paper'

    def __init__(self, vehicle, dt_s, initial_state=None, integrator='rk4'):
        if not dt_s > 0.0:
            raise ValueError(f'physics step must be > 0 s, got {dt_s!r}')
        self.vehicle = vehicle
        self.dt_s = float(dt_s)
        self.integrator = integrator
        self._constants = plant_constants(vehicle, integrator)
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
