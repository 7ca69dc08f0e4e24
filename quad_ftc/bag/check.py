"""Checking a bag as ``mcapcheck -rosbag2`` does, and repairing a truncated or damaged one.

Both read each file with the one data-section pass of :mod:`.data_section`; the summary with
mcap's reader. mcap-python has no recovery and rosbags refuses a file without a footer, so
repair is written here: every complete chunk is rewritten into a new, valid bag.
"""

import os
from pathlib import Path
import shutil
import warnings

from mcap.records import Chunk, DataEnd, Header, Message

from . import data_section as m
from ._format import BagError, load_yaml, METADATA_FILE, parse_qos_profiles
from .reader import (
    BagReader, custom_from_records, FileInfo, jazzy_typestore, open_file, resolve, ROSBAG2_RECORD,
)
from .writer import BagWriter, RawTopic


def _expect(condition, message):
    if not condition:
        raise BagError(message)


def validate_bag(path):
    """Check a bag as ``mcapcheck -rosbag2`` does and more; raise BagError on the first problem.

    Checks: every record parses; profile ros2; cdr channels with ros2msg schemas; a CRC on
    every chunk, matching; data-section and summary CRCs matching; offered_qos_profiles on
    every channel; a rosbag2 metadata record; summary statistics and chunk indexes equal to
    what the file holds; metadata.yaml present with the same message counts. Returns
    ``{'messages': N, 'topics': {name: count}, 'chunks': K, 'files': [names]}``.
    """
    bag_dir, meta, files = resolve(path)
    _expect(meta is not None, f'{bag_dir}: metadata.yaml is missing (a truncated bag: its '
            'writer did not close it); `quad-ftc bag repair` can recover it')
    found, nchunks = {}, 0   # topic -> [count, type]
    for file_path in files:
        nchunks += _validate_file(file_path, found)
    total = sum(count for count, _ in found.values())
    meta_name = bag_dir / METADATA_FILE
    _expect(meta.get('message_count') == total, f'{meta_name}: message_count '
            f'{meta.get("message_count")} != {total} messages in the mcap')
    listed = {(e.get('topic_metadata') or {}).get('name'): [
        e.get('message_count'), (e.get('topic_metadata') or {}).get('type')]
        for e in meta.get('topics_with_message_count') or []}
    for topic in sorted(set(listed) | set(found), key=str):
        _expect(listed.get(topic) == found.get(topic), f'{meta_name}: topic {topic}: '
                f'listed (count, type) {listed.get(topic)} != {found.get(topic)} in the mcap')
    return {'messages': total, 'topics': {t: found[t][0] for t in sorted(found)},
            'chunks': nchunks, 'files': [p.name for p in files]}


def _validate_file(file_path, found):
    """Check one file; return its chunk count, add [count, type] per topic to ``found``.

    What the summary says (read as the reader reads it) must be what the data section holds.
    """
    name = file_path.name
    info = open_file(file_path, file_path.parent)
    summary, stats, buf = info.summary, info.summary.statistics, info.buf
    seen, spans, data_end = FileInfo(file_path, buf), [], None
    schemas, channels = seen.schemas, seen.channels
    for offset, record, located in m.walk(buf, name, len(buf), schemas, channels, check_crc=True):
        _expect(record is not None, f'{name}: record at byte offset {offset} is cut off')
        _expect(offset > 8 or isinstance(record, Header), f'{name}: first record is not a header')
        if isinstance(record, Chunk):
            where = f'{name}: chunk {len(spans)} at byte offset {offset}'
            _expect(record.uncompressed_crc, f'{where}: no CRC (0): corruption inside it '
                    'would go undetected')
            spans.append((offset, 49 + len(record.compression) + len(record.data)))
            log, chunk = located.log_times(), (record.message_start_time, record.message_end_time)
            times = (int(log.min()), int(log.max())) if len(log) else chunk   # none: no times
            _expect(times == chunk, f'{where}: message times {times} != chunk header {chunk}')
        _expect(not isinstance(record, Message), f'{name}: message record outside a chunk '
                f'at byte offset {offset} (rosbag2 writes chunked files)')
        seen.note(record, located)
        data_end = offset + 13 if isinstance(record, DataEnd) else data_end
    _expect(seen.header.profile == 'ros2', f'{name}: profile {seen.header.profile!r}, '
            'expected ros2')
    _expect(data_end == info.data_end, f'{name}: footer summary_start {info.data_end} != '
            f'the end of the data section ({data_end})')
    _expect(m.record_at(buf, len(buf) - m.FOOTER_SIZE).summary_crc,
            f'{name}: summary CRC is missing (0)')
    rosbag2 = dict(info.metadata_records).get(ROSBAG2_RECORD) or {}
    _expect(rosbag2.get('serialized_metadata'), f'{name}: no rosbag2 metadata record with '
            'serialized_metadata')
    record_meta = load_yaml(rosbag2['serialized_metadata'], f'{name}: rosbag2 record')
    counts, total = seen.counts, sum(seen.counts.values())
    _expect(isinstance(record_meta, dict) and record_meta.get('message_count') == total,
            f'{name}: rosbag2 record message_count != {total} messages present')
    _expect(stats is not None, f'{name}: no statistics record in the summary')
    # The reader trusts these (the counts, the chunk count, the time range): each must be
    # what the data section holds.
    for what, said, present in (
            ('message_count', stats.message_count, total),
            ('channel message counts', {c: n for c, n in info.counts.items() if n}, counts),
            ('chunk_count', info.chunks, len(spans)),
            ('time range', (info.start, info.end), (seen.start, seen.end))):
        _expect(said == present, f'{name}: statistics {what} {said} != {present} present')
    _expect(sorted((c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes)
            == sorted(spans), f'{name}: chunk indexes do not match the chunks present')
    # Channels and schemas may appear only in the summary (a file without messages).
    for kind, have, listed in (('schema', schemas, summary.schemas),
                               ('channel', channels, summary.channels)):
        for key, record in listed.items():   # mcap's records compare field by field
            _expect(have.setdefault(key, record) == record,
                    f'{name}: summary {kind} {key} differs from the data section')
    for cid, chan in sorted(channels.items()):
        what, schema = f'{name}: channel {cid} ({chan.topic})', schemas.get(chan.schema_id)
        _expect(chan.message_encoding == 'cdr', f'{what} message_encoding '
                f'{chan.message_encoding!r}, expected cdr')
        _expect(schema is not None, f'{what} refers to unknown schema {chan.schema_id}')
        _expect(schema.encoding == 'ros2msg', f'{name}: schema {schema.name} encoding '
                f'{schema.encoding!r}, expected ros2msg')
        _expect('offered_qos_profiles' in chan.metadata, f'{what} has no '
                'offered_qos_profiles metadata')
        parse_qos_profiles(chan.metadata['offered_qos_profiles'])
        entry = found.setdefault(chan.topic, [0, schema.name])
        entry[0] += counts.get(cid, 0)
    return len(spans)


def repair_bag(src, dst=None):
    """Rewrite a truncated (or any) bag into a valid one holding every complete chunk.

    ``src`` is the bag directory (or .mcap file); ``dst`` a new bag directory, or None to repair
    in place (the new file replaces the old ones once it is complete). Returns the number of
    messages recovered; chunks failing their CRC are skipped with a warning.
    """
    skipped = []
    bag = BagReader(src, salvage=skipped.append)
    bag_dir, files = bag.path, [info.path for info in bag.files]
    for exc in skipped:
        warnings.warn(f'repair skipped a corrupted chunk: {exc}', stacklevel=2)
    types, raw_topics = jazzy_typestore(), []
    for topic in bag.topics.values():
        _expect(topic.msgtype in bag.schemas, f'{bag_dir}: channel {topic.name} has no schema')
        encoding, text = bag.schemas[topic.msgtype]
        type_hash = topic.type_hash or (types.hash_rihs01(topic.msgtype)
                                        if topic.msgtype in types.fielddefs else '')
        raw_topics.append(RawTopic(topic.name, topic.msgtype, topic.qos_profiles, type_hash,
                                   text, encoding))
    custom = {**custom_from_records(bag.mcap_metadata), **bag.custom_data}
    custom['quad_ftc_repair'] = (
        f'{bag.message_count} messages recovered from {sum(i.chunks for i in bag.files)} '
        f'complete chunks of {", ".join(p.name for p in files)}'
        + (f'; {len(skipped)} corrupted chunks skipped' if skipped else ''))
    out_dir, file_name = Path(dst or bag_dir.parent / f'.{bag_dir.name}.repair-tmp'), None
    if dst is None:   # in place: the new file replaces the old ones once it is complete
        shutil.rmtree(out_dir, ignore_errors=True)
        file_name = files[0].name if len(files) == 1 else f'{bag_dir.name}_0.mcap'
    with BagWriter(out_dir, (), custom, raw_topics=raw_topics, file_name=file_name) as writer:
        for topic, log_time, pub_time, seq, data in bag.records():
            writer.write_raw(topic, log_time, data, pub_time, seq)
    if dst is None:
        for old in files:
            if old.name != file_name:
                old.unlink()
        for name in (file_name, METADATA_FILE):
            os.replace(out_dir / name, bag_dir / name)
        out_dir.rmdir()
    return writer.message_count
