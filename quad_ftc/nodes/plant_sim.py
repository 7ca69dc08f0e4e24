"""plant_sim: the simulated vehicle, and the graph's only /clock source.

It integrates the core plant, applies rotor effectiveness and publishes the state.

Lockstep (default): tick k's state and /clock go out, then the plant waits for the rotor
command and the effectiveness stamped t_k, integrates [t_k, t_k+1) and publishes tick k+1
(PX4's SITL lockstep, over topics), so results do not depend on CPU speed or load. It starts
once every node it needs is on the graph (logging what it waits for), and ends the flight
with an error if an input's publisher disappears.

Free-running (``lockstep: false``) is the vehicle's view: simulated time follows the wall
clock at ``real_time_factor`` and waits for nobody. What it guarantees:

* Tick k is integrated once the monotonic clock reaches t0 + (k + 1) T / rtf (t0: tick 0's
  state went out, T the tick period), never earlier. A plant that is itself late (not
  scheduled in time) integrates the ticks it owes back to back and catches up, publishing
  only the newest state (the ones in between would only queue stale states in front of
  every reader); the largest number of ticks it was behind, and the states it passed over,
  are reported.
* A tick is *late* when the rotor command stamped t_k has not arrived by the time tick k is
  integrated. The plant then holds the newest command it has received (hover thrust on each
  rotor before the first one) and, likewise, the newest rotor effectiveness (all 1 before
  the first). Late commands are never applied to the past.
* Every late tick is counted. ``/quad/plant_sim/status`` (recorded in the bag) carries the
  counts at t = 0, at the last tick, and at each whole simulated second in which a run of
  late ticks ended, with the runs that ended since the previous status (inclusive tick
  ranges: their union over the flight is the set of late ticks). The final log line says
  the same, and each run of late ticks of at least LONG_LATE_RUN_S gets a warning.

In lockstep the same status goes out at t = 0 and at the last tick, with no late ticks.
"""

import bisect
import collections
import itertools
import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from quad_ftc.core.config.parse import Field
from quad_ftc.core.sim.build import make_plant, tick_count
from quad_ftc.core.sim.runner import warm_up_active_ftc_kernels
from quad_ftc.core.sim.scenario import check_run_length, FLIGHT_FIELDS, INPUT_FIELDS
from quad_ftc.core.sim.termination import end_of_flight
from quad_ftc.core.timing import NS_PER_S, period_ns, stamp_to_s
from quad_ftc.graph.topics import POSITION_TICK_STATE, RECORDER_WINDOW_TICKS, topic
from quad_ftc.node_list import flight_nodes, NODES
from quad_ftc.ros.common import QuadNode, run, set_stamp, stamp_ns
from quad_ftc.ros.messages import odometry_writer
from quad_ftc.ros.wire import joint_state_arrays
from rosgraph_msgs.msg import Clock

FIELDS = {
    **INPUT_FIELDS,
    **FLIGHT_FIELDS,
    'lockstep': Field('bool', default=True,
                      description="wait for every tick's inputs (true) or free-run on a wall "
                                  'timer (false)'),
    'real_time_factor': Field('float', default=1.0, minimum=0.0, exclusive_minimum=True,
                              description='free-running speed, simulated seconds per wall '
                                          'second'),
    'input_timeout_s': Field('float', default=5.0, minimum=0.0, exclusive_minimum=True,
                             description='wall seconds without an input before checking its '
                                         'publisher is alive'),
    'stall_timeout_s': Field('float', default=60.0, minimum=0.0, exclusive_minimum=True,
                             description='wall seconds without progress before the flight '
                                         'ends with an error'),
    'wait_for_recorder': Field('bool', default=False,
                               description='start only with a recorder and hold the loop '
                                           'when it lags'),
    'clock_every_ticks': Field('int', default=5, minimum=1,
                               description='publish /clock every this many ticks (5: 100 Hz '
                                           'at 500 Hz ticks); each /clock goes to every '
                                           'use_sim_time node, the costliest message'),
    'controller': Field('str', default='masmc',
                        description="the flight's attitude law: which nodes must be up before "
                                    'tick 0 (active_ftc adds fault_detector)'),
}
INPUTS = ('/quad/rotor_cmd', '/quad/rotor_effectiveness')
LONG_LATE_RUN_S = 0.1   # a run of late ticks this long (simulated) gets its own log line


class LateTicks:
    """Count free-running ticks integrated without their own input, as runs of ticks."""

    def __init__(self):
        self.count = 0               # late ticks so far
        self.runs = 0                # runs of consecutive late ticks so far
        self.longest = (0, -1)       # (first tick, last tick) of the longest run
        self.first = None            # first tick of the run under way
        self.last = None             # last tick of the run under way
        self.ended = []              # (first, last) of the runs ended since the last take()

    def tick(self, k, late):
        """Account for tick ``k``; return the run that ``k`` ends, if any: (first, last)."""
        if late:
            self.count += 1
            if self.first is None:
                self.first = k
                self.runs += 1
            self.last = k
            return None
        return self.close()

    def close(self):
        """End the run under way (at the end of the flight); return it, or None."""
        if self.first is None:
            return None
        run = (self.first, self.last)
        self.ended.append(run)
        if run[1] - run[0] > self.longest[1] - self.longest[0]:
            self.longest = run
        self.first = self.last = None
        return run

    def take(self):
        """Return the runs ended since the last call, and forget them."""
        ended, self.ended = self.ended, []
        return ended


def format_runs(runs):
    """Tick ranges as text: '12-15 40-40' (inclusive)."""
    return ' '.join(f'{first}-{last}' for first, last in runs)


def parse_runs(text):
    """Invert format_runs: [(first, last)]."""
    return [tuple(int(v) for v in run.split('-')) for run in text.split()]


class PlantSim(QuadNode):
    """The simulated vehicle as a node."""

    node_name = 'plant_sim'
    read_only = ('case', 'vehicle_file', 'physics_rate_hz', 'attitude_rate_hz', 'position_rate_hz',
                 'lockstep', 'wait_for_recorder', 'controller', 'plant_model')
    warms_kernels = True

    def __init__(self, **node_options):
        super().__init__(self.node_name, FIELDS, **node_options)
        case, vehicle, flight = self.config['case'], self.config['vehicle'], self.config['flight']
        self.plant = make_plant(case, vehicle, flight)
        if self.plant.model == 'rigid_body':
            warm_up_active_ftc_kernels()   # its kernels, before "ready" (see core/sim/runner.py)
        self.substeps = flight.physics_substeps
        self.period_ns = period_ns(flight.attitude_rate_hz)
        self.position_every = flight.position_every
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
        # Free-running: the newest inputs received and their stamps, the clock anchor.
        self.forces_ns = -1
        self.effectiveness_held, self.effectiveness_ns = None, -1
        self.late = LateTicks()
        self.late_effectiveness = 0
        self.behind_max = 0          # most ticks the plant itself was behind the wall clock
        self.unpublished = 0         # states not published: ticks passed while catching up
        self.anchor = None           # (monotonic ns, tick) the free-running clock counts from
        self.timer = None
        self.start_wall_ns = None
        self.last_status_ns = None
        self.clock_pub = self.publisher_for('/clock')
        self.state_pub = self.publisher_for('/quad/state')
        self.position_state_pub = self.publisher_for(POSITION_TICK_STATE)
        self.status_pub = self.publisher_for('/quad/plant_sim/status')
        self.odometry = odometry_writer()
        self.subscribe('/quad/rotor_cmd', self._on_rotor_cmd, raw=True)
        self.subscribe('/quad/rotor_effectiveness', self._on_effectiveness, raw=True)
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

        The same rule and the same tick as the offline runner (core/sim/termination.py); a crash
        is a result, not an error, so the node exits 0.
        """
        state = self.plant.state
        end = end_of_flight(state, forces, self.plant.observed_state())
        if end is None:
            return False
        outcome, reason = end
        self.get_logger().warning(f'flight ended at t = {stamp_to_s(self.k * self.period_ns):g}'
                                  f' s (tick {self.k}): {outcome}: {reason}')
        self.done = True
        self._finish(self.k * self.period_ns)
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
        flying = flight_nodes(self.config['controller'])
        for name in ('/quad/state', POSITION_TICK_STATE):   # tick 0 must reach every reader
            readers = self.peers(name, 'sub')
            for node in topic(name).subscribers:
                if node in NODES and node not in flying:
                    continue   # a node this controller flies without (fault_detector)
                if node == 'recorder' and not self.config['wait_for_recorder']:
                    continue
                if node not in readers:
                    missing.append(f'{node} (reader of {name})')
        return missing

    def _watchdog(self):
        now = time.monotonic()
        if not self.started:
            missing = self._missing_peers()
            if not missing:
                self.started = True
                self.last_progress_wall = self.last_step_wall = now
                self.start_wall_ns = time.monotonic_ns()
                if self.config['lockstep']:
                    self.get_logger().info('every node is up: starting the flight')
                else:
                    self.get_logger().info(
                        f'every node is up: starting the flight (free-running at '
                        f'{self.config["real_time_factor"]:g}x, tick 0 at monotonic_ns='
                        f'{self.start_wall_ns})')
                self._publish_status(0)
                self._publish_tick()
                if not self.config['lockstep']:
                    self._start_free_run(self.start_wall_ns)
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
        self._publish_tick(republish=True)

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
    def _on_rotor_cmd(self, data):
        t_ns, _, _, forces = joint_state_arrays(data)
        if not self.config['lockstep']:
            if t_ns > self.forces_ns:   # the newest command; an older one changes nothing
                self.forces, self.forces_ns = forces, t_ns
        elif t_ns == self.k * self.period_ns:
            self.forces = forces
            self._advance()

    def _on_effectiveness(self, data):
        t_ns, effectiveness, _, _ = joint_state_arrays(data)
        if not self.config['lockstep']:
            if t_ns > self.effectiveness_ns:   # held from its own tick on (sent ahead)
                self.effectiveness[t_ns] = effectiveness
        elif t_ns >= self.k * self.period_ns:
            self.effectiveness[t_ns] = effectiveness
            self._advance()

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
            self._finish((self.k - 1) * self.period_ns)
            return
        self._publish_tick()

    def _publish_tick(self, clock_since=None, republish=False):
        """Publish tick k's state, and /clock on every clock_every_ticks-th tick.

        The state goes to POSITION_TICK_STATE first on a position tick (the position loop
        is the longer path to the tick's rotor command) and on a ``republish`` (every node
        answers a republished tick again). ``clock_since``: the first tick of a free-running
        catch-up (whose states are not published); /clock, and the state to
        POSITION_TICK_STATE, go out if a clock or position tick fell anywhere in it.
        """
        t_ns = self.k * self.period_ns
        self.on_tick(t_ns)
        first = self.k if clock_since is None else clock_since

        def passed(every):   # a multiple of ``every`` among ticks first..k
            return self.k // every > (first - 1) // every
        if passed(self.config['clock_every_ticks']):
            clock = Clock()
            set_stamp(clock.clock, t_ns)
            self.clock_pub.publish(clock)
        state = self.odometry.encode(t_ns, self.plant.odometry_fields())
        if republish or passed(self.position_every):
            self.position_state_pub.publish(state)
        self.state_pub.publish(state)

    # Free-running ----------------------------------------------------------------------
    def _start_free_run(self, wall_ns):
        """Count ticks from tick ``self.k`` at ``wall_ns``, at the real-time factor in force."""
        self.anchor = (wall_ns, self.k, self.config['real_time_factor'])
        if self.timer is not None:
            self.destroy_timer(self.timer)
        self.timer = self.create_timer(
            stamp_to_s(self.period_ns) / self.config['real_time_factor'], self._free_run_tick)

    def apply_config(self, config):
        """Re-anchor the free-running clock at now when real_time_factor changes."""
        if self.anchor is not None and config['real_time_factor'] != self.anchor[2]:
            self._start_free_run(time.monotonic_ns())

    def _ticks_due(self):
        """How many ticks the wall clock says are integrated by now."""
        wall_ns, k0, rtf = self.anchor
        # Tick k is due once (k + 1 - k0) periods of 1 / rtf have passed.
        return min(self.n_ticks, k0 + int((time.monotonic_ns() - wall_ns) * rtf) // self.period_ns)

    def _free_run_tick(self):
        due = self._ticks_due()
        behind = due - self.k - 1
        if behind * self.period_ns >= LONG_LATE_RUN_S * NS_PER_S:
            self.get_logger().warning(
                f'{behind} ticks behind the wall clock at tick {self.k}: catching up')
        self.behind_max = max(self.behind_max, behind)
        # Catching up, only the newest state goes out: the ticks in between are late anyway,
        # and publishing them would only queue stale states in front of every reader.
        first = self.k + 1
        while self.k < due and not self.done:
            self._free_step(publish=self.k == due - 1, clock_since=first)

    def _free_step(self, publish, clock_since):
        """Integrate tick k with the newest inputs received; count it late if they are older."""
        t_ns = self.k * self.period_ns
        hover = self.config['vehicle'].hover_rotor_thrust_n
        forces = self.forces if self.forces is not None else (hover,) * 4
        if self._ends_here(forces):
            return
        run = self.late.tick(self.k, self.forces_ns != t_ns)
        if run is not None:
            self._log_long_run(run)
        arrived = [s for s in self.effectiveness if s <= t_ns]
        if arrived:   # the newest one stamped by now is the one in force
            newest = max(arrived)
            self.effectiveness_held, self.effectiveness_ns = self.effectiveness[newest], newest
            for s in arrived:
                del self.effectiveness[s]
        if self.effectiveness_ns != t_ns:
            self.late_effectiveness += 1
        self.plant.step(forces, self.effectiveness_held or (1.0,) * 4, self.substeps)
        self.k += 1
        self._log_progress()
        if self.k >= self.n_ticks:
            self.done = True
            self._finish(t_ns)
            return
        if self.k % self._ticks_per_s() == 0 and self.late.ended:
            self._publish_status(self.k * self.period_ns)
        if publish:
            self._publish_tick(clock_since)
        else:
            self.unpublished += 1

    def _ticks_per_s(self):
        return NS_PER_S // self.period_ns

    def _finish(self, last_ns):
        """Publish the final status, and the log line, once the flight is over.

        ``last_ns`` is the stamp of the last state published.
        """
        if self.config['lockstep']:
            self._publish_status(last_ns)
            if self.k >= self.n_ticks:
                self.get_logger().info(f'flight complete: {self.k} ticks; '
                                       f'{self.latency_summary()}')
            return
        run = self.late.close()
        if run is not None:
            self._log_long_run(run)
        self._publish_status(last_ns)
        wall_s = (time.monotonic_ns() - self.start_wall_ns) / NS_PER_S
        ended = 'flight complete' if self.k >= self.n_ticks else 'flight ended'
        self.get_logger().info(f'{ended}: {self.k} ticks in {wall_s:.3f} s wall; '
                               f'{self.late_summary()}')

    def _log_long_run(self, run):
        first, last = run
        if (last - first + 1) * self.period_ns >= LONG_LATE_RUN_S * NS_PER_S:
            self.get_logger().warning(
                f'ticks {first}-{last} (t = {stamp_to_s(first * self.period_ns):g} to '
                f'{stamp_to_s(last * self.period_ns):g} s) late: no rotor command for them '
                f'in time, the newest one held')

    def late_summary(self):
        """One line: the late ticks of a free-running flight."""
        first, last = self.late.longest
        longest = f', longest {last - first + 1} from tick {first}' if last >= first else ''
        return (f'free-running at {self.config["real_time_factor"]:g}x: {self.late.count} of '
                f'{self.k} ticks late (rotor command held) in {self.late.runs} runs{longest}; '
                f'effectiveness late on {self.late_effectiveness}; the plant at most '
                f'{self.behind_max} ticks behind the wall clock ({self.unpublished} states '
                f'passed over catching up)')

    def _publish_status(self, t_ns):
        """Publish /quad/plant_sim/status: how the ticks so far were driven."""
        lockstep = self.config['lockstep']
        values = [('mode', 'lockstep' if lockstep else 'free-running'),
                  ('ticks', self.k), ('late_ticks', self.late.count)]
        if lockstep:
            level, text = DiagnosticStatus.OK, 'lockstep: every tick waits for its inputs'
        else:
            first, last = self.late.longest
            values += [('real_time_factor', repr(self.config['real_time_factor'])),
                       ('late_runs', self.late.runs),
                       ('longest_late_run', f'{first}-{last}' if last >= first else ''),
                       ('late_effectiveness_ticks', self.late_effectiveness),
                       ('behind_max_ticks', self.behind_max),
                       ('unpublished_ticks', self.unpublished),
                       ('late_runs_ended', format_runs(self.late.take()))]
            level = DiagnosticStatus.WARN if self.late.count else DiagnosticStatus.OK
            text = f'free-running: {self.late.count} of {self.k} ticks late'
        msg = DiagnosticArray()
        set_stamp(msg.header.stamp, t_ns)
        msg.status.append(DiagnosticStatus(
            level=level, name=f'{self.node_name}: inputs', message=text,
            hardware_id=self.node_name,
            values=[KeyValue(key=key, value=str(value)) for key, value in values]))
        self.publish_latched(self.status_pub, msg)


def main(args=None):
    """Entry point of ``ros2 run quad_ftc plant_sim``."""
    return run(PlantSim, args)
