"""bag_replay: republish a recorded bag with its recorded QoS and /clock from bag time.

``ros2 run quad_ftc bag_replay --ros-args -p bag:=bags/A -p rate:=2.0`` or
``quad-ftc replay bags/A --rate 2``. Messages go out as recorded (raw CDR, never decoded),
each topic with the QoS its publisher offered, so the latched topics (the fault and plant
status, the law in force) are latched again for late joiners; /clock is generated from bag
time (see quad_ftc/graph/replay.py for why it is not the recorded one). Nodes with
``use_sim_time``, RViz and PlotJuggler then follow the recorded flight.

Timing: the main thread sleeps until each message is due on the schedule (bag time ->
wall time, one line per pass) and publishes it; an executor spins in a second thread only
for the node's services. A message less than MIN_WAIT_S ahead of its time goes out at
once: sleeping that little overshoots by more than it waits.
"""

import os
import sys
import time

from quad_ftc.analysis.progress import Progress
from quad_ftc.bag import BagError
from quad_ftc.core.config.parse import ConfigError
from quad_ftc.graph.environment import use_ros_environment
from quad_ftc.graph.replay import (DEFAULT_CLOCK_HZ, DEFAULT_DELAY_S, DISCOVERY_TIMEOUT_S,
                                   load_plan, NS_PER_S, PARAMETER_FLAGS, RATE_MAX, RATE_MIN,
                                   ReplayOptions, summary_lines)
from quad_ftc.node_list import EXIT_CONFIG_ERROR
from quad_ftc.ros.common import message_class, qos_profile, RosSession
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter

MIN_WAIT_S = 0.0002
ACK_TIMEOUT_S = 5.0   # a lost sample is repaired on the next heartbeat (100 ms here)

PARAMETERS = {   # name: (default, description)
    'bag': ('', 'bag directory to replay'),
    'rate': (1.0, f'bag seconds per wall second, {RATE_MIN:g} to {RATE_MAX:g}'),
    'loop': (False, 'start again at the end'),
    'start_s': (0.0, 'skip this many seconds from the bag start'),
    'topics': (None, 'replay only these topics (unset or []: every topic of the bag)'),
    'clock_hz': (DEFAULT_CLOCK_HZ, '/clock samples per second of bag time (0: none; the '
                                   'recorded /clock is then replayed)'),
    'delay_s': (DEFAULT_DELAY_S, 'wall seconds to wait before the first message'),
    'wait_for_subscribers': (0, 'first wait (up to 10 s) until every replayed topic has '
                                'this many subscribers'),
    'hold': (False, 'at the end keep the publishers (latched topics) up until stopped'),
}


def _bool(value, name):
    if not isinstance(value, bool):
        raise ConfigError(f'{name} {value!r}: expected true or false')
    return value


def _topics(value):
    """Topics from a string array, or one string of names separated by commas or spaces."""
    if value is None:
        return ()
    if isinstance(value, str):
        return tuple(value.replace(',', ' ').split())
    return tuple(value)


class BagReplay(Node):
    """Publishers of a bag's topics with their recorded QoS, fed on the replay schedule.

    A plain rclpy Node: QuadNode's parameters are the core's field specs (no string arrays)
    and its case and vehicle loading has nothing to do here.
    """

    node_name = 'bag_replay'

    def __init__(self, plan=None, **node_options):
        """Declare the parameters, plan the replay (unless given) and create publishers."""
        super().__init__(self.node_name, **node_options)
        for name, (default, description) in PARAMETERS.items():
            # Dynamic typing: `-p rate:=2` (an integer) is as good as 2.0; types are
            # checked with the options, with a one-line error.
            self.declare_parameter(name, default, ParameterDescriptor(
                description=description, read_only=True, dynamic_typing=True))
        values = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.options = ReplayOptions(
            bag=values['bag'], rate=values['rate'], loop=_bool(values['loop'], 'loop'),
            start_s=values['start_s'], topics=_topics(values['topics']),
            clock_hz=values['clock_hz'], delay_s=values['delay_s'],
            wait_for_subscribers=values['wait_for_subscribers'],
            hold=_bool(values['hold'], 'hold'))
        self.plan = plan if plan is not None else load_plan(self.options)
        self.pubs = {}
        for topic, (msgtype, qos) in self.plan.topics.items():
            try:
                msg_class = message_class(msgtype)
            except (ImportError, AttributeError, ValueError):
                raise ConfigError(f'{topic}: message type {msgtype} is not installed here, '
                                  'so it cannot be published') from None
            self.pubs[topic] = self.create_publisher(msg_class, topic, qos_profile(qos))

    @staticmethod
    def parameter_overrides(options):
        """Return the node parameters that say what ``options`` says (``quad-ftc replay``)."""
        overrides = [Parameter('bag', value=options.bag),
                     Parameter('rate', value=float(options.rate)),
                     Parameter('loop', value=options.loop),
                     Parameter('start_s', value=float(options.start_s)),
                     Parameter('clock_hz', value=float(options.clock_hz)),
                     Parameter('delay_s', value=float(options.delay_s)),
                     Parameter('wait_for_subscribers', value=options.wait_for_subscribers),
                     Parameter('hold', value=options.hold)]
        if options.topics:
            overrides.append(Parameter('topics', Parameter.Type.STRING_ARRAY,
                                       list(options.topics)))
        return overrides

    def wait_for_subscribers(self, stop):
        """Wait until every publisher has the subscribers asked for (at most 10 s)."""
        wanted = self.options.wait_for_subscribers
        deadline = time.monotonic() + DISCOVERY_TIMEOUT_S
        while wanted and not stop:
            short = [t for t, pub in self.pubs.items() if pub.get_subscription_count() < wanted]
            if not short:
                return
            if time.monotonic() > deadline:
                self.get_logger().warning(
                    f'starting without {wanted} subscriber(s) on: {", ".join(short)}')
                return
            time.sleep(0.01)

    def replay(self, stop, out=sys.stdout, progress=None):
        """Publish the plan on its schedule until it ends (or forever with loop) or ``stop``.

        ``progress`` (an analysis.progress.Progress of total 1) follows each pass through the
        bag. Returns the summary lines.
        """
        plan = self.plan
        deadline = time.monotonic() + self.options.delay_s
        while not stop and time.monotonic() < deadline:
            time.sleep(min(0.05, max(0.0, deadline - time.monotonic())))
        # A few ms ahead, so the first event is not late by the time the line is printed.
        wall0_ns = time.monotonic_ns() + 5_000_000
        schedule = plan.schedule(wall0_ns)
        print(f'replaying {sum(plan.counts.values())} messages per pass on {len(plan.topics)} '
              f'topics from {plan.bag}, bag time {(plan.start_ns - plan.bag_start_ns) / 1e9:g}'
              f' to {(plan.end_ns - plan.bag_start_ns) / 1e9:g} s at {plan.rate:g}x'
              f'{", looping" if plan.loop else ""}; schedule: bag_ns={plan.start_ns} at '
              f'monotonic_ns={wall0_ns}, span_ns={schedule.span_ns}', file=out, flush=True)
        publish = {topic: pub.publish for topic, pub in self.pubs.items()}
        counts = dict.fromkeys(plan.topics, 0)
        passes, covered_ns, last_wall_ns = 0, 0, wall0_ns
        monotonic_ns, sleep = time.monotonic_ns, time.sleep
        show = progress.update if progress is not None and progress.enabled else None
        window_ns = max(1, plan.end_ns - plan.start_ns)
        while not stop:
            offset_ns = passes * schedule.span_ns - plan.start_ns
            last_t_ns = plan.start_ns
            for t_ns, topic, data in plan.events:
                due_ns = wall0_ns + round((t_ns + offset_ns) / plan.rate)
                wait_s = (due_ns - monotonic_ns()) / NS_PER_S
                while wait_s >= MIN_WAIT_S and not stop:
                    sleep(min(wait_s, 0.05))   # bounded: a signal is seen within 50 ms
                    wait_s = (due_ns - monotonic_ns()) / NS_PER_S
                if stop:
                    break
                publish[topic](data)
                counts[topic] += 1
                last_t_ns = t_ns
                if show is not None:
                    show((t_ns - plan.start_ns) / window_ns)
            last_wall_ns = monotonic_ns()
            # Bag time on the schedule: whole spans (gap included) of the passes before.
            covered_ns = passes * schedule.span_ns + last_t_ns - plan.start_ns
            passes += 1
            if not plan.loop:
                break
        stopped = bool(stop)
        if not stopped:   # before the summary (and before holding): everything delivered
            self.flush(stop)
        return summary_lines(plan, counts, (last_wall_ns - wall0_ns) / NS_PER_S,
                             covered_ns / NS_PER_S, passes, stopped)

    def flush(self, stop):
        """Wait until every reliable reader has acknowledged what was published."""
        deadline = time.monotonic() + ACK_TIMEOUT_S
        for pub in self.pubs.values():
            remaining_s = deadline - time.monotonic()
            if stop or remaining_s <= 0:
                return
            try:
                pub.wait_for_all_acked(Duration(nanoseconds=int(remaining_s * NS_PER_S)))
            except Exception:   # noqa: B902 - best effort on the way out
                pass


def set_ros_environment(domain_id=None):
    """Before rclpy starts: LOCALHOST discovery and the launcher's transport, unless set.

    The domain is ``domain_id``, else $ROS_DOMAIN_ID, else ROS's default 0 (where RViz and
    PlotJuggler look by default); unlike a flight, a replay never picks a free one.
    """
    if domain_id is None:
        domain_id = os.environ.get('ROS_DOMAIN_ID') or 0
    use_ros_environment(domain_id)


def _run(make_node, args, out=sys.stdout, progress=None):
    """Start rclpy, make the node, replay, print the summary; Ctrl-C (SIGINT/SIGTERM) stops.

    Returns the exit status. ConfigError and BagError from ``make_node`` propagate, after
    everything is shut down. The executor spins in a thread of its own (the node's
    services); this thread keeps the schedule.
    """
    with RosSession(args) as session:
        node = session.add(make_node(session.context))
        session.spin_in_background()
        stop = session.stop
        node.get_logger().info('ready')
        node.wait_for_subscribers(stop)
        lines = node.replay(stop, out, progress)
        if progress is not None:
            progress.close()   # the bar's line ends before the summary is printed
        print('\n'.join(lines), file=out, flush=True)
        if node.options.hold and not stop:
            print('holding: the latched topics stay up until Ctrl-C', file=out, flush=True)
            while not stop:
                time.sleep(0.05)
        return 0


def run_replay(args):
    """``quad-ftc replay``: check the options and the bag, then replay (exit status).

    Bad options raise ConfigError, a bad bag BagError, before any ROS 2 participant exists;
    both name the problem in one line.
    """
    options = ReplayOptions.from_args(args)
    plan = load_plan(options, PARAMETER_FLAGS)
    set_ros_environment(args.domain_id)
    return _run(lambda context: BagReplay(
        plan=plan, context=context, parameter_overrides=BagReplay.parameter_overrides(options)),
        ['quad-ftc'], progress=Progress(1.0, 'replaying'))


def main(args=None):
    """Entry point of ``ros2 run quad_ftc bag_replay``."""
    set_ros_environment()
    try:
        return _run(lambda context: BagReplay(context=context),
                    args if args is not None else sys.argv)
    except (ConfigError, BagError) as exc:
        print(f'[{BagReplay.node_name}] error: {exc}', file=sys.stderr)
        return EXIT_CONFIG_ERROR
