"""Writing a rosbag2 (Jazzy, v9) MCAP bag with mcap's Writer, chunks on disk as they fill.

A bag is a directory ``NAME/`` of ``NAME_0.mcap`` (``NAME_1.mcap``, ... when split by size
or duration, as rosbag2's max bag size and duration do) and ``metadata.yaml``, laid out as
rosbag2's MCAP storage lays it out (``ros2 bag info``/``play`` and Foxglove read it).
Messages are serialized with rosbags' Jazzy typestore; its writer is not used: it writes
chunk CRCs of 0. Each chunk goes through an unbuffered file as mcap closes it, so a writer
killed (SIGKILL) or stopped by a full disk leaves every complete chunk readable, and
``repair_bag`` recovers them.
"""

from collections import Counter, namedtuple
import contextlib
import errno
import numbers
import os
from pathlib import Path
import shutil

from mcap import __version__ as _MCAP_VERSION
from quad_ftc import __version__ as _VERSION

from ._format import bag_metadata, BagError, dump_yaml, METADATA_FILE, QosSpec, TopicSpec
from .reader import CUSTOM_DATA_RECORD, jazzy_typestore, open_file, ROSBAG2_RECORD

#: Chunk size rosbag2's MCAP storage uses by default (mcap::DefaultChunkSize, 768 KiB).
DEFAULT_CHUNK_SIZE = 768 * 1024
LIBRARY = f'quad_ftc {_VERSION} (mcap-python {_MCAP_VERSION})'
COMPRESSIONS = ('', 'zstd', 'lz4')
# What a file of the bag registers for a topic: its channel and its schema.
RawTopic = namedtuple('RawTopic', 'name msgtype profiles type_hash msgdef encoding')


class BagWriteError(BagError):
    """Writing failed (a full disk, an I/O error, the bag removed); the bag was closed."""


class _Sink:
    """An unbuffered file: each write of the mcap writer reaches the OS before it returns."""

    def __init__(self, path):
        self._file = open(path, 'xb', buffering=0, opener=lambda p, f: os.open(p, f, 0o644))
        self.pos = 0   # counted, not asked of the file: a size-split bag asks it per message

    def write(self, data):
        if os.fstat(self._file.fileno()).st_nlink == 0:   # the bag was deleted under the writer
            raise OSError(errno.ENOENT, 'the bag file was removed while recording')
        view = memoryview(data).cast('B')
        while view:   # a short write (the disk filling up) is retried, to its error
            view = view[self._file.write(view):]
        self.pos += len(data)

    def tell(self):
        return self.pos

    def close(self):
        self._file.close()


def _integer(value, what, minimum=0, unit='nanoseconds'):
    """Return ``value`` as an int in [minimum, 2**64), or raise BagError naming ``what``."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or \
            not minimum <= value < 2**64:
        raise BagError(f'{what} {value!r}: expected an integer number of {unit} >= {minimum}'
                       ' (and < 2**64)')
    return int(value)


def _time(value, what):
    """Return ``value`` as a time [ns], the usual case (an int in range) first: per message."""
    return value if value.__class__ is int and 0 <= value < 2**64 else _integer(value, what)


def _custom_data(mapping):
    """Return custom_data entries as a dict, or raise BagError naming a bad key or value."""
    for key, value in mapping.items():
        if not isinstance(key, str) or not key:
            raise BagError(f'custom_data key {key!r}: expected a non-empty string')
        if not isinstance(value, str):
            raise BagError(f'custom_data {key}: value {value!r} is not a string')
    return dict(mapping)


class BagWriter(contextlib.AbstractContextManager):
    """Write a rosbag2 v9 MCAP bag directory; use as a context manager.

    Args:
        path: Bag directory to create (must not exist; parents are created).
        topics: Iterable of :class:`TopicSpec`.
        metadata: Optional mapping of custom_data (str -> str) to store.
        chunk_size: Bytes of records per chunk; a chunk is written to disk when full.
        compression: Chunk compression: ``''`` (rosbag2's default), ``'zstd'`` or ``'lz4'``.
        max_file_bytes: Start a new file once a file holds this many bytes (0: no limit).
        max_file_duration_ns: Start a new file when a message's log time is more than this
            after the file's first (0: no limit).
        raw_topics: :class:`RawTopic` records registered as they are (repair: a bag's own
            channels and schemas, types outside the typestore included).
        file_name: The one file's name (repair in place keeps it; default: the directory's
            name, _0.mcap, _1.mcap...).

    Writes raise :class:`BagWriteError` when the disk refuses them.
    """

    def __init__(self, path, topics, metadata=None, chunk_size=DEFAULT_CHUNK_SIZE, *,
                 compression='', max_file_bytes=0, max_file_duration_ns=0, raw_topics=(),
                 file_name=None):
        """Check every argument, create the directory and start the first file."""
        self.path = Path(path)
        if os.path.lexists(self.path):
            raise BagError(f'{self.path}: already exists; a bag is written to a new directory')
        self._chunk_size = _integer(chunk_size, 'chunk_size', 1, 'bytes')
        if compression not in COMPRESSIONS:
            raise BagError(f'compression {compression!r}: expected "", "zstd" or "lz4"')
        self._compression = compression
        self._max_bytes = _integer(max_file_bytes, 'max_file_bytes', 0, 'bytes')
        self._max_ns = _integer(max_file_duration_ns, 'max_file_duration_ns')
        self._ts = jazzy_typestore()
        self._topics = {topic.name: topic for topic in raw_topics}
        for spec in [topics] if isinstance(topics, TopicSpec) else topics:
            self._add_topic(spec)
        self._sequences, self._channels = dict.fromkeys(self._topics, 0), {}
        self._custom = _custom_data(metadata or {})
        self._fixed_name = file_name
        # [name, first and last log time, {topic: count}] of each file; 2**64: no message yet
        self._files = []
        self._closed = False
        self.path.mkdir(parents=True)
        try:
            self._open_file()
        except BagWriteError:   # nothing recorded: leave no bag to trip the next run
            shutil.rmtree(self.path, ignore_errors=True)
            raise

    def _add_topic(self, spec):
        if not isinstance(spec, TopicSpec) or not isinstance(spec.qos, QosSpec):
            raise BagError(f'topic {spec!r}: expected TopicSpec(name, msgtype, QosSpec)')
        name, msgtype = spec.name, spec.msgtype
        if not isinstance(name, str) or not name.startswith('/') or name.endswith('/') \
                and name != '/':
            raise BagError(f'topic name {name!r}: expected an absolute name like /odom')
        if name in self._topics:
            raise BagError(f'topic {name}: declared twice')
        if not isinstance(msgtype, str) or msgtype not in self._ts.fielddefs:
            raise BagError(f'topic {name}: unknown message type {msgtype!r} (expected a '
                           'pkg/msg/Name of the rosbags ROS 2 Jazzy typestore)')
        self._topics[name] = RawTopic(name, msgtype, [spec.qos.profile()],
                                      self._ts.hash_rihs01(msgtype),
                                      self._ts.generate_msgdef(msgtype, ros_version=2)[0],
                                      'ros2msg')

    @property
    def files(self):
        """Names of the files written so far, in order."""
        return [name for name, *_ in self._files]

    @property
    def message_count(self):
        """Number of messages written so far."""
        return sum(counts.total() for *_, counts in self._files)

    @property
    def flushed_message_count(self):
        """Number of messages in complete chunks on disk (what a SIGKILL would leave)."""
        return self._kept()[0]

    # -- files ----------------------------------------------------------------------------

    def _guard(self, what, action, *args):
        """Call ``action(*args)``; an OSError closes the bag and becomes a BagWriteError."""
        try:
            return action(*args)
        except OSError as exc:
            self._closed = True
            self._sink.close()
            kept, span_ns = self._kept()
            saved = (f'kept {kept} messages, the first {span_ns / 1e9:.3f} s, in complete chunks'
                     f': `quad-ftc bag repair {self.path}` recovers them' if kept else
                     'nothing was kept')
            raise BagWriteError(f'cannot write {self.path / self._files[-1][0]} ({what}): '
                                f'{exc.strerror or exc}; {saved}') from None

    def _kept(self):
        """(messages, log-time span [ns]) on disk in complete chunks: what repair recovers."""
        files, name = self._files[:-1], self._files[-1][0]   # the finished files are complete
        try:
            info = open_file(self.path / name, self.path, on_bad_chunk=lambda exc: None)
            files.append(('', info.start, info.end, info.counts))
        except (OSError, BagError):   # no file, an empty one, not yet an MCAP one
            pass
        meta = bag_metadata(files, (), {})   # the totals metadata.yaml would give them
        return meta['message_count'], meta['duration']['nanoseconds']

    def _open_file(self):
        from mcap.writer import CompressionType, Writer
        path = self.path / (self._fixed_name or f'{self.path.name}_{len(self._files)}.mcap')
        try:
            self._sink = _Sink(path)
        except OSError as exc:
            self._closed = True
            raise BagWriteError(f'cannot create {path}: {exc.strerror or exc}; kept '
                                f'{self.message_count} messages in the files before it') from None
        self._files.append([path.name, 2**64, 0, Counter()])
        self._mcap = Writer(self._sink, chunk_size=self._chunk_size,
                            compression=CompressionType[(self._compression or 'none').upper()],
                            enable_crcs=True, enable_data_crcs=True)
        self._guard('start', self._start_file)

    def _start_file(self):
        self._mcap.start(profile='ros2', library=LIBRARY)
        schema_ids = {}
        for topic in self._topics.values():
            if topic.msgtype not in schema_ids:
                schema_ids[topic.msgtype] = self._mcap.register_schema(
                    topic.msgtype, topic.encoding, topic.msgdef.encode())
            self._channels[topic.name] = self._mcap.register_channel(
                topic.name, 'cdr', schema_ids[topic.msgtype],
                {'offered_qos_profiles': dump_yaml(topic.profiles) if topic.profiles else '[]',
                 'topic_type_hash': topic.type_hash})
        if self._custom:   # each file carries the provenance known so far
            self._mcap.add_metadata(CUSTOM_DATA_RECORD, dict(self._custom))

    def _finish_file(self):
        meta = bag_metadata(self._files[-1:], self._topics.values(), self._custom)
        record = {'serialized_metadata': dump_yaml(meta), 'ROS_DISTRO': 'jazzy'}
        self._guard('finish', self._mcap.add_metadata, ROSBAG2_RECORD, record)
        self._guard('finish', self._mcap.finish)
        self._sink.close()

    # -- writing --------------------------------------------------------------------------

    def _topic(self, topic):
        try:
            return self._topics[topic]
        except KeyError:
            raise BagError(f'unknown topic {topic!r}: not declared in topics= (declared: '
                           f'{", ".join(self._topics) or "none"})') from None

    def write(self, topic, timestamp_ns, msg, publish_time_ns=None):
        """Serialize a rosbags message and write it with log time ``timestamp_ns``."""
        msgtype = self._topic(topic).msgtype
        got = getattr(msg, '__msgtype__', type(msg).__name__)
        if got != msgtype:
            raise BagError(f'topic {topic}: message is {got}, expected {msgtype}')
        try:
            data = self._ts.serialize_cdr(msg, msgtype)
        except Exception as exc:  # rosbags raises several types for malformed fields
            raise BagError(f'topic {topic}: cannot serialize {msgtype}: {exc}'
                           .splitlines()[0]) from None
        self.write_raw(topic, timestamp_ns, data, publish_time_ns)

    def write_raw(self, topic, timestamp_ns, data, publish_time_ns=None, sequence=None):
        """Write CDR bytes with log time ``timestamp_ns`` (sequence None: counted per topic)."""
        if not isinstance(data, (bytes, bytearray, memoryview)):
            raise BagError(f'topic {topic}: raw data must be bytes, got {type(data).__name__}')
        self._topic(topic)
        if self._closed:
            raise BagError(f'{self.path}: bag already closed')
        log_time = _time(timestamp_ns, 'timestamp_ns')
        pub_time = log_time if publish_time_ns is None else _time(publish_time_ns,
                                                                  'publish_time_ns')
        file = self._files[-1]
        if file[3] and ((self._max_bytes and self._sink.pos >= self._max_bytes)
                        or (self._max_ns and log_time - file[1] > self._max_ns)):
            self._finish_file()
            self._open_file()
            file = self._files[-1]
        if sequence is None:
            self._sequences[topic] = sequence = (self._sequences[topic] + 1) & 0xFFFFFFFF
        self._guard('a message', self._mcap.add_message, self._channels[topic], log_time, data,
                    pub_time, sequence)
        file[1], file[2] = min(file[1], log_time), max(file[2], log_time)
        file[3][topic] += 1

    def set_custom_data(self, key, value):
        """Set a custom_data entry (str -> str), written at once: a killed writer keeps it."""
        if self._closed:
            raise BagError(f'{self.path}: bag already closed')
        self._custom.update(_custom_data({key: value}))
        self._guard('custom data', self._mcap.add_metadata, CUSTOM_DATA_RECORD, {key: value})

    def close(self):
        """Finish the file, write the summary and metadata.yaml; idempotent."""
        if self._closed:
            return
        self._closed = True
        self._finish_file()
        tmp = self.path / (METADATA_FILE + '.tmp')
        try:
            tmp.write_text(dump_yaml({'rosbag2_bagfile_information': bag_metadata(
                self._files, self._topics.values(), self._custom)}), encoding='utf-8')
            os.replace(tmp, self.path / METADATA_FILE)
        except OSError as exc:
            raise BagWriteError(f'cannot write {self.path / METADATA_FILE}: '
                                f'{exc.strerror or exc}; every file of the bag is complete: '
                                f'`quad-ftc bag repair {self.path}` writes it') from None

    def __exit__(self, exc_type, exc, tb):
        """Close the bag, also when the block raised (what was written stays valid)."""
        self.close()
