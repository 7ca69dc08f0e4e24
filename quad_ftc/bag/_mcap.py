"""The one pass over an MCAP file's data section, and where each chunk's messages are.

Records are parsed by mcap's ``StreamReader`` over a memory map of the file (``FileView``:
reads are zero-copy and stop at the end of the file, so a corrupted length can neither read
past it nor allocate what it claims). What stays hand-written is what scoring's speed needs
(measured on a 100 s case-3 bag, 230 100 messages, 86 chunks: mcap's ``iter_messages`` walks
it in about 1.7 s, the scorer reads and scores it in about 0.35 s):

- message index records are kept raw (mcap parses their 230 000 entries one by one in
  Python, 0.35 s) and read with numpy;
- a chunk's messages are located from those indexes, checked against the chunk, as arrays
  of record offsets, channel ids and lengths; nothing is sliced per message. Only a chunk the
  indexes cannot vouch for is parsed by mcap, record by record.
"""

import collections
import contextlib
import mmap
import struct
import zlib

from mcap.data_stream import RecordBuilder
from mcap.exceptions import EndOfFile, InvalidMagic, McapError, RecordLengthLimitExceeded
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Message, Schema
from mcap.stream_reader import (
    breakup_chunk, CRCValidationError, get_chunk_data_stream, StreamReader,
)
import numpy as np

from ._format import BagError

MAGIC = b'\x89MCAP0\r\n'
FOOTER_SIZE = 9 + 20 + len(MAGIC)   # the footer record and the closing magic
# What parsing a damaged record can raise before a check of ours names the problem.
CORRUPTION = (McapError, struct.error, UnicodeDecodeError, OverflowError, ValueError,
              IndexError, KeyError)


@contextlib.contextmanager
def named(path):
    """Raise what parsing a damaged record raises as one BagError naming ``path``."""
    try:
        yield
    except BagError:
        raise
    except CORRUPTION as exc:
        raise BagError(f'{path}: corrupted record ({type(exc).__name__}: {exc})') from None


def map_file(path):
    """Return a read-only memoryview of a whole MCAP file (BagError if empty or not MCAP)."""
    with open(path, 'rb') as f:
        if not f.seek(0, 2):
            raise BagError(f'{path}: empty file')
        buf = memoryview(mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ))
    if buf[:8] != MAGIC:
        raise BagError(f'{path}: not an MCAP file (bad magic)')
    return buf


class FileView:
    """A seekable file over a buffer for mcap's readers; reads stop at ``end``."""

    def __init__(self, buf, pos=0, end=None):
        self.buf, self.pos, self.end = buf, pos, len(buf) if end is None else end

    def read(self, n=-1):
        stop = self.end if n < 0 else min(self.end, self.pos + n)
        out = self.buf[self.pos:stop]
        self.pos = max(self.pos, stop)
        return out

    def seek(self, offset, whence=0):
        self.pos = offset + (0, self.pos, len(self.buf))[whence]
        return self.pos

    def tell(self):
        return self.pos

    def seekable(self):
        return True


RawIndex = collections.namedtuple('RawIndex', 'body')   # a message index record, unparsed


class _Records(StreamReader):
    """mcap's StreamReader noting each record's offset, message indexes left raw."""

    offset = 0

    def _read_record(self, opcode, length):
        self.offset = self._stream.count - 9
        if opcode == Opcode.MESSAGE_INDEX:
            return RawIndex(self._stream.read(length))
        return super()._read_record(opcode, length)


def records(buf, name, end, check_crc=False):
    """Yield (offset, record) of the top-level records after the magic, to DataEnd or ``end``.

    Chunks are not broken up. A record cut off by ``end`` (a truncated file) ends the pass
    with ``(offset, None)``. ``check_crc`` verifies the data section CRC at DataEnd.
    """
    view = FileView(buf, 0, end)
    reader = _Records(view, emit_chunks=True, validate_crcs=check_crc, record_size_limit=end)
    stream, done = reader.records, 8
    while True:
        try:
            record = next(stream, None)
        except InvalidMagic:
            raise BagError(f'{name}: not an MCAP file (bad magic)') from None
        except CRCValidationError as exc:
            raise BagError(f'{name}: data section CRC mismatch (stored '
                           f'0x{exc.expected:08x}, computed 0x{exc.actual:08x})') from None
        except (EndOfFile, RecordLengthLimitExceeded, struct.error):   # cut off by the end
            yield max(reader.offset, done), None
            return
        except CORRUPTION as exc:
            raise BagError(f'{name}: malformed record at byte offset {reader.offset} '
                           f'({type(exc).__name__})') from None
        if record is None:
            return
        yield reader.offset, record
        if isinstance(record, DataEnd):
            return
        done = view.pos


def record_at(buf, offset):
    """Return the record at ``offset`` (mcap's parse), or None if there is none."""
    try:
        return next(StreamReader(FileView(buf, offset), skip_magic=True,
                                 record_size_limit=len(buf)).records, None)
    except CORRUPTION:
        return None


class Located:
    """Where the messages of one chunk (or one message outside chunks) lie.

    The records are ``buffer[base:base + size]``: the memory map itself for an uncompressed
    chunk, else its decompressed data. ``offsets`` (of each message record, from ``base``),
    ``cids`` and ``lengths`` (of each record body) are int64 arrays in file order.
    """

    __slots__ = ('offset', 'length', 'buffer', 'base', 'size', 'offsets', 'cids', 'lengths',
                 'start_ns', 'end_ns')

    def __init__(self, offset, length, buffer, base, size, positions, times):
        self.offset, self.length, self.buffer, self.base, self.size = (offset, length, buffer,
                                                                       base, size)
        (self.offsets, self.cids, self.lengths), (self.start_ns, self.end_ns) = positions, times

    def log_times(self):
        """Return each message's log time (uint64)."""
        return gather(self.buffer, self.base + self.offsets + 15, '<u8')

    def messages(self, keep=None):
        """Yield (channel id, sequence, log time, publish time, payload bytes).

        ``keep``: a boolean mask of the messages to yield (default all).
        """
        buffer, unpack = self.buffer, struct.Struct('<HIQQ').unpack_from
        offsets, lengths = (self.offsets, self.lengths) if keep is None else \
            (self.offsets[keep], self.lengths[keep])
        for at, n in zip((self.base + offsets).tolist(), lengths.tolist()):
            yield unpack(buffer, at + 9) + (bytes(buffer[at + 31:at + 9 + n]),)


def open_chunk(buf, offset, chunk, where):
    """Return (buffer, base, size) of a chunk's records, decompressed and CRC checked."""
    try:
        if chunk.compression:   # mcap decompresses and checks the CRC
            stream, size = get_chunk_data_stream(chunk, validate_crc=True)
            buffer, base = stream.read(size), 0
        elif chunk.uncompressed_crc and zlib.crc32(chunk.data) != chunk.uncompressed_crc:
            raise CRCValidationError(chunk.uncompressed_crc, zlib.crc32(chunk.data), chunk)
        else:   # a view of the map, after the 49-byte chunk header and its empty compression
            buffer, base, size = buf, offset + 49, len(chunk.data)
    except CRCValidationError as exc:
        raise BagError(f'{where}: CRC mismatch (stored 0x{exc.expected:08x}, computed '
                       f'0x{exc.actual:08x}): the chunk is corrupted') from None
    except Exception as exc:   # zstandard's and lz4's errors, an unknown compression
        raise BagError(f'{where}: cannot decompress ({exc})'.splitlines()[0]) from None
    if size != chunk.uncompressed_size:
        raise BagError(f'{where}: {size} bytes of records != recorded '
                       f'{chunk.uncompressed_size}')
    return buffer, base, size


def gather(buffer, offsets, dtype):
    """Return the little-endian ``dtype`` value at each byte offset (any alignment)."""
    dtype = np.dtype(dtype)
    u8 = np.frombuffer(buffer, dtype=np.uint8)
    return u8[np.asarray(offsets)[:, None] + np.arange(dtype.itemsize)].view(dtype).ravel()


def parse_chunk(data, where, schemas, channels):
    """Return the messages of chunk records (mcap's parse); add its schemas and channels."""
    try:
        records = breakup_chunk(Chunk(compression='', data=data, message_end_time=0,
                                      message_start_time=0, uncompressed_crc=0,
                                      uncompressed_size=len(data)))
    except CORRUPTION as exc:
        raise BagError(f'{where}: malformed record in the chunk ({type(exc).__name__})'
                       ) from None
    for record in records:
        if isinstance(record, (Channel, Schema)):
            (channels if isinstance(record, Channel) else schemas)[record.id] = record
        elif record.channel_id not in channels:
            raise BagError(f'{where}: message refers to unknown channel {record.channel_id}')
    return [r for r in records if isinstance(r, Message)]


def indexed_positions(data, where, schemas, channels, indexes):
    """(record offsets, channel ids, record lengths) of every message record of a chunk.

    The message index records written after a chunk list where each message record is. They
    are not covered by the chunk CRC, so they are checked against the chunk: each indexed
    offset must hold a message record of its channel, the records must not overlap, and what
    lies between them (schema and channel records) must hold no message. Returns None when
    the indexes are missing or do not account for every message.
    """
    parsed = []
    for body in indexes:
        cid, size = struct.unpack_from('<HI', body, 0) if len(body) >= 6 else (0, 1)
        if size % 16 or 6 + size > len(body):
            return None
        pairs = np.frombuffer(body, dtype='<u8', count=size // 8, offset=6)
        parsed.append((np.full(size // 16, cid, dtype=np.int64), pairs[1::2].astype(np.int64)))
    if not parsed:
        return None
    cids, offsets = (np.concatenate(column) for column in zip(*parsed))
    order = np.argsort(offsets, kind='stable')
    offsets, cids, size = offsets[order], cids[order], len(data)
    if len(offsets) and (offsets[0] < 0 or offsets[-1] + 31 > size):
        return None
    lengths = gather(data, offsets + 1, '<u8').astype(np.int64)
    ends = offsets + 9 + lengths
    if (np.any(np.frombuffer(data, dtype=np.uint8)[offsets] != Opcode.MESSAGE)
            or np.any(lengths < 22) or np.any(ends > size)
            or np.any(gather(data, offsets + 9, '<u2') != cids)
            or np.any(ends[:-1] > offsets[1:])):
        return None
    starts, stops = np.concatenate([[0], ends]), np.concatenate([offsets, [size]])
    for start, stop in zip(starts[starts < stops].tolist(), stops[starts < stops].tolist()):
        if parse_chunk(bytes(data[start:stop]), where, schemas, channels):
            return None
    for cid in np.unique(cids).tolist():
        if cid not in channels:
            raise BagError(f'{where}: message refers to unknown channel {cid}')
    return offsets, cids, lengths


def walk(buf, name, end, schemas, channels, check_crc=False, on_bad_chunk=None):
    """Yield (offset, record, Located or None) of the data section: the one pass of a file.

    Every reader, the validator and repair share it. A Chunk record (with the message index
    records after it) or a Message record outside chunks comes with its Located; schemas and
    channels found anywhere are added to ``schemas``/``channels``. A record cut off by the end
    of the file ends it with ``(offset, None, None)``. A chunk that fails its checks raises
    BagError, or is passed to ``on_bad_chunk`` and yielded with a None Located.
    """
    pending, number = None, 0   # (offset, chunk record, [message index bodies])
    for offset, record in records(buf, name, end, check_crc):
        if isinstance(record, RawIndex) and pending is not None:
            pending[2].append(record.body)
            continue
        if pending is not None:
            yield pending[0], pending[1], _locate(buf, f'{name}: chunk {number} at byte '
                                                  f'offset {pending[0]}', pending, schemas,
                                                  channels, on_bad_chunk)
            pending, number = None, number + 1
        if isinstance(record, Chunk):
            pending = (offset, record, [])
            continue
        located = None
        if isinstance(record, Message):   # outside any chunk: a one-message Located
            if record.channel_id not in channels:
                raise BagError(f'{name}: message at byte offset {offset} refers to unknown '
                               f'channel {record.channel_id}')
            size = 31 + len(record.data)
            located = Located(offset, size, buf, offset, size,
                              _positions([0], [record.channel_id], [size - 9]),
                              (record.log_time, record.log_time))
        elif isinstance(record, (Channel, Schema)):
            (channels if isinstance(record, Channel) else schemas)[record.id] = record
        yield offset, record, located
        if record is None:
            return


def _positions(*columns):
    return tuple(np.asarray(column, dtype=np.int64) for column in columns)


def _locate(buf, where, pending, schemas, channels, on_bad_chunk):
    """Locate a chunk's messages: from its indexes, else mcap's parse rewritten to a buffer."""
    offset, chunk, indexes = pending
    length = 49 + len(chunk.compression.encode()) + len(chunk.data)
    try:
        buffer, base, size = open_chunk(buf, offset, chunk, where)
        data = memoryview(buffer)[base:base + size]
        positions = indexed_positions(data, where, schemas, channels, indexes)
        if positions is None:
            builder, columns = RecordBuilder(), ([], [], [])
            for message in parse_chunk(bytes(data), where, schemas, channels):
                for column, value in zip(columns, (builder.count, message.channel_id,
                                                   22 + len(message.data))):
                    column.append(value)
                message.write(builder)
            buffer, base, positions = builder.end(), 0, _positions(*columns)
        return Located(offset, length, buffer, base, size, positions,
                       (chunk.message_start_time, chunk.message_end_time))
    except BagError as exc:
        if on_bad_chunk is None:
            raise
        on_bad_chunk(exc)
        return None
