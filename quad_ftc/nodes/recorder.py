"""recorder: records every graph topic into a rosbag2 MCAP directory under bags/.

Messages arrive serialized (raw subscriptions, never decoded) and are written with their
header stamp as log time, sorted by (stamp, topic) once every lockstep topic has reached
that stamp, so a bag's order is the simulation's, not the scheduler's. Its progress goes
back to plant_sim, which holds the loop when the recorder falls behind: nothing is lost.
Provenance (each node's parameters, the case file, package version, git revision) goes into
the bag's metadata; a world flight's also the world file as flown, the entropy of its noise
and numpy's version (from plant_sim's provenance), so ``quad-ftc rerun`` flies it again.
SIGINT/SIGTERM drain what is in flight and close the bag.
"""

import os
from pathlib import Path
import time

from quad_ftc import __version__, git_revision
from quad_ftc.bag import BagError, BagWriteError, BagWriter, QosSpec, TopicSpec
from quad_ftc.core.config.parse import ConfigError, Field
from quad_ftc.graph.topics import recorded_in, topic
from quad_ftc.node_list import EXIT_DISCOVERY_INCOMPLETE, EXIT_WRITE_FAILED
from quad_ftc.recording import RECORDING_FAILED
from quad_ftc.ros.common import QuadNode, run, set_stamp
from quad_ftc.ros.wire import cdr_stamp_ns
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rosgraph_msgs.msg import Clock
import yaml

FIELDS = {
    'out': Field('str', default='',
                 description='bag directory to create (must not exist); "" = '
                             'bags/flight_<wall time>'),
    'controller': Field('str', default='masmc',
                        description="the flight's attitude law: its topics are recorded "
                                    "(active_ftc adds the fault detector's)"),
    'world_topics': Field('bool', default=False,
                          description="a world flight: plant_sim's truth, IMU, wind and rotor "
                                      'speed topics are recorded too'),
    'progress_every_ticks': Field('int', default=25, minimum=1,
                                  description='report progress to plant_sim every this many '
                                              'ticks'),
    'discovery_timeout_s': Field('float', default=15.0, minimum=0.0, exclusive_minimum=True,
                                 description='wall seconds a node may be up (its provenance '
                                             'here) with a publisher still unseen before this '
                                             'recorder gives up'),
    'compression': Field('str', default='', choices=('', 'zstd', 'lz4'),
                         description='MCAP chunk compression: "" (none, as rosbag2), "zstd" '
                                     'or "lz4"'),
    'max_bag_size_bytes': Field('int', default=0, minimum=0,
                                description='split the bag into NAME_k.mcap files of about this '
                                            'many bytes (rosbag2 max bag size; 0: one file)'),
    'max_bag_duration_s': Field('float', default=0.0, minimum=0.0,
                                description='split the bag every this many simulated seconds '
                                            '(rosbag2 max bag duration; 0: one file)'),
}
# A lockstep topic still silent this far into the flight (simulated) gets a warning.
SILENT_TOPIC_AFTER_NS = 400_000_000
# plant_sim's provenance of a world flight -> the bag's metadata key it is also kept under.
WORLD_PROVENANCE = {'world_yaml': 'quad_ftc/world_yaml',
                    'world_entropy': 'quad_ftc/world_entropy',
                    'numpy_version': 'quad_ftc/numpy_version'}


def SteadyClock():   # noqa: N802 - reads like the clock type it makes
    """Make a monotonic wall clock, for timers that run while simulated time stands still."""
    return RosClock(clock_type=ClockType.STEADY_TIME)


class Recorder(QuadNode):
    """Raw subscriptions on every recorded topic, into one BagWriter."""

    node_name = 'recorder'
    read_only = ('out', 'controller', 'compression', 'max_bag_size_bytes', 'max_bag_duration_s',
                 'world_topics')

    def __init__(self, **node_options):
        super().__init__(self.node_name, FIELDS, **node_options)
        out = self.config['out'] or os.path.join(
            'bags', time.strftime('flight_%Y%m%d_%H%M%S'))
        rows = recorded_in(self.config['controller'], self.config['world_topics'])
        self.named_publishers = {t.name: t.publisher for t in rows
                                 if not t.publisher.startswith('every')}
        per_tick = tuple(t.name for t in rows if t.per_tick)
        self.order = {t.name: i for i, t in enumerate(rows)}
        specs = [TopicSpec(t.name, t.msgtype,
                           QosSpec(t.qos.reliability, t.qos.durability, t.qos.depth))
                 for t in rows]
        if os.path.exists(out):
            raise ConfigError(f'{self.node_name}: out: {out} exists; a bag is never overwritten')
        self.specs = specs
        self.writer = None           # created once every publisher is seen (ready)
        self.write_error = None      # the one line saying why the bag could not be written
        self.custom = {'quad_ftc/package_version': __version__,
                       'quad_ftc/git_revision': git_revision()}
        self.node_seen_wall = {}     # node -> when this recorder first saw it on the graph
        self.provenance_wall = {}    # node -> when its provenance arrived
        self.last_waiting_log = time.monotonic()
        self.has_case = False
        self.warned = set()
        self.path = out
        self.pending = []                       # (t_ns, topic order, seq, topic, data)
        self.last_ns = {name: -1 for name in per_tick}
        self.seq = 0
        self.unreported = 0   # messages since the last progress report
        self.report_every = self.config['progress_every_ticks'] * len(per_tick)
        self.last_receive_wall = time.monotonic()
        self.progress_pub = self.publisher_for('/quad/recorder/progress')
        self.lost = {}   # topic -> messages DDS reported lost to this recorder
        for row in rows:
            self.subscribe(row.name, self._callback(row.name), raw=True,
                           event_callbacks=SubscriptionEventCallbacks(
                               message_lost=self._lost_callback(row.name)))
        self.subscribe('/quad/provenance', self._on_provenance)
        # On wall time: when plant_sim holds the loop for us, simulated time stands still.
        self.create_timer(0.05, self._report_if_new, clock=SteadyClock())
        # An ideal flight's bag keeps the bytes it had before worlds existed.
        self.publish_provenance(omit=() if self.config['world_topics'] else ('world_topics',))
        self.get_logger().info(f'{len(rows)} topics to record into {out}')

    def _callback(self, name):
        per_tick = name in self.last_ns
        is_state = name == '/quad/state'   # the tick its own runtime changes are stamped with
        # A stream's message stamped like its previous one, or before it, answers a tick
        # plant_sim republished (docs/protocol.md; the fault injector's answers run up to a
        # position period ahead): recorded once. Latched state is never republished.
        stream = topic(name).qos.durability == 'volatile'
        previous = [-1]

        def on_message(data):
            if self.write_error:
                return
            t_ns = cdr_stamp_ns(data)
            self.last_receive_wall = time.monotonic()
            if stream:
                if t_ns <= previous[0]:
                    return
                previous[0] = t_ns
            if per_tick:
                self.last_ns[name] = t_ns
                if is_state:
                    self.on_tick(t_ns)
            self.seq += 1
            self.pending.append((t_ns, self.order[name], self.seq, name, data))
            self.unreported += 1
            if self.unreported >= self.report_every:
                self._write_complete()
        return on_message

    def _lost_callback(self, name):
        """Say so when a message could not be repaired (docs/protocol.md, QoS): never silent.

        A stream loses none while the loop holds the recorder within its window; a latched
        topic's writer keeps only the newest message, so a datagram lost just before a newer
        one is written cannot be repaired.
        """
        def on_lost(info):
            self.lost[name] = info.total_count
            self.get_logger().warning(f'lost {info.total_count_change} messages on {name} '
                                      f'({info.total_count} in all)')
        return on_lost

    def _unseen_publishers(self):
        """[(node, topic)] of the table's publishers this recorder does not see yet."""
        return [(node, name) for name, node in self.named_publishers.items()
                if node not in {i.node_name for i in self.get_publishers_info_by_topic(name)}]

    def _become_ready(self):
        """Open the bag once every publisher of the table is seen, and tell plant_sim.

        A node that has not started is waited for, however late it comes (on a loaded
        machine five nodes started one after the other took 11 s, and a timeout counted
        from this recorder's own start gave up on nodes that were merely late, while the
        flight waited for a recorder that had left). A node whose provenance has arrived
        (it is up, and its data reaches this recorder) but one of whose publishers stays
        unseen for ``discovery_timeout_s``, or that is on the graph four times as long with
        no provenance, is a half-matched pair of participants: the recorder exits with
        EXIT_DISCOVERY_INCOMPLETE and the launcher starts a fresh one.
        """
        unseen = self._unseen_publishers()
        if unseen:
            now = time.monotonic()
            timeout_s = self.config['discovery_timeout_s']
            nodes = set(self.get_node_names())
            half = []
            for node, name in unseen:
                if node in self.provenance_wall:
                    waited_s, limit_s = now - self.provenance_wall[node], timeout_s
                elif node in nodes:
                    waited_s = now - self.node_seen_wall.setdefault(node, now)
                    limit_s = 4.0 * timeout_s
                else:
                    continue   # not started yet
                if waited_s > limit_s:
                    half.append(f'{node} on {name} ({waited_s:.0f} s)')
            if half:
                self.get_logger().error('discovery incomplete: up, yet unseen: '
                                        + ', '.join(half))
                self.exit_code, self.done = EXIT_DISCOVERY_INCOMPLETE, True
            elif now - self.last_waiting_log > 5.0:
                self.last_waiting_log = now
                self.get_logger().info('waiting for: ' + ', '.join(
                    f'{node} on {name}' for node, name in unseen))
            return
        try:
            self.writer = self._open_writer()
        except BagWriteError as exc:
            self._write_failed(exc)
            return
        except BagError as exc:
            self.get_logger().error(f'out: {exc}')
            self.exit_code, self.done = 1, True
            return
        self.get_logger().info(f'every publisher seen: recording into {self.path}')
        msg = Clock()
        set_stamp(msg.clock, -1)   # nothing recorded yet, and ready
        self.progress_pub.publish(msg)

    def _report_if_new(self):
        if self.writer is None:
            if not self.done:
                self._become_ready()
            return
        if self.last_ns['/quad/state'] < 0:   # say "ready" until plant_sim has heard it
            msg = Clock()
            set_stamp(msg.clock, -1)
            self.progress_pub.publish(msg)
        if self.unreported:
            self._write_complete()
        self._check_silent_topics()

    def _check_silent_topics(self):
        """Warn (once each) about a lockstep topic that stays silent while the flight runs."""
        if self.last_ns['/quad/state'] < SILENT_TOPIC_AFTER_NS:
            return
        for name, last in self.last_ns.items():
            if last < 0 and name not in self.warned:
                self.warned.add(name)
                pubs = self.get_publishers_info_by_topic(name)
                self.get_logger().warning(
                    f'{name}: nothing received, {len(pubs)} publisher(s) seen: '
                    + ', '.join(f'{p.node_name} ({p.qos_profile.reliability.name}, '
                                f'{p.qos_profile.durability.name})' for p in pubs))

    def _write_complete(self):
        """Write, in order, everything up to the tick every lockstep topic has reached."""
        complete_ns = min(self.last_ns.values())
        if complete_ns < 0 or self.writer is None:
            return
        ready = [entry for entry in self.pending if entry[0] <= complete_ns]   # by t_ns
        if ready:
            self.pending = [entry for entry in self.pending if entry[0] > complete_ns]
            if not self._write_sorted(ready):
                return
        self.unreported = 0
        msg = Clock()
        set_stamp(msg.clock, complete_ns)
        self.progress_pub.publish(msg)

    def _on_provenance(self, msg):
        try:
            info = yaml.safe_load(msg.data)
            node = info['node']
        except (yaml.YAMLError, KeyError, TypeError):
            self.get_logger().warning('ignoring malformed provenance')
            return
        self._set_custom(f'quad_ftc/parameters{node}', msg.data)
        self.provenance_wall.setdefault(str(node).lstrip('/'), time.monotonic())
        for key, custom_key in WORLD_PROVENANCE.items():
            if key in info:   # entropy as YAML flow text: [1] or [7, 0, 3, 2]
                value = info[key]
                self._set_custom(custom_key, value if isinstance(value, str) else
                                 yaml.safe_dump(value, default_flow_style=True).strip())
        case_file = info.get('case_file')
        if case_file and not self.has_case:
            try:
                self._set_custom('quad_ftc/case_yaml', Path(case_file).read_text())
                self._set_custom('quad_ftc/case_file', case_file)
                self.has_case = True
            except OSError as exc:
                self.get_logger().warning(f'cannot read the case file {case_file}: {exc}')

    def _set_custom(self, key, value):
        self.custom[key] = value
        if self.writer is not None:
            try:
                self.writer.set_custom_data(key, value)
            except BagWriteError as exc:
                self._write_failed(exc)

    def drain(self, spin_once):
        """Take what is still in flight (until 0.3 s of silence, at most 5 s)."""
        start = time.monotonic()
        while (time.monotonic() - self.last_receive_wall < 0.3
               and time.monotonic() - start < 5.0):
            spin_once(0.05)

    def on_shutdown(self):
        """Write every pending message in order and close the bag."""
        if self.writer is None:
            if not self.write_error:
                self.get_logger().warning('no bag written: the recorder never got ready')
            return
        if self._write_sorted(self.pending):
            try:
                self.writer.close()
            except BagWriteError as exc:
                self._write_failed(exc)
                return
            self.get_logger().info(f'closed {self.path}: {self.writer.message_count} messages'
                                   f' in {len(self.writer.files)} file(s)')
        self.pending = []

    # Storage: the bag's options, and a write that fails -------------------------------

    def _open_writer(self):
        return BagWriter(self.path, self.specs, metadata=self.custom,
                         compression=self.config['compression'],
                         max_file_bytes=self.config['max_bag_size_bytes'],
                         max_file_duration_ns=round(self.config['max_bag_duration_s'] * 1e9))

    def _write_sorted(self, entries):
        """Write (t_ns, order, seq, topic, data) entries in order; False once writing fails."""
        try:
            for t_ns, _, _, name, data in sorted(entries):
                self.writer.write_raw(name, t_ns, data)
        except BagWriteError as exc:
            self._write_failed(exc)
            return False
        return True

    def _write_failed(self, exc):
        """End the recording with one line: why, where, what was kept and how to recover it.

        The writer has closed the bag; nothing more is written or buffered, and the flight
        is ended by whoever runs the recorder (the launcher, the composed graph, or this
        process's exit status EXIT_WRITE_FAILED).
        """
        self.write_error = f'{RECORDING_FAILED}{exc}'
        self.get_logger().error(self.write_error)
        self.writer, self.pending = None, []
        self.exit_code, self.done = EXIT_WRITE_FAILED, True


def main(args=None):
    """Entry point of ``ros2 run quad_ftc recorder``."""
    return run(Recorder, args)
