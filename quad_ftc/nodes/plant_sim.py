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

Every such decision (which tick, when, with which inputs; what a tick publishes; when the
flight ends) is quad_ftc/graph/schedule.py's, which has no ROS in it (test_schedule.py);
this node declares the parameters, turns messages into arrays, calls the schedule and the
core plant, and publishes.

A world (``world``: config/worlds/, core/sim/world.py) is this node's too: its sensors,
delays, rotor dynamics, wind and noise streams (a sensor node of its own would add a DDS
hop to every lockstep tick and a second owner of the truth). The flight then takes
ClosedLoop's world order through core/sim/world_tick.WorldPlant: as tick k becomes the
current one, the air and the sensors of t_k (``sense``), whose measured odometry goes out on
/quad/state (the controllers and the detector read it) and the truth, IMU sample, air and
rotor speeds on the world's own topics (for the recorder); on the tick's rotor command and
effectiveness (propeller and motor faults apart), the command delay, the end of the flight
and the integration (``step``). The noise is drawn from ``world_entropy`` (empty: the case's
seed), as ``quad-ftc sim --seed`` draws it, so the two fly one flight to the bit. The ideal
world (the default) runs none of this and publishes nothing more.
"""

import time

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
import numpy as np
from quad_ftc.core.config.parse import ConfigError, Field
from quad_ftc.core.model.frames import odometry_to_state
from quad_ftc.core.model.rotors import ROTOR_COUNT
from quad_ftc.core.model.sensors import ACCEL, GYRO, WHITE_SIGMA
from quad_ftc.core.sim.build import make_plant, tick_count
from quad_ftc.core.sim.runner import warm_up_active_ftc_kernels
from quad_ftc.core.sim.scenario import CASE_FIELDS, check_run_length, FLIGHT_FIELDS, INPUT_FIELDS
from quad_ftc.core.sim.termination import end_of_flight
from quad_ftc.core.sim.world import load_world, WORLD_PARAMETER
from quad_ftc.core.sim.world_tick import flight_entropy, flight_world, WorldPlant
from quad_ftc.core.timing import NS_PER_S, period_ns, stamp_to_s
from quad_ftc.graph.schedule import (FreeRun, gone_inputs, Lockstep, LONG_LATE_RUN_S,
                                     missing_peers)
from quad_ftc.graph.topics import POSITION_TICK_STATE, TRUTH_STATE
from quad_ftc.ros.common import QuadNode, run, set_stamp, stamp_ns
from quad_ftc.ros.messages import imu_writer, odometry_writer, rotor_speed_writer, wind_writer
from quad_ftc.ros.wire import joint_state_arrays
from rosgraph_msgs.msg import Clock

HEALTHY = (1.0,) * ROTOR_COUNT   # the effectiveness of a rotor no fault touches
# A world flight's entropy: a seed, or a campaign row's (seed, grid point, sample, replicate).
MAX_ENTROPY_WORDS = 8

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
    'world': WORLD_PARAMETER,
    'world_entropy': Field('ints', default=(), minimum=CASE_FIELDS['seed'].minimum,
                           maximum=CASE_FIELDS['seed'].maximum, max_length=MAX_ENTROPY_WORDS,
                           description="entropy of the world's noise, whole numbers >= 0 "
                                       "([]: [the case's seed]; quad-ftc fly --seed S: [S]; a "
                                       'campaign row: [seed, grid point, sample, replicate])'),
}


class PlantSim(QuadNode):
    """The simulated vehicle as a node: the core plant, driven by a graph.schedule."""

    node_name = 'plant_sim'
    read_only = ('case', 'vehicle_file', 'physics_rate_hz', 'attitude_rate_hz', 'position_rate_hz',
                 'lockstep', 'wait_for_recorder', 'controller', 'plant_model', 'world',
                 'world_entropy')
    warms_kernels = True

    def __init__(self, **node_options):
        super().__init__(self.node_name, FIELDS, **node_options)
        case, vehicle, flight = self.config['case'], self.config['vehicle'], self.config['flight']
        self.plant = make_plant(case, vehicle, flight)
        if self.plant.model == 'rigid_body':
            warm_up_active_ftc_kernels()   # its kernels, before "ready" (see core/sim/runner.py)
        self.substeps = flight.physics_substeps
        ticks = (tick_count(case, flight), period_ns(flight.attitude_rate_hz),
                 flight.position_every)
        self.odometry = odometry_writer()
        self.world = self.config['world_flight']   # None: the ideal world's code
        self.in_world = None
        healthy = HEALTHY
        if self.world is not None:
            self._start_world(case, vehicle, flight)
            healthy = (HEALTHY, HEALTHY)   # (propeller, motor) before the first message
        if self.config['lockstep']:
            self.schedule = Lockstep(*ticks, self.config['wait_for_recorder'])
        else:
            self.schedule = FreeRun(*ticks, vehicle.hover_rotor_thrust_n,
                                    self.config['real_time_factor'],
                                    self.config['wait_for_recorder'], healthy)
        self.last_warning_ns = None   # monotonic: the last 'waiting for' line
        self.timer = None             # free-running: the wall timer that paces the ticks
        self.clock_pub = self.publisher_for('/clock')
        self.state_pub = self.publisher_for('/quad/state')
        self.position_state_pub = self.publisher_for(POSITION_TICK_STATE)
        self.status_pub = self.publisher_for('/quad/plant_sim/status')
        self.subscribe('/quad/rotor_cmd', self._on_rotor_cmd, raw=True)
        self.subscribe('/quad/rotor_effectiveness', self._on_effectiveness, raw=True)
        self.subscribe('/quad/recorder/progress', self._on_recorder_progress)
        provenance = {'case_file': str(case.source)}
        if self.world is not None:
            # What `quad-ftc rerun` needs to fly the same flight again: the world file as
            # read, the entropy, and numpy's version (its streams are per build: numpy's
            # random compatibility policy).
            provenance.update({'world_yaml': self.world.text, 'world_entropy': list(
                self.entropy), 'numpy_version': np.__version__})
        # An ideal flight records what it did before worlds existed (its bag's bytes).
        self.publish_provenance(provenance, omit=() if self.world is not None else (
            'world', 'world_entropy'))
        self.create_timer(0.1, self._watchdog)
        world = '' if self.world is None else f', world {self.world.name} (entropy ' \
            f'{list(self.entropy)})'
        self.get_logger().info(
            f'{case.name}: {self.schedule.n_ticks} ticks of {self.schedule.period_ns / 1e6:g} '
            f'ms, {self.schedule.mode}{world}')

    def _start_world(self, case, vehicle, flight):
        """Own the world: its plant with rotors, its state, its topics; sense tick 0."""
        # The rotor command before the first one, as the attitude law starts from it
        # (core/control/attitude.py: hover on each rotor) and ClosedLoop passes it.
        hover = (vehicle.hover_rotor_thrust_n,) * ROTOR_COUNT
        self.entropy = flight_entropy(case, self.config['world_entropy'])
        # A throwaway tick first, on a plant of its own: the world's kernels compile (or load
        # from numba's cache) before "ready", not on the first tick of the flight.
        spare = WorldPlant(make_plant(case, vehicle, flight), self.world, self.entropy, flight,
                           vehicle, hover)
        _, measured = spare.sense(0)
        spare.step(0, hover, HEALTHY, HEALTHY, odometry_to_state(measured))
        self.in_world = WorldPlant(self.plant, self.world, self.entropy, flight, vehicle, hover)
        self.plant = self.in_world.plant   # the truth: its state is a view of full_state
        imu = self.in_world.arrays.imu
        self.imu_wire = imu_writer(float(imu[GYRO, WHITE_SIGMA]) ** 2,
                                   float(imu[ACCEL, WHITE_SIGMA]) ** 2)
        self.wind_wire = wind_writer()
        self.rotor_speed_wire = rotor_speed_writer()
        self.world_pubs = [self.publisher_for(name) for name in
                           (TRUTH_STATE, '/quad/imu', '/quad/wind', '/quad/rotor_speed')]
        self.sensed = None         # tick k's /quad/state and world messages (bytes)
        self.measured_state = None   # tick k's measured 12-state (termination checks it)
        self._sense(0, 0)

    @property
    def k(self):
        """The tick whose state is out (the next to integrate)."""
        return self.schedule.k

    @property
    def n_ticks(self):
        """The flight's ticks."""
        return self.schedule.n_ticks

    def validate(self, values):
        """Load the case, the vehicle, the rates and the world named by the parameters."""
        config = self.load_inputs(values, case=True, vehicle=True, flight=True)
        check_run_length(config['case'], config['flight'])
        try:   # the world flown (None: the ideal world's code), its rates checked
            config['world_flight'] = flight_world(load_world(values['world'] or None),
                                                  config['case'], config['flight'])
        except ConfigError as exc:
            raise ConfigError(f'{self.node_name}: {exc}') from None
        return config

    def apply_config(self, config):
        """Re-anchor the free-running clock at now when real_time_factor changes."""
        if self.schedule.retime(time.monotonic_ns(), config['real_time_factor']):
            self._start_timer()

    def latency_summary(self):
        """Wall time per lockstep tick (publish of tick k to publish of tick k+1)."""
        return self.schedule.latency_summary()

    # Start-up and liveness -------------------------------------------------------------
    def _watchdog(self):
        now_ns = time.monotonic_ns()
        if self.schedule.started:
            stall = self.schedule.stall(now_ns, self.config['input_timeout_s'],
                                        self.config['stall_timeout_s'],
                                        lambda: gone_inputs(self.peers))
            if stall is None:
                return
            t_s = stamp_to_s(self.schedule.t_ns)
            if stall.fatal:
                self.get_logger().error(f'flight ended at t = {t_s:g} s: {stall.text}')
                self.exit_code, self.done = 1, True
                return
            self.get_logger().warning(f'tick {self.k} (t = {t_s:g} s) waits for {stall.text} '
                                      f'since {stall.waited_s:.1f} s: republishing it')
            self._publish_tick(republish=True)
            return
        missing = missing_peers(self.peers, self.config['controller'],
                                self.config['wait_for_recorder'],
                                self.schedule.recorded_ns is not None, self.world is not None)
        if missing:
            if self.last_warning_ns is None or now_ns - self.last_warning_ns > 2 * NS_PER_S:
                self.last_warning_ns = now_ns
                self.get_logger().warning('waiting for: ' + ', '.join(missing))
            return
        self.schedule.start(now_ns)
        if self.config['lockstep']:
            self.get_logger().info('every node is up: starting the flight')
        else:
            self.get_logger().info(
                f'every node is up: starting the flight (free-running at '
                f'{self.config["real_time_factor"]:g}x, tick 0 at monotonic_ns={now_ns})')
        self._publish_status(0)
        self._publish_tick()
        if not self.config['lockstep']:
            self._start_timer()

    # Inputs: messages to arrays, to the schedule -----------------------------------------
    def _on_rotor_cmd(self, data):
        t_ns, _, _, forces = joint_state_arrays(data)
        if self.schedule.rotor_cmd(t_ns, forces):
            self._advance()

    def _on_effectiveness(self, data):
        t_ns, effectiveness, _, motor = joint_state_arrays(data)
        if self.world is not None:   # the two fault modes act apart (empty effort: all 1)
            effectiveness = (effectiveness, motor or HEALTHY)
        if self.schedule.rotor_effectiveness(t_ns, effectiveness):
            self._advance()

    def _on_recorder_progress(self, msg):
        if self.schedule.recorder_progress(stamp_ns(msg.clock)):
            self._advance()

    def _start_timer(self):
        """Pace the free-running ticks: one timer period per tick at the real-time factor."""
        if self.timer is not None:
            self.destroy_timer(self.timer)
        self.timer = self.create_timer(
            stamp_to_s(self.schedule.period_ns) / self.schedule.real_time_factor,
            self._free_run_tick)

    def _free_run_tick(self):
        behind = self.schedule.pace(time.monotonic_ns())
        if behind * self.schedule.period_ns >= LONG_LATE_RUN_S * NS_PER_S:
            self.get_logger().warning(
                f'{behind} ticks behind the wall clock at tick {self.k}: catching up')
        self._advance()

    # The tick: the core integrates, the schedule says what follows -----------------------
    def _advance(self):
        """Integrate every tick the schedule lets go (lockstep: normally exactly one)."""
        while not self.done:
            tick = self.schedule.next_tick()
            if tick is None:
                return
            self._integrate(tick)

    def _integrate(self, tick):
        if self.in_world is None:
            if self._ends_here(tick.forces_n):
                return
            self.plant.step(tick.forces_n, tick.effectiveness, self.substeps)
        else:
            propeller, motor = tick.effectiveness
            end = self.in_world.step(tick.k, tick.forces_n, propeller, motor,
                                     self.measured_state)
            if end is not None:
                self._end_flight(end)
                return
        after = self.schedule.stepped(time.monotonic_ns())
        self._log_long_run(after.late_run)
        if self.schedule.at_a_tenth():
            # A person tailing the log, and `quad-ftc fly`'s progress bar (it reads this
            # line from the log), see how far the flight is.
            self.get_logger().info(
                f'flight progress: {self.k}/{self.n_ticks} ticks '
                f'({stamp_to_s(self.schedule.t_ns):.1f} s simulated)')
        if after.complete:
            self._finish()
            return
        if self.in_world is not None:   # every tick's sensors, published or not
            self._sense(self.k, self.schedule.t_ns)
        if after.status:
            self._publish_status(self.schedule.t_ns)
        if after.publish:
            self._publish_tick(after.clock_since)

    def _ends_here(self, forces):
        """End the flight at tick k if the core says so (a crash, divergence): no integration.

        The same rule and the same tick as the offline runner (core/sim/termination.py); a crash
        is a result, not an error, so the node exits 0.
        """
        state = self.plant.state
        end = end_of_flight(state, forces, self.plant.observed_state())
        if end is None:
            return False
        self._end_flight(end)
        return True

    def _end_flight(self, end):
        """End the flight at tick k with the core's (outcome, reason), not integrated."""
        outcome, reason = end
        self.get_logger().warning(f'flight ended at t = {stamp_to_s(self.schedule.t_ns):g}'
                                  f' s (tick {self.k}): {outcome}: {reason}')
        self._log_long_run(self.schedule.end())
        self._finish()

    def _sense(self, k, t_ns):
        """Tick k's sensors in a world (once per tick, in order): what tick k publishes."""
        truth, measured = self.in_world.sense(k)
        self.measured_state = odometry_to_state(measured)
        arrays = self.in_world.arrays
        speeds = self.in_world.full_state[-ROTOR_COUNT:]
        self.sensed = (self.odometry.encode(t_ns, measured), (
            self.odometry.encode(t_ns, truth), self.imu_wire.encode(t_ns, arrays.imu_sample),
            self.wind_wire.encode(t_ns, arrays.wind_m_s),
            self.rotor_speed_wire.encode(t_ns, speeds)))

    # Outputs ------------------------------------------------------------------------------
    def _publish_tick(self, clock_since=None, republish=False):
        """Publish tick k's state, and /clock on every clock_every_ticks-th tick.

        The state goes to POSITION_TICK_STATE first on a position tick (the position loop
        is the longer path to the tick's rotor command) and on a ``republish`` (every node
        answers a republished tick again). ``clock_since``: the first tick of a free-running
        catch-up (whose states are not published); /clock, and the state to
        POSITION_TICK_STATE, go out if a clock or position tick fell anywhere in it.
        """
        t_ns = self.schedule.t_ns
        self.on_tick(t_ns)
        clock, position = self.schedule.outputs(self.config['clock_every_ticks'], clock_since,
                                                republish)
        if clock:
            msg = Clock()
            set_stamp(msg.clock, t_ns)
            self.clock_pub.publish(msg)
        if self.in_world is None:
            state = self.odometry.encode(t_ns, self.plant.odometry_fields())
        else:
            state = self.sensed[0]   # the measured odometry the controllers read
        if position:
            self.position_state_pub.publish(state)
        self.state_pub.publish(state)
        if self.in_world is not None:   # for the recorder, after what the loop waits on
            for pub, data in zip(self.world_pubs, self.sensed[1]):
                pub.publish(data)

    def _finish(self):
        """Publish the final status, and the log line, once the flight is over."""
        self.done = True
        self._publish_status(self.schedule.last_ns)
        ended = 'flight complete' if self.k >= self.n_ticks else 'flight ended'
        if self.config['lockstep']:
            if self.k >= self.n_ticks:
                self.get_logger().info(f'{ended}: {self.k} ticks; {self.latency_summary()}')
            return
        wall_s = (time.monotonic_ns() - self.schedule.start_ns) / NS_PER_S
        self.get_logger().info(f'{ended}: {self.k} ticks in {wall_s:.3f} s wall; '
                               f'{self.schedule.late_summary()}')

    def _log_long_run(self, run):
        if run is None:
            return
        first, last = run
        if (last - first + 1) * self.schedule.period_ns >= LONG_LATE_RUN_S * NS_PER_S:
            self.get_logger().warning(
                f'ticks {first}-{last} (t = {stamp_to_s(first * self.schedule.period_ns):g} '
                f'to {stamp_to_s(last * self.schedule.period_ns):g} s) late: no rotor '
                f'command for them in time, the newest one held')

    def _publish_status(self, t_ns):
        """Publish /quad/plant_sim/status: how the ticks so far were driven."""
        warn, text, values = self.schedule.status()
        msg = DiagnosticArray()
        set_stamp(msg.header.stamp, t_ns)
        msg.status.append(DiagnosticStatus(
            level=DiagnosticStatus.WARN if warn else DiagnosticStatus.OK,
            name=f'{self.node_name}: inputs', message=text, hardware_id=self.node_name,
            values=[KeyValue(key=key, value=str(value)) for key, value in values]))
        self.publish_latched(self.status_pub, msg)


def main(args=None):
    """Entry point of ``ros2 run quad_ftc plant_sim``."""
    return run(PlantSim, args)
