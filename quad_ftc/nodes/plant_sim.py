"""plant_sim: the simulated vehicle, and the graph's only /clock source.

It integrates the core plant, applies rotor effectiveness and publishes the state.

Lockstep (default): tick k's state and /clock go out, then the plant waits for the rotor
command and the effectiveness stamped t_k, integrates [t_k, t_k+1) and publishes tick k+1
(PX4's SITL lockstep, over topics), so results do not depend on CPU speed or load. With
``lockstep: false`` it free-runs on a wall timer at ``real_time_factor``, using the latest
inputs. It starts once every node it needs is on the graph (logging what it waits for),
and ends the flight with an error if an input's publisher disappears.
"""

import bisect
import collections
import itertools
import time

from quad_ftc.core.config import Field
from quad_ftc.core.frames import observed_state
from quad_ftc.core.runner import make_plant, tick_count
from quad_ftc.core.scenario import check_run_length, FLIGHT_FIELDS
from quad_ftc.core.termination import end_of_flight
from quad_ftc.core.timing import period_ns, stamp_to_s
from quad_ftc.graph.topics import RECORDER_WINDOW_TICKS, topic
from quad_ftc.ros.common import QuadNode, run, set_stamp, stamp_ns
from quad_ftc.ros.messages import OdometryWriter
from rosgraph_msgs.msg import Clock

FIELDS = {
    'case': Field('str', default='case1'),
    'vehicle_file': Field('str', default=''),
    **FLIGHT_FIELDS,
    'lockstep': Field('bool', default=True),
    'real_time_factor': Field('float', default=1.0, minimum=0.0, exclusive_minimum=True),
    'input_timeout_s': Field('float', default=5.0, minimum=0.0, exclusive_minimum=True),
    'stall_timeout_s': Field('float', default=60.0, minimum=0.0, exclusive_minimum=True),
    'wait_for_recorder': Field('bool', default=False),
    'clock_every_ticks': Field('int', default=5, minimum=1),
}
DESCRIPTIONS = {
    'case': 'case name under config/cases/ or a YAML path (initial state, inertia, duration)',
    'vehicle_file': 'vehicle parameter YAML ("" = config/vehicle.yaml)',
    'physics_rate_hz': 'RK4 step rate [Hz], a whole multiple of attitude_rate_hz',
    'attitude_rate_hz': 'lockstep tick rate [Hz] (the attitude loop)',
    'lockstep': "wait for every tick's inputs (true) or free-run on a wall timer (false)",
    'real_time_factor': 'free-running speed, simulated seconds per wall second',
    'input_timeout_s': 'wall seconds without an input before checking its publisher is alive',
    'stall_timeout_s': 'wall seconds without progress before the flight ends with an error',
    'wait_for_recorder': 'start only with a recorder and hold the loop when it lags',
    'clock_every_ticks': 'publish /clock every this many ticks (5: 100 Hz at 500 Hz ticks); '
                         'each /clock goes to every use_sim_time node, the costliest message',
}
INPUTS = ('/quad/rotor_cmd', '/quad/rotor_effectiveness')


class PlantSim(QuadNode):
    """The simulated vehicle as a node."""

    node_name = 'plant_sim'
    read_only = ('case', 'vehicle_file', 'physics_rate_hz', 'attitude_rate_hz', 'position_rate_hz',
                 'lockstep', 'wait_for_recorder')
    warms_kernels = True

    def __init__(self, **node_options):
        super().__init__(self.node_name, FIELDS, DESCRIPTIONS, **node_options)
        case, vehicle, flight = self.config['case'], self.config['vehicle'], self.config['flight']
        self.plant = make_plant(case, vehicle, flight)
        self.substeps = flight.physics_substeps
        self.period_ns = period_ns(flight.attitude_rate_hz)
        self.n_ticks = tick_count(case, flight)
        self.k = 0
        self.started = False
        self.forces = None           # rotor command for tick k
        self.effectiveness = {}      # stamp -> effectiveness, for ticks >= k
        self.recorded_ns = None      # the recorder's progress (None: not ready yet)
        self.last_progress_wall = time.monotonic()
        self.last_step_wall = time.monotonic()
        self.last_warning_wall = 0.0
        # Wall time of each lockstep tick [us] -> how many ticks took it, for the benchmark:
        # bounded by the spread of tick times, not by the flight's length (a list of every
        # tick grew by 60 MB in an hour of flight).
        self.tick_wall_us = collections.Counter()
        self.clock_pub = self.publisher_for('/clock')
        self.state_pub = self.publisher_for('/quad/state')
        self.odometry = OdometryWriter()
        self.subscribe('/quad/rotor_cmd', self._on_rotor_cmd)
        self.subscribe('/quad/rotor_effectiveness', self._on_effectiveness)
        self.subscribe('/quad/recorder/progress', self._on_recorder_progress)
        self.publish_provenance({'case_file': str(case.source)})
        self.create_timer(0.1, self._watchdog)
        self.get_logger().info(
            f'{case.name}: {self.n_ticks} ticks of {self.period_ns / 1e6:g} ms, '
            f'{"lockstep" if self.config["lockstep"] else "free-running"}')

    def validate(self, values):
        """Load the case, the vehicle and the rates named by the parameters."""
        config = self.load_inputs(values, case=True, vehicle=True, flight=True)
        check_run_length(config['case'], config['flight'])
        return config

    def _ends_here(self, forces):
        """End the flight at tick k if the core says so (a crash, divergence): no integration.

        The same rule and the same tick as the offline runner (core/termination.py); a crash
        is a result, not an error, so the node exits 0.
        """
        state = self.plant.state
        end = end_of_flight(state, forces, observed_state(state))
        if end is None:
            return False
        outcome, reason = end
        self.get_logger().warning(f'flight ended at t = {stamp_to_s(self.k * self.period_ns):g}'
                                  f' s (tick {self.k}): {outcome}: {reason}')
        self.done = True
        return True

    # Start-up and liveness -------------------------------------------------------------
    def _missing_peers(self):
        """Nodes the table says must be on the graph before tick 0, that are not."""
        missing = []
        for name in INPUTS:
            if topic(name).publisher not in self.peers(name, 'pub'):
                missing.append(f'{topic(name).publisher} (publisher of {name})')
        if self.config['wait_for_recorder'] and self.recorded_ns is None:
            missing.append('recorder (ready: sees every publisher)')
        readers = self.peers('/quad/state', 'sub')   # tick 0's state must reach them all
        for node in topic('/quad/state').subscribers:
            if node == 'recorder' and not self.config['wait_for_recorder']:
                continue
            if node not in readers:
                missing.append(f'{node} (reader of /quad/state)')
        return missing

    def _watchdog(self):
        now = time.monotonic()
        if not self.started:
            missing = self._missing_peers()
            if not missing:
                self.started = True
                self.last_progress_wall = self.last_step_wall = now
                self.get_logger().info('every node is up: starting the flight')
                self._publish_tick()
                if not self.config['lockstep']:
                    self.create_timer(stamp_to_s(self.period_ns) / self.config['real_time_factor'],
                                      self._free_run_tick)
            elif now - self.last_warning_wall > 2.0:
                self.last_warning_wall = now
                self.get_logger().warning('waiting for: ' + ', '.join(missing))
            return
        if not self.config['lockstep'] or now - self.last_progress_wall < self.config[
                'input_timeout_s']:
            return
        t_s = stamp_to_s(self.k * self.period_ns)
        gone = [f'{topic(name).publisher} (no publisher left on {name})' for name in INPUTS
                if not self.peers(name, 'pub')]
        waiting = self._waiting_for()
        if gone or now - self.last_step_wall > self.config['stall_timeout_s']:
            reason = ', '.join(gone) or f'no progress in {now - self.last_step_wall:.0f} s, ' \
                f'waiting for {waiting}'
            self.get_logger().error(f'flight ended at t = {t_s:g} s: {reason}')
            self.exit_code, self.done = 1, True
            return
        self.get_logger().warning(f'tick {self.k} (t = {t_s:g} s) waits for {waiting} since '
                                  f'{now - self.last_progress_wall:.1f} s: republishing it')
        self.last_progress_wall = now
        self._publish_tick()

    def latency_summary(self):
        """Wall time per lockstep tick (publish of tick k to publish of tick k+1)."""
        if not self.tick_wall_us:
            return 'no ticks'
        values = sorted(self.tick_wall_us)
        ends = list(itertools.accumulate(self.tick_wall_us[v] for v in values))

        def pct(q):   # the value of tick number int(q * n) in sorted order
            return values[bisect.bisect_right(ends, min(ends[-1] - 1, int(q * ends[-1])))]

        return (f'tick wall time median {pct(0.5)} us, p90 {pct(0.9)} us, '
                f'p99 {pct(0.99)} us, max {values[-1]} us')

    def _waiting_for(self):
        t_ns = self.k * self.period_ns
        missing = []
        if self.forces is None:
            missing.append('/quad/rotor_cmd')
        if t_ns not in self.effectiveness:
            missing.append('/quad/rotor_effectiveness')
        if self.config['wait_for_recorder'] and (
                t_ns - (self.recorded_ns or 0) > RECORDER_WINDOW_TICKS * self.period_ns):
            missing.append(f'the recorder (recorded up to t = '
                           f'{stamp_to_s(self.recorded_ns or 0):g} s)')
        return ', '.join(missing) or 'nothing (?)'

    # Lockstep --------------------------------------------------------------------------
    def _on_rotor_cmd(self, msg):
        if stamp_ns(msg.header.stamp) == self.k * self.period_ns:
            self.forces = tuple(msg.effort)
            self._advance()
        elif not self.config['lockstep']:
            self.forces = tuple(msg.effort)

    def _on_effectiveness(self, msg):
        t_ns = stamp_ns(msg.header.stamp)
        if self.config['lockstep']:
            if t_ns >= self.k * self.period_ns:
                self.effectiveness[t_ns] = tuple(msg.position)
                self._advance()
        else:
            self.effectiveness = {0: tuple(msg.position)}

    def _on_recorder_progress(self, msg):
        self.recorded_ns = stamp_ns(msg.clock)
        self._advance()

    def _advance(self):
        """Integrate every tick whose inputs are all here (normally exactly one)."""
        while self.started and not self.done and self.config['lockstep']:
            t_ns = self.k * self.period_ns
            if self.forces is None or t_ns not in self.effectiveness:
                return
            if self.config['wait_for_recorder'] and (
                    t_ns - (self.recorded_ns or 0) > RECORDER_WINDOW_TICKS * self.period_ns):
                return
            self._step(self.forces, self.effectiveness.pop(t_ns))

    def _log_progress(self):
        # Every tenth of the flight: a person tailing the log, and `quad-ftc fly`'s progress
        # bar (it reads this line from the log), see how far the flight is.
        if self.k % max(1, self.n_ticks // 10) == 0 and self.k < self.n_ticks:
            self.get_logger().info(
                f'flight progress: {self.k}/{self.n_ticks} ticks '
                f'({stamp_to_s(self.k * self.period_ns):.1f} s simulated)')

    def _step(self, forces, effectiveness):
        if self._ends_here(forces):
            return
        self.plant.step(forces, effectiveness, self.substeps)
        self.forces = None
        self.k += 1
        self._log_progress()
        now = time.monotonic()
        if self.k > 1:   # the first tick waits for the graph to start
            self.tick_wall_us[round((now - self.last_step_wall) * 1e6)] += 1
        self.last_progress_wall = self.last_step_wall = now
        if self.k >= self.n_ticks:
            self.done = True
            self.get_logger().info(f'flight complete: {self.k} ticks; {self.latency_summary()}')
            return
        self._publish_tick()

    def _publish_tick(self):
        t_ns = self.k * self.period_ns
        if self.k % self.config['clock_every_ticks'] == 0:
            clock = Clock()
            set_stamp(clock.clock, t_ns)
            self.clock_pub.publish(clock)
        self.state_pub.publish(self.odometry.fill(t_ns, self.plant.state))

    def _free_run_tick(self):
        if self.done:
            return
        hover = self.config['vehicle'].hover_thrust_n / 4.0
        forces = self.forces if self.forces is not None else (hover,) * 4
        effectiveness = next(iter(self.effectiveness.values()), (1.0,) * 4)
        if self._ends_here(forces):
            return
        self.plant.step(forces, effectiveness, self.substeps)
        self.k += 1
        self._log_progress()
        if self.k >= self.n_ticks:
            self.done = True
            return
        self._publish_tick()


def main(args=None):
    """Entry point of ``ros2 run quad_ftc plant_sim``."""
    return run(PlantSim, args)
