"""Rotors with dynamics: their speeds in the plant state, and the plants' step in a world.

In the ideal world (today's numbers) a rotor's thrust follows its command within the tick:
``dynamics.advance`` holds the commanded thrusts over the tick. In a world with rotor
dynamics (core/sim/world.py) each rotor's speed w_i [rad/s] follows the first-order lag of
PX4's Gazebo motor model on rotor speed (PX4-SITL_gazebo-classic include/common.h:121-160;
spin-up and spin-down time constants of its own, iris.sdf.jinja:358-359):

    w_i' = (w_cmd,i - w_i) / tau,  tau = tau_up if w_cmd,i > w_i else tau_down

solved exactly over each physics step (w_cmd is held): the speeds are four numbers after the
plant's state (``WithRotors.full_state``), and the RK4 step of the body reads the thrusts of
the step's start, middle and end. From the actual speeds: thrust F_i = e_i b w_i^2 and drag
torque e_i d w_i^2 (e_i the propeller's effectiveness, eq. 5), the residual speed
Omega = -w_1 + w_2 - w_3 + w_4 of the rotor gyroscope (eq. 1). The speed command is
sqrt(m_i F_cmd,i / b), F_cmd clamped to [0, rotor_thrust_max_n] (so w <= sqrt(max / b)),
m_i the motor's effectiveness (faults.py ``mode: motor``).

Without dynamics (``ROTOR_INSTANT``) the speed is its command at once (a decay of 0): the
ideal world's thrust, with a motor fault's lower speed in the gyroscope.
"""

import math

import numpy as np
from quad_ftc.core.jit import jit
from quad_ftc.core.model.dynamics import (clamp_thrust, eq1_motion, mix_compiled,
                                          plant_constants, STATE_SIZE)
from quad_ftc.core.model.integrate import euler_step, rk4_step
from quad_ftc.core.model.rigid_body import rigid_motion
from quad_ftc.core.model.rotation import (euler_matrix, euler_trig, quaternion_normalized,
                                          quaternion_to_matrix, rotate_transposed)

ROTOR_COUNT = 4
# rotor_constants layout: kind, then e^(-h/2tau), e^(-h/tau) spinning up, the same down
ROTOR_INSTANT, ROTOR_FIRST_ORDER = 0.0, 1.0


def rotor_constants(dynamics, time_constant_up_s=None, time_constant_down_s=None,
                    physics_dt_s=None):
    """Pack a world's rotor model for the kernels: a float64 array.

    Its kind, then per direction (up, down) the speed's decay over half a physics step and
    over a whole one, e^(-h/2tau) and e^(-h/tau). ``none``: decays of 0, so the speed is its
    command at once.
    """
    if dynamics == 'none':
        return np.array([ROTOR_INSTANT, 0.0, 0.0, 0.0, 0.0])
    for name, value in (('time_constant_up_s', time_constant_up_s),
                        ('time_constant_down_s', time_constant_down_s),
                        ('physics_dt_s', physics_dt_s)):
        if not (value is not None and value > 0.0):
            raise ValueError(f'{name} must be > 0 s, got {value!r}')
    h = physics_dt_s
    return np.array([ROTOR_FIRST_ORDER,
                     math.exp(-0.5 * h / time_constant_up_s), math.exp(-h / time_constant_up_s),
                     math.exp(-0.5 * h / time_constant_down_s),
                     math.exp(-h / time_constant_down_s)])


@jit(inline=True)
def speed_command_rad_s(force_cmd_n, motor_effectiveness, p):
    """Return a rotor's speed command [rad/s]: sqrt(m F / b) of its clamped thrust command."""
    return math.sqrt(motor_effectiveness * clamp_thrust(force_cmd_n, p.rotor_thrust_max_n)
                     / p.thrust_coefficient_n_s2)


@jit(inline=True)
def set_speed_commands(x, base, forces_cmd_n, motor_effectiveness, p, rotors, command, decay):
    """Fill ``command`` (4) and ``decay`` (4 x 2: half step, whole step) for a tick.

    ``x[base:base + 4]`` are the rotor speeds. Each rotor's time constant is chosen once a
    tick: its command is held, so its speed never crosses it within the tick.
    """
    for i in range(ROTOR_COUNT):
        w_cmd = speed_command_rad_s(forces_cmd_n[i], motor_effectiveness[i], p)
        command[i] = w_cmd
        if rotors[0] == ROTOR_INSTANT:
            x[base + i] = w_cmd   # from the step's start
        up = 1 if w_cmd > x[base + i] else 3
        decay[i, 0] = rotors[up]
        decay[i, 1] = rotors[up + 1]


@jit(inline=True)
def rotor_wrench(w0, w1, w2, w3, propeller_effectiveness, p):
    """(U1, U_roll, U_pitch, U_yaw, Omega) of rotors at speeds w0..w3 [rad/s]."""
    b = p.thrust_coefficient_n_s2
    u1, u_roll, u_pitch, u_yaw = mix_compiled(
        propeller_effectiveness[0] * (b * (w0 * w0)), propeller_effectiveness[1] * (b * (w1 * w1)),
        propeller_effectiveness[2] * (b * (w2 * w2)), propeller_effectiveness[3] * (b * (w3 * w3)),
        p.arm_length_m, b, p.drag_torque_coefficient_n_m_s2)
    return u1, u_roll, u_pitch, u_yaw, -w0 + w1 - w2 + w3


@jit(inline=True)
def _speeds_at(x, base, command, decay, j):
    """Return the speeds after a share j of a step (0: half, 1: whole): the exact lag.

    w(t) = w_cmd + (w(0) - w_cmd) e^(-t/tau).
    """
    return (command[0] + (x[base] - command[0]) * decay[0, j],
            command[1] + (x[base + 1] - command[1]) * decay[1, j],
            command[2] + (x[base + 2] - command[2]) * decay[2, j],
            command[3] + (x[base + 3] - command[3]) * decay[3, j])


@jit(inline=True)
def _stage_wrenches(x, base, command, decay, start, propeller, p):
    """Return the rotors' wrench at a step's start, middle and end: three 5-tuples.

    ``start``: the wrench at the step's start (the end's of the step before: the speeds
    there are the same expression of the same numbers). Tuples, not an array, so the RK4
    step and its derivative take no array in their inputs (each array a call passes costs
    two reference counts: 30 % of a world tick, measured).
    """
    mid = _speeds_at(x, base, command, decay, 0)
    end = _speeds_at(x, base, command, decay, 1)
    return (start, rotor_wrench(mid[0], mid[1], mid[2], mid[3], propeller, p),
            rotor_wrench(end[0], end[1], end[2], end[3], propeller, p))


@jit(inline=True)
def _eq1_world_derivative(x, inputs, stage, out):
    """Give d/dt of eq. 1 in moving air; ``inputs``: (stage wrenches, wind, p)."""
    wrench, wind, p = inputs
    u1, u_roll, u_pitch, u_yaw, omega_res = wrench[stage]
    eq1_motion(x, u1, u_roll, u_pitch, u_yaw, omega_res, p, wind[0], wind[1], wind[2], out)


@jit(inline=True)
def _rigid_world_derivative(x, inputs, stage, out):
    """Give d/dt of the rigid body in moving air; ``inputs`` as eq. 1's."""
    wrench, wind, p = inputs
    u1, u_roll, u_pitch, u_yaw, omega_res = wrench[stage]
    rigid_motion(x, u1, u_roll, u_pitch, u_yaw, omega_res, p, wind[0], wind[1], wind[2], out)


_eq1_rk4 = rk4_step(_eq1_world_derivative)
_rigid_rk4 = rk4_step(_rigid_world_derivative)
_eq1_euler = euler_step(_eq1_world_derivative)
_rigid_euler = euler_step(_rigid_world_derivative)
# advance_in_world's work space: RK4's 5 rows, then the speed commands (row 5) and the
# decays (rows 6-9, 2 columns).
SCRATCH_ROWS = 10


@jit
def advance_in_world(x, forces_cmd_n, propeller_effectiveness, motor_effectiveness, wind_m_s,
                     dt_s, n_steps, constants, rotors, scratch):
    """Integrate a plant with rotor speeds in place: ``n_steps`` RK4 steps, inputs held.

    ``x``: the plant state then its 4 rotor speeds (16 floats: eq. 1; 17: the rigid body,
    whose quaternion is renormalised after each step, as ``rigid_body.advance_rigid``). RK4
    integrates the plant; each step's rotor thrusts come from the lag's exact solution at
    the step's start, middle and end (RK4's three instants). ``wind_m_s``: the air's
    velocity in the world, held over the steps. ``rotors``: ``rotor_constants``.
    ``scratch``: (SCRATCH_ROWS, len(x)).
    """
    p = constants[0]
    base = len(x) - ROTOR_COUNT
    body = x[:base]
    command = scratch[5, :ROTOR_COUNT]
    decay = scratch[6:10, :2]
    set_speed_commands(x, base, forces_cmd_n, motor_effectiveness, p, rotors, command, decay)
    wind = (wind_m_s[0], wind_m_s[1], wind_m_s[2])
    work = scratch[:5]
    start = rotor_wrench(x[base], x[base + 1], x[base + 2], x[base + 3],
                         propeller_effectiveness, p)
    for _ in range(n_steps):
        wrenches = _stage_wrenches(x, base, command, decay, start, propeller_effectiveness, p)
        start = wrenches[2]
        inputs = (wrenches, wind, p)
        if base == STATE_SIZE:
            if p.euler:
                _eq1_euler(body, dt_s, inputs, work)
            else:
                _eq1_rk4(body, dt_s, inputs, work)
        else:
            if p.euler:
                _rigid_euler(body, dt_s, inputs, work)
            else:
                _rigid_rk4(body, dt_s, inputs, work)
            x[3], x[4], x[5], x[6] = quaternion_normalized(x[3], x[4], x[5], x[6])
        for i in range(ROTOR_COUNT):
            x[base + i] = command[i] + (x[base + i] - command[i]) * decay[i, 1]


@jit(inline=True)
def delayed_command(k, forces_cmd_n, ring, before_n):
    """Put tick k's rotor command in ``ring``; return the one that acts: tick k - D's.

    ``ring``: (D + 1, 4), a command delay of D ticks; ``before_n`` (4) acts before tick D.
    A 4-tuple. Inlined (no view: see world_tick.world_sense_in).
    """
    size = ring.shape[0]
    delay = size - 1
    slot = k % size
    for j in range(ROTOR_COUNT):
        ring[slot, j] = forces_cmd_n[j]
    if k < delay:
        return (before_n[0], before_n[1], before_n[2], before_n[3])
    a = (k - delay) % size
    return (ring[a, 0], ring[a, 1], ring[a, 2], ring[a, 3])


@jit(inline=True)
def body_to_world_matrix(x):
    """Return the body -> world rotation of either plant's state ``x`` (Euler or quaternion)."""
    if len(x) - ROTOR_COUNT == STATE_SIZE:
        return euler_matrix(euler_trig(x[3], x[4], x[5]))
    return quaternion_to_matrix(x[3], x[4], x[5], x[6])


@jit(inline=True)
def specific_force_m_s2(x, propeller_effectiveness, wind_m_s, constants):
    """Return what an accelerometer at the CoM reads, body frame [m/s^2]: (thrust + drag) / m.

    From the state and rotor speeds ``x`` (either plant with rotors) and the air's velocity:
    thrust along body z, plus R^T of the world drag -K (v - w); gravity is not felt.
    """
    return specific_force_in_m_s2(x, body_to_world_matrix(x), propeller_effectiveness,
                                  wind_m_s, constants)


@jit(inline=True)
def specific_force_in_m_s2(x, body_to_world, propeller_effectiveness, wind_m_s, constants):
    """Return ``specific_force_m_s2``, with ``body_to_world_matrix(x)`` given.

    The flight kernel has the attitude's sines and cosines from the truth's Odometry already.
    """
    p = constants[0]
    base = len(x) - ROTOR_COUNT
    u1, _, _, _, _ = rotor_wrench(x[base], x[base + 1], x[base + 2], x[base + 3],
                                  propeller_effectiveness, p)
    v = 6 if base == STATE_SIZE else 7
    drag_x, drag_y, drag_z = rotate_transposed(body_to_world, (
        -p.drag_x_n_s_m * (x[v] - wind_m_s[0]), -p.drag_y_n_s_m * (x[v + 1] - wind_m_s[1]),
        -p.drag_z_n_s_m * (x[v + 2] - wind_m_s[2])))
    m = p.mass_kg
    return drag_x / m, drag_y / m, (u1 + drag_z) / m


class WithRotors:
    """A plant (``dynamics.Plant``, ``rigid_body.RigidBodyPlant``) with rotor speeds.

    ``full_state`` is the plant's state followed by the four speeds [rad/s], which start at
    rest on ``initial_forces_n`` (the steady speeds of the initial command, as the ideal
    world's thrust is at t = 0); the plant's ``state`` is a view of its first part, so
    everything that reads it (odometry, termination) reads the truth.
    """

    def __init__(self, plant, initial_forces_n):
        self.plant = plant
        self.model = plant.model
        self.vehicle = plant.vehicle
        self.dt_s = plant.dt_s
        self.constants = plant_constants(plant.vehicle, plant.integrator)
        p = self.constants[0]
        speeds = [speed_command_rad_s(float(f), 1.0, p) for f in initial_forces_n]
        self.full_state = np.concatenate([plant.state, speeds])
        plant.state = self.full_state[:len(plant.state)]

    @property
    def state(self):
        """Return the plant's own part of ``full_state`` (a view)."""
        return self.plant.state

    @property
    def rotor_speeds_rad_s(self):
        """Return the four rotor speeds (a view)."""
        return self.full_state[-ROTOR_COUNT:]

    def odometry_fields(self):
        """Return the plant's odometry fields (the truth)."""
        return self.plant.odometry_fields()

    def observed_state(self):
        """Return the truth's Euler 12-state through the Odometry conversion."""
        return self.plant.observed_state()
