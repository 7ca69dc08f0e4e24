"""The random numbers of a world flight: keyed blocks of standard normals, drawn by NumPy.

No compiled function draws a random number. numba's generators may differ from NumPy's by
ULPs and cannot be shared with a node or with QUAD_FTC_NO_JIT=1; here every path (the
offline loop, the compiled kernel, plant_sim) reads the same arrays, so the same seed gives
the same flight to the bit.

Block b of stream s is ``PCG64(SeedSequence(entropy, spawn_key=(s, b)))``'s next
BLOCK_ROWS x width standard normals: a pure function of (entropy, stream, block). Blocks
are drawn in any order and only when read, and a stream nobody reads shifts no other.
``entropy`` is the flight's seed (``quad-ftc sim --seed S``: (S,)) or a campaign row's
(seed, grid point, sample, replicate).

A tick's normals are one row of TICK_NORMALS floats (``tick_normals``): the IMU's white
noise and bias walk, the pose noise (on pose ticks; zeros between), the Dryden filter's.
The turn-on bias is drawn once (``turn_on_normals``).
"""

import numpy as np

BLOCK_ROWS = 4096
# stream id: (name, width)
STREAMS = {1: ('gyro_white', 3), 2: ('gyro_walk', 3), 3: ('accel_white', 3),
           4: ('accel_walk', 3), 5: ('turn_on', 6), 6: ('pose', 9), 7: ('dryden', 5)}
# Where each part of a tick's row starts (ints: compiled code slices with them).
IMU_WHITE_AT = 0     # 6: gyro x y z, accel x y z (core/model/sensors.imu_measure)
IMU_WALK_AT = 6      # 6, the same order (sensors.imu_bias_walk)
POSE_AT = 12         # 9 (sensors.noisy_pose)
DRYDEN_AT = 21       # 5 (wind.dryden_start / dryden_step)
TICK_NORMALS = 26
_TICK_LAYOUT = ((1, 0), (3, 3), (2, 6), (4, 9), (7, 21))   # stream, first column


def stream_block(entropy, stream, block, rows=BLOCK_ROWS):
    """Block ``block`` of stream ``stream`` (BLOCK_ROWS x its width) for ``entropy``.

    ``rows`` < BLOCK_ROWS: only its first ``rows`` rows, the same numbers (the generator
    fills the block row by row, in order: a flight's last block is drawn as far as it flies).
    """
    width = STREAMS[stream][1]
    sequence = np.random.SeedSequence(list(entropy), spawn_key=(stream, block))
    return np.random.Generator(np.random.PCG64(sequence)).standard_normal((rows, width))


def stream_rows(entropy, stream, start, stop, out=None):
    """Rows [start, stop) of a stream, across its blocks (into ``out`` if given, a view)."""
    width = STREAMS[stream][1]
    if out is None:
        out = np.empty((max(stop - start, 0), width))
    row = start
    while row < stop:
        block, offset = divmod(row, BLOCK_ROWS)
        take = min(BLOCK_ROWS - offset, stop - row)
        out[row - start:row - start + take] = stream_block(entropy, stream, block,
                                                           offset + take)[offset:]
        row += take
    return out


ALL_STREAMS = frozenset(STREAMS)


def tick_normals(entropy, start, stop, pose_every, used=ALL_STREAMS, out=None):
    """Return the normals of ticks [start, stop): (stop - start, TICK_NORMALS), C order.

    Pose sample j (tick j * pose_every) reads row j of the pose stream; other ticks' pose
    columns are 0 (never read), and so are the columns of the streams not in ``used`` (a
    world without an IMU reads none of its four: drawing them would cost a third of its
    tick, and keyed blocks make leaving them out change nothing else).

    ``out``: fill this array (stop - start rows) instead of a new one; the cells this call
    does not write (the pose columns off pose ticks, the streams not in ``used``) keep what
    they had: zeros, as a new one's, only if they were.
    """
    if out is None:
        out = np.zeros((max(stop - start, 0), TICK_NORMALS))
    for stream, column in _TICK_LAYOUT:
        if stream in used:
            stream_rows(entropy, stream, start, stop,
                        out[:, column:column + STREAMS[stream][1]])
    first = -(-start // pose_every)           # the first pose sample at or after ``start``
    last = -(-stop // pose_every)             # one past the last before ``stop``
    if last > first and 6 in used:
        stream_rows(entropy, 6, first, last,
                    out[first * pose_every - start::pose_every, POSE_AT:POSE_AT + 9])
    return out


def turn_on_normals(entropy):
    """Return the six normals of the IMU's turn-on bias (gyro x y z, accel x y z)."""
    return stream_rows(entropy, 5, 0, 1)[0].copy()


class TickNoise:
    """Tick rows on demand, one BLOCK_ROWS chunk at a time (the loop and plant_sim)."""

    def __init__(self, entropy, pose_every, used=ALL_STREAMS):
        self.entropy = tuple(int(e) for e in entropy)
        self.pose_every = int(pose_every)
        self.used = used
        self._first = None
        self._chunk = None

    def rows(self, k):
        """Return (chunk, i): the normals of tick ``k`` are row i of the (C order) chunk."""
        if self._first is None or not self._first <= k < self._first + BLOCK_ROWS:
            self._first = k - k % BLOCK_ROWS
            self._chunk = tick_normals(self.entropy, self._first, self._first + BLOCK_ROWS,
                                       self.pose_every, self.used)
        return self._chunk, k - self._first

    def row(self, k):
        """Return the normals of tick ``k`` (a TICK_NORMALS view)."""
        chunk, i = self.rows(k)
        return chunk[i]
