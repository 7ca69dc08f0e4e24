"""The fast scoring path against rosbags and the per-tick loop it replaced, to the bit.

The scorer decodes CDR with array operations (quad_ftc/analysis/cdr.py), finds each MCAP
chunk's messages by walking its records (quad_ftc/bag) and builds the FlightLog without a
per-tick loop (quad_ftc/analysis/bag_log.py). Every value is compared with what rosbags
decodes and what the old loop built, on a real flight and on messages of every layout.
"""

import math
import shutil

from conftest import fly_short_case, short_case
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import breakup_chunk
import numpy as np
import pytest
from quad_ftc.analysis import cdr
from quad_ftc.analysis.bag_log import (flight_provenance, JOINT_ARRAYS, NEEDED, OPTIONAL,
                                       read_flight, read_topics, TOPIC_READS)
from quad_ftc.bag import (BagError, BagWriter, data_section, jazzy_typestore, open_bag,
                          TopicSpec)
from quad_ftc.core.control.position import AttitudeSetpoint
from quad_ftc.core.model import frames
from quad_ftc.core.score.metrics import scorecard
from quad_ftc.core.sim.flight_log import FlightLog
from quad_ftc.core.timing import stamp_to_s
from rosbags.serde import SerdeError

TS = jazzy_typestore()
T = TS.types
CASE = short_case('fast', duration_s=1.0, fault_onset_s=0.5, roll_step_s=0.2)
# Frame ids and joint names of every length modulo 8 (and a multi-byte one): each shifts the
# fields after it to another alignment.
NAMES = ['', 'a', 'od', 'map', 'odom', 'world', 'base_l', 'rotor_1', 'base_link',
         'motor_front_left', 'ünïcödé']


@pytest.fixture(scope='module')
def flight_bag(tmp_path_factory):
    """Fly one second (MASMC, a fault at 0.5 s) through the composed graph to a bag."""
    return fly_short_case(tmp_path_factory.mktemp('fast'), CASE)['masmc']


# -- the old implementation, kept as the reference -------------------------------------------

def _reference_flight(path):
    """Build the FlightLog as read_flight did before: rosbags objects, tick by tick."""
    per_topic = {t: {} for t in NEEDED + OPTIONAL}
    with open_bag(path) as bag:
        topics = [t for t in NEEDED + OPTIONAL if t in bag.topics]
        for topic, _, msg in bag.decoded(topics=topics):
            stamp = msg.header.stamp
            per_topic[topic][stamp.sec * 1_000_000_000 + stamp.nanosec] = msg
        custom = dict(bag.custom_data)
    states, commands = per_topic['/quad/state'], per_topic['/quad/rotor_cmd']
    ticks = sorted(t for t in states if t in commands)
    setpoint_stamps = sorted(s for s in per_topic['/quad/attitude_setpoint']
                             if s in per_topic['/quad/thrust_setpoint'])
    effectiveness = per_topic['/quad/rotor_effectiveness']
    internals = per_topic['/quad/attitude_controller/internals']
    rows = {name: [] for name in ('t', 'state', 'pos_ref', 'att_ref', 'forces', 'eff', 'tele')}
    held_eff = (1.0, 1.0, 1.0, 1.0)
    index = -1
    setpoint = reference = None
    for t_ns in ticks:
        while index + 1 < len(setpoint_stamps) and setpoint_stamps[index + 1] <= t_ns:
            index += 1
            stamp = setpoint_stamps[index]
            point = per_topic['/quad/attitude_setpoint'][stamp].points[0]
            r, w, a = (point.transforms[0].rotation, point.velocities[0].angular,
                       point.accelerations[0].angular)
            setpoint = AttitudeSetpoint(
                stamp_to_s(stamp), frames.quaternion_to_euler(r.x, r.y, r.z, r.w),
                (w.x, w.y, w.z), (a.x, a.y, a.z),
                per_topic['/quad/thrust_setpoint'][stamp].vector.z)
            tr = point.transforms[0].translation
            reference = (tr.x, tr.y, tr.z)
        odom = states[t_ns]
        p, o = odom.pose.pose.position, odom.pose.pose.orientation
        v, w = odom.twist.twist.linear, odom.twist.twist.angular
        rows['t'].append(stamp_to_s(t_ns))
        rows['state'].append(frames.odometry_to_state(
            (p.x, p.y, p.z, o.x, o.y, o.z, o.w, v.x, v.y, v.z, w.x, w.y, w.z)))
        rows['pos_ref'].append(reference)
        rows['att_ref'].append(setpoint.at(stamp_to_s(t_ns))[0])
        rows['forces'].append(tuple(commands[t_ns].effort))
        if t_ns in effectiveness:
            held_eff = tuple(effectiveness[t_ns].position)
        rows['eff'].append(held_eff)
        law = internals.get(t_ns)
        rows['tele'].append(tuple(law.position) + tuple(law.velocity) + tuple(law.effort)
                            if law is not None else (0.0,) * 9)
    tele = np.array(rows['tele'], dtype=np.float64).reshape(-1, 9)
    _, regulates_xy, _ = flight_provenance(custom)
    pos_ref, att_ref = np.array(rows['pos_ref']), np.array(rows['att_ref'])
    if regulates_xy is None:
        regulates_xy = bool(np.ptp(pos_ref[:, :2]) > 0.0 or np.any(att_ref[:, 1] != 0.0))
    return FlightLog(np.array(rows['t']), np.array(rows['state']), pos_ref, att_ref,
                     np.array(rows['forces']).reshape(-1, 4), np.array(rows['eff']),
                     tele[:, 0:3].copy(), tele[:, 3:6].copy(), tele[:, 6:9].copy(),
                     regulates_xy=regulates_xy)


def _assert_same_log(fast, reference):
    assert fast.regulates_xy == reference.regulates_xy
    for name in reference.array_fields():
        a, b = getattr(fast, name), getattr(reference, name)
        assert a.shape == b.shape and a.dtype == b.dtype, name
        assert np.array_equal(a.view(np.int64), b.view(np.int64)), name   # bits, NaN too
        assert a.flags['C_CONTIGUOUS'], name


# -- what rosbags says a message holds --------------------------------------------------------

def _expected_row(msgtype, msg, arrays=None, width=None):
    """(stamp [ns], row, usable) of a rosbags message, written out field by field."""
    stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
    if msgtype == cdr.ODOMETRY:
        pose, twist = msg.pose.pose, msg.twist.twist
        p, o = pose.position, pose.orientation
        return stamp, [p.x, p.y, p.z, o.x, o.y, o.z, o.w, twist.linear.x, twist.linear.y,
                       twist.linear.z, twist.angular.x, twist.angular.y, twist.angular.z], True
    if msgtype == cdr.VECTOR3_STAMPED:
        return stamp, [msg.vector.x, msg.vector.y, msg.vector.z], True
    if msgtype == cdr.JOINT_STATE:
        row = [float(v) for name in arrays for v in getattr(msg, name)]
        return (stamp, row, True) if len(row) == width else (stamp, [0.0] * width, False)
    if not msg.points or not msg.points[0].transforms or not msg.points[0].velocities \
            or not msg.points[0].accelerations:
        return stamp, [0.0] * 13, False
    point = msg.points[0]
    t, r = point.transforms[0].translation, point.transforms[0].rotation
    w, a = point.velocities[0].angular, point.accelerations[0].angular
    return stamp, [t.x, t.y, t.z, r.x, r.y, r.z, r.w, w.x, w.y, w.z, a.x, a.y, a.z], True


def _check_decode(msgtype, payloads, arrays=None, width=None, pad=()):
    """Decode ``payloads`` laid in one buffer (``pad`` bytes before each) both ways.

    ``arrays``: a JointState's (the fields the scorer reads from the others). Returns how
    many messages the vectorized path left to rosbags.
    """
    fields = arrays or next(f for t, f, _ in TOPIC_READS.values() if t == msgtype)
    width = next(w for t, _, w in TOPIC_READS.values() if t == msgtype) if width is None else width
    pieces, starts, ends, at = [], [], [], 0
    for i, payload in enumerate(payloads):
        gap = pad[i % len(pad)] if pad else 0
        pieces.append(b'\xa5' * gap + payload)
        starts.append(at + gap)
        at += gap + len(payload)
        ends.append(at)
    buffer = b''.join(pieces)
    calls = []

    def decode_message(data):
        calls.append(data)
        return TS.deserialize_cdr(data, msgtype)

    stamps, values, usable = cdr.Decoder(msgtype, fields, width, decode_message)(
        buffer, np.array(starts), np.array(ends))
    for i, payload in enumerate(payloads):
        stamp, row, ok = _expected_row(msgtype, TS.deserialize_cdr(payload, msgtype), arrays,
                                       width)
        assert stamps[i] == stamp, (msgtype, i)
        assert usable[i] == ok, (msgtype, i)
        expected = np.array(row, dtype=np.float64)
        assert np.array_equal(values[i].view(np.int64), expected.view(np.int64)), (msgtype, i)
    return len(calls)


# -- message builders -------------------------------------------------------------------------

def _header(rng, frame):
    sec = int(rng.integers(-2**31, 2**31))
    return T['std_msgs/msg/Header'](
        stamp=T['builtin_interfaces/msg/Time'](sec=sec, nanosec=int(rng.integers(0, 2**32))),
        frame_id=frame)


def _vec(rng):
    return T['geometry_msgs/msg/Vector3'](*rng.normal(size=3))


def _odometry(rng, frame, child):
    pose = T['geometry_msgs/msg/Pose'](T['geometry_msgs/msg/Point'](*rng.normal(size=3)),
                                       T['geometry_msgs/msg/Quaternion'](*rng.normal(size=4)))
    twist = T['geometry_msgs/msg/Twist'](_vec(rng), _vec(rng))
    return T['nav_msgs/msg/Odometry'](
        _header(rng, frame), child,
        T['geometry_msgs/msg/PoseWithCovariance'](pose, rng.normal(size=36)),
        T['geometry_msgs/msg/TwistWithCovariance'](twist, rng.normal(size=36)))


def _joint_state(rng, frame, names, sizes):
    return T['sensor_msgs/msg/JointState'](
        _header(rng, frame), list(names), *(rng.normal(size=n) for n in sizes))


def _trajectory(rng, frame, joints, points):
    """``points``: [(transforms, velocities, accelerations)] counts per point."""
    def twist():
        return T['geometry_msgs/msg/Twist'](_vec(rng), _vec(rng))
    made = [T['trajectory_msgs/msg/MultiDOFJointTrajectoryPoint'](
        [T['geometry_msgs/msg/Transform'](_vec(rng), T['geometry_msgs/msg/Quaternion'](
            *rng.normal(size=4))) for _ in range(n_t)],
        [twist() for _ in range(n_v)], [twist() for _ in range(n_a)],
        T['builtin_interfaces/msg/Duration'](sec=int(rng.integers(0, 9)), nanosec=7))
        for n_t, n_v, n_a in points]
    return T['trajectory_msgs/msg/MultiDOFJointTrajectory'](_header(rng, frame), list(joints),
                                                            made)


def _layouts(rng):
    """{msgtype: [messages]} covering every string length modulo 8 and sequence shape."""
    sizes = [(4, 4, 4), (0, 0, 4), (4, 0, 0), (3, 3, 3), (0, 0, 0), (9, 0, 0), (2, 5, 2),
             (1, 0, 3)]
    points = [[(1, 1, 1)], [(2, 1, 3)], [(1, 1, 1), (0, 2, 1)], [], [(0, 1, 1)], [(1, 0, 1)],
              [(1, 1, 0)], [(1, 1, 1), (1, 1, 1), (3, 0, 2)]]
    out = {cdr.ODOMETRY: [], cdr.VECTOR3_STAMPED: [], cdr.JOINT_STATE: [], cdr.TRAJECTORY: []}
    for i, frame in enumerate(NAMES):
        for j, child in enumerate(NAMES):
            out[cdr.ODOMETRY].append(_odometry(rng, frame, child))
            out[cdr.JOINT_STATE].append(_joint_state(
                rng, frame, NAMES[:(i + j) % 6], sizes[(i * 3 + j) % len(sizes)]))
            out[cdr.TRAJECTORY].append(_trajectory(
                rng, frame, NAMES[j:j + i % 4], points[(i + 2 * j) % len(points)]))
        out[cdr.VECTOR3_STAMPED].append(
            T['geometry_msgs/msg/Vector3Stamped'](_header(rng, frame), _vec(rng)))
    return out


# -- tests --------------------------------------------------------------------------------------

def test_array_frames_equal_the_scalar_conversions_to_the_bit():
    rng = np.random.default_rng(3)
    n = 20000
    states = np.column_stack([rng.normal(0, 3, (n, 3)), rng.uniform(-3.5, 3.5, (n, 3)),
                              rng.normal(0, 2, (n, 6))])
    states[:200, 4] = math.pi / 2 + rng.normal(0, 1e-10, 200)   # gimbal lock: the clamp
    fields = np.array([frames.state_to_odometry(tuple(s)) for s in states])
    fields[200:400, 3:7] *= rng.uniform(0.2, 2.0, (200, 1))     # not unit: asin clamps
    fields[400:410] = np.nan
    fields[410:420, 3:7] = np.inf
    fields[420] = -0.0
    got = frames.odometry_to_state_arrays(fields)
    want = np.array([frames.odometry_to_state(tuple(f)) for f in fields])
    assert np.array_equal(got.view(np.int64), want.view(np.int64))
    angles = np.column_stack(frames.quaternion_to_euler_arrays(*fields[:, 3:7].T))
    want = np.array([frames.quaternion_to_euler(*f[3:7]) for f in fields])
    assert np.array_equal(angles.view(np.int64), want.view(np.int64))


def test_every_layout_decodes_as_rosbags_decodes_it():
    rng = np.random.default_rng(7)
    for msgtype, msgs in _layouts(rng).items():
        little = [bytes(TS.serialize_cdr(m, msgtype)) for m in msgs]
        big = [bytes(TS.serialize_cdr(m, msgtype, little_endian=False)) for m in msgs[::5]]
        options = [(None, None)] if msgtype != cdr.JOINT_STATE else [
            (('effort',), 4), (('position',), 4), (JOINT_ARRAYS, 9), (('position',), 0)]
        for arrays, width in options:
            # Gaps of 0..7 bytes put payloads at every address residue.
            assert _check_decode(msgtype, little, arrays, width, pad=range(8)) == 0
            # Big-endian CDR is left to rosbags, message by message, mixed with the rest.
            mixed = [p for pair in zip(little, big) for p in pair]
            assert _check_decode(msgtype, mixed, arrays, width, pad=(3, 1)) == len(big)
    # Padding after the message (up to 3 bytes, as rmw may add) decodes on the fast path.
    msg = _odometry(rng, 'odom', 'base_link')
    padded = bytes(TS.serialize_cdr(msg, cdr.ODOMETRY)) + b'\0\0\0'
    assert _check_decode(cdr.ODOMETRY, [padded]) == 0
    assert _check_decode(cdr.ODOMETRY, []) == 0


def test_any_message_type_decodes_through_the_bags_own_schema(tmp_path):
    # An IMU is none of the scored types: the walk follows the definitions rosbags parses
    # from the bag's schema, frame ids of two lengths give two layouts, chunks of ~50 messages.
    rng, imu = np.random.default_rng(9), 'sensor_msgs/msg/Imu'
    fields = ('orientation', 'angular_velocity', 'linear_acceleration')
    msgs = [T[imu](_header(rng, 'imu_link' if k % 3 else 'x'),
                   T['geometry_msgs/msg/Quaternion'](*rng.normal(size=4)), rng.normal(size=9),
                   _vec(rng), rng.normal(size=9), _vec(rng), rng.normal(size=9))
            for k in range(300)]
    with BagWriter(tmp_path / 'imu', [TopicSpec('/imu', imu)], chunk_size=20_000) as bag:
        for k, msg in enumerate(msgs):
            bag.write('/imu', k, msg)
    with open_bag(tmp_path / 'imu') as bag:
        definitions = bag.definitions('/imu')
        assert definitions[imu] == TS.fielddefs[imu]
        decoder = cdr.Decoder(imu, fields, 10, None, definitions)   # no message left over
        chunks = [(buffer, spans['/imu']) for buffer, spans in bag.message_spans()]
        parts = [decoder(buffer, *span) for buffer, span in chunks]
    assert len(parts) >= 5 and len(decoder.layouts) == 2
    stamps, values, usable = (np.concatenate(p) for p in zip(*parts))
    want = [[m.orientation.x, m.orientation.y, m.orientation.z, m.orientation.w,
             *(getattr(getattr(m, f), a) for f in fields[1:] for a in 'xyz')] for m in msgs]
    assert usable.all() and np.array_equal(values, np.array(want))
    assert stamps.tolist() == [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs]
    with pytest.raises(ValueError, match='header.stamp.sec is int32, not float64'):
        cdr.Decoder(imu, ('header',), 2, None)(chunks[0][0], *chunks[0][1])
    vector = bytes(TS.serialize_cdr(_vec(rng), 'geometry_msgs/msg/Vector3'))
    with pytest.raises(ValueError, match='Vector3: no header.stamp'):
        cdr.Decoder('geometry_msgs/msg/Vector3', ('x',), 1, None)(vector, [0], [len(vector)])


def test_malformed_messages_are_left_to_rosbags_which_refuses_them():
    rng = np.random.default_rng(11)
    good = bytes(TS.serialize_cdr(_joint_state(rng, 'odom', ['rotor_1'], (1, 1, 1)),
                                  cdr.JOINT_STATE))
    name_at = 4 + 8 + 4 + 5 + 3 + 4   # the length of the first joint name
    bad = {
        'cut': good[:-8],
        'trailing bytes': good + bytes(8),
        'empty': b'',
        'encapsulation': b'\x00\x07' + good[2:],
        'name runs past the end': good[:name_at] + (10**6).to_bytes(4, 'little')
        + good[name_at + 4:],
        'no terminator': good[:name_at + 4 + 7] + b'x' + good[name_at + 4 + 8:],
    }
    for what, payload in bad.items():
        calls = []

        def decode_message(data, calls=calls):
            calls.append(data)
            return TS.deserialize_cdr(data, cdr.JOINT_STATE)

        with pytest.raises(SerdeError):
            cdr.Decoder(cdr.JOINT_STATE, ('effort',), 1, decode_message)(
                good + payload, np.array([0, len(good)]),
                np.array([len(good), len(good) + len(payload)]))
        assert calls == [payload], what   # the good one decoded on the fast path


def test_every_message_of_a_flight_decodes_as_rosbags_decodes_it(flight_bag):
    with open_bag(flight_bag) as bag:
        topics = [t for t in NEEDED + OPTIONAL if t in bag.topics]
        assert set(topics) == set(NEEDED + OPTIONAL)
        payloads = {t: [bytes(d) for _, _, d in bag.messages(t)] for t in topics}
    for topic in topics:
        msgtype, arrays, width = TOPIC_READS[topic]
        assert len(payloads[topic]) >= 100
        assert _check_decode(msgtype, payloads[topic], arrays, width, pad=(1, 6)) == 0, topic


def test_spans_hold_every_record_payload_in_file_order(flight_bag, tmp_path):
    cut = tmp_path / 'cut'
    shutil.copytree(flight_bag, cut)
    (cut / 'metadata.yaml').unlink()
    mcap = next(cut.glob('*.mcap'))
    mcap.write_bytes(mcap.read_bytes()[:mcap.stat().st_size * 2 // 3])
    for bag_path, truncated in ((flight_bag, False), (cut, True)):
        with open_bag(bag_path, allow_truncated=truncated) as bag:
            want = {}
            for topic, _, data in bag.messages():
                want.setdefault(topic, []).append(bytes(data))
            got = {}
            for buffer, spans in bag.message_spans():
                for topic, (starts, ends) in spans.items():
                    got.setdefault(topic, []).extend(
                        bytes(buffer[s:e]) for s, e in zip(starts, ends))
            assert got == want, bag_path.name


@pytest.mark.parametrize('which', ['flight', 'foreign'])
def test_chunk_positions_equal_mcaps_parse(flight_bag, tmp_path, which):
    bag = flight_bag if which == 'flight' else _foreign_bag(
        tmp_path / 'foreign', np.random.default_rng(1), '')
    mcap = next(bag.glob('*.mcap'))
    buf = data_section.map_file(mcap)
    schemas, channels = {}, {}
    checked = 0
    for offset, record, _ in data_section.walk(buf, mcap.name, len(buf), {}, {}):
        if not isinstance(record, Chunk):
            continue
        data = bytes(data_section.open_chunk(record, 'chunk'))
        messages = [r for r in breakup_chunk(record) if isinstance(r, Message)]   # mcap's
        found = data_section.chunk_positions(data, 'chunk', schemas, channels)
        assert found[1].tolist() == [msg.channel_id for msg in messages]
        assert [data[o + 31:o + 9 + n] for o, n in zip(found[0], found[2])] == \
            [msg.data for msg in messages]
        # A record cut short, or a length running past the chunk: one line naming the chunk.
        with pytest.raises(BagError, match='chunk: '):
            data_section.chunk_positions(data[:-1], 'chunk', schemas, channels)
        checked += 1
    assert checked >= (1 if which == 'flight' else 10)


def test_read_flight_equals_the_per_tick_loop_on_a_real_flight(flight_bag, vehicle):
    flight = read_flight(flight_bag)
    reference = _reference_flight(flight_bag)
    _assert_same_log(flight.log, reference)
    assert flight.case_name == 'fast' and flight.controller_name == 'masmc'
    assert len(flight.log) == 500 and np.any(flight.log.effectiveness[:, 1] < 1.0)
    card = scorecard(flight.log, vehicle, 'fast', 'masmc', has_network=True)
    assert card == scorecard(reference, vehicle, 'fast', 'masmc', has_network=True)


def _foreign_bag(path, rng, compression, with_internals=True, cmd_sizes=(0, 4, 4),
                 first_rotor_cmd=1):
    """Write a bag as another stack would record these topics with ``ros2 bag record``.

    Other frame ids and joint names (other alignments), wall-clock stamps (beyond 2**53 ns),
    a state published twice for one tick (the second one counts), effectiveness on a few
    ticks only, internals missing on some, setpoints every 5 ticks from the second tick.
    """
    names = NEEDED + (OPTIONAL if with_internals else ())
    topics = [TopicSpec(t, TOPIC_READS[t][0]) for t in names]
    start_ns = 1_734_000_000 * 10**9 + 123
    with BagWriter(path, topics, chunk_size=20_000, compression=compression) as bag:
        for k in range(300):
            t_ns = start_ns + k * 2_000_000

            def header(frame):
                return T['std_msgs/msg/Header'](
                    stamp=T['builtin_interfaces/msg/Time'](sec=t_ns // 10**9,
                                                           nanosec=t_ns % 10**9),
                    frame_id=frame)
            if k % 5 == 1:
                traj = _trajectory(rng, 'map', ['base_link_frd'], [(1, 1, 1)])
                traj.header = header('map')
                bag.write('/quad/attitude_setpoint', t_ns, traj)
                bag.write('/quad/thrust_setpoint', t_ns, T['geometry_msgs/msg/Vector3Stamped'](
                    header('base_link_frd'), _vec(rng)))
            for _ in range(2 if k == 40 else 1):
                odom = _odometry(rng, 'map', 'base_link_frd')
                odom.header = header('map')
                bag.write('/quad/state', t_ns, odom)
            if k % 37 == 0:
                eff = _joint_state(rng, '', ['m1', 'm2', 'm3', 'm4'], (4, 0, 0))
                eff.header = header('')
                bag.write('/quad/rotor_effectiveness', t_ns, eff)
            cmd = _joint_state(rng, 'fcu', ['motor_front', 'motor_right', 'motor_back',
                                            'motor_left'], cmd_sizes)
            cmd.header = header('fcu')
            if k >= first_rotor_cmd:   # tick 0 has no setpoint yet: it must not be a tick
                bag.write('/quad/rotor_cmd', t_ns, cmd)
            if with_internals and k % 7:
                law = _joint_state(rng, 'x', ['r', 'p', 'y'], (3, 3, 3))
                law.header = header('x')
                bag.write('/quad/attitude_controller/internals', t_ns, law)
    return path


@pytest.mark.parametrize('compression', ['', 'zstd', 'lz4'])
def test_read_flight_equals_the_per_tick_loop_on_a_foreign_bag(tmp_path, compression):
    rng = np.random.default_rng(5)
    bag = _foreign_bag(tmp_path / 'foreign', rng, compression)
    flight = read_flight(bag)
    _assert_same_log(flight.log, _reference_flight(bag))
    assert len(flight.log) == 299 and flight.controller_name in ('masmc', 'nasmc')
    assert flight.log.t_s[0] > 2**53 / 1e9   # the exact conversion of large stamps
    rows, _, _, _ = read_topics(bag)
    assert len(rows['/quad/state'].stamps_ns) == 300   # one per stamp, the last kept


def test_a_bag_without_internals_scores_with_zero_telemetry(tmp_path):
    bag = _foreign_bag(tmp_path / 'no_internals', np.random.default_rng(2), '',
                       with_internals=False)
    flight = read_flight(bag)
    assert not np.any(flight.log.surface) and not np.any(flight.log.fault_estimate)
    assert flight.controller_name == 'nasmc' and not flight.has_network


def test_a_bag_the_scorer_cannot_use_is_named_in_one_line(tmp_path):
    rng = np.random.default_rng(4)
    early = _foreign_bag(tmp_path / 'early', rng, '', first_rotor_cmd=0)
    with pytest.raises(BagError, match=r'early: tick 1.734e\+09 s has no attitude setpoint'):
        read_flight(early)
    three = _foreign_bag(tmp_path / 'three', rng, '', cmd_sizes=(4, 4, 3))
    with pytest.raises(BagError, match='rotor_cmd at .* expected 4 effort values'):
        read_flight(three)


def test_a_chunk_hidden_by_a_damaged_opcode_is_an_error(flight_bag, tmp_path):
    damaged = tmp_path / 'damaged'
    shutil.copytree(flight_bag, damaged)
    mcap = next(damaged.glob('*.mcap'))
    buf = data_section.map_file(mcap)
    offset = next(o for o, record, _ in data_section.walk(buf, mcap.name, len(buf), {}, {})
                  if isinstance(record, Chunk))
    del buf
    data = bytearray(mcap.read_bytes())
    data[offset] = 0x7F   # an unknown opcode: the reader skips the record
    mcap.write_bytes(bytes(data))
    with pytest.raises(BagError, match='messages found, the summary counts'):
        read_flight(damaged)


def test_scoring_loads_no_typestore_rclpy_numba_or_the_mcap_writer(flight_bag):
    import subprocess
    import sys

    # The whole `quad-ftc score` command: numba (0.2-0.3 s to import) only loads when a
    # kernel is called, and scoring calls none; the CDR walk reads the bag's own schemas
    # (rosbags parses them), not rosbags' Jazzy typestore (0.09 s to load).
    code = ('import sys; from quad_ftc.cli import main; '
            f'main(["score", {str(flight_bag)!r}]); '
            'print(sorted(m for m in sys.modules if m.split(".")[0] in '
            '("rclpy", "matplotlib", "numba") or m in ("mcap.writer", '
            '"rosbags.typesys.stores.ros2_jazzy")))')
    out = subprocess.run([sys.executable, '-c', code], check=True, capture_output=True,
                         text=True).stdout
    assert out.strip().splitlines()[-1] == '[]'


def test_a_wrong_message_index_changes_nothing(flight_bag, tmp_path):
    # Message indexes lie outside the chunk CRC: the reader does not use them.
    damaged = tmp_path / 'index'
    shutil.copytree(flight_bag, damaged)
    mcap = next(damaged.glob('*.mcap'))
    with open(mcap, 'rb') as f:   # the first message index record, from the chunk index
        offset = min(make_reader(f).get_summary().chunk_indexes[0].message_index_offsets
                     .values())
    data = bytearray(mcap.read_bytes())
    data[offset + 9 + 6 + 8] ^= 0x08   # the first indexed record offset, moved by 8 bytes
    mcap.write_bytes(bytes(data))
    with open_bag(flight_bag) as good, open_bag(damaged) as bad:
        assert list(bad.records()) == list(good.records())
    _assert_same_log(read_flight(damaged).log, read_flight(flight_bag).log)
