"""Replay a bag: the pure part (options, schedule, /clock), no rclpy.

Shared by ``quad-ftc replay`` and the ``bag_replay`` node. A replay maps bag time onto wall
time with one straight line per pass: the message logged at bag time t goes out at
``wall0 + (t - start + pass * span) / rate``. Every message is published once per pass, in
log-time order. ``/clock`` is generated from bag time on a fixed grid (``clock_hz`` samples
per second of bag time) rather than republished from the bag: a generated clock exists
whatever ``--topics`` or ``--start`` select and whatever recorded the bag, it starts at the
first replayed instant, and it is the only clock source (two would interleave and, with
``--loop``, disagree). ``clock_hz: 0`` turns it off, and then a recorded ``/clock`` is
replayed like any other topic.
"""

from dataclasses import dataclass, field
import math
import struct

from quad_ftc.core.config.parse import ConfigError
from quad_ftc.core.timing import NS_PER_S
from quad_ftc.graph.topics import LOCKSTEP_DEPTH

RATE_MIN = 0.1
# Measured on a 2-core machine, a quad_ftc flight's bag (2 300 messages per second of bag
# time) and one subscriber in another process: over the launcher's loopback-UDP transport
# a pass at 20x keeps time (median 5 ms late), 30x falls tens of ms behind and 40x tops
# out near 26x; sustained for 10 s, UDP holds about 14x, shared memory (Fast DDS's default
# transports) 20x. Nothing is skipped when the replay falls behind: it publishes late and
# the summary says the rate it achieved.
RATE_MAX = 20.0
CLOCK_TOPIC = '/clock'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'
DEFAULT_CLOCK_HZ = 100.0
CLOCK_HZ_MAX = 1000.0
DEFAULT_DELAY_S = 0.5
DISCOVERY_TIMEOUT_S = 10.0
_CDR_LE = b'\x00\x01\x00\x00'   # CDR encapsulation header, little endian


@dataclass(frozen=True)
class ReplayOptions:
    """What to replay and how (``quad-ftc replay`` options, ``bag_replay`` parameters)."""

    bag: str
    rate: float = 1.0
    loop: bool = False
    start_s: float = 0.0
    topics: tuple = ()            # empty: every topic of the bag
    clock_hz: float = DEFAULT_CLOCK_HZ
    delay_s: float = DEFAULT_DELAY_S
    wait_for_subscribers: int = 0
    hold: bool = False

    @classmethod
    def from_args(cls, args):
        """Build from the argparse namespace of ``quad-ftc replay``."""
        return cls(bag=str(args.bag), rate=args.rate, loop=args.loop, start_s=args.start,
                   topics=tuple(args.topics or ()), clock_hz=args.clock_hz,
                   delay_s=args.delay, wait_for_subscribers=args.wait_for_subscribers,
                   hold=args.hold)


# The node's parameter names, with the command-line spelling the errors use there.
PARAMETER_FLAGS = {'rate': '--rate', 'start_s': '--start', 'clock_hz': '--clock-hz',
                   'delay_s': '--delay', 'wait_for_subscribers': '--wait-for-subscribers',
                   'topics': '--topics', 'bag': 'BAG'}


def _number(value, name):
    if isinstance(value, bool) or not isinstance(value, (int, float)) or \
            not math.isfinite(value):
        raise ConfigError(f'{name} {value!r}: expected a finite number')
    return float(value)


def check_options(options, names=None):
    """Validate what does not need the bag; return ``options``, or raise ConfigError.

    ``names`` maps a field to how the user spelled it (``PARAMETER_FLAGS`` for the command
    line; the node's parameter names by default), so the one line names what they typed.
    """
    names = names or {}

    def name(key):
        return names.get(key, key)

    rate = _number(options.rate, name('rate'))
    if not RATE_MIN <= rate <= RATE_MAX:
        raise ConfigError(f'{name("rate")} {rate:g}: expected {RATE_MIN:g} to {RATE_MAX:g} '
                          '(bag seconds per wall second)')
    start_s = _number(options.start_s, name('start_s'))
    if start_s < 0.0:
        raise ConfigError(f'{name("start_s")} {start_s:g}: expected >= 0 s (seconds from the '
                          'bag start)')
    clock_hz = _number(options.clock_hz, name('clock_hz'))
    if clock_hz != 0.0 and not 1.0 <= clock_hz <= CLOCK_HZ_MAX:
        raise ConfigError(f'{name("clock_hz")} {clock_hz:g}: expected 0 (no /clock) or 1 to '
                          f'{CLOCK_HZ_MAX:g} samples per second of bag time')
    delay_s = _number(options.delay_s, name('delay_s'))
    if not 0.0 <= delay_s <= 3600.0:
        raise ConfigError(f'{name("delay_s")} {delay_s:g}: expected 0 to 3600 wall seconds')
    wait = options.wait_for_subscribers
    if isinstance(wait, bool) or not isinstance(wait, int) or wait < 0:
        raise ConfigError(f'{name("wait_for_subscribers")} {wait!r}: expected a count >= 0')
    if not options.bag:
        raise ConfigError(f'{name("bag")}: no bag given')
    for topic in options.topics:
        if not isinstance(topic, str) or not topic.startswith('/'):
            raise ConfigError(f'{name("topics")}: {topic!r} is not an absolute topic name')
    return options


def clock_cdr(t_ns):
    """Serialize a rosgraph_msgs/Clock of bag time ``t_ns`` (CDR, little endian)."""
    sec, nanosec = divmod(t_ns, NS_PER_S)
    return _CDR_LE + struct.pack('<iI', sec, nanosec)


def clock_times_ns(start_ns, end_ns, period_ns):
    """Bag times of the /clock samples of one pass: the grid from ``start_ns``, and the end.

    The end is added when off the grid, so the clock reaches the last message's time.
    """
    if period_ns <= 0:
        return []
    times = list(range(start_ns, end_ns + 1, period_ns))
    if times[-1] != end_ns:
        times.append(end_ns)
    return times


@dataclass
class Schedule:
    """Bag time -> wall time [ns]: one line of slope 1 / rate, restarted every pass.

    A pass spans ``span_ns`` of bag time: the replayed window plus one clock period, so a
    loop never puts the last message of a pass and the first of the next at one instant.
    """

    start_ns: int
    span_ns: int
    rate: float
    wall0_ns: int = 0

    def wall_ns(self, t_ns, pass_index=0):
        """Wall time [ns] at which bag time ``t_ns`` of pass ``pass_index`` is due."""
        return self.wall0_ns + round(
            ((t_ns - self.start_ns) + pass_index * self.span_ns) / self.rate)

    def bag_ns(self, wall_ns):
        """(pass index, bag time [ns]) due at ``wall_ns`` (the inverse of ``wall_ns``)."""
        elapsed_ns = max(0, round((wall_ns - self.wall0_ns) * self.rate))
        pass_index, into_ns = divmod(elapsed_ns, self.span_ns)
        return pass_index, self.start_ns + into_ns


@dataclass
class ReplayPlan:
    """Everything a replay publishes, in order, and when.

    ``events``: one pass, ``(t_ns, topic, cdr_bytes)`` sorted by bag time, a /clock sample
    before the messages logged at its instant (a use_sim_time node then already has the
    time of a message when it arrives).
    """

    bag: str
    topics: dict                  # replayed topic -> (msgtype, QosSpec) incl. generated /clock
    events: list
    start_ns: int
    end_ns: int
    rate: float
    loop: bool
    clock_period_ns: int          # 0: no generated /clock
    counts: dict = field(default_factory=dict)   # messages per topic in one pass
    bag_start_ns: int = 0

    @property
    def generated_clock(self):
        """True when /clock comes from the schedule, not from the bag."""
        return self.clock_period_ns > 0

    def schedule(self, wall0_ns):
        """Return the schedule of this plan starting at wall time ``wall0_ns``."""
        gap_ns = self.clock_period_ns or round(NS_PER_S / DEFAULT_CLOCK_HZ)
        return Schedule(self.start_ns, self.end_ns - self.start_ns + gap_ns, self.rate,
                        wall0_ns)


def replay_qos(info, rate=1.0):
    """Return the QosSpec to publish a bag topic with: reliability and durability as recorded.

    The depth is the recorded one (depth 0, which ``ros2 bag record`` writes for an unknown
    history, is made LOCKSTEP_DEPTH), and on a volatile topic replayed faster than recorded
    it is scaled by the rate: a reliable writer may drop a sample a reader has not
    acknowledged once ``depth`` newer ones are queued, and 1000 messages of a 500 Hz topic
    are 2 s of lag at 1x but 0.1 s at 20x. A latched topic keeps its recorded depth, so a
    late joiner gets the history it would have got from the live graph.
    """
    from quad_ftc.bag import QosSpec
    qos = info.qos if info is not None and info.qos is not None else \
        QosSpec('reliable', 'volatile', LOCKSTEP_DEPTH)
    depth = qos.depth if qos.depth > 0 else LOCKSTEP_DEPTH
    if qos.durability == 'volatile' and rate > 1.0:
        depth = math.ceil(depth * rate)
    return QosSpec(qos.reliability, qos.durability, depth)


def plan_replay(reader, options, names=None):
    """Check ``options`` against the bag ``reader`` holds and build the ReplayPlan.

    Raises ConfigError naming the option as ``names`` spells it (see ``check_options``):
    a bad value, a start beyond the end, a topic not in the bag.
    """
    names = names or {}
    check_options(options, names)
    start_name = names.get('start_s', 'start_s')
    topics_name = names.get('topics', 'topics')
    if reader.start_ns is None:
        raise ConfigError(f'{reader.path}: no messages to replay')
    length_s = (reader.end_ns - reader.start_ns) / NS_PER_S
    start_ns = reader.start_ns + round(options.start_s * NS_PER_S)
    if start_ns > reader.end_ns:
        raise ConfigError(f'{start_name} {options.start_s:g}: beyond the end of '
                          f'{reader.path} ({length_s:g} s long)')
    unknown = [t for t in options.topics if t not in reader.topics]
    if unknown:
        raise ConfigError(f'{topics_name}: {unknown[0]} is not in {reader.path} (it has: '
                          f'{", ".join(sorted(reader.topics))})')
    clock_period_ns = round(NS_PER_S / options.clock_hz) if options.clock_hz else 0
    selected = [t for t in (options.topics or reader.topics)
                if not (clock_period_ns and t == CLOCK_TOPIC)]
    selected = list(dict.fromkeys(selected))
    topics = {t: (reader.topics[t].msgtype, replay_qos(reader.topics[t], options.rate))
              for t in selected}
    latched = {t for t in selected if topics[t][1].durability == 'transient_local'}
    messages = []
    in_force = {}   # latched topic -> its last message before the start
    for name, t_ns, data in (reader.messages(selected) if selected else ()):
        # bytes, whatever view the reader yields: rclpy publishes raw CDR only from bytes.
        if t_ns >= start_ns:
            messages.append((t_ns, name, bytes(data)))
        elif name in latched:
            in_force[name] = bytes(data)
    counts = dict.fromkeys(selected, 0)
    for _, name, _ in messages:
        counts[name] += 1
    for name in in_force:
        counts[name] += 1
    # A replay from --start begins in the state the flight was in then: each latched topic's
    # value in force (a fault set before the start, the setpoint) goes out first, at the
    # start, as a live late joiner would have received it. Sorted on time alone (stable),
    # so equal stamps keep the bag's order; at one instant: the clock sample, then the
    # values in force, then the messages logged there.
    events = [(t_ns, 0, CLOCK_TOPIC, clock_cdr(t_ns))
              for t_ns in clock_times_ns(start_ns, reader.end_ns, clock_period_ns)]
    events += [(start_ns, 1, name, data) for name, data in in_force.items()]
    events += [(t_ns, 2, name, data) for t_ns, name, data in messages]
    events.sort(key=lambda e: (e[0], e[1]))
    if clock_period_ns:
        topics[CLOCK_TOPIC] = (CLOCK_TYPE, replay_qos(reader.topics.get(CLOCK_TOPIC),
                                                      options.rate))
        counts[CLOCK_TOPIC] = sum(1 for e in events if e[1] == 0)
    return ReplayPlan(str(reader.path), topics, [(t, n, d) for t, _, n, d in events],
                      start_ns, reader.end_ns, float(options.rate), bool(options.loop),
                      clock_period_ns, counts, reader.start_ns)


def load_plan(options, names=None):
    """Open ``options.bag`` and plan its replay (ConfigError or BagError on bad input)."""
    from quad_ftc.bag import open_bag
    check_options(options, names)   # before the bag is read: a bad rate is reported at once
    with open_bag(options.bag) as reader:
        return plan_replay(reader, options, names)


def summary_lines(plan, counts, wall_s, bag_s, passes, stopped):
    """Return the end-of-replay summary: messages per topic, wall time, achieved rate."""
    total = sum(counts.values())
    achieved = bag_s / wall_s if wall_s > 0 else float('nan')
    how = 'stopped' if stopped else 'done'
    lines = [f'replay {how}: {total} messages in {wall_s:.3f} s wall for {bag_s:.3f} s of '
             f'bag time ({passes} pass{"es" if passes != 1 else ""}): achieved rate '
             f'{achieved:.3g}x (asked {plan.rate:g}x)']
    width = max((len(t) for t in counts), default=0)
    for topic, count in counts.items():
        note = ' (generated from bag time)' if topic == CLOCK_TOPIC and \
            plan.generated_clock else ''
        lines.append(f'  {topic:<{width}}  {count:>7}{note}')
    return lines


def add_replay_arguments(parser):
    """Add the ``quad-ftc replay`` options to an argparse parser."""
    parser.add_argument('bag', metavar='BAG', help='bag directory')
    parser.add_argument('--rate', type=float, default=1.0,
                        help=f'bag seconds per wall second, {RATE_MIN:g} to {RATE_MAX:g} '
                             '(default 1)')
    parser.add_argument('--loop', action='store_true', help='start again at the end')
    parser.add_argument('--start', type=float, default=0.0,
                        help='skip this many seconds from the bag start')
    parser.add_argument('--topics', nargs='+', metavar='TOPIC',
                        help='replay only these topics (default: all)')
    parser.add_argument('--clock-hz', type=float, default=DEFAULT_CLOCK_HZ,
                        help='/clock samples per second of bag time, generated from bag '
                             'time (default 100; 0: none, the recorded /clock is replayed)')
    parser.add_argument('--delay', type=float, default=DEFAULT_DELAY_S,
                        help='wall seconds to wait before the first message, for running '
                             'subscribers to discover the publishers (default 0.5)')
    parser.add_argument('--wait-for-subscribers', type=int, default=0, metavar='N',
                        help='first wait (up to 10 s) until every replayed topic has N '
                             'subscribers')
    parser.add_argument('--hold', action='store_true',
                        help='at the end keep the publishers (latched topics) up until '
                             'Ctrl-C')
    from quad_ftc.graph.environment import domain_id_argument
    parser.add_argument('--domain-id', type=domain_id_argument, metavar='0..101',
                        help='ROS_DOMAIN_ID (default: $ROS_DOMAIN_ID, else 0)')
