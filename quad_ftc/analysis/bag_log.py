"""A FlightLog rebuilt from a bag's topics alone, for the one scorecard definition.

The true fault comes from /quad/rotor_effectiveness, the reference from the setpoint
topics, the state from /quad/state through the same Odometry conversion the controllers
use: a bag recorded with plain ``ros2 bag record`` of these topics scores too.

A world flight's bag (its plant_sim publishes /quad/state/truth) scores the vehicle: the
state is the truth, and /quad/state, what the controllers read, is the log's measured
state; the IMU, wind and rotor speed columns come from their topics, and the effectiveness
is position times effort (the propeller and the motor faults), as ClosedLoop logs it.
"""

from dataclasses import dataclass
import functools

import numpy as np
from quad_ftc.analysis import cdr
from quad_ftc.analysis.provenance import parameter_changes
from quad_ftc.bag import BagError, open_bag
from quad_ftc.core.control.position import AttitudeSetpoint
from quad_ftc.core.model.frames import odometry_to_state_arrays, quaternion_to_euler_arrays
from quad_ftc.core.sim.flight_log import FlightLog
from quad_ftc.core.sim.scenario import controller_label, uses_network
from quad_ftc.core.sim.termination import CRASHED, DIVERGED
from quad_ftc.core.timing import stamp_to_s
import yaml

NEEDED = ('/quad/state', '/quad/rotor_cmd', '/quad/rotor_effectiveness',
          '/quad/attitude_setpoint', '/quad/thrust_setpoint')
OPTIONAL = ('/quad/attitude_controller/internals',)
# active_ftc flights only: the fault detector's estimate and the law in force.
ACTIVE_FTC = ('/quad/rotor_effectiveness_estimate', '/quad/attitude_controller/active_law')
# World flights only: the truth, the IMU sample, the air and the rotor speeds (FlightLog order).
TRUTH = '/quad/state/truth'
WORLD = (TRUTH, '/quad/imu', '/quad/wind', '/quad/rotor_speed')
# The motor faults' effectiveness: /quad/rotor_effectiveness's effort, read apart (empty in
# a case without motor faults: all 1).
EFFORT = '/quad/rotor_effectiveness effort'


@dataclass
class BagFlight:
    """A bag's flight: its log and what its provenance says."""

    log: FlightLog
    case_name: str
    controller_name: str
    has_network: bool
    custom_data: dict
    message_counts: dict
    parameter_changes: list = ()   # runtime `ros2 param set`s (analysis/provenance.py)


def flight_provenance(custom):
    """(case name, regulates_xy or None, controller name) from the bag's metadata."""
    case_name = controller = None
    regulates_xy = None
    if 'quad_ftc/case_yaml' in custom:
        try:
            case = yaml.safe_load(custom['quad_ftc/case_yaml'])
            case_name = case.get('name')
            regulates_xy = case.get('reference', {}).get('kind') != 'roll_profile'
        except (yaml.YAMLError, AttributeError):
            pass
    params = custom.get('quad_ftc/parameters/attitude_controller')
    if params:
        try:
            controller = yaml.safe_load(params)['parameters']['controller']
        except (yaml.YAMLError, KeyError, TypeError):
            pass
    return case_name, regulates_xy, controller


# What the scorer reads from each topic: (type, field paths, row width).
JOINT_ARRAYS = ('position', 'velocity', 'effort')
_POINT = ('points[0].transforms[0]', 'points[0].velocities[0].angular',
          'points[0].accelerations[0].angular')
TOPIC_READS = {
    '/quad/state': (cdr.ODOMETRY, ('pose.pose', 'twist.twist'), 13),
    '/quad/rotor_cmd': (cdr.JOINT_STATE, ('effort',), 4),
    '/quad/rotor_effectiveness': (cdr.JOINT_STATE, ('position',), 4),
    '/quad/attitude_setpoint': (cdr.TRAJECTORY, _POINT, 13),
    '/quad/thrust_setpoint': (cdr.VECTOR3_STAMPED, ('vector',), 3),
    '/quad/attitude_controller/internals': (cdr.JOINT_STATE, JOINT_ARRAYS, 9),
    '/quad/rotor_effectiveness_estimate': (cdr.JOINT_STATE, JOINT_ARRAYS, 12),
    '/quad/attitude_controller/active_law': (cdr.JOINT_STATE, ('position',), 2),
    TRUTH: (cdr.ODOMETRY, ('pose.pose', 'twist.twist'), 13),
    '/quad/imu': (cdr.IMU, ('angular_velocity', 'linear_acceleration'), 6),
    '/quad/wind': (cdr.VECTOR3_STAMPED, ('vector',), 3),
    '/quad/rotor_speed': (cdr.JOINT_STATE, ('velocity',), 4),
}
# Reads of a topic besides its TOPIC_READS one: name -> (topic, type, field paths, width).
SECOND_READS = {EFFORT: ('/quad/rotor_effectiveness', cdr.JOINT_STATE, ('effort',), 4)}
# Stamps below this convert to seconds exactly alike as int64 arrays and as Python ints.
_EXACT_NS = 2**53


@dataclass
class TopicRows:
    """One topic's messages, one per stamp: the last one in file order, as a dict would keep.

    ``stamps_ns`` sorted ascending; ``values`` the decoded row of each; ``usable`` whether
    it has the fields the scorer needs.
    """

    stamps_ns: np.ndarray
    values: np.ndarray
    usable: np.ndarray

    @classmethod
    def of(cls, parts, width):
        """Merge decoded chunks (in file order) and keep the last message of each stamp."""
        if not parts:
            return cls(np.zeros(0, dtype=np.int64), np.zeros((0, width)),
                       np.zeros(0, dtype=bool))
        stamps, values, usable = (np.concatenate(p) for p in zip(*parts))
        unique, first_reversed = np.unique(stamps[::-1], return_index=True)
        last = len(stamps) - 1 - first_reversed
        return cls(unique, values[last], usable[last])

    def find(self, stamps_ns):
        """(index, found) of each stamp in ``stamps_ns`` among this topic's stamps."""
        index = np.searchsorted(self.stamps_ns, stamps_ns)
        clipped = np.minimum(index, max(len(self.stamps_ns) - 1, 0))
        found = (index < len(self.stamps_ns)) & (self.stamps_ns[clipped] == stamps_ns) \
            if len(self.stamps_ns) else np.zeros(len(stamps_ns), dtype=bool)
        return clipped, found


def _seconds(stamps_ns):
    """stamp_to_s of every stamp, to the bit as it converts one Python int."""
    if len(stamps_ns) and np.max(np.abs(stamps_ns)) >= _EXACT_NS:
        return np.array([stamp_to_s(int(t)) for t in stamps_ns], dtype=np.float64)
    return stamp_to_s(stamps_ns.astype(np.int64))


def read_topics(path, allow_truncated=False):
    """Read a bag in one pass and decode only the fields the scorecard needs.

    Returns ({topic: TopicRows}, custom_data, {topic: message count}, the runtime
    parameter changes).
    """
    with open_bag(path, allow_truncated=allow_truncated) as bag:
        missing = [t for t in NEEDED if t not in bag.topics]
        if missing:
            raise BagError(f'{path}: not a quad_ftc flight: missing topic(s) '
                           f'{", ".join(missing)}')
        topics = [t for t in NEEDED + OPTIONAL + ACTIVE_FTC + WORLD if t in bag.topics]
        for topic in topics:
            msgtype = bag.topics[topic].msgtype
            if msgtype != TOPIC_READS[topic][0]:
                raise BagError(f'{path}: topic {topic} has type {msgtype}, expected '
                               f'{TOPIC_READS[topic][0]}')
        reads = {t: (t, *TOPIC_READS[t]) for t in topics}
        reads.update({name: read for name, read in SECOND_READS.items() if read[0] in topics})
        decoders = {name: cdr.Decoder(*read[1:], functools.partial(bag.decode, read[0]),
                                      bag.definitions(read[0])) for name, read in reads.items()}
        parts = {name: [] for name in reads}
        for buffer, spans in bag.message_spans(topics):
            for name, read in reads.items():
                if read[0] in spans:
                    parts[name].append(decoders[name](buffer, *spans[read[0]]))
        custom = dict(bag.custom_data)
        counts = {name: info.count for name, info in bag.topics.items()}
        changes = parameter_changes(bag, custom)
    widths = {**{t: TOPIC_READS[t][2] for t in NEEDED + OPTIONAL + ACTIVE_FTC + WORLD},
              **{name: read[3] for name, read in SECOND_READS.items()}}
    rows = {name: TopicRows.of(parts.get(name, []), width) for name, width in widths.items()}
    return rows, custom, counts, changes


def read_flight(path, allow_truncated=False):
    """Read a bag in one pass, decoding only the topics the scorecard needs."""
    rows, custom, counts, changes = read_topics(path, allow_truncated)
    with np.errstate(all='ignore'):   # a tumbling flight's inf and NaN, silent as floats are
        flight = _assemble(path, rows, custom, counts)
    flight.parameter_changes = changes
    return flight


def _check_usable(path, topic, rows, used, what):
    bad = np.flatnonzero(~rows.usable[used])
    if len(bad):
        t_ns = int(rows.stamps_ns[used[bad[0]]])
        raise BagError(f'{path}: {topic} at {stamp_to_s(t_ns):g} s: {what}')


def _assemble(path, rows, custom, counts):
    """Build the FlightLog of every complete tick, as the per-tick loop it replaced did.

    A tick is a stamp with both a state and a rotor command (a cut flight ends on a full
    tick); the setpoint in force is the last one (attitude and thrust both) stamped at or
    before it, extrapolated to the tick; the effectiveness is held from the last tick that
    had one; internals missing at a tick are zeros.
    """
    states, commands = rows['/quad/state'], rows['/quad/rotor_cmd']
    ticks_ns, state_at, command_at = np.intersect1d(states.stamps_ns, commands.stamps_ns,
                                                    assume_unique=True, return_indices=True)
    in_world = bool(len(rows[TRUTH].stamps_ns))
    if in_world:   # a complete tick has every world topic too (a cut bag ends on one)
        complete = np.ones(len(ticks_ns), dtype=bool)
        for topic in WORLD:
            complete &= rows[topic].find(ticks_ns)[1]
        ticks_ns, state_at, command_at = (a[complete] for a in (ticks_ns, state_at, command_at))
    if not len(ticks_ns):
        raise BagError(f'{path}: no complete tick (state and rotor command) in the bag')
    attitude, thrust = rows['/quad/attitude_setpoint'], rows['/quad/thrust_setpoint']
    setpoint_ns, attitude_at, thrust_at = np.intersect1d(
        attitude.stamps_ns, thrust.stamps_ns, assume_unique=True, return_indices=True)
    in_force = np.searchsorted(setpoint_ns, ticks_ns, side='right') - 1
    if in_force[0] < 0:
        raise BagError(f'{path}: tick {stamp_to_s(int(ticks_ns[0])):g} s has no attitude '
                       'setpoint')
    used = np.unique(in_force)
    _check_usable(path, '/quad/attitude_setpoint', attitude, attitude_at[used],
                  'no point with a transform, a velocity and an acceleration')
    _check_usable(path, '/quad/rotor_cmd', commands, command_at,
                  'expected 4 effort values (rotor thrusts)')
    t_s = _seconds(ticks_ns)
    trajectory = attitude.values[attitude_at[used]]
    setpoint = AttitudeSetpoint(
        _seconds(setpoint_ns[used]),
        quaternion_to_euler_arrays(*trajectory[:, 3:7].T), tuple(trajectory[:, 7:10].T),
        tuple(trajectory[:, 10:13].T), thrust.values[thrust_at[used], 2])
    # Row k of the setpoint arrays is setpoint used[k]; each tick takes the one in force.
    held = np.searchsorted(used, in_force)
    in_force_at_tick = AttitudeSetpoint(
        setpoint.stamp_s[held], tuple(a[held] for a in setpoint.angles_rad),
        tuple(r[held] for r in setpoint.rates_rad_s),
        tuple(a[held] for a in setpoint.accelerations_rad_s2), setpoint.thrust_n[held])
    att_ref = np.column_stack(in_force_at_tick.at(t_s)[0])
    pos_ref = np.ascontiguousarray(trajectory[held, 0:3])

    effectiveness = rows['/quad/rotor_effectiveness']
    eff_at, has_eff = effectiveness.find(ticks_ns)
    _check_usable(path, '/quad/rotor_effectiveness', effectiveness, eff_at[has_eff],
                  'expected 4 position values (rotor effectiveness)')
    applied = _applied_effectiveness(effectiveness, rows[EFFORT])
    # Tick k holds the effectiveness of the last tick at or before it that had a message.
    last = np.maximum.accumulate(np.where(has_eff, np.arange(len(ticks_ns)), -1))
    eff = np.ones((len(ticks_ns), 4))
    eff[last >= 0] = applied[eff_at[last[last >= 0]]]
    internals = rows['/quad/attitude_controller/internals']
    law_at, has_law = internals.find(ticks_ns)
    _check_usable(path, '/quad/attitude_controller/internals', internals, law_at[has_law],
                  'expected 3 position, velocity and effort values (roll, pitch, yaw)')
    tele = np.zeros((len(ticks_ns), 9))
    tele[has_law] = internals.values[law_at[has_law]]

    case_name, regulates_xy, controller = flight_provenance(custom)
    if regulates_xy is None:   # a bag without provenance: cases 1-2 hold x, y and pitch
        regulates_xy = bool(np.ptp(pos_ref[:, :2]) > 0.0 or np.any(att_ref[:, 1] != 0.0))
    # What the controllers read: the state itself, or in a world its measurement.
    seen_fields = states.values[state_at]
    seen = odometry_to_state_arrays(seen_fields)
    world = _world_columns(path, rows, ticks_ns, seen, seen_fields) if in_world else {}
    detection = _detection_columns(path, rows, ticks_ns, seen, setpoint_ns[used][held],
                                   att_ref)
    log = FlightLog(t_s, world.pop('state', seen), pos_ref, att_ref,
                    np.ascontiguousarray(commands.values[command_at]), eff,
                    tele[:, 0:3].copy(), tele[:, 3:6].copy(), tele[:, 6:9].copy(),
                    regulates_xy=regulates_xy, **detection, **world)
    has_network = bool(np.any(log.fault_estimate != 0.0)) if controller is None \
        else uses_network(controller)
    # An outside law's label is its class's name, as ``sim`` shows it (docs/laws.md).
    label = controller_label(controller) if controller else \
        ('masmc' if has_network else 'nasmc')
    return BagFlight(log, case_name or 'unknown', label, has_network, custom, counts)


def _applied_effectiveness(position, effort):
    """Each message's effectiveness as it acts: position times effort, where it has an effort.

    A case without motor faults sends none (all 1): its position is the effectiveness.
    """
    values = position.values
    if np.any(effort.usable):
        if not np.array_equal(effort.stamps_ns, position.stamps_ns):   # the same messages
            raise AssertionError('one topic decoded to two sets of stamps')
        values = values.copy()
        values[effort.usable] = values[effort.usable] * effort.values[effort.usable]
    return values


def _world_columns(path, rows, ticks_ns, measured, measured_fields):
    """Return a world flight's columns at each tick: the truth as ``state``, WORLD_COLUMNS'.

    ``measured``: the measured 12-states, from ``measured_fields``, their Odometry fields.
    """
    columns = {}
    for topic, what in zip(WORLD, ('13 odometry values', '6 gyro and accelerometer values',
                                   '3 air velocity values', '4 velocity values (rotor speeds)')):
        at, _ = rows[topic].find(ticks_ns)   # found at every complete tick
        _check_usable(path, topic, rows[topic], at, f'expected {what}')
        columns[topic] = rows[topic].values[at]
    return {'state': odometry_to_state_arrays(columns[TRUTH]), 'measured_state': measured,
            'imu': columns['/quad/imu'], 'wind_m_s': columns['/quad/wind'],
            'rotor_speed_rad_s': columns['/quad/rotor_speed'],
            'measured_quaternion_xyzw': np.ascontiguousarray(measured_fields[:, 3:7]),
            'true_quaternion_xyzw': np.ascontiguousarray(columns[TRUTH][:, 3:7])}


def _detection_columns(path, rows, ticks_ns, state, setpoint_stamps_ns, att_ref):
    """active_ftc's FlightLog columns from its topics ({} for a flight without them).

    The estimate of each tick (held over a tick without one); the law in force (its last
    message at or before the tick, MASMC before any); and, on the ticks the reduced-attitude
    law flew, the attitude reference's yaw set to the yaw of the state at the setpoint's
    stamp, as the law took it (``ActiveFtc.update``; ``state``: what the law read, in a
    world the measured state). ``att_ref`` is changed in place.
    """
    estimates = rows['/quad/rotor_effectiveness_estimate']
    if not len(estimates.stamps_ns):
        return {}
    at, found = estimates.find(ticks_ns)
    _check_usable(path, '/quad/rotor_effectiveness_estimate', estimates, at[found],
                  'expected 4 position, velocity and effort values (rotor_1..rotor_4)')
    last = np.maximum.accumulate(np.where(found, np.arange(len(ticks_ns)), -1))
    values = np.zeros((len(ticks_ns), 12))
    values[:, 0:4] = 1.0
    values[last >= 0] = estimates.values[at[last[last >= 0]]]
    laws = rows['/quad/attitude_controller/active_law']
    _check_usable(path, '/quad/attitude_controller/active_law', laws,
                  np.arange(len(laws.stamps_ns)), 'expected 2 position values (law, rotor)')
    in_force = np.searchsorted(laws.stamps_ns, ticks_ns, side='right') - 1
    active = np.where(in_force >= 0, laws.values[np.maximum(in_force, 0), 0], 0.0)
    reduced = np.flatnonzero(active > 0.0)
    if len(reduced):
        source = np.searchsorted(ticks_ns, setpoint_stamps_ns[reduced])
        att_ref[reduced, 2] = state[np.minimum(source, len(ticks_ns) - 1), 5]
    return {'effectiveness_estimate': values[:, 0:4].copy(),
            'detector_alarm': values[:, 8:12].copy(), 'active_law': active}


def score_bag(path):
    """Read a bag and score it: (BagFlight, the vehicle its provenance names, scorecard).

    The one way a bag is scored (``quad-ftc score``, ``compare``, ``report``); the card's
    ``bag`` is the path and its wall time None (a bag does not know how long it took).
    """
    from quad_ftc.analysis.provenance import vehicle_file_of
    from quad_ftc.core.model.vehicle import load_vehicle
    from quad_ftc.core.score.metrics import scorecard
    flight = read_flight(path)
    vehicle = load_vehicle(vehicle_file_of(flight.custom_data))
    card = scorecard(flight.log, vehicle, flight.case_name, flight.controller_name, None,
                     has_network=flight.has_network)
    card['bag'] = str(path)
    if flight.parameter_changes:   # the faults they made are in the applied effectiveness
        card['parameter_changes'] = flight.parameter_changes
    name_if_incomplete(card, flight)
    return flight, vehicle, card


def name_if_incomplete(card, flight):
    """Say in ``card`` that the bag holds less of the flight than its case flew, if so.

    A bag cut short (the recorder killed, a full disk) and repaired ends before the case's
    duration_s without a crash or divergence to end it: its metrics score what was
    recorded, so the card says ``incomplete`` (what was recorded, and the repair) and its
    outcome_reason starts with it (issue 24: a repaired 17.5 of 30 s scored ``degraded``).
    """
    try:
        duration_s = float(yaml.safe_load(flight.custom_data['quad_ftc/case_yaml'])
                           ['duration_s'])
    except (KeyError, TypeError, ValueError, yaml.YAMLError):
        return
    t_s = flight.log.t_s
    tick_s = float(t_s[1] - t_s[0]) if len(t_s) > 1 else 0.0
    if card['outcome'] in (CRASHED, DIVERGED) or card['sim_time_s'] >= duration_s - tick_s:
        return
    text = f'{card["sim_time_s"]:g} of {duration_s:g} s recorded'
    repair = flight.custom_data.get('quad_ftc_repair')
    if repair:
        text += f' (a repaired bag: {repair})'
    card['incomplete'] = text
    card['outcome_reason'] = f'incomplete flight, {text}; {card["outcome_reason"]}'
