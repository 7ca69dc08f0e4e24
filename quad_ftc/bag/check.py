"""Checking a bag as ``mcapcheck -rosbag2`` does, and repairing a truncated or damaged one.

Both read each file with the one data-section pass of :mod:`._mcap`; the summary with
mcap's reader. mcap-python has no recovery and rosbags refuses a file without a footer, so
repair is written here: every complete chunk is rewritten into a new, valid bag.
"""

import os
from pathlib import Path
import shutil
import warnings
import zlib

from mcap.reader import SeekingReader
from mcap.records import Chunk, DataEnd, Footer, Header, Message

from . import _mcap as m
from ._format import BagError, load_yaml, METADATA_FILE, parse_qos_profiles
from .reader import (
    add_counts, custom_from_records, file_records, FileInfo, jazzy_typestore, open_file,
    resolve, ROSBAG2_RECORD, scan,
)
from .writer import _Topic, BagWriter


def _corrupted(path, exc):
    return BagError(f'{path}: corrupted record ({type(exc).__name__}: {exc})')


def validate_bag(path):
    """Check a bag as ``mcapcheck -rosbag2`` does and more; raise BagError on the first problem.

    Checks: every record parses; profile ros2; cdr channels with ros2msg schemas; a CRC on
    every chunk, matching; data-section and summary CRCs matching; offered_qos_profiles on
    every channel; a rosbag2 metadata record; summary statistics and chunk indexes equal to
    what the file holds; metadata.yaml present with the same message counts.

    Returns:
        ``{'messages': N, 'topics': {name: count}, 'chunks': K, 'files': [names]}``.
    """
    bag_dir, meta, files = resolve(path)
    if meta is None:
        raise BagError(f'{bag_dir}: metadata.yaml is missing (a truncated bag: its writer did '
                       'not close it); `quad-ftc bag repair` can recover it')
    topics, types, nchunks = {}, {}, 0
    for file_path in files:
        try:
            counts, chunks = _validate_file(file_path, types)
        except m.CORRUPTION as exc:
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
    """Check one file; return ({topic: count}, chunks) and add {topic: type} to ``types``.

    What the summary says (read as the reader reads it) must be what the data section holds.
    """
    name = file_path.name
    info = open_file(file_path, False, file_path.parent)
    summary, buf = info.summary, info.buf
    schemas, channels, counts, spans, checked = {}, {}, {}, [], set()
    header = data_end = None
    times = []
    for offset, record, located in m.walk(buf, name, len(buf), schemas, channels,
                                          check_crc=True):
        if header is None and not isinstance(record, Header):
            raise BagError(f'{name}: first record is not a header')
        header = header or record
        if isinstance(record, Chunk):
            where = f'{name}: chunk {len(spans)} at byte offset {offset}'
            if not record.uncompressed_crc:
                raise BagError(f'{where}: no CRC (0): corruption inside it would go '
                               'undetected')
            spans.append((offset, located.length))
            if len(located.cids):
                log = located.log_times()
                times += [record.message_start_time, record.message_end_time]
                if (log.min(), log.max()) != (record.message_start_time,
                                              record.message_end_time):
                    raise BagError(f'{where}: message times ({log.min()}, {log.max()}) != '
                                   f'chunk header ({times[-2]}, {times[-1]})')
            add_counts(counts, located.cids)
        elif isinstance(record, Message):
            raise BagError(f'{name}: message record outside a chunk at byte offset {offset} '
                           '(rosbag2 writes chunked files)')
        elif isinstance(record, DataEnd):
            data_end = offset + 13
        _check_channels(name, schemas, channels, checked)
    if header.profile != 'ros2':
        raise BagError(f'{name}: profile {header.profile!r}, expected ros2')
    if data_end is None or data_end != info.data_end:
        raise BagError(f'{name}: footer summary_start {info.data_end} != the end of the data '
                       f'section ({data_end})')
    footer = m.record_at(buf, len(buf) - m.FOOTER_SIZE)
    if not footer.summary_crc:
        raise BagError(f'{name}: summary CRC is missing (0)')
    rosbag2 = dict(info.metadata_records).get(ROSBAG2_RECORD)
    if not rosbag2 or not rosbag2.get('serialized_metadata'):
        raise BagError(f'{name}: no rosbag2 metadata record with serialized_metadata')
    record_meta = load_yaml(rosbag2['serialized_metadata'], f'{name}: rosbag2 record')
    total = sum(counts.values())
    if not isinstance(record_meta, dict) or record_meta.get('message_count') != total:
        raise BagError(f'{name}: rosbag2 record message_count != {total} messages present')
    stats = summary.statistics
    if stats is None:
        raise BagError(f'{name}: no statistics record in the summary')
    if stats.message_count != total:
        raise BagError(f'{name}: statistics message_count {stats.message_count} != {total} '
                       'messages present')
    for cid in sorted(set(counts) | set(stats.channel_message_counts)):
        have, said = counts.get(cid, 0), stats.channel_message_counts.get(cid, 0)
        if have != said:
            topic = channels[cid].topic if cid in channels else f'channel {cid}'
            raise BagError(f'{name}: {topic}: statistics count {said} != {have} present')
    if stats.chunk_count != len(spans):
        raise BagError(f'{name}: statistics chunk_count {stats.chunk_count} != {len(spans)} '
                       'chunks present')
    if total and (stats.message_start_time, stats.message_end_time) != (min(times),
                                                                        max(times)):
        raise BagError(f'{name}: statistics time range != message log times')
    if sorted((c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes) != \
            sorted(spans):
        raise BagError(f'{name}: chunk indexes do not match the chunks present')
    # Channels and schemas may appear only in the summary (a file without messages).
    for kind, found, listed in (('schema', schemas, summary.schemas),
                                ('channel', channels, summary.channels)):
        for key, record in listed.items():
            if _fields(found.setdefault(key, record)) != _fields(record):
                raise BagError(f'{name}: summary {kind} {key} differs from the data section')
    _check_channels(name, schemas, channels, checked)
    out = {}
    for cid, chan in channels.items():
        out[chan.topic] = out.get(chan.topic, 0) + counts.get(cid, 0)
        types[chan.topic] = schemas[chan.schema_id].name
    return out, len(spans)


def _fields(record):
    """Return a schema's or channel's fields, comparable (memoryviews as bytes)."""
    return {k: bytes(v) if isinstance(v, memoryview) else v for k, v in vars(record).items()}


def _check_channels(name, schemas, channels, checked):
    """Check the channels not yet in ``checked`` (and add them to it)."""
    for cid in sorted(set(channels) - checked):
        checked.add(cid)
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


def _summary_channels(info):
    """Add channels and schemas only the summary holds (files without messages)."""
    buf = info.buf
    footer = m.record_at(buf, len(buf) - m.FOOTER_SIZE)
    if buf[-8:] != m.MAGIC or not isinstance(footer, Footer) or not footer.summary_start or (
            footer.summary_crc and
            zlib.crc32(buf[footer.summary_start:len(buf) - 12]) != footer.summary_crc):
        return
    try:
        summary = SeekingReader(m.FileView(buf), record_size_limit=len(buf)).get_summary()
    except m.CORRUPTION:
        return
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
    bag_dir, meta, files = resolve(src)
    skipped, infos = [], []
    for file_path in files:
        info = FileInfo(file_path, m.map_file(file_path))
        if info.buf[:8] != m.MAGIC:
            raise BagError(f'{file_path}: not an MCAP file (bad magic)')
        try:
            scan(info, on_bad_chunk=skipped.append)
            _summary_channels(info)
        except m.CORRUPTION as exc:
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
                                            bytes(schema.data).decode(), schema.encoding)
    custom = custom_from_records([rec for i in infos for rec in i.metadata_records])
    if meta is not None and isinstance(meta.get('custom_data'), dict):
        custom.update({str(k): str(v) for k, v in meta['custom_data'].items()})
    recovered = sum(sum(i.counts.values()) for i in infos)
    custom['quad_ftc_repair'] = (
        f'{recovered} messages recovered from {sum(i.chunks for i in infos)} complete chunks '
        f'of {", ".join(p.name for p in files)}'
        + (f'; {len(skipped)} corrupted chunks skipped' if skipped else ''))
    in_place = dst is None
    if in_place:
        out_dir = bag_dir.parent / f'.{bag_dir.name}.repair-tmp'
        if out_dir.exists():
            shutil.rmtree(out_dir)
        file_name = files[0].name if len(files) == 1 else f'{bag_dir.name}_0.mcap'
    else:
        out_dir, file_name = Path(dst), None
    written = 0
    with BagWriter(out_dir, (), custom, _raw_topics=list(raw_topics.values()),
                   _file_name=file_name) as writer:
        for info in infos:
            for topic, log_time, pub_time, seq, data in file_records(
                    info, on_bad_chunk=lambda exc: None):
                writer.write_record(topic, log_time, data, pub_time, seq)
                written += 1
    if in_place:
        for old in files:
            if old.name != writer.file_name:
                old.unlink()
        os.replace(out_dir / writer.file_name, bag_dir / writer.file_name)
        os.replace(out_dir / METADATA_FILE, bag_dir / METADATA_FILE)
        out_dir.rmdir()
    return written
