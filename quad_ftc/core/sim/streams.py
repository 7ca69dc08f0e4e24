"""The random numbers of a world flight: keyed blocks of NumPy's standard normals.

Every path (the offline loop, the compiled kernel, plant_sim) reads the same arrays, so the
same seed gives the same flight to the bit. They are NumPy's numbers: with numba, a block
is filled by ``_fill_standard_normal``, NumPy's own algorithm (its PCG64 and ziggurat)
from the state NumPy's PCG64 seeds itself with, to the bit (test/core/sim/test_streams.py,
against NumPy's Generator); without numba (QUAD_FTC_NO_JIT=1), by NumPy (``stream_block``).
Not numba's ``np.random``: its generators keep a state of their own; nor NumPy's Generator
called from compiled code, which draws through a function pointer a number, about as
slowly as NumPy (measured: 235 ns a px4_sitl tick against NumPy's 266, this 150-170).

Block b of stream s is ``PCG64(SeedSequence(entropy, spawn_key=(s, b)))``'s next
BLOCK_ROWS x width standard normals: a pure function of (entropy, stream, block). Blocks
are drawn in any order and only when read, and a stream nobody reads shifts no other.
``entropy`` is the flight's seed (``quad-ftc sim --seed S``: (S,)) or a campaign row's
(seed, grid point, sample, replicate).

A tick's normals are one row of TICK_NORMALS floats (``tick_normals``): the IMU's white
noise and bias walk, the pose noise (on pose ticks; zeros between), the Dryden filter's.
The turn-on bias is drawn once (``turn_on_normals``).
"""

import functools
import math

import numpy as np
from quad_ftc.core.jit import high_product_u64, jit, JIT_ENABLED

BLOCK_ROWS = 4096
# The flight kernel draws a chunk of ticks' normals at a time (fill_chunk), as it reaches
# it: 1 024 rows (213 kB) stay in a core's L2 (512 kB on the AMD EPYC measured), and a flight
# that ends early has drawn at most a chunk beyond its end. 4 096 and 512 ran as fast.
CHUNK_TICKS = 1024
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
_TICK_STREAM_WIDTH = tuple((stream, STREAMS[stream][1]) for stream, _ in _TICK_LAYOUT)
POSE_STREAM, POSE_WIDTH = 6, 9
# _fill_tick_rows draws the five in this order, into these columns.
assert [c for _, c in _TICK_LAYOUT] == [IMU_WHITE_AT, IMU_WHITE_AT + 3, IMU_WALK_AT,
                                        IMU_WALK_AT + 3, DRYDEN_AT]


def stream_block(entropy, stream, block, rows=BLOCK_ROWS):
    """Block ``block`` of stream ``stream`` (BLOCK_ROWS x its width) for ``entropy``.

    ``rows`` < BLOCK_ROWS: only its first ``rows`` rows, the same numbers (the generator
    fills the block row by row, in order: a flight's last block is drawn as far as it flies).
    """
    width = STREAMS[stream][1]
    sequence = np.random.SeedSequence(list(entropy), spawn_key=(stream, block))
    return np.random.Generator(np.random.PCG64(sequence)).standard_normal((rows, width))


def stream_rows(entropy, stream, start, stop, out=None, resume=None):
    """Rows [start, stop) of a stream, across its blocks (into ``out`` if given, a view).

    ``resume``: a dict a caller keeps for one flight (``tick_normals``' callers): where a
    block's generator stopped, so that the block's next rows go on from there instead of
    drawing its first rows again (the pose stream, read a chunk of ticks at a time).
    """
    width = STREAMS[stream][1]
    if out is None:
        out = np.empty((max(stop - start, 0), width))
    row = start
    while row < stop:
        block, offset = divmod(row, BLOCK_ROWS)
        take = min(BLOCK_ROWS - offset, stop - row)
        rows = out[row - start:row - start + take]
        if compiled_draws():   # NumPy's numbers, compiled
            state, skip = _start_at(entropy, stream, block, offset, resume)
            state = _fill_standard_normal(rows, state, skip)
            if resume is not None:
                resume[(stream, block)] = (offset + take, state)
        else:
            rows[...] = stream_block(entropy, stream, block, offset + take)[offset:]
        row += take
    return out


# -- NumPy's standard normals, compiled ----------------------------------------------------
# A px4_sitl tick reads 17-19 normals. NumPy drew them at 12-16 ns each here (through the
# bit generator's function pointer a number, into a block copied into the tick layout): 0.31
# us of a 2.1 us tick. Here: NumPy's PCG64 step and ziggurat inlined, into the layout.
_MULTIPLIER_HI = np.uint64(0x2360ED051FC65DA4)   # PCG64's 128-bit LCG multiplier
_MULTIPLIER_LO = np.uint64(0x4385DF649FCCF645)
_U1, _U8, _U11 = np.uint64(1), np.uint64(8), np.uint64(11)
_LAYER, _MANTISSA = np.uint64(0xff), np.uint64(0x000fffffffffffff)
_TO_DOUBLE = 1.0 / 9007199254740992.0   # 2^-53: NumPy's next_double of 53 bits


def _start_at(entropy, stream, block, offset, resume):
    """Return (generator, normals to skip) to draw a block's rows from ``offset`` on.

    Where ``resume`` has the block's generator stopped at ``offset``, from there; else from
    the block's start (``block_state``), its first ``offset`` rows drawn and not kept.
    """
    saved = None if resume is None else resume.get((stream, block))
    if saved is not None and saved[0] == offset:
        return saved[1], 0
    return block_state(entropy, stream, block), offset * STREAMS[stream][1]


def block_state(entropy, stream, block):
    """Return the PCG64 state block ``block`` of ``stream`` starts from: (4,) uint64.

    (state high, low, increment high, low 64 bits), as NumPy's PCG64 seeds itself from the
    block's SeedSequence (``stream_block``): compiled (``_seeded``) where the draws are.
    """
    if compiled_draws():
        return np.array(_seeded(entropy_words(entropy), stream, block), dtype=np.uint64)
    return numpy_block_state(entropy, stream, block)


def numpy_block_state(entropy, stream, block):
    """``block_state`` by NumPy itself: its SeedSequence, then its PCG64's state."""
    sequence = np.random.SeedSequence(list(entropy), spawn_key=(stream, block))
    state = np.random.PCG64(sequence).state['state']
    mask = (1 << 64) - 1
    return np.array([state['state'] >> 64, state['state'] & mask, state['inc'] >> 64,
                     state['inc'] & mask], dtype=np.uint64)


def entropy_words(entropy):
    """Return the entropy as NumPy's SeedSequence reads it: uint32 words, (n,) uint32.

    Each integer little-endian in 32-bit words (0 is one word), concatenated
    (numpy/random/bit_generator.pyx ``_coerce_to_uint32_array``). ValueError names a
    negative or non-integer entry.
    """
    words = []
    for value in entropy:
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
            raise ValueError(f'entropy entries must be integers >= 0, got {value!r}')
        value = int(value)
        if value < 0:
            raise ValueError(f'entropy entries must be integers >= 0, got {value!r}')
        words.append(value & _MASK32)
        value >>= 32
        while value:
            words.append(value & _MASK32)
            value >>= 32
    return np.array(words, dtype=np.uint32)


# -- NumPy's SeedSequence and PCG64 seeding, compiled ------------------------------------
# A flight of 15 000 ticks starts 22 blocks (five tick streams and the pose stream, 4 096
# rows each, and the turn-on draw); NumPy's SeedSequence and PCG64 took 24 us a block, 0.5
# ms a flight, 35 ns a tick. The same arithmetic compiled (bit_generator.pyx's hashmix, mix,
# mix_entropy and generate_state, pool of 4 words; pcg64.c's pcg64_set_seed) takes well
# under a microsecond; test/core/sim/test_streams.py holds it to NumPy's for many keys.
_MASK32 = 0xFFFFFFFF
_POOL_SIZE = 4
_INIT_A, _MULT_A = np.uint64(0x43b0d7e5), np.uint64(0x931e8875)
_INIT_B, _MULT_B = np.uint64(0x8b51f9dd), np.uint64(0x58f38ded)
_MIX_MULT_L, _MIX_MULT_R = np.uint64(0xca01f9dd), np.uint64(0x4973f715)
_WORD = np.uint64(_MASK32)
_U16, _U32 = np.uint64(16), np.uint64(32)


@jit(inline=True)
def _hashmix(value, hash_const):
    """bit_generator.pyx's hashmix on uint32s (in uint64s): (hashed value, next constant)."""
    value = value ^ hash_const
    hash_const = (hash_const * _MULT_A) & _WORD
    value = (value * hash_const) & _WORD
    return value ^ (value >> _U16), hash_const


@jit(inline=True)
def _mix(x, y):
    """bit_generator.pyx's mix of two uint32s (in uint64s)."""
    result = (_MIX_MULT_L * x - _MIX_MULT_R * y) & _WORD
    return result ^ (result >> _U16)


@jit
def _seeded(words, stream, block):
    """Return NumPy's PCG64(SeedSequence(entropy, spawn_key=(stream, block))).state.

    ``words``: ``entropy_words(entropy)``; ``stream``, ``block`` >= 0 and < 2^32 (one word
    each, as SeedSequence coerces them). A 4-tuple of uint64: state high, low, increment
    high, low.
    """
    # The assembled entropy: the run's words, zero-padded to the pool's size (a spawn key
    # is given), then the spawn key's two words.
    n_run = max(len(words), _POOL_SIZE)
    assembled = np.zeros(n_run + 2, dtype=np.uint64)
    for i in range(len(words)):
        assembled[i] = words[i]
    assembled[n_run] = stream
    assembled[n_run + 1] = block
    pool = np.zeros(_POOL_SIZE, dtype=np.uint64)
    hash_const = _INIT_A
    for i in range(_POOL_SIZE):   # mix_entropy: the pool's words
        pool[i], hash_const = _hashmix(assembled[i], hash_const)
    for i_src in range(_POOL_SIZE):
        for i_dst in range(_POOL_SIZE):
            if i_src != i_dst:
                hashed, hash_const = _hashmix(pool[i_src], hash_const)
                pool[i_dst] = _mix(pool[i_dst], hashed)
    for i_src in range(_POOL_SIZE, len(assembled)):
        for i_dst in range(_POOL_SIZE):
            hashed, hash_const = _hashmix(assembled[i_src], hash_const)
            pool[i_dst] = _mix(pool[i_dst], hashed)
    # generate_state(4, uint64): 8 words, the pool cycled, paired little-endian.
    hash_const = _INIT_B
    state = np.zeros(8, dtype=np.uint64)
    for i in range(8):
        value = pool[i % _POOL_SIZE] ^ hash_const
        hash_const = (hash_const * _MULT_B) & _WORD
        value = (value * hash_const) & _WORD
        state[i] = value ^ (value >> _U16)
    seed_hi = state[0] | (state[1] << _U32)
    seed_lo = state[2] | (state[3] << _U32)
    seq_hi = state[4] | (state[5] << _U32)
    seq_lo = state[6] | (state[7] << _U32)
    # pcg_setseq_128_srandom_r: inc = seq << 1 | 1; state = 0, step, += seed, step.
    inc_hi = (seq_hi << _U1) | (seq_lo >> np.uint64(63))
    inc_lo = (seq_lo << _U1) | _U1
    s_hi, s_lo, _ = _pcg64_next(np.uint64(0), np.uint64(0), inc_hi, inc_lo)
    s_lo_sum = s_lo + seed_lo
    s_hi = s_hi + seed_hi + (_U1 if s_lo_sum < s_lo else np.uint64(0))
    s_hi, s_lo, _ = _pcg64_next(s_hi, s_lo_sum, inc_hi, inc_lo)
    return s_hi, s_lo, inc_hi, inc_lo


# NumPy's ziggurat tables for doubles (ki, wi, fi) and its tail's r, 1 / r: numba's copy of
# them, as its translation of NumPy's distributions (numba.np.random.distributions) reads
# them. An implementation module of numba's, not its documented API: numba is pinned in
# requirements.txt, a test asserts the tables are there, without them NumPy draws (the same
# numbers), and a table that drifted from NumPy's fails the bit-for-bit tests. Module
# globals, which numba compiles in as constants: passed as arguments, each array cost its
# reference counts a normal (433 ns a tick against 166, measured). Set by ``compiled_draws``
# before the first compiled draw.
_KI = _WI = _FI = None
_TAIL_R = _TAIL_INV_R = 0.0


@functools.lru_cache(maxsize=1)
def compiled_draws():
    """Set the ziggurat's globals; tell whether the compiled draws are on (numba, its tables).

    Imports numba: only a process that draws pays for it. A numba whose tables are not
    where this one's are (not the pinned version) leaves NumPy to draw: the same numbers.
    """
    global _KI, _WI, _FI, _TAIL_R, _TAIL_INV_R
    if not JIT_ENABLED:
        return False
    try:
        from numba.np.random import distributions as ziggurat   # NumPy's, translated
        tables = (ziggurat.ki_double, ziggurat.wi_double, ziggurat.fi_double,
                  float(ziggurat.ziggurat_nor_r), float(ziggurat.ziggurat_nor_inv_r))
    except (ImportError, AttributeError):
        return False
    if [len(t) for t in tables[:3]] != [256, 256, 256]:
        return False
    _KI, _WI, _FI, _TAIL_R, _TAIL_INV_R = tables
    return True


@jit(inline=True)
def _pcg64_next(state_hi, state_lo, inc_hi, inc_lo):
    """One step of NumPy's PCG64 (pcg64_random_r): (new state high, low, the uint64 drawn).

    state = state x multiplier + increment (mod 2^128); the output is the new state's
    XSL-RR: (high ^ low) rotated right by the state's top 6 bits.
    """
    low = state_lo * _MULTIPLIER_LO
    high = (high_product_u64(state_lo, _MULTIPLIER_LO) + state_hi * _MULTIPLIER_LO
            + state_lo * _MULTIPLIER_HI)
    state_lo = low + inc_lo
    state_hi = high + inc_hi + (_U1 if state_lo < low else np.uint64(0))
    rotation = state_hi >> np.uint64(58)
    folded = state_hi ^ state_lo
    drawn = (folded >> rotation) | (folded << ((np.uint64(64) - rotation) & np.uint64(63)))
    return state_hi, state_lo, drawn


@jit(inline=True)
def _in_layer(r):
    """Split a drawn uint64 as NumPy's ziggurat does: (layer, magnitude, +-magnitude wi).

    The low 8 bits pick one of 256 layers, the next the sign, the 52 above the magnitude.
    """
    layer = r & _LAYER
    r >>= _U8
    magnitude = (r >> _U1) & _MANTISSA
    # The sign as a factor of -1.0 or 1.0 (exact: it flips the sign bit, of a zero too), not
    # a branch: the sign is a coin toss, so a branch on it was mispredicted every other normal.
    return layer, magnitude, (magnitude * _WI[layer]) * (1.0 - 2.0 * (r & _U1))


@jit
def _beyond_the_box(s_hi, s_lo, inc_hi, inc_lo, layer, magnitude, x):
    """Go on with NumPy's loop from a draw outside its layer's box: (s_hi, s_lo, normal).

    ``s_hi`` .. ``inc_lo``: the PCG64 after that draw. Layer 0's is the tail beyond r,
    drawn with log1p; another's the wedge, kept if under the density (exp), else the loop
    draws again. Each operation in NumPy's order.
    """
    while True:
        if layer == 0:
            while True:
                s_hi, s_lo, r = _pcg64_next(s_hi, s_lo, inc_hi, inc_lo)
                xx = -_TAIL_INV_R * math.log1p(-((r >> _U11) * _TO_DOUBLE))
                s_hi, s_lo, r = _pcg64_next(s_hi, s_lo, inc_hi, inc_lo)
                yy = -math.log1p(-((r >> _U11) * _TO_DOUBLE))
                if yy + yy > xx * xx:
                    x = -(_TAIL_R + xx) if (magnitude >> _U8) & _U1 else _TAIL_R + xx
                    return s_hi, s_lo, x
        s_hi, s_lo, r = _pcg64_next(s_hi, s_lo, inc_hi, inc_lo)
        if ((_FI[layer - _U1] - _FI[layer]) * ((r >> _U11) * _TO_DOUBLE) + _FI[layer]
                < math.exp(-0.5 * x * x)):
            return s_hi, s_lo, x
        s_hi, s_lo, r = _pcg64_next(s_hi, s_lo, inc_hi, inc_lo)   # again, from the top
        layer, magnitude, x = _in_layer(r)
        if magnitude < _KI[layer]:
            return s_hi, s_lo, x


@jit(inline=True)
def _standard_normal(s_hi, s_lo, inc_hi, inc_lo):
    """Draw NumPy's random_standard_normal: (the state high, low after it, the normal).

    A draw inside its layer's box (99 % of them) is the normal; the others go on in
    ``_beyond_the_box``.
    """
    s_hi, s_lo, r = _pcg64_next(s_hi, s_lo, inc_hi, inc_lo)
    layer, magnitude, x = _in_layer(r)
    if not magnitude < _KI[layer]:
        s_hi, s_lo, x = _beyond_the_box(s_hi, s_lo, inc_hi, inc_lo, layer, magnitude, x)
    return s_hi, s_lo, x


@jit(inline=True)
def _skipped(generator, count):
    """Return the generator (state high, low, increment high, low) after ``count`` normals."""
    s_hi, s_lo, inc_hi, inc_lo = generator
    for _ in range(count):
        s_hi, s_lo, _x = _standard_normal(s_hi, s_lo, inc_hi, inc_lo)
    return s_hi, s_lo, inc_hi, inc_lo


@jit(inline=True)
def _draw_into(out, i, column, width, generator):
    """Draw ``width`` normals into out[i, column:column + width]; the generator after them."""
    s_hi, s_lo, inc_hi, inc_lo = generator
    for j in range(width):
        s_hi, s_lo, out[i, column + j] = _standard_normal(s_hi, s_lo, inc_hi, inc_lo)
    return s_hi, s_lo, inc_hi, inc_lo


@jit(inline=True)
def _generator(states, j):
    """Row j of a (n, 4) array of generators, as the tuple the draws carry."""
    return states[j, 0], states[j, 1], states[j, 2], states[j, 3]


@jit
def _fill_standard_normal(out, state, skip):
    """Fill ``out`` (rows x width) row by row with the normals after the first ``skip``.

    The generator starts at ``state`` (``block_state``); returns it after the last normal,
    in the same form.
    """
    generator = _skipped((state[0], state[1], state[2], state[3]), skip)
    rows, width = out.shape
    for i in range(rows):
        generator = _draw_into(out, i, 0, width, generator)
    after = np.empty(4, dtype=np.uint64)
    after[0], after[1], after[2], after[3] = generator
    return after


@jit
def _fill_tick_rows(out, states, on):
    """Fill the tick streams' columns of ``out`` (rows x TICK_NORMALS), row after row.

    The five streams of _TICK_LAYOUT, in its order (row j of ``states``: a stream's
    generator, ``block_state``'s form, where its rows go on: ``fill_chunk``'s ``_resumed``;
    ``on[j]``: drawn at all). Each row is written once, the streams interleaved: one pass over the
    chunk, where a stream at a time made five over its strided columns (20 ns a normal
    against 9, measured). Returns the generators after (``states``' form).
    """
    g0, g1, g2, g3, g4 = (_generator(states, 0), _generator(states, 1), _generator(states, 2),
                          _generator(states, 3), _generator(states, 4))
    for i in range(out.shape[0]):
        if on[0]:
            g0 = _draw_into(out, i, IMU_WHITE_AT, 3, g0)        # gyro white
        if on[1]:
            g1 = _draw_into(out, i, IMU_WHITE_AT + 3, 3, g1)    # accel white
        if on[2]:
            g2 = _draw_into(out, i, IMU_WALK_AT, 3, g2)         # gyro walk
        if on[3]:
            g3 = _draw_into(out, i, IMU_WALK_AT + 3, 3, g3)     # accel walk
        if on[4]:
            g4 = _draw_into(out, i, DRYDEN_AT, 5, g4)           # Dryden
    after = np.empty((5, 4), dtype=np.uint64)
    for j, g in enumerate((g0, g1, g2, g3, g4)):
        after[j, 0], after[j, 1], after[j, 2], after[j, 3] = g
    return after


# fill_chunk's ``resume``: a row a stream (the five tick streams of _TICK_LAYOUT, then the
# pose stream), where its generator stopped: RESUME_NEXT the next row + 1 (0: nowhere yet),
# RESUME_BLOCK its block, then the generator (RESUME_GENERATOR: 4 words).
RESUME_NEXT, RESUME_BLOCK, RESUME_GENERATOR = 0, 1, 2
RESUME_SHAPE = (6, 6)


@jit(inline=True)
def _resumed(resume, j, words, stream, width, row):
    """Return stream ``stream``'s generator at ``row``: where ``resume[j]`` left it, if there.

    Else from its block's start, the block's rows before ``row`` drawn and dropped.
    """
    block = row // BLOCK_ROWS
    if resume[j, RESUME_NEXT] == row + 1 and resume[j, RESUME_BLOCK] == block:
        g = RESUME_GENERATOR
        return resume[j, g], resume[j, g + 1], resume[j, g + 2], resume[j, g + 3]
    return _skipped(_seeded(words, stream, block), (row - block * BLOCK_ROWS) * width)


@jit(inline=True)
def _keep(resume, j, row, generator):
    """Record in ``resume[j]`` that the stream's generator is ``generator`` at ``row``."""
    resume[j, RESUME_NEXT] = row + 1
    resume[j, RESUME_BLOCK] = (row - 1) // BLOCK_ROWS   # the block it drew last
    for i in range(4):
        resume[j, RESUME_GENERATOR + i] = generator[i]


@jit
def fill_chunk(out, words, start, stop, pose_every, on, resume):
    """Fill rows [0, stop - start) of ``out`` (C order, TICK_NORMALS wide): ticks [start, stop).

    ``words``: ``entropy_words`` of the flight's entropy; ``on``: (6,) bool, the five tick
    streams of _TICK_LAYOUT then the pose stream, each drawn at all; ``resume``
    (RESUME_SHAPE uint64, zeros for a flight's first call): where each stream's generator
    stopped, from the call before, kept in place for the next, so chunks of any length go
    on from one another. Pose sample j is tick j * pose_every's row; every other cell of a
    pose column, and each column of a stream not drawn, keeps what it had.

    Compiled from end to end: the flight kernel draws each chunk itself when it reaches it
    (one kernel call a flight: a call types the kernel's bundles, about 150 us).
    """
    row = start
    states = np.zeros((5, 4), dtype=np.uint64)
    while row < stop:   # the tick streams, a block at a time
        take = min(BLOCK_ROWS - row % BLOCK_ROWS, stop - row)
        for j in range(5):
            if on[j]:
                stream, width = _TICK_STREAM_WIDTH[j]
                states[j, 0], states[j, 1], states[j, 2], states[j, 3] = _resumed(
                    resume, j, words, stream, width, row)
        after = _fill_tick_rows(out[row - start:row - start + take], states, on)
        row += take
        for j in range(5):
            if on[j]:
                _keep(resume, j, row, (after[j, 0], after[j, 1], after[j, 2], after[j, 3]))
    if not on[5]:
        return
    sample = -(-start // pose_every)          # the first pose sample at or after ``start``
    last = -(-stop // pose_every)             # one past the last before ``stop``
    while sample < last:
        take = min(BLOCK_ROWS - sample % BLOCK_ROWS, last - sample)
        generator = _resumed(resume, 5, words, POSE_STREAM, POSE_WIDTH, sample)
        for i in range(take):
            generator = _draw_into(out, (sample + i) * pose_every - start, POSE_AT,
                                   POSE_WIDTH, generator)
        sample += take
        _keep(resume, 5, sample, generator)


ALL_STREAMS = frozenset(STREAMS)


def streams_on(used=ALL_STREAMS):
    """Return ``fill_chunk``'s ``on`` for the streams in ``used``: (6,) bool."""
    return np.array([stream in used for stream, _ in _TICK_LAYOUT] + [POSE_STREAM in used],
                    dtype=np.bool_)


def tick_normals(entropy, start, stop, pose_every, used=ALL_STREAMS, out=None, resume=None):
    """Return the normals of ticks [start, stop): (stop - start, TICK_NORMALS), C order.

    Pose sample j (tick j * pose_every) reads row j of the pose stream; other ticks' pose
    columns are 0 (never read), and so are the columns of the streams not in ``used`` (a
    world without an IMU reads none of its four: drawing them would cost a third of its
    tick, and keyed blocks make leaving them out change nothing else).

    ``out``: fill this array (stop - start rows) instead of a new one; the cells this call
    does not write (the pose columns off pose ticks, the streams not in ``used``) keep what
    they had: zeros, as a new one's, only if they were. ``resume``: one dict a flight, for
    calls in tick order (where each stream's generator stopped: ``fill_chunk``'s ``resume``;
    without numba, ``stream_rows``').
    """
    if out is None:
        out = np.zeros((max(stop - start, 0), TICK_NORMALS))
    if compiled_draws():
        kept = np.zeros(RESUME_SHAPE, dtype=np.uint64)
        if resume is not None:
            kept = resume.setdefault('fill_chunk', kept)
        fill_chunk(out, entropy_words(entropy), start, stop, pose_every, streams_on(used),
                   kept)
        return out
    for stream, column in _TICK_LAYOUT:
        if stream in used:
            stream_rows(entropy, stream, start, stop,
                        out[:, column:column + STREAMS[stream][1]], resume)
    first = -(-start // pose_every)           # the first pose sample at or after ``start``
    last = -(-stop // pose_every)             # one past the last before ``stop``
    if last > first and POSE_STREAM in used:
        stream_rows(entropy, POSE_STREAM, first, last,
                    out[first * pose_every - start::pose_every, POSE_AT:POSE_AT + POSE_WIDTH],
                    resume)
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
        self._resume = {}

    def rows(self, k):
        """Return (chunk, i): the normals of tick ``k`` are row i of the (C order) chunk."""
        if self._first is None or not self._first <= k < self._first + BLOCK_ROWS:
            self._first = k - k % BLOCK_ROWS
            self._chunk = tick_normals(self.entropy, self._first, self._first + BLOCK_ROWS,
                                       self.pose_every, self.used, resume=self._resume)
        return self._chunk, k - self._first

    def row(self, k):
        """Return the normals of tick ``k`` (a TICK_NORMALS view)."""
        chunk, i = self.rows(k)
        return chunk[i]
