"""fault_detector: each rotor's effectiveness from the measurements and the rotor commands only.

active_ftc's detector (quad_ftc/core/control/detection.py); it never reads
/quad/rotor_effectiveness. In a world (``world``, as plant_sim's) it models the world's
rotor lag and delays, and reads /quad/imu when the world has an IMU.
Lockstep: the state (and IMU sample) of tick k and the rotor command of tick k-1 (held over
[t_k-1, t_k)) give the fit of that tick; the estimate goes out stamped t_k (the attitude
controller waits for it before computing tick k's command), a DiagnosticArray with one
status per rotor on every change and every simulated second. Parameters: the detector_* ones
of config/active_ftc.yaml (``--params-file``), the flight file, the case (its plant model).
"""

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from quad_ftc.core.config.parse import ConfigError
from quad_ftc.core.control.detection import detector_world, FaultDetector
from quad_ftc.core.model.frames import odometry_to_state
from quad_ftc.core.sim.runner import warm_up_active_ftc_kernels
from quad_ftc.core.sim.scenario import (DETECTOR_FIELDS, detector_params, FLIGHT_FIELDS,
                                        INPUT_FIELDS, plant_model_of)
from quad_ftc.core.sim.world import load_world, WORLD_PARAMETER
from quad_ftc.core.sim.world_tick import flight_world
from quad_ftc.core.timing import NS_PER_S, period_ns
from quad_ftc.graph.topics import ROTOR_NAMES
from quad_ftc.ros.common import QuadNode, run, set_stamp
from quad_ftc.ros.messages import effectiveness_estimate
from quad_ftc.ros.wire import imu_sample, joint_state_arrays, odometry_fields

FIELDS = {
    **INPUT_FIELDS,
    **DETECTOR_FIELDS,
    **FLIGHT_FIELDS,
    'world': WORLD_PARAMETER,
}


class FaultDetectorNode(QuadNode):
    """Thin wrapper: state and rotor commands in, the core detector's output out."""

    node_name = 'fault_detector'
    read_only = ('case', 'vehicle_file', 'physics_rate_hz', 'attitude_rate_hz',
                 'position_rate_hz', 'plant_model', 'world')
    warms_kernels = False   # not the paper's laws: its own, below

    def __init__(self, **node_options):
        super().__init__(self.node_name, FIELDS, **node_options)
        warm_up_active_ftc_kernels()   # the detector's kernels, before "ready"
        self.estimate_pub = self.publisher_for('/quad/rotor_effectiveness_estimate')
        self.status_pub = self.publisher_for('/quad/fault_detector/status')
        self.subscribe('/quad/state', self._on_state, raw=True)
        self.subscribe('/quad/rotor_cmd', self._on_command, raw=True)
        world = self.config['world_flight']
        self.reads_imu = world is not None and world.imu is not None
        if self.reads_imu:
            self.subscribe('/quad/imu', self._on_imu, raw=True)
        self._reset()
        # An ideal flight records what it did before worlds existed, as plant_sim's.
        self.publish_provenance({'case_file': str(self.config['case'].source)},
                                omit=() if world is not None else ('world',))
        self.get_logger().info(f'fitting rotor effectiveness on the {self.plant_model} model')

    def validate(self, values):
        """Load the case (its plant model), the vehicle and the rates; the detector's gains."""
        config = self.load_inputs(values, case=True, vehicle=True, flight=True)
        config['detector'] = detector_params(values)
        try:   # the world the flight flies (None: the ideal loop), as plant_sim decides it
            config['world_flight'] = flight_world(load_world(values['world'] or None),
                                                  config['case'], config['flight'])
            FaultDetector(config['detector'], config['vehicle'],
                          1.0 / config['flight'].attitude_rate_hz)   # its one-line checks
        except (ConfigError, ValueError) as exc:
            raise ConfigError(f'{self.node_name}: {exc}') from None
        return config

    def apply_config(self, config):
        """Restart the fit on a runtime change of the detector's parameters."""
        self.get_logger().warning('parameters changed: the fit restarts from a healthy prior')
        self._reset()

    def _reset(self):
        config = self.config
        self.plant_model = plant_model_of(config['case'], config['flight'])
        self.detector = FaultDetector(config['detector'], config['vehicle'],
                                      1.0 / config['flight'].attitude_rate_hz,
                                      self.plant_model,
                                      detector_world(config['world_flight'],
                                                     config['flight'].attitude_rate_hz))
        self.period_ns = period_ns(config['flight'].attitude_rate_hz)
        hover = config['vehicle'].hover_rotor_thrust_n
        self.last_command = (hover,) * 4   # tick 0 has none (and needs none: no fit yet)
        self.commands = {}                 # t_ns -> rotor command, until its tick is fitted
        self.states = {}                   # t_ns -> Odometry fields waiting for a command
        self.imus = {}                     # t_ns -> IMU sample (gyro, accel), a world's
        self.last_ns = -1
        self.last_status = None
        self.last_status_ns = None

    def _on_state(self, data):
        t_ns, fields = odometry_fields(data)
        if t_ns == self.last_ns:   # the plant republished a tick: say the same again
            self.estimate_pub.publish(effectiveness_estimate(t_ns, self.detector))
            return
        if t_ns < self.last_ns:
            self.get_logger().warning('time went backwards: a new flight, resetting')
            self._reset()
        self.states[t_ns] = fields
        self._try_update()

    def _on_imu(self, data):
        t_ns, gyro, accel = imu_sample(data)
        self.imus[t_ns] = gyro + accel
        self._try_update()

    def _on_command(self, data):
        t_ns, _, _, forces = joint_state_arrays(data)
        self.commands[t_ns] = forces
        self._try_update()

    def _try_update(self):
        """Fit every tick whose state and previous command are both here, in order."""
        while self.states:
            t_ns = min(self.states)
            if self.reads_imu and t_ns not in self.imus:
                return   # tick k's IMU sample is still on its way
            previous_ns = t_ns - self.period_ns
            if self.last_ns >= 0:   # a fit needs the command held since the previous state
                if previous_ns not in self.commands:
                    return   # tick k-1's command is still on its way
                self.last_command = self.commands.pop(previous_ns)
            fields = self.states.pop(t_ns)
            self.on_tick(t_ns)
            for stale in [s for s in self.commands if s < previous_ns]:
                del self.commands[stale]
            imu = self.imus.pop(t_ns) if self.reads_imu else None
            for stale in [s for s in self.imus if s < t_ns]:
                del self.imus[stale]
            self.detector.update(fields, odometry_to_state(fields), self.last_command, imu)
            self.last_ns = t_ns
            self.estimate_pub.publish(effectiveness_estimate(t_ns, self.detector))
            self._maybe_publish_status(t_ns)

    def _maybe_publish_status(self, t_ns):
        d = self.detector
        status = (tuple(d.alarm.tolist()), d.total_loss_rotor)
        if (status != self.last_status or self.last_status_ns is None
                or t_ns - self.last_status_ns >= NS_PER_S):
            msg = DiagnosticArray()
            set_stamp(msg.header.stamp, t_ns)
            for i, name in enumerate(ROTOR_NAMES):
                estimate = float(d.estimate[i])
                if d.total_loss_rotor == i + 1:
                    level, text = DiagnosticStatus.ERROR, 'at or near total loss'
                elif d.alarm[i]:
                    level = DiagnosticStatus.WARN
                    text = f'loss of effectiveness {1 - estimate:.3f}'
                else:
                    level, text = DiagnosticStatus.OK, 'healthy'
                values = [KeyValue(key='effectiveness_estimate', value=repr(estimate)),
                          KeyValue(key='gamma_estimate', value=repr(1.0 - estimate))]
                msg.status.append(DiagnosticStatus(
                    level=level, name=f'{self.node_name}: {name}', message=text,
                    hardware_id=name, values=values))
            self.publish_latched(self.status_pub, msg)
            self.last_status, self.last_status_ns = status, t_ns


def main(args=None):
    """Entry point of ``ros2 run quad_ftc fault_detector``."""
    return run(FaultDetectorNode, args)
