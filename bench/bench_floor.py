"""The floor: how fast the lockstep graph's messages alone can go, with no node doing any work.

Stand-in processes exchange exactly the protocol's per-tick messages (docs/protocol.md §6:
the real types, sizes, stamps and QoS, the project's Fast DDS profile, the recorder's
progress window) and compute nothing: each only reads stamps, publishes pre-serialized
bytes with the tick's stamp written in, and answers as soon as the protocol says it may.
What the real graph costs above these figures is its own (rclpy message conversion, the
numeric core, the bag); what these cost is the stack's (rclpy, rmw, Fast DDS, the kernel).

Built on the package's own ROS layer, the fastest way rclpy 7.1 allows: topic names, types
and QoS from the one table (quad_ftc/graph/topics.py, through ros/common.py's message_class
and qos_profile, as every node takes them); rclpy's lifecycle from ros/common.py's RosSession
(a context of its own, one EventsExecutor spun with a finite timeout, signals as stop
requests); the payloads are the bytes ros/messages.py's writers produce for the real nodes.
Raw subscriptions (bytes, no deserialization); Publisher.publish of ``bytes`` (publish_raw: no
serialization). ``--publish message`` publishes a reused message instead, ``--spin once``
spins one event per Python call instead of in C++.

Configurations (``--config``, several comma-separated, or ``all``):

* 1   plant <-> attitude controller: /quad/state, /quad/rotor_cmd; nothing else.
* 2   1 + recorder: the controller publishes internals, then rotor_cmd; the recorder takes
      state, rotor_cmd, internals raw, counts them, reports progress every 25 ticks
      (/quad/recorder/progress); the plant holds the loop when it is 500 ticks behind.
* 3   2 + position controller (every state; on each 5th tick thrust, then attitude
      setpoint; the attitude controller waits for both on those ticks) + fault injector
      (every state; answers each tick with the effectiveness; the plant waits for it):
      today's message pattern, /clock aside (3c).
* 4   3, but position controller and injector read the decimated state the plant publishes
      on position ticks only (POSITION_TICK_STATE), and the injector answers once per
      position tick.
* 5.N configuration N with every stand-in in one process on one EventsExecutor (composed).
* 1c  1 + /clock every 5th tick to 4 extra processes with use_sim_time:=true (rclpy's own
      /clock subscription, as a use_sim_time node has).
* 3c  3 + /clock every 5th tick: the 4 stand-ins besides the plant are use_sim_time nodes,
      the recorder records /clock too (what today's graph does).

Each measurement prints ticks/s, wall time per tick, the real-time factor at 500 Hz, each
process's CPU time, and the deliveries (subscription callbacks, counted) and publishes per
tick. The recorder asserts it got every message of every topic it records, in order.
Measurements are interleaved (every configuration once, then again: ``--repeat``) and a
summary gives ranges; the load average is printed with each (the machine is shared).

Run: .venv/bin/python bench/bench_floor.py [--ticks 10000] [--config all] [--repeat 3]
"""

import argparse
from dataclasses import dataclass
import json
import os
import queue
import signal
import struct
import subprocess
import sys
import threading
import time

from bench_graph import cpu_seconds  # this directory: the same reading of /proc
from quad_ftc.core.sim.scenario import load_flight
from quad_ftc.core.timing import NS_PER_S, period_ns
from quad_ftc.graph.environment import flight_domain, ros_environment
from quad_ftc.graph.topics import POSITION_TICK_STATE, RECORDER_WINDOW_TICKS, topic
from quad_ftc.launcher import die_with_parent
from quad_ftc.nodes.plant_sim import FIELDS as PLANT_FIELDS
from quad_ftc.nodes.recorder import FIELDS as RECORDER_FIELDS
from quad_ftc.ros.common import message_class, qos_profile, RosSession
from quad_ftc.ros.messages import (effectiveness_writer, internals_writer, odometry_writer,
                                   rotor_command_writer, setpoint_writers)
from quad_ftc.ros.wire import stamp_ns
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message
from rclpy.task import Future
from rosgraph_msgs.msg import Clock

FLIGHT = load_flight()          # config/flight.yaml's rates (500 Hz attitude, 100 Hz position)
PERIOD_NS = period_ns(FLIGHT.attitude_rate_hz)
TICK_HZ = NS_PER_S // PERIOD_NS
POSITION_EVERY = FLIGHT.position_every                       # position ticks: k % 5 == 0
CLOCK_EVERY = PLANT_FIELDS['clock_every_ticks'].default      # plant_sim's default
PROGRESS_EVERY_TICKS = RECORDER_FIELDS['progress_every_ticks'].default   # the recorder's
CLOCK_LISTENERS = 4            # 1c's extra use_sim_time processes

STATE = '/quad/state'
ROTOR_CMD = '/quad/rotor_cmd'
INTERNALS = '/quad/attitude_controller/internals'
EFFECTIVENESS = '/quad/rotor_effectiveness'
THRUST = '/quad/thrust_setpoint'
SETPOINT = '/quad/attitude_setpoint'
PROGRESS = '/quad/recorder/progress'
CLOCK = '/clock'
POSITION_STATE = POSITION_TICK_STATE   # configuration 4's decimated state

NODE_NAMES = {'plant': 'plant_sim', 'attitude': 'attitude_controller',
              'position': 'position_controller', 'injector': 'fault_injector',
              'recorder': 'recorder'}


@dataclass(frozen=True)
class Config:
    """Which stand-ins fly and which messages they exchange."""

    label: str
    recorder: bool = False
    position: bool = False        # position controller and fault injector
    decimated: bool = False       # they read POSITION_STATE; effectiveness per position tick
    clock: str = ''               # '' | 'extra' (CLOCK_LISTENERS processes) | 'nodes'
    composed: bool = False

    def roles(self):
        """Return the stand-ins, the plant first."""
        roles = ['plant', 'attitude']
        roles += ['recorder'] if self.recorder else []
        roles += ['position', 'injector'] if self.position else []
        roles += [f'clock{i}' for i in range(CLOCK_LISTENERS)] if self.clock == 'extra' else []
        return roles

    def wires(self):
        """Return {topic: (publisher role, [subscriber roles])} (/clock's: the recorder's)."""
        wires = {STATE: ('plant', ['attitude']), ROTOR_CMD: ('attitude', ['plant'])}
        if self.position:
            readers = ['position', 'injector']
            if self.decimated:
                wires[POSITION_STATE] = ('plant', readers)
            else:
                wires[STATE][1].extend(readers)
            wires[EFFECTIVENESS] = ('injector', ['plant'])
            wires[THRUST] = ('position', ['attitude'])
            wires[SETPOINT] = ('position', ['attitude'])
        if self.recorder:
            wires[INTERNALS] = ('attitude', [])
            for name in list(wires):
                if name != POSITION_STATE:
                    wires[name][1].append('recorder')
            wires[PROGRESS] = ('recorder', ['plant'])
        if self.clock:
            wires[CLOCK] = ('plant', ['recorder'] if self.recorder else [])
        return wires

    def clock_readers(self):
        """Return the number of use_sim_time /clock subscriptions (rclpy's TimeSource)."""
        if self.clock == 'extra':
            return CLOCK_LISTENERS
        return len(self.roles()) - 1 if self.clock == 'nodes' else 0

    def per_tick(self):
        """Return the topics the recorder's progress counts (one message per tick)."""
        return [STATE, ROTOR_CMD, INTERNALS] + (
            [EFFECTIVENESS] if self.position and not self.decimated else [])


BASE = {'1': Config('plant <-> attitude'),
        '2': Config('1 + recorder', recorder=True),
        '3': Config('2 + position, injector (today)', recorder=True, position=True),
        '4': Config('3, position ticks only', recorder=True, position=True, decimated=True)}
CONFIGS = dict(BASE)
CONFIGS.update({f'5.{key}': Config(f'{key} composed', c.recorder, c.position, c.decimated,
                                   composed=True) for key, c in BASE.items()})
CONFIGS['1c'] = Config('1 + /clock to 4 processes', clock='extra')
CONFIGS['3c'] = Config('3 + /clock (today, all)', recorder=True, position=True, clock='nodes')
ORDER = ['1', '2', '3', '4', '5.1', '5.2', '5.3', '5.4', '1c', '3c']


# The stand-ins -----------------------------------------------------------------------------
def tick_of(data):
    """Return the tick a serialized message is stamped with (its header stamp)."""
    return stamp_ns(data) // PERIOD_NS


def payloads():
    """Return {topic: the bytes the real node publishes there, stamped 0}.

    The per-tick messages come from ros/messages.py's writers (what plant_sim and the
    controllers send: the real types, sizes and frame ids); the values are placeholders.
    """
    trajectory, thrust = setpoint_writers()
    state = odometry_writer().encode(0, (0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0) + (0.0,) * 6)
    four = (0.5, 0.5, 0.5, 0.5)
    clock = bytes(serialize_message(Clock()))
    return {STATE: state, POSITION_STATE: state,
            SETPOINT: trajectory.encode(0, (0.0,) * 6 + (1.0,) + (0.0,) * 12),
            THRUST: thrust.encode(0, (19.6,)),
            ROTOR_CMD: rotor_command_writer().encode(0, four + four),
            EFFECTIVENESS: effectiveness_writer().encode(0, four),
            INTERNALS: internals_writer().encode(0, (0.1,) * 9),
            PROGRESS: clock, CLOCK: clock}


class Stamped:
    """One topic's message, handed out stamped with a tick: bytes (default) or the message."""

    def __init__(self, name, data, as_bytes):
        assert data[:2] == b'\x00\x01', 'expected little-endian CDR'
        self.buf = bytearray(data)
        self.as_bytes = as_bytes
        if not as_bytes:   # the same message, as an rclpy object
            self.msg = deserialize_message(bytes(data), message_class(topic(name).msgtype))
            self.stamp = self.msg.clock if isinstance(self.msg, Clock) else self.msg.header.stamp

    def at(self, k):
        """Return the message stamped t_k, ready for Publisher.publish."""
        sec, nanosec = divmod(k * PERIOD_NS, NS_PER_S)
        if self.as_bytes:
            struct.pack_into('<iI', self.buf, 4, sec, nanosec)
            return bytes(self.buf)
        self.stamp.sec, self.stamp.nanosec = sec, nanosec
        return self.msg


class Process:
    """What the stand-ins in one process share: their settings and the 'all done' future."""

    def __init__(self, key, ticks, as_bytes, context):
        self.config = CONFIGS[key]
        self.ticks = ticks
        self.last_position_tick = (ticks - 1) // POSITION_EVERY * POSITION_EVERY
        self.context = context
        self.messages = {name: Stamped(name, data, as_bytes)
                         for name, data in payloads().items()}
        self.finished = Future()
        self.running = 0

    def one_done(self):
        """Count a stand-in done; complete the future when all are."""
        self.running -= 1
        if self.running == 0:
            self.finished.set_result(True)


class StandIn(Node):
    """A node of the floor graph: the config's wires for its role, and counters."""

    role = None

    def __init__(self, process, sim_time=False, name=None):
        overrides = [Parameter('use_sim_time', value=True)] if sim_time else []
        super().__init__(name or NODE_NAMES[self.role], context=process.context,
                         start_parameter_services=False, enable_rosout=False,
                         parameter_overrides=overrides)
        self.process = process
        self.config = process.config
        self.ticks = process.ticks
        self.received = self.published = 0
        self.done = False
        self.matches = []   # (count function, expected count)
        self.pubs = {}
        process.running += 1

    def wire(self):
        """Create this role's publishers and raw subscriptions (after the subclass's state)."""
        for name, (writer, readers) in self.config.wires().items():
            if writer == self.role:
                row = topic(name)
                self.pubs[name] = self.create_publisher(message_class(row.msgtype), name,
                                                        qos_profile(row.qos))
                readers_seen = len(readers) + (self.config.clock_readers() if name == CLOCK
                                               else 0)
                self.matches.append((self.pubs[name].get_subscription_count, readers_seen))
            if self.role in readers:
                row = topic(name)
                sub = self.create_subscription(message_class(row.msgtype), name,
                                               self.callback(name),
                                               qos_profile(row.qos, reader=True), raw=True)
                self.matches.append((sub.get_publisher_count, 1))

    def matched(self):
        """Tell whether every endpoint sees its peers (both sides: each checks its own)."""
        return all(count() == expected for count, expected in self.matches)

    def callback(self, name):
        """Return the raw callback of topic ``name``."""
        raise NotImplementedError

    def send(self, name, k):
        """Publish ``name`` stamped t_k."""
        self.pubs[name].publish(self.process.messages[name].at(k))
        self.published += 1

    def finish(self):
        """Mark this stand-in done (once)."""
        if not self.done:
            self.done = True
            self.process.one_done()

    def figures(self):
        """Return this stand-in's counters."""
        return {'received': self.received, 'published': self.published}


class Plant(StandIn):
    """Publishes state k, waits for its inputs and the recorder's window, publishes k + 1."""

    role = 'plant'

    def __init__(self, process):
        super().__init__(process)
        self.k = 0
        self.cmd_k = -1
        self.effectiveness_k = -1
        self.recorded_k = -1           # the recorder's ready message says -1
        self.held = 0                  # ticks the recorder's window held
        self.holding = False
        self.every_tick = self.config.position and not self.config.decimated
        self.start_wall = self.end_wall = None

    def callback(self, name):
        """Return the raw callback of topic ``name``."""
        def on_cmd(data):
            self.received += 1
            if tick_of(data) == self.k:
                self.cmd_k = self.k
                self.advance()

        def on_effectiveness(data):
            self.received += 1
            self.effectiveness_k = max(self.effectiveness_k, tick_of(data))
            self.advance()

        def on_progress(data):
            self.received += 1
            self.recorded_k = tick_of(data)
            self.advance()
        return {ROTOR_CMD: on_cmd, EFFECTIVENESS: on_effectiveness, PROGRESS: on_progress}[name]

    def start(self):
        """Publish tick 0."""
        self.start_wall = time.monotonic()
        self.publish_tick()

    def publish_tick(self):
        """Publish state k (and on position ticks the decimated state, /clock)."""
        k = self.k
        self.send(STATE, k)
        if k % POSITION_EVERY == 0 and self.config.decimated:
            self.send(POSITION_STATE, k)
        if k % CLOCK_EVERY == 0 and self.config.clock:
            self.send(CLOCK, k)

    def advance(self):
        """Go to tick k + 1 once every input of tick k is in (graph/schedule.py's Lockstep)."""
        k = self.k
        if self.done or self.cmd_k != k:
            return
        if self.config.position:
            needed = k if self.every_tick else k - k % POSITION_EVERY
            if self.effectiveness_k < needed:
                return
        if self.config.recorder and k - self.recorded_k > RECORDER_WINDOW_TICKS:
            if not self.holding:
                self.holding = True
                self.held += 1
            return
        self.holding = False
        self.k += 1
        if self.k == self.ticks:
            self.end_wall = time.monotonic()
            self.finish()
        else:
            self.publish_tick()

    def figures(self):
        """Return the counters, the flight's wall time and the recorder's holds."""
        return {**super().figures(), 'wall_s': self.end_wall - self.start_wall,
                'held': self.held}


class Attitude(StandIn):
    """Answers state k with internals (with a recorder), then rotor_cmd, once it may."""

    role = 'attitude'

    def __init__(self, process, sim_time=False):
        super().__init__(process, sim_time)
        self.state_k = self.answered_k = self.thrust_k = self.setpoint_k = -1

    def callback(self, name):
        """Return the raw callback of topic ``name``."""
        def on_state(data):
            self.received += 1
            self.state_k = tick_of(data)
            self.answer()

        def on_thrust(data):
            self.received += 1
            self.thrust_k = tick_of(data)
            self.answer()

        def on_setpoint(data):
            self.received += 1
            self.setpoint_k = tick_of(data)
            self.answer()
        return {STATE: on_state, THRUST: on_thrust, SETPOINT: on_setpoint}[name]

    def answer(self):
        """Answer the newest state if not yet answered and its setpoint is in."""
        k = self.state_k
        if k == self.answered_k:
            return
        if self.config.position and k % POSITION_EVERY == 0 and (
                self.thrust_k != k or self.setpoint_k != k):
            return
        if self.config.recorder:
            self.send(INTERNALS, k)
        self.send(ROTOR_CMD, k)
        self.answered_k = k
        if k == self.ticks - 1:
            self.finish()


class Position(StandIn):
    """On a position tick's state: thrust, then the attitude setpoint."""

    role = 'position'

    def callback(self, name):
        """Return the raw callback of topic ``name``."""
        def on_state(data):
            self.received += 1
            k = tick_of(data)
            if k % POSITION_EVERY == 0:
                self.send(THRUST, k)
                self.send(SETPOINT, k)
                if k == self.process.last_position_tick:
                    self.finish()
        return on_state


class Injector(StandIn):
    """Answers each state it reads with the effectiveness stamped like it."""

    role = 'injector'

    def __init__(self, process, sim_time=False):
        super().__init__(process, sim_time)
        self.last_k = (self.process.last_position_tick if self.config.decimated
                       else self.ticks - 1)

    def callback(self, name):
        """Return the raw callback of topic ``name``."""
        def on_state(data):
            self.received += 1
            k = tick_of(data)
            self.send(EFFECTIVENESS, k)
            if k == self.last_k:
                self.finish()
        return on_state


class Recorder(StandIn):
    """Counts every message it records, checks each topic's stamps follow on, reports progress.

    Like the real recorder: progress (the last tick every per-tick topic has reached) every
    PROGRESS_EVERY_TICKS x the per-tick topics' messages.
    """

    role = 'recorder'

    def __init__(self, process, sim_time=False):
        super().__init__(process, sim_time)
        positions = process.last_position_tick // POSITION_EVERY + 1
        self.expected = {name: process.ticks for name in self.config.per_tick()}
        for name, (_writer, readers) in self.config.wires().items():
            if 'recorder' in readers and name not in self.expected:
                self.expected[name] = (positions if name != CLOCK else
                                       (process.ticks - 1) // CLOCK_EVERY + 1)
        self.step = {name: 1 if name in self.config.per_tick() else POSITION_EVERY
                     for name in self.expected}
        self.step[CLOCK] = CLOCK_EVERY
        self.count = dict.fromkeys(self.expected, 0)
        self.last = dict.fromkeys(self.expected, -1)
        self.out_of_order = dict.fromkeys(self.expected, 0)
        self.per_tick = {name: name in self.config.per_tick() for name in self.expected}
        self.report_every = PROGRESS_EVERY_TICKS * len(self.config.per_tick())
        self.unreported = 0
        self.missing = len(self.expected)

    def callback(self, name):
        """Return the raw callback of topic ``name``."""
        step, expected, per_tick = self.step[name], self.expected[name], self.per_tick[name]
        count, last, out_of_order = self.count, self.last, self.out_of_order

        def on_message(data):
            self.received += 1
            k = tick_of(data)
            if k != last[name] + step and not (last[name] < 0 and k == 0):
                out_of_order[name] += 1
            last[name] = k
            count[name] += 1
            if count[name] == expected:
                self.missing -= 1
            if per_tick:
                self.unreported += 1
                if self.unreported >= self.report_every:
                    self.report()
            if not self.missing:
                self.report()
                self.finish()
        return on_message

    def report(self):
        """Publish the last tick every per-tick topic has reached."""
        self.unreported = 0
        self.send(PROGRESS, min(self.last[name] for name in self.config.per_tick()))

    def figures(self):
        """Return the counters and whether every message came, in order."""
        lossless = self.count == self.expected and not any(self.out_of_order.values())
        return {**super().figures(), 'count': self.count, 'expected': self.expected,
                'out_of_order': self.out_of_order, 'lossless': lossless}


class ClockListener(StandIn):
    """A use_sim_time node and nothing else: rclpy's TimeSource takes every /clock."""

    role = 'clock'

    def __init__(self, process, name):
        super().__init__(process, sim_time=True, name=name)
        process.running -= 1   # never done: it spins until stopped
        self.matches.append((lambda: self.count_publishers(CLOCK), 1))

    def figures(self):
        """Return the ROS time it ended at (its last /clock), in ticks."""
        return {**super().figures(), 'clock_tick': self.get_clock().now().nanoseconds
                // PERIOD_NS}


ROLES = {'plant': Plant, 'attitude': Attitude, 'position': Position, 'injector': Injector,
         'recorder': Recorder}


def run_roles(roles, key, ticks, as_bytes, spin):
    """In a child: run ``roles`` on one EventsExecutor; 'ready', 'go' (stdin), a result line."""
    with RosSession() as session:   # SIGINT/SIGTERM end each loop below (session.stop)
        process = Process(key, ticks, as_bytes, session.context)
        sim_time = process.config.clock == 'nodes'
        nodes = {}
        for role in roles:
            if role.startswith('clock'):
                nodes[role] = ClockListener(process, f'sim_time_listener_{role[5:]}')
            elif role == 'plant':
                nodes[role] = Plant(process)
            else:
                nodes[role] = ROLES[role](process, sim_time=sim_time)
            nodes[role].wire()
            session.add(nodes[role])
        session.spin_until(lambda: all(node.matched() for node in nodes.values()))
        print('floor ready', flush=True)
        if 'plant' in nodes:
            sys.stdin.readline()   # 'go': every process is matched
            nodes['plant'].start()
        future = process.finished
        while session.running() and not future.done():
            if spin == 'future':   # the executor waits in C++ until the future or the timeout
                session.executor.spin_until_future_complete(future, timeout_sec=session.SPIN_S)
            else:
                session.spin_once()
        if process.running == 0 and not session.stop:
            print('floor result ' + json.dumps(
                {role: node.figures() for role, node in nodes.items() if node.done}),
                flush=True)
        while session.running():   # acknowledge, repair, until the parent is done with everyone
            session.spin_once()
        listeners = {role: node.figures() for role, node in nodes.items()
                     if isinstance(node, ClockListener)}
        if listeners:
            print('floor result ' + json.dumps(listeners), flush=True)


# The parent: start the stand-ins, time them, end them ----------------------------------------
class Children:
    """The stand-in processes of one measurement, each in a process group of its own."""

    def __init__(self):
        self.procs = []
        self.lines = queue.Queue()

    def start(self, argv, env, name):
        """Start one; its stdout lines go to ``lines`` as (name, line), None at its end."""
        proc = subprocess.Popen(argv, env=env, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                text=True, start_new_session=True,
                                preexec_fn=die_with_parent)
        proc.name = name
        self.procs.append(proc)

        def read():
            for line in proc.stdout:
                self.lines.put((name, line.strip()))
            self.lines.put((name, None))
        threading.Thread(target=read, daemon=True).start()
        return proc

    def wait_for(self, names, prefix, timeout_s, what):
        """Return {name: the rest of its first line starting with ``prefix``}."""
        got = {}
        deadline = time.monotonic() + timeout_s
        while set(names) - set(got):
            try:
                name, line = self.lines.get(timeout=max(0.0, deadline - time.monotonic()))
            except queue.Empty:
                raise TimeoutError(f'{what}: no "{prefix}" in {timeout_s:g} s from '
                                   f'{", ".join(sorted(set(names) - set(got)))}') from None
            if line is None:
                raise RuntimeError(f'{what}: {name} exited early (its stderr is above)')
            if line.startswith(prefix) and name not in got:
                got[name] = line[len(prefix):].strip()
        return got

    def stop(self, procs, timeout_s=10.0):
        """SIGTERM ``procs``' process groups, SIGKILL what is left after ``timeout_s``."""
        for proc in procs:
            if proc.poll() is None:
                try:
                    os.killpg(proc.pid, signal.SIGTERM)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + timeout_s
        for proc in procs:
            try:
                proc.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()


def measure(key, ticks, as_bytes, spin):
    """Fly configuration ``key`` once; return its figures."""
    config = CONFIGS[key]
    groups = [config.roles()] if config.composed else [[role] for role in config.roles()]
    children = Children()
    load_before = os.getloadavg()
    with flight_domain() as domain:   # $ROS_DOMAIN_ID, else one no other quad_ftc run holds
        try:
            env = ros_environment(domain)
            procs = {}
            for group in groups:
                name = '+'.join(group) if config.composed else group[0]
                argv = [sys.executable, os.path.abspath(__file__), '--child', ','.join(group),
                        '--config', key, '--ticks', str(ticks), '--publish',
                        'bytes' if as_bytes else 'message', '--spin', spin]
                procs[name] = children.start(argv, env, name)
            children.wait_for(procs, 'floor ready', 120.0, f'config {key} start-up')
            plant = next(name for name in procs if name.startswith('plant'))
            cpu0 = {name: cpu_seconds(proc.pid) for name, proc in procs.items()}
            procs[plant].stdin.write('go\n')
            procs[plant].stdin.flush()
            finishing = [n for n in procs if not n.startswith('clock')]
            results, cpu = {}, {}
            waiting = set(finishing)
            deadline_s = 60.0 + ticks * 0.02
            while waiting:   # each process's CPU as soon as it is done
                got = children.wait_for(waiting, 'floor result', deadline_s,
                                        f'config {key} flight')
                for name, text in got.items():
                    cpu[name] = cpu_seconds(procs[name].pid) - cpu0[name]
                    results.update(json.loads(text))
                waiting -= set(got)
            listeners = [n for n in procs if n.startswith('clock')]
            for name in listeners:
                cpu[name] = cpu_seconds(procs[name].pid) - cpu0[name]
            children.stop([procs[n] for n in listeners])
            if listeners:
                for text in children.wait_for(listeners, 'floor result', 10.0,
                                              f'config {key} /clock listeners').values():
                    results.update(json.loads(text))
        finally:
            children.stop(children.procs)
    return summarize(key, ticks, results, cpu, load_before, os.getloadavg())


def summarize(key, ticks, results, cpu, load_before, load_after):
    """Return one measurement's figures (and check losslessness and the clock)."""
    config = CONFIGS[key]
    wall_s = results['plant']['wall_s']
    received = sum(r['received'] for r in results.values())
    published = sum(r['published'] for r in results.values())
    clock_msgs = (ticks - 1) // CLOCK_EVERY + 1 if config.clock else 0
    sim_time_deliveries = clock_msgs * config.clock_readers()
    problems = []
    if 'recorder' in results and not results['recorder']['lossless']:
        r = results['recorder']
        problems.append(f'recorder: got {r["count"]}, expected {r["expected"]}, out of order '
                        f'{r["out_of_order"]}')
    last_clock = (clock_msgs - 1) * CLOCK_EVERY
    for role, r in results.items():
        if 'clock_tick' in r and r['clock_tick'] != last_clock:
            problems.append(f'{role}: ROS time at tick {r["clock_tick"]}, last /clock '
                            f'{last_clock}')
    return {'key': key, 'label': config.label, 'ticks': ticks, 'wall_s': wall_s,
            'us_per_tick': wall_s / ticks * 1e6, 'ticks_s': ticks / wall_s,
            'x_real_time': ticks / TICK_HZ / wall_s,
            'cpu_us_per_tick': {n: s / ticks * 1e6 for n, s in cpu.items()},
            'deliveries': (received + sim_time_deliveries) / ticks,
            'sim_time_deliveries': sim_time_deliveries / ticks,
            'publishes': published / ticks, 'held': results['plant']['held'],
            'load': (load_before[0], load_after[0]), 'problems': problems}


def print_one(f):
    """Print one measurement."""
    cpu = ', '.join(f'{n} {us:.0f}' for n, us in f['cpu_us_per_tick'].items())
    clock = (f' (of which {f["sim_time_deliveries"]:.2f} /clock to use_sim_time nodes: '
             'computed, their ROS time checked)' if f['sim_time_deliveries'] else '')
    print(f'config {f["key"]:>4} ({f["label"]}): {f["ticks"]} ticks in {f["wall_s"]:.2f} s: '
          f'{f["ticks_s"]:.0f} ticks/s, {f["us_per_tick"]:.0f} us/tick, '
          f'{f["x_real_time"]:.2f}x real time; per tick {f["deliveries"]:.2f} deliveries'
          f'{clock}, {f["publishes"]:.2f} publishes; CPU us/tick: {cpu} (total '
          f'{sum(f["cpu_us_per_tick"].values()):.0f}); recorder window held '
          f'{f["held"]} times; load average {f["load"][0]:.2f} -> {f["load"][1]:.2f}'
          + ('; PROBLEMS: ' + '; '.join(f['problems']) if f['problems'] else ''), flush=True)


def span(values, fmt):
    """Return 'lo-hi' of ``values`` in format ``fmt``."""
    lo, hi = format(min(values), fmt), format(max(values), fmt)
    return lo if lo == hi else f'{lo}-{hi}'


def print_summary(all_figures, keys):
    """Print a table of ranges per configuration."""
    print('\n| config | what | us/tick | x real time | CPU us/tick per process (total) | '
          'deliveries/tick | publishes/tick | lossless |')
    print('|---|---|---|---|---|---|---|---|')
    for key in keys:
        runs = [f for f in all_figures if f['key'] == key]
        if not runs:
            continue
        names = list(runs[0]['cpu_us_per_tick'])
        cpu = ', '.join(f'{n} {span([r["cpu_us_per_tick"][n] for r in runs], ".0f")}'
                        for n in names)
        total = span([sum(r['cpu_us_per_tick'].values()) for r in runs], '.0f')
        print(f'| {key} | {runs[0]["label"]} | {span([r["us_per_tick"] for r in runs], ".0f")} '
              f'| {span([r["x_real_time"] for r in runs], ".2f")} | {cpu} ({total}) | '
              f'{span([r["deliveries"] for r in runs], ".2f")} | '
              f'{span([r["publishes"] for r in runs], ".2f")} | '
              f'{"yes" if not any(r["problems"] for r in runs) else "NO"} |')
    loads = [x for f in all_figures for x in f['load']]
    print(f'\nload average (1 min) during the runs: {min(loads):.2f}-{max(loads):.2f} '
          f'on {os.cpu_count()} cores')


def main():
    """Measure the configurations asked for, interleaved, and print the figures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--ticks', type=int, default=10000,
                        help='lockstep ticks per measurement (default 10000: 20 s at 500 Hz)')
    parser.add_argument('--config', default='all',
                        help=f'comma-separated, of {", ".join(ORDER)}; or all (default)')
    parser.add_argument('--repeat', type=int, default=3,
                        help='rounds over the configurations (default 3)')
    parser.add_argument('--publish', choices=('bytes', 'message'), default='bytes',
                        help='publish pre-serialized bytes (default) or a reused message')
    parser.add_argument('--spin', choices=('future', 'once'), default='future',
                        help='spin_until_future_complete in C++ (default) or spin_once '
                             'per event')
    parser.add_argument('--child', help=argparse.SUPPRESS)
    args = parser.parse_args()
    keys = ORDER if args.config == 'all' else args.config.split(',')
    unknown = [k for k in keys if k not in CONFIGS]
    if unknown or args.ticks < POSITION_EVERY or args.repeat < 1:
        parser.error(f'--config: unknown {", ".join(unknown)} (of {", ".join(ORDER)})'
                     if unknown else '--ticks must be >= 5 and --repeat >= 1')
    if args.child:
        run_roles(args.child.split(','), keys[0], args.ticks, args.publish == 'bytes',
                  args.spin)
        return 0
    print(f'{args.ticks} ticks per run, {args.repeat} rounds over {", ".join(keys)}; '
          f'publish {args.publish}, spin {args.spin}; {os.cpu_count()} cores (shared)',
          flush=True)
    figures = []
    for _round in range(args.repeat):
        for key in keys:
            figures.append(measure(key, args.ticks, args.publish == 'bytes', args.spin))
            print_one(figures[-1])
    print_summary(figures, keys)
    return 1 if any(f['problems'] for f in figures) else 0


if __name__ == '__main__':
    sys.exit(main())
