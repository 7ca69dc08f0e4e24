"""A FlightLog rebuilt from a bag's topics alone, for the one scorecard definition.

The true fault comes from /quad/rotor_effectiveness, the reference from the setpoint
topics, the state from /quad/state through the same Odometry conversion the controllers
use: a bag recorded with plain ``ros2 bag record`` of these topics scores too.
"""

from dataclasses import dataclass

import numpy as np
from quad_ftc.bag import BagError, open_bag
from quad_ftc.core.control.position import AttitudeSetpoint
from quad_ftc.core.flight_log import FlightLog
from quad_ftc.core.frames import odometry_to_state, quaternion_to_euler
from quad_ftc.core.timing import stamp_to_s
import yaml

NEEDED = ('/quad/state', '/quad/rotor_cmd', '/quad/rotor_effectiveness',
          '/quad/attitude_setpoint', '/quad/thrust_setpoint')
OPTIONAL = ('/quad/attitude_controller/internals',)


@dataclass
class BagFlight:
    """A bag's flight: its log and what its provenance says."""

    log: FlightLog
    case_name: str
    controller_name: str
    has_network: bool
    custom_data: dict
    message_counts: dict


def _ns(stamp):
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def _provenance(custom):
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


def read_flight(path, allow_truncated=False):
    """Read a bag in one pass, decoding only the topics the scorecard needs."""
    with open_bag(path, allow_truncated=allow_truncated) as bag:
        missing = [t for t in NEEDED if t not in bag.topics]
        if missing:
            raise BagError(f'{path}: not a quad_ftc flight: missing topic(s) '
                           f'{", ".join(missing)}')
        per_topic = {t: {} for t in NEEDED + OPTIONAL}
        for topic, _, msg in bag.decoded(topics=NEEDED + OPTIONAL):
            per_topic[topic][_ns(msg.header.stamp)] = msg
        custom = dict(bag.custom_data)
        counts = {name: info.count for name, info in bag.topics.items()}
    return _assemble(path, per_topic, custom, counts)


def _assemble(path, per_topic, custom, counts):
    states = per_topic['/quad/state']
    commands = per_topic['/quad/rotor_cmd']
    ticks = sorted(t for t in states if t in commands)   # a cut flight ends on a full tick
    if not ticks:
        raise BagError(f'{path}: no complete tick (state and rotor command) in the bag')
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
            traj = per_topic['/quad/attitude_setpoint'][stamp]
            point = traj.points[0]
            r, w, a = (point.transforms[0].rotation, point.velocities[0].angular,
                       point.accelerations[0].angular)
            setpoint = AttitudeSetpoint(
                stamp_to_s(stamp), quaternion_to_euler(r.x, r.y, r.z, r.w), (w.x, w.y, w.z),
                (a.x, a.y, a.z), per_topic['/quad/thrust_setpoint'][stamp].vector.z)
            tr = point.transforms[0].translation
            reference = (tr.x, tr.y, tr.z)
        if setpoint is None:
            raise BagError(f'{path}: tick {stamp_to_s(t_ns):g} s has no attitude setpoint')
        odom = states[t_ns]
        p, o = odom.pose.pose.position, odom.pose.pose.orientation
        v, w = odom.twist.twist.linear, odom.twist.twist.angular
        rows['t'].append(stamp_to_s(t_ns))
        rows['state'].append(odometry_to_state(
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
    case_name, regulates_xy, controller = _provenance(custom)
    pos_ref = np.array(rows['pos_ref'])
    att_ref = np.array(rows['att_ref'])
    if regulates_xy is None:   # a bag without provenance: cases 1-2 hold x, y and pitch
        regulates_xy = bool(np.ptp(pos_ref[:, :2]) > 0.0 or np.any(att_ref[:, 1] != 0.0))
    log = FlightLog(np.array(rows['t']), np.array(rows['state']), pos_ref, att_ref,
                    np.array(rows['forces']).reshape(-1, 4), np.array(rows['eff']),
                    tele[:, 0:3].copy(), tele[:, 3:6].copy(), tele[:, 6:9].copy(),
                    regulates_xy=regulates_xy)
    has_network = bool(np.any(log.fault_estimate != 0.0)) if controller is None \
        else controller == 'masmc'
    return BagFlight(log, case_name or 'unknown', controller or
                     ('masmc' if has_network else 'nasmc'), has_network, custom, counts)
