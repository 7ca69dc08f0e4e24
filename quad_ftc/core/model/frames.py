"""Frame conversions between the paper's Euler state and REP 103/105 messages.

The plant integrates Euler angles and their rates (paper eq. 1); nav_msgs/Odometry carries a
quaternion, the velocity and the angular velocity in the body frame (REP 105: twist in
child_frame_id). The node graph sends the state through these functions and back; the
offline runner applies the same round trip to what its controllers see, so both give
bit-identical numbers.

Euler convention: ZYX (yaw psi, then pitch theta, then roll phi), body FLU, world ENU; the
rotation maths itself is ``rotation``'s.
"""

import math

import numpy as np
from quad_ftc.core.jit import jit, source
from quad_ftc.core.model.rotation import (body_rates_to_euler_rates, euler_matrix,
                                          euler_rates_to_body_rates, euler_to_quaternion,
                                          euler_trig, MIN_COS_PITCH, quaternion_to_euler,
                                          quaternion_to_euler_arguments, rotate,
                                          rotate_transposed)


@jit
def state_to_odometry(state):
    """Convert the 12-state to Odometry fields (a 13-tuple, SI units).

    Position (3), quaternion x y z w (4), body velocity R^T v (3), body angular velocity
    W(roll, pitch) times the Euler rates (3).
    """
    return state_to_odometry_trig(state, euler_trig(state[3], state[4], state[5]))


@jit
def state_to_odometry_trig(state, trig):
    """Convert as ``state_to_odometry`` does, the state's ``euler_trig`` given.

    A caller that needs the attitude's sines and cosines too computes them once (the world's
    accelerometer, in the flight kernel).
    """
    roll = state[3]
    pitch = state[4]
    yaw = state[5]
    qx, qy, qz, qw = euler_to_quaternion(roll, pitch, yaw)
    vbx, vby, vbz = rotate_transposed(euler_matrix(trig), (state[6], state[7], state[8]))
    p, q, r = euler_rates_to_body_rates(trig, (state[9], state[10], state[11]))
    return (state[0], state[1], state[2], qx, qy, qz, qw, vbx, vby, vbz, p, q, r)


@jit
def odometry_to_state(fields):
    """Invert ``state_to_odometry``: return the 12-state as a tuple."""
    roll, pitch, yaw, vx, vy, vz, sr, cr, sp, cp = pose_to_state(fields)
    droll, dpitch, dyaw = body_rates_to_euler_rates((sr, cr, sp, cp),
                                                    (fields[10], fields[11], fields[12]))
    return (fields[0], fields[1], fields[2], roll, pitch, yaw, vx, vy, vz,
            droll, dpitch, dyaw)


@jit
def pose_to_state(fields):
    """Return the part of ``odometry_to_state`` that reads the pose only (fields 3-9).

    A 10-tuple: roll, pitch, yaw [rad], the world velocity [m/s], and sin, cos of roll and
    pitch (what the body rates' conversion reads). A world's measured pose is held between
    its samples (core/sim/world_tick.py), so this part is computed once a sample, not once
    a tick.
    """
    roll, pitch, yaw = quaternion_to_euler(fields[3], fields[4], fields[5], fields[6])
    trig = euler_trig(roll, pitch, yaw)
    vx, vy, vz = rotate(euler_matrix(trig), (fields[7], fields[8], fields[9]))
    return roll, pitch, yaw, vx, vy, vz, trig[0], trig[1], trig[2], trig[3]


def observed_state(state):
    """Return the state as a controller sees it after the Odometry round trip."""
    return odometry_to_state(state_to_odometry(state))


def observed_angles(angles):
    """Return setpoint angles after the quaternion round trip of their message."""
    return quaternion_to_euler(*euler_to_quaternion(angles[0], angles[1], angles[2]))


# -- array versions (the bag scorer converts every tick of a flight at once) ----------------

def _elementwise(function, *arrays):
    """Apply a ``math`` function element by element to 1-D arrays; return a float64 array.

    NumPy's SIMD atan2 and asin differ from libm in the last bit on some CPUs, and the scalar
    conversions above call libm (compiled by numba or not): going through ``math`` keeps the
    array versions bit-identical to them.
    """
    lists = [np.asarray(a, dtype=np.float64).tolist() for a in arrays]
    return np.fromiter(map(function, *lists), dtype=np.float64, count=len(lists[0]))


def quaternion_to_euler_arrays(x, y, z, w):
    """``quaternion_to_euler`` of 1-D arrays: (roll, pitch, yaw) arrays, equal to the bit."""
    x, y, z, w = (np.asarray(a, dtype=np.float64) for a in (x, y, z, w))
    with np.errstate(all='ignore'):   # IEEE results without warnings, as the scalar version
        return _quaternion_to_euler_arrays(x, y, z, w)


def _quaternion_to_euler_arrays(x, y, z, w):
    roll_y, roll_x, sin_pitch, yaw_y, yaw_x = source(quaternion_to_euler_arguments)(x, y, z, w)
    roll = _elementwise(math.atan2, roll_y, roll_x)
    # min(1.0, max(-1.0, s)) as Python and numba evaluate it: a NaN becomes -1.0.
    clamped = np.where(sin_pitch > -1.0, sin_pitch, -1.0)
    clamped = np.where(clamped < 1.0, clamped, 1.0)
    pitch = _elementwise(math.asin, clamped)
    yaw = _elementwise(math.atan2, yaw_y, yaw_x)
    return roll, pitch, yaw


def odometry_to_state_arrays(fields):
    """``odometry_to_state`` of an (n, 13) array of Odometry fields: the (n, 12) states.

    Row by row equal to the bit to the scalar function (a test checks it).
    """
    fields = np.asarray(fields, dtype=np.float64).reshape(-1, 13)
    with np.errstate(all='ignore'):   # IEEE results without warnings, as the scalar version
        return _odometry_to_state_arrays(fields)


def _odometry_to_state_arrays(fields):
    roll, pitch, yaw = quaternion_to_euler_arrays(fields[:, 3], fields[:, 4], fields[:, 5],
                                                  fields[:, 6])
    trig = tuple(_elementwise(function, angle) for angle in (roll, pitch, yaw)
                 for function in (math.sin, math.cos))
    sr, cr, sp, cp = trig[0:4]
    vx, vy, vz = source(rotate)(source(euler_matrix)(trig),
                                (fields[:, 7], fields[:, 8], fields[:, 9]))
    # body_rates_to_euler_rates, its clamp as np.where (a branch has no array form).
    p = fields[:, 10]
    q = fields[:, 11]
    r = fields[:, 12]
    cos_pitch = np.where(np.abs(cp) > MIN_COS_PITCH, cp, np.copysign(MIN_COS_PITCH, cp))
    dyaw = (sr * q + cr * r) / cos_pitch
    droll = p + sp * dyaw
    dpitch = cr * q - sr * r
    return np.column_stack([fields[:, 0], fields[:, 1], fields[:, 2], roll, pitch, yaw, vx, vy,
                            vz, droll, dpitch, dyaw])
