"""A third party's attitude controller, written from docs/protocol.md alone.

A plain rclpy node: no quad_ftc import, its gains and vehicle as ROS parameters, a PD law
per Euler axis with the setpoint's rates and accelerations fed forward, and a plus-frame
mixer. It joins a quad_ftc flight in place of the project's attitude_controller:

    python3 pd_attitude_controller.py --ros-args -p kp:=400.0 -p kd:=40.0 ...

What the protocol asks of an attitude controller, and where it is done here:
- be the node named attitude_controller (plant_sim starts the flight once it sees it);
- subscribe /quad/state, /quad/attitude_setpoint, /quad/thrust_setpoint and publish
  /quad/rotor_cmd and /quad/attitude_controller/internals, all reliable, volatile, keep
  last 1000 (``_on_state``, ``_on_setpoint``, ``_on_thrust``, ``_answer``);
- answer tick k (the state stamped t_k) once, with messages stamped t_k, when the
  setpoint in force for it is here: on a position tick the one stamped t_k, otherwise the
  newest stamped at or before t_k (``_try_answer``);
- answer a tick plant_sim republishes with the same rotor command again (``_on_state``);
- on a stamp older than the last one (a new flight), start afresh.
"""

import math
import sys

from geometry_msgs.msg import Vector3Stamped
from nav_msgs.msg import Odometry
import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

# docs/protocol.md, QoS: every stream is reliable, volatile, keep last 1000.
STREAM = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                    reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.VOLATILE)
# Provenance is latched state: transient_local, keep last 1 (optional for a third party).
LATCHED = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
NS_PER_S = 1_000_000_000
ROTORS = ('rotor_1', 'rotor_2', 'rotor_3', 'rotor_4')
AXES = ('roll', 'pitch', 'yaw')

PARAMETERS = {
    'kp': 400.0,                      # 1/s^2: PD stiffness (natural frequency 20 rad/s)
    'kd': 40.0,                       # 1/s: PD damping (critically damped with kp)
    'attitude_rate_hz': 500.0,        # the lockstep tick rate
    'position_rate_hz': 100.0,        # setpoints come on every (attitude / position)-th tick
    'inertia_kg_m2': [7.5e-3, 7.5e-3, 1.3e-2],   # Ix, Iy, Iz
    'arm_length_m': 0.23,
    'thrust_coefficient_n_s2': 3.13e-5,          # b: F = b Omega^2
    'drag_torque_coefficient_n_m_s2': 7.5e-7,    # d: yaw torque = d Omega^2
    'rotor_thrust_max_n': 6.0,
}


def stamp_ns(stamp):
    """Nanoseconds of a builtin_interfaces/Time."""
    return stamp.sec * NS_PER_S + stamp.nanosec


def euler_zyx(q):
    """(roll, pitch, yaw) [rad] of a geometry_msgs Quaternion (ZYX convention)."""
    roll = math.atan2(2.0 * (q.w * q.x + q.y * q.z), 1.0 - 2.0 * (q.x * q.x + q.y * q.y))
    pitch = math.asin(max(-1.0, min(1.0, 2.0 * (q.w * q.y - q.z * q.x))))
    yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
    return roll, pitch, yaw


def euler_rates(angles, body_rates):
    """Euler-angle rates [rad/s] from body rates p, q, r (FLU) at ``angles`` (ZYX)."""
    roll, pitch, _ = angles
    p, q, r = body_rates
    sr, cr = math.sin(roll), math.cos(roll)
    return (p + (q * sr + r * cr) * math.tan(pitch), q * cr - r * sr,
            (q * sr + r * cr) / math.cos(pitch))


def wrap(angle):
    """Wrap to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class PdAttitudeController(Node):
    """PD attitude law over the quad_ftc lockstep protocol."""

    def __init__(self):
        super().__init__('attitude_controller')
        for name, default in PARAMETERS.items():
            self.declare_parameter(name, default)
        p = {name: self.get_parameter(name).value for name in PARAMETERS}
        self.kp, self.kd = p['kp'], p['kd']
        self.inertia = list(p['inertia_kg_m2'])
        self.arm_m = p['arm_length_m']
        self.b = p['thrust_coefficient_n_s2']
        self.yaw_per_thrust_m = p['drag_torque_coefficient_n_m_s2'] / self.b   # d / b
        self.thrust_max_n = p['rotor_thrust_max_n']
        self.period_ns = round(NS_PER_S / p['attitude_rate_hz'])
        self.every = round(p['attitude_rate_hz'] / p['position_rate_hz'])
        self.rotor_pub = self.create_publisher(JointState, '/quad/rotor_cmd', STREAM)
        self.internals_pub = self.create_publisher(
            JointState, '/quad/attitude_controller/internals', STREAM)
        self.create_subscription(Odometry, '/quad/state', self._on_state, STREAM)
        self.create_subscription(MultiDOFJointTrajectory, '/quad/attitude_setpoint',
                                 self._on_setpoint, STREAM)
        self.create_subscription(Vector3Stamped, '/quad/thrust_setpoint', self._on_thrust,
                                 STREAM)
        provenance = self.create_publisher(String, '/quad/provenance', LATCHED)
        lines = [f'node: {self.get_fully_qualified_name()}', 'package_version: stranger',
                 'parameters:', '  controller: pd_stranger']
        lines += [f'  {name}: {value!r}' for name, value in p.items()]
        provenance.publish(String(data='\n'.join(lines) + '\n'))
        self._reset()
        self.get_logger().info('ready')

    def _reset(self):
        self.state = None          # (t_ns, Odometry) of the tick to answer
        self.trajectories = {}     # t_ns -> MultiDOFJointTrajectory
        self.thrusts = {}          # t_ns -> Vector3Stamped
        self.setpoint = None       # (t_ns, trajectory, thrust) in force
        self.last_ns = -1
        self.last_command = None

    def _on_state(self, msg):
        t_ns = stamp_ns(msg.header.stamp)
        if t_ns == self.last_ns:
            self.rotor_pub.publish(self.last_command)   # republished tick: same answer
            return
        if t_ns < self.last_ns:
            self._reset()
        self.state = (t_ns, msg)
        self._try_answer()

    def _on_setpoint(self, msg):
        self.trajectories[stamp_ns(msg.header.stamp)] = msg
        self._try_answer()

    def _on_thrust(self, msg):
        self.thrusts[stamp_ns(msg.header.stamp)] = msg
        self._try_answer()

    def _try_answer(self):
        if self.state is None:
            return
        t_ns, state = self.state
        ready = [s for s in self.trajectories if s in self.thrusts and s <= t_ns]
        if ready:
            newest = max(ready)
            self.setpoint = (newest, self.trajectories[newest], self.thrusts[newest])
            for stamps in (self.trajectories, self.thrusts):
                for s in [s for s in stamps if s <= newest]:
                    del stamps[s]
        position_tick = (t_ns // self.period_ns) % self.every == 0
        if self.setpoint is None or (position_tick and self.setpoint[0] != t_ns):
            return   # this tick's setpoint is still on its way
        self.state = None
        self.last_ns = t_ns
        self._answer(t_ns, state, *self.setpoint[1:])

    def _answer(self, t_ns, state, trajectory, thrust):
        pose, twist = state.pose.pose, state.twist.twist
        angles = euler_zyx(pose.orientation)
        rates = euler_rates(angles, (twist.angular.x, twist.angular.y, twist.angular.z))
        point = trajectory.points[0]
        ref = euler_zyx(point.transforms[0].rotation)
        ref_rate, ref_acc = point.velocities[0].angular, point.accelerations[0].angular
        torques, surfaces = [], []
        for i, (r, rr, ra) in enumerate(zip(ref, (ref_rate.x, ref_rate.y, ref_rate.z),
                                            (ref_acc.x, ref_acc.y, ref_acc.z))):
            error, error_rate = wrap(r - angles[i]), rr - rates[i]
            torques.append(self.inertia[i] * (ra + self.kd * error_rate + self.kp * error))
            surfaces.append(error_rate + self.kp / self.kd * error)   # PD = kd * surface
        u1, (u_roll, u_pitch, u_yaw) = thrust.vector.z, torques
        # Plus frame: rotor 1 front (+x), 2 right (-y), 3 rear, 4 left; 1 and 3 CCW.
        forces = (u1 / 4 - u_pitch / (2 * self.arm_m) + u_yaw / (4 * self.yaw_per_thrust_m),
                  u1 / 4 - u_roll / (2 * self.arm_m) - u_yaw / (4 * self.yaw_per_thrust_m),
                  u1 / 4 + u_pitch / (2 * self.arm_m) + u_yaw / (4 * self.yaw_per_thrust_m),
                  u1 / 4 + u_roll / (2 * self.arm_m) - u_yaw / (4 * self.yaw_per_thrust_m))
        forces = [min(self.thrust_max_n, max(0.0, f)) for f in forces]
        command = JointState(name=list(ROTORS), effort=forces,
                             velocity=[math.sqrt(f / self.b) for f in forces])
        command.header.stamp = state.header.stamp
        self.last_command = command
        internals = JointState(name=list(AXES), position=surfaces, velocity=[0.0] * 3,
                               effort=[0.0] * 3)
        internals.header.stamp = state.header.stamp
        self.internals_pub.publish(internals)
        self.rotor_pub.publish(command)   # last: it releases the tick


def main():
    """Spin until SIGINT or SIGTERM."""
    rclpy.init(args=sys.argv)
    node = PdAttitudeController()
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == '__main__':
    sys.exit(main())
