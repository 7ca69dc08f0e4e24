"""Frame conversions between the paper's Euler state and REP 103/105 messages.

The plant integrates Euler angles and their rates (paper eq. 1); nav_msgs/Odometry carries a
quaternion, the velocity and the angular velocity in the body frame (REP 105: twist in
child_frame_id). The node graph sends the state through these functions and back; the
offline runner applies the same round trip to what its controllers see, so both give
bit-identical numbers.

Euler convention: ZYX (yaw psi, then pitch theta, then roll phi), body FLU, world ENU.
"""

import math

import numpy as np
from quad_ftc.core.jit import jit

# Below this |cos(pitch)| the Euler-rate map is singular (gimbal lock): clamp, so a tumbling
# vehicle (e.g. after a total rotor loss) gives large but finite rates instead of NaN.
_MIN_COS_PITCH = 1e-9


@jit
def _trig(roll, pitch, yaw):
    """(sin, cos) of roll, pitch and yaw: the six values both conversions need."""
    return (math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch), math.sin(yaw),
            math.cos(yaw))


@jit
def euler_to_quaternion(roll, pitch, yaw):
    """Convert ZYX Euler angles [rad] to a unit quaternion (x, y, z, w)."""
    cr = math.cos(0.5 * roll)
    sr = math.sin(0.5 * roll)
    cp = math.cos(0.5 * pitch)
    sp = math.sin(0.5 * pitch)
    cy = math.cos(0.5 * yaw)
    sy = math.sin(0.5 * yaw)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


@jit
def quaternion_to_euler(x, y, z, w):
    """Convert a unit quaternion (x, y, z, w) to ZYX Euler angles (roll, pitch, yaw)."""
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sin_pitch = 2.0 * (w * y - z * x)
    pitch = math.asin(min(1.0, max(-1.0, sin_pitch)))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


@jit
def state_to_odometry(state):
    """Convert the 12-state to Odometry fields (a 13-tuple, SI units).

    Position (3), quaternion x y z w (4), body velocity (3), body angular velocity (3).
    """
    roll = state[3]
    pitch = state[4]
    yaw = state[5]
    sr, cr, sp, cp, sy, cy = _trig(roll, pitch, yaw)
    qx, qy, qz, qw = euler_to_quaternion(roll, pitch, yaw)
    vx = state[6]
    vy = state[7]
    vz = state[8]
    # v_body = R^T v_world, R = Rz(yaw) Ry(pitch) Rx(roll)
    vbx = cp * cy * vx + cp * sy * vy - sp * vz
    vby = ((sr * sp * cy - cr * sy) * vx + (sr * sp * sy + cr * cy) * vy + sr * cp * vz)
    vbz = ((cr * sp * cy + sr * sy) * vx + (cr * sp * sy - sr * cy) * vy + cr * cp * vz)
    droll = state[9]
    dpitch = state[10]
    dyaw = state[11]
    # omega_body = W(roll, pitch) * euler_rates
    p = droll - sp * dyaw
    q = cr * dpitch + sr * cp * dyaw
    r = -sr * dpitch + cr * cp * dyaw
    return (state[0], state[1], state[2], qx, qy, qz, qw, vbx, vby, vbz, p, q, r)


@jit
def odometry_to_state(fields):
    """Invert ``state_to_odometry``: return the 12-state as a tuple."""
    roll, pitch, yaw = quaternion_to_euler(fields[3], fields[4], fields[5], fields[6])
    sr, cr, sp, cp, sy, cy = _trig(roll, pitch, yaw)
    vbx = fields[7]
    vby = fields[8]
    vbz = fields[9]
    vx = cp * cy * vbx + (sr * sp * cy - cr * sy) * vby + (cr * sp * cy + sr * sy) * vbz
    vy = cp * sy * vbx + (sr * sp * sy + cr * cy) * vby + (cr * sp * sy - sr * cy) * vbz
    vz = -sp * vbx + sr * cp * vby + cr * cp * vbz
    p = fields[10]
    q = fields[11]
    r = fields[12]
    cos_pitch = cp if abs(cp) > _MIN_COS_PITCH else math.copysign(_MIN_COS_PITCH, cp)
    dyaw = (sr * q + cr * r) / cos_pitch
    droll = p + sp * dyaw
    dpitch = cr * q - sr * r
    return (fields[0], fields[1], fields[2], roll, pitch, yaw, vx, vy, vz,
            droll, dpitch, dyaw)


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
    roll = _elementwise(math.atan2, 2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sin_pitch = 2.0 * (w * y - z * x)
    # min(1.0, max(-1.0, s)) as Python and numba evaluate it: a NaN becomes -1.0.
    clamped = np.where(sin_pitch > -1.0, sin_pitch, -1.0)
    clamped = np.where(clamped < 1.0, clamped, 1.0)
    pitch = _elementwise(math.asin, clamped)
    yaw = _elementwise(math.atan2, 2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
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
    sr, cr, sp, cp, sy, cy = (_elementwise(function, angle) for angle in (roll, pitch, yaw)
                              for function in (math.sin, math.cos))
    vbx = fields[:, 7]
    vby = fields[:, 8]
    vbz = fields[:, 9]
    vx = cp * cy * vbx + (sr * sp * cy - cr * sy) * vby + (cr * sp * cy + sr * sy) * vbz
    vy = cp * sy * vbx + (sr * sp * sy + cr * cy) * vby + (cr * sp * sy - sr * cy) * vbz
    vz = -sp * vbx + sr * cp * vby + cr * cp * vbz
    p = fields[:, 10]
    q = fields[:, 11]
    r = fields[:, 12]
    cos_pitch = np.where(np.abs(cp) > _MIN_COS_PITCH, cp, np.copysign(_MIN_COS_PITCH, cp))
    dyaw = (sr * q + cr * r) / cos_pitch
    droll = p + sp * dyaw
    dpitch = cr * q - sr * r
    return np.column_stack([fields[:, 0], fields[:, 1], fields[:, 2], roll, pitch, yaw, vx, vy,
                            vz, droll, dpitch, dyaw])
