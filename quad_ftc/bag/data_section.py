"""The one pass over an MCAP file's data section, and where each chunk's messages are.

The data section and each chunk's records are walked by their 9-byte headers (opcode,
length); a record the pass needs is parsed by mcap's public ``StreamReader`` over a memory
map of just that record (``FileView``: reads are zero-copy and stop at the record's end, so a
corrupted length can neither read past it nor allocate what it claims). Hand-written, for
scoring's speed (mcap's ``iter_messages`` takes 1.7 s to walk a 100 s flight's bag that the
scorer reads and scores in 0.3 s): message index records are skipped unparsed (no CRC covers
them, and mcap parses their entries one by one); a chunk's messages are kept as arrays of
record offsets, channel ids and lengths.
"""

import mmap
import struct
import zlib

from mcap.exceptions import EndOfFile, McapError
from mcap.opcode import Opcode
from mcap.records import Channel, Chunk, DataEnd, Message, Schema
from mcap.stream_reader import CRCValidationError, get_chunk_data_stream, StreamReader
import numpy as np

from ._format import BagError

MAGIC = b'\x89MCAP0\r\n'
FOOTER_SIZE = 9 + 20 + len(MAGIC)   # the footer record and the closing magic
# What parsing a damaged record can raise before a check of ours names the problem.
CORRUPTION = (McapError, struct.error, UnicodeDecodeError, OverflowError, ValueError,
              IndexError, KeyError)
_RECORD_HEAD = struct.Struct('<BQ')   # opcode, length of the record body
_OPCODES = frozenset(int(o) for o in Opcode)   # what mcap parses; other records are skipped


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
    """A file over a buffer for mcap's readers (they seek it); reads stop at ``end``."""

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


def record_at(buf, offset):
    """Return the record at ``offset`` (mcap's parse), or None if there is none."""
    try:
        return next(StreamReader(FileView(buf, offset), skip_magic=True,
                                 record_size_limit=len(buf)).records, None)
    except CORRUPTION:
        return None


class _RecordView(FileView):
    """One record's bytes: a read past its end is a field claiming more than the record holds."""

    def read(self, n=-1):
        pos = self.pos
        if n < 0:
            n = self.end - pos
        elif n > self.end - pos:
            raise EndOfFile()
        self.pos = pos + n
        return self.buf[pos:pos + n]


def _parse(buf, start, stop):
    """Return the one record in ``buf[start:stop]``, parsed by mcap (a chunk left whole)."""
    return next(StreamReader(_RecordView(buf, start, stop), skip_magic=True, emit_chunks=True,
                             record_size_limit=stop - start).records)


class Located:
    """Where the messages of one chunk (or one message outside chunks) lie.

    ``buffer`` holds the records: a view of the memory map for an uncompressed chunk, else
    its decompressed data. ``offsets`` (of each message record), ``cids`` and ``lengths``
    (of each record body) are int64 arrays in file order.
    """

    __slots__ = ('buffer', 'offsets', 'cids', 'lengths', 'start_ns', 'end_ns')

    def __init__(self, buffer, where, schemas, channels, times):
        self.buffer, (self.start_ns, self.end_ns) = buffer, times
        self.offsets, self.cids, self.lengths = chunk_positions(buffer, where, schemas,
                                                                channels)

    def log_times(self):
        """Return each message's log time (uint64)."""
        return gather(self.buffer, self.offsets + 15, '<u8')

    def messages(self, keep=None):
        """Yield (channel id, sequence, log time, publish time, payload bytes).

        ``keep``: a boolean mask of the messages to yield (default all).
        """
        buffer, unpack = self.buffer, struct.Struct('<HIQQ').unpack_from
        offsets, lengths = (self.offsets, self.lengths) if keep is None else \
            (self.offsets[keep], self.lengths[keep])
        for at, n in zip(offsets.tolist(), lengths.tolist()):
            yield unpack(buffer, at + 9) + (bytes(buffer[at + 31:at + 9 + n]),)


def open_chunk(chunk, where):
    """Return a chunk's records, decompressed and CRC checked."""
    try:
        if chunk.compression:   # mcap decompresses and checks the CRC
            stream, size = get_chunk_data_stream(chunk, validate_crc=True)
            buffer = stream.read(size)
        elif chunk.uncompressed_crc and zlib.crc32(chunk.data) != chunk.uncompressed_crc:
            raise CRCValidationError(chunk.uncompressed_crc, zlib.crc32(chunk.data), chunk)
        else:   # a view of the memory map
            buffer = chunk.data
    except CRCValidationError as exc:
        raise BagError(f'{where}: CRC mismatch (stored 0x{exc.expected:08x}, computed '
                       f'0x{exc.actual:08x}): the chunk is corrupted') from None
    except Exception as exc:   # zstandard's and lz4's errors, an unknown compression
        raise BagError(f'{where}: cannot decompress ({exc})'.splitlines()[0]) from None
    if len(buffer) != chunk.uncompressed_size:
        raise BagError(f'{where}: {len(buffer)} bytes of records != recorded '
                       f'{chunk.uncompressed_size}')
    return buffer


def gather(buffer, offsets, dtype):
    """Return the little-endian ``dtype`` value at each byte offset (any alignment, shape)."""
    dtype, offsets = np.dtype(dtype), np.asarray(offsets)
    u8 = np.frombuffer(buffer, dtype=np.uint8)
    if not offsets.size:
        return np.zeros(offsets.shape, dtype)
    # One (unaligned) item at every byte offset: one read per value, not one per byte.
    return np.ndarray((len(u8) - dtype.itemsize + 1,), dtype, u8, strides=(1,))[offsets]


def chunk_positions(data, where, schemas, channels):
    """(record offsets, channel ids, record lengths) of the message records in ``data``.

    ``data`` holds a chunk's records. They are walked by their headers; schema and channel
    records are parsed by mcap and added to ``schemas``/``channels``.
    """
    offsets, at, size, head = [], 0, len(data), _RECORD_HEAD.unpack_from
    note, message = offsets.append, int(Opcode.MESSAGE)   # the loop runs once per message
    try:
        while at < size:
            opcode, length = head(data, at)
            end = at + 9 + length
            if opcode == message:
                note(at)
            elif opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                record = next(StreamReader(FileView(data, at, end), skip_magic=True).records)
                (channels if opcode == Opcode.CHANNEL else schemas)[record.id] = record
            at = end
        if at > size:
            raise BagError(f'{where}: the last record runs past the end of the chunk')
    except CORRUPTION as exc:
        raise BagError(f'{where}: malformed record in the chunk ({type(exc).__name__})'
                       ) from None
    offsets = np.array(offsets, dtype=np.int64)
    lengths, cids = (gather(data, offsets + at, dtype).astype(np.int64)
                     for at, dtype in ((1, '<u8'), (9, '<u2')))
    if np.any(lengths < 22):
        raise BagError(f'{where}: a message record shorter than a message header')
    for cid in np.unique(cids).tolist():
        if cid not in channels:
            raise BagError(f'{where}: message refers to unknown channel {cid}')
    return offsets, cids, lengths


def walk(buf, name, end, schemas, channels, check_crc=False, on_bad_chunk=None):
    """Yield (offset, record, Located or None) of the data section: the one pass of a file.

    Every reader, the validator and repair share it. Records are mcap's parse, to DataEnd or
    ``end``; chunks are not broken up, message indexes and records of unknown opcodes are
    skipped. A Chunk record or a Message record outside chunks comes with its Located;
    schemas and channels found anywhere are added to ``schemas``/``channels``. A record cut
    off by ``end`` (a truncated file) ends the pass with ``(its offset, None, None)``. A chunk
    that fails its checks raises BagError, or is passed to ``on_bad_chunk`` (the BagError) and
    yielded with a None Located (or not at all if mcap cannot parse the record). A record's
    header is trusted for its length alone, and no field of a record is read past its end.
    ``check_crc`` verifies the data section CRC at DataEnd.
    """
    if buf[:len(MAGIC)] != MAGIC:
        raise BagError(f'{name}: not an MCAP file (bad magic)')
    head, at, number = _RECORD_HEAD.unpack_from, len(MAGIC), 0
    while True:
        if at + _RECORD_HEAD.size > end:   # cut off by the end (or the end, without DataEnd)
            yield at, None, None
            return
        opcode, length = head(buf, at)
        stop = at + _RECORD_HEAD.size + length
        if stop > end:
            yield at, None, None
            return
        if opcode == Opcode.MESSAGE_INDEX or opcode not in _OPCODES:
            at = stop
            continue
        if opcode == Opcode.CHUNK:
            where, number = f'{name}: chunk {number} at byte offset {at}', number + 1
        try:
            record = _parse(buf, at, stop)
        except CORRUPTION as exc:
            if opcode != Opcode.CHUNK or on_bad_chunk is None:
                raise BagError(f'{name}: malformed record at byte offset {at} '
                               f'({type(exc).__name__})') from None
            # Its length is sound (it ends within the file): the pass goes on after it.
            on_bad_chunk(BagError(f'{where}: malformed chunk record ({type(exc).__name__})'))
            at = stop
            continue
        located = None
        if isinstance(record, Chunk):
            try:
                located = Located(open_chunk(record, where), where, schemas, channels,
                                  (record.message_start_time, record.message_end_time))
            except BagError as exc:
                if on_bad_chunk is None:
                    raise
                on_bad_chunk(exc)
        elif isinstance(record, Message):   # outside any chunk (an unchunked file)
            located = Located(buf[at:at + 31 + len(record.data)],
                              f'{name}: message at byte offset {at}', schemas, channels,
                              (record.log_time, record.log_time))
        elif isinstance(record, (Channel, Schema)):
            (channels if isinstance(record, Channel) else schemas)[record.id] = record
        elif isinstance(record, DataEnd) and check_crc and record.data_section_crc:
            # The CRC covers every byte before the DataEnd record, the magic included.
            computed = zlib.crc32(buf[:at])
            if computed != record.data_section_crc:
                raise BagError(f'{name}: data section CRC mismatch (stored '
                               f'0x{record.data_section_crc:08x}, computed '
                               f'0x{computed:08x})')
        yield at, record, located
        if isinstance(record, DataEnd):
            return
        at = stop
