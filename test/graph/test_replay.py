"""quad-ftc replay and the bag_replay node: a real flight's bag, real processes, rclpy readers.

Timing is measured against the schedule the replay prints (``bag_ns=B at monotonic_ns=W``):
CLOCK_MONOTONIC is one clock for every process on the machine, so a message logged at bag
time t in pass p is due at ``W + (t - B + p * span) / rate`` and its lateness is what this
process's callback sees minus that. The bounds, from what goes into a lateness: sleep
overshoot (~0.1 ms), one publish and loopback UDP delivery (~0.3 ms), the time this
process's executor takes to reach the callback, and at 20x the replayer's own backlog (a
Python publisher at ~15 000 messages/s on 2 shared cores). Measured on this 2-core machine
with other work running: median lateness 0.1 to 0.9 ms at every rate, 95th percentile
0.4 to 5 ms; with a CPU hog added the 95th percentile reached 110 ms (this process's
executor starved for a while), the median stayed under 1 ms. With the machine shared far
beyond that (load average 9 on 2 cores: three other test suites), stalls of up to 0.8 s:
the 1x replay's median 15 ms and 95th percentile 0.6 s, the 20x replay's (6 000 messages a
second) 38 ms and 0.4 s, and a rate estimated from the two halves' medians 7-12 % off: a
stall moves medians. Asserted:

* never early by more than the replayer's MIN_WAIT_S (0.2 ms) plus 0.1 ms;
* no systematic delay: the earliest message is at most 2 ms late;
* the rate: the lower envelope, the earliest arrival among the first and among the last
  quarter of the messages, moves by at most 2 % of the time between them (a stall only
  delays messages, so it moves a quarter's minimum only if it lasts the whole quarter);
* only as a gross check (a replayer that sends in bursts), as the shared machine's stalls
  move it: median <= 100 ms (the worst seen here, with a CPU hog on top of that load:
  43 ms; the 95th percentile then reached 0.9 s and is not asserted).

These hold whatever the load; the figures are printed (``-s``) for the record.

The maximum is not bounded: a datagram lost on loopback waits for the replayer's next
heartbeat (every 100 ms with the launcher's Fast DDS profile; Fast DDS's own default is 3 s),
and on a loaded machine this process may be starved for longer still.
"""

from contextlib import contextmanager
import os
from pathlib import Path
import re
import signal
import struct
import subprocess
import sys
import threading
import time

from conftest import fly_short_case, short_case
import pytest
from quad_ftc.bag import BagError, BagWriter, open_bag, TopicSpec
from quad_ftc.cli import main
from quad_ftc.core.config.parse import ConfigError
from quad_ftc.graph.replay import (clock_cdr, clock_times_ns, load_plan, plan_replay,
                                   ReplayOptions, Schedule)
from quad_ftc.graph.topics import recorded_in
from quad_ftc.launcher import executable, ros_environment

pytestmark = pytest.mark.graph

CASE = short_case('replay', duration_s=2.0, fault_onset_s=1.0, roll_step_s=0.5)
NS = 1_000_000_000
MIN_WAIT_MS = 0.2


@pytest.fixture(scope='module')
def bag(tmp_path_factory):
    """Fly a 2 s flight (a rotor fault at 1 s) in this process; return its bag."""
    return fly_short_case(tmp_path_factory.mktemp('replay'), CASE)['masmc']


@pytest.fixture(scope='module')
def recorded(bag):
    """Read the bag's messages per topic, in log-time order: {topic: [(t_ns, bytes)]}."""
    with open_bag(bag) as reader:
        out = {name: [] for name in reader.topics}
        for topic, t_ns, data in reader.messages():
            out[topic].append((t_ns, bytes(data)))
    for messages in out.values():
        messages.sort(key=lambda m: m[0])
    return out


# -- the replay process ------------------------------------------------------------------

class Replay:
    """A replay subprocess (its own session), its output collected by a thread."""

    def __init__(self, argv, env):
        self.proc = subprocess.Popen(argv, env=env, stdin=subprocess.DEVNULL,
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, start_new_session=True)
        self.lines = []
        self.reader = threading.Thread(target=self._read, daemon=True)
        self.reader.start()

    def _read(self):
        for line in self.proc.stdout:
            self.lines.append(line.rstrip('\n'))

    @property
    def output(self):
        """Everything printed so far."""
        return '\n'.join(self.lines)

    def schedule(self):
        """Parse the printed schedule: (bag_ns, monotonic_ns, span_ns)."""
        found = re.search(r'bag_ns=(\d+) at monotonic_ns=(\d+), span_ns=(\d+)', self.output)
        assert found, self.output
        return tuple(int(v) for v in found.groups())

    def interrupt(self):
        """Send SIGINT (Ctrl-C) to the replay, by its PID."""
        os.kill(self.proc.pid, signal.SIGINT)

    def wait(self, timeout_s=30.0):
        """Wait for the exit and the last output; return the exit status."""
        try:
            code = self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            raise AssertionError(f'the replay did not exit in {timeout_s:g} s; it printed:\n'
                                 f'{self.output}') from None
        self.reader.join(timeout=5.0)
        return code


@contextmanager
def replaying(domain_id, *args, cli=False):
    """Run ``bag_replay`` (or ``quad-ftc replay`` when ``cli``); always end it, by PID."""
    env = ros_environment(domain_id)
    env['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    if cli:
        argv = [sys.executable, '-m', 'quad_ftc.cli', 'replay', *args]
    else:
        argv = executable('bag_replay') + ['--ros-args', *args]
    replay = Replay(argv, env)
    try:
        yield replay
    finally:
        if replay.proc.poll() is None:
            os.kill(replay.proc.pid, signal.SIGKILL)
            replay.proc.wait()


# -- this process's readers --------------------------------------------------------------

# The launcher's transport (loopback UDP) for this process's reader too, with the largest
# socket receive buffer Linux allows here without privileges (net.core.rmem_max, 4 MiB):
# with the default 208 KiB a stall of this process on a loaded machine overflows it, and a
# lost datagram holds every later message of its topic until the replayer's next heartbeat
# repairs it, which is the harness's delay, not the replay's.
LISTENER_PROFILE = """<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="quad_ftc_replay_test_listener" is_default_profile="true">
    <rtps>
      <defaultUnicastLocatorList>
        <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
      </defaultUnicastLocatorList>
      <listenSocketBufferSize>{size}</listenSocketBufferSize>
    </rtps>
  </participant>
</profiles>
"""


def _rmem_max():
    try:
        return int(Path('/proc/sys/net/core/rmem_max').read_text())
    except (OSError, ValueError):
        return 4 * 1024 * 1024


class Listener:
    """An rclpy node in this process with raw subscriptions, spun from the test's thread."""

    def __init__(self, profile_file, use_sim_time=False):
        import rclpy
        from rclpy.experimental import EventsExecutor
        from rclpy.parameter import Parameter
        self.rclpy = rclpy
        self.context = rclpy.Context()
        saved = os.environ.get('FASTRTPS_DEFAULT_PROFILES_FILE')
        os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(profile_file)
        try:
            rclpy.init(args=[], context=self.context,
                       signal_handler_options=rclpy.signals.SignalHandlerOptions.NO)
            self.node = rclpy.create_node(
                'replay_listener', context=self.context,
                parameter_overrides=[Parameter('use_sim_time', value=use_sim_time)])
        finally:
            if saved is None:
                os.environ.pop('FASTRTPS_DEFAULT_PROFILES_FILE', None)
            else:
                os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = saved
        self.executor = EventsExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.received = {}   # topic -> [(receive monotonic ns, bytes)]

    def subscribe(self, topic, msgtype, durability='volatile', depth=None, key=None):
        """Subscribe raw: reliable, keep all (or keep last ``depth``), into received[key]."""
        from quad_ftc.ros.common import message_class
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        qos = QoSProfile(
            history=HistoryPolicy.KEEP_LAST if depth else HistoryPolicy.KEEP_ALL,
            depth=depth or 1000, reliability=ReliabilityPolicy.RELIABLE,
            durability=(DurabilityPolicy.TRANSIENT_LOCAL if durability == 'transient_local'
                        else DurabilityPolicy.VOLATILE))
        got = self.received.setdefault(key or topic, [])

        def on_message(data):
            got.append((time.monotonic_ns(), bytes(data)))
        return self.node.create_subscription(message_class(msgtype), topic, on_message, qos,
                                             raw=True)

    def spin_until(self, done, timeout_s, what, replay=None):
        """Spin until ``done()``; fail naming ``what`` (and the replay's output) on timeout."""
        deadline = time.monotonic() + timeout_s
        while not done():
            if time.monotonic() > deadline:
                counts = {t: len(v) for t, v in self.received.items()}
                raise AssertionError(
                    f'waited {timeout_s:g} s for {what}; received {counts}' +
                    (f'; the replay printed:\n{replay.output}' if replay else ''))
            self.executor.spin_once(timeout_sec=0.005)

    def drain(self):
        """Run the callbacks of every message already here, until one spin brings none.

        Called once the replay has exited or said it is holding: it does so only after every
        reliable reader acknowledged every message, so all of them are here, queued.
        """
        while True:
            before = sum(len(v) for v in self.received.values())
            self.executor.spin_once(timeout_sec=0.01)
            if sum(len(v) for v in self.received.values()) == before:
                return

    def close(self):
        """Destroy the node and shut its context down."""
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


@pytest.fixture(scope='module')
def listener_profile(tmp_path_factory):
    """Write the listener's Fast DDS profile; return its path."""
    path = tmp_path_factory.mktemp('fastdds') / 'listener.xml'
    path.write_text(LISTENER_PROFILE.format(size=min(_rmem_max(), 4 * 1024 * 1024)))
    return path


@contextmanager
def listening(profile_file, use_sim_time=False):
    """Make a Listener, always closed."""
    listener = Listener(profile_file, use_sim_time)
    try:
        yield listener
    finally:
        listener.close()


def subscribe_all(listener, bag_path):
    """Subscribe to every topic of the bag (and /clock), volatile, keep all."""
    with open_bag(bag_path) as reader:
        types = {name: info.msgtype for name, info in reader.topics.items()}
    types.setdefault('/clock', 'rosgraph_msgs/msg/Clock')
    for name, msgtype in types.items():
        listener.subscribe(name, msgtype)


def clock_ns(data):
    """Bag time of a serialized rosgraph_msgs/Clock."""
    sec, nanosec = struct.unpack_from('<iI', data, 4)
    return sec * NS + nanosec


def run_to_end(listener, replay, expected_counts, timeout_s=60.0):
    """Spin until the replay exits and everything expected has arrived; return the code."""
    def complete():
        return replay.proc.poll() is not None and all(
            len(listener.received.get(t, ())) >= n for t, n in expected_counts.items())
    listener.spin_until(complete, timeout_s, 'the replay to exit and every message expected',
                        replay)
    listener.drain()   # a duplicate, if the replay sent one, is here too
    return replay.wait()


# -- timing ------------------------------------------------------------------------------

def lateness_ms(replay, rate, timed):
    """Return [(due [ms after the start], lateness [ms])] of ``timed``, in due order.

    ``timed`` is [(receive ns, bag t_ns, pass)]; lateness is against the printed schedule.
    """
    bag0_ns, wall0_ns, span_ns = replay.schedule()
    due = [(wall0_ns + round((t_ns - bag0_ns + p * span_ns) / rate), recv_ns)
           for recv_ns, t_ns, p in timed]
    return sorted(((due_ns - wall0_ns) / 1e6, (recv_ns - due_ns) / 1e6)
                  for due_ns, recv_ns in due)


def assert_summary_rate(replay, rate, timing):
    """Check the summary's wall time and achieved rate against what arrived here.

    The replay's wall time ends when it published its last message, so it is the
    schedule's (bag time / rate) plus that message's lateness; which is at most what this
    process saw (it got the message after it went out). The achieved rate is bag time over
    that wall time: on a short pass one late last message moves it (0.1x over 0.38 s: 9 ms
    late made it 0.0977x), so it is checked against its own definition, not against the
    rate asked.
    """
    found = re.search(r'in ([\d.]+) s wall for ([\d.]+) s of bag time', replay.output)
    assert found, replay.output
    wall_s, bag_s = float(found.group(1)), float(found.group(2))
    last_late_s = timing[-1][1] / 1e3
    assert -0.002 <= wall_s - bag_s / rate <= max(last_late_s, 0.0) + 0.002, (
        wall_s, bag_s, last_late_s, replay.output)
    assert achieved_rate(replay) == pytest.approx(bag_s / wall_s, rel=0.005), replay.output


def achieved_rate(replay):
    """Return the achieved rate the replay's summary states."""
    found = re.search(r'achieved rate ([\d.]+)x', replay.output)
    assert found, replay.output
    return float(found.group(1))


def quantile(values, q):
    """Return the nearest-rank quantile ``q`` of ``values``."""
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(q * len(ordered)))]


def assert_on_time(timing, median_ms=100.0):
    """Check the bounds of the module docstring; return the figures (for the report)."""
    late_ms = [late for _, late in timing]
    # The rate, from the lower envelope: the earliest arrival among the first and among the
    # last quarter of the messages (by due time). A stall only delays messages, so a
    # minimum moves only if the whole quarter was stalled; a wrong rate moves the last
    # quarter's minimum by rate error x the time between the quarters.
    quarter = max(1, len(timing) // 4)
    first, last = timing[:quarter], timing[-quarter:]
    span_ms = quantile([d for d, _ in last], 0.5) - quantile([d for d, _ in first], 0.5)
    drift_ms = min(late for _, late in last) - min(late for _, late in first)
    figures = {'n': len(late_ms), 'min_ms': min(late_ms), 'median_ms': quantile(late_ms, 0.5),
               'p95_ms': quantile(late_ms, 0.95), 'max_ms': max(late_ms),
               'rate_error': drift_ms / span_ms if span_ms > 0 else 0.0,
               'wall_s': (timing[-1][0] - timing[0][0]) / 1e3}
    text = ', '.join(f'{k} {v:.4g}' if isinstance(v, float) else f'{k} {v}'
                     for k, v in figures.items())
    print('timing:', text)
    assert figures['min_ms'] >= -(MIN_WAIT_MS + 0.1), text
    assert figures['min_ms'] <= 2.0, text   # no offset: some message comes on time
    assert figures['median_ms'] <= median_ms, text
    assert abs(figures['rate_error']) <= 0.02, text
    return figures


LATCHED_TOPICS = {t.name for t in recorded_in('masmc') if t.qos.durability == 'transient_local'}


def from_start(recorded, topic, start_ns):
    """Return what a replay from ``start_ns`` sends on ``topic``: [(due bag t_ns, bytes)].

    The messages logged from the start on, preceded on a latched topic by its value in
    force at the start (its last message before it), which goes out at the start.
    """
    expected = [(t, d) for t, d in recorded[topic] if t >= start_ns]
    before = [d for t, d in recorded[topic] if t < start_ns]
    if topic in LATCHED_TOPICS and before:
        expected.insert(0, (start_ns, before[-1]))
    return expected


def on_the_wire(data):
    """Return ``data`` as a reader in another process gets it: padded to 4 bytes.

    Fast DDS sends a serialized payload padded with zeros to a multiple of 4 bytes and a
    remote raw reader gets the padding too (measured: a 70-byte DiagnosticArray arrives as
    72 bytes, encapsulation options still 0); a reader in the writer's own process gets the
    exact bytes. The fixture's bag is recorded in one process, so its odd-length messages
    (the plant's status) are the exact ones.
    """
    return bytes(data) + b'\0' * (-len(data) % 4)


def matched(listener, recorded, topics, start_ns=0):
    """Check each topic arrived as the bag has it from ``start_ns``, once, in order.

    Returns [(receive ns, t_ns, pass 0)] for the timing.
    """
    timed = []
    for topic in topics:
        expected = from_start(recorded, topic, start_ns)
        got = listener.received.get(topic, [])
        assert len(got) == len(expected), (topic, len(got), len(expected))
        assert [d for _, d in got] == [on_the_wire(d) for _, d in expected], topic
        timed += [(recv_ns, t_ns, 0) for (recv_ns, _), (t_ns, _) in zip(got, expected)]
    return timed


# -- the pure part -----------------------------------------------------------------------

def test_schedule_maps_bag_time_to_wall_time_and_back():
    schedule = Schedule(start_ns=1 * NS, span_ns=2 * NS, rate=4.0, wall0_ns=100 * NS)
    assert schedule.wall_ns(1 * NS) == 100 * NS
    assert schedule.wall_ns(3 * NS) == 100 * NS + NS // 2
    assert schedule.wall_ns(1 * NS, pass_index=1) == 100 * NS + NS // 2
    for t_ns, p in ((1 * NS, 0), (2_500_000_000, 0), (1_250_000_000, 3)):
        assert schedule.bag_ns(schedule.wall_ns(t_ns, p)) == (p, t_ns)
    assert clock_times_ns(0, 25, 10) == [0, 10, 20, 25]
    assert clock_times_ns(0, 20, 10) == [0, 10, 20]
    assert clock_times_ns(0, 20, 0) == []


def test_plan_selects_topics_and_start_and_generates_the_clock(bag, recorded):
    with open_bag(bag) as reader:
        plan = plan_replay(reader, ReplayOptions(str(bag), start_s=1.5,
                                                 topics=('/quad/state', '/clock')))
    assert set(plan.topics) == {'/quad/state', '/clock'}
    times = [t for t, topic, _ in plan.events if topic == '/quad/state']
    assert times == [t for t, _ in recorded['/quad/state'] if t >= 1_500_000_000]
    # A latched topic starts from its value in force: the fault state the flight was in.
    with open_bag(bag) as reader:
        latched = plan_replay(reader, ReplayOptions(
            str(bag), start_s=1.5, topics=('/quad/fault_injector/status',), clock_hz=0))
    status = [(t, d) for t, topic, d in latched.events]
    assert status == from_start(recorded, '/quad/fault_injector/status', 1_500_000_000)
    assert status[0][0] == 1_500_000_000 and status[0][1] == [
        d for t, d in recorded['/quad/fault_injector/status'] if t < 1_500_000_000][-1]
    clock = [(t, d) for t, topic, d in plan.events if topic == '/clock']
    # Generated on the 10 ms grid from the start, plus the bag's end: not the recorded one.
    assert [t for t, _ in clock] == clock_times_ns(1_500_000_000, 1_998_000_000, 10_000_000)
    assert all(clock_cdr(t) == d for t, d in clock)
    assert [t for t, _ in recorded['/clock'] if t >= 1_500_000_000] != [t for t, _ in clock]
    # The same bytes rclpy would make: the recorded /clock messages are equal to ours.
    assert all(clock_cdr(t) == d for t, d in recorded['/clock'])
    assert plan.events == sorted(plan.events, key=lambda e: (e[0], e[1] != '/clock'))
    # Recorded QoS: the fault status latched (keep last 1), the effectiveness a stream.
    with open_bag(bag) as reader:
        plan = plan_replay(reader, ReplayOptions(str(bag), clock_hz=0))
    msgtype, qos = plan.topics['/quad/fault_injector/status']
    assert (msgtype, qos.reliability, qos.durability, qos.depth) == (
        'diagnostic_msgs/msg/DiagnosticArray', 'reliable', 'transient_local', 1)
    msgtype, qos = plan.topics['/quad/rotor_effectiveness']
    assert (msgtype, qos.reliability, qos.durability, qos.depth) == (
        'sensor_msgs/msg/JointState', 'reliable', 'volatile', 1000)
    assert plan.counts['/clock'] == len(recorded['/clock'])   # clock off: the recorded one
    # At 20x a volatile topic's history is 20 times deeper (the same lag in wall time); a
    # latched one keeps its recorded depth (late joiners get what they got live).
    with open_bag(bag) as reader:
        plan = plan_replay(reader, ReplayOptions(str(bag), rate=20.0))
    assert plan.topics['/quad/state'][1].depth == 20_000
    assert plan.topics['/clock'][1].depth == 20_000
    assert plan.topics['/quad/rotor_effectiveness'][1].depth == 20_000
    assert plan.topics['/quad/fault_injector/status'][1].depth == 1
    assert set(plan.topics) == {t.name for t in recorded_in('masmc')}


def test_bad_options_are_one_line_errors(bag, tmp_path):
    with pytest.raises(ConfigError, match=r'^--rate 50: expected 0.1 to 20'):
        load_plan(ReplayOptions(str(bag), rate=50.0), {'rate': '--rate'})
    with pytest.raises(ConfigError, match=r'^start_s 3: beyond the end of .*1.998 s long'):
        load_plan(ReplayOptions(str(bag), start_s=3.0))
    with pytest.raises(ConfigError, match=r'^topics: /nope is not in '):
        load_plan(ReplayOptions(str(bag), topics=('/nope',)))
    with pytest.raises(BagError, match='bag not found'):
        load_plan(ReplayOptions(str(tmp_path / 'missing')))


# -- the command line --------------------------------------------------------------------

@pytest.mark.parametrize('args, words', [
    (['--rate', '0'], ['--rate 0', '0.1 to 20']),
    (['--rate', '50'], ['--rate 50', '0.1 to 20']),
    (['--start', '2.5'], ['--start 2.5', 'beyond the end', '1.998 s long']),
    (['--start', '-1'], ['--start -1', '>= 0']),
    (['--topics', '/quad/state', '/quad/nope'], ['--topics', '/quad/nope', 'is not in']),
    (['--clock-hz', '-5'], ['--clock-hz -5']),
])
def test_cli_bad_input_exits_2_with_one_line(bag, capfd, args, words):
    assert main(['replay', str(bag), *args]) == 2
    captured = capfd.readouterr()
    err = captured.err.strip()
    assert len(err.splitlines()) == 1 and 'Traceback' not in captured.err, err
    assert err.startswith('quad-ftc: error: ')
    for word in words:
        assert word in err, err


def test_not_a_bag_exits_2_with_one_line(tmp_path, capfd):
    (tmp_path / 'empty').mkdir()
    (tmp_path / 'text.txt').write_text('not a bag')
    for path, word in ((tmp_path / 'empty', 'not a bag'), (tmp_path / 'text.txt', 'not a bag'),
                       (tmp_path / 'nope', 'bag not found')):
        assert main(['replay', str(path)]) == 2
        err = capfd.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and word in err and str(path) in err, err


def test_the_node_refuses_a_bad_rate_in_one_line(bag, domain_id):
    with replaying(domain_id, '-p', f'bag:={bag}', '-p', 'rate:=50') as replay:
        assert replay.wait() == 2
    assert replay.lines == ['[bag_replay] error: rate 50: expected 0.1 to 20 (bag seconds per '
                            'wall second)'], replay.output


def test_an_empty_bag_is_refused(tmp_path, capfd):
    with BagWriter(tmp_path / 'empty_bag', [TopicSpec('/chatter', 'std_msgs/msg/String')]):
        pass
    assert main(['replay', str(tmp_path / 'empty_bag')]) == 2
    assert 'no messages to replay' in capfd.readouterr().err


# -- replays -----------------------------------------------------------------------------

def test_every_message_once_at_1x_on_time_with_clock_from_bag_time(bag, recorded, domain_id,
                                                                   listener_profile):
    topics = [t for t in recorded if t != '/clock']
    with listening(listener_profile, use_sim_time=True) as listener:
        subscribe_all(listener, bag)
        expected = {t: len(recorded[t]) for t in topics}
        clock = clock_times_ns(0, recorded['/quad/state'][-1][0], NS // 100)
        expected['/clock'] = len(clock)
        with replaying(domain_id, '-p', f'bag:={bag}', '-p', 'rate:=1.0', '-p', 'delay_s:=0.0',
                       '-p', 'wait_for_subscribers:=1') as replay:
            code = run_to_end(listener, replay, expected)
        assert code == 0, replay.output
        timed = matched(listener, recorded, topics)
        # /clock: generated on the 10 ms grid of bag time (and the end), in order, once;
        # the recorded /clock is not sent as well (it would be 200 more).
        stamps = [clock_ns(d) for _, d in listener.received['/clock']]
        assert stamps == clock
        assert all(a < b for a, b in zip(stamps, stamps[1:]))
        timed += [(recv_ns, clock_ns(d), 0) for recv_ns, d in listener.received['/clock']]
        # A use_sim_time node follows: its time is the last clock sample.
        assert listener.node.get_clock().now().nanoseconds == clock[-1]
    timing = lateness_ms(replay, 1.0, timed)
    figures = assert_on_time(timing)
    assert f'replay done: {sum(expected.values())} messages' in replay.output, replay.output
    assert re.search(r'/quad/state +1000', replay.output), replay.output
    assert re.search(r'/clock +201 \(generated from bag time\)', replay.output)
    assert 'replaying [' not in replay.output   # the progress bar is for terminals only
    assert_summary_rate(replay, 1.0, timing)
    print(f'1x: {figures}')


def test_20x_loop_repeats_every_pass_on_time_and_ctrl_c_stops_it(bag, recorded, domain_id,
                                                                 listener_profile):
    # A 100 Hz topic and the fault status: with /clock 4 000 messages per wall second at
    # 20x, a small part of a core for the replayer and for this process even when they get
    # little of it (the full graph at 20x, 46 000 a second, is a figure for docs/graph.md: two
    # Python processes fill both cores).
    topics = ['/quad/attitude_setpoint', '/quad/fault_injector/status']
    per_pass = {t: recorded[t] for t in topics}
    with listening(listener_profile) as listener:
        subscribe_all(listener, bag)
        with replaying(domain_id, str(bag), '--rate', '20', '--loop', '--delay', '0',
                       '--wait-for-subscribers', '1', '--topics', *topics,
                       cli=True) as replay:
            # 0.1 s of wall time per pass: wait for the thirteenth pass to begin.
            listener.spin_until(
                lambda: len(listener.received['/quad/attitude_setpoint']) > 12 * 200, 60.0,
                'the thirteenth pass', replay)
            replay.interrupt()
            # Keep spinning: a message is timed when its callback runs, not when it arrived.
            listener.spin_until(lambda: replay.proc.poll() is not None, 30.0,
                                'the replay to exit on SIGINT', replay)
            code = replay.wait()
            listener.drain()   # what reached this process before the replay stopped
        assert code == 0, replay.output
        assert 'replay stopped' in replay.output, replay.output
        bag0_ns, _, span_ns = replay.schedule()
        # What arrived is the bag's sequence pass after pass, each message once per pass,
        # with no gap: a prefix of the endless repetition (Ctrl-C cuts the last pass, and a
        # reliable reader delivers in order, so only the tail can be missing).
        timed = []
        for topic in topics:
            got, one = listener.received[topic], per_pass[topic]
            assert len(got) > 2 * len(one), (topic, len(got))   # the third pass began
            for i, (recv_ns, data) in enumerate(got):
                t_ns, expected = one[i % len(one)]
                assert data == on_the_wire(expected), (topic, i)
                timed.append((recv_ns, t_ns, i // len(one)))
        assert len(listener.received['/quad/attitude_setpoint']) > 12 * 200
        # Topics not asked for stay silent.
        silent = set(recorded) - set(topics) - {'/clock'}
        assert all(not listener.received.get(t) for t in silent)
        # /clock runs from the start to the end in every pass, then jumps back to the start.
        stamps = [clock_ns(d) for _, d in listener.received['/clock']]
        grid = clock_times_ns(bag0_ns, recorded['/quad/state'][-1][0], NS // 100)
        passes = len(stamps) / len(grid)
        assert passes > 2, len(stamps)
        assert stamps == (grid * 20)[:len(stamps)]
        for i, (recv_ns, data) in enumerate(listener.received['/clock']):
            timed.append((recv_ns, clock_ns(data), i // len(grid)))
    figures = assert_on_time(lateness_ms(replay, 20.0, timed))
    counts = {t: len(v) for t, v in listener.received.items() if v}
    print(f'20x: {figures}, passes {passes:.2f}, span_ns {span_ns}, received {counts}')


def test_start_and_topics_select_a_slice_and_late_joiners_get_the_latched_value(
        bag, recorded, domain_id, listener_profile):
    start_ns = 1_500_000_000
    topics = ['/quad/rotor_effectiveness', '/quad/fault_injector/status']
    # The stream: 250 ticks from 1.5 s. The latched fault status: the one in force at 1.5 s
    # (the fault's, at 1 s) first; the next would be at 2 s, after the end.
    effectiveness = [on_the_wire(d) for _, d in
                     from_start(recorded, '/quad/rotor_effectiveness', start_ns)]
    status = [on_the_wire(d) for _, d in
              from_start(recorded, '/quad/fault_injector/status', start_ns)]
    assert len(effectiveness) == 250 and len(status) == 1
    with listening(listener_profile) as listener:
        subscribe_all(listener, bag)
        with replaying(domain_id, str(bag), '--start', '1.5', '--topics', *topics, '--hold',
                       '--delay', '0', '--wait-for-subscribers', '1', cli=True) as replay:
            listener.spin_until(lambda: 'holding' in replay.output, 60.0,
                                'the replay to say it holds', replay)
            listener.drain()   # holding: every message acknowledged, so all here
            # Late joiners, after the slice has been replayed: of the latched status the one
            # message in force (keep last 1 as recorded), whatever depth the reader keeps;
            # of the stream nothing (volatile: no old messages).
            for key, depth in (('late_last', 1), ('late_history', 1000)):
                listener.subscribe('/quad/fault_injector/status',
                                   'diagnostic_msgs/msg/DiagnosticArray', 'transient_local',
                                   depth=depth, key=key)
            listener.subscribe('/quad/rotor_effectiveness', 'sensor_msgs/msg/JointState',
                               key='late_stream')
            received = listener.received
            listener.spin_until(
                lambda: received['late_last'] and received['late_history'], 30.0,
                'the latched status for the late joiners', replay)
            listener.drain()
            replay.interrupt()
            listener.spin_until(lambda: replay.proc.poll() is not None, 30.0,
                                'the replay to exit on SIGINT', replay)
            code = replay.wait()
        assert code == 0, replay.output
    assert [d for _, d in received['late_last']] == status
    assert [d for _, d in received['late_history']] == status
    assert received['late_stream'] == []
    # The early reader: only the selected topics, only from --start, each message once.
    timed = matched(listener, recorded, topics, start_ns)
    assert not any(received.get(t) for t in set(recorded) - set(topics) - {'/clock'})
    stamps = [clock_ns(d) for _, d in received['/clock']]
    assert stamps == clock_times_ns(start_ns, 1_998_000_000, NS // 100)
    timed += [(recv_ns, clock_ns(d), 0) for recv_ns, d in received['/clock']]
    assert_on_time(lateness_ms(replay, 1.0, timed))
    assert re.search(r'/quad/rotor_effectiveness +250', replay.output), replay.output


def test_0_1x_over_a_short_slice_with_the_recorded_clock(bag, recorded, domain_id,
                                                         listener_profile):
    start_ns = 1_960_000_000   # 38 ms of bag time: 0.38 s of wall time
    with listening(listener_profile) as listener:
        subscribe_all(listener, bag)
        expected = {t: len(from_start(recorded, t, start_ns)) for t in recorded}
        with replaying(domain_id, '-p', f'bag:={bag}', '-p', 'rate:=0.1', '-p', 'start_s:=1.96',
                       '-p', 'clock_hz:=0', '-p', 'delay_s:=0.0',
                       '-p', 'wait_for_subscribers:=1') as replay:
            code = run_to_end(listener, replay, expected)
        assert code == 0, replay.output
        # clock_hz 0: no generated clock, so the recorded /clock is replayed as recorded.
        timed = matched(listener, recorded, list(recorded), start_ns)
        assert sum(expected.values()) == len(timed) > 80
    timing = lateness_ms(replay, 0.1, timed)
    assert_on_time(timing)
    assert_summary_rate(replay, 0.1, timing)


def test_bag_replay_is_installed_but_never_started_by_a_flight():
    from quad_ftc.node_list import NODES, TOOLS
    assert 'bag_replay' in TOOLS and 'bag_replay' not in NODES
    script = Path(sys.prefix) / 'lib' / 'quad_ftc' / 'bag_replay'
    assert script.is_file() and os.access(script, os.X_OK), f'{script}: reinstall (make venv)'
    assert executable('bag_replay') == [str(script)]
