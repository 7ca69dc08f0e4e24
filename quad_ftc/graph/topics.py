"""The one table of the graph's topics: name, type, QoS, units, frame, publisher, readers.

Nodes take names, types and QoS from here (quad_ftc/ros/common.py turns a row into an rclpy
QoSProfile); the recorder records every row with its QoS; the bag scorer reads the rows it
needs; the topic table of docs/graph.md is checked against this one by a test.

Two kinds of topic (docs/protocol.md, "QoS"):

* Streams (STREAM: reliable, volatile, keep last LOCKSTEP_DEPTH): one message per tick or
  per position tick, each answering one t_k. The deep history is what keeps them lossless:
  a reliable writer may drop a sample a reader has not acknowledged once ``depth`` newer
  ones are queued, and the recorder may lag the loop by up to RECORDER_WINDOW_TICKS
  (plant_sim holds the loop when it lags more). Volatile: a late joiner gets the next
  tick's message, never a replay of old ones.
* Latched state (LATCHED: reliable, transient_local, keep last 1): published on a change
  of state (a fault's level, a law switch, start and end of a flight) and once per simulated
  second, never per tick: a keep-last-1 writer cannot repair a message once the next one
  is written (per-tick statuses of a ramp were lost to the recorder, measured).
  A late joiner gets the one message in force now. Readers keep a deep history
  (``reader_depth``; a reader's depth is its own, independent of the writer's), so a burst
  of changes is not overwritten in a slow reader's queue.
"""

from dataclasses import dataclass

LOCKSTEP_DEPTH = 1000   # ticks a reader may lag without loss (2 s of flight at 500 Hz)
RECORDER_WINDOW_TICKS = 500   # plant_sim waits when the recorder is further behind

# Frame ids (REP 103 / 105): ENU world 'odom', FLU body 'base_link'.
WORLD_FRAME = 'odom'
BODY_FRAME = 'base_link'
ROTOR_NAMES = ('rotor_1', 'rotor_2', 'rotor_3', 'rotor_4')
# The state on position ticks only: the nodes that act once a position tick wake 5x less.
POSITION_TICK_STATE = '/quad/state/position_ticks'
# A world flight's true state, for the recorder only (docs/protocol.md).
TRUTH_STATE = '/quad/state/truth'
AXIS_NAMES = ('roll', 'pitch', 'yaw')


@dataclass(frozen=True)
class Qos:
    """A QoS in words: reliability, durability, history depth (writers; readers' own)."""

    reliability: str = 'reliable'       # 'reliable' | 'best_effort'
    durability: str = 'volatile'        # 'volatile' | 'transient_local'
    depth: int = LOCKSTEP_DEPTH         # the writer's history: what a late joiner can get
    reader_depth: int = None            # a reader's history (None: ``depth``)

    def describe(self):
        """Short text for docs and logs."""
        readers = (f' (readers keep last {self.reader_depth})'
                   if self.reader_depth not in (None, self.depth) else '')
        return f'{self.reliability}, {self.durability}, keep last {self.depth}{readers}'

    def depth_of(self, reader=False):
        """Return the history depth of a writer, or with ``reader`` of a reader."""
        return self.reader_depth if reader and self.reader_depth else self.depth


@dataclass(frozen=True)
class Topic:
    """One row of the table."""

    name: str
    msgtype: str          # ROS 2 interface name, e.g. 'nav_msgs/msg/Odometry'
    publisher: str
    subscribers: tuple
    qos: Qos
    units: str
    frame: str
    meaning: str
    per_tick: bool = True   # published once per attitude tick in lockstep
    only_with: tuple = ()   # the controllers whose flights have it (empty: every flight)
    world_only: bool = False   # only in a world flight (core/sim/world_tick.flight_world)


STREAM = Qos()
LATCHED = Qos(durability='transient_local', depth=1, reader_depth=LOCKSTEP_DEPTH)

TOPICS = (
    Topic('/clock', 'rosgraph_msgs/msg/Clock', 'plant_sim',
          ('recorder', 'every use_sim_time node'), STREAM, 's', '-',
          'simulation time, the only clock source; every clock_every_ticks ticks (default 5, '
          '100 Hz): nodes are driven by the state stamp, not by it', per_tick=False),
    Topic('/quad/state', 'nav_msgs/msg/Odometry', 'plant_sim',
          ('attitude_controller', 'fault_detector', 'recorder'), STREAM,
          'm, m/s, rad/s', f'{WORLD_FRAME} -> {BODY_FRAME}',
          'vehicle state at t_k: pose in odom (the paper plant: quaternion from ZYX Euler; '
          'the rigid body: its own quaternion), twist in base_link (REP 105); covariances '
          'unused (zero). In a world flight the state as measured (noise, bias, delay: '
          'what the controllers read), still stamped t_k; the truth is /quad/state/truth'),
    Topic(POSITION_TICK_STATE, 'nav_msgs/msg/Odometry', 'plant_sim',
          ('position_controller', 'fault_injector'), STREAM,
          'm, m/s, rad/s', f'{WORLD_FRAME} -> {BODY_FRAME}',
          '/quad/state decimated for the slower nodes: the same message, on every position '
          'tick (before /quad/state) and on every tick plant_sim republishes; not recorded '
          '(the bag has /quad/state)', per_tick=False),
    Topic(TRUTH_STATE, 'nav_msgs/msg/Odometry', 'plant_sim', ('recorder',), STREAM,
          'm, m/s, rad/s', f'{WORLD_FRAME} -> {BODY_FRAME}',
          "world flights: the vehicle's true state at t_k, laid out as /quad/state; for the "
          'bag alone (the scorecard scores the vehicle): no controller or detector reads it',
          world_only=True),
    Topic('/quad/imu', 'sensor_msgs/msg/Imu', 'plant_sim', ('fault_detector', 'recorder'),
          STREAM,
          'rad/s, m/s^2', BODY_FRAME,
          'world flights: the IMU sample of t_k (noise, bias): angular_velocity = gyro, '
          'linear_acceleration = accelerometer (specific force); orientation_covariance[0] '
          '= -1 (no orientation); each covariance diagonal = the per-sample white-noise '
          "variance; active_ftc's fault_detector fits it with tick k's state",
          world_only=True),
    Topic('/quad/wind', 'geometry_msgs/msg/Vector3Stamped', 'plant_sim', ('recorder',), STREAM,
          'm/s', WORLD_FRAME,
          'world flights: the air velocity over [t_k, t_k+1) (steady plus gusts), in odom',
          world_only=True),
    Topic('/quad/rotor_speed', 'sensor_msgs/msg/JointState', 'plant_sim', ('recorder',),
          STREAM, 'rad/s', '-',
          'world flights: per rotor (rotor_1..rotor_4) velocity = the rotor speed at t_k (the '
          "plant's rotor dynamics; /quad/rotor_cmd's velocity is the command)",
          world_only=True),
    Topic('/quad/rotor_effectiveness', 'sensor_msgs/msg/JointState', 'fault_injector',
          ('plant_sim', 'recorder'), STREAM, '1 (fraction)', '-',
          'per rotor (name rotor_1..rotor_4) position = effectiveness 1 - gamma_i applied '
          'over [t_k, t_k+1) (of the propeller faults, the runtime losses included); effort '
          '= that of the motor faults (mode: motor), only in a case with one (empty: all 1); '
          'one message per tick, sent a position period ahead (all the ticks up to the next '
          'position tick, on its state); the fault in force, latched: '
          '/quad/fault_injector/status'),
    Topic('/quad/attitude_setpoint', 'trajectory_msgs/msg/MultiDOFJointTrajectory',
          'position_controller', ('attitude_controller', 'recorder'), STREAM,
          'm, m/s, m/s^2, rad, rad/s, rad/s^2', WORLD_FRAME,
          'one point, joint base_link: translation/linear = position reference and its '
          'derivatives; rotation = attitude setpoint (ZYX Euler as quaternion), '
          'angular = Euler-angle rates and accelerations of the setpoint', per_tick=False),
    Topic('/quad/thrust_setpoint', 'geometry_msgs/msg/Vector3Stamped', 'position_controller',
          ('attitude_controller', 'recorder'), STREAM, 'N', BODY_FRAME,
          'collective thrust U1 (eq. 33) on z, stamped like the attitude setpoint; the pair '
          'is in force until the next position tick (a restarted attitude_controller gets '
          'it again: position_controller answers a tick plant_sim republishes)',
          per_tick=False),
    Topic('/quad/rotor_cmd', 'sensor_msgs/msg/JointState', 'attitude_controller',
          ('plant_sim', 'fault_detector', 'recorder'), STREAM, 'N, rad/s', '-',
          'per rotor (rotor_1..rotor_4) effort = commanded thrust F_i, velocity = rotor '
          'speed sqrt(F_i / b) of that command'),
    Topic('/quad/attitude_controller/internals', 'sensor_msgs/msg/JointState',
          'attitude_controller', ('recorder',), STREAM, 'rad/s, rad/s^2, rad/s^2', '-',
          "per axis (name roll, pitch, yaw): position = sliding surface s_i = e_i' + c_i e_i, "
          'velocity = switching gain Gamma_hat_i, effort = the RBF network output W_i^T V '
          '(its fault estimate; zero for NASMC). One message, not three, to keep the '
          "attitude loop's per-tick cost down"),
    Topic('/quad/fault_injector/status', 'diagnostic_msgs/msg/DiagnosticArray',
          'fault_injector', ('recorder',), LATCHED,
          '-', '-', 'one DiagnosticStatus per rotor (OK / WARN partial loss / ERROR total '
          'loss, with gamma and effectiveness); on a change of a rotor level, when a change '
          'has settled (the end of a ramp) and every simulated second: a late joiner gets the '
          'fault in force', per_tick=False),
    Topic('/quad/plant_sim/status', 'diagnostic_msgs/msg/DiagnosticArray', 'plant_sim',
          ('recorder',), LATCHED, 'ticks', '-',
          "one DiagnosticStatus 'plant_sim: inputs': mode, ticks so far, late_ticks (ticks "
          'integrated without their own rotor command: free-running only, the newest command '
          'held); free-running adds the runs of late ticks (inclusive tick ranges), the '
          'longest run and how far the plant fell behind the wall clock. At t = 0, at the '
          'last tick and, free-running, in each simulated second in which a run of late '
          'ticks ended', per_tick=False),
    Topic('/quad/rotor_effectiveness_estimate', 'sensor_msgs/msg/JointState', 'fault_detector',
          ('attitude_controller', 'recorder'), STREAM, '1 (fraction), 1 (flag)', '-',
          "active_ftc: shaped like /quad/rotor_effectiveness (rotor_1..rotor_4), the detector's "
          'fit of [t_k-1, t_k) from the state and the rotor commands only: position = '
          'estimated effectiveness, velocity = 1 on the rotor it finds at or near total loss, '
          'effort = 1 on each rotor in alarm', only_with=('active_ftc',)),
    Topic('/quad/fault_detector/status', 'diagnostic_msgs/msg/DiagnosticArray',
          'fault_detector', ('recorder',), LATCHED, '-', '-',
          'active_ftc: one DiagnosticStatus per rotor (OK / WARN in alarm / ERROR at or near '
          'total loss, with the estimate); on every change and every simulated second',
          per_tick=False, only_with=('active_ftc',)),
    Topic('/quad/attitude_controller/active_law', 'sensor_msgs/msg/JointState',
          'attitude_controller', ('recorder',), LATCHED, '-', '-',
          'active_ftc: names law, rotor: position = the law flying from this stamp on (0 '
          'MASMC, 1 reduced attitude) and the rotor it gave up (0: none); at start and on the '
          'switch', per_tick=False, only_with=('active_ftc',)),
    Topic('/quad/parameter_changes', 'rcl_interfaces/msg/ParameterEvent',
          'every quad_ftc node', ('recorder',), Qos(durability='transient_local', depth=100),
          '-', '-',
          'the runtime parameter changes a node accepted (`ros2 param set`), one message per '
          'node and tick: stamp = the tick from which they take effect (the first one the '
          'node computes with them), node, changed_parameters = the new values (the old '
          "ones: the node's provenance or its previous change); rerun and score read them",
          per_tick=False),
    Topic('/quad/provenance', 'std_msgs/msg/String', 'every quad_ftc node',
          ('recorder',), LATCHED, '-', '-',
          'YAML: node name, package version, every parameter value; once at start-up',
          per_tick=False),
    Topic('/quad/recorder/progress', 'rosgraph_msgs/msg/Clock', 'recorder', ('plant_sim',),
          Qos(depth=10), 's', '-',
          'the last tick every lockstep topic has been recorded up to: plant_sim holds the '
          'loop when the recorder falls RECORDER_WINDOW_TICKS behind', per_tick=False),
)

BY_NAME = {t.name: t for t in TOPICS}
# The recorder's own plumbing is not flight data: provenance goes into the bag's metadata;
# the decimated state is /quad/state again.
RECORDED = tuple(t for t in TOPICS if t.name not in (
    '/quad/recorder/progress', '/quad/provenance', POSITION_TICK_STATE))


def topic(name):
    """Return the row of topic ``name``."""
    return BY_NAME[name]


def recorded_in(controller, world=False):
    """Return the rows a flight with attitude law ``controller`` records (of RECORDED).

    ``world``: a world flight's (its sensors, truth, air and rotors: ``world_only`` rows).
    """
    return tuple(t for t in RECORDED if (not t.only_with or controller in t.only_with)
                 and (world or not t.world_only))


def world_topics():
    """Return the rows only a world flight has (plant_sim publishes, the recorder records)."""
    return tuple(t for t in TOPICS if t.world_only)


def markdown_table():
    """Render the table for docs/graph.md (a test keeps the page's copy equal to it)."""
    lines = ['| topic | type | units | frame | QoS | publisher | subscribers | fields |',
             '|---|---|---|---|---|---|---|---|']
    for t in TOPICS:
        lines.append(f'| `{t.name}` | `{t.msgtype}` | {t.units} | {t.frame} | '
                     f'{t.qos.describe()} | {t.publisher} | {", ".join(t.subscribers)} | '
                     f'{t.meaning} |')
    return '\n'.join(lines)
