"""attitude_controller: NASMC or MASMC, chosen by the parameter file alone.

``--params-file config/nasmc.yaml`` or ``config/masmc.yaml``. Driven by the state message
and its stamp: tick k runs once the state of tick k is here and, on position-loop ticks,
the setpoint stamped t_k too. It publishes the rotor commands first (the plant is waiting
for them), then its internals: sliding surfaces, Gamma_hat and the network's fault
estimate. (Its torques are the mixer of the rotor commands: no topic of their own, one
publish less per tick.)
"""

from quad_ftc.core.config import Field
from quad_ftc.core.dynamics import rotor_speeds_rad_s
from quad_ftc.core.runner import make_attitude_controller
from quad_ftc.core.scenario import CONTROLLER_FIELDS, controller_from_parameters, FLIGHT_FIELDS
from quad_ftc.core.timing import period_ns, stamp_to_s
from quad_ftc.ros.common import QuadNode, run, stamp_ns
from quad_ftc.ros.messages import (joint_state, law_internals, setpoint_from_messages,
                                   state_from_odometry)

FIELDS = {
    **{k: f for k, f in CONTROLLER_FIELDS.items() if k != 'controller'},
    'controller': Field('str', default='masmc', choices=CONTROLLER_FIELDS['controller'].choices),
    'vehicle_file': Field('str', default=''),
    **FLIGHT_FIELDS,
}
DESCRIPTIONS = {
    'controller': 'attitude law: nasmc (eq. 23) or masmc (eq. 27)',
    'surface_slope_c': 'sliding surface slope c_i, roll pitch yaw [1/s] (eq. 13)',
    'reaching_gain_beta': 'proportional reaching gain beta_i [1/s]',
    'switching_adaptation_alpha2': 'adaptation rate alpha_i2 of Gamma_hat (eq. 17)',
    'switching_gain_initial': 'Gamma_hat_i(0)',
    'network_adaptation_alpha1': 'MASMC weight adaptation rate alpha_i1 (eq. 28)',
    'rbf_centres': 'MASMC RBF centres c_k, shared by e and e_dot [rad, rad/s]',
    'rbf_widths': 'MASMC RBF widths b_k, one per centre',
    'vehicle_file': 'vehicle parameter YAML ("" = config/vehicle.yaml); nominal inertia',
    'attitude_rate_hz': "attitude-loop rate [Hz]: the law's dt",
}


class AttitudeControllerNode(QuadNode):
    """Thin wrapper: state and setpoint in, rotor commands and internals out."""

    node_name = 'attitude_controller'
    read_only = ('vehicle_file', 'physics_rate_hz', 'attitude_rate_hz', 'position_rate_hz')
    warms_kernels = True

    def __init__(self, **node_options):
        super().__init__(self.node_name, FIELDS, DESCRIPTIONS, **node_options)
        self.rotor_pub = self.publisher_for('/quad/rotor_cmd')
        self.internals_pub = self.publisher_for('/quad/attitude_controller/internals')
        self.subscribe('/quad/state', self._on_state)
        self.subscribe('/quad/attitude_setpoint', self._on_setpoint)
        self.subscribe('/quad/thrust_setpoint', self._on_thrust)
        self._reset()
        self.publish_provenance()
        self.get_logger().info(f'attitude law: {self.config["controller"].law}')

    def validate(self, values):
        """Build the law's configuration from the parameters."""
        config = self.load_inputs(values, vehicle=True, flight=True)
        config['controller'] = controller_from_parameters(
            {k: values[k] for k in CONTROLLER_FIELDS}, f'{self.node_name}:')
        return config

    def apply_config(self, config):
        """Restart the law on a runtime change of gains (its adaptive state is reset)."""
        self.get_logger().warning('parameters changed: the law restarts from its initial '
                                  'state')
        self._reset(keep_inputs=True)

    def _reset(self, keep_inputs=False):
        config = self.config
        self.controller = make_attitude_controller(config['controller'], config['vehicle'],
                                                   config['flight'])
        self.period_ns = period_ns(config['flight'].attitude_rate_hz)
        self.every = config['flight'].position_every
        self.last_ns = -1
        if not keep_inputs:
            self.state = None        # (t_ns, x) waiting to be used
            self.setpoints = {}      # t_ns -> trajectory message
            self.thrusts = {}        # t_ns -> thrust message
            self.setpoint = None     # the AttitudeSetpoint in force

    def _on_state(self, msg):
        t_ns, x = state_from_odometry(msg)
        if t_ns == self.last_ns:
            return   # the plant republished a tick we already answered
        if t_ns < self.last_ns:
            self.get_logger().warning('time went backwards: a new flight, resetting')
            self._reset()
        self.state = (t_ns, x)
        self._try_update()

    def _on_setpoint(self, msg):
        self.setpoints[stamp_ns(msg.header.stamp)] = msg
        self._try_update()

    def _on_thrust(self, msg):
        self.thrusts[stamp_ns(msg.header.stamp)] = msg
        self._try_update()

    def _take_setpoint(self, t_ns):
        """Adopt the newest complete setpoint stamped at or before ``t_ns``."""
        ready = [s for s in self.setpoints if s in self.thrusts and s <= t_ns]
        if ready:
            newest = max(ready)
            self.setpoint = setpoint_from_messages(self.setpoints[newest], self.thrusts[newest])
            for stamps in (self.setpoints, self.thrusts):
                for s in [s for s in stamps if s <= newest]:
                    del stamps[s]
        return self.setpoint

    def _try_update(self):
        if self.state is None:
            return
        t_ns, x = self.state
        setpoint = self._take_setpoint(t_ns)
        due = (t_ns // self.period_ns) % self.every == 0
        if setpoint is None or (due and setpoint.stamp_s != stamp_to_s(t_ns)):
            return   # this tick's setpoint is still on its way
        self.state = None
        self.last_ns = t_ns
        c = self.controller
        forces = c.update(stamp_to_s(t_ns), x[3:6], x[9:12], setpoint)
        v = c.vehicle
        speeds = rotor_speeds_rad_s(forces, v.thrust_coefficient_n_s2, v.rotor_thrust_max_n)
        self.rotor_pub.publish(joint_state(t_ns, velocity=speeds, effort=forces))
        self.internals_pub.publish(law_internals(t_ns, c.law))


def main(args=None):
    """Entry point of ``ros2 run quad_ftc attitude_controller``."""
    return run(AttitudeControllerNode, args)
