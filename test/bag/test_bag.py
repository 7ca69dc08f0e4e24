"""Tests of quad_ftc.bag: rosbag2 v9 MCAP bags written, read, validated and repaired."""

import json
import os
from pathlib import Path
import select
import shutil
import signal
import subprocess
import sys
import textwrap

from mcap.reader import make_reader
import numpy as np
import pytest

from quad_ftc.bag import (
    BagError, BagWriter, jazzy_typestore, open_bag, QosSpec, repair_bag, TopicSpec,
    validate_bag,
)

TS = jazzy_typestore()
T = TS.types
ROOT = Path(__file__).resolve().parents[2]

TOPICS = [
    TopicSpec('/cmd', 'std_msgs/msg/Float64MultiArray', QosSpec('best_effort', depth=5)),
    TopicSpec('/odom', 'nav_msgs/msg/Odometry'),
    TopicSpec('/clock', 'rosgraph_msgs/msg/Clock', QosSpec(depth=1)),
    TopicSpec('/diagnostics', 'diagnostic_msgs/msg/DiagnosticArray'),
    TopicSpec('/fault', 'geometry_msgs/msg/Vector3Stamped',
              QosSpec('reliable', 'transient_local', 1)),
]


def _time(ns):
    return T['builtin_interfaces/msg/Time'](sec=ns // 10**9, nanosec=ns % 10**9)


def _header(ns, frame='world'):
    return T['std_msgs/msg/Header'](stamp=_time(ns), frame_id=frame)


def _vec(x, y, z):
    return T['geometry_msgs/msg/Vector3'](x=x, y=y, z=z)


def f64(values):
    """Return a std_msgs/Float64MultiArray of ``values``."""
    layout = T['std_msgs/msg/MultiArrayLayout'](dim=[], data_offset=0)
    return T['std_msgs/msg/Float64MultiArray'](layout=layout,
                                               data=np.asarray(values, dtype=np.float64))


def odom(i, ns):
    """Return a nav_msgs/Odometry whose numbers depend on ``i``."""
    cov = np.arange(36, dtype=np.float64) * 0.001 * i
    pose = T['geometry_msgs/msg/Pose'](
        position=T['geometry_msgs/msg/Point'](x=0.1 * i, y=-0.2 * i, z=1.5),
        orientation=T['geometry_msgs/msg/Quaternion'](x=0.0, y=0.0, z=0.0, w=1.0))
    twist = T['geometry_msgs/msg/Twist'](linear=_vec(1.0, 2.0, 3.0 + i),
                                         angular=_vec(0.01 * i, 0.0, -0.5))
    return T['nav_msgs/msg/Odometry'](
        header=_header(ns), child_frame_id='base_link',
        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=cov),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](twist=twist, covariance=cov))


def diagnostics(i, ns):
    """Return a diagnostic_msgs/DiagnosticArray with one status of two key/values."""
    kv = T['diagnostic_msgs/msg/KeyValue']
    status = T['diagnostic_msgs/msg/DiagnosticStatus'](
        level=bytes([i % 3])[0], name='motors', message=f'step {i}', hardware_id='quad0',
        values=[kv(key='rotor', value=str(i % 4)), kv(key='loss', value='0.25')])
    return T['diagnostic_msgs/msg/DiagnosticArray'](header=_header(ns), status=[status])


def flight(n=400):
    """Yield (topic, timestamp_ns, message) of a small synthetic flight at 500 Hz."""
    yield '/fault', 0, T['geometry_msgs/msg/Vector3Stamped'](header=_header(0),
                                                             vector=_vec(1.0, 0.0, 0.25))
    for i in range(n):
        ns = 1_000_000_000 + i * 2_000_000
        yield '/clock', ns, T['rosgraph_msgs/msg/Clock'](clock=_time(ns))
        yield '/cmd', ns, f64([0.5 + i, 0.25, -0.125, 9.81])
        yield '/odom', ns, odom(i, ns)
        if i % 50 == 0:
            yield '/diagnostics', ns, diagnostics(i, ns)


def expected_counts(n=400):
    """Return the number of messages per topic :func:`flight` yields."""
    return {'/cmd': n, '/odom': n, '/clock': n, '/diagnostics': (n + 49) // 50, '/fault': 1}


def write_flight(path, n=400, chunk_size=16 * 1024):
    """Write :func:`flight` to ``path`` with custom data; return the written messages."""
    msgs = list(flight(n))
    with BagWriter(path, TOPICS, metadata={'scenario': 'hover', 'seed': '7'},
                   chunk_size=chunk_size) as writer:
        for topic, ns, msg in msgs:
            writer.write(topic, ns, msg)
        writer.set_custom_data('git_commit', '0123abc')
    return msgs


def load_yaml(text):
    """Parse YAML with PyYAML (imported here to keep one import order for both lint styles)."""
    import yaml
    return yaml.safe_load(text)


def cdr(topic, msg):
    """Serialize a message of ``topic`` with rosbags."""
    msgtype = {t.name: t.msgtype for t in TOPICS}[topic]
    return bytes(TS.serialize_cdr(msg, msgtype))


def chunk_spans(mcap_path):
    """Return [(offset, length)] of the chunk records, from the file's own chunk index."""
    with open(mcap_path, 'rb') as f:
        summary = make_reader(f).get_summary()
    return [(c.chunk_start_offset, c.chunk_length) for c in summary.chunk_indexes]


# ---------------------------------------------------------------------------------------------


def test_round_trip_counts_decoded_values_custom_data_and_qos(tmp_path):
    """Counts, bytes, decoded values, custom_data and QoS survive a write and a read."""
    bag = tmp_path / 'flight'
    msgs = write_flight(bag)
    assert sorted(p.name for p in bag.iterdir()) == ['flight_0.mcap', 'metadata.yaml']

    reader = open_bag(bag)
    assert reader.truncated is False
    assert {name: t.count for name, t in reader.topics.items()} == expected_counts()
    assert reader.message_count == len(msgs) == 1 + 3 * 400 + 8
    assert reader.start_ns == 0
    assert reader.end_ns == 1_000_000_000 + 399 * 2_000_000
    assert reader.custom_data == {'scenario': 'hover', 'seed': '7', 'git_commit': '0123abc'}

    assert reader.topics['/fault'].qos == QosSpec('reliable', 'transient_local', 1)
    assert reader.topics['/cmd'].qos == QosSpec('best_effort', 'volatile', 5)
    assert reader.topics['/odom'].qos == QosSpec('reliable', 'volatile', 10)
    assert reader.topics['/odom'].msgtype == 'nav_msgs/msg/Odometry'

    # Raw bytes equal rosbags' serialization, in the order written.
    raw = list(reader.messages())
    assert [(t, ns) for t, ns, _ in raw] == [(t, ns) for t, ns, _ in msgs]
    assert all(data == cdr(t, msg) for (t, _, data), (_, _, msg) in zip(raw, msgs))

    # Decoding only the topics asked for.
    odoms = list(reader.decoded(topics=['/odom']))
    assert len(odoms) == 400
    _, ns, last = odoms[-1]
    assert ns == 1_000_000_000 + 399 * 2_000_000
    assert last.pose.pose.position.x == pytest.approx(39.9)
    assert last.pose.pose.position.y == pytest.approx(-79.8)
    assert last.twist.twist.linear.z == 402.0
    assert last.header.stamp.sec == 1 and last.header.stamp.nanosec == 798_000_000
    assert last.child_frame_id == 'base_link'
    np.testing.assert_array_equal(last.pose.covariance, np.arange(36) * 0.001 * 399)

    cmds = [msg.data for _, _, msg in reader.decoded('/cmd')]
    assert cmds[10].tolist() == [10.5, 0.25, -0.125, 9.81]
    (_, _, fault), = reader.decoded(['/fault'])
    assert (fault.vector.x, fault.vector.y, fault.vector.z) == (1.0, 0.0, 0.25)
    diag = [msg for _, _, msg in reader.decoded(['/diagnostics'])]
    assert [d.status[0].message for d in diag] == [f'step {i}' for i in range(0, 400, 50)]
    assert diag[1].status[0].level == 50 % 3
    assert [(kv.key, kv.value) for kv in diag[3].status[0].values] == [('rotor', '2'),
                                                                       ('loss', '0.25')]
    clocks = [msg.clock for _, _, msg in reader.decoded(['/clock'])]
    assert (clocks[-1].sec, clocks[-1].nanosec) == (1, 798_000_000)

    with pytest.raises(BagError, match='unknown topic'):
        list(reader.messages(['/nope']))


def test_metadata_yaml_and_mcap_records_match_rosbag2(tmp_path):
    """metadata.yaml, schemas, channels and the rosbag2 record are laid out as rosbag2 does."""
    bag = tmp_path / 'flight'
    write_flight(bag)
    text = (bag / 'metadata.yaml').read_text()
    info = load_yaml(text)['rosbag2_bagfile_information']
    assert list(info) == [
        'version', 'storage_identifier', 'duration', 'starting_time', 'message_count',
        'topics_with_message_count', 'compression_format', 'compression_mode',
        'relative_file_paths', 'files', 'custom_data', 'ros_distro']
    assert info['version'] == 9 and info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['message_count'] == 1209
    assert info['starting_time'] == {'nanoseconds_since_epoch': 0}
    assert info['duration'] == {'nanoseconds': 1_798_000_000}
    assert info['relative_file_paths'] == ['flight_0.mcap']
    assert info['files'] == [{'path': 'flight_0.mcap',
                              'starting_time': {'nanoseconds_since_epoch': 0},
                              'duration': {'nanoseconds': 1_798_000_000},
                              'message_count': 1209}]
    assert info['custom_data'] == {'git_commit': '0123abc', 'scenario': 'hover', 'seed': '7'}
    by_topic = {e['topic_metadata']['name']: e for e in info['topics_with_message_count']}
    assert {k: e['message_count'] for k, e in by_topic.items()} == expected_counts()
    fault = by_topic['/fault']['topic_metadata']
    assert list(fault) == ['name', 'type', 'serialization_format', 'offered_qos_profiles',
                           'type_description_hash']
    assert fault['serialization_format'] == 'cdr'
    assert fault['offered_qos_profiles'] == [{
        'history': 'keep_last', 'depth': 1, 'reliability': 'reliable',
        'durability': 'transient_local',
        'deadline': {'sec': 9223372036, 'nsec': 854775807},
        'lifespan': {'sec': 9223372036, 'nsec': 854775807},
        'liveliness': 'automatic',
        'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
        'avoid_ros_namespace_conventions': False}]
    # Block style, one key per line, as `ros2 bag record` writes it (the byte layout of
    # yaml-cpp is not copied: rosbag2, rosbags and Foxglove parse the YAML).
    assert "\n  compression_format: ''\n" in text and '{' not in text

    with open(bag / 'flight_0.mcap', 'rb') as f:
        mcap = make_reader(f)
        header = mcap.get_header()
        summary = mcap.get_summary()
        records = {rec.name: rec.metadata for rec in mcap.iter_metadata()}
        counted = sum(1 for _ in mcap.iter_messages())
    assert header.profile == 'ros2' and header.library.startswith('quad_ftc ')
    assert summary.statistics.message_count == counted == 1209
    assert summary.statistics.chunk_count == len(summary.chunk_indexes) > 3
    schemas = {s.name: s for s in summary.schemas.values()}
    assert len(schemas) == 5
    for msgtype, schema in schemas.items():
        assert schema.encoding == 'ros2msg'
        assert schema.data.decode() == TS.generate_msgdef(msgtype, ros_version=2)[0]
    assert 'MSG: std_msgs/Header\n' in schemas['nav_msgs/msg/Odometry'].data.decode()
    channels = {c.topic: c for c in summary.channels.values()}
    assert all(c.message_encoding == 'cdr' for c in channels.values())
    fault_meta = channels['/fault'].metadata
    assert fault_meta['offered_qos_profiles'].startswith(
        '- history: keep_last\n  depth: 1\n  reliability: reliable\n')
    assert load_yaml(fault_meta['offered_qos_profiles']) == fault['offered_qos_profiles']
    assert fault_meta['topic_type_hash'] == TS.hash_rihs01('geometry_msgs/msg/Vector3Stamped')
    wheel_json = Path(sys.prefix) / 'share/nav_msgs/msg/Odometry.json'
    if wheel_json.is_file():  # the hash the Jazzy wheels carry for the type
        wheel_hash = json.loads(wheel_json.read_text())['type_hashes'][0]['hash_string']
        assert channels['/odom'].metadata['topic_type_hash'] == wheel_hash

    # The rosbag2 record carries the same metadata (without the top-level key) and the distro.
    assert records['rosbag2']['ROS_DISTRO'] == 'jazzy'
    record = load_yaml(records['rosbag2']['serialized_metadata'])
    assert record == info
    reader = open_bag(bag)
    assert ('rosbag2', records['rosbag2']) in reader.mcap_metadata
    assert reader.schemas['nav_msgs/msg/Odometry'][0] == 'ros2msg'

    # Messages carry log and publish time and per-channel sequence numbers 1, 2, ...
    seqs = {}
    for topic, log_time, pub_time, seq, _ in reader.records():
        assert pub_time == log_time
        seqs.setdefault(topic, []).append(seq)
    assert seqs['/cmd'] == list(range(1, 401)) and seqs['/fault'] == [1]

    summary = validate_bag(bag)
    assert summary['messages'] == 1209
    assert summary['topics'] == dict(sorted(expected_counts().items()))
    assert summary['files'] == ['flight_0.mcap']


def test_metadata_matches_what_rosbags_writer_produces(tmp_path):
    """Our metadata.yaml equals rosbags' v9 writer's; rosbags reads our bag."""
    from rosbags.interfaces import (
        Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)
    from rosbags.rosbag2 import Reader, StoragePlugin, Writer
    inf = QosTime(9223372036, 854775807)
    msgs = list(flight(60))
    ours = tmp_path / 'ours'
    with BagWriter(ours, TOPICS, metadata={'k': 'v'}) as writer:
        for topic, ns, msg in msgs:
            writer.write(topic, ns, msg)
    theirs = tmp_path / 'theirs'
    with Writer(theirs, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {}
        for spec in TOPICS:
            qos = Qos(QosHistory.KEEP_LAST, spec.qos.depth,
                      QosReliability[spec.qos.reliability.upper()],
                      QosDurability[spec.qos.durability.upper()], inf, inf,
                      QosLiveliness.AUTOMATIC, inf, False)
            conns[spec.name] = writer.add_connection(spec.name, spec.msgtype, typestore=TS,
                                                     offered_qos_profiles=[qos])
        for topic, ns, msg in msgs:
            writer.write(conns[topic], ns, cdr(topic, msg))
        writer.set_custom_data('k', 'v')

    def load(path):
        info = load_yaml((path / 'metadata.yaml').read_text())
        info = info['rosbag2_bagfile_information']
        for key in ('relative_file_paths', 'files', 'ros_distro'):
            info.pop(key)
        return info
    assert load(ours) == load(theirs)

    # rosbags reads our bag and gets the same messages.
    with Reader(ours) as reader:
        assert {c.topic: c.msgcount for c in reader.connections} == expected_counts(60)
        got = [(c.topic, ns, bytes(data)) for c, ns, data in reader.messages()]
    assert sorted(got) == sorted((t, ns, cdr(t, m)) for t, ns, m in msgs)


def test_rclpy_deserializes_what_the_writer_wrote(tmp_path):
    """The rclpy deserializer with the wheels' message classes reads the bytes."""
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Vector3Stamped
    from nav_msgs.msg import Odometry
    from rclpy.serialization import deserialize_message
    from rosgraph_msgs.msg import Clock
    from std_msgs.msg import Float64MultiArray

    bag = tmp_path / 'flight'
    write_flight(bag, n=120)
    classes = {'/cmd': Float64MultiArray, '/odom': Odometry, '/clock': Clock,
               '/diagnostics': DiagnosticArray, '/fault': Vector3Stamped}
    got = {}
    for topic, _, data in open_bag(bag).messages():
        got.setdefault(topic, []).append(deserialize_message(data, classes[topic]))
    assert {k: len(v) for k, v in got.items()} == expected_counts(120)
    last = got['/odom'][-1]
    assert last.pose.pose.position.x == pytest.approx(11.9)
    assert last.twist.twist.linear.z == 122.0
    assert last.pose.covariance[35] == pytest.approx(35 * 0.001 * 119)
    assert last.child_frame_id == 'base_link'
    assert list(got['/cmd'][7].data) == [7.5, 0.25, -0.125, 9.81]
    assert got['/clock'][-1].clock.nanosec == 238_000_000
    assert got['/diagnostics'][2].status[0].values[0].value == '0'
    assert got['/fault'][0].vector.z == 0.25


def test_flipped_byte_inside_a_chunk_is_detected(tmp_path):
    """One flipped bit inside a chunk fails its CRC when reading and validating."""
    bag = tmp_path / 'flight'
    write_flight(bag)
    mcap_path = bag / 'flight_0.mcap'
    spans = chunk_spans(mcap_path)
    offset, length = spans[2]
    raw = bytearray(mcap_path.read_bytes())
    raw[offset + length // 2] ^= 0x01
    mcap_path.write_bytes(bytes(raw))

    reader = open_bag(bag)  # the summary is intact; the damage shows when reading
    with pytest.raises(BagError, match=rf'chunk 2 at byte offset {offset}.*CRC mismatch'):
        list(reader.messages())
    with pytest.raises(BagError, match='CRC mismatch'):
        validate_bag(bag)
    with pytest.warns(UserWarning, match='corrupted chunk'):
        recovered = repair_bag(bag, tmp_path / 'fixed')
    assert 0 < recovered < 1209
    assert validate_bag(tmp_path / 'fixed')['messages'] == recovered


def test_flipped_byte_in_the_summary_is_detected_and_repaired(tmp_path):
    """A damaged summary section fails its CRC at open; repair rebuilds it from the data."""
    bag = tmp_path / 'flight'
    write_flight(bag)
    mcap_path = bag / 'flight_0.mcap'
    raw = bytearray(mcap_path.read_bytes())
    summary_start = int.from_bytes(raw[-37 + 9:-37 + 17], 'little')  # from the footer
    assert raw[summary_start] == 0x03  # the summary opens with the schemas
    raw[summary_start + 40] ^= 0x20  # one letter of the first schema's text
    mcap_path.write_bytes(bytes(raw))
    with pytest.raises(BagError, match='summary section is corrupted'):
        open_bag(bag)
    with pytest.raises(BagError, match='summary CRC mismatch'):
        validate_bag(bag)
    assert repair_bag(bag) == 1209
    assert validate_bag(bag)['topics'] == dict(sorted(expected_counts().items()))


def test_sigkilled_writer_leaves_complete_chunks_that_repair_recovers(tmp_path):
    """Every chunk finished before a SIGKILL is readable and repair_bag recovers it."""
    bag = tmp_path / 'killed'
    code = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        sys.path.insert(0, {str(Path(__file__).parent)!r})
        from quad_ftc.bag import BagWriter
        from test_bag import TOPICS, flight
        with BagWriter({str(bag)!r}, TOPICS, metadata={{'scenario': 'killed'}},
                       chunk_size=8192) as writer:
            writer.set_custom_data('run', '42')
            for topic, ns, msg in flight(2000):
                writer.write(topic, ns, msg)
            print(writer.flushed_message_count, writer.message_count, flush=True)
            time.sleep(120)
    """)
    proc = subprocess.Popen([sys.executable, '-c', code], stdout=subprocess.PIPE, text=True)
    try:
        ready, _, _ = select.select([proc.stdout], [], [], 60)
        assert ready, 'the writer process printed nothing within 60 s'
        line = proc.stdout.readline()
        flushed, written = map(int, line.split())
        os.kill(proc.pid, signal.SIGKILL)
        assert proc.wait(timeout=10) == -signal.SIGKILL
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGKILL)
            proc.wait()
        proc.stdout.close()
    assert written == 1 + 3 * 2000 + 40
    assert 0 < flushed < written
    assert not (bag / 'metadata.yaml').exists()

    with pytest.raises(BagError, match='truncated.*quad-ftc bag repair'):
        open_bag(bag)
    with pytest.raises(BagError, match='metadata.yaml is missing'):
        validate_bag(bag)
    partial = open_bag(bag, allow_truncated=True)
    assert partial.truncated is True
    assert partial.message_count == flushed
    assert sum(1 for _ in partial.messages()) == flushed
    assert len(list(partial.decoded(['/odom']))) == partial.topics['/odom'].count > 0

    fixed = tmp_path / 'fixed'
    assert repair_bag(bag, fixed) == flushed
    summary = validate_bag(fixed)
    assert summary['messages'] == flushed
    reader = open_bag(fixed)
    assert reader.custom_data['scenario'] == 'killed' and reader.custom_data['run'] == '42'
    assert reader.custom_data['quad_ftc_repair'].startswith(f'{flushed} messages recovered')
    assert reader.topics['/fault'].qos == QosSpec('reliable', 'transient_local', 1)
    assert list(reader.messages()) == list(partial.messages())

    # In place: the directory itself becomes a valid bag.
    copy = tmp_path / 'copy'
    shutil.copytree(bag, copy)
    assert repair_bag(copy) == flushed
    assert sorted(p.name for p in copy.iterdir()) == ['killed_0.mcap', 'metadata.yaml']
    assert validate_bag(copy)['messages'] == flushed
    assert not (tmp_path / '.copy.repair-tmp').exists()


def test_complete_mcap_without_metadata_yaml_reads_from_rosbag2_record(tmp_path):
    """A closed mcap without metadata.yaml reads its metadata from the rosbag2 record."""
    bag = tmp_path / 'flight'
    write_flight(bag, n=50)
    (bag / 'metadata.yaml').unlink()
    reader = open_bag(bag)
    assert reader.metadata is None and reader.truncated is False
    assert reader.custom_data == {'scenario': 'hover', 'seed': '7', 'git_commit': '0123abc'}
    assert {n: t.count for n, t in reader.topics.items()} == expected_counts(50)
    with pytest.raises(BagError, match='metadata.yaml is missing'):
        validate_bag(bag)
    assert repair_bag(bag) == sum(expected_counts(50).values())
    assert validate_bag(bag)['messages'] == sum(expected_counts(50).values())


def test_custom_data_that_is_not_a_mapping_is_ignored_and_repair_keeps_the_records(tmp_path):
    """A metadata.yaml custom_data that is not a mapping reads as none; repair keeps the mcap's."""
    bag = tmp_path / 'flight'
    write_flight(bag, n=50)
    meta_path = bag / 'metadata.yaml'
    meta = load_yaml(meta_path.read_text())
    meta['rosbag2_bagfile_information']['custom_data'] = ['not', 'a', 'mapping']
    import yaml
    meta_path.write_text(yaml.safe_dump(meta))
    assert open_bag(bag).custom_data == {}
    assert repair_bag(bag) == sum(expected_counts(50).values())
    custom = open_bag(bag).custom_data
    assert {k: custom[k] for k in ('scenario', 'seed', 'git_commit')} == {
        'scenario': 'hover', 'seed': '7', 'git_commit': '0123abc'}
    assert validate_bag(bag)['messages'] == sum(expected_counts(50).values())


def test_truncated_file_with_metadata_yaml(tmp_path):
    """An mcap cut inside a chunk is reported truncated and its whole chunks recovered."""
    bag = tmp_path / 'flight'
    write_flight(bag)
    mcap_path = bag / 'flight_0.mcap'
    offset, length = chunk_spans(mcap_path)[3]
    with open(mcap_path, 'r+b') as f:
        f.truncate(offset + length // 3)  # cut inside chunk 3
    with pytest.raises(BagError, match='truncated'):
        open_bag(bag)
    with pytest.raises(BagError, match='truncated'):
        validate_bag(bag)
    partial = open_bag(bag, allow_truncated=True)
    assert 0 < partial.message_count < 1209
    assert repair_bag(bag) == partial.message_count


def test_not_a_bag_errors(tmp_path):
    """Missing paths, empty directories and junk files give one-line BagErrors."""
    with pytest.raises(BagError, match='bag not found') as err:
        open_bag(tmp_path / 'missing')
    assert '\n' not in str(err.value)
    empty = tmp_path / 'empty'
    empty.mkdir()
    with pytest.raises(BagError, match='not a bag'):
        open_bag(empty)
    with pytest.raises(BagError, match='not a bag'):
        validate_bag(empty)
    with pytest.raises(BagError, match='not a bag'):
        repair_bag(empty)
    junk = tmp_path / 'junk'
    junk.mkdir()
    (junk / 'junk_0.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(BagError, match='not an MCAP file'):
        open_bag(junk)
    listed = tmp_path / 'listed'
    write_flight(listed, n=5)
    (listed / 'listed_0.mcap').unlink()
    with pytest.raises(BagError, match='lists listed_0.mcap but .* is missing'):
        open_bag(listed)


def test_writer_errors(tmp_path):
    """Bad paths, types, topics, timestamps and custom_data are rejected clearly."""
    with pytest.raises(BagError, match='already exists'):
        BagWriter(tmp_path, TOPICS)
    with pytest.raises(BagError, match="unknown message type 'std_msgs/msg/Nope'"):
        BagWriter(tmp_path / 'a', [TopicSpec('/x', 'std_msgs/msg/Nope')])
    assert not (tmp_path / 'a').exists()  # nothing is left behind by a rejected call
    with pytest.raises(BagError, match='reliability'):
        TopicSpec('/x', 'std_msgs/msg/Header', QosSpec('sometimes'))
    with pytest.raises(BagError, match='declared twice'):
        BagWriter(tmp_path / 'b', [TOPICS[0], TOPICS[0]])
    with BagWriter(tmp_path / 'c', TOPICS) as writer:
        with pytest.raises(BagError, match="unknown topic '/nope'"):
            writer.write('/nope', 0, f64([1.0]))
        with pytest.raises(BagError, match='expected nav_msgs/msg/Odometry'):
            writer.write('/odom', 0, f64([1.0]))
        with pytest.raises(BagError, match='timestamp_ns'):
            writer.write('/cmd', -1, f64([1.0]))
        with pytest.raises(BagError, match='not a string'):
            writer.set_custom_data('k', 3)
        writer.write_raw('/cmd', np.int64(5), cdr('/cmd', f64([2.0])))
    assert validate_bag(tmp_path / 'c')['messages'] == 1
    with pytest.raises(BagError, match='closed'):
        writer.write('/cmd', 0, f64([1.0]))


def test_empty_bag_is_valid(tmp_path):
    """A bag without messages is valid and reads as empty."""
    with BagWriter(tmp_path / 'empty', TOPICS[:2]):
        pass
    summary = validate_bag(tmp_path / 'empty')
    assert summary['messages'] == 0 and summary['topics'] == {'/cmd': 0, '/odom': 0}
    info = load_yaml((tmp_path / 'empty' / 'metadata.yaml').read_text())
    assert info['rosbag2_bagfile_information']['starting_time'] == {
        'nanoseconds_since_epoch': 2**63 - 1}
    reader = open_bag(tmp_path / 'empty')
    assert reader.message_count == 0 and reader.start_ns is None
    assert list(reader.messages()) == []


def test_same_input_gives_identical_bytes(tmp_path):
    """Writing the same messages twice gives byte-identical files."""
    for run in ('one', 'two'):
        write_flight(tmp_path / run / 'flight')
    for name in ('flight_0.mcap', 'metadata.yaml'):
        one = (tmp_path / 'one' / 'flight' / name).read_bytes()
        two = (tmp_path / 'two' / 'flight' / name).read_bytes()
        assert one == two, name
    assert len(chunk_spans(tmp_path / 'one' / 'flight' / 'flight_0.mcap')) > 3


def test_zstd_chunks_round_trip(tmp_path):
    """zstd-compressed chunks validate and read back the same bytes."""
    msgs = list(flight(100))
    with BagWriter(tmp_path / 'z', TOPICS, compression='zstd') as writer:
        for topic, ns, msg in msgs:
            writer.write(topic, ns, msg)
    assert validate_bag(tmp_path / 'z')['messages'] == len(msgs)
    got = [data for _, _, data in open_bag(tmp_path / 'z').messages(['/odom'])]
    assert got == [cdr(t, m) for t, _, m in msgs if t == '/odom']


def test_custom_data_values_that_need_quoting_round_trip(tmp_path):
    """custom_data strings YAML would misread (numbers, booleans, colons) stay strings."""
    values = {'a_number': '123', 'a_bool': 'true', 'empty': '', 'colon': 'key: value',
              'hash': 'x #y', 'multi': 'line one\nline two', 'unicode': 'Nguyễn & Hồng',
              'spaces': '  padded ', 'null': '~', 'path': '/work/bags/case2', 'float': '1e-3'}
    with BagWriter(tmp_path / 'b', TOPICS[:1], metadata=values):
        pass
    assert open_bag(tmp_path / 'b').custom_data == values
    (tmp_path / 'b' / 'metadata.yaml').unlink()
    assert open_bag(tmp_path / 'b').custom_data == values  # from the rosbag2 record


def test_module_does_not_import_rclpy():
    """quad_ftc.bag is pure Python: importing and using it never loads rclpy."""
    code = ('import sys, tempfile, os\n'
            'from quad_ftc.bag import BagWriter, open_bag, TopicSpec\n'
            'd = os.path.join(tempfile.mkdtemp(), "b")\n'
            'BagWriter(d, [TopicSpec("/t", "std_msgs/msg/Header")]).close()\n'
            'open_bag(d)\n'
            'print(sorted(m for m in sys.modules if m.startswith(("rclpy", "rosidl"))))\n')
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(
        [str(ROOT)] + [p for p in os.environ.get('PYTHONPATH', '').split(os.pathsep) if p]))
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         env=env, timeout=60, check=True)
    assert out.stdout.strip() == '[]'


def test_split_by_duration_and_by_size_as_rosbag2_does(tmp_path):
    """NAME_k.mcap files of at most a duration or about a size, listed in metadata.yaml."""
    msgs = list(flight(400))
    for name, options in (('by_time', {'max_file_duration_ns': 200_000_000}),
                          ('by_size', {'max_file_bytes': 40_000, 'compression': 'lz4'})):
        with BagWriter(tmp_path / name, TOPICS, chunk_size=4096, **options) as writer:
            for topic, ns, msg in msgs:
                writer.write(topic, ns, msg)
        summary = validate_bag(tmp_path / name)
        assert summary['messages'] == len(msgs) and len(summary['files']) >= 4, name
        assert summary['files'] == [f'{name}_{k}.mcap' for k in range(len(summary['files']))]
        with open_bag(tmp_path / name) as reader:   # the same messages, in the same order
            assert [(t, ns) for t, ns, _ in reader.messages()] == [(t, ns) for t, ns, _ in msgs]
        info = load_yaml((tmp_path / name / 'metadata.yaml').read_text())
        entries = info['rosbag2_bagfile_information']['files']
        assert [e['path'] for e in entries] == summary['files']
        assert sum(e['message_count'] for e in entries) == len(msgs)
        if name == 'by_time':
            assert all(e['duration']['nanoseconds'] <= 200_000_000 for e in entries)
        else:   # past the size by one chunk and the rosbag2 record (then the summary)
            ends = [int.from_bytes((tmp_path / name / e['path']).read_bytes()[-28:-20],
                                   'little') for e in entries]   # the footer's summary_start
            assert all(40_000 <= end < 40_000 + 4096 + 4000 for end in ends[:-1]), ends
