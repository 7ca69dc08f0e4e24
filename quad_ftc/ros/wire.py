"""The per-tick messages straight between CDR bytes and floats, without rclpy messages.

Why: rclpy builds a Python object for every field of a message it delivers or publishes.
Measured here: deserializing an Odometry takes 38 us, serializing one 10 us, making and
serializing a JointState 9 us; these codecs take 1-2 us. In a composed flight rclpy's
message objects were about a fifth of the CPU. Subscriptions pass ``raw=True`` and
publishers get bytes (``Publisher.publish`` sends bytes as they are).

Encoders are templates: rclpy serializes a probe message once, whose every float is a
distinct sentinel, and the sentinels' places are where each encode writes; so the layout is
rclpy's own, with its padding zeroed (``test_wire.py`` compares the bytes with
``serialize_message``'s); which field is which is written once, in ``messages.py``.
Decoders read what any sender writes: frame ids and joint names of any length, little- or
big-endian CDR.
"""

import functools
import struct

from quad_ftc.core.timing import NS_PER_S
from rclpy.serialization import serialize_message

_STAMP = struct.Struct('<iI')   # builtin_interfaces/Time, the first field of a Header
_COVARIANCE = 36                # doubles in each of Odometry's two covariances


def _sentinel(i):
    """Make float ``i``: its 8 bytes occur nowhere else in a probe message (i < 2**20)."""
    return 1.0e300 * (1.0 + i / 2.0 ** 21)


class Template:
    """Bytes of one message layout, with the offsets at which its floats are written."""

    def __init__(self, probe, count, size):
        """``probe(values)``: the message with ``values`` (``count`` floats) in their fields.

        ``size(data)``: where the message ends. ``serialize_message`` leaves bytes it did
        not write as they were in memory: after the end of the message (seen on
        JointState) and in the alignment padding (seen: 3 bytes after a frame id), so the
        template is cut to the message and its padding zeroed (rosbags writes zeros there),
        or every message would carry the same stray bytes, and a bag another run's.
        """
        message = probe([_sentinel(i) for i in range(count)])
        data = bytes(serialize_message(message))
        data = _zero_padding(data[:size(data)], _msgtype(message))
        self.offsets = []
        for i in range(count):
            needle = struct.pack('<d', _sentinel(i))
            offset = data.find(needle)
            if offset < 0 or data.find(needle, offset + 1) >= 0:
                raise AssertionError(f'float {i} not found once in its probe message')
            self.offsets.append(offset)
        self.data = bytes(data)
        self._runs = _runs(self.offsets)

    def encode(self, t_ns, values):
        """Serialize the message stamped ``t_ns`` with ``values`` in the probe's fields."""
        out = bytearray(self.data)
        _STAMP.pack_into(out, 4, *divmod(t_ns, NS_PER_S))
        start = 0
        for offset, fmt in self._runs:
            n = fmt.size // 8
            fmt.pack_into(out, offset, *values[start:start + n])
            start += n
        return bytes(out)


def _msgtype(message):
    """Name the ROS type of an rclpy message ('pkg/msg/Name')."""
    return f'{type(message).__module__.split(".")[0]}/msg/{type(message).__name__}'


@functools.cache
def _typestore():
    """Load rosbags' Jazzy typestore once (each load takes tens of ms of start-up)."""
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def _zero_padding(data, msgtype):
    """Write ``data`` again through rosbags, whose CDR has zeros wherever it aligns."""
    store = _typestore()
    out = bytes(store.serialize_cdr(store.deserialize_cdr(data, msgtype), msgtype))
    if len(out) != len(data):
        raise AssertionError(f'{msgtype}: rosbags wrote {len(out)} bytes of {len(data)}')
    return out


def _runs(offsets):
    """Group consecutive 8-byte offsets into (offset, Struct) runs (fewer pack calls)."""
    runs = []
    for offset in offsets:
        if runs and runs[-1][0] + 8 * runs[-1][1] == offset:
            runs[-1][1] += 1
        else:
            runs.append([offset, 1])
    return [(offset, struct.Struct(f'<{n}d')) for offset, n in runs]


def _order(data):
    """Give the struct byte order of CDR ``data`` (encapsulation header 00 01: LE)."""
    return '<' if data[1] == 1 else '>'


def cdr_stamp_ns(data):
    """Stamp [ns] of a serialized stamped message (its first field is a builtin Time)."""
    sec, nanosec = struct.unpack_from(_order(data) + 'iI', data, 4)
    return sec * NS_PER_S + nanosec


def _length(data, offset, order):
    """(n, the offset after it) of the 4-aligned length of a CDR string or sequence."""
    offset += -(offset - 4) % 4   # alignment counts from the payload, after the header
    return struct.unpack_from(order + 'I', data, offset)[0], offset + 4


def _skip_string(data, offset, order):
    """Skip the CDR string at ``offset`` (its length, then its bytes); return the end."""
    n, offset = _length(data, offset, order)
    return offset + n


def _align8(offset):
    """Align ``offset`` to 8 within the payload, which starts after the 4-byte header."""
    return offset + (-(offset - 4) % 8)


def odometry_fields(data):
    """(t_ns, the 13 fields) of a serialized nav_msgs/Odometry.

    The fields: position xyz, orientation xyzw, linear velocity xyz, body rates xyz (the
    order of ``messages.fields_from_odometry``).
    """
    order = _order(data)
    offset = _skip_string(data, 12, order)                  # header.frame_id, after the stamp
    offset = _align8(_skip_string(data, offset, order))     # child_frame_id
    pose = struct.unpack_from(order + '7d', data, offset)   # position, orientation
    twist = struct.unpack_from(order + '6d', data, offset + 8 * (7 + _COVARIANCE))
    return cdr_stamp_ns(data), pose + twist


def odometry_size(data):
    """Give the length of the serialized Odometry at the start of ``data``."""
    order = _order(data)
    offset = _align8(_skip_string(data, _skip_string(data, 12, order), order))
    return offset + 8 * (7 + 6 + 2 * _COVARIANCE)   # pose 7, twist 6, each with its 36


def joint_state_arrays(data):
    """(t_ns, position, velocity, effort) of a serialized sensor_msgs/JointState."""
    arrays, _ = _joint_state(data)
    return (cdr_stamp_ns(data), *arrays)


def joint_state_size(data):
    """Give the length of the serialized JointState at the start of ``data``."""
    return _joint_state(data)[1]


def _joint_state(data):
    """((position, velocity, effort), the end) of a serialized JointState."""
    order = _order(data)
    names, offset = _length(data, _skip_string(data, 12, order), order)   # after frame_id
    for _ in range(names):
        offset = _skip_string(data, offset, order)
    arrays = []
    for _ in range(3):   # position, velocity, effort
        n, offset = _length(data, offset, order)
        if n:
            offset = _align8(offset)
            arrays.append(struct.unpack_from(f'{order}{n}d', data, offset))
            offset += 8 * n
        else:
            arrays.append(())
    return arrays, offset


def _doubles(data, offset, count, order):
    """Read the sequence of ``count``-double structs at ``offset``; return it, and the end."""
    n, offset = _length(data, offset, order)
    if not n:
        return [], offset
    offset = _align8(offset)
    items = [struct.unpack_from(f'{order}{count}d', data, offset + 8 * count * i)
             for i in range(n)]
    return items, offset + 8 * count * n


def _trajectory(data):
    """Read the first point (transforms, velocities, accelerations) or None; and the end."""
    order = _order(data)
    names, offset = _length(data, _skip_string(data, 12, order), order)   # after frame_id
    for _ in range(names):
        offset = _skip_string(data, offset, order)
    points, offset = _length(data, offset, order)
    first = None
    for i in range(points):
        transforms, offset = _doubles(data, offset, 7, order)   # translation, rotation
        velocities, offset = _doubles(data, offset, 6, order)   # Twist: linear, angular
        accelerations, offset = _doubles(data, offset, 6, order)
        offset += -(offset - 4) % 4 + 8                          # time_from_start
        if i == 0:
            first = (transforms, velocities, accelerations)
    return first, offset


def trajectory_point(data):
    """(t_ns, transforms, velocities, accelerations) of a MultiDOFJointTrajectory's point 0.

    Each a list (one per joint) of tuples: transform (translation xyz, rotation xyzw),
    twists (linear xyz, angular xyz). Raises ValueError for a trajectory without points.
    """
    first, _ = _trajectory(data)
    if first is None:
        raise ValueError('a MultiDOFJointTrajectory without points')
    return (cdr_stamp_ns(data), *first)


def trajectory_size(data):
    """Give the length of the serialized MultiDOFJointTrajectory at the start of ``data``."""
    return _trajectory(data)[1]


def vector3_stamped(data):
    """(t_ns, (x, y, z)) of a serialized geometry_msgs/Vector3Stamped."""
    order = _order(data)
    offset = _align8(_skip_string(data, 12, order))
    return cdr_stamp_ns(data), struct.unpack_from(order + '3d', data, offset)


def imu_size(data):
    """Give the length of the serialized sensor_msgs/Imu at the start of ``data``."""
    # After the header: orientation (4) and its covariance (9), angular velocity (3) and
    # its covariance (9), linear acceleration (3) and its covariance (9), all doubles.
    return _align8(_skip_string(data, 12, _order(data))) + 8 * 37


def imu_sample(data):
    """(t_ns, gyro xyz, accel xyz) of a serialized sensor_msgs/Imu."""
    order = _order(data)
    offset = _align8(_skip_string(data, 12, order)) + 8 * (4 + 9)
    gyro = struct.unpack_from(order + '3d', data, offset)
    accel = struct.unpack_from(order + '3d', data, offset + 8 * (3 + 9))
    return cdr_stamp_ns(data), gyro, accel


def vector3_stamped_size(data):
    """Give the length of the serialized Vector3Stamped at the start of ``data``."""
    return _align8(_skip_string(data, 12, _order(data))) + 24
