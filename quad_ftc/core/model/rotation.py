"""Rotations: ZYX Euler angles, unit quaternions, rotation matrices and the Euler-rate map.

Conventions, everywhere in the package: REP 103 frames (FLU body, ENU world); a rotation
takes body coordinates to world coordinates; quaternions are (x, y, z, w), Hamilton
product; Euler angles are ZYX (yaw psi, then pitch theta, then roll phi), so
R = Rz(psi) Ry(theta) Rx(phi). A matrix is a tuple of three rows, each a 3-tuple (no array:
the compiled kernels call these every tick and allocate nothing).

Each function is the one place its arithmetic is written, in the operation order the
flights have always used: the plants, the detector, the reduced-attitude law and the
Odometry conversions call these, so their numbers are those of the hand-written code they
replace, to the bit. Arithmetic-only functions (``euler_matrix``, ``rotate``,
``rotate_transposed``, ``quaternion_to_euler_arguments``) also take numpy arrays
element-wise through their plain source (``quad_ftc.core.jit.source``): the bag scorer
converts a whole flight at once with the same operations.
"""

import math

from quad_ftc.core.jit import jit

# Below this |cos(pitch)| the Euler-rate map is singular (gimbal lock): clamp, so a tumbling
# vehicle (e.g. after a total rotor loss) gives large but finite rates instead of NaN.
MIN_COS_PITCH = 1e-9


@jit
def euler_trig(roll, pitch, yaw):
    """(sin, cos) of roll, pitch and yaw [rad]: the six values ``euler_matrix`` takes."""
    return (math.sin(roll), math.cos(roll), math.sin(pitch), math.cos(pitch), math.sin(yaw),
            math.cos(yaw))


@jit
def euler_matrix(trig):
    """R = Rz(yaw) Ry(pitch) Rx(roll), body -> world, from ``euler_trig``'s six values.

    Its third column is the thrust axis of eq. 1 (c_phi s_theta c_psi + s_phi s_psi, ...).
    """
    sr, cr, sp, cp, sy, cy = trig[0], trig[1], trig[2], trig[3], trig[4], trig[5]
    return ((cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy),
            (cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy),
            (-sp, sr * cp, cr * cp))


@jit
def euler_to_matrix(roll, pitch, yaw):
    """R of ZYX Euler angles [rad] (``euler_matrix`` of their ``euler_trig``)."""
    return euler_matrix(euler_trig(roll, pitch, yaw))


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
def quaternion_to_euler_arguments(x, y, z, w):
    """Return the arguments of the three inverse functions of ``quaternion_to_euler``.

    (atan2 arguments of roll, sin(pitch) before its clamp to [-1, 1], atan2 arguments of
    yaw); arithmetic only, so that the array version shares it.
    """
    return (2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y), 2.0 * (w * y - z * x),
            2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


@jit
def quaternion_to_euler(x, y, z, w):
    """Convert a unit quaternion (x, y, z, w) to ZYX Euler angles (roll, pitch, yaw) [rad].

    Pitch is in [-pi/2, pi/2]; at the gimbal lock (|pitch| = pi/2) roll and yaw share one
    degree of freedom and the split is atan2's. sin(pitch) is clamped to [-1, 1], so a
    quaternion a little off the unit sphere gives a pitch, not NaN (a NaN gives -pi/2).
    """
    roll_y, roll_x, sin_pitch, yaw_y, yaw_x = quaternion_to_euler_arguments(x, y, z, w)
    return (math.atan2(roll_y, roll_x), math.asin(min(1.0, max(-1.0, sin_pitch))),
            math.atan2(yaw_y, yaw_x))


@jit
def quaternion_to_matrix(x, y, z, w):
    """R of a unit quaternion (x, y, z, w), body -> world."""
    return ((1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - z * w), 2.0 * (x * z + y * w)),
            (2.0 * (x * y + z * w), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - x * w)),
            (2.0 * (x * z - y * w), 2.0 * (y * z + x * w), 1.0 - 2.0 * (x * x + y * y)))


@jit
def body_z(matrix):
    """Return the body z axis in the world (the thrust axis): the third column of R."""
    return matrix[0][2], matrix[1][2], matrix[2][2]


@jit
def rotate(matrix, v):
    """R v (body -> world for a body-to-world R)."""
    return (matrix[0][0] * v[0] + matrix[0][1] * v[1] + matrix[0][2] * v[2],
            matrix[1][0] * v[0] + matrix[1][1] * v[1] + matrix[1][2] * v[2],
            matrix[2][0] * v[0] + matrix[2][1] * v[1] + matrix[2][2] * v[2])


@jit
def rotate_transposed(matrix, v):
    """R^T v (world -> body for a body-to-world R)."""
    return (matrix[0][0] * v[0] + matrix[1][0] * v[1] + matrix[2][0] * v[2],
            matrix[0][1] * v[0] + matrix[1][1] * v[1] + matrix[2][1] * v[2],
            matrix[0][2] * v[0] + matrix[1][2] * v[1] + matrix[2][2] * v[2])


@jit
def quaternion_normalized(x, y, z, w):
    """Return the quaternion over its norm (the rigid body renormalises after each step)."""
    norm = math.sqrt(x * x + y * y + z * z + w * w)
    return x / norm, y / norm, z / norm, w / norm


@jit
def quaternion_derivative(x, y, z, w, rate_x, rate_y, rate_z):
    """d/dt of the attitude quaternion: 1/2 q (x) (omega, 0), omega the body rates [rad/s].

    The Hamilton product with a pure quaternion, written out: no term multiplies by its
    zero scalar part (which could turn the sign of a zero component).
    """
    return (0.5 * (w * rate_x + y * rate_z - z * rate_y),
            0.5 * (w * rate_y + z * rate_x - x * rate_z),
            0.5 * (w * rate_z + x * rate_y - y * rate_x),
            -0.5 * (x * rate_x + y * rate_y + z * rate_z))


@jit
def euler_rates_to_body_rates(trig, euler_rates):
    """omega_body = W(roll, pitch) (roll', pitch', yaw') [rad/s]; ``trig`` from ``euler_trig``."""
    sr, cr, sp, cp = trig[0], trig[1], trig[2], trig[3]
    droll = euler_rates[0]
    dpitch = euler_rates[1]
    dyaw = euler_rates[2]
    return (droll - sp * dyaw, cr * dpitch + sr * cp * dyaw, -sr * dpitch + cr * cp * dyaw)


@jit
def body_rates_to_euler_rates(trig, body_rates):
    """(roll', pitch', yaw') = W^-1 omega_body [rad/s], ``trig`` from ``euler_trig``.

    W is singular at |pitch| = pi/2: |cos(pitch)| is held at MIN_COS_PITCH or above (its sign
    kept), so the rates stay finite there.
    """
    sr, cr, sp, cp = trig[0], trig[1], trig[2], trig[3]
    p = body_rates[0]
    q = body_rates[1]
    r = body_rates[2]
    cos_pitch = cp if abs(cp) > MIN_COS_PITCH else math.copysign(MIN_COS_PITCH, cp)
    dyaw = (sr * q + cr * r) / cos_pitch
    return p + sp * dyaw, cr * q - sr * r, dyaw
