"""Low-level MCAP parsing: one sequential pass over the records, chunk CRC checks, summary.

Written for speed on many small messages: records inside a chunk are walked with
``struct.unpack_from`` on the decompressed bytes and a message is only sliced out when its
channel was asked for. The fastest path (:func:`iter_record_blocks`, :func:`indexed_positions`)
reads the file in large blocks and finds the messages of a chunk from its message index
records, checked against the chunk, without visiting each record in Python.
"""

from dataclasses import dataclass, field
import os
import struct
import zlib

import numpy as np

from ._format import BagError

MAGIC = b'\x89MCAP0\r\n'

OP_HEADER = 0x01
OP_FOOTER = 0x02
OP_SCHEMA = 0x03
OP_CHANNEL = 0x04
OP_MESSAGE = 0x05
OP_CHUNK = 0x06
OP_MESSAGE_INDEX = 0x07
OP_CHUNK_INDEX = 0x08
OP_ATTACHMENT = 0x09
OP_ATTACHMENT_INDEX = 0x0A
OP_STATISTICS = 0x0B
OP_METADATA = 0x0C
OP_METADATA_INDEX = 0x0D
OP_SUMMARY_OFFSET = 0x0E
OP_DATA_END = 0x0F

_OP_LEN = struct.Struct('<BQ')
_U16 = struct.Struct('<H')
_U32 = struct.Struct('<I')
_U64 = struct.Struct('<Q')
_MSG_HEAD = struct.Struct('<HIQQ')
_RECORD_CID = struct.Struct('<BQH')   # opcode, length, first field of a message
_CHUNK_HEAD = struct.Struct('<QQQI')
_STATS_HEAD = struct.Struct('<QHIIIIQQI')
_FOOTER = struct.Struct('<BQQQI')
FOOTER_SIZE = _FOOTER.size + len(MAGIC)  # 37


@dataclass
class Schema:
    """An MCAP schema record."""

    sid: int
    name: str
    encoding: str
    data: bytes


@dataclass
class Channel:
    """An MCAP channel record."""

    cid: int
    schema_id: int
    topic: str
    message_encoding: str
    metadata: dict


@dataclass
class ChunkInfo:
    """What one chunk record holds, as found while scanning."""

    index: int
    offset: int
    length: int
    start_time: int
    end_time: int
    crc: int
    counts: dict = field(default_factory=dict)


@dataclass
class Summary:
    """The summary section of a finished MCAP file."""

    summary_start: int
    summary_crc: int
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    statistics: dict = None
    chunk_indexes: list = field(default_factory=list)
    metadata_indexes: list = field(default_factory=list)
    crc_ok: bool = True


# ---------------------------------------------------------------------------------------------
# Record body parsers
# ---------------------------------------------------------------------------------------------

def _string(buf, pos):
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    return bytes(buf[pos:pos + n]).decode(), pos + n


def _string_map(buf, pos):
    (n,) = _U32.unpack_from(buf, pos)
    pos += 4
    end = pos + n
    out = {}
    while pos < end:
        key, pos = _string(buf, pos)
        value, pos = _string(buf, pos)
        out[key] = value
    return out, end


def parse_header(body):
    """Return (profile, library) of a header record."""
    profile, pos = _string(body, 0)
    library, _ = _string(body, pos)
    return profile, library


def parse_schema(body, start=0):
    """Return a Schema from a schema record body."""
    (sid,) = _U16.unpack_from(body, start)
    name, pos = _string(body, start + 2)
    encoding, pos = _string(body, pos)
    (n,) = _U32.unpack_from(body, pos)
    return Schema(sid, name, encoding, bytes(body[pos + 4:pos + 4 + n]))


def parse_channel(body, start=0):
    """Return a Channel from a channel record body."""
    cid, sid = struct.unpack_from('<HH', body, start)
    topic, pos = _string(body, start + 4)
    encoding, pos = _string(body, pos)
    metadata, _ = _string_map(body, pos)
    return Channel(cid, sid, topic, encoding, metadata)


def parse_metadata(body):
    """Return (name, mapping) of a metadata record."""
    name, pos = _string(body, 0)
    mapping, _ = _string_map(body, pos)
    return name, mapping


def parse_statistics(body):
    """Return the statistics record as a dict."""
    (msgs, schemas, channels, attachments, metadata, chunks, start, end,
     n) = _STATS_HEAD.unpack_from(body, 0)
    pos = _STATS_HEAD.size
    counts = {}
    for cid, count in struct.iter_unpack('<HQ', bytes(body[pos:pos + n])):
        counts[cid] = count
    return {'message_count': msgs, 'schema_count': schemas, 'channel_count': channels,
            'attachment_count': attachments, 'metadata_count': metadata,
            'chunk_count': chunks, 'message_start_time': start, 'message_end_time': end,
            'channel_message_counts': counts}


def parse_chunk_index(body):
    """Return the chunk index record as a dict."""
    start, end, offset, length, n = struct.unpack_from('<QQQQI', body, 0)
    pos = 36 + n
    (index_length,) = _U64.unpack_from(body, pos)
    compression, pos = _string(body, pos + 8)
    csize, usize = struct.unpack_from('<QQ', body, pos)
    return {'start_time': start, 'end_time': end, 'offset': offset, 'length': length,
            'message_index_length': index_length, 'compression': compression,
            'compressed_size': csize, 'uncompressed_size': usize}


def parse_metadata_index(body):
    """Return (offset, length, name) of a metadata index record."""
    offset, length = struct.unpack_from('<QQ', body, 0)
    name, _ = _string(body, 16)
    return offset, length, name


# ---------------------------------------------------------------------------------------------
# Chunks
# ---------------------------------------------------------------------------------------------

def _decompress(compression, data, size):
    if compression == '':
        return data
    if compression == 'zstd':
        import zstandard
        return zstandard.ZstdDecompressor().decompress(data, max_output_size=size)
    if compression == 'lz4':
        import lz4.frame
        return lz4.frame.decompress(data)
    raise BagError(f'unsupported chunk compression {compression!r}')


def chunk_records(body, where, check_crc=True, as_view=False):
    """Return (header fields, decompressed records) of a chunk body; verify its CRC.

    ``where`` names the chunk in error messages, e.g. ``chunk 3 at byte offset 1234 of x``.
    ``as_view`` returns the records of an uncompressed chunk as a memoryview of ``body``
    instead of a copy.
    """
    try:
        start, end, usize, crc = _CHUNK_HEAD.unpack_from(body, 0)
        compression, pos = _string(body, _CHUNK_HEAD.size)
        (csize,) = _U64.unpack_from(body, pos)
    except (struct.error, UnicodeDecodeError):
        raise BagError(f'{where}: malformed chunk header') from None
    pos += 8
    if pos + csize > len(body):
        raise BagError(f'{where}: chunk data runs past the end of the chunk record')
    if as_view and compression == '':
        data = memoryview(body)[pos:pos + csize]
    else:
        data = _decompress(compression, body[pos:pos + csize], usize)
    if len(data) != usize:
        raise BagError(f'{where}: decompressed size {len(data)} != recorded {usize}')
    if check_crc and crc:
        actual = zlib.crc32(data)
        if actual != crc:
            raise BagError(f'{where}: CRC mismatch (stored 0x{crc:08x}, computed '
                           f'0x{actual:08x}): the chunk is corrupted')
    return (start, end, crc), data


def walk_chunk(data, where, schemas, channels, wanted, out, counts=None):
    """Append (channel_id, log_time, publish_time, sequence, data) of wanted messages to out.

    Schema and channel records found in the chunk are added to ``schemas``/``channels``;
    ``wanted`` is a set of channel ids or None for all. ``counts`` (optional) is incremented
    per channel id for every message, wanted or not.
    """
    pos = 0
    n = len(data)
    unpack_oplen = _OP_LEN.unpack_from
    unpack_msg = _MSG_HEAD.unpack_from
    append = out.append
    while pos < n:
        try:
            op, length = unpack_oplen(data, pos)
        except struct.error:
            raise BagError(f'{where}: record header cut off at chunk offset {pos}') from None
        body = pos + 9
        end = body + length
        if end > n:
            raise BagError(f'{where}: record at chunk offset {pos} runs past the chunk end')
        if op == OP_MESSAGE:
            if length < 22:
                raise BagError(f'{where}: message record at chunk offset {pos} too short')
            cid, seq, log_time, pub_time = unpack_msg(data, body)
            if counts is not None:
                counts[cid] = counts.get(cid, 0) + 1
            if wanted is None or cid in wanted:
                if cid not in channels:
                    raise BagError(f'{where}: message refers to unknown channel {cid}')
                append((cid, log_time, pub_time, seq, data[body + 22:end]))
        elif op == OP_CHANNEL:
            chan = parse_channel(data, body)
            channels[chan.cid] = chan
        elif op == OP_SCHEMA:
            schema = parse_schema(data, body)
            schemas[schema.sid] = schema
        pos = end


def walk_positions(data, where, schemas, channels, start=0, stop=None):
    """(record offsets, channel ids) of every message record in ``data[start:stop]``.

    Two lists, in file order. Like :func:`walk_chunk` it adds the schema and channel
    records it finds and raises BagError on a record that does not fit, but slices out no
    payload: the caller decodes a whole batch of messages with array operations.
    """
    pos = start
    stop = len(data) if stop is None else stop
    unpack_head = _RECORD_CID.unpack_from
    offsets = []
    cids = []
    while pos < stop:
        if pos + 11 <= stop:
            op, length, cid = unpack_head(data, pos)
        else:
            # Under 11 bytes left: only a record with a body of 0 to 1 bytes fits.
            try:
                op, length = _OP_LEN.unpack_from(data, pos)
            except struct.error:
                raise BagError(f'{where}: record header cut off at chunk offset {pos}') from None
            cid = None
        end = pos + 9 + length
        if end > stop:
            raise BagError(f'{where}: record at chunk offset {pos} runs past the chunk end')
        if op == OP_MESSAGE:
            if length < 22:
                raise BagError(f'{where}: message record at chunk offset {pos} too short')
            if cid not in channels:
                raise BagError(f'{where}: message refers to unknown channel {cid}')
            offsets.append(pos)
            cids.append(cid)
        elif op == OP_CHANNEL:
            chan = parse_channel(data, pos + 9)
            channels[chan.cid] = chan
        elif op == OP_SCHEMA:
            schema = parse_schema(data, pos + 9)
            schemas[schema.sid] = schema
        pos = end
    return offsets, cids


def parse_message_index(body):
    """(channel id, record offsets as int64) of a message index record; None if malformed."""
    if len(body) < 6:
        return None
    cid, size = struct.unpack_from('<HI', body, 0)
    if size % 16 or 6 + size > len(body):
        return None
    pairs = np.frombuffer(body, dtype='<u8', count=size // 8, offset=6).reshape(-1, 2)
    return cid, pairs[:, 1].astype(np.int64)


def _gather(u8, offsets, dtype):
    """Return the little-endian ``dtype`` value at each byte offset (any alignment)."""
    dtype = np.dtype(dtype)
    return u8[offsets[:, None] + np.arange(dtype.itemsize)].view(dtype).ravel()


def indexed_positions(data, where, schemas, channels, indexes):
    """(record offsets, channel ids, record lengths) of every message record of a chunk.

    The message index records written after a chunk list where each message record is;
    reading them replaces a record-by-record walk. They are not covered by the chunk CRC, so
    they are checked against the chunk: each indexed offset must hold a message record of its
    channel, the records must not overlap, and what lies between them (schema and channel
    records) is walked and must hold no message. Returns None when the indexes are missing or
    do not account for every message (the caller walks the chunk instead).
    """
    parsed = [parse_message_index(body) for body in indexes]
    if not parsed or any(p is None for p in parsed):
        return None
    offsets = np.concatenate([p[1] for p in parsed])
    cids = np.concatenate([np.full(len(p[1]), p[0], dtype=np.int64) for p in parsed])
    order = np.argsort(offsets, kind='stable')
    offsets, cids = offsets[order], cids[order]
    size = len(data)
    if len(offsets) and (offsets[0] < 0 or offsets[-1] + 31 > size):
        return None
    u8 = np.frombuffer(data, dtype=np.uint8)
    lengths = _gather(u8, offsets + 1, '<u8').astype(np.int64)
    ends = offsets + 9 + lengths
    if (np.any(u8[offsets] != OP_MESSAGE) or np.any(lengths < 22) or np.any(ends > size)
            or np.any(_gather(u8, offsets + 9, '<u2') != cids)
            or np.any(ends[:-1] > offsets[1:])):
        return None
    gap_starts = np.concatenate([[0], ends])
    gap_stops = np.concatenate([offsets, [size]])
    for start, stop in zip(gap_starts[gap_starts < gap_stops].tolist(),
                           gap_stops[gap_starts < gap_stops].tolist()):
        if walk_positions(data, where, schemas, channels, start, stop)[0]:
            return None
    for cid in np.unique(cids).tolist():
        if cid not in channels:
            raise BagError(f'{where}: message refers to unknown channel {cid}')
    return offsets, cids, lengths


def record_lengths(buffer, record_offsets):
    """Return the body length of the record at each of ``record_offsets`` (int64)."""
    offsets = np.asarray(record_offsets, dtype=np.int64)
    return _gather(np.frombuffer(buffer, dtype=np.uint8), offsets + 1, '<u8').astype(np.int64)


def payload_spans(record_offsets, record_lengths):
    """(start, end) byte offsets of the CDR payloads of message records, as int64 arrays.

    A payload follows the 9-byte record header and the 22-byte message header (channel,
    sequence, log and publish time).
    """
    return record_offsets + 31, record_offsets + 9 + record_lengths


# ---------------------------------------------------------------------------------------------
# Files
# ---------------------------------------------------------------------------------------------

def read_footer(f, size, name):
    """Return (summary_start, summary_offset_start, summary_crc) or None if there is none."""
    if size < len(MAGIC) * 2 + FOOTER_SIZE:
        return None
    f.seek(size - FOOTER_SIZE)
    tail = f.read(FOOTER_SIZE)
    if tail[-8:] != MAGIC:
        return None
    op, length, summary_start, summary_offset_start, crc = _FOOTER.unpack_from(tail, 0)
    if op != OP_FOOTER or length != 20:
        return None
    if summary_start and not 8 <= summary_start <= size - FOOTER_SIZE:
        raise BagError(f'{name}: footer points to a summary outside the file')
    return summary_start, summary_offset_start, crc


def read_summary(f, size, name, footer):
    """Read the summary section a footer points to."""
    summary_start, summary_offset_start, crc = footer
    summary = Summary(summary_start, crc)
    if not summary_start:
        return summary
    footer_pos = size - FOOTER_SIZE
    f.seek(summary_start)
    data = f.read(footer_pos - summary_start)
    if crc:
        tail = _FOOTER.pack(OP_FOOTER, 20, summary_start, summary_offset_start, crc)[:-4]
        actual = zlib.crc32(tail, zlib.crc32(data))
        summary.crc_ok = actual == crc
    pos = 0
    while pos < len(data):
        try:
            op, length = _OP_LEN.unpack_from(data, pos)
        except struct.error:
            raise BagError(f'{name}: summary section cut off at byte offset '
                           f'{summary_start + pos}') from None
        body = memoryview(data)[pos + 9:pos + 9 + length]
        if len(body) != length:
            raise BagError(f'{name}: summary record at byte offset {summary_start + pos} '
                           'runs past the footer')
        if op == OP_SCHEMA:
            schema = parse_schema(body)
            summary.schemas[schema.sid] = schema
        elif op == OP_CHANNEL:
            chan = parse_channel(body)
            summary.channels[chan.cid] = chan
        elif op == OP_STATISTICS:
            summary.statistics = parse_statistics(body)
        elif op == OP_CHUNK_INDEX:
            summary.chunk_indexes.append(parse_chunk_index(body))
        elif op == OP_METADATA_INDEX:
            summary.metadata_indexes.append(parse_metadata_index(body))
        pos += 9 + length
    return summary


def read_record_at(f, offset, expect_op, name):
    """Return the body of the record at a byte offset, checking its opcode."""
    f.seek(offset)
    head = f.read(9)
    if len(head) != 9:
        raise BagError(f'{name}: no record at byte offset {offset}')
    op, length = _OP_LEN.unpack(head)
    if op != expect_op:
        raise BagError(f'{name}: record at byte offset {offset} has opcode 0x{op:02x}, '
                       f'expected 0x{expect_op:02x}')
    if offset + 9 + length > file_size(f):
        raise BagError(f'{name}: record at byte offset {offset} is cut off')
    body = f.read(length)
    if len(body) != length:
        raise BagError(f'{name}: record at byte offset {offset} is cut off')
    return body


def iter_data_records(f, name, end_offset=None):
    """Yield (op, offset, body) of top-level records after the magic, in file order.

    Stops at the DataEnd record, at ``end_offset`` or at the end of the file. A record cut off
    by the end of the file stops the iteration with ``('truncated', offset, None)``.
    """
    size = file_size(f)
    f.seek(0)
    if f.read(8) != MAGIC:
        raise BagError(f'{name}: not an MCAP file (bad magic)')
    offset = 8
    read = f.read
    while end_offset is None or offset < end_offset:
        head = read(9)
        if not head:
            yield 'truncated', offset, None
            return
        if len(head) < 9:
            yield 'truncated', offset, None
            return
        op, length = _OP_LEN.unpack(head)
        if offset + 9 + length > size:
            # Cut off, or a corrupted length: either way nothing after it can be located,
            # and reading the claimed length could ask for exabytes.
            yield 'truncated', offset, None
            return
        body = read(length)
        if len(body) != length:
            yield 'truncated', offset, None
            return
        yield op, offset, body
        if op in (OP_DATA_END, OP_FOOTER):
            return
        offset += 9 + length


def iter_record_blocks(f, name, end_offset=None, block_bytes=64 * 1024 * 1024):
    """Yield (block, [(op, offset, body_start, body_end)]) over the top-level records.

    The records of :func:`iter_data_records`, read about ``block_bytes`` at a time: each block
    is one bytes object and a record's body is ``block[body_start:body_end]``, so chunk data
    needs no copy of its own. A block ends before a chunk record, not between a chunk and the
    message index records after it (unless that chunk is the block's first record). A record
    cut off by the end of the file ends the last list with ``('truncated', offset, 0, 0)``.
    """
    f.seek(0)
    if f.read(8) != MAGIC:
        raise BagError(f'{name}: not an MCAP file (bad magic)')
    size = file_size(f)
    limit = size if end_offset is None else end_offset
    offset = 8
    while offset < limit:
        f.seek(offset)
        block = f.read(min(block_bytes, limit - offset))
        records, pos, done = _complete_records(block, offset)
        if not records:
            # The record at ``offset`` is larger than a block, or cut off: read it alone.
            f.seek(offset)
            block = f.read(9)
            op, length = _OP_LEN.unpack(block) if len(block) == 9 else (None, 0)
            if op is None or offset + 9 + length > size:   # never read past the file
                yield b'', [('truncated', offset, 0, 0)]
                return
            block += f.read(length)
            records, pos, done = [(op, offset, 9, len(block))], len(block), \
                op in (OP_DATA_END, OP_FOOTER)
        elif not done and offset + len(block) < limit:
            chunks = [i for i, record in enumerate(records) if record[0] == OP_CHUNK]
            if chunks and chunks[-1] > 0:
                pos = records[chunks[-1]][1] - offset
                del records[chunks[-1]:]
        elif not done and pos < len(block):
            records.append(('truncated', offset + pos, 0, 0))
            done = True
        yield block, records
        if done:
            return
        offset += pos


def _complete_records(block, offset):
    """Return ([(op, offset, body_start, body_end)], bytes spanned, data section ended).

    Only the records that lie whole in ``block`` are listed.
    """
    records = []
    pos = 0
    unpack = _OP_LEN.unpack_from
    while pos + 9 <= len(block):
        op, length = unpack(block, pos)
        end = pos + 9 + length
        if end > len(block):
            break
        records.append((op, offset + pos, pos + 9, end))
        pos = end
        if op in (OP_DATA_END, OP_FOOTER):
            return records, pos, True
    return records, pos, False


def file_size(f):
    """Return the size of an open file."""
    return os.fstat(f.fileno()).st_size
