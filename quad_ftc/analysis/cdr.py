"""The CDR of the few message types the scorer reads, decoded many messages at a time.

A bag holds tens of thousands of small messages per topic; decoding each into a message
object costs about 10 us, so a 100 s flight took seconds. Here every field offset is worked
out for all the messages of a batch at once from their actual string and sequence lengths
(XCDR1, little-endian, 8-byte alignment relative to the end of the 4-byte encapsulation
header, as rmw and rosbags write it), and each field group is read with one gather from a
strided view of the buffer (an item at every byte offset). Any message this cannot vouch for
(big-endian, another encapsulation, a length running past its payload, a missing string
terminator, trailing bytes) is decoded by the caller's message decoder (rosbags) instead,
which also reports what is wrong with it, and rosbags' canonical re-serialization of it is
read by the same path (no second decoder per type to keep equal to this one).

Each decoder returns ``(stamps_ns, values, usable)``: the header stamps (int64 ns), one
float64 row of the wanted fields per message, and whether a message has those fields
(a JointState with the wrong number of values, a trajectory without a point).
"""

import numpy as np
from quad_ftc.core.timing import NS_PER_S

ODOMETRY = 'nav_msgs/msg/Odometry'
JOINT_STATE = 'sensor_msgs/msg/JointState'
TRAJECTORY = 'trajectory_msgs/msg/MultiDOFJointTrajectory'
VECTOR3_STAMPED = 'geometry_msgs/msg/Vector3Stamped'
JOINT_ARRAYS = ('position', 'velocity', 'effort')

_F8 = np.dtype('<f8')
_I4 = np.dtype('<i4')
_U4 = np.dtype('<u4')
# Bytes after the child_frame_id: pose (7), its covariance (36), twist (6), its covariance.
_ODOMETRY_TAIL = 8 * (7 + 36 + 6 + 36)
_TWIST_AT = 8 * (7 + 36)


class _Cursor:
    """Field offsets of n messages in one buffer, advanced field by field, all at once.

    ``ok`` is cleared for a message as soon as a field of it does not fit its payload; its
    later offsets are then meaningless (reads are clipped to the buffer) and its values are
    discarded.
    """

    def __init__(self, u8, base, end):
        self.u8 = u8
        self.base = base        # absolute offset of the CDR body (after encapsulation)
        self.end = end          # absolute end of each payload
        self.ok = np.ones(len(base), dtype=bool)

    @classmethod
    def over(cls, buffer, starts, ends):
        """Return a cursor at each message body, ``ok`` where it is little-endian CDR."""
        starts, ends = (np.asarray(a, dtype=np.int64) for a in (starts, ends))
        cursor = cls(np.frombuffer(buffer, dtype=np.uint8), starts + 4, ends)
        head = cursor.read(starts, np.dtype('u1'), 2)
        cursor.ok = (ends - starts >= 4) & (head[:, 0] == 0) & (head[:, 1] == 1)
        return cursor

    def subset(self, rows):
        """Return a cursor over the messages ``rows``; its ``ok`` starts set."""
        return _Cursor(self.u8, self.base[rows], self.end[rows])

    def __len__(self):
        return len(self.base)

    def read(self, pos, dtype, count=1):
        """Return the ``count`` values of ``dtype`` at each offset of ``pos``: shape + (count,).

        Reads are clipped to the buffer, never past it.
        """
        size = dtype.itemsize
        if len(self.u8) < size * count:
            return np.zeros(pos.shape + (count,), dtype=dtype)
        # One (unaligned) item at every byte offset: one gather per value, not per byte.
        items = np.ndarray((len(self.u8) - size + 1,), dtype, self.u8, strides=(1,))
        at = np.clip(pos, 0, len(self.u8) - size * count)
        return items[at[..., None] + size * np.arange(count)]

    def fits(self, pos, size):
        """Clear ``ok`` where ``size`` bytes at ``pos`` run past the payload."""
        self.ok &= pos + size <= self.end

    def align(self, pos, alignment):
        """Round ``pos`` up to ``alignment`` relative to the body."""
        return self.base + ((pos - self.base + alignment - 1) & -alignment)

    def uint32(self, pos):
        """Return the uint32 at ``pos`` (already 4-aligned) as int64."""
        self.fits(pos, 4)
        return self.read(pos, _U4)[:, 0].astype(np.int64)

    # -- CDR constructs ----------------------------------------------------------------------

    def string(self, pos):
        """Skip a CDR string: a uint32 length counting the NUL, then the bytes.

        Returns the offset after it.
        """
        at = self.align(pos, 4)
        length = self.uint32(at)
        after = at + 4 + length
        self.ok &= (length >= 1) & (after <= self.end)
        last = np.clip(after - 1, 0, len(self.u8) - 1)
        self.ok &= self.u8[last] == 0
        return after

    def count(self, pos, minimum):
        """Return (offset after, length) of the sequence length at ``pos`` (0 if not ok).

        ``minimum`` bytes per element bound it, as rosbags checks, so a corrupted length
        cannot make a loop over elements run long.
        """
        at = self.align(pos, 4)
        size = self.uint32(at)
        self.ok &= at + 4 + size * minimum <= self.end
        return at + 4, np.where(self.ok, size, 0)

    def strings(self, pos):
        """Skip a sequence of strings; return the offset after it."""
        pos, size = self.count(pos, 5)
        for index in range(int(size.max(initial=0))):
            rows = np.flatnonzero(size > index)
            sub = self.subset(rows)
            pos[rows] = sub.string(pos[rows])
            self.ok[rows] &= sub.ok
        return pos

    def sequence(self, pos, item_bytes):
        """Return (first, length, offset after) of a sequence of float64s or 8-aligned structs."""
        pos, size = self.count(pos, item_bytes)
        data = np.where(size > 0, self.align(pos, 8), pos)   # CDR aligns only a non-empty one
        self.fits(data, item_bytes * size)
        return data, size, data + item_bytes * size

    def header(self):
        """Return (stamps [ns], offset after frame_id) of the std_msgs/Header."""
        self.fits(self.base, 8)
        sec = self.read(self.base, _I4)[:, 0].astype(np.int64)
        nanosec = self.read(self.base + 4, _U4)[:, 0].astype(np.int64)
        return sec * NS_PER_S + nanosec, self.string(self.base + 8)

    def finish(self, pos):
        """Clear ``ok`` where bytes follow the message (rosbags refuses more than padding)."""
        self.ok &= pos + 3 >= self.end


# -- per type: the vectorized decoder and the row of a decoded message ---------------------------

def _odometry(cursor):
    stamps, pos = cursor.header()
    pos = cursor.string(pos)                       # child_frame_id
    pose = cursor.align(pos, 8)
    cursor.fits(pose, _ODOMETRY_TAIL)
    values = np.hstack([cursor.read(pose, _F8, 7), cursor.read(pose + _TWIST_AT, _F8, 6)])
    cursor.finish(pose + _ODOMETRY_TAIL)
    return stamps, values, cursor.ok.copy()


def _vector3_stamped(cursor):
    stamps, pos = cursor.header()
    vector = cursor.align(pos, 8)
    cursor.fits(vector, 24)
    values = cursor.read(vector, _F8, 3)
    cursor.finish(vector + 24)
    return stamps, values, cursor.ok.copy()


def _joint_state(cursor, arrays, width):
    stamps, pos = cursor.header()
    pos = cursor.strings(pos)                       # name
    spans = {}
    for name in JOINT_ARRAYS:
        data, size, pos = cursor.sequence(pos, 8)
        spans[name] = (data, size)
    cursor.finish(pos)
    # Column j of a row is element j - (the sizes before it) of the array it falls in.
    column, before = np.arange(width), np.zeros((len(cursor), 1), dtype=np.int64)
    where = np.zeros((len(cursor), width), dtype=np.int64)
    for name in arrays:
        data, size = spans[name][0][:, None], spans[name][1][:, None]
        mine = (column >= before) & (column < before + size)
        where = np.where(mine, data + 8 * (column - before), where)
        before = before + size
    usable = cursor.ok & (before[:, 0] == width)
    values = np.where(usable[:, None], cursor.read(where, _F8)[..., 0], 0.0)
    return stamps, values, usable


def _trajectory(cursor):
    stamps, pos = cursor.header()
    pos = cursor.strings(pos)                       # joint_names
    pos, points = cursor.count(pos, 1)
    first = None   # (rows, [(first, length) of transforms, velocities, accelerations])
    for index in range(int(points.max(initial=0))):
        rows = np.flatnonzero(points > index)
        sub = cursor.subset(rows)
        at, parts = sub.align(pos[rows], 4), []
        for size_bytes in (56, 48, 48):
            data, size, at = sub.sequence(at, size_bytes)
            parts.append((data, size))
        at = sub.align(at, 4)                       # time_from_start
        sub.fits(at, 8)
        pos[rows] = at + 8
        cursor.ok[rows] &= sub.ok
        first = first or (rows, parts)
    cursor.finish(pos)
    values = np.zeros((len(cursor), 13))
    usable = np.zeros(len(cursor), dtype=bool)
    if first:
        rows, ((transform, n_t), (velocity, n_v), (acceleration, n_a)) = first
        has = cursor.ok[rows] & (n_t > 0) & (n_v > 0) & (n_a > 0)
        usable[rows[has]] = True
        values[rows[has]] = np.hstack([cursor.read(transform[has], _F8, 7),
                                       cursor.read(velocity[has] + 24, _F8, 3),
                                       cursor.read(acceleration[has] + 24, _F8, 3)])
    return stamps, values, usable


_DECODERS = {ODOMETRY: (_odometry, 13), VECTOR3_STAMPED: (_vector3_stamped, 3),
             JOINT_STATE: (_joint_state, None), TRAJECTORY: (_trajectory, 13)}


def columns(msgtype, arrays=None, width=None):
    """Return the width of a decoded row of ``msgtype``.

    Odometry 13 (position, quaternion x y z w, linear, angular velocity), Vector3Stamped 3,
    JointState ``width`` (its ``arrays`` concatenated), MultiDOFJointTrajectory 13 (the first
    point's translation, rotation x y z w, angular velocity and angular acceleration).
    """
    return width if msgtype == JOINT_STATE else _DECODERS[msgtype][1]


def decode(msgtype, buffer, starts, ends, decode_message, arrays=None, width=None):
    """Decode the messages at ``buffer[starts[i]:ends[i]]``: (stamps_ns, values, usable).

    ``decode_message(bytes)`` decodes one message (rosbags) where the vectorized path
    cannot; it raises on a malformed one. For a JointState, ``arrays`` (of position,
    velocity, effort) are concatenated into rows of ``width`` values.
    """
    options = {'arrays': tuple(arrays), 'width': width} if msgtype == JOINT_STATE else {}
    cursor = _Cursor.over(buffer, starts, ends)
    stamps, values, usable = _DECODERS[msgtype][0](cursor, **options)
    bad = np.flatnonzero(~cursor.ok)
    if len(bad):   # rosbags decodes them (or says what is wrong) and writes them canonically
        from quad_ftc.bag import jazzy_typestore
        serialize = jazzy_typestore().serialize_cdr
        again = [bytes(serialize(decode_message(bytes(buffer[starts[i]:ends[i]])), msgtype))
                 for i in bad.tolist()]
        bounds = np.cumsum([0] + [len(data) for data in again])
        stamps[bad], values[bad], usable[bad] = decode(
            msgtype, b''.join(again), bounds[:-1], bounds[1:], _not_canonical, arrays, width)
    return stamps, values, usable


def _not_canonical(data):
    """Refuse: rosbags' own little-endian CDR always fits the vectorized path."""
    raise ValueError('rosbags wrote CDR the vectorized decoder cannot read')
