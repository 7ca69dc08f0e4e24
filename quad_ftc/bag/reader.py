"""Reading a rosbag2 MCAP bag: one file or several (split), compressed chunks or not.

The summary, header and metadata records come from mcap's ``SeekingReader`` (the summary
CRC, which it does not check, is checked here); the data section from the one pass of
:mod:`.data_section`. A file without a summary (its writer killed) is read by that pass alone.
"""

import contextlib
from dataclasses import dataclass, field
import functools
from pathlib import Path
import zlib

from mcap.reader import SeekingReader
from mcap.records import Chunk, Footer, Header, Metadata
import numpy as np

from . import data_section as m
from ._format import (
    BagError, load_yaml, METADATA_FILE, parse_qos_profiles, QosSpec,
)

ROSBAG2_RECORD = 'rosbag2'
#: MCAP metadata record that keeps custom_data written before a crash recoverable.
CUSTOM_DATA_RECORD = 'quad_ftc_custom_data'


@functools.lru_cache(maxsize=1)
def jazzy_typestore():
    """Return the shared rosbags typestore for ROS 2 Jazzy (message classes: ``.types``)."""
    from rosbags.typesys import get_typestore, Stores
    return get_typestore(Stores.ROS2_JAZZY)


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
class FileInfo:
    """One MCAP file of a bag: its map, what its summary (or a scan) says it holds."""

    path: Path
    buf: memoryview
    complete: bool = False
    data_end: int = 0
    schemas: dict = field(default_factory=dict)
    channels: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    metadata_records: list = field(default_factory=list)
    chunks: int = 0
    start: int = None
    end: int = None
    header: Header = None
    summary: object = None

    def note(self, record, located):
        """Tally a record of the data section: messages, chunks, the header, metadata."""
        if located is not None:   # a chunk, or one message outside chunks
            add_counts(self.counts, located.cids)
            self.chunks += isinstance(record, Chunk)
            if len(located.cids):
                self.start = located.start_ns if self.start is None else \
                    min(self.start, located.start_ns)
                self.end = located.end_ns if self.end is None else max(self.end,
                                                                       located.end_ns)
        elif isinstance(record, Header):
            self.header = self.header or record
        elif isinstance(record, Metadata):
            self.metadata_records.append((record.name, record.metadata))


def add_counts(counts, cids):
    """Add the number of each channel id in the array ``cids`` to ``counts``."""
    for cid, n in zip(*(a.tolist() for a in np.unique(cids, return_counts=True))):
        counts[cid] = counts.get(cid, 0) + n


def resolve(path):
    """Return (bag directory, metadata.yaml mapping or None, [mcap paths])."""
    path = Path(path)
    if not path.exists():
        raise BagError(f'{path}: bag not found (no such directory)')
    if path.is_file():
        if path.suffix != '.mcap':
            raise BagError(f'{path}: not a bag (expected a bag directory or a .mcap file)')
        return path.parent, None, [path]
    meta_path = path / METADATA_FILE
    if not meta_path.is_file():
        files = sorted((p for p in path.glob('*.mcap') if p.is_file()), key=_split_order)
        if not files:
            raise BagError(f'{path}: not a bag (no metadata.yaml and no .mcap file)')
        return path, None, files
    raw = load_yaml(meta_path.read_text(encoding='utf-8'), str(meta_path))
    meta = raw.get('rosbag2_bagfile_information') if isinstance(raw, dict) else None
    if not isinstance(meta, dict):
        raise BagError(f'{meta_path}: no rosbag2_bagfile_information mapping')
    if meta.get('storage_identifier') != 'mcap':
        raise BagError(f'{meta_path}: storage {meta.get("storage_identifier")!r} is not '
                       'supported (only mcap)')
    if meta.get('compression_mode'):
        raise BagError(f'{meta_path}: compression_mode {meta["compression_mode"]!r} (rosbag2 '
                       'file or message compression) is not supported; MCAP chunk '
                       'compression is')
    names = meta.get('relative_file_paths') or []
    files = [path / Path(str(name)).name for name in names]
    for name, file_path in zip(names, files):
        if not file_path.is_file():
            raise BagError(f'{meta_path}: lists {name} but {file_path} is missing')
    if not files:
        raise BagError(f'{meta_path}: relative_file_paths is empty')
    return path, meta, files


def _split_order(path):
    """NAME_2.mcap before NAME_10.mcap: split files in the order they were written."""
    stem, _, number = path.stem.rpartition('_')
    return (stem, int(number)) if number.isdigit() else (path.stem, -1)


def open_file(path, bag_dir, allow_truncated=False, on_bad_chunk=None):
    """Return the FileInfo of one MCAP file: from its summary, or from a scan of its data.

    The data section is scanned when the file has no summary (its writer was killed: only
    with ``allow_truncated``) or no statistics, and for repair (``on_bad_chunk``): then every
    chunk that fails its checks is passed to ``on_bad_chunk`` and left out, and the channels
    and schemas an intact summary holds (with no messages on them) are kept.
    """
    info = FileInfo(path, m.map_file(path))
    try:
        _read_summary(info)
    except BagError:
        if on_bad_chunk is None:
            raise
    if not (info.complete or allow_truncated or on_bad_chunk):
        raise BagError(f'{bag_dir}: truncated bag: {path.name} has no summary/footer (its '
                       'writer did not close it); `quad-ftc bag repair` can recover every '
                       'complete chunk (or open with allow_truncated=True)')
    stats = info.summary and info.summary.statistics
    if stats and on_bad_chunk is None:
        info.counts, info.chunks = dict(stats.channel_message_counts), stats.chunk_count
        if stats.message_count:
            info.start, info.end = stats.message_start_time, stats.message_end_time
        return info
    seen = FileInfo(path, info.buf, info.complete and on_bad_chunk is None, info.data_end,
                    summary=info.summary)
    for _, record, located in m.walk(seen.buf, str(path), seen.data_end or len(seen.buf),
                                     seen.schemas, seen.channels, on_bad_chunk=on_bad_chunk):
        seen.note(record, located)
    seen.schemas, seen.channels = ({**info.schemas, **seen.schemas},
                                   {**info.channels, **seen.channels})
    return seen


def _read_summary(info):
    """Fill a FileInfo from its summary, header and metadata records, if it has a summary."""
    buf = info.buf
    footer = m.record_at(buf, len(buf) - m.FOOTER_SIZE) if buf[-8:] == m.MAGIC and \
        len(buf) >= 16 + m.FOOTER_SIZE else None
    if not isinstance(footer, Footer) or not footer.summary_start:
        return
    start = footer.summary_start
    if not 8 <= start <= len(buf) - m.FOOTER_SIZE or (
            footer.summary_crc and zlib.crc32(buf[start:len(buf) - 12]) != footer.summary_crc):
        raise BagError(f'{info.path}: the summary section is corrupted (summary CRC mismatch, '
                       'or unreadable); `quad-ftc bag repair` can rebuild it')
    info.complete, info.data_end = True, start
    try:
        mcap = SeekingReader(m.FileView(buf), record_size_limit=len(buf))
        info.summary = mcap.get_summary()
        info.header = mcap.get_header()
        info.metadata_records = [(r.name, r.metadata) for r in mcap.iter_metadata()
                                 if r.name in (ROSBAG2_RECORD, CUSTOM_DATA_RECORD)]
    except m.CORRUPTION as exc:
        raise BagError(f'{info.path}: malformed header, summary or metadata record '
                       f'({type(exc).__name__})') from None
    info.schemas, info.channels = dict(info.summary.schemas), dict(info.summary.channels)


def file_chunks(info, on_bad_chunk=None):
    """Yield the Located of each chunk of a file, in file order, all accounted for.

    A damaged record header can hide a whole chunk from the pass: every message the summary
    (or the scan, for a truncated file) counts must be found.
    """
    name, found = str(info.path), {}
    for offset, record, located in m.walk(info.buf, name, info.data_end or len(info.buf),
                                          info.schemas, info.channels,
                                          on_bad_chunk=on_bad_chunk):
        if record is None and info.complete:
            raise BagError(f'{name}: record at byte offset {offset} is cut off')
        if located is not None:
            add_counts(found, located.cids)
            yield located
    for cid, count in info.counts.items():
        if on_bad_chunk is None and found.get(cid, 0) != count:
            topic = info.channels[cid].topic if cid in info.channels else f'channel {cid}'
            raise BagError(f'{name}: {topic}: {found.get(cid, 0)} messages found, the '
                           f'summary counts {count}: the file is damaged')


def custom_from_records(records):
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


class BagReader(contextlib.AbstractContextManager):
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
        files: The FileInfo of each MCAP file, in split order.
    """

    def __init__(self, path, allow_truncated=False, salvage=None):
        """Open the bag, read its summary (or scan it when truncated) and metadata.

        ``salvage`` (for repair) scans every file, passing each chunk that fails its checks
        to ``salvage`` and leaving it out.
        """
        self.path, self.metadata, files = resolve(path)
        self._skip = None if salvage is None else (lambda exc: None)
        self.files = [open_file(p, self.path, allow_truncated, salvage) for p in files]
        self.truncated = not all(f.complete for f in self.files)
        self.mcap_metadata = [rec for f in self.files for rec in f.metadata_records]
        if self.metadata is not None:
            custom = self.metadata.get('custom_data')
            self.custom_data = {str(k): str(v) for k, v in custom.items()} \
                if isinstance(custom, dict) else {}
        else:
            self.custom_data = custom_from_records(self.mcap_metadata)
        self.topics, self.schemas = {}, {}
        for info in self.files:
            for chan in info.channels.values():
                schema = info.schemas.get(chan.schema_id)
                msgtype = schema.name if schema else ''
                if schema is not None:
                    self.schemas.setdefault(msgtype, (schema.encoding, bytes(schema.data)
                                                      .decode()))
                count = info.counts.get(chan.id, 0)
                if chan.topic in self.topics:
                    self.topics[chan.topic].count += count
                    continue
                profiles = parse_qos_profiles(chan.metadata.get('offered_qos_profiles', ''))
                self.topics[chan.topic] = TopicInfo(
                    chan.topic, msgtype, count, QosSpec.from_profiles(profiles), profiles,
                    chan.metadata.get('topic_type_hash', ''), chan.message_encoding)
        self.message_count = sum(t.count for t in self.topics.values())
        self.start_ns = min((f.start for f in self.files if f.start is not None), default=None)
        self.end_ns = max((f.end for f in self.files if f.end is not None), default=None)

    def _wanted(self, topics):
        if topics is None:
            return None
        topics = {topics} if isinstance(topics, str) else set(topics)
        unknown = sorted(topics - set(self.topics))
        if unknown:
            raise BagError(f'{self.path}: unknown topic {unknown[0]!r} (bag has: '
                           f'{", ".join(sorted(self.topics)) or "none"})')
        return topics

    def records(self, topics=None):
        """Yield (topic, log_time_ns, publish_time_ns, sequence, cdr_bytes) in file order."""
        wanted = self._wanted(topics)
        for info in self.files:
            channels = info.channels
            ids = [cid for cid, chan in channels.items() if wanted and chan.topic in wanted]
            for located in file_chunks(info, self._skip):
                keep = None if wanted is None else np.isin(located.cids, ids)
                for cid, seq, log_time, pub_time, data in located.messages(keep):
                    yield channels[cid].topic, log_time, pub_time, seq, data

    def messages(self, topics=None):
        """Yield (topic, timestamp_ns, cdr_bytes) in file order, only for ``topics``."""
        for topic, log_time, _, _, data in self.records(topics):
            yield topic, log_time, data

    def message_spans(self, topics=None):
        """Yield (buffer, {topic: (starts, ends)}) of each chunk, in file order.

        The fast path of :meth:`records` for array decoding: the byte range of every wanted
        message's CDR payload in ``buffer``, two int64 arrays per topic, in file order.
        Nothing is sliced or decoded per message.
        """
        wanted = self._wanted(topics)
        for info in self.files:
            for chunk in file_chunks(info):
                by_topic = {}
                for cid in np.unique(chunk.cids).tolist():
                    if wanted is None or info.channels[cid].topic in wanted:
                        by_topic.setdefault(info.channels[cid].topic, []).append(cid)
                # A payload follows the 9-byte record header and the 22-byte message header.
                at = chunk.offsets
                yield chunk.buffer, {
                    topic: (at[mine] + 31, at[mine] + 9 + chunk.lengths[mine])
                    for topic, ids in by_topic.items() for mine in [np.isin(chunk.cids, ids)]}

    def decoded(self, topics=None):
        """Yield (topic, timestamp_ns, message) decoded with rosbags, only for ``topics``."""
        for topic, log_time, _, _, data in self.records(topics):
            yield topic, log_time, self.decode(topic, data)

    def decode(self, topic, data):
        """Decode CDR bytes of ``topic`` into a rosbags message."""
        info = self.topics.get(topic)
        if info is None:
            raise BagError(f'{self.path}: unknown topic {topic!r}')
        msgtype, typestore = info.msgtype, jazzy_typestore()   # built on the first decode
        if msgtype not in typestore.fielddefs:
            raise BagError(f'{self.path}: topic {topic}: cannot decode {msgtype}: not a type '
                           'of the ROS 2 Jazzy typestore (its raw bytes still read)')
        try:
            return typestore.deserialize_cdr(data, msgtype)
        except Exception as exc:  # rosbags' SerdeError and struct errors
            raise BagError(f'{self.path}: topic {topic}: cannot decode {msgtype}: {exc}'
                           .splitlines()[0]) from None

    def definitions(self, topic):
        """Return the definitions of ``topic``'s message type as the bag's schema gives them.

        In rosbags' ``fielddefs`` form, parsed by rosbags (a tenth of the time of loading its
        Jazzy typestore); None if the schema is not ros2msg text rosbags can parse.
        """
        from rosbags.typesys import get_types_from_msg
        msgtype = self.topics[topic].msgtype
        encoding, text = self.schemas.get(msgtype, ('', ''))
        try:
            return get_types_from_msg(text, msgtype) if encoding == 'ros2msg' else None
        except Exception:  # rosbags' TypesysError and its parser's own
            return None

    def __exit__(self, exc_type, exc, tb):
        """Release nothing: the files' maps are released with the reader."""


def open_bag(path, allow_truncated=False):
    """Open a bag directory (or one .mcap file) for reading; see :class:`BagReader`."""
    return BagReader(path, allow_truncated=allow_truncated)
