"""fault_injector: owns the fault schedule and publishes each tick's rotor effectiveness.

The schedule comes from the case file (``case``); on top of it, ``rotor_N_loss`` (gamma in
[0, 1]) injects a fault at run time (``ros2 param set /fault_injector rotor_2_loss 0.5``),
effective from the next position tick, which /quad/parameter_changes names (the bag
records it). ``runtime_losses`` replays such changes at the ticks a recorded flight took
them (``quad-ftc rerun``): from the first position tick at or after each entry's time, the
node sets its own ``rotor_N_loss`` as the entry says, so the rerun's bag records the same
changes.

Woken by the state of each position tick (POSITION_TICK_STATE), it sends one JointState
(position = 1 - gamma per rotor) for each tick from there up to the next position tick: the
schedule is known ahead, and the node wakes once a position period instead of every tick. A
republished tick gets the same messages again, from its own tick on. A DiagnosticArray with
one status per rotor (latched: the fault in force) goes out on a change of a rotor's level,
when a change has settled, and every simulated second, stamped with its tick.

A case with a fault of ``mode: motor`` (core/model/faults.py) sends the two modes apart, as
the plant applies them: position = the propeller faults' effectiveness times the runtime
losses, effort = the motor faults'. Any other case sends no effort (read as all 1), so its
messages keep their bytes. The status grades the product of the two.
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

from quad_ftc.core.config.parse import Field
from quad_ftc.core.model.faults import parse_loss_changes, ROTOR_COUNT
from quad_ftc.core.sim.build import tick_count
from quad_ftc.core.sim.scenario import FLIGHT_FIELDS, INPUT_FIELDS
from quad_ftc.core.timing import NS_PER_S, period_ns, stamp_to_s
from quad_ftc.graph.topics import POSITION_TICK_STATE, ROTOR_NAMES
from quad_ftc.ros.common import QuadNode, run, set_stamp
from quad_ftc.ros.messages import effectiveness_writer
from quad_ftc.ros.wire import cdr_stamp_ns
from rclpy.parameter import Parameter

FIELDS = {
    'case': INPUT_FIELDS['case'],
    **{f'rotor_{i}_loss': Field('float', default=0.0, minimum=0.0, maximum=1.0,
                                description=f'extra loss of effectiveness gamma on rotor {i}, '
                                            'in [0, 1], applied at run time from the next '
                                            'position tick on top of the schedule')
       for i in range(1, ROTOR_COUNT + 1)},
    'runtime_losses': Field('str', default='',
                            description='runtime loss changes to replay, YAML [[t_s, rotor, '
                                        'loss], ...]: from the first tick at or after t_s, '
                                        'rotor_<rotor>_loss becomes loss ("": none; quad-ftc '
                                        'rerun writes it from a bag)'),
    **FLIGHT_FIELDS,
}


def status_levels(effectiveness):
    """Each rotor's status level: 0 healthy, 1 partial loss, 2 total loss (None: none yet)."""
    if effectiveness is None:
        return None
    losses = [1.0 - e for e in effectiveness]   # as _publish_status grades them
    return tuple(0 if loss <= 0.0 else (1 if loss < 1.0 else 2) for loss in losses)


class FaultInjector(QuadNode):
    """Per-tick effectiveness = schedule(t) x (1 - runtime loss)."""

    node_name = 'fault_injector'
    read_only = ('case', 'runtime_losses', 'physics_rate_hz', 'attitude_rate_hz',
                 'position_rate_hz')
    warms_kernels = True   # the schedule is a compiled function (core/model/faults.py)

    def __init__(self, **node_options):
        super().__init__(self.node_name, FIELDS, **node_options)
        self.effectiveness_pub = self.publisher_for('/quad/rotor_effectiveness')
        self.status_pub = self.publisher_for('/quad/fault_injector/status')
        self.subscribe(POSITION_TICK_STATE, self._on_state, raw=True)
        self.motor = self.config['case'].faults.has_motor_faults
        self.effectiveness_wire = effectiveness_writer(self.motor)
        flight = self.config['flight']
        self.period_ns = period_ns(flight.attitude_rate_hz)
        self.every = flight.position_every
        self.n_ticks = tick_count(self.config['case'], flight)
        self.last = None
        self.last_status_ns = None
        self.sent = {}           # t_ns -> the effectiveness of the last window, as published
        self.unreported = False  # the effectiveness changed since the last status
        self.replay = list(self.config['runtime_losses'])   # entries still to come
        self.publish_provenance({'case_file': str(self.config['case'].source)})

    def validate(self, values):
        """Load the case's schedule and the runtime losses to replay."""
        config = self.load_inputs(values, case=True, flight=True)
        config['runtime_losses'] = parse_loss_changes(values['runtime_losses'],
                                                      f'{self.node_name}: runtime_losses')
        return config

    def apply_config(self, config):
        """Log a runtime injection (it applies from the next position tick)."""
        losses = [config[f'rotor_{i}_loss'] for i in range(1, ROTOR_COUNT + 1)]
        self.get_logger().warning(f'runtime losses now {losses} (from the next position tick)')

    def effectiveness_at(self, t_s):
        """Return each rotor's effectiveness at ``t_s``: the schedule times runtime losses.

        With motor faults in the case: (propeller faults times runtime losses, motor faults),
        8 floats, as the message carries them.
        """
        faults = self.config['case'].faults
        if self.motor:
            scheduled, motor = faults.split_effectiveness(t_s)
        else:
            scheduled, motor = faults.effectiveness(t_s), ()
        return tuple(e * (1.0 - self.config[f'rotor_{i + 1}_loss'])
                     for i, e in enumerate(scheduled)) + tuple(motor)

    def _on_state(self, data):
        t_ns = cdr_stamp_ns(data)   # only the stamp is needed: no deserialization
        if t_ns in self.sent:
            # A tick plant_sim republished (it waited input_timeout_s for it): the same
            # answers again, from that tick on, in case ours never reached it.
            for tick_ns in sorted(s for s in self.sent if s >= t_ns):
                self.effectiveness_pub.publish(self.sent[tick_ns])
            return
        k = t_ns // self.period_ns
        next_position_tick = (k // self.every + 1) * self.every
        t_s = stamp_to_s(t_ns)
        if self.replay and self.replay[0][0] <= t_s:
            self._replay_until(t_s)
        self.on_tick(t_ns)
        self.sent = {}
        for j in range(k, max(k + 1, min(self.n_ticks, next_position_tick))):
            tick_ns = j * self.period_ns
            effectiveness = self.effectiveness_at(stamp_to_s(tick_ns))
            self.sent[tick_ns] = self.effectiveness_wire.encode(tick_ns, effectiveness)
            self.effectiveness_pub.publish(self.sent[tick_ns])
            if self.motor:   # the status grades what acts: propeller times motor
                effectiveness = tuple(a * b for a, b in zip(effectiveness[:ROTOR_COUNT],
                                                            effectiveness[ROTOR_COUNT:]))
            self._report(tick_ns, effectiveness)

    def _report(self, t_ns, effectiveness):
        """Publish the fault status at tick ``t_ns`` if it is due.

        The status is latched state (keep last 1): on a change of a rotor's level, on the
        tick a change has settled (a ramp's end: the value it reached) and every simulated
        second, never on every tick of a ramp. A keep-last-1 writer cannot repair one
        message once the next is written, and per-tick statuses were lost to the recorder
        (45 of a 50-tick ramp's, measured); the per-tick values are the stream's.
        """
        changed = effectiveness != self.last
        self.unreported = self.unreported or changed
        if (self.last_status_ns is None or t_ns < self.last_status_ns
                or status_levels(effectiveness) != status_levels(self.last)
                or (self.unreported and not changed)
                or t_ns - self.last_status_ns >= NS_PER_S):
            self._publish_status(t_ns, effectiveness)
        self.last = effectiveness

    def _replay_until(self, t_s):
        """Set rotor_N_loss as the replayed entries due by ``t_s`` say (as a runtime set)."""
        while self.replay and self.replay[0][0] <= t_s:
            _, rotor, loss = self.replay.pop(0)
            result = self.set_parameters([Parameter(f'rotor_{rotor}_loss', value=loss)])[0]
            if not result.successful:   # validated with runtime_losses: cannot happen
                raise RuntimeError(f'runtime_losses: {result.reason}')

    def _publish_status(self, t_ns, effectiveness):
        msg = DiagnosticArray()
        set_stamp(msg.header.stamp, t_ns)
        for name, eff in zip(ROTOR_NAMES, effectiveness):
            loss = 1.0 - eff
            if loss <= 0.0:
                level, text = DiagnosticStatus.OK, 'healthy'
            elif loss < 1.0:
                level, text = DiagnosticStatus.WARN, f'loss of effectiveness {loss:.3f}'
            else:
                level, text = DiagnosticStatus.ERROR, 'total loss'
            msg.status.append(DiagnosticStatus(
                level=level, name=f'{self.node_name}: {name}', message=text,
                hardware_id=name, values=[KeyValue(key='gamma', value=repr(loss)),
                                          KeyValue(key='effectiveness', value=repr(eff))]))
        self.publish_latched(self.status_pub, msg)
        self.last_status_ns, self.unreported = t_ns, False


def main(args=None):
    """Entry point of ``ros2 run quad_ftc fault_injector``."""
    return run(FaultInjector, args)
