"""rosbag2 (Jazzy, v9) MCAP bags without rclpy: write, read, validate and repair.

A bag is a directory ``NAME/`` holding ``NAME_0.mcap`` and ``metadata.yaml``, laid out as
rosbag2's MCAP storage plugin lays it out, so ``ros2 bag info``/``ros2 bag play`` and Foxglove
accept it. Messages are serialized with rosbags' Jazzy typestore, so the same messages give
the same bytes. The MCAP file is written with the ``mcap`` library (chunk, data and summary
CRCs); every finished chunk goes to the operating system at once, so a writer killed with
SIGKILL leaves every completed chunk readable and :func:`repair_bag` can recover them.
"""

from dataclasses import dataclass, field
import functools
import numbers
import os
from pathlib import Path
import shutil
import struct
import warnings
import zlib

from mcap import __version__ as _MCAP_VERSION
import numpy as np

from . import _mcap as m
from ._format import (
    bag_metadata, BagError, dump_qos_profiles, dump_yaml, load_yaml, metadata_yaml_text,
    normalize_msgtype, parse_qos_profiles, QosSpec, TopicSpec,
)

try:
    from quad_ftc import __version__ as _VERSION
except ImportError:  # pragma: no cover - the package is always importable in practice
    _VERSION = '0'

#: Chunk size rosbag2's MCAP storage uses by default (mcap::DefaultChunkSize, 768 KiB).
DEFAULT_CHUNK_SIZE = 768 * 1024
LIBRARY = f'quad_ftc {_VERSION} (mcap-python {_MCAP_VERSION})'
ROSBAG2_RECORD = 'rosbag2'
#: MCAP metadata record that keeps custom_data written before a crash recoverable.
CUSTOM_DATA_RECORD = 'quad_ftc_custom_data'
METADATA_FILE = 'metadata.yaml'
_U64_MAX = 2**64 - 1
#: Bytes of chunk records :meth:`BagReader.message_batches` gathers into one buffer.
BATCH_BYTES = 64 * 1024 * 1024
# Chunk compression names -> mcap.writer.CompressionType member names. The writer module is
# imported by BagWriter alone: a reader does not need it and it costs start-up time.
_COMPRESSION = {'': 'NONE', 'zstd': 'ZSTD', 'lz4': 'LZ4'}


@functools.lru_cache(maxsize=1)
def jazzy_typestore():
    """Return the shared rosbags typestore for ROS 2 Jazzy (message classes: ``.types``)."""
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


def _type_info(typestore, msgtype, topic):
    """Return (message definition text, RIHS01 hash) of a type the typestore knows."""
    if msgtype not in typestore.fielddefs:
        raise BagError(f'topic {topic}: unknown message type {msgtype!r} (not in the rosbags '
                       'ROS 2 Jazzy typestore)')
    msgdef, _ = typestore.generate_msgdef(msgtype, ros_version=2)
    return msgdef, typestore.hash_rihs01(msgtype)


class _Sink:
    """An unbuffered file: each write of the mcap writer reaches the OS before it returns."""

    def __init__(self, path):
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0

    def write(self, data):
        view = memoryview(data).cast('B')
        total = len(view)
        while view:
            view = view[os.write(self._fd, view):]
        self._pos += total
        return total

    def tell(self):
        return self._pos

    def flush(self):
        pass

    def close(self):
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None


class _Topic:
    __slots__ = ('name', 'msgtype', 'profiles', 'type_hash', 'msgdef', 'encoding', 'cid',
                 'seq', 'count', 'qos')

    def __init__(self, name, msgtype, profiles, type_hash, msgdef, encoding='ros2msg'):
        self.name = name
        self.msgtype = msgtype
        self.profiles = profiles
        self.type_hash = type_hash
        self.msgdef = msgdef
        self.encoding = encoding
        self.cid = 0
        self.seq = 0
        self.count = 0
        self.qos = QosSpec.from_profiles(profiles)


def _check_time(value, what):
    """Return value as an int of nanoseconds, or raise BagError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise BagError(f'{what} {value!r}: expected an integer number of nanoseconds')
    value = int(value)
    if not 0 <= value <= _U64_MAX:
        raise BagError(f'{what} {value}: out of range (0 .. 2**64-1 ns)')
    return value


def _coerce_spec(spec):
    if isinstance(spec, TopicSpec):
        return spec
    if isinstance(spec, (tuple, list)) and 2 <= len(spec) <= 3:
        return TopicSpec(*spec)
    raise BagError(f'topic {spec!r}: expected TopicSpec(name, msgtype, qos)')


class BagWriter:
    """Write a rosbag2 v9 MCAP bag directory; use as a context manager.

    Args:
        path: Bag directory to create (must not exist; parents are created).
        topics: Iterable of :class:`TopicSpec` (or ``(name, msgtype[, qos])`` tuples).
        metadata: Optional mapping of custom_data (str -> str) to store.
        chunk_size: Bytes of records per chunk; a chunk is written to disk when full.
        compression: Chunk compression: ``''`` (rosbag2's default), ``'zstd'`` or ``'lz4'``.
        typestore: rosbags typestore for serializing (default: ROS 2 Jazzy).
    """

    def __init__(self, path, topics, metadata=None, chunk_size=DEFAULT_CHUNK_SIZE, *,
                 compression='', typestore=None, _raw_topics=None, _file_name=None):
        """Create the directory, start the MCAP file and register every topic."""
        from mcap.writer import CompressionType, Writer as _McapWriter
        self.path = Path(path)
        if self.path.exists() or self.path.is_symlink():
            raise BagError(f'{self.path}: already exists; a bag is written to a new directory')
        if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1:
            raise BagError(f'chunk_size {chunk_size!r}: expected a positive number of bytes')
        if compression not in _COMPRESSION:
            raise BagError(f'compression {compression!r}: expected "", "zstd" or "lz4"')
        self._ts = typestore or jazzy_typestore()
        self._topics = {}
        if _raw_topics is not None:
            for topic in _raw_topics:
                self._topics[topic.name] = topic
        else:
            if isinstance(topics, TopicSpec):
                topics = [topics]
            for spec in map(_coerce_spec, topics):
                self._add_topic_spec(spec)
        custom = dict(metadata or {})
        for key, value in custom.items():
            _check_custom(key, value)

        self.file_name = _file_name or f'{self.path.name}_0.mcap'
        self.mcap_path = self.path / self.file_name
        self._chunk_size = chunk_size
        self._custom = {}
        self._start = None
        self._end = None
        self._pending_bytes = 0
        self._pending_msgs = 0
        self._flushed_msgs = 0
        self._closed = False

        self.path.mkdir(parents=True)
        self._sink = _Sink(self.mcap_path)
        self._mcap = _McapWriter(self._sink, chunk_size=2**62,
                                 compression=CompressionType[_COMPRESSION[compression]],
                                 enable_crcs=True, enable_data_crcs=True)
        self._mcap.start(profile='ros2', library=LIBRARY)
        schema_ids = {}
        for topic in self._topics.values():
            if topic.msgtype not in schema_ids:
                data = topic.msgdef.encode()
                schema_ids[topic.msgtype] = self._mcap.register_schema(
                    topic.msgtype, topic.encoding, data)
                self._pending_bytes += 21 + len(topic.msgtype) + len(data)
            qos_text = dump_qos_profiles(topic.profiles)
            topic.cid = self._mcap.register_channel(
                topic.name, 'cdr', schema_ids[topic.msgtype],
                {'offered_qos_profiles': qos_text, 'topic_type_hash': topic.type_hash})
            self._pending_bytes += 80 + len(topic.name) + len(qos_text)
        for key, value in custom.items():
            self.set_custom_data(key, value)

    def _add_topic_spec(self, spec):
        name = spec.name
        if not isinstance(name, str) or not name.startswith('/') or name.endswith('/') \
                and name != '/':
            raise BagError(f'topic name {name!r}: expected an absolute name like /odom')
        if name in self._topics:
            raise BagError(f'topic {name}: declared twice')
        msgtype = normalize_msgtype(spec.msgtype)
        qos = QosSpec.coerce(spec.qos)
        msgdef, type_hash = _type_info(self._ts, msgtype, name)
        self._topics[name] = _Topic(name, msgtype, [qos.profile()], type_hash, msgdef)

    # -- writing --------------------------------------------------------------------------

    def _topic(self, topic):
        try:
            return self._topics[topic]
        except KeyError:
            known = ', '.join(self._topics) or 'none'
            raise BagError(f'unknown topic {topic!r}: not declared in topics= (declared: '
                           f'{known})') from None

    def write(self, topic, timestamp_ns, msg, publish_time_ns=None):
        """Serialize a rosbags message and write it with log time ``timestamp_ns``."""
        entry = self._topic(topic)
        msgtype = entry.msgtype
        if getattr(msg, '__msgtype__', None) != msgtype:
            got = getattr(msg, '__msgtype__', type(msg).__name__)
            raise BagError(f'topic {topic}: message is {got}, expected {msgtype}')
        try:
            data = self._ts.serialize_cdr(msg, msgtype)
        except Exception as exc:  # rosbags raises several types for malformed fields
            raise BagError(f'topic {topic}: cannot serialize {msgtype}: {exc}'
                           .splitlines()[0]) from None
        self._append(entry, timestamp_ns, data, publish_time_ns, None)

    def write_raw(self, topic, timestamp_ns, data, publish_time_ns=None):
        """Write already CDR-serialized bytes with log time ``timestamp_ns``."""
        entry = self._topic(topic)
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise BagError(f'topic {topic}: raw data must be bytes, got {type(data).__name__}')
        self._append(entry, timestamp_ns, data, publish_time_ns, None)

    def _append(self, entry, log_time, data, pub_time, sequence):
        if self._closed:
            raise BagError(f'{self.path}: bag already closed')
        if log_time.__class__ is not int or not 0 <= log_time <= _U64_MAX:
            log_time = _check_time(log_time, 'timestamp_ns')
        if pub_time is None:
            pub_time = log_time
        elif pub_time.__class__ is not int or not 0 <= pub_time <= _U64_MAX:
            pub_time = _check_time(pub_time, 'publish_time_ns')
        if sequence is None:
            entry.seq = sequence = (entry.seq + 1) & 0xFFFFFFFF
        self._mcap.add_message(entry.cid, log_time, data, pub_time, sequence)
        entry.count += 1
        if self._start is None:
            self._start = self._end = log_time
        elif log_time < self._start:
            self._start = log_time
        elif log_time > self._end:
            self._end = log_time
        self._pending_msgs += 1
        self._pending_bytes += 31 + len(data)
        if self._pending_bytes >= self._chunk_size:
            self.flush()

    def flush(self):
        """Finish the current chunk and hand it to the OS (it survives a killed process)."""
        if self._closed or not self._pending_msgs:
            return
        self._mcap.flush()
        self._flushed_msgs += self._pending_msgs
        self._pending_msgs = 0
        self._pending_bytes = 0

    def set_custom_data(self, key, value):
        """Set a custom_data entry (str -> str) of metadata.yaml and the rosbag2 record.

        The entry is also written at once as a small MCAP metadata record, so a bag whose
        writer was killed still carries it after :func:`repair_bag`.
        """
        if self._closed:
            raise BagError(f'{self.path}: bag already closed')
        _check_custom(key, value)
        self._custom[key] = value
        self._mcap.add_metadata(CUSTOM_DATA_RECORD, {key: value})

    # -- state ----------------------------------------------------------------------------

    @property
    def message_count(self):
        """Number of messages written so far."""
        return sum(t.count for t in self._topics.values())

    @property
    def flushed_message_count(self):
        """Number of messages in chunks already on disk (what a SIGKILL would leave)."""
        return self._flushed_msgs

    @property
    def counts(self):
        """Messages written per topic."""
        return {name: t.count for name, t in self._topics.items()}

    def close(self):
        """Write the rosbag2 record, the summary and metadata.yaml; idempotent."""
        if self._closed:
            return
        topics = [(t.name, t.msgtype, t.profiles, t.type_hash) for t in self._topics.values()]
        info = bag_metadata(self.file_name, topics, self.counts, self._start or 0,
                            self._end or 0, self._custom)
        try:
            self._mcap.add_metadata(ROSBAG2_RECORD, {'serialized_metadata': dump_yaml(info),
                                                     'ROS_DISTRO': 'jazzy'})
            self._mcap.finish()
        finally:
            self._closed = True
            self._sink.close()
        tmp = self.path / (METADATA_FILE + '.tmp')
        tmp.write_text(metadata_yaml_text(info), encoding='utf-8')
        os.replace(tmp, self.path / METADATA_FILE)

    def __enter__(self):
        """Return the writer."""
        return self

    def __exit__(self, exc_type, exc, tb):
        """Close the bag, also when the block raised (what was written stays valid)."""
        self.close()


def _check_custom(key, value):
    if not isinstance(key, str) or not key:
        raise BagError(f'custom_data key {key!r}: expected a non-empty string')
    if not isinstance(value, str):
        raise BagError(f'custom_data {key}: value {value!r} is not a string')


# =============================================================================================
# Reading
# =============================================================================================

@dataclass
class TopicInfo:
    """A topic in a bag: type, offered QoS, message count and type hash."""

    name: str
    msgtype: str
    count: int
    qos: QosSpec
    qos_profiles: list
    type_hash: str
    serialization_format: str = 'cdr'


@dataclass
class _File:
    path: Path
    complete: bool
    summary: object = None
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    metadata_records: list = field(default_factory=list)
    chunks: int = 0
    start: int = None
    end: int = None
    profile: str = ''
    library: str = ''


def _resolve(path):
    """Return (bag directory, metadata.yaml mapping or None, [mcap paths])."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: bag not found (no such directory)')
    if path.is_file():
        if path.suffix != '.mcap':
            raise BagError(f'{path}: not a bag (expected a bag directory or a .mcap file)')
        return path.parent, None, [path]
    meta_path = path / METADATA_FILE
    meta = None
    if meta_path.is_file():
        raw = load_yaml(meta_path.read_text(encoding='utf-8'), str(meta_path))
        meta = raw.get('rosbag2_bagfile_information') if isinstance(raw, dict) else None
        if not isinstance(meta, dict):
            raise BagError(f'{meta_path}: no rosbag2_bagfile_information mapping')
        storage = meta.get('storage_identifier')
        if storage != 'mcap':
            raise BagError(f'{meta_path}: storage {storage!r} is not supported (only mcap)')
        if meta.get('compression_mode'):
            raise BagError(f'{meta_path}: compression_mode {meta["compression_mode"]!r} is '
                           'not supported')
        names = meta.get('relative_file_paths') or []
        files = []
        for name in names:
            file_path = path / Path(str(name)).name
            if not file_path.is_file():
                raise BagError(f'{meta_path}: lists {name} but {file_path} is missing')
            files.append(file_path)
        if not files:
            raise BagError(f'{meta_path}: relative_file_paths is empty')
        return path, meta, files
    files = sorted(p for p in path.glob('*.mcap') if p.is_file())
    if not files:
        raise BagError(f'{path}: not a bag (no metadata.yaml and no .mcap file)')
    return path, None, files


def _scan_file(f, info, check_crc=True, on_bad_chunk=None):
    """One pass over the data section: channels, counts, chunk CRCs, metadata records."""
    name = info.path.name
    nchunk = 0
    for op, offset, body in m.iter_data_records(f, name):
        if op == 'truncated':
            break
        if op == m.OP_HEADER:
            info.profile, info.library = m.parse_header(body)
        elif op == m.OP_CHUNK:
            where = f'{name}: chunk {nchunk} at byte offset {offset}'
            nchunk += 1
            try:
                (start, end, _), data = m.chunk_records(body, where, check_crc)
                counts = {}
                m.walk_chunk(data, where, info.schemas, info.channels, set(), [], counts)
            except BagError as exc:
                if on_bad_chunk is None:
                    raise
                on_bad_chunk(exc)
                continue
            info.chunks += 1
            for cid, n in counts.items():
                info.counts[cid] = info.counts.get(cid, 0) + n
            if counts:
                info.start = start if info.start is None else min(info.start, start)
                info.end = end if info.end is None else max(info.end, end)
        elif op == m.OP_MESSAGE:
            cid, _, log_time, _ = m._MSG_HEAD.unpack_from(body, 0)
            info.counts[cid] = info.counts.get(cid, 0) + 1
            info.start = log_time if info.start is None else min(info.start, log_time)
            info.end = log_time if info.end is None else max(info.end, log_time)
        elif op == m.OP_CHANNEL:
            chan = m.parse_channel(body)
            info.channels[chan.cid] = chan
        elif op == m.OP_SCHEMA:
            schema = m.parse_schema(body)
            info.schemas[schema.sid] = schema
        elif op == m.OP_METADATA:
            info.metadata_records.append(m.parse_metadata(body))


def _open_file(file_path, allow_truncated, bag_dir):
    info = _File(file_path, True)
    with open(file_path, 'rb') as f:
        size = m.file_size(f)
        head = f.read(8)
        if head != m.MAGIC:
            raise BagError(f'{file_path}: not an MCAP file (bad magic)' if head else
                           f'{file_path}: empty file')
        footer = m.read_footer(f, size, file_path.name)
        if footer is None or not footer[0]:
            info.complete = False
            if not allow_truncated:
                raise BagError(
                    f'{bag_dir}: truncated bag: {file_path.name} has no summary/footer (its '
                    'writer did not close it); `quad-ftc bag repair` can recover every '
                    'complete chunk (or open with allow_truncated=True)')
            _scan_file(f, info)
            return info
        try:
            summary = m.read_summary(f, size, file_path.name, footer)
        except (struct.error, UnicodeDecodeError):
            summary = None
        if summary is None or not summary.crc_ok:
            raise BagError(f'{file_path}: the summary section is corrupted (CRC mismatch or '
                           'unreadable); `quad-ftc bag repair` can rebuild it')
        info.summary = summary
        info.schemas = dict(summary.schemas)
        info.channels = dict(summary.channels)
        stats = summary.statistics
        if stats is None:
            _scan_file(f, info)
        else:
            info.counts = dict(stats['channel_message_counts'])
            info.chunks = stats['chunk_count']
            if stats['message_count']:
                info.start = stats['message_start_time']
                info.end = stats['message_end_time']
        f.seek(8)
        op, length = struct.unpack('<BQ', f.read(9))
        # A damaged byte outside the CRC-checked chunks and summary must give an error, not
        # a huge read or a decode exception.
        if op == m.OP_HEADER:
            try:
                if 17 + length > size:
                    raise struct.error('past the end of the file')
                info.profile, info.library = m.parse_header(f.read(length))
            except (struct.error, UnicodeDecodeError):
                raise BagError(f'{file_path}: malformed header record') from None
        for offset, _, rec_name in summary.metadata_indexes:
            if rec_name in (ROSBAG2_RECORD, CUSTOM_DATA_RECORD):
                body = m.read_record_at(f, offset, m.OP_METADATA, str(file_path))
                try:
                    info.metadata_records.append(m.parse_metadata(body))
                except (struct.error, UnicodeDecodeError):
                    raise BagError(f'{file_path}: malformed metadata record at byte offset '
                                   f'{offset}') from None
    return info


def _custom_from_records(records):
    """custom_data from the last rosbag2 record, else merged quad_ftc_custom_data records."""
    custom = {}
    for name, mapping in records:
        if name == CUSTOM_DATA_RECORD:
            custom.update(mapping)
    for name, mapping in records:
        if name == ROSBAG2_RECORD and mapping.get('serialized_metadata'):
            meta = load_yaml(mapping['serialized_metadata'], 'rosbag2 metadata record')
            if isinstance(meta, dict) and isinstance(meta.get('custom_data'), dict):
                custom = {str(k): str(v) for k, v in meta['custom_data'].items()}
    return custom


class BagReader:
    """Read a rosbag2 MCAP bag in one streaming pass per iteration.

    Attributes:
        path: The bag directory.
        topics: ``{name: TopicInfo}`` (type, QoS, count, type hash).
        custom_data: metadata.yaml custom_data (or the rosbag2 record's if it is missing).
        metadata: The metadata.yaml mapping (``rosbag2_bagfile_information``) or None.
        truncated: True when a file has no summary (only with ``allow_truncated=True``).
        message_count, start_ns, end_ns: Totals over the bag (times None when empty).
        schemas: ``{msgtype: (encoding, definition text)}``.
        mcap_metadata: ``[(record name, mapping)]`` of the rosbag2/custom data records.
    """

    def __init__(self, path, allow_truncated=False, typestore=None):
        """Open the bag, read its summary (or scan it when truncated) and metadata."""
        self.path, self.metadata, files = _resolve(path)
        # Resolved on the first decode: building the typestore costs more than a fast read.
        self._given_ts = typestore
        self._private_ts = None
        self._files = [_open_file(p, allow_truncated, self.path) for p in files]
        self.truncated = not all(f.complete for f in self._files)
        self.mcap_metadata = [rec for f in self._files for rec in f.metadata_records]
        if self.metadata is not None:
            custom = self.metadata.get('custom_data') or {}
            self.custom_data = {str(k): str(v) for k, v in custom.items()}
        else:
            self.custom_data = _custom_from_records(self.mcap_metadata)
        self.profile = self._files[0].profile
        self.library = self._files[0].library
        self.topics = {}
        self.schemas = {}
        for info in self._files:
            for chan in info.channels.values():
                schema = info.schemas.get(chan.schema_id)
                msgtype = schema.name if schema else ''
                if schema is not None:
                    self.schemas.setdefault(msgtype, (schema.encoding, schema.data.decode()))
                count = info.counts.get(chan.cid, 0)
                if chan.topic in self.topics:
                    self.topics[chan.topic].count += count
                    continue
                profiles = parse_qos_profiles(chan.metadata.get('offered_qos_profiles', ''))
                self.topics[chan.topic] = TopicInfo(
                    chan.topic, msgtype, count, QosSpec.from_profiles(profiles), profiles,
                    chan.metadata.get('topic_type_hash', ''), chan.message_encoding)
        self.message_count = sum(t.count for t in self.topics.values())
        starts = [f.start for f in self._files if f.start is not None]
        ends = [f.end for f in self._files if f.end is not None]
        self.start_ns = min(starts) if starts else None
        self.end_ns = max(ends) if ends else None

    # -- iteration ------------------------------------------------------------------------

    def _wanted(self, topics):
        if topics is None:
            return None
        if isinstance(topics, str):
            topics = [topics]
        topics = set(topics)
        unknown = sorted(topics - set(self.topics))
        if unknown:
            raise BagError(f'{self.path}: unknown topic {unknown[0]!r} (bag has: '
                           f'{", ".join(sorted(self.topics)) or "none"})')
        return topics

    def records(self, topics=None):
        """Yield (topic, log_time_ns, publish_time_ns, sequence, cdr_bytes) in file order."""
        wanted = self._wanted(topics)
        for info in self._files:
            yield from _file_records(info, wanted)

    def messages(self, topics=None):
        """Yield (topic, timestamp_ns, cdr_bytes) in file order, only for ``topics``."""
        for topic, log_time, _, _, data in self.records(topics):
            yield topic, log_time, data

    def message_batches(self, topics=None, batch_bytes=BATCH_BYTES):
        """Yield (buffer, {topic: (starts, ends)}) over the bag, in file order.

        The fast path of :meth:`records` for array decoding: each batch is one buffer holding
        the records of consecutive chunks (about ``batch_bytes`` of them, or one chunk if it
        is larger), with the byte range of every wanted message's CDR payload in it as two
        int64 arrays per topic, in file order. Nothing is sliced or decoded per message.
        """
        wanted = self._wanted(topics)
        for info in self._files:
            yield from _file_batches(info, wanted, batch_bytes)

    def decoded(self, topics=None):
        """Yield (topic, timestamp_ns, message) decoded with rosbags, only for ``topics``."""
        wanted = self._wanted(topics)
        decoders = {}
        for info in self._files:
            for topic, log_time, _, _, data in _file_records(info, wanted):
                try:
                    decode = decoders[topic]
                except KeyError:
                    decode = decoders[topic] = self._decoder(topic)
                yield topic, log_time, decode(data)

    def decode(self, topic, data):
        """Decode CDR bytes of ``topic`` into a rosbags message."""
        return self._decoder(topic)(data)

    def _decoder(self, topic):
        info = self.topics.get(topic)
        if info is None:
            raise BagError(f'{self.path}: unknown topic {topic!r}')
        msgtype = info.msgtype
        typestore = self._given_ts or jazzy_typestore()
        if msgtype not in typestore.fielddefs:
            typestore = self._typestore_with(msgtype)
        deserialize = typestore.deserialize_cdr

        def decode(data):
            try:
                return deserialize(data, msgtype)
            except Exception as exc:  # rosbags' SerdeError and struct errors
                raise BagError(f'{self.path}: topic {topic}: cannot decode {msgtype}: {exc}'
                               .splitlines()[0]) from None
        return decode

    def _typestore_with(self, msgtype):
        """Return a private typestore with ``msgtype`` registered from the bag's schema."""
        from rosbags.typesys import get_types_from_msg, get_typestore, Stores
        encoding, text = self.schemas.get(msgtype, ('', ''))
        if encoding != 'ros2msg' or not text:
            raise BagError(f'{self.path}: unknown message type {msgtype!r} (not in the '
                           'Jazzy typestore and no ros2msg schema in the bag)')
        if self._private_ts is None:
            self._private_ts = get_typestore(Stores.ROS2_JAZZY)
        types = {}
        sep = '=' * 80 + '\n'
        main, *deps = text.split(sep)
        try:
            types.update(get_types_from_msg(main, msgtype))
            for dep in deps:
                head, _, body = dep.partition('\n')
                name = normalize_msgtype(head.removeprefix('MSG: ').strip())
                types.update(get_types_from_msg(body, name))
            self._private_ts.register(types)
        except Exception as exc:
            raise BagError(f'{self.path}: cannot parse the schema of {msgtype}: {exc}'
                           .splitlines()[0]) from None
        return self._private_ts

    def close(self):
        """Release nothing: files are only open during an iteration."""

    def __enter__(self):
        """Return the reader."""
        return self

    def __exit__(self, exc_type, exc, tb):
        """Close the reader."""
        self.close()


def _file_records(info, wanted, skip_bad_chunks=False):
    """Yield (topic, log_time, publish_time, sequence, data) of one file in file order."""
    name = info.path.name
    schemas = dict(info.schemas)
    channels = dict(info.channels)
    if wanted is None:
        wanted_ids = None
    else:
        wanted_ids = {cid for cid, c in channels.items() if c.topic in wanted}
    end_offset = info.summary.summary_start if info.complete else None
    nchunk = 0
    out = []
    with open(info.path, 'rb') as f:
        for op, offset, body in m.iter_data_records(f, name, end_offset):
            if op == m.OP_CHUNK:
                where = f'{name}: chunk {nchunk} at byte offset {offset}'
                nchunk += 1
                out.clear()
                try:
                    _, data = m.chunk_records(body, where)
                    m.walk_chunk(data, where, schemas, channels, wanted_ids, out)
                except BagError:
                    if not skip_bad_chunks:
                        raise
                    continue
                for cid, log_time, pub_time, seq, payload in out:
                    yield channels[cid].topic, log_time, pub_time, seq, payload
            elif op == m.OP_MESSAGE:
                cid, seq, log_time, pub_time = m._MSG_HEAD.unpack_from(body, 0)
                if wanted_ids is None or cid in wanted_ids:
                    yield channels[cid].topic, log_time, pub_time, seq, body[22:]
            elif op == m.OP_CHANNEL:
                chan = m.parse_channel(body)
                channels[chan.cid] = chan
            elif op == 'truncated':
                if info.complete:
                    raise BagError(f'{name}: record at byte offset {offset} is cut off')
                return


def _file_batches(info, wanted, batch_bytes):
    """Yield (buffer, {topic: (starts, ends)}) of one file; see BagReader.message_batches."""
    name = str(info.path)   # errors name the bag directory too
    schemas = dict(info.schemas)
    channels = dict(info.channels)
    end_offset = info.summary.summary_start if info.complete else None
    nchunk = 0
    found = {}   # channel id -> messages seen
    with open(info.path, 'rb') as f:
        for block, records in m.iter_record_blocks(f, name, end_offset, batch_bytes):
            view = memoryview(block)
            # (buffer, start in it, length, record offsets, channel ids, record lengths)
            pieces = []
            chunk = None  # the chunk whose message index records may follow
            for op, offset, start, end in records:
                if op == m.OP_MESSAGE_INDEX and chunk is not None:
                    chunk[4].append(view[start:end])
                    continue
                if chunk is not None:
                    pieces.append(_chunk_piece(chunk, schemas, channels))
                    chunk = None
                if op == m.OP_CHUNK:
                    where = f'{name}: chunk {nchunk} at byte offset {offset}'
                    nchunk += 1
                    _, data = m.chunk_records(view[start:end], where, as_view=True)
                    if isinstance(data, memoryview):   # uncompressed: a view into the block
                        (compression_length,) = m._U32.unpack_from(view, start + 28)
                        chunk = (block, start + 40 + compression_length, data, where, [])
                    else:
                        chunk = (data, 0, data, where, [])
                elif op == m.OP_MESSAGE:
                    record = bytes(view[start - 9:end])
                    (cid,) = m._U16.unpack_from(record, 9)
                    pieces.append((record, 0, len(record), np.zeros(1, dtype=np.int64),
                                   np.full(1, cid, dtype=np.int64),
                                   np.full(1, end - start, dtype=np.int64)))
                elif op == m.OP_CHANNEL:
                    chan = m.parse_channel(view[start:end])
                    channels[chan.cid] = chan
                elif op == 'truncated':
                    if info.complete:
                        raise BagError(f'{name}: record at byte offset {offset} is cut off')
            if chunk is not None:
                pieces.append(_chunk_piece(chunk, schemas, channels))
            for piece in pieces:
                ids, n = np.unique(piece[4], return_counts=True)
                for cid, count in zip(ids.tolist(), n.tolist()):
                    found[cid] = found.get(cid, 0) + count
            if pieces:
                yield _batch(pieces, channels, wanted)
    # A damaged record header can hide a whole chunk from the pass: the summary's counts
    # (or the scan's, for a truncated file) must all be found.
    for cid, count in info.counts.items():
        if cid in channels and (wanted is None or channels[cid].topic in wanted) \
                and found.get(cid, 0) != count:
            raise BagError(f'{name}: {channels[cid].topic}: {found.get(cid, 0)} messages '
                           f'found, the summary counts {count}: the file is damaged')


def _chunk_piece(chunk, schemas, channels):
    """Return the piece of one chunk: where its messages are, from its indexes or a walk."""
    buffer, start, data, where, indexes = chunk
    positions = m.indexed_positions(data, where, schemas, channels, indexes)
    if positions is None:
        offsets, cids = (np.asarray(column, dtype=np.int64)
                         for column in m.walk_positions(data, where, schemas, channels))
        positions = offsets, cids, m.record_lengths(data, offsets)
    return (buffer, start, len(data)) + positions


def _batch(pieces, channels, wanted):
    """Return (buffer, {topic: (starts, ends)}) of the pieces of one block.

    The buffer is the block itself when every piece lies in it (uncompressed chunks), else
    the pieces joined; the payload spans of each wanted topic are in file order.
    """
    if all(piece[0] is pieces[0][0] for piece in pieces):
        buffer, bases = pieces[0][0], [piece[1] for piece in pieces]
    else:
        buffer = b''.join(memoryview(piece[0])[piece[1]:piece[1] + piece[2]]
                          for piece in pieces)
        bases = np.cumsum([0] + [piece[2] for piece in pieces[:-1]]).tolist()
    offsets = np.concatenate([piece[3] + base for piece, base in zip(pieces, bases)])
    cids = np.concatenate([piece[4] for piece in pieces])
    lengths = np.concatenate([piece[5] for piece in pieces])
    by_topic = {}
    for cid in np.unique(cids).tolist():
        topic = channels[cid].topic
        if wanted is None or topic in wanted:
            by_topic.setdefault(topic, []).append(cid)
    spans = {}
    for topic, ids in by_topic.items():
        mine = np.isin(cids, ids)
        spans[topic] = m.payload_spans(offsets[mine], lengths[mine])
    return buffer, spans


def open_bag(path, allow_truncated=False, typestore=None):
    """Open a bag directory (or one .mcap file) for reading; see :class:`BagReader`."""
    return BagReader(path, allow_truncated=allow_truncated, typestore=typestore)


# =============================================================================================
# Validation
# =============================================================================================

# What parsing a corrupted record can raise before a check of ours names the problem.
_CORRUPTION = (struct.error, UnicodeDecodeError, OverflowError, ValueError, IndexError)


def _corrupted(path, exc):
    return BagError(f'{path}: corrupted record ({type(exc).__name__}: {exc})')


def validate_bag(path):
    """Check a bag as ``mcapcheck -rosbag2`` does and more; raise BagError on the first problem.

    A record too damaged to parse is reported as a BagError naming the file.


    Checks: every record parses; profile ros2; cdr channels with ros2msg schemas; a CRC on
    every chunk, matching; data-section and summary CRCs matching; offered_qos_profiles on
    every channel; a rosbag2 metadata record; summary statistics and chunk indexes equal to
    what the file holds; metadata.yaml present with the same message counts.

    Returns:
        ``{'messages': N, 'topics': {name: count}, 'chunks': K, 'files': [names]}``.
    """
    bag_dir, meta, files = _resolve(path)
    if meta is None:
        raise BagError(f'{bag_dir}: metadata.yaml is missing (a truncated bag: its writer did '
                       'not close it); `quad-ftc bag repair` can recover it')
    topics = {}
    types = {}
    nchunks = 0
    for file_path in files:
        try:
            counts, chunks = _validate_file(file_path, types)
        except _CORRUPTION as exc:
            raise _corrupted(file_path, exc) from None
        nchunks += chunks
        for topic, n in counts.items():
            topics[topic] = topics.get(topic, 0) + n
    total = sum(topics.values())
    meta_name = bag_dir / METADATA_FILE
    if meta.get('message_count') != total:
        raise BagError(f'{meta_name}: message_count {meta.get("message_count")} != {total} '
                       'messages in the mcap')
    listed = {}
    for entry in meta.get('topics_with_message_count') or []:
        tmeta = entry.get('topic_metadata') or {}
        listed[tmeta.get('name')] = (entry.get('message_count'), tmeta.get('type'))
    for topic in sorted(set(listed) | set(types)):
        if topic not in listed:
            raise BagError(f'{meta_name}: topic {topic} is in the mcap but not listed')
        if topic not in types:
            raise BagError(f'{meta_name}: lists topic {topic} that the mcap does not have')
        count, msgtype = listed[topic]
        if count != topics.get(topic, 0):
            raise BagError(f'{meta_name}: topic {topic}: message_count {count} != '
                           f'{topics.get(topic, 0)} in the mcap')
        if msgtype != types[topic]:
            raise BagError(f'{meta_name}: topic {topic}: type {msgtype} != {types[topic]} '
                           'in the mcap')
    return {'messages': total, 'topics': {t: topics.get(t, 0) for t in sorted(types)},
            'chunks': nchunks, 'files': [p.name for p in files]}


def _validate_file(file_path, types):
    name = file_path.name
    schemas = {}
    channels = {}
    counts = {}
    chunk_spans = []
    rosbag2 = None
    header = None
    first_time = last_time = None
    data_crc = zlib.crc32(m.MAGIC)
    saw_data_end = False
    with open(file_path, 'rb') as f:
        size = m.file_size(f)
        for op, offset, body in m.iter_data_records(f, name):
            if op == 'truncated':
                raise BagError(f'{name}: truncated at byte offset {offset} (no summary/footer):'
                               ' `quad-ftc bag repair` can recover its complete chunks')
            if header is None:
                if op != m.OP_HEADER:
                    raise BagError(f'{name}: first record is not a header')
                header = m.parse_header(body)
                if header[0] != 'ros2':
                    raise BagError(f'{name}: profile {header[0]!r}, expected ros2')
            if op == m.OP_DATA_END:
                (stored,) = struct.unpack_from('<I', body, 0)
                if stored and stored != data_crc:
                    raise BagError(f'{name}: data section CRC mismatch (stored 0x{stored:08x},'
                                   f' computed 0x{data_crc:08x})')
                saw_data_end = True
                summary_at = offset + 9 + len(body)
                break
            data_crc = zlib.crc32(body, zlib.crc32(struct.pack('<BQ', op, len(body)), data_crc))
            try:
                if op == m.OP_CHUNK:
                    where = f'{name}: chunk {len(chunk_spans)} at byte offset {offset}'
                    (start, end, crc), data = m.chunk_records(body, where)
                    if not crc:
                        raise BagError(f'{where}: no CRC (0): corruption inside it would go '
                                       'undetected')
                    chunk_counts = {}
                    before = set(channels)
                    m.walk_chunk(data, where, schemas, channels, set(), [], chunk_counts)
                    _check_channels(name, schemas, channels, set(channels) - before)
                    chunk_spans.append((offset, 9 + len(body)))
                    times = _chunk_times(data)
                    if times:
                        if times[0] != start or times[1] != end:
                            raise BagError(f'{where}: message times {times} != chunk header '
                                           f'({start}, {end})')
                        first_time = start if first_time is None else min(first_time, start)
                        last_time = end if last_time is None else max(last_time, end)
                    for cid, n in chunk_counts.items():
                        counts[cid] = counts.get(cid, 0) + n
                elif op == m.OP_SCHEMA:
                    schema = m.parse_schema(body)
                    schemas[schema.sid] = schema
                elif op == m.OP_CHANNEL:
                    chan = m.parse_channel(body)
                    channels[chan.cid] = chan
                    _check_channels(name, schemas, channels, {chan.cid})
                elif op == m.OP_MESSAGE:
                    raise BagError(f'{name}: message record outside a chunk at byte offset '
                                   f'{offset} (rosbag2 writes chunked files)')
                elif op == m.OP_METADATA:
                    rec_name, mapping = m.parse_metadata(body)
                    if rec_name == ROSBAG2_RECORD:
                        rosbag2 = mapping
            except (struct.error, UnicodeDecodeError):
                raise BagError(f'{name}: malformed record (opcode 0x{op:02x}) at byte offset '
                               f'{offset}') from None
        if not saw_data_end:
            raise BagError(f'{name}: no DataEnd record')
        footer = m.read_footer(f, size, name)
        if footer is None:
            raise BagError(f'{name}: no footer at the end of the file')
        if footer[0] != summary_at:
            raise BagError(f'{name}: footer summary_start {footer[0]} != {summary_at}')
        summary = m.read_summary(f, size, name, footer)
    if not summary.summary_crc:
        raise BagError(f'{name}: summary CRC is missing (0)')
    if not summary.crc_ok:
        raise BagError(f'{name}: summary CRC mismatch')
    if rosbag2 is None:
        raise BagError(f'{name}: no rosbag2 metadata record')
    if not rosbag2.get('serialized_metadata'):
        raise BagError(f'{name}: rosbag2 metadata record has no serialized_metadata')
    record_meta = load_yaml(rosbag2['serialized_metadata'], f'{name}: rosbag2 record')
    total = sum(counts.values())
    if not isinstance(record_meta, dict) or record_meta.get('message_count') != total:
        raise BagError(f'{name}: rosbag2 record message_count != {total} messages present')
    stats = summary.statistics
    if stats is None:
        raise BagError(f'{name}: no statistics record in the summary')
    if stats['message_count'] != total:
        raise BagError(f'{name}: statistics message_count {stats["message_count"]} != '
                       f'{total} messages present')
    for cid in sorted(set(counts) | set(stats['channel_message_counts'])):
        have, said = counts.get(cid, 0), stats['channel_message_counts'].get(cid, 0)
        if have != said:
            topic = channels[cid].topic if cid in channels else f'channel {cid}'
            raise BagError(f'{name}: {topic}: statistics count {said} != {have} present')
    if stats['chunk_count'] != len(chunk_spans):
        raise BagError(f'{name}: statistics chunk_count {stats["chunk_count"]} != '
                       f'{len(chunk_spans)} chunks present')
    if total and (stats['message_start_time'], stats['message_end_time']) != \
            (first_time, last_time):
        raise BagError(f'{name}: statistics time range != message log times')
    indexed = [(c['offset'], c['length']) for c in summary.chunk_indexes]
    if sorted(indexed) != sorted(chunk_spans):
        raise BagError(f'{name}: chunk indexes do not match the chunks present')
    # Channels and schemas may appear only in the summary (a file without messages).
    for sid, schema in summary.schemas.items():
        if schemas.setdefault(sid, schema) != schema:
            raise BagError(f'{name}: summary schema {sid} ({schema.name}) differs from the '
                           'data section')
    for cid, chan in summary.channels.items():
        if channels.setdefault(cid, chan) != chan:
            raise BagError(f'{name}: summary channel {cid} ({chan.topic}) differs from the '
                           'data section')
        _check_channels(name, schemas, channels, {cid})
    out = {}
    for cid, chan in channels.items():
        out[chan.topic] = out.get(chan.topic, 0) + counts.get(cid, 0)
        types[chan.topic] = schemas[chan.schema_id].name
    return out, len(chunk_spans)


def _chunk_times(data):
    """Return (min, max) log time of the messages in decompressed chunk data, or None."""
    pos, n = 0, len(data)
    lo = hi = None
    while pos < n:
        op, length = struct.unpack_from('<BQ', data, pos)
        if op == m.OP_MESSAGE:
            (t,) = struct.unpack_from('<Q', data, pos + 9 + 6)
            if lo is None:
                lo = hi = t
            elif t < lo:
                lo = t
            elif t > hi:
                hi = t
        pos += 9 + length
    return None if lo is None else (lo, hi)


def _check_channels(name, schemas, channels, ids):
    for cid in sorted(ids):
        chan = channels[cid]
        if chan.message_encoding != 'cdr':
            raise BagError(f'{name}: channel {cid} ({chan.topic}) message_encoding '
                           f'{chan.message_encoding!r}, expected cdr')
        schema = schemas.get(chan.schema_id)
        if schema is None:
            raise BagError(f'{name}: channel {cid} ({chan.topic}) refers to unknown schema '
                           f'{chan.schema_id}')
        if schema.encoding != 'ros2msg':
            raise BagError(f'{name}: schema {schema.name} encoding {schema.encoding!r}, '
                           'expected ros2msg')
        if 'offered_qos_profiles' not in chan.metadata:
            raise BagError(f'{name}: channel {cid} ({chan.topic}) has no offered_qos_profiles '
                           'metadata')
        parse_qos_profiles(chan.metadata['offered_qos_profiles'])


# =============================================================================================
# Repair
# =============================================================================================

def _merge_summary_channels(f, info):
    """Add channels and schemas only the summary holds (files without messages)."""
    size = m.file_size(f)
    try:
        footer = m.read_footer(f, size, info.path.name)
        summary = m.read_summary(f, size, info.path.name, footer) if footer else None
    except (BagError, struct.error, UnicodeDecodeError):
        return
    if summary is not None and summary.crc_ok:
        for sid, schema in summary.schemas.items():
            info.schemas.setdefault(sid, schema)
        for cid, chan in summary.channels.items():
            info.channels.setdefault(cid, chan)


def repair_bag(src, dst=None):
    """Rewrite a truncated (or any) bag into a valid one holding every complete chunk.

    Args:
        src: The damaged bag directory (or .mcap file).
        dst: New bag directory; None repairs ``src`` in place (the new file replaces the old
            one only once it is complete).

    Returns:
        The number of messages recovered. Chunks failing their CRC are skipped with a warning.
    """
    bag_dir, meta, files = _resolve(src)
    skipped = []
    infos = []
    for file_path in files:
        info = _File(file_path, False)
        with open(file_path, 'rb') as f:
            if f.read(8) != m.MAGIC:
                raise BagError(f'{file_path}: not an MCAP file (bad magic)')
            try:
                _scan_file(f, info, on_bad_chunk=skipped.append)
                _merge_summary_channels(f, info)
            except _CORRUPTION as exc:
                raise _corrupted(file_path, exc) from None
        infos.append(info)
    for exc in skipped:
        warnings.warn(f'repair skipped a corrupted chunk: {exc}', stacklevel=2)

    raw_topics = {}
    for info in infos:
        for chan in info.channels.values():
            if chan.topic in raw_topics:
                continue
            schema = info.schemas.get(chan.schema_id)
            if schema is None:
                raise BagError(f'{info.path.name}: channel {chan.topic} has no schema')
            profiles = parse_qos_profiles(chan.metadata.get('offered_qos_profiles', ''))
            type_hash = chan.metadata.get('topic_type_hash', '')
            if not type_hash and schema.name in jazzy_typestore().fielddefs:
                type_hash = jazzy_typestore().hash_rihs01(schema.name)
            raw_topics[chan.topic] = _Topic(chan.topic, schema.name, profiles, type_hash,
                                            schema.data.decode(), schema.encoding)
    custom = _custom_from_records([rec for i in infos for rec in i.metadata_records])
    if meta is not None and isinstance(meta.get('custom_data'), dict):
        custom.update({str(k): str(v) for k, v in meta['custom_data'].items()})
    recovered = sum(sum(i.counts.values()) for i in infos)
    chunks = sum(i.chunks for i in infos)
    custom['quad_ftc_repair'] = (f'{recovered} messages recovered from {chunks} complete '
                                 f'chunks of {", ".join(p.name for p in files)}'
                                 + (f'; {len(skipped)} corrupted chunks skipped'
                                    if skipped else ''))

    in_place = dst is None
    if in_place:
        out_dir = bag_dir.parent / f'.{bag_dir.name}.repair-tmp'
        if out_dir.exists():
            shutil.rmtree(out_dir)
        file_name = files[0].name if len(files) == 1 else f'{bag_dir.name}_0.mcap'
    else:
        out_dir = Path(dst)
        file_name = None
    writer = BagWriter(out_dir, (), custom, _raw_topics=list(raw_topics.values()),
                       _file_name=file_name)
    written = 0
    try:
        for info in infos:
            for topic, log_time, pub_time, seq, data in _file_records(
                    info, None, skip_bad_chunks=True):
                writer._append(writer._topics[topic], log_time, data, pub_time, seq)
                written += 1
    finally:
        writer.close()
    if in_place:
        new_file = out_dir / writer.file_name
        for old in files:
            if old.name != writer.file_name:
                old.unlink()
        os.replace(new_file, bag_dir / writer.file_name)
        os.replace(out_dir / METADATA_FILE, bag_dir / METADATA_FILE)
        out_dir.rmdir()
    return written
