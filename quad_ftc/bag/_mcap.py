"""Low-level MCAP parsing: one sequential pass over the records, chunk CRC checks, summary.

Written for speed on many small messages: records inside a chunk are walked with
``struct.unpack_from`` on the decompressed bytes and a message is only sliced out when its
channel was asked for.
"""

from dataclasses import dataclass, field
import os
import struct
import zlib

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


def chunk_records(body, where, check_crc=True):
    """Return (header fields, decompressed records) of a chunk body; verify its CRC.

    ``where`` names the chunk in error messages, e.g. ``chunk 3 at byte offset 1234 of x``.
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
    body = f.read(length)
    if len(body) != length:
        raise BagError(f'{name}: record at byte offset {offset} is cut off')
    return body


def iter_data_records(f, name, end_offset=None):
    """Yield (op, offset, body) of top-level records after the magic, in file order.

    Stops at the DataEnd record, at ``end_offset`` or at the end of the file. A record cut off
    by the end of the file stops the iteration with ``('truncated', offset, None)``.
    """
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
        body = read(length)
        if len(body) != length:
            yield 'truncated', offset, None
            return
        yield op, offset, body
        if op in (OP_DATA_END, OP_FOOTER):
            return
        offset += 9 + length


def file_size(f):
    """Return the size of an open file."""
    return os.fstat(f.fileno()).st_size
