"""CDR messages decoded many at a time: one walk of the type per layout, then array reads.

rosbags decodes a message in about 10 us, and a 100 s flight's bag holds 220 000 scored
ones. But where each field lies in a message depends only on its string and sequence
lengths, and a topic's messages nearly all share them. So one message is walked field by
field through its type's definition (the bag's schema as rosbags parses it; XCDR1
little-endian, aligned from the end of the 4-byte encapsulation header, as rmw and rosbags
write it), and every message of the same size with the same bytes at each length and string
terminator has that layout: each wanted field is one array read for all of them. The rest
are walked the same way, a layout at a time (a topic whose every message has a layout of
its own decodes at about 40 us a message, measured).

A message the walk cannot vouch for (big-endian, another encapsulation, a length running
past its payload, a missing string terminator, more than 3 bytes after it) is decoded by
the caller's message decoder (rosbags), which also says what is wrong with it, and rosbags'
canonical re-serialization of it is read by the same path.
"""

import numpy as np
from quad_ftc.bag import jazzy_typestore
from quad_ftc.bag.data_section import gather
from quad_ftc.core.timing import NS_PER_S
from rosbags.interfaces import Nodetype

ODOMETRY = 'nav_msgs/msg/Odometry'
JOINT_STATE = 'sensor_msgs/msg/JointState'
TRAJECTORY = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
VECTOR3_STAMPED = 'geometry_msgs/msg/Vector3Stamped'
IMU = 'sensor_msgs/msg/Imu'

_SIZES = {'bool': 1, 'byte': 1, 'char': 1, 'int8': 1, 'uint8': 1, 'int16': 2, 'uint16': 2,
          'int32': 4, 'uint32': 4, 'float32': 4, 'int64': 8, 'uint64': 8, 'float64': 8}
_STAMP = ('header.stamp.sec', 'header.stamp.nanosec')


class _Unvouched(Exception):
    """The walk met something it cannot vouch for: rosbags decodes the message."""


def _align(pos, size):
    return pos + (-(pos - 4) % size)


def _length(data, pos, checks):
    """(offset after, value) of the uint32 length of a string or sequence at ``pos``."""
    pos = _align(pos, 4)
    if pos + 4 > len(data):
        raise _Unvouched
    checks.extend(range(pos, pos + 4))
    return pos + 4, int.from_bytes(data[pos:pos + 4], 'little')


def _walk(defs, msgtype, data, pos, path, leaves, checks):
    """Walk the fields of ``msgtype`` at ``pos`` in ``data``; return the offset after them.

    Appends (path, offset, type, count) of each primitive field or array to ``leaves``, and
    the offsets of the bytes the layout depends on (lengths, string terminators) to
    ``checks``.
    """
    for name, (kind, desc) in defs[msgtype][1]:
        count, where = None, path + name
        if kind == Nodetype.ARRAY:
            (kind, desc), count = desc
        elif kind == Nodetype.SEQUENCE:
            (kind, desc), _ = desc
            pos, count = _length(data, pos, checks)
            if count > len(data) - pos:   # a corrupted length cannot make the loop run long
                raise _Unvouched
        if kind == Nodetype.NAME:
            for i in range(1) if count is None else range(count):
                pos = _walk(defs, desc, data, pos,
                            where + ('.' if count is None else f'[{i}].'), leaves, checks)
        elif desc[0] == 'string':
            for _ in range(1 if count is None else count):
                pos, size = _length(data, pos, checks)
                pos += size
                if size < 1 or pos > len(data) or data[pos - 1] != 0:
                    raise _Unvouched
                checks.append(pos - 1)
        elif desc[0] in _SIZES:
            size, count = _SIZES[desc[0]], 1 if count is None else count
            pos = _align(pos, size) if count else pos   # CDR aligns no empty sequence
            leaves.append((where, pos, desc[0], count))
            pos += size * count
        else:
            raise _Unvouched
    if pos > len(data):
        raise _Unvouched
    return pos


def _layout(defs, msgtype, data, fields):
    """(size, check offsets, their bytes, stamp offsets, column offsets), None if unvouched.

    The columns are the float64 values under each field path of ``fields``, in order.
    """
    leaves, checks = [], [0, 1]
    if data[:2] != b'\0\1':   # not little-endian plain CDR
        return None
    try:
        end = _walk(defs, msgtype, data, 4, '', leaves, checks)
    except (_Unvouched, KeyError):   # KeyError: a type the definitions lack
        return None
    if not len(data) - 3 <= end <= len(data):   # rosbags refuses more than padding after it
        return None
    at = {path: offset for path, offset, _, _ in leaves}
    if not all(path in at for path in _STAMP):
        raise ValueError(f'{msgtype}: no header.stamp to give each message its time')
    columns = []
    for prefix in fields:
        for path, offset, kind, count in leaves:
            if path == prefix or path.startswith((prefix + '.', prefix + '[')):
                if kind != 'float64':
                    raise ValueError(f'{msgtype}: {path} is {kind}, not float64')
                columns.extend(range(offset, offset + 8 * count, 8))
    checks = np.array(checks)
    return (len(data), checks, np.frombuffer(data, np.uint8)[checks],
            [at[path] for path in _STAMP], np.array(columns, dtype=np.int64))


class Decoder:
    """One topic's decoder: called with messages in a buffer, it decodes them all at once.

    ``fields``: field paths ('pose.pose', 'effort', 'points[0].transforms[0]') whose float64
    values, in order, make a row of ``width``. ``decode_message(bytes)`` decodes one message
    (rosbags) where the walk cannot, and raises on a malformed one. ``definitions``: the
    types in rosbags' ``fielddefs`` form (default: rosbags' Jazzy typestore's).
    """

    def __init__(self, msgtype, fields, width, decode_message, definitions=None):
        """Keep what each call needs; the layouts found are kept across calls."""
        self.msgtype, self.fields, self.width = msgtype, tuple(fields), width
        self.decode_message, self.definitions = decode_message, definitions
        self.layouts = []

    def __call__(self, buffer, starts, ends):
        """Decode the messages at ``buffer[starts[i]:ends[i]]``: (stamps_ns, values, usable).

        ``usable``: whether a message has exactly ``width`` values (a JointState with another
        number, a trajectory without a point: a row of zeros).
        """
        starts, ends = (np.asarray(a, dtype=np.int64) for a in (starts, ends))
        n, width = len(starts), self.width
        stamps, values = np.zeros(n, dtype=np.int64), np.zeros((n, width))
        usable, unvouched = np.zeros(n, dtype=bool), []
        u8, todo, layouts = np.frombuffer(buffer, dtype=np.uint8), np.arange(n), self.layouts
        del layouts[:-8]   # the recent ones: a topic of ever new layouts must not slow a call
        defs, tried = self.definitions or jazzy_typestore().fielddefs, 0
        while len(todo):
            if tried == len(layouts):   # every known layout tried: walk the next message
                first = todo[0]
                layout = _layout(defs, self.msgtype, bytes(buffer[starts[first]:ends[first]]),
                                 self.fields)
                if layout is None:
                    unvouched.append(first)
                    todo = todo[1:]
                    continue
                layouts.append(layout)
            size, checks, expected, (sec, nanosec), columns = layouts[tried]
            tried += 1
            same = ends[todo] - starts[todo] == size
            same[same] = (u8[starts[todo[same], None] + checks] == expected).all(1)
            rows, todo = todo[same], todo[~same]
            at = starts[rows]
            stamps[rows] = (gather(buffer, at + sec, '<i4').astype(np.int64) * NS_PER_S
                            + gather(buffer, at + nanosec, '<u4'))
            if len(columns) == width:
                values[rows], usable[rows] = gather(buffer, at[:, None] + columns, '<f8'), True
        if unvouched:   # rosbags decodes them (or says what is wrong), writes them canonically
            serialize = jazzy_typestore().serialize_cdr
            again = [bytes(serialize(self.decode_message(bytes(buffer[starts[i]:ends[i]])),
                                     self.msgtype)) for i in unvouched]
            bounds = np.cumsum([0] + [len(data) for data in again])
            canonical = Decoder(self.msgtype, self.fields, width, _not_canonical)
            stamps[unvouched], values[unvouched], usable[unvouched] = canonical(
                b''.join(again), bounds[:-1], bounds[1:])
        return stamps, values, usable


def _not_canonical(data):
    """Refuse: rosbags' own little-endian CDR always fits the walk."""
    raise ValueError('rosbags wrote CDR the walk cannot read')
