"""The compiled draws are NumPy's standard normals, to the bit (core/sim/streams.py).

Each stream's blocks, read whole, in pieces, from an offset and resumed chunk by chunk,
against NumPy's own Generator (``stream_block``) for several entropies; the samples reach
the ziggurat's rare paths (the wedges' exp test and the tail beyond r = 3.654, where
NumPy's algorithm draws again), so a table or an order of operations that differed would
show.
"""

import numpy as np
import pytest
from quad_ftc.core.jit import JIT_ENABLED
from quad_ftc.core.sim import streams

pytestmark = pytest.mark.skipif(not JIT_ENABLED, reason='without numba NumPy draws them')

ENTROPIES = ((1,), (7, 2, 3, 4), (2019, 0, 5, 1))


def test_the_pinned_numba_carries_the_tables():
    # Else NumPy draws (the same numbers, slower): a numba upgrade must not do that unseen.
    assert streams.compiled_draws()
    assert streams._KI.dtype == np.uint64 and streams._WI.shape == streams._FI.shape == (256,)


@pytest.mark.parametrize('entropy', ENTROPIES)
def test_every_stream_is_numpys_in_any_pieces(entropy):
    for stream in streams.STREAMS:
        block = 5
        first = block * streams.BLOCK_ROWS
        numpy = streams.stream_block(entropy, stream, block)
        whole = streams.stream_rows(entropy, stream, first, first + streams.BLOCK_ROWS)
        assert np.array_equal(whole, numpy)
        resume = {}
        pieces = np.empty_like(numpy)
        for start, stop in ((0, 700), (700, 701), (701, streams.BLOCK_ROWS)):   # resumed
            streams.stream_rows(entropy, stream, first + start, first + stop,
                                pieces[start:stop], resume)
        assert np.array_equal(pieces, numpy)
        # From an offset (its first rows drawn and dropped), across a block's end.
        across = streams.stream_rows(entropy, stream, first + 4000, first + 4200)
        assert np.array_equal(across[:96], numpy[4000:])
        assert np.array_equal(across[96:], streams.stream_block(entropy, stream, block + 1,
                                                                104))


def test_a_long_sample_reaches_the_rare_paths_and_stays_numpys():
    n_rows = 400_000 // 5   # 4e5 normals of the Dryden stream (5 wide), 20 blocks
    compiled = streams.stream_rows((31,), 7, 0, n_rows)
    numpy = np.concatenate([streams.stream_block((31,), 7, b)
                            for b in range(n_rows // streams.BLOCK_ROWS + 1)])[:n_rows]
    assert np.array_equal(compiled, numpy)
    # Beyond r = 3.6542 (the tail's own loop): 2 P(x > r) n = 2 * 1.29e-4 * 4e5 = 103 draws
    # expected; more than 50 is certain to 5 sigma (sqrt(103) = 10).
    assert np.sum(np.abs(compiled) > 3.6542) > 50


@pytest.mark.parametrize('pose_every', [1, 5])
def test_tick_rows_are_the_streams_side_by_side(pose_every):
    # The interleaved fill of the five tick streams, chunk by chunk as the kernel reads
    # them, against each stream's NumPy rows in its columns.
    entropy, ticks = (4, 4), 9000
    resume, whole = {}, np.zeros((ticks, streams.TICK_NORMALS))
    for start in range(0, ticks, streams.BLOCK_ROWS):
        stop = min(start + streams.BLOCK_ROWS, ticks)
        streams.tick_normals(entropy, start, stop, pose_every, out=whole[start:stop],
                             resume=resume)
    for stream, column in streams._TICK_LAYOUT:
        width = streams.STREAMS[stream][1]
        numpy = np.concatenate([streams.stream_block(entropy, stream, b) for b in range(3)])
        assert np.array_equal(whole[:, column:column + width], numpy[:ticks])
    pose = np.concatenate([streams.stream_block(entropy, 6, b) for b in range(3)])
    assert np.array_equal(whole[::pose_every, streams.POSE_AT:streams.POSE_AT + 9],
                          pose[:-(-ticks // pose_every)])
    # A world without an IMU draws only its gusts (the IMU's columns stay as they were).
    gusts = streams.tick_normals(entropy, 100, 300, pose_every, used=frozenset({7}))
    assert np.all(gusts[:, :12] == 0.0)
    assert np.array_equal(gusts[:, streams.DRYDEN_AT:], whole[100:300, streams.DRYDEN_AT:])


@pytest.mark.parametrize('entropy', ENTROPIES + ((0,), (), (2 ** 32,), (2 ** 64 + 5, 0, 7),
                                                 (123456789012345678901234567890,),
                                                 (0, 0, 0, 0, 0, 0)))
def test_the_compiled_seeding_is_numpys_seedsequence_and_pcg64(entropy):
    # Every block's generator starts where NumPy's PCG64(SeedSequence(entropy, spawn_key))
    # does: entropy words of one and of several 32-bit words, fewer and more than the pool's
    # four, block numbers of one word up to 2^32 - 1.
    for stream in streams.STREAMS:
        for block in (0, 1, 4095, 2 ** 31, 2 ** 32 - 1):
            assert np.array_equal(streams.block_state(entropy, stream, block),
                                  streams.numpy_block_state(entropy, stream, block))


@pytest.mark.parametrize('bad', [(-1,), (1.0,), (True,), ('7',)])
def test_entropy_words_name_a_bad_entry(bad):
    with pytest.raises(ValueError, match='entropy entries must be integers >= 0'):
        streams.entropy_words(bad)


def test_chunks_from_any_tick_and_across_a_block_are_the_same_numbers():
    # fill_chunk from a tick that is not a block's start (its generators skip the block's
    # first rows) and over a block's end (it starts the next block), with the pose stream's
    # generator carried from call to call: the rows a whole-flight fill gives.
    entropy, ticks, pose_every = (9, 1), 9000, 5
    whole = streams.tick_normals(entropy, 0, ticks, pose_every)
    resume, pieces = {}, np.zeros((ticks, streams.TICK_NORMALS))
    for start, stop in ((0, 1001), (1001, 5000), (5000, 5003), (5003, ticks)):
        streams.tick_normals(entropy, start, stop, pose_every, out=pieces[start:stop],
                             resume=resume)
    assert np.array_equal(pieces, whole)
    for stream, column in streams._TICK_LAYOUT:
        numpy = np.concatenate([streams.stream_block(entropy, stream, b) for b in range(3)])
        width = streams.STREAMS[stream][1]
        assert np.array_equal(whole[:, column:column + width], numpy[:ticks])
